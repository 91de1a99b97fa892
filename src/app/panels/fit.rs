//! The "Fit to patient" panel: the form, Fit / Cancel, the result table (the
//! fit's state is [`crate::app::state::fit`], the fit runs in the app's frames).

use egui::{RichText, Ui};

use crate::app::commands::Command;
use crate::app::state::fit::{parse_form, shown_unit, to_shown, verdict_word};
use crate::app::view::Pieces;
use crate::sim::fit::{CLINICAL_INPUTS, TARGETS};

impl Pieces<'_> {
    /// The "Fit to patient" panel.
    pub(crate) fn fit_panel(&mut self, ui: &mut Ui) {
        let mut queue = Vec::new();
        let fitting = self.is_fitting();
        egui::CollapsingHeader::new(RichText::new("Fit to patient").strong()).default_open(false).show(ui, |ui| {
            ui.label("Type the measurements you have; Fit adjusts the model until its steady state shows them.");
            egui::Grid::new("fit-form").num_columns(3).striped(true).show(ui, |ui| {
                for (kind, text) in TARGETS.iter().zip(self.fit.form.fields.iter_mut()) {
                    let unit = shown_unit(kind);
                    ui.label(kind.label).on_hover_text(format!(
                        "{} — range {}–{} {unit}",
                        kind.key,
                        to_shown(kind.key, kind.min),
                        to_shown(kind.key, kind.max)
                    ));
                    ui.add_enabled(
                        !fitting,
                        egui::TextEdit::singleline(text).desired_width(56.0).id_salt(("fit", kind.key)),
                    );
                    ui.label(unit);
                    ui.end_row();
                }
            });
            ui.label("Or as the clinic writes them (converted as stated):");
            egui::Grid::new("fit-clinical").num_columns(3).striped(true).show(ui, |ui| {
                for (kind, text) in CLINICAL_INPUTS.iter().zip(self.fit.form.clinical.iter_mut()) {
                    ui.label(kind.label)
                        .on_hover_text(format!("{} — range {}–{} {}", kind.key, kind.min, kind.max, kind.unit));
                    ui.add_enabled(
                        !fitting,
                        egui::TextEdit::singleline(text).desired_width(56.0).id_salt(("fit-clinical", kind.key)),
                    );
                    ui.label(kind.unit);
                    ui.end_row();
                }
            });
            ui.horizontal_wrapped(|ui| {
                if fitting {
                    if ui.button("Cancel fit").clicked() {
                        queue.push(Command::CancelFit);
                    }
                } else if ui
                    .button("Fit")
                    .on_hover_text("adjust the model's parameters to these measurements")
                    .clicked()
                {
                    match parse_form(&self.fit.form) {
                        Ok(targets) => queue.push(Command::StartFit(targets)),
                        Err(e) => queue.push(Command::ShowError(e)),
                    }
                }
                if self.fit.result.is_some()
                    && !fitting
                    && ui
                        .button("Pin as baseline")
                        .on_hover_text("keep the fitted patient as the grey baseline")
                        .clicked()
                {
                    queue.push(Command::PinBaseline);
                }
            });
            if let Some(result) = &self.fit.result {
                ui.label(RichText::new(format!("Fit {}", verdict_word(result.verdict))).strong());
                egui::Grid::new("fit-result").num_columns(4).striped(true).show(ui, |ui| {
                    ui.label(RichText::new("target").strong());
                    ui.label(RichText::new("measured").strong());
                    ui.label(RichText::new("fitted").strong());
                    ui.label(RichText::new("error").strong());
                    ui.end_row();
                    for t in &result.targets {
                        let kind = TARGETS.iter().find(|k| k.key == t.key);
                        let unit = kind.map_or("", shown_unit);
                        ui.label(kind.map_or(t.key.as_str(), |k| k.label));
                        ui.label(format!("{:.3} {unit}", to_shown(&t.key, t.target)));
                        ui.label(format!("{:.3} {unit}", to_shown(&t.key, t.achieved)));
                        ui.label(format!("{:+.2} %", 100.0 * t.rel_error));
                        ui.end_row();
                    }
                });
                ui.label(RichText::new("Fitted parameters").strong());
                egui::Grid::new("fit-params").num_columns(3).striped(true).show(ui, |ui| {
                    for h in ["parameter", "fitted ± 1 SD", "range"] {
                        ui.label(RichText::new(h).strong());
                    }
                    ui.end_row();
                    for p in &result.params {
                        let unit = p.unit.symbol();
                        let prior = p.prior.as_ref().map_or_else(String::new, |q| format!("\nprior: {}", q.basis));
                        ui.label(&p.path).on_hover_text(format!(
                            "driven by: {}{prior}",
                            drivers_text(&p.drivers, p.prior_share, result.priors)
                        ));
                        let sd = p.sd.map_or_else(String::new, |sd| format!(" ± {sd:.3}"));
                        ui.label(format!("{:.4}{sd} {unit}", p.value))
                            .on_hover_text(format!("started at {:.4} {unit}", p.initial));
                        let bound = p.at_bound.map_or(String::new(), |b| format!(" (at {b})"));
                        ui.label(format!("{:.3}–{:.3}{bound}", p.range.0, p.range.1));
                        ui.end_row();
                    }
                });
                if !result.limits.is_empty() {
                    ui.label(RichText::new("What limited the fit").strong());
                    for l in &result.limits {
                        ui.label(format!("• {}", l.advice));
                    }
                }
                ui.label(&result.message);
            }
        });
        for c in queue {
            self.push(c);
        }
    }
}

/// "ef 62 %, edv_ml 20 %, prior 18 %": who sets a parameter.
fn drivers_text(drivers: &[(String, f64)], prior_share: f64, priors: bool) -> String {
    let mut parts: Vec<String> = drivers.iter().map(|(k, s)| format!("{k} {:.0} %", 100.0 * s)).collect();
    if priors && prior_share >= 0.05 {
        parts.push(format!("prior {:.0} %", 100.0 * prior_share));
    }
    if parts.is_empty() { "—".into() } else { parts.join(", ") }
}
