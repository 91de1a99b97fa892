//! Drawing: panels, pickers, run controls, sliders, read-outs, help. Widgets
//! never touch the simulation; they queue [`Command`]s.

use egui::{Color32, RichText, Ui};

use super::HaemoApp;
use super::commands::Command;
use super::core::{CUSTOM, Core};
use super::readouts::{Readout, fmt, fmt_with, readout_blocks};
use super::settings::{PressureUnit, SPEED_RANGE};
use crate::sim::elements::ParamScale;
use crate::sim::network::ParamDesc;
use crate::sim::presets;

/// Keyboard shortcuts (key, description), listed in the help panel.
pub const SHORTCUTS: &[(egui::Key, &str, &str)] = &[
    (egui::Key::Space, "Space", "play / pause"),
    (egui::Key::ArrowRight, "Right arrow", "step one beat"),
    (egui::Key::S, "S", "jump to steady state"),
    (egui::Key::Escape, "Esc", "stop settling; close help / comparison"),
    (egui::Key::B, "B", "pin / clear the baseline"),
    (egui::Key::R, "R", "reset to the scenario"),
    (egui::Key::Plus, "+", "faster"),
    (egui::Key::Equals, "=", "faster"),
    (egui::Key::Minus, "−", "slower"),
    (egui::Key::U, "U", "mmHg / kPa"),
    (egui::Key::T, "T", "light / dark theme"),
    (egui::Key::F, "F", "presenter mode (large)"),
    (egui::Key::H, "H", "this help"),
    (egui::Key::F1, "F1", "this help"),
];

/// Smallest text in presenter mode \[points\]: with its zoom of at least
/// 1.15 at 1280 pixels wide, every text is ≥ 18 pixels on a projector.
pub const PRESENTER_SMALL_PT: f32 = 16.0;

/// Text sizes readable on a projector even without presenter mode; presenter
/// mode (zoomed as well) raises the small text to [`PRESENTER_SMALL_PT`].
pub fn apply_text_sizes(style: &mut egui::Style, presenter: bool) {
    use egui::{FontFamily, FontId, TextStyle};
    let small = if presenter { PRESENTER_SMALL_PT } else { 13.0 };
    style.text_styles = [
        (TextStyle::Heading, FontId::new(24.0, FontFamily::Proportional)),
        (TextStyle::Body, FontId::new(17.0, FontFamily::Proportional)),
        (TextStyle::Monospace, FontId::new(16.0, FontFamily::Monospace)),
        (TextStyle::Button, FontId::new(17.0, FontFamily::Proportional)),
        (TextStyle::Small, FontId::new(small, FontFamily::Proportional)),
    ]
    .into();
    style.spacing.slider_width = 150.0;
}

/// Which slider group a parameter belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum ParamGroup {
    /// Heart rate, chambers, the activation driver.
    Heart,
    /// Valve resistances and backflow factors.
    Valves,
    /// Vessel resistances, compliances, boundary pressures.
    Vessels,
    /// Stressed volume.
    Blood,
    /// A controller's parameters (drawn by the Reflex panel, not in [`Self::ALL`]).
    Reflex,
    /// Tilt, LBNP, sequestration (drawn by the Posture panel, not in [`Self::ALL`]).
    Posture,
}

impl ParamGroup {
    /// All groups, in panel order.
    pub const ALL: [ParamGroup; 4] = [ParamGroup::Heart, ParamGroup::Valves, ParamGroup::Vessels, ParamGroup::Blood];

    /// Heading text.
    pub fn title(self) -> &'static str {
        match self {
            ParamGroup::Heart => "Heart",
            ParamGroup::Valves => "Valves",
            ParamGroup::Vessels => "Vessels",
            ParamGroup::Blood => "Blood",
            ParamGroup::Reflex => "Reflex",
            ParamGroup::Posture => "Posture",
        }
    }
}

/// `response` labelled by the element's heading (if any), then by its own label.
fn labelled(response: egui::Response, heading: Option<egui::Id>, label: egui::Id) -> egui::Response {
    let response = match heading {
        Some(h) => response.labelled_by(h),
        None => response,
    };
    response.labelled_by(label)
}

/// A parameter's control: its group, slider range and scenario default.
#[derive(Clone, Debug, PartialEq)]
pub struct ParamRow {
    /// The parameter (current value included).
    pub desc: ParamDesc,
    /// Its group.
    pub group: ParamGroup,
    /// Slider minimum.
    pub min: f64,
    /// Slider maximum.
    pub max: f64,
    /// Logarithmic slider.
    pub log: bool,
    /// The scenario's value (the mark), if the scenario defines one.
    pub default: Option<f64>,
    /// A valve's backflow factor: +∞ = competent (shown as a checkbox).
    pub backflow: bool,
}

