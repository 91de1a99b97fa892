//! Bedside manoeuvres in the app (issue 5): a live vena cava occlusion whose
//! family of loops traces the ESPVR, and one-click afterload and inotrope
//! steps that pin the loop before them as the grey baseline.
//!
//! The occlusion is [`crate::sim::manoeuvre::Occlusion`] driven by the app's
//! own stepping ([`Core::advance`] calls the observer hooks around every step),
//! so the traces keep recording and the occlusion runs at the chosen speed,
//! pausing with the app. When its last beat ends the balloon is deflated (the
//! stressed volume set back), the loops stay on the PV plot until cleared.

use super::core::Core;
pub use super::core::ManoeuvreState;
use super::readouts::fmt;
use crate::sim::beat::BeatSummary;
use crate::sim::manoeuvre::{self, Occlusion, OcclusionParams};
use crate::sim::units::Unit;

/// Factor of the one-click afterload and inotrope steps.
pub const STEP_FACTOR: f64 = 1.5;
/// Parameter the afterload steps change.
pub const AFTERLOAD_PARAM: &str = "sys.resistance";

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
