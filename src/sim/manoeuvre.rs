//! Bedside manoeuvres on a running [`Simulation`]: preload reduction (vena
//! cava occlusion) with an ESPVR fit, an afterload step and an inotrope.
//!
//! Pure: the caller owns time and the simulation; nothing here reads a clock.
//!
//! **Vena cava occlusion.** The stressed volume is ramped down linearly
//! (updated every [`RAMP_UPDATE_S`]), by `reduction` × its starting value over
//! `beats` beats (a balloon slowly inflated in the inferior vena cava: venous
//! return falls, each loop is smaller and further left). Every beat's (V, P)
//! loop is kept, decimated, and one end-systolic point is taken per beat; a
//! least-squares line through those points is the measured ESPVR,
//! P = slope·(V − intercept), whose slope estimates Ees and whose volume-axis
//! intercept estimates Vd.
//!
//! **Which point is "end-systolic" (design decision).** The default
//! [`EndSystole::MaxElastance`] is Suga–Sagawa's: the instant of the beat at
//! which P/(V − Vd) is largest, with Vd found iteratively (start from the
//! first fit's intercept, pick each beat's maximum-elastance point, refit,
//! repeat until Vd stops moving). In a time-varying-elastance ventricle with
//! peak activation e = 1 these points lie on Ees·(V − Vd) exactly, whatever
//! the loading, so the fit recovers the model's Ees. The alternative
//! [`EndSystole::ValveClosure`] takes the beat summary's (ESV, Pes): the
//! smallest volume and the pressure when the outflow valve closes. With the
//! Gaussian driver the valve closes after peak activation, on the falling
//! limb of e(t), and not at the instant of minimum volume, so that slope is
//! biased (lower than Ees in the thesis's models); it is offered because it
//! is what a clinician reading an echo or a conductance catheter would
//! often take.

use super::beat::BeatSummary;
use super::elements::{CompartmentLaw, ControllerLaw};
use super::network::Network;
use super::simulation::{SimError, Simulation};

/// How the end-systolic point of each beat is chosen.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum EndSystole {
    /// The point of maximal P/(V − Vd) in the beat, Vd iterated (Suga–Sagawa).
    #[default]
    MaxElastance,
    /// (ESV, pressure at outflow-valve closure) from the beat summary.
    ValveClosure,
}

/// Settings of a vena cava occlusion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OcclusionParams {
    /// Fraction of the starting stressed volume removed by the end of the ramp (0.3 = −30 %).
    pub reduction: f64,
    /// Beats over which the ramp runs; one loop is kept per beat.
    pub beats: u32,
    /// Spacing of the kept loop samples \[s\] (the fit uses every step).
    pub sample_interval_s: f64,
    /// Definition of each beat's end-systolic point.
    pub end_systole: EndSystole,
}

impl Default for OcclusionParams {
    fn default() -> Self {
        Self { reduction: 0.3, beats: 8, sample_interval_s: 1e-3, end_systole: EndSystole::MaxElastance }
    }
}

/// One beat of the occlusion: its loop and its end-systolic point.
#[derive(Clone, Debug, PartialEq)]
pub struct OcclusionBeat {
    /// Left-ventricular (volume \[ml\], pressure \[mmHg\]) samples, every `sample_interval_s`.
    pub samples: Vec<(f64, f64)>,
    /// End-systolic volume \[ml\] by the chosen definition.
    pub es_volume: f64,
    /// End-systolic pressure \[mmHg\] by the chosen definition.
    pub es_pressure: f64,
    /// Stressed volume at the beat's end \[ml\].
    pub stressed_volume_ml: f64,
    /// The beat's read-outs.
    pub summary: BeatSummary,
}