/// Backflow factor offered when a competent valve is made leaky (the thesis's k).
pub const LEAKY_BACKFLOW_FACTOR: f64 = 20.0;

/// The slider range for a parameter around its scenario default.
pub fn slider_range(path: &str, scale: ParamScale, default: f64) -> (f64, f64, bool) {
    if path == "heart_rate" {
        return (20.0, 250.0, false);
    }
    if path.ends_with(".backflow_factor") {
        return (1.0, 1000.0, true);
    }
    match scale {
        ParamScale::Positive if default > 0.0 && default.is_finite() => (default / 10.0, default * 10.0, true),
        // An ideal (0) Voigt outflow valve (ursino's av, pulv): linear from 0.
        ParamScale::Positive if default == 0.0 => (0.0, 0.1, false),
        ParamScale::Positive => (1e-3, 1e3, true),
        ParamScale::NonNegative => (0.0, (2.0 * default).max(10.0), false),
        ParamScale::Any => {
            let d = if default.is_finite() { default } else { 0.0 };
            let span = d.abs().max(10.0);
            (d - span, d + span, false)
        }
    }
}

/// Every parameter of the running model as a slider row, in group order.
pub fn param_rows(core: &Core) -> Vec<ParamRow> {
    let network = core.sim.network();
    let netlist = network.netlist();
    let mut rows: Vec<ParamRow> = network
        .params()
        .into_iter()
        .map(|desc| {
            let element = desc.path.split_once('.').map_or(desc.path.as_str(), |(e, _)| e);
            let group = if desc.path == "stressed_volume" {
                ParamGroup::Blood
            } else if netlist.controllers.iter().any(|c| c.name == element) {
                ParamGroup::Reflex
            } else if network.has_posture() && super::posture::is_posture_element(element) {
                ParamGroup::Posture
            } else if desc.path == "heart_rate" || element == "driver" {
                ParamGroup::Heart
            } else if let Some(i) = netlist.compartment_index(element) {
                if network.compartment_laws().get(i).is_some_and(|l| l.is_chamber()) {
                    ParamGroup::Heart
                } else {
                    ParamGroup::Vessels
                }
            } else if let Some(j) = netlist.connection_index(element) {
                if network.connection_laws().get(j).is_some_and(|l| l.is_valve()) {
                    ParamGroup::Valves
                } else {
                    ParamGroup::Vessels
                }
            } else if netlist.external_pressures.iter().any(|x| x.name == element) {
                ParamGroup::Vessels
            } else {
                // Coupling elements (septum, pericardium) belong to the heart.
                ParamGroup::Heart
            };
            let default = core.default_of(&desc.path);
            let centre = default.unwrap_or(desc.value);
            let (mut min, mut max, log) = slider_range(&desc.path, desc.scale, centre);
            // A clinical model's sliders end at states a patient could be in.
            if let Some((lo, hi)) = crate::sim::limits::physiological_span(&desc.path, desc.unit)
                && netlist.group == "Clinical models"
                && group != ParamGroup::Valves
                && centre > 0.0
            {
                (min, max) = (centre * lo, centre * hi);
            }
            // Never beyond the parameter table's allowed range.
            let (min, max) = (min.max(desc.min), max.min(desc.max));
            let backflow = desc.path.ends_with(".backflow_factor");
            ParamRow { desc, group, min, max, log, default, backflow }
        })
        .collect();
    rows.sort_by_key(|r| r.group);
    rows
}

impl HaemoApp {
    /// Draws the whole screen into `ui` (queues commands; applies none).
    pub fn draw(&mut self, ui: &mut Ui) {
        if self.view.embed {
            self.draw_embed(ui); // embed mode
        } else {
            self.draw_full(ui);
        }
        super::a11y::paint_focus_ring(ui.ctx());
    }

