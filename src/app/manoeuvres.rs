//! Bedside manoeuvres in the app: a live vena cava occlusion whose
//! family of loops traces the ESPVR, and one-click afterload and inotrope
//! steps that pin the loop before them as the grey baseline.
//!
//! The occlusion is [`crate::sim::manoeuvre::Occlusion`] driven by the app's
//! own stepping ([`Core::advance`] calls the observer hooks around every step),
//! so the traces keep recording and the occlusion runs at the chosen speed,
//! pausing with the app. When its last beat ends the balloon is deflated (the
//! stressed volume set back), the loops stay on the PV plot until cleared.

use egui::{RichText, Ui};

use super::HaemoApp;
use super::commands::Command;
use super::compare::Baseline;
use super::core::Core;
use super::readouts::fmt;
use crate::sim::beat::BeatSummary;
use crate::sim::manoeuvre::{self, Occlusion, OcclusionParams, ParamStep};
use crate::sim::units::Unit;

/// Factor of the one-click afterload and inotrope steps.
pub const STEP_FACTOR: f64 = 1.5;
/// Parameter the afterload steps change.
pub const AFTERLOAD_PARAM: &str = "sys.resistance";

/// The manoeuvre state of a running core (gone with the core on a model or scenario change).
#[derive(Clone, Debug, Default)]
pub struct ManoeuvreState {
    /// The vena cava occlusion in progress.
    pub occlusion: Option<Occlusion>,
    /// Afterload/inotrope steps, newest last; "back" undoes the newest.
    pub steps: Vec<Vec<ParamStep>>,
}

impl Core {
    /// Why this model cannot run a vena cava occlusion (None: it can).
    pub fn occlusion_unavailable(&self) -> Option<&'static str> {
        if manoeuvre::left_ventricle_espvr(&self.sim).is_none() {
            Some(
                "needs a left ventricle with an ESPVR: this model has no ventricle (pick three, six, smith or smith-2004)",
            )
        } else if self.param("stressed_volume").is_none() {
            Some("needs a closed circulation with a stressed volume")
        } else {
            None
        }
    }

    /// Why this model has no afterload step (None: it has).
    pub fn afterload_unavailable(&self) -> Option<&'static str> {
        self.param(AFTERLOAD_PARAM).is_none().then_some("needs a systemic resistance: this model has none")
    }

    /// Why this model has no inotrope step (None: it has).
    pub fn inotrope_unavailable(&self) -> Option<&'static str> {
        self.param("lv.ees").is_none().then_some("needs a ventricle: this model has none")
    }

    /// Starts a vena cava occlusion at the next beat (−30 % stressed volume over 8 beats).
    pub fn start_occlusion(&mut self) -> Result<(), String> {
        if let Some(why) = self.occlusion_unavailable() {
            return Err(format!("vena cava occlusion {why}"));
        }
        if self.manoeuvre.occlusion.is_some() {
            return Err("a vena cava occlusion is already running".into());
        }
        let run = Occlusion::start(&self.sim, OcclusionParams::default()).map_err(|e| e.to_string())?;
        self.traces.family.begin(run.planned_beats() as usize);
        self.manoeuvre.occlusion = Some(run);
        self.info("vena cava occlusion: starting with the next beat");
        Ok(())
    }

    /// Runs a manoeuvre to its end at once (the scripting hook): `occlusion`
    /// returns the fit as JSON (`slope_mmhg_per_ml`, `model_ees_mmhg_per_ml`,
    /// `r_squared`, `intercept_ml`, `beats`); `cancel` and `clear` return `{}`.
    pub fn run_manoeuvre_json(&mut self, name: &str) -> Result<String, String> {
        match name {
            "occlusion" => {
                self.start_occlusion()?;
                let planned = self.manoeuvre.occlusion.as_ref().map_or(0, |o| o.planned_beats());
                // One beat to reach the ramp's start, then one per beat of the ramp.
                for _ in 0..planned + 2 {
                    if self.manoeuvre.occlusion.is_none() {
                        break;
                    }
                    self.step_beat()?;
                }
                if self.cancel_occlusion() {
                    return Err("vena cava occlusion did not finish".into());
                }
                let family = &self.traces.family;
                let Some(fit) = &family.fit else {
                    return Err(self.status.as_ref().map_or_else(|| "no ESPVR fit".into(), |s| s.text.clone()));
                };
                Ok(serde_json::json!({
                    "slope_mmhg_per_ml": fit.slope_mmhg_per_ml,
                    "model_ees_mmhg_per_ml": fit.model_ees_mmhg_per_ml,
                    "r_squared": fit.r_squared,
                    "intercept_ml": fit.intercept_ml,
                    "beats": family.loops.len(),
                })
                .to_string())
            }
            "cancel" => {
                self.cancel_occlusion();
                Ok("{}".into())
            }
            "clear" => {
                self.traces.family.clear();
                Ok("{}".into())
            }
            other => Err(format!("unknown manoeuvre \"{other}\" (occlusion, cancel or clear)")),
        }
    }

    /// Stops an occlusion in progress, deflates the balloon and forgets its
    /// loops; returns whether one was running.
    pub fn cancel_occlusion(&mut self) -> bool {
        let Some(run) = self.manoeuvre.occlusion.take() else { return false };
        // Restoring a value that ran before cannot fail; if it did, the status says so.
        if let Err(e) = run.release(&mut self.sim) {
            self.error(format!("could not restore the stressed volume: {e}"));
        }
        self.traces.family.clear();
        true
    }

    /// Before each step: the occlusion ramp.
    pub(super) fn occlusion_before_step(&mut self) {
        let Some(run) = self.manoeuvre.occlusion.as_mut() else { return };
        if let Err(e) = run.before_step(&mut self.sim) {
            self.cancel_occlusion();
            self.error(format!("vena cava occlusion stopped: {e}"));
        }
    }

    /// After each (healthy) step: the occlusion keeps samples and beats; the
    /// loops, end-systolic points and, at the end, the fit go to the plot.
    pub(super) fn occlusion_after_step(&mut self, finished: Option<&BeatSummary>) {
        let Some(run) = self.manoeuvre.occlusion.as_mut() else { return };
        let kept = run.beats().len();
        let done = match run.after_step(&self.sim, finished) {
            Ok(done) => done,
            Err(e) => {
                self.cancel_occlusion();
                return self.error(format!("vena cava occlusion stopped: {e}"));
            }
        };
        if run.beats().len() == kept {
            return;
        }
        let family = &mut self.traces.family;
        if let Some(beat) = run.beats().last() {
            family.push_loop(&beat.samples);
        }
        let fit = (run.beats().len() >= 2).then(|| run.fit());
        if let Some(Ok(fit)) = &fit {
            family.set_es_points(fit.beats.iter().map(|b| (b.es_volume, b.es_pressure)));
        }
        let stressed = run.beats().last().map(|b| b.stressed_volume_ml);
        let progress = format!("vena cava occlusion: beat {} of {}", run.beats().len(), run.planned_beats());
        if !done {
            return self.info(format!("{progress} · stressed volume {} ml", fmt(stressed)));
        }
        let Some(run) = self.manoeuvre.occlusion.take() else { return };
        let released = run.release(&mut self.sim);
        match (fit, released) {
            (Some(Ok(fit)), Ok(())) => {
                self.traces.family.set_fit(fit.slope, fit.intercept_ml, fit.r_squared, fit.model_ees);
                let text = self.traces.family.fit.as_ref().map(fit_text).unwrap_or_default();
                self.info(format!("{text} · balloon deflated"));
            }
            (Some(Err(e)), _) => self.error(format!("vena cava occlusion: no ESPVR fit ({e})")),
            (None, _) => self.error("vena cava occlusion: too few beats for a fit"),
            (_, Err(e)) => self.error(format!("could not restore the stressed volume: {e}")),
        }
    }
}