/// A least-squares ESPVR through the end-systolic points of an occlusion.
#[derive(Clone, Debug, PartialEq)]
pub struct EspvrFit {
    /// Slope \[mmHg/ml\] (≈ Ees).
    pub slope: f64,
    /// Volume-axis intercept \[ml\] (≈ Vd).
    pub intercept_ml: f64,
    /// Coefficient of determination of the line.
    pub r_squared: f64,
    /// The model's Ees \[mmHg/ml\] at the start, for comparison (None if the left ventricle is not a chamber).
    pub model_ees: Option<f64>,
    /// The model's Vd \[ml\] at the start.
    pub model_vd: Option<f64>,
    /// Stressed volume before the occlusion \[ml\]: set it back to release the occlusion.
    pub baseline_stressed_volume_ml: f64,
    /// The definition used.
    pub end_systole: EndSystole,
    /// Every beat of the ramp, in order.
    pub beats: Vec<OcclusionBeat>,
}

/// Straight line y = a + b·x fitted by least squares: (slope b, y-intercept a, r²).
pub fn least_squares(points: &[(f64, f64)]) -> Option<(f64, f64, f64)> {
    let n = points.len() as f64;
    if points.len() < 2 {
        return None;
    }
    let (sx, sy) = points.iter().fold((0.0, 0.0), |(a, b), (x, y)| (a + x, b + y));
    let (mx, my) = (sx / n, sy / n);
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for (x, y) in points {
        sxx += (x - mx) * (x - mx);
        sxy += (x - mx) * (y - my);
        syy += (y - my) * (y - my);
    }
    if sxx.is_nan() || sxx <= 0.0 {
        return None;
    }
    let slope = sxy / sxx;
    let intercept = my - slope * mx;
    let r_squared = if syy > 0.0 { (sxy * sxy) / (sxx * syy) } else { 1.0 };
    Some((slope, intercept, r_squared))
}

/// The left ventricle's (Ees, Vd), if it is a time-varying elastance chamber.
pub fn left_ventricle_espvr(sim: &Simulation) -> Option<(f64, f64)> {
    let lv = sim.network().roles().left?.ventricle;
    match &sim.network().compartment_laws()[lv] {
        CompartmentLaw::Chamber(c) => Some((c.ees, c.vd)),
        _ => None,
    }
}

/// How often the occlusion ramp updates the stressed volume \[s\]: a staircase
/// of 0.1 ms–1 ms treads is indistinguishable from a linear ramp, and setting a
/// parameter every 0.1 ms step would cost more than the step itself.
pub const RAMP_UPDATE_S: f64 = 1e-3;

fn no_fit(reason: &str) -> SimError {
    SimError::Model(super::netlist::ModelError::new("vena cava occlusion", reason))
}

/// Ramps the stressed volume down over `params.beats` beats, keeping every
/// beat's loop, and fits the ESPVR through the end-systolic points.
///
/// Starts at the next beat boundary (the rest of the current beat is run
/// first). The stressed volume is left reduced: set `stressed_volume` back
/// to [`EspvrFit::baseline_stressed_volume_ml`] to release the occlusion.
/// Runs to completion; [`Occlusion`] does the same a slice at a time.
pub fn vena_cava_occlusion(sim: &mut Simulation, params: OcclusionParams) -> Result<EspvrFit, SimError> {
    let mut run = Occlusion::start(sim, params)?;
    while !run.advance(sim, usize::MAX)? {}
    run.fit()
}

/// A vena cava occlusion in progress, advanced a slice of steps at a time
/// (an app can call [`Occlusion::advance`] once per frame and draw
/// [`Occlusion::beats`] as the loops appear).
#[derive(Clone, Debug)]
pub struct Occlusion {
    params: OcclusionParams,
    lv: usize,
    model_espvr: Option<(f64, f64)>,
    /// The parameter the balloon lowers ([`occlusion_volume_param`]).
    volume_param: &'static str,
    /// Its value before the occlusion \[ml\].
    baseline: f64,
    /// Volume the ramp removes by its end \[ml\]: `reduction` × the stressed volume at the start.
    removed_ml: f64,
    /// Start of the ramp (None while waiting for a beat boundary).
    t0: Option<f64>,
    ramp_duration: f64,
    next_keep: f64,
    next_ramp: f64,
    beats: Vec<OcclusionBeat>,
    full: Vec<Vec<(f64, f64)>>,
    current_full: Vec<(f64, f64)>,
    current_kept: Vec<(f64, f64)>,
}

