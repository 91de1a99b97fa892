//! The full screen: the top bar (model, scenario, run controls, speed,
//! baseline, compare, share, view, help), the status line, the trend strip,
//! the parameter and read-out panels and the plots, in that order. Drawing
//! only queues [`Command`]s.

use egui::{Color32, RichText, Ui};

use crate::app::commands::Command;
use crate::app::state::core::CUSTOM;
use crate::app::state::readouts::{FOLDED_READOUTS, Readout, ShownRow, beyond_physiology, readout_blocks, shown_rows};
use crate::app::state::settings::{PressureUnit, SPEED_RANGE};
use crate::app::state::text::plain;
use crate::app::view::Pieces;
use crate::app::view::pieces::Layout;
use crate::app::view::widgets::{DELTA_HEADING, ParamGroup, ParamRow, SHORTCUTS, param_rows, readout_grid};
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
        // Compare: its table replaces the read-outs, its plots the live ones.
        if self.compare.is_some() {
            let central = egui::CentralPanel::default().show(ui, |ui| self.compare_view(ui));
            self.layout.panels.push(("central", central.response.rect));
            return;
        }
        // The read-outs table never wraps: the panel is as wide as its widest
        // row (up to 42 % of the window; beyond, Δ goes below the value).
        // In steps of 20 points, grown at once but shrunk only by a clear margin,
        // so the panel does not twitch as the numbers change.
        let measured = (self.readout_width(ui) / 20.0).ceil() * 20.0;
        if measured > *self.readout_panel_width || measured < *self.readout_panel_width - 40.0 {
            *self.readout_panel_width = measured;
        }
        let needed = *self.readout_panel_width;
        let cap = (width * 0.42).max(240.0);
        self.layout.readouts_two_line = needed > cap;
        self.layout.readouts_needed = needed;
        let readouts = needed.clamp(240.0, cap)..=(width * 0.30).max(needed.clamp(240.0, cap));
        let right = egui::Panel::right("readouts").default_size(330.0).size_range(readouts).show(ui, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| self.side_panel(ui));
        });
        self.layout.panels.push(("readouts", right.response.rect));
        let central = egui::CentralPanel::default().show(ui, |ui| self.plots(ui));
        self.layout.panels.push(("central", central.response.rect));
        if self.settings.show_help {
            self.help_window(ui.ctx());
        }
    }

    /// Help (H) as a window in the middle of the screen, over the plots: seen
    /// wherever the read-outs are scrolled and whatever the window's height
    /// (at the end of the read-outs it opened below the fold on a tall screen
    /// and widened the panel on a narrow one). Its text wraps to the window,
    /// which scrolls when the screen is short.
    fn help_window(&mut self, ctx: &egui::Context) {
        let screen = ctx.content_rect();
        let width = (screen.width() - 40.0).clamp(200.0, HELP_WIDTH_PT);
        let height = (screen.height() - 120.0).max(120.0);
        // The documentation links name the running model and scenario.
        let (model, scenario) =
            self.core.try_borrow().map_or_else(|_| Default::default(), |c| (c.model.clone(), c.scenario.clone()));
        let mut open = true;
        let shown = egui::Window::new("Help")
            .id(egui::Id::unique("help_window"))
            .open(&mut open)
            .collapsible(false)
            .resizable(false)
            .anchor(egui::Align2::CENTER_CENTER, egui::vec2(0.0, 0.0))
            .fixed_size(egui::vec2(width, height))
            .show(ctx, |ui| {
                egui::ScrollArea::vertical().auto_shrink([false, false]).show(ui, |ui| {
                    ui.set_width(ui.available_width());
                    help(ui, &model, &scenario);
                });
            });
        self.layout.help = shown.map(|r| r.response.rect);
        if !open {
            self.queue.push(Command::ToggleHelp);
        }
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
        let rows = shown_rows(&rows);
        let widest = |f: &dyn Fn(&ShownRow) -> (String, egui::FontId)| {
            rows.iter().map(f).map(|(t, font)| measure(t, &font)).fold(0.0, f32::max)
        };
        let label = widest(&|r| (r.label.clone(), body.clone())) * 1.08; // strong text is wider
        let value = widest(&|r| (r.value.clone(), mono.clone()));
        // The Δ column is as wide as its widest cell or its heading.
        let delta = if self.baseline.is_some() {
            widest(&|r| (r.delta.clone(), small.clone())).max(measure(DELTA_HEADING.to_string(), &small))
        } else {
            0.0
        };
        let columns = if self.baseline.is_some() { 3.0 } else { 2.0 };
        let spacing = style.spacing.item_spacing.x * (columns - 1.0);
        // Panel margins, the scroll bar and the grid's stripes.
        label + value + delta + spacing + 2.0 * style.spacing.window_margin.leftf() + 40.0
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
            self.compare_button(ui); // Compare two scenarios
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
        let beyond = beyond_physiology(&core.metrics());
        let message = |ui: &mut Ui| {
            // A state no circulation survives is never shown as a patient.
            if !beyond.is_empty() {
                let text =
                    format!("Beyond physiology, not a patient: {} (Reset, or move the slider back)", beyond.join(", "));
                let color = crate::app::view::palette::error_text(ui.visuals().dark_mode);
                ui.add(egui::Label::new(RichText::new(text).strong().color(color)).wrap());
            }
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
        };
        let room = ui.available_width();
        let message_width = room - timing_width - 24.0;
        let (text, time) = if message_width >= MIN_STATUS_MESSAGE_PT {
            let row = ui.horizontal(|ui| {
                let column = egui::Layout::top_down(egui::Align::Min);
                let text = ui
                    .allocate_ui_with_layout(egui::vec2(message_width, 0.0), column, |ui| {
                        ui.set_max_width(message_width);
                        message(ui);
                    })
                    .response
                    .rect;
                let time = ui.with_layout(egui::Layout::right_to_left(egui::Align::Center), |ui| ui.small(&timing));
                (text, time.inner.rect)
            });
            row.inner
        } else {
            // Too narrow for both on one line: the timing goes below, never under the message.
            let text = ui.vertical(|ui| message(ui)).response.rect;
            let time = ui.with_layout(egui::Layout::right_to_left(egui::Align::Min), |ui| ui.small(&timing));
            (text, time.inner.rect)
        };
        self.layout.status = Some((text, time));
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
        // No heading of its own: the blocks' titles say what they are, and at
        // 1280 × 720 its line is the wedge's.
        let beyond = beyond_physiology(&core.metrics());
        if !beyond.is_empty() {
            let color = crate::app::view::palette::error_text(ui.visuals().dark_mode);
            ui.add(
                egui::Label::new(
                    RichText::new("Beyond physiology: not a patient (!! marks the values)").strong().color(color),
                )
                .wrap(),
            );
        }
        let two_line = self.layout.readouts_two_line;
        let mut flagged = false;
        for (k, (title, rows)) in
            readout_blocks(&core, self.baseline.as_ref(), self.settings.pressure_unit).into_iter().enumerate()
        {
            ui.label(RichText::new(title).strong().underline());
            let (shown, folded): (Vec<Readout>, Vec<Readout>) =
                rows.iter().cloned().partition(|r| !FOLDED_READOUTS.contains(&r.key));
            readout_grid(ui, ("readouts", k), &shown, self.baseline.is_some(), two_line);
            if !folded.is_empty() {
                // Open at first on a tall screen, where everything fits.
                let tall = ui.ctx().content_rect().height() >= FOLD_BELOW_PT;
                let names: Vec<&str> = folded.iter().map(|r| r.label).collect();
                let marked = folded.iter().filter(|r| !r.flag().is_empty()).count();
                let title = if marked > 0 { format!("More ({marked} marked)") } else { "More".to_string() };
                egui::CollapsingHeader::new(title)
                    .id_salt(("readouts_more", k))
                    .default_open(tall)
                    .show(ui, |ui| {
                        readout_grid(ui, ("readouts_more_grid", k), &folded, self.baseline.is_some(), two_line)
                    })
                    .header_response
                    .on_hover_text(names.join(", "));
            }
            flagged |= rows.iter().any(|r| !r.flag().is_empty());
        }
        if flagged {
            ui.add(egui::Label::new("H / L: above / below a resting adult's range (hover a value for it)").wrap());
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
        // Manoeuvres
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
    }
}