    fn draw_full(&mut self, ui: &mut Ui) {
        self.layout = Layout::default();
        let top = egui::Panel::top("top").show(ui, |ui| self.top_bar(ui));
        self.layout.panels.push(("top", top.response.rect));
        let status = egui::Panel::bottom("status").show(ui, |ui| self.status_line(ui));
        self.layout.panels.push(("status", status.response.rect));
        self.trend_panel(ui);
        // The side panels take at most 22 % (sliders, whose labels wrap) and 30 %
        // (read-outs, a table that does not) of the width, so the plots keep about
        // half of it in presenter mode and in narrow windows.
        let width = ui.available_width();
        let sliders = 200.0..=(width * 0.22).max(200.0);
        let left = egui::Panel::left("params").default_size(330.0).size_range(sliders).show(ui, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| {
                self.posture_panel(ui);
                self.reflex_panel(ui);
                self.param_panel(ui);
            });
        });
        self.layout.panels.push(("params", left.response.rect));
        // Compare (H4): its table replaces the read-outs, its plots the live ones.
        if self.compare.is_some() {
            let central = egui::CentralPanel::default().show(ui, |ui| self.compare_view(ui));
            self.layout.panels.push(("central", central.response.rect));
            return;
        }
        // The read-outs table never wraps: the panel is as wide as its widest
        // row (up to 40 % of the window; beyond, Δ goes below the value).
        // In steps of 20 points, grown at once but shrunk only by a clear margin,
        // so the panel does not twitch as the numbers change.
        let measured = (self.readout_width(ui) / 20.0).ceil() * 20.0;
        if measured > self.readout_panel_width || measured < self.readout_panel_width - 40.0 {
            self.readout_panel_width = measured;
        }
        let needed = self.readout_panel_width;
        let cap = (width * 0.40).max(240.0);
        self.layout.readouts_two_line = needed > cap;
        let readouts = needed.clamp(240.0, cap)..=(width * 0.30).max(needed.clamp(240.0, cap));
        let right = egui::Panel::right("readouts").default_size(330.0).size_range(readouts).show(ui, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| self.side_panel(ui));
        });
        self.layout.panels.push(("readouts", right.response.rect));
        let central = egui::CentralPanel::default().show(ui, |ui| self.plots(ui));
        self.layout.panels.push(("central", central.response.rect));
    }

    /// The width the read-outs table needs in one line per row \[points\]: its
    /// widest label, value and Δ, with the grid's spacing and the panel's margins.
    fn readout_width(&self, ui: &Ui) -> f32 {
        let Ok(core) = self.core.try_borrow() else { return 0.0 };
        let rows: Vec<Readout> = readout_blocks(&core, self.baseline.as_ref(), self.settings.pressure_unit)
            .into_iter()
            .flat_map(|(_, rows)| rows)
            .collect();
        let style = ui.style();
        let font = |s: egui::TextStyle| style.text_styles.get(&s).cloned().unwrap_or_default();
        let (body, mono, small) =
            (font(egui::TextStyle::Body), font(egui::TextStyle::Monospace), font(egui::TextStyle::Small));
        let measure = |text: String, font: &egui::FontId| {
            ui.ctx().fonts_mut(|f| f.layout_no_wrap(text, font.clone(), Color32::WHITE).size().x)
        };
        let widest = |f: &dyn Fn(&Readout) -> (String, egui::FontId)| {
            rows.iter().map(f).map(|(t, font)| measure(t, &font)).fold(0.0, f32::max)
        };
        let label = widest(&|r| (r.label.to_string(), body.clone())) * 1.08; // strong text is wider
        let value = widest(&|r| (r.display_text(), mono.clone()));
        let delta = if self.baseline.is_some() { widest(&|r| (r.delta_text(), small.clone())) } else { 0.0 };
        let columns = if self.baseline.is_some() { 3.0 } else { 2.0 };
        let spacing = style.spacing.item_spacing.x * (columns - 1.0);
        // Panel margins, the scroll bar and the grid's stripes.
        label + value + delta + spacing + 2.0 * style.spacing.window_margin.leftf() + 28.0
    }

    pub(super) fn top_bar(&mut self, ui: &mut Ui) {
        let (model, scenario) = match self.core.try_borrow() {
            Ok(c) => (c.model.clone(), c.scenario.clone()),
            Err(_) => return,
        };
        ui.horizontal_wrapped(|ui| {
            ui.heading("HaemoLab");
            ui.separator();
            self.model_menu(ui, &model);
            self.scenario_menu(ui, &model, &scenario);
            if ui.button("Reset").on_hover_text("back to the scenario's values (R)").clicked() {
                self.queue.push(Command::Reset);
            }
            ui.separator();
            let play = if self.settings.playing { "Pause" } else { "Play" };
            if ui.button(play).on_hover_text("Space").clicked() {
                self.queue.push(Command::TogglePlay);
            }
            if ui.button("Step beat").on_hover_text("step one beat (→)").clicked() {
                self.queue.push(Command::StepBeat);
            }
            if ui.button("Steady state").on_hover_text("jump to the periodic steady state (S)").clicked() {
                self.queue.push(Command::Settle);
            }
            let mut speed = self.settings.speed;
            // Label, slider, value and presets as one group: when the bar is
            // too narrow the whole speed control moves to the next row
            // instead of splitting its ×1 … ×10 buttons across two.
            // egui cannot wrap a group it has not measured: the width it took
            // last frame decides whether it starts a new row.
            let width_id = egui::Id::unique("speed_group_width");
            let needed: f32 = ui.data(|d| d.get_temp(width_id)).unwrap_or(300.0);
            // (`available_width` is the whole row's in a wrapping layout.)
            if ui.max_rect().right() - ui.cursor().min.x < needed {
                ui.end_row();
            }
            let group = ui.horizontal(|ui| {
                let speed_label = ui.label("speed");
                let r = ui
                    .add(
                        egui::Slider::new(&mut speed, SPEED_RANGE.0..=SPEED_RANGE.1)
                            .logarithmic(true)
                            .show_value(false),
                    )
                    .labelled_by(speed_label.id);
                let range = (f64::from(SPEED_RANGE.0), f64::from(SPEED_RANGE.1));
                let keyed = super::a11y::keyboard_value(ui, &r, f64::from(self.settings.speed), range, true);
                if let Some(v) = keyed {
                    speed = v as f32;
                }
                ui.label(format!("{:.2}×", self.settings.speed));
                if r.changed() || keyed.is_some() {
                    self.queue.push(Command::SetSpeed(speed));
                }
                self.speed_presets(ui);
            });
            ui.data_mut(|d| d.insert_temp(width_id, group.response.rect.width()));
            ui.separator();
            let pinned = self.baseline.is_some();
            if ui
                .selectable_label(pinned, "Baseline")
                .on_hover_text("pin the current beat as a grey baseline (B)")
                .clicked()
            {
                self.queue.push(if pinned { Command::ClearBaseline } else { Command::PinBaseline });
            }
            self.compare_button(ui); // Compare (H4)
            ui.menu_button("Share / export", |ui| self.share_menu(ui));
            ui.menu_button("View", |ui| self.view_menu(ui));
            if ui.selectable_label(self.settings.show_help, "Help").clicked() {
                self.queue.push(Command::ToggleHelp);
            }
        });
    }

    /// The model menu: models by group (the thesis's numerical test beds last),
    /// each with its one-line summary.
    fn model_menu(&mut self, ui: &mut Ui, model: &str) {
        egui::ComboBox::new("model", "model").selected_text(model).width(150.0).height(700.0).show_ui(ui, |ui| {
            ui.set_min_width(420.0);
            let mut group = String::new();
            for entry in presets::model_menu() {
                if entry.group != group {
                    group.clone_from(&entry.group);
                    ui.label(RichText::new(&group).strong());
                }
                let text = format!("{}  ·  {}", entry.name, plain(&entry.summary));
                if ui.selectable_label(entry.name == model, text).clicked() && entry.name != model {
                    self.queue.push(Command::SetModel(entry.name.to_string()));
                }
            }
        });
    }

    /// The scenario menu: the plain model first, then the scenarios by group,
    /// sorted, each with its one-line summary.
    fn scenario_menu(&mut self, ui: &mut Ui, model: &str, scenario: &str) {
        let test_bed = self.core.try_borrow().is_ok_and(|c| c.sim.network().netlist().is_numerical_test());
        let plain_title = plain_model_title(test_bed);
        let list: Vec<presets::Scenario> = self.scenarios(model).to_vec();
        let shown = if scenario == presets::HEALTHY {
            plain_title.to_string()
        } else if let Some(s) = list.iter().find(|s| s.name == scenario) {
            plain(&s.title)
        } else if scenario == CUSTOM {
            "Custom (file/link)".into()
        } else {
            scenario.to_string()
        };
        // A fixed width: the toolbar does not jump as the names change.
        let combo = egui::ComboBox::new("scenario", "scenario").selected_text(shown).width(230.0).height(700.0);
        combo.show_ui(ui, |ui| {
            ui.set_min_width(460.0);
            if ui.selectable_label(scenario == presets::HEALTHY, plain_title).clicked() {
                self.queue.push(Command::SetScenario(presets::HEALTHY.into()));
            }
            let mut group = "";
            for s in &list {
                if s.menu_group() != group {
                    group = s.menu_group();
                    ui.separator();
                    ui.label(RichText::new(group).strong());
                }
                let text = if s.summary.is_empty() {
                    plain(&s.title)
                } else {
                    format!("{}  ·  {}", plain(&s.title), plain(&s.summary))
                };
                if ui.selectable_label(s.name == scenario, text).clicked() {
                    self.queue.push(Command::SetScenario(s.name.clone()));
                }
            }
        });
    }

    fn share_menu(&mut self, ui: &mut Ui) {
        if ui.button("Copy link").clicked() {
            self.queue.push(Command::CopyLink);
        }
        if ui.button("Save scenario (JSON)").clicked() {
            self.queue.push(Command::SaveScenario);
        }
        let open = if cfg!(target_arch = "wasm32") {
            "Open scenario file…".to_string()
        } else {
            format!("Open {}", super::share::SCENARIO_FILE)
        };
        if ui.button(open).clicked() {
            self.queue.push(Command::OpenScenario);
        }
        if ui.button("Export last beat (CSV)").clicked() {
            self.queue.push(Command::ExportCsv);
        }
        if ui.button("Save plots (PNG)").clicked() {
            self.queue.push(Command::Screenshot);
        }
        ui.separator();
        ui.label("Paste a link or scenario JSON:");
        ui.add(egui::TextEdit::multiline(&mut self.paste_text).desired_rows(3).desired_width(280.0));
        if ui.button("Load pasted").clicked() {
            let text = std::mem::take(&mut self.paste_text);
            self.queue.push(if text.trim_start().starts_with('{') {
                Command::LoadScenarioText(text)
            } else {
                Command::LoadLink(text)
            });
        }
        ui.small("You can also drop a .json scenario file on the window.");
        ui.separator();
        self.embed_menu(ui);
    }

    fn view_menu(&mut self, ui: &mut Ui) {
        let mut kpa = self.settings.pressure_unit == PressureUnit::Kpa;
        if ui.checkbox(&mut kpa, "Pressures in kPa (U)").changed() {
            self.queue.push(Command::SetPressureUnit(if kpa { PressureUnit::Kpa } else { PressureUnit::Mmhg }));
        }
        let mut dark = self.settings.dark;
        if ui.checkbox(&mut dark, "Dark theme (T)").changed() {
            self.queue.push(Command::SetDark(dark));
        }
        let mut presenter = self.settings.presenter;
        if ui.checkbox(&mut presenter, "Presenter mode (F)").changed() {
            self.queue.push(Command::SetPresenter(presenter));
        }
        ui.horizontal(|ui| {
            ui.label("Beats shown");
            for n in 1..=3u32 {
                if ui.selectable_label(self.settings.beats_shown == n, n.to_string()).clicked() {
                    self.queue.push(Command::SetBeatsShown(n));
                }
            }
        });
    }

    fn status_line(&mut self, ui: &mut Ui) {
        let Ok(core) = self.core.try_borrow() else { return };
        // The message wraps in the room left of the timing (a long error never
        // runs under it); the bar is as tall as its text.
        let f = core.frame;
        let timing = format!(
            "t = {:.2} s · sim {:.2} ms/frame · {:.0} fps · speed {:.2}×",
            core.sim.state().time,
            f.sim_ms,
            f.fps,
            self.settings.speed
        );
        let font = ui.style().text_styles.get(&egui::TextStyle::Small).cloned().unwrap_or_default();
        let timing_width = ui.ctx().fonts_mut(|f| f.layout_no_wrap(timing.clone(), font, Color32::WHITE).size().x);
        ui.horizontal(|ui| {
            let message_width = (ui.available_width() - timing_width - 24.0).max(120.0);
            ui.allocate_ui(egui::vec2(message_width, 0.0), |ui| {
                ui.set_max_width(message_width);
                match &core.status {
                    Some(s) if s.error => {
                        let text = RichText::new(format!("Error: {}", s.text)).strong();
                        ui.add(egui::Label::new(text.color(super::palette::error_text(ui.visuals().dark_mode))).wrap());
                    }
                    Some(s) => {
                        ui.add(egui::Label::new(s.text.as_str()).wrap());
                    }
                    None => {
                        ui.label(if self.settings.playing { "running" } else { "paused" });
                    }
                }
            });
            ui.with_layout(egui::Layout::right_to_left(egui::Align::Center), |ui| ui.small(timing));
        });
    }

    fn param_panel(&mut self, ui: &mut Ui) {
        let rows = match self.core.try_borrow() {
            Ok(c) => param_rows(&c),
            Err(_) => return,
        };
        for group in ParamGroup::ALL {
            let in_group: Vec<&ParamRow> = rows.iter().filter(|r| r.group == group).collect();
            if in_group.is_empty() {
                continue;
            }
            egui::CollapsingHeader::new(RichText::new(group.title()).strong()).default_open(true).show(ui, |ui| {
                self.param_list(ui, in_group.into_iter(), Some(group.title()));
            });
        }
    }

    /// Parameter rows under one heading per element: the element's name once
    /// (unless it repeats `heading`), then each row's own label — one line
    /// each instead of "Left ventricle (free wall law) · Ees …" wrapping over
    /// three lines in presenter mode. Each slider is still labelled by both
    /// (element and parameter) for screen readers.
    pub(super) fn param_list<'r>(
        &mut self,
        ui: &mut Ui,
        rows: impl Iterator<Item = &'r ParamRow>,
        heading: Option<&str>,
    ) {
        let mut element: Option<(String, Option<egui::Id>)> = None;
        for row in rows {
            if element.as_ref().is_none_or(|(name, _)| *name != row.desc.element) {
                let id = if heading == Some(row.desc.element.as_str()) {
                    None
                } else {
                    ui.add_space(4.0);
                    Some(ui.label(RichText::new(&row.desc.element).strong()).id)
                };
                element = Some((row.desc.element.clone(), id));
            }
            let heading = element.as_ref().and_then(|(_, id)| *id);
            self.param_row_under(ui, row, true, heading);
        }
    }

    /// One parameter's label, slider and number, its label naming the element too.
    pub(super) fn param_row(&mut self, ui: &mut Ui, row: &ParamRow) {
        self.param_row_under(ui, row, false, None);
    }

    /// [`Self::param_row`]; with `named_above` the element is named by a
    /// heading above, not in the label: `heading` (its id, which the slider
    /// is labelled by too), or the panel's own heading when `None`.
    fn param_row_under(&mut self, ui: &mut Ui, row: &ParamRow, named_above: bool, heading: Option<egui::Id>) {
        let d = &row.desc;
        // Pressure-bearing units (pressure, elastance, compliance, resistance)
        // follow the mmHg/kPa toggle; the core always gets clinical units.
        let kpa = d.unit.pressure_power() != 0 && self.settings.pressure_unit == PressureUnit::Kpa;
        let shown = |v: f64| if kpa { d.unit.to_kpa_based(v) } else { v };
        let stored = |v: f64| if kpa { d.unit.from_kpa_based(v) } else { v };
        let unit = if kpa { d.unit.kpa_symbol() } else { d.unit.symbol() };
        let name = if named_above { d.label.to_string() } else { format!("{} · {}", d.element, d.label) };
        let title = if unit.is_empty() { name } else { format!("{name} [{unit}]") };
        let label = ui.label(&title);
        if row.backflow {
            let mut competent = d.value.is_infinite();
            let r = ui.checkbox(&mut competent, "competent (no backflow)");
            if r.changed() {
                let value = if competent {
                    f64::INFINITY
                } else {
                    row.default.filter(|v| v.is_finite()).unwrap_or(LEAKY_BACKFLOW_FACTOR)
                };
                self.queue.push(Command::SetParam { path: d.path.clone(), value });
            }
            if competent {
                return;
            }
        }
        // The number at the right edge first, then the slider in what is left:
        // both always fit the panel, whatever the text size (presenter mode).
        let row_size = egui::vec2(ui.available_width(), ui.spacing().interact_size.y);
        ui.allocate_ui_with_layout(row_size, egui::Layout::right_to_left(egui::Align::Center), |ui| {
            let current = shown(d.value);
            let mut typed = current;
            let speed = (current.abs() * 0.005).max(1e-6);
            // Three significant digits on screen (typing keeps what is typed).
            let number = egui::DragValue::new(&mut typed).speed(speed).custom_formatter(|v, _| fmt_with(Some(v), 6));
            let field = labelled(ui.add(number), heading, label.id).on_hover_text(format!(
                "{} — type a value; scenario default {}",
                d.path,
                fmt(row.default.map(shown))
            ));
            ui.spacing_mut().slider_width = (ui.available_width() - 8.0).clamp(40.0, 150.0);
            let mut value = current;
            let slider = ui.add(
                egui::Slider::new(&mut value, shown(row.min)..=shown(row.max))
                    .logarithmic(row.log)
                    .show_value(false)
                    .clamping(egui::SliderClamping::Never),
            );
            let slider = labelled(slider, heading, label.id);
            // Keyboard: a step of the slider's own (×10 with Shift), not egui's one point.
            let keyed = super::a11y::keyboard_value(ui, &slider, current, (shown(row.min), shown(row.max)), row.log);
            if let Some(v) = keyed {
                value = v;
            }
            if let Some(def) = row.default.filter(|v| v.is_finite()) {
                mark_default(ui, &slider, row, def);
            }
            if (slider.changed() || keyed.is_some()) && value != current {
                self.queue.push(Command::SetParam { path: d.path.clone(), value: stored(value) });
            } else if field.changed() && typed != current {
                self.queue.push(Command::SetParam { path: d.path.clone(), value: stored(typed) });
            }
        });
    }

    fn side_panel(&mut self, ui: &mut Ui) {
        let (model, scenario) = match self.core.try_borrow() {
            Ok(c) => (c.model.clone(), c.scenario.clone()),
            Err(_) => return,
        };
        let current = self.scenarios(&model).iter().find(|s| s.name == scenario).cloned();
        let Ok(core) = self.core.try_borrow() else { return };
        ui.heading("Read-outs");
        let two_line = self.layout.readouts_two_line;
        let mut flagged = false;
        for (k, (title, rows)) in
            readout_blocks(&core, self.baseline.as_ref(), self.settings.pressure_unit).into_iter().enumerate()
        {
            ui.label(RichText::new(title).strong().underline());
            readout_grid(ui, ("readouts", k), &rows, self.baseline.is_some(), two_line);
            flagged |= rows.iter().any(|r| !r.flag().is_empty());
        }
        if flagged {
            ui.label("H / L: above / below a resting adult's range (hover a value for it)");
        }
        let steady = core.is_steady();
        let dark = ui.visuals().dark_mode;
        let err = core.sim.last_beat().map(|b| b.periodicity_error);
        let text = match (steady, err) {
            (true, _) => RichText::new("steady state reached").color(super::palette::ok_text(dark)),
            (false, Some(e)) if e.is_finite() => {
                RichText::new(format!("settling (beat-to-beat change {e:.1e})")).color(super::palette::warn_text(dark))
            }
            _ => RichText::new("first beat running…"),
        };
        ui.label(text);
        ui.separator();
        // Manoeuvres (H3)
        drop(core);
        self.manoeuvre_panel(ui);
        ui.separator();
        self.fit_panel(ui);
        ui.separator();
        let Ok(core) = self.core.try_borrow() else { return };
        if let Some(s) = current {
            ui.heading(plain(&s.title));
            ui.label(plain(&s.description));
            ui.label(RichText::new("Look for").strong());
            for item in &s.look_for {
                ui.label(format!("• {}", plain(item)));
            }
        } else {
            let netlist = core.sim.network().netlist();
            let test_bed = netlist.is_numerical_test();
            ui.heading(if core.scenario == CUSTOM { "Custom scenario" } else { plain_model_title(test_bed) });
            ui.label(plain(&netlist.description));
            if test_bed {
                ui.label("A numerical test of the thesis (no heart, no clinical read-outs): its pressures and volumes are what the thesis checks.");
            } else if core.scenario != CUSTOM {
                if flagged {
                    // Honest about the published parameter sets (e.g. Smith 2004's
                    // EDP near 0 mmHg): the model as published, not recalibrated.
                    ui.label(
                        "The read-outs marked H or L lie outside a resting adult's range: the model runs its \
                         published parameters as they are (a teaching circuit), not recalibrated to a patient.",
                    );
                }
                ui.label("Pick a scenario above to see a disease; drag the sliders to explore.");
            }
        }
        if self.settings.show_help {
            ui.separator();
            help(ui);
        }
    }
}