impl Occlusion {
    /// Checks the settings and the model; takes no step.
    pub fn start(sim: &Simulation, params: OcclusionParams) -> Result<Self, SimError> {
        if !(params.reduction > 0.0 && params.reduction < 1.0) {
            return Err(no_fit("the reduction must be a fraction in (0, 1)"));
        }
        if params.beats < 2 {
            return Err(no_fit("at least two beats are needed for a line"));
        }
        if !(params.sample_interval_s > 0.0 && params.sample_interval_s.is_finite()) {
            return Err(no_fit("the sample interval must be positive"));
        }
        let Some(lv) = sim.network().roles().left.map(|s| s.ventricle) else {
            return Err(no_fit("the model has no ventricle"));
        };
        let Some(volume_param) = occlusion_volume_param(sim.network()) else {
            return Err(no_fit("the model has neither a stressed nor a total blood volume to lower"));
        };
        let baseline = sim.network().param(volume_param)?;
        let removed_ml = params.reduction * sim.network().stressed_volume(sim.state());
        if !(removed_ml > 0.0 && removed_ml.is_finite()) {
            return Err(no_fit("the stressed volume is not positive"));
        }
        Ok(Self {
            params,
            lv,
            model_espvr: left_ventricle_espvr(sim),
            volume_param,
            baseline,
            removed_ml,
            t0: None,
            ramp_duration: f64::from(params.beats) * 60.0 / sim.network().heart_rate_bpm(),
            next_keep: 0.0,
            next_ramp: 0.0,
            beats: Vec::with_capacity(params.beats as usize),
            full: Vec::with_capacity(params.beats as usize),
            current_full: Vec::new(),
            current_kept: Vec::new(),
        })
    }

    /// The beats completed so far.
    pub fn beats(&self) -> &[OcclusionBeat] {
        &self.beats
    }

    /// Whether every beat of the ramp is done.
    pub fn is_done(&self) -> bool {
        self.beats.len() >= self.params.beats as usize
    }

    /// Takes up to `max_steps` steps; returns whether the ramp is done.
    ///
    /// The same as calling [`Self::before_step`], [`Simulation::step`] and
    /// [`Self::after_step`] in a loop: a caller that steps the simulation
    /// itself (the app, which records traces after every step) uses those two.
    pub fn advance(&mut self, sim: &mut Simulation, max_steps: usize) -> Result<bool, SimError> {
        for _ in 0..max_steps {
            if self.is_done() {
                break;
            }
            self.before_step(sim)?;
            let finished = sim.step().cloned();
            check(sim)?;
            self.after_step(sim, finished.as_ref())?;
        }
        Ok(self.is_done())
    }

    /// Call before each step of the simulation: moves the ramp on when due.
    /// Does nothing before the ramp's first beat or after its last.
    pub fn before_step(&mut self, sim: &mut Simulation) -> Result<(), SimError> {
        let Some(t0) = self.t0 else { return Ok(()) };
        if self.is_done() {
            return Ok(());
        }
        if sim.state().time >= self.next_ramp - 1e-12 {
            let progress = ((sim.state().time - t0) / self.ramp_duration).clamp(0.0, 1.0);
            sim.set_param(self.volume_param, self.baseline - self.removed_ml * progress)?;
            self.next_ramp += RAMP_UPDATE_S;
        }
        Ok(())
    }

