//! The full screen: the top bar (model, scenario, run controls, speed,
//! baseline, compare, share, view, help), the status line, the trend strip,
//! the parameter and read-out panels and the plots, in that order. Drawing
//! only queues [`Command`]s.

use egui::{Color32, RichText, Ui};

use crate::app::commands::Command;
use crate::app::state::core::CUSTOM;
use crate::app::state::readouts::{Readout, readout_blocks};
use crate::app::state::settings::{PressureUnit, SPEED_RANGE};
use crate::app::state::text::plain;
use crate::app::view::Pieces;
use crate::app::view::pieces::Layout;
use crate::app::view::widgets::{ParamGroup, ParamRow, SHORTCUTS, param_rows, readout_grid};
use crate::sim::presets;

impl Pieces<'_> {
    /// Draws the whole screen into `ui` (queues commands; applies none).
    pub fn draw(&mut self, ui: &mut Ui) {
        if self.view.embed {
            self.draw_embed(ui); // embed mode
        } else {
            self.draw_full(ui);
        }
        crate::app::view::a11y::paint_focus_ring(ui.ctx());
    }

    fn draw_full(&mut self, ui: &mut Ui) {
        *self.layout = Layout::default();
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
        if measured > *self.readout_panel_width || measured < *self.readout_panel_width - 40.0 {
            *self.readout_panel_width = measured;
        }
        let needed = *self.readout_panel_width;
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

    pub(crate) fn top_bar(&mut self, ui: &mut Ui) {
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
                let keyed = crate::app::view::a11y::keyboard_value(ui, &r, f64::from(self.settings.speed), range, true);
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
            format!("Open {}", crate::app::state::share::SCENARIO_FILE)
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
        ui.add(egui::TextEdit::multiline(&mut *self.paste_text).desired_rows(3).desired_width(280.0));
        if ui.button("Load pasted").clicked() {
            let text = std::mem::take(&mut *self.paste_text);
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
                        ui.add(
                            egui::Label::new(text.color(crate::app::view::palette::error_text(ui.visuals().dark_mode)))
                                .wrap(),
                        );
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
            (true, _) => RichText::new("steady state reached").color(crate::app::view::palette::ok_text(dark)),
            (false, Some(e)) if e.is_finite() => RichText::new(format!("settling (beat-to-beat change {e:.1e})"))
                .color(crate::app::view::palette::warn_text(dark)),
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
        for (key, what) in crate::app::view::a11y::NAVIGATION {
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