/// The scenario menu's first entry: the model as it is.
fn plain_model_title(test_bed: bool) -> &'static str {
    if test_bed { "Test case (thesis)" } else { "Healthy" }
}

/// Where the last frame put its panels (the layout tests check that nothing
/// spills out of them).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Layout {
    /// (panel, rectangle in points).
    pub panels: Vec<(&'static str, egui::Rect)>,
    /// The read-outs' Δ went below the values (no room for a third column).
    pub readouts_two_line: bool,
    /// Heights of the Wiggers plots drawn \[points\].
    pub wiggers_heights: Vec<f32>,
}

pub(super) fn readout_grid(
    ui: &mut Ui,
    id: impl egui::AsIdSalt,
    rows: &[Readout],
    with_baseline: bool,
    two_line: bool,
) {
    let columns = if with_baseline && !two_line { 3 } else { 2 };
    // Grey that keeps its contrast on both themes.
    let grey = ui.visuals().weak_text_color();
    egui::Grid::new(id).striped(true).num_columns(columns).show(ui, |ui| {
        for r in rows {
            ui.label(RichText::new(r.label).strong());
            let value = |ui: &mut Ui| {
                let shown = ui.label(RichText::new(r.display_text()).monospace());
                if let Some(note) = r.range_note() {
                    shown.on_hover_text(note);
                }
            };
            if with_baseline && two_line {
                ui.vertical(|ui| {
                    value(ui);
                    ui.label(RichText::new(r.delta_text()).small().color(grey));
                });
            } else {
                value(ui);
                if with_baseline {
                    ui.label(RichText::new(r.delta_text()).small().color(grey));
                }
            }
            ui.end_row();
        }
    });
}