    /// Call after each step with the beat that step finished (if any): keeps
    /// the loop samples and, at a beat's end, the beat. Returns whether the
    /// ramp is done. The caller handles instabilities before calling this.
    pub fn after_step(&mut self, sim: &Simulation, finished: Option<&BeatSummary>) -> Result<bool, SimError> {
        if self.is_done() {
            return Ok(true);
        }
        let lv = self.lv;
        let (Some(&v), Some(&p)) = (sim.state().volumes.get(lv), sim.state().pressures.get(lv)) else {
            return Err(no_fit("the left ventricle is not in the state"));
        };
        let point = (v, p);
        if self.t0.is_none() {
            // Wait for a beat boundary.
            if finished.is_some() {
                let t0 = sim.state().time;
                self.t0 = Some(t0);
                self.current_full.push(point);
                self.current_kept.push(point);
                self.next_keep = t0 + self.params.sample_interval_s;
                self.next_ramp = t0;
            }
            return Ok(false);
        }
        if let Some(summary) = finished {
            self.full.push(std::mem::take(&mut self.current_full));
            let samples = std::mem::take(&mut self.current_kept);
            let (es_volume, es_pressure) =
                summary.left.as_ref().map(|s| (s.esv, s.esp)).unwrap_or((f64::NAN, f64::NAN));
            let stressed_volume_ml = sim.network().stressed_volume(sim.state());
            self.beats.push(OcclusionBeat {
                samples,
                es_volume,
                es_pressure,
                stressed_volume_ml,
                summary: summary.clone(),
            });
        }
        self.current_full.push(point);
        if sim.state().time >= self.next_keep - 1e-12 {
            self.current_kept.push(point);
            self.next_keep += self.params.sample_interval_s;
        }
        Ok(self.is_done())
    }

    /// Whether the ramp has begun (the first beat boundary after the start was reached).
    pub fn is_ramping(&self) -> bool {
        self.t0.is_some()
    }

    /// Beats the ramp runs.
    pub fn planned_beats(&self) -> u32 {
        self.params.beats
    }

    /// Before the occlusion: the stressed volume, or on a model with
    /// unstressed volumes the total blood volume \[ml\] ([`Self::volume_param`]).
    pub fn baseline_stressed_volume_ml(&self) -> f64 {
        self.baseline
    }

    /// The parameter the balloon lowers: `stressed_volume`, or
    /// `blood.total_volume` on a model with unstressed volumes (Ursino's,
    /// Heldt's), where the volume leaves the veins.
    pub fn volume_param(&self) -> &'static str {
        self.volume_param
    }

    /// Deflates the balloon: sets the volume back to its value before the
    /// occlusion (at once, spread over the vessels as any change).
    pub fn release(&self, sim: &mut Simulation) -> Result<(), SimError> {
        sim.set_param(self.volume_param, self.baseline)?;
        Ok(())
    }

    /// Fits the ESPVR through the completed beats (all of them once done).
    pub fn fit(&self) -> Result<EspvrFit, SimError> {
        let mut beats = self.beats.clone();
        let closure_points: Vec<(f64, f64)> = beats.iter().map(|b| (b.es_volume, b.es_pressure)).collect();
        let (mut slope, mut p_intercept, mut r_squared) =
            least_squares(&closure_points).ok_or_else(|| no_fit("the end-systolic points do not span a line"))?;
        if self.params.end_systole == EndSystole::MaxElastance {
            let mut vd = if slope.abs() > 0.0 { -p_intercept / slope } else { 0.0 };
            for _ in 0..50 {
                let points: Option<Vec<(f64, f64)>> =
                    self.full.iter().map(|loop_| max_elastance_point(loop_, vd)).collect();
                // A reflex that moves Ees during the run can put the line's
                // intercept right of a small loop: keep the last line found
                // (at first the valve-closure points').
                let Some(points) = points else { break };
                (slope, p_intercept, r_squared) =
                    least_squares(&points).ok_or_else(|| no_fit("the end-systolic points do not span a line"))?;
                let new_vd = -p_intercept / slope;
                for (beat, point) in beats.iter_mut().zip(&points) {
                    (beat.es_volume, beat.es_pressure) = *point;
                }
                let converged = (new_vd - vd).abs() < 1e-9 * (1.0 + vd.abs());
                vd = new_vd;
                if converged {
                    break;
                }
            }
        }
        let intercept_ml = if slope != 0.0 { -p_intercept / slope } else { f64::NAN };
        if !(slope.is_finite() && intercept_ml.is_finite()) {
            return Err(no_fit("the fitted line is not finite"));
        }
        Ok(EspvrFit {
            slope,
            intercept_ml,
            r_squared,
            model_ees: self.model_espvr.map(|(e, _)| e),
            model_vd: self.model_espvr.map(|(_, v)| v),
            baseline_stressed_volume_ml: self.baseline,
            end_systole: self.params.end_systole,
            beats,
        })
    }
}

