//! Embed mode's screen (a title line, the sliders and read-outs asked for, the
//! plots) and the Share menu's embed-code part; the view itself is
//! [`crate::app::state::embed::View`].

use egui::{RichText, Ui};

use crate::app::commands::Command;
use crate::app::state::core::CUSTOM;
use crate::app::state::embed::{Controls, Plots, record_drawn};
use crate::app::state::text::plain;
use crate::app::view::Pieces;
use crate::app::view::pieces::Layout;
use crate::app::view::widgets::{ParamGroup, param_rows};

impl Pieces<'_> {
    /// The "Embed code" part of the Share / export menu: the view's choices,
    /// the button, and the last snippet to select and copy by hand.
    pub(crate) fn embed_menu(&mut self, ui: &mut Ui) {
        ui.label(RichText::new("Embed in a slide or page").strong());
        let mut view = self.embed_choice.view.clone();
        ui.horizontal(|ui| {
            ui.label("plots");
            for p in Plots::ALL {
                if ui.selectable_label(view.plots == p, p.title()).clicked() {
                    view.plots = p;
                }
            }
        });
        ui.horizontal(|ui| {
            let mut sliders = view.controls == Controls::All;
            if ui.checkbox(&mut sliders, "sliders").changed() {
                view.controls = if sliders { Controls::All } else { Controls::None };
            }
            ui.checkbox(&mut view.readouts, "read-outs");
            let mut paused = view.paused == Some(true);
            if ui.checkbox(&mut paused, "paused").changed() {
                view.paused = paused.then_some(true);
            }
        });
        // The embed follows the app's theme, speed and presenter zoom.
        view.dark = self.settings.dark.then_some(true);
        view.speed = (self.settings.speed != 1.0).then_some(self.settings.speed);
        view.zoom = self.view.zoom.or(self.settings.presenter.then_some(1.5));
        self.embed_choice.view = view.clone();
        if ui.button("Embed code").on_hover_text("copy the <iframe> snippet of this view").clicked() {
            self.queue.push(Command::CopyEmbedCode(view));
        }
        if !self.embed_choice.snippet.is_empty() {
            let mut text = self.embed_choice.snippet.clone();
            ui.add(egui::TextEdit::multiline(&mut text).desired_rows(3).desired_width(280.0).interactive(true));
        }
    }

    /// Draws the embedded view: a title line with "open in HaemoLab", the
    /// sliders asked for, the read-outs if asked, and the plots.
    pub fn draw_embed(&mut self, ui: &mut Ui) {
        *self.layout = Layout::default();
        let view = self.view.clone();
        if view.chrome {
            egui::Panel::top("top").show(ui, |ui| self.top_bar(ui));
        } else {
            egui::Panel::top("embed_title").show(ui, |ui| self.embed_title(ui));
        }
        let mut drawn: Vec<&'static str> = Vec::new();
        let mut controls: Vec<String> = Vec::new();
        if view.controls != Controls::None {
            let rows = match self.core.try_borrow() {
                Ok(c) => param_rows(&c),
                Err(_) => return,
            };
            let rows: Vec<_> = match view.named_controls() {
                Some(names) => names.iter().filter_map(|n| rows.iter().find(|r| &r.desc.path == n)).cloned().collect(),
                None => rows.into_iter().filter(|r| r.group != ParamGroup::Reflex).collect(),
            };
            controls = rows.iter().map(|r| r.desc.path.clone()).collect();
            let width = ui.available_width();
            let left = egui::Panel::left("embed_controls")
                .default_size(280.0)
                .size_range(180.0..=(width * 0.35).max(180.0))
                .show(ui, |ui| {
                    egui::ScrollArea::vertical().show(ui, |ui| {
                        if rows.is_empty() {
                            ui.label("none of the link's sliders exists in this model");
                        }
                        self.param_list(ui, rows.iter(), None);
                    });
                });
            self.layout.panels.push(("controls", left.response.rect));
            drawn.push("controls");
        }
        if view.readouts {
            let right = egui::Panel::right("embed_readouts").default_size(260.0).show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| self.embed_readouts(ui));
            });
            self.layout.panels.push(("readouts", right.response.rect));
            drawn.push("readouts");
        }
        let central = egui::CentralPanel::default().show(ui, |ui| {
            if view.plots == Plots::Trend {
                let has_trend = self.core.try_borrow().is_ok_and(|c| c.sim.network().has_controllers());
                if has_trend {
                    let height = ui.available_height() - 40.0;
                    self.trend_strip(ui, height.max(80.0));
                } else {
                    ui.label("This model has no reflex control: no trend to show.");
                }
            } else {
                self.plots(ui);
            }
        });
        self.layout.panels.push(("central", central.response.rect));
        let (pv, wiggers) = view.plots.shows();
        if pv {
            drawn.push("pv");
        }
        if wiggers {
            drawn.push("wiggers");
        }
        if view.plots == Plots::Trend {
            drawn.push("trend");
        }
        let json = serde_json::json!({
            "embed": view.embed,
            "plots": view.plots.key(),
            "controls": controls,
            "readouts": view.readouts,
            "panels": drawn,
        })
        .to_string();
        record_drawn(json);
    }

    /// One line: the scenario's title, an error if there is one, and the link
    /// to the full app (a new tab: the slide stays where it is).
    fn embed_title(&mut self, ui: &mut Ui) {
        let (model, scenario, status) = match self.core.try_borrow() {
            Ok(c) => (c.model.clone(), c.scenario.clone(), c.status.clone()),
            Err(_) => return,
        };
        let title = self.scenarios(&model).iter().find(|s| s.name == scenario).map_or_else(
            || if scenario == CUSTOM { "custom".to_string() } else { scenario.clone() },
            |s| plain(&s.title),
        );
        let url = format!("{}{}", crate::app::view::platform::page_url(), self.scenario_fragment());
        ui.horizontal(|ui| {
            ui.label(RichText::new(format!("{model} · {title}")).strong());
            if let Some(s) = status.filter(|s| s.error) {
                ui.label(RichText::new(format!("Error: {}", s.text)).color(ui.visuals().error_fg_color));
            }
            ui.with_layout(egui::Layout::right_to_left(egui::Align::Center), |ui| {
                let link = ui.link("open in HaemoLab").on_hover_text("the full app on this scenario, in a new tab");
                if link.clicked() {
                    ui.ctx().open_url(egui::OpenUrl::new_tab(url));
                }
                let play = if self.settings.playing { "Pause" } else { "Play" };
                if ui.small_button(play).clicked() {
                    self.queue.push(Command::TogglePlay);
                }
            });
        });
    }

    fn embed_readouts(&mut self, ui: &mut Ui) {
        let Ok(core) = self.core.try_borrow() else { return };
        let blocks =
            crate::app::state::readouts::readout_blocks(&core, self.baseline.as_ref(), self.settings.pressure_unit);
        for (k, (title, rows)) in blocks.into_iter().enumerate() {
            ui.label(RichText::new(title).strong().underline());
            crate::app::view::widgets::readout_grid(ui, ("embed_readouts", k), &rows, self.baseline.is_some(), true);
        }
    }
}