fn help(ui: &mut Ui) {
    ui.heading("Keyboard");
    egui::Grid::new("help").num_columns(2).show(ui, |ui| {
        for (_, key, what) in SHORTCUTS {
            ui.label(RichText::new(*key).monospace().strong());
            ui.label(*what);
            ui.end_row();
        }
    });
    ui.label(RichText::new("Without a mouse").strong());
    egui::Grid::new("help_navigation").num_columns(2).show(ui, |ui| {
        for (key, what) in super::a11y::NAVIGATION {
            ui.label(RichText::new(*key).monospace().strong());
            ui.label(*what);
            ui.end_row();
        }
    });
    ui.label("Sliders: drag, or click the number to type a value. The small tick marks the scenario's value.");
    ui.label("Plots: drag to pan, scroll to zoom, double-click to reset.");
    ui.heading("Read-outs");
    for (term, meaning) in READOUT_HELP {
        ui.label(format!("{term}: {meaning}"));
    }
}

/// How the read-outs are read (the help panel).
pub const READOUT_HELP: &[(&str, &str)] = &[
    ("EDV, ESV", "largest and smallest ventricular volume of the beat; SV = EDV - ESV, EF = SV / EDV."),
    (
        "EDP",
        "ventricular pressure at the start of contraction (the beat's activation onset): the loop's lower right corner, on the EDPVR. The thesis models have no atrium, so their mitral valve shuts later, when the contracting ventricle passes the venous pressure.",
    ),
    ("ESP", "ventricular pressure when the outflow valve closes; Ea = ESP / SV."),
    ("no ejection", "the outflow valve did not open (heart block): SV and CO are 0, EF, ESP and Ea are not defined."),
    ("Δ", "change from the pinned baseline; for EF and the regurgitant fractions in percentage points (pts)."),
    ("CVP, wedge", "mean pressure before the tricuspid and the mitral valve (models with a right heart)."),
];