/// Returns (and clears) an instability the last step reported.
fn check(sim: &mut Simulation) -> Result<(), SimError> {
    match sim.instability().cloned() {
        Some(e) => {
            sim.clear_instability();
            Err(e)
        }
        None => Ok(()),
    }
}

/// The sample of a loop with the largest P/(V − vd), among samples with V > vd.
fn max_elastance_point(samples: &[(f64, f64)], vd: f64) -> Option<(f64, f64)> {
    samples
        .iter()
        .filter(|(v, _)| *v > vd + 1e-9)
        .max_by(|a, b| (a.1 / (a.0 - vd)).total_cmp(&(b.1 / (b.0 - vd))))
        .copied()
}

/// The parameter a vena cava occlusion lowers on `network`: the stressed
/// volume of the thesis's models, else the total blood volume (models with
/// unstressed volumes: the balloon's volume leaves the veins, the stressed
/// volume falls by as much); None when the model has neither.
pub fn occlusion_volume_param(network: &Network) -> Option<&'static str> {
    ["stressed_volume", "blood.total_volume"].into_iter().find(|p| network.param(p).is_ok())
}

/// The resistances an afterload step scales, as parameter paths: the thesis
/// models' systemic resistance `sys.resistance`, or on a model whose reflex
/// sets the arteriolar resistances every one of those (Ursino's splanchnic
/// and extrasplanchnic R_sp and R_ep, Heldt's four beds): a vasoconstrictor
/// acts on the arterioles, the reflex's own effectors. Empty: the model has
/// no systemic resistance to step.
pub fn afterload_params(network: &Network) -> Vec<String> {
    if network.param("sys.resistance").is_ok() {
        return vec!["sys.resistance".into()];
    }
    let mut out: Vec<String> = Vec::new();
    for c in &network.netlist().controllers {
        let targets: Vec<String> = match &c.law {
            ControllerLaw::CarotidBaroreflex(law) => {
                law.effectors.iter().filter(|e| e.target.ends_with(".resistance")).map(|e| e.target.clone()).collect()
            }
            ControllerLaw::HeldtReflex(law) => {
                law.beds.iter().map(|b| format!("{}.resistance", b.resistance)).collect()
            }
        };
        for t in targets {
            if !out.contains(&t) && network.param(&t).is_ok() {
                out.push(t);
            }
        }
    }
    out
}

/// Where a running carotid baroreflex sets `path` (θ = θ0 + Δθ: the
/// controller and the effector on, a basal value θ0): that basal value's
/// parameter (`baroreflex.r_sp_basal`). None elsewhere: no reflex, a frozen
/// one, or Heldt's, which re-bases its effectors on a value set by hand.
pub fn reflex_basal_param(network: &Network, path: &str) -> Option<String> {
    network.netlist().controllers.iter().find_map(|c| {
        let ControllerLaw::CarotidBaroreflex(law) = &c.law else { return None };
        if law.enabled == 0.0 {
            return None;
        }
        law.effectors
            .iter()
            .find(|e| e.target == path && e.on != 0.0 && e.basal.is_some())
            .map(|e| format!("{}.{}_basal", c.name, e.name))
    })
}

/// Multiplies `path` by `factor` as a drug does: with a running baroreflex
/// setting it, its basal value θ0 ([`reflex_basal_param`]) — the drug moves
/// the effector at a given sympathetic drive, and the reflex answers the
/// pressure change, as in a patient (scaling the value itself would only be
/// undone by the reflex within seconds); otherwise the parameter itself.
pub fn scale_with_reflex(sim: &mut Simulation, path: &str, factor: f64) -> Result<ParamStep, SimError> {
    match reflex_basal_param(sim.network(), path) {
        Some(basal) => scale_param(sim, &basal, factor),
        None => scale_param(sim, path, factor),
    }
}