/// `ESPVR slope (fit) 0.750 mmHg/ml · model Ees 0.750 mmHg/ml · r² 1.000`.
pub fn fit_text(fit: &super::traces::FamilyFit) -> String {
    let unit = Unit::Elastance.symbol();
    let model = fit.model_ees_mmhg_per_ml.map_or(String::new(), |e| format!(" · model Ees {e:.3} {unit}"));
    format!("ESPVR slope (fit) {:.3} {unit}{model} · r² {:.4}", fit.slope_mmhg_per_ml, fit.r_squared)
}

impl HaemoApp {
    /// Applies a manoeuvre command (see the manoeuvre commands of [`Command`]).
    pub(super) fn apply_manoeuvre(&mut self, command: Command) {
        let Ok(mut core) = self.core.try_borrow_mut() else { return };
        match command {
            Command::StartOcclusion => {
                if let Err(e) = core.start_occlusion() {
                    core.error(e);
                }
            }
            Command::CancelOcclusion => {
                let was_running = core.cancel_occlusion();
                if was_running {
                    core.info("vena cava occlusion cancelled; stressed volume restored");
                }
            }
            Command::ClearLoopFamily => core.traces.family.clear(),
            Command::AfterloadStep(factor) | Command::Inotrope(factor) => {
                let afterload = matches!(command, Command::AfterloadStep(_));
                let why = if afterload { core.afterload_unavailable() } else { core.inotrope_unavailable() };
                if let Some(why) = why {
                    return core.error(format!("{} {why}", if afterload { "afterload step" } else { "inotrope" }));
                }
                if !(factor.is_finite() && factor > 0.0) {
                    return core.error(format!("step factor {factor} must be a positive number"));
                }
                let Some(baseline) = Baseline::capture(&core) else {
                    return core.error("no complete beat yet to pin: let one beat run first");
                };
                let steps = if afterload {
                    manoeuvre::afterload_step(&mut core.sim, factor).map(|s| vec![s])
                } else {
                    manoeuvre::inotrope_ventricles(&mut core.sim, factor)
                };
                match steps {
                    Ok(steps) => {
                        let text = steps_text(&steps);
                        core.manoeuvre.steps.push(steps);
                        core.info(format!("{text}; the loop before is pinned in grey"));
                        drop(core);
                        self.baseline = Some(baseline);
                    }
                    Err(e) => core.error(e.to_string()),
                }
            }
            Command::UndoStep => match core.manoeuvre.steps.pop() {
                Some(steps) => {
                    let undone = steps.iter().rev().try_for_each(|s| s.undo(&mut core.sim));
                    match undone {
                        Ok(()) => core.info(format!("back: {}", undo_text(&steps))),
                        Err(e) => core.error(e.to_string()),
                    }
                }
                None => core.error("no step to go back from"),
            },
            _ => {}
        }
    }

    /// The "Manoeuvres" section of the side panel.
    pub(super) fn manoeuvre_panel(&mut self, ui: &mut Ui) {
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

fn steps_text(steps: &[ParamStep]) -> String {
    let parts: Vec<String> = steps
        .iter()
        .map(|s| {
            let unit = param_unit(&s.path);
            format!("{} {} -> {}", s.path, fmt(Some(s.before)), value_text(s.after, unit))
        })
        .collect();
    parts.join(", ")
}

fn undo_text(steps: &[ParamStep]) -> String {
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