/// A tick under the slider at the scenario's default.
fn mark_default(ui: &Ui, slider: &egui::Response, row: &ParamRow, default: f64) {
    let t = if row.log {
        let (lo, hi) = (row.min.max(1e-300), row.max.max(1e-300));
        (default.max(1e-300) / lo).ln() / (hi / lo).ln()
    } else if row.max > row.min {
        (default - row.min) / (row.max - row.min)
    } else {
        0.5
    };
    if !(0.0..=1.0).contains(&t) {
        return;
    }
    let rect = slider.rect;
    let inset = rect.height() / 2.0;
    let x = rect.left() + inset + (rect.width() - 2.0 * inset) * t as f32;
    let color = ui.visuals().strong_text_color();
    ui.painter().line_segment([egui::pos2(x, rect.bottom() - 3.0), egui::pos2(x, rect.bottom() + 2.0)], (2.0, color));
}

/// Text from the model files made drawable with egui's default fonts (which
/// lack arrows and some mathematical signs).
pub fn plain(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '→' => out.push_str("->"),
            '←' => out.push_str("<-"),
            '↑' => out.push_str("up"),
            '↓' => out.push_str("down"),
            '⁻' | '−' => out.push('-'),
            '⁺' => out.push('+'),
            '′' => out.push('\''),
            '∈' => out.push_str(" in "),
            '∓' => out.push_str("-/+"),
            '≡' => out.push('='),
            '⁽' => out.push('('),
            '⁾' => out.push(')'),
            'ⁿ' => out.push('n'),
            'ᵢ' => out.push('i'),
            _ => out.push(c),
        }
    }
    out
}
