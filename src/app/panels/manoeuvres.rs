//! The Manoeuvres panel: occlusion, afterload and inotrope steps, their undo
//! (the manoeuvres' state is [`crate::app::state::manoeuvre`]).

use egui::{RichText, Ui};

use crate::app::commands::Command;
use crate::app::state::manoeuvre::{STEP_FACTOR, fit_text};
use crate::app::state::readouts::fmt;
use crate::app::view::Pieces;
use crate::sim::manoeuvre::ParamStep;
use crate::sim::units::Unit;

impl Pieces<'_> {
    /// The "Manoeuvres" section of the side panel.
    pub(crate) fn manoeuvre_panel(&mut self, ui: &mut Ui) {
        let Ok(core) = self.core.try_borrow() else { return };
        let mut queue = Vec::new();
        egui::CollapsingHeader::new(RichText::new("Manoeuvres").strong()).default_open(true).show(ui, |ui| {
            ui.horizontal_wrapped(|ui| {
                if let Some(run) = &core.manoeuvre.occlusion {
                    let text = if run.is_ramping() {
                        format!("occlusion: beat {} of {}", run.beats().len() + 1, run.planned_beats())
                    } else {
                        "occlusion: waiting for the next beat".to_string()
                    };
                    ui.label(RichText::new(text).strong());
                    if ui.button("Cancel").on_hover_text("stop and deflate the balloon").clicked() {
                        queue.push(Command::CancelOcclusion);
                    }
                } else {
                    let why = core.occlusion_unavailable();
                    let r = ui.add_enabled(why.is_none(), egui::Button::new("Vena cava occlusion"));
                    let r = match why {
                        Some(why) => r.on_disabled_hover_text(format!("Vena cava occlusion {why}")),
                        None => r.on_hover_text(
                            "Preload reduction: a balloon in the inferior vena cava lowers the stressed volume \
                             by 30 % over 8 beats. Every beat's loop is kept; a line through the end-systolic \
                             points is the measured ESPVR. The balloon is deflated afterwards.",
                        ),
                    };
                    if r.clicked() {
                        queue.push(Command::StartOcclusion);
                    }
                }
                if !core.traces.family.is_empty()
                    && ui.button("Clear loops").on_hover_text("remove the occlusion's loops from the PV plot").clicked()
                {
                    queue.push(Command::ClearLoopFamily);
                }
            });
            if let Some(fit) = &core.traces.family.fit {
                ui.label(RichText::new(fit_text(fit)).strong());
            }
            ui.horizontal_wrapped(|ui| {
                let after = core.afterload_unavailable();
                let ino = core.inotrope_unavailable();
                let two = core.param("rv.ees").is_some();
                let buttons = [
                    (
                        format!("Afterload ×{STEP_FACTOR}"),
                        after,
                        format!("systemic resistance × {STEP_FACTOR}; the current loop is pinned in grey first"),
                        Command::AfterloadStep(STEP_FACTOR),
                    ),
                    (
                        format!("Afterload ÷{STEP_FACTOR}"),
                        after,
                        format!("systemic resistance ÷ {STEP_FACTOR}; the current loop is pinned in grey first"),
                        Command::AfterloadStep(1.0 / STEP_FACTOR),
                    ),
                    (
                        format!("Inotrope ×{STEP_FACTOR}"),
                        ino,
                        if two {
                            format!("Ees of both ventricles (LV and RV free walls) × {STEP_FACTOR}; the current loop is pinned first")
                        } else {
                            format!("left-ventricular Ees × {STEP_FACTOR}; the current loop is pinned first")
                        },
                        Command::Inotrope(STEP_FACTOR),
                    ),
                ];
                for (label, why, tip, command) in buttons {
                    let r = ui.add_enabled(why.is_none(), egui::Button::new(label));
                    let r = match why {
                        Some(why) => r.on_disabled_hover_text(why),
                        None => r.on_hover_text(tip),
                    };
                    if r.clicked() {
                        queue.push(command);
                    }
                }
                let last = core.manoeuvre.steps.last();
                let r = ui.add_enabled(last.is_some(), egui::Button::new("Back"));
                let r = match last {
                    Some(steps) => r.on_hover_text(format!("undo the last step: {}", undo_text(steps))),
                    None => r.on_disabled_hover_text("no step to undo (Reset restores the scenario)"),
                };
                if r.clicked() {
                    queue.push(Command::UndoStep);
                }
            });
            if let Some(steps) = core.manoeuvre.steps.last() {
                ui.small(format!("last step: {}", steps_text(steps)));
            }
        });
        drop(core);
        self.queue.extend(queue);
    }
}

fn value_text(v: f64, unit: &str) -> String {
    format!("{} {unit}", fmt(Some(v)))
}

pub(crate) fn steps_text(steps: &[ParamStep]) -> String {
    let parts: Vec<String> = steps
        .iter()
        .map(|s| {
            let unit = param_unit(&s.path);
            format!("{} {} -> {}", s.path, fmt(Some(s.before)), value_text(s.after, unit))
        })
        .collect();
    parts.join(", ")
}

pub(crate) fn undo_text(steps: &[ParamStep]) -> String {
    let parts: Vec<String> =
        steps.iter().map(|s| format!("{} back to {}", s.path, value_text(s.before, param_unit(&s.path)))).collect();
    parts.join(", ")
}

fn param_unit(path: &str) -> &'static str {
    if path.ends_with(".ees") {
        Unit::Elastance.symbol()
    } else if path.ends_with(".resistance") {
        Unit::Resistance.symbol()
    } else {
        ""
    }
}