/// The least width the status message keeps beside the timing \[points\];
/// narrower, the timing goes on its own line.
pub const MIN_STATUS_MESSAGE_PT: f32 = 260.0;

/// A screen at least this tall \[points\] opens the read-outs' "More" blocks.
pub const FOLD_BELOW_PT: f32 = 860.0;

/// Widest the help window is drawn \[points\] (text lines a reader follows).
pub const HELP_WIDTH_PT: f32 = 640.0;

/// The scenario menu's first entry: the model as it is.
fn plain_model_title(test_bed: bool) -> &'static str {
    if test_bed { "Test case (thesis)" } else { "Healthy" }
}

fn help(ui: &mut Ui, model: &str, scenario: &str) {
    ui.heading("Keyboard");
    // The keys in a column as wide as the widest, the descriptions wrapping
    // in the rest of the window's width.
    let keys = SHORTCUTS.iter().map(|s| s.1).chain(crate::app::view::a11y::NAVIGATION.iter().map(|n| n.0));
    let font = egui::TextStyle::Monospace.resolve(ui.style());
    let key_width = keys
        .map(|k| ui.ctx().fonts_mut(|f| f.layout_no_wrap(k.to_string(), font.clone(), Color32::WHITE).size().x))
        .fold(0.0, f32::max)
        + 8.0;
    let row = |ui: &mut Ui, key: &str, what: &str| {
        ui.horizontal_top(|ui| {
            let left = egui::Layout::left_to_right(egui::Align::Min);
            ui.allocate_ui_with_layout(egui::vec2(key_width, 0.0), left, |ui| {
                ui.set_min_width(key_width);
                ui.label(RichText::new(key).monospace().strong());
            });
            ui.add(egui::Label::new(what).wrap());
        });
    };
    for (_, key, what) in SHORTCUTS {
        row(ui, key, what);
    }
    ui.label(RichText::new("Without a mouse").strong());
    for (key, what) in crate::app::view::a11y::NAVIGATION {
        row(ui, key, what);
    }
    ui.label("Sliders: drag, or click the number to type a value. The small tick marks the scenario's value.");
    ui.label("Plots: drag to pan, scroll to zoom, double-click to reset.");
    ui.heading("Read-outs");
    for (term, meaning) in READOUT_HELP {
        ui.label(format!("{term}: {meaning}"));
    }
    ui.heading("Documentation");
    let (model_page, scenario_page) = doc_links(model, scenario);
    let link = |ui: &mut Ui, text: String, url: String| {
        ui.add(egui::Hyperlink::from_label_and_url(text, url).open_in_new_tab(true));
    };
    link(ui, format!("The {model} model: circuit, equations, parameters, sources"), model_page);
    if let Some(page) = scenario_page {
        link(ui, format!("The {scenario} scenario: physiology, changes, what to look for"), page);
    }
    link(ui, "All documentation".to_owned(), docs_url("README.md"));
}