/// Scales every parameter of `paths` ([`scale_with_reflex`]); on error
/// nothing changes.
fn scale_all(sim: &mut Simulation, paths: &[String], factor: f64) -> Result<Vec<ParamStep>, SimError> {
    let mut steps: Vec<ParamStep> = Vec::new();
    for path in paths {
        match scale_with_reflex(sim, path, factor) {
            Ok(step) => steps.push(step),
            Err(e) => {
                for step in steps.iter().rev() {
                    step.undo(sim)?;
                }
                return Err(e);
            }
        }
    }
    Ok(steps)
}

/// Afterload step on any model: every resistance of [`afterload_params`] ×
/// `factor`, with the reflex acting ([`scale_with_reflex`]). On error
/// nothing changes.
pub fn afterload_steps(sim: &mut Simulation, factor: f64) -> Result<Vec<ParamStep>, SimError> {
    let paths = afterload_params(sim.network());
    if paths.is_empty() {
        return Err(SimError::Model(super::netlist::ModelError::new(
            "afterload step",
            "the model has no systemic (arteriolar) resistance",
        )));
    }
    scale_all(sim, &paths, factor)
}

/// A parameter changed by a one-click step, so the app can show and undo it.
#[derive(Clone, Debug, PartialEq)]
pub struct ParamStep {
    /// Parameter path (`sys.resistance`).
    pub path: String,
    /// Value before [clinical units].
    pub before: f64,
    /// Value after.
    pub after: f64,
}

impl ParamStep {
    /// Sets the parameter back to its value before the step.
    pub fn undo(&self, sim: &mut Simulation) -> Result<(), SimError> {
        sim.set_param(&self.path, self.before)?;
        Ok(())
    }
}

/// Multiplies a parameter by `factor`; returns what changed. On error nothing changes.
pub fn scale_param(sim: &mut Simulation, path: &str, factor: f64) -> Result<ParamStep, SimError> {
    let before = sim.network().param(path)?;
    let after = before * factor;
    sim.set_param(path, after)?;
    Ok(ParamStep { path: path.to_string(), before, after })
}

/// Afterload step: systemic resistance (`sys.resistance`) × `factor`.
pub fn afterload_step(sim: &mut Simulation, factor: f64) -> Result<ParamStep, SimError> {
    scale_param(sim, "sys.resistance", factor)
}

/// Inotrope: left-ventricular contractility (`lv.ees`) × `factor`.
pub fn inotrope(sim: &mut Simulation, factor: f64) -> Result<ParamStep, SimError> {
    scale_param(sim, "lv.ees", factor)
}

/// Inotrope on every ventricle: `lv.ees` and, where the model has a right
/// ventricle, `rv.ees` × `factor` (a systemic inotrope acts on both). Returns
/// the steps in order; on error nothing changes.
/// With a running baroreflex setting Emax, its basal value is scaled
/// instead ([`scale_with_reflex`]).
pub fn inotrope_ventricles(sim: &mut Simulation, factor: f64) -> Result<Vec<ParamStep>, SimError> {
    sim.network().param("lv.ees")?;
    let paths: Vec<String> =
        ["lv.ees", "rv.ees"].into_iter().filter(|p| sim.network().param(p).is_ok()).map(str::to_string).collect();
    scale_all(sim, &paths, factor)
}