/// The documentation of a model and a scenario, as the links the Help panel opens: the
/// model's page (`docs/models/NAME.md`; the models index for a model from a file) and the
/// scenario's entry in `docs/scenarios.md` (none for the model as it is, or a custom set).
pub fn doc_links(model: &str, scenario: &str) -> (String, Option<String>) {
    let model_page = if presets::MODEL_FILES.iter().any(|(name, _)| *name == model) {
        format!("models/{model}.md")
    } else {
        "models/README.md".to_owned()
    };
    let scenario_page =
        presets::SCENARIO_FILES.iter().any(|(name, _)| *name == scenario).then(|| format!("scenarios.md#{scenario}"));
    (docs_url(&model_page), scenario_page.map(|page| docs_url(&page)))
}

/// A page of `docs/` (with an optional `#heading`). The web build ships `docs/` and its
/// viewer `docs.html` beside the app (index.html copies them into `dist/`), so a link
/// relative to the page works wherever `dist/` is served; the desktop build opens the
/// Markdown file in the source tree it was built from.
fn docs_url(page: &str) -> String {
    if cfg!(target_arch = "wasm32") {
        format!("docs.html#{page}")
    } else {
        format!("file://{}/docs/{page}", env!("CARGO_MANIFEST_DIR"))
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
    ("BP, PA", "systolic/diastolic (mean), as a monitor shows them; hover a value for the range it left."),
    ("IVC, IVR", "isovolumic contraction and relaxation: both valves shut (the Wiggers diagram's shading)."),
];

#[cfg(test)]
mod doc_link_tests {
    // The Help panel's documentation links (`doc_links`, next to `help`).
    use super::doc_links;
    use crate::sim::presets;

    /// The page of the file a link names, in the source tree.
    fn file_of(url: &str) -> std::path::PathBuf {
        let path = url.strip_prefix("file://").unwrap_or(url);
        std::path::PathBuf::from(path.split('#').next().unwrap_or(path))
    }

    #[test]
    fn every_built_in_model_and_scenario_links_to_its_page() {
        let catalogue =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/scenarios.md")).unwrap_or_default();
        for model in presets::model_names() {
            let (page, none) = doc_links(model, presets::HEALTHY);
            assert!(page.ends_with(&format!("/docs/models/{model}.md")), "{model}: {page}");
            assert!(file_of(&page).is_file(), "{model}: no page {page}");
            assert_eq!(none, None, "the model as it is has no scenario entry");
        }
        for (scenario, _) in presets::SCENARIO_FILES {
            let (_, page) = doc_links("six", scenario);
            let page = page.unwrap_or_default();
            assert!(page.ends_with(&format!("/docs/scenarios.md#{scenario}")), "{scenario}: {page}");
            assert!(catalogue.contains(&format!("\n#### `{scenario}`\n")), "{scenario}: no entry in docs/scenarios.md");
        }
        let (page, none) = doc_links("my-own-model", "custom");
        assert!(page.ends_with("/docs/models/README.md") && file_of(&page).is_file(), "{page}");
        assert_eq!(none, None);
    }
}