/// Runs one whole beat from the next beat start and returns its left
/// ventricular (V, P) loop, sampled every `sample_interval_s`, with its
/// read-outs: the loop to pin before a step.
pub fn record_beat(sim: &mut Simulation, sample_interval_s: f64) -> Result<OcclusionBeat, SimError> {
    if !(sample_interval_s > 0.0 && sample_interval_s.is_finite()) {
        return Err(no_fit("the sample interval must be positive"));
    }
    let Some(lv) = sim.network().roles().left.map(|s| s.ventricle) else {
        return Err(no_fit("the model has no ventricle"));
    };
    sim.run_beats(1)?;
    let mut samples = vec![(sim.state().volumes[lv], sim.state().pressures[lv])];
    let mut next_keep = sim.state().time + sample_interval_s;
    loop {
        let finished = sim.step().cloned();
        check(sim)?;
        if let Some(summary) = finished {
            let (es_volume, es_pressure) = summary.left.map(|s| (s.esv, s.esp)).unwrap_or((f64::NAN, f64::NAN));
            let stressed_volume_ml = sim.network().stressed_volume(sim.state());
            return Ok(OcclusionBeat { samples, es_volume, es_pressure, stressed_volume_ml, summary });
        }
        if sim.state().time >= next_keep - 1e-12 {
            samples.push((sim.state().volumes[lv], sim.state().pressures[lv]));
            next_keep += sample_interval_s;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sim(model: &str) -> Simulation {
        let netlist = super::super::presets::model(model).unwrap_or_else(|e| panic!("{e}"));
        Simulation::new(netlist, super::super::Scheme::GaussSeidel, 1e-4).unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn inotrope_acts_on_every_ventricle() {
        let mut six = sim("six");
        let (lv, rv) = (six.network().param("lv.ees").unwrap_or(0.0), six.network().param("rv.ees").unwrap_or(0.0));
        let steps = inotrope_ventricles(&mut six, 1.5).unwrap_or_default();
        let paths: Vec<&str> = steps.iter().map(|s| s.path.as_str()).collect();
        assert_eq!(paths, ["lv.ees", "rv.ees"]);
        assert!((six.network().param("lv.ees").unwrap_or(0.0) - 1.5 * lv).abs() < 1e-12);
        assert!((six.network().param("rv.ees").unwrap_or(0.0) - 1.5 * rv).abs() < 1e-12);
        let mut three = sim("three");
        let steps = inotrope_ventricles(&mut three, 1.5).unwrap_or_default();
        assert_eq!(steps.len(), 1, "three has one ventricle");
        assert!(inotrope_ventricles(&mut sim("single-active"), 1.5).is_err(), "no ventricle");
    }

    #[test]
    fn stepwise_occlusion_ramps_and_release_restores() {
        let mut s = sim("three");
        let mut run =
            Occlusion::start(&s, OcclusionParams { beats: 2, ..Default::default() }).unwrap_or_else(|e| panic!("{e}"));
        let before = run.baseline_stressed_volume_ml();
        let mut steps = 0;
        while !run.is_done() && steps < 100_000 {
            run.before_step(&mut s).unwrap_or_else(|e| panic!("{e}"));
            let finished = s.step().cloned();
            run.after_step(&s, finished.as_ref()).unwrap_or_else(|e| panic!("{e}"));
            steps += 1;
        }
        assert!(run.is_done() && run.is_ramping());
        assert_eq!(run.beats().len(), 2);
        let reduced = s.network().param("stressed_volume").unwrap_or(f64::NAN);
        assert!((reduced - 0.7 * before).abs() < 0.01 * before, "ramp ended at {reduced} of {before} ml");
        // Further calls change nothing once done.
        assert!(run.after_step(&s, None).unwrap_or(false));
        run.release(&mut s).unwrap_or_else(|e| panic!("{e}"));
        assert!((s.network().param("stressed_volume").unwrap_or(f64::NAN) - before).abs() < 1e-9);
    }

    #[test]
    fn least_squares_recovers_a_line() {
        let pts: Vec<(f64, f64)> = (0..5).map(|i| (f64::from(i), 2.0 * f64::from(i) + 1.0)).collect();
        let (b, a, r2) = least_squares(&pts).unwrap_or((0.0, 0.0, 0.0));
        assert!((b - 2.0).abs() < 1e-12 && (a - 1.0).abs() < 1e-12 && (r2 - 1.0).abs() < 1e-12);
        assert!(least_squares(&[(1.0, 1.0)]).is_none());
        assert!(least_squares(&[(1.0, 1.0), (1.0, 2.0)]).is_none());
    }
}
