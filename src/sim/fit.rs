//! Fitting a model to a patient: the parameters that make the periodic
//! steady state show measured read-outs.
//!
//! ```text
//! unknowns   u_k = ln p_k for the fitted parameters, each kept within
//!            [ln min_k, ln max_k] (the parameter table's allowed range)
//! residuals  r_i = (y_i(p) − t_i) / s_i, s_i = max(|t_i|, floor of its unit):
//!            y_i the read-out of one analysed beat of the periodic steady
//!            state ([`Simulation::reach_steady_state`], by shooting, each
//!            evaluation warm-started from the orbit of the current point)
//! cost       ½ Σ r_i²
//! Jacobian   J_ik = ∂r_i/∂u_k by forward differences (h = 1e-4 in ln p)
//! step       Levenberg–Marquardt: (JᵀJ + λ diag JᵀJ) δ = −Jᵀ r, δ capped at
//!            ln 2 per unknown, u + δ projected onto the bounds; accepted if
//!            the cost falls (λ ← λ/3), else λ ← 4λ and solve again
//! stop       max |r_i| ≤ [`CONVERGED_RESIDUAL`]; or no progress (the step or
//!            the cost change negligible, λ huge); or the iteration or
//!            evaluation budget spent
//! verdict    every target within [`MET_TOLERANCE`] → converged, unless JᵀJ
//!            has a flat direction (singular value of J below
//!            [`FLAT_SINGULAR_VALUE`] times the largest): then the targets are
//!            met but the parameters of that direction are not identifiable
//!            from them; otherwise "targets not met", naming which, by how much
//! ```
//! The heart rate is no unknown: a `hr_bpm` target sets `heart_rate` at once.
//! A [`FitJob`] is resumable ([`FitJob::advance`] runs evaluations up to a
//! step budget), so an app can spread a fit over frames; it reads no clock.
//! Models with a reflex are refused: the controller moves the very
//! parameters a fit would set, and each of its steady states takes minutes
//! of simulated time.

use std::collections::BTreeMap;

use super::beat::STEADY_STATE_TOLERANCE;
use super::elements::ParamScale;
use super::linalg;
use super::netlist::Netlist;
use super::network::Network;
use super::shooting::SettleMethod;
use super::simulation::Simulation;
use super::units::Unit;

/// max |r_i| (relative) at which the fit stops as converged.
pub const CONVERGED_RESIDUAL: f64 = 1e-8;
/// A target counts as met within this relative error.
pub const MET_TOLERANCE: f64 = 1e-3;
/// A direction of the parameters is flat when J's singular value along it is
/// below this fraction of the largest.
pub const FLAT_SINGULAR_VALUE: f64 = 1e-4;
/// Difference step of the Jacobian in ln p.
const DIFFERENCE_STEP: f64 = 1e-4;
/// A Levenberg–Marquardt pivot below this × the largest entry: singular.
const LM_PIVOT_FLOOR: f64 = 1e-16;
/// Largest change of one ln p in one step (a factor of 2).
const MAX_LOG_STEP: f64 = std::f64::consts::LN_2;
/// Beats one steady state may take.
const MAX_EVALUATION_BEATS: u64 = 2000;
/// Default budgets.
pub const MAX_ITERATIONS: u32 = 60;
/// Default evaluation budget.
pub const MAX_EVALUATIONS: u32 = 800;

/// A read-out a fit can aim at.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TargetKind {
    /// The metric key (as `haemolab simulate` prints it).
    pub key: &'static str,
    /// What a clinician calls it.
    pub label: &'static str,
    /// Unit symbol shown.
    pub unit: &'static str,
    /// Plausible range a measurement must lie in.
    pub min: f64,
    /// Upper end of the plausible range.
    pub max: f64,
}

/// The clinical targets, in the order a form lists them. Any other key of
/// the read-outs (e.g. `ao_p_amp_mmhg`, `pu_p_mean_mmhg`) may be a target too.
pub const TARGETS: &[TargetKind] = &[
    TargetKind { key: "hr_bpm", label: "Heart rate", unit: "bpm", min: 20.0, max: 250.0 },
    TargetKind { key: "sbp_mmhg", label: "Systolic pressure", unit: "mmHg", min: 40.0, max: 300.0 },
    TargetKind { key: "dbp_mmhg", label: "Diastolic pressure", unit: "mmHg", min: 10.0, max: 200.0 },
    TargetKind { key: "map_mmhg", label: "Mean arterial pressure", unit: "mmHg", min: 20.0, max: 250.0 },
    TargetKind { key: "sv_ml", label: "Stroke volume", unit: "ml", min: 5.0, max: 250.0 },
    TargetKind { key: "edv_ml", label: "End-diastolic volume", unit: "ml", min: 20.0, max: 600.0 },
    TargetKind { key: "esv_ml", label: "End-systolic volume", unit: "ml", min: 5.0, max: 500.0 },
    TargetKind { key: "ef", label: "Ejection fraction", unit: "", min: 0.05, max: 0.95 },
    TargetKind { key: "co_l_min", label: "Cardiac output", unit: "L/min", min: 0.5, max: 25.0 },
    TargetKind { key: "edp_mmhg", label: "End-diastolic pressure", unit: "mmHg", min: 0.1, max: 50.0 },
    TargetKind {
        key: "cvp_mmhg",
        label: "Mean right-atrial / central venous pressure",
        unit: "mmHg",
        min: 0.5,
        max: 30.0,
    },
    TargetKind { key: "pa_p_mean_mmhg", label: "Mean pulmonary artery pressure", unit: "mmHg", min: 5.0, max: 80.0 },
    TargetKind { key: "pawp_mmhg", label: "Pulmonary wedge (left-atrial) pressure", unit: "mmHg", min: 1.0, max: 50.0 },
];

/// The clinical target of a key, if it is one of [`TARGETS`].
pub fn target_kind(key: &str) -> Option<&'static TargetKind> {
    TARGETS.iter().find(|t| t.key == key)
}

/// One measured read-out to match.
#[derive(Clone, Debug, PartialEq)]
pub struct Target {
    /// Metric key (`sbp_mmhg`).
    pub key: String,
    /// Measured value, in the metric's unit.
    pub value: f64,
}

impl Target {
    /// A target.
    pub fn new(key: impl Into<String>, value: f64) -> Self {
        Self { key: key.into(), value }
    }
}

/// The scale a relative residual divides by: |target|, at least a floor of
/// its unit (so a target of 0 mmHg still has a scale).
fn residual_scale(key: &str, value: f64) -> f64 {
    let floor = if key.ends_with("_mmhg") || key.ends_with("_ml") {
        1.0
    } else if key == "ef" || key.ends_with("_rf") || key.ends_with("_ef") {
        0.01
    } else {
        1e-6
    };
    value.abs().max(floor)
}

/// Candidate parameters of the default sets, in the order they are taken,
/// each with the targets that inform it (a prefix match on the key).
const DEFAULT_CANDIDATES: &[(&str, &[&str])] = &[
    ("sys.resistance", &["map_mmhg", "sbp_mmhg", "dbp_mmhg", "co_l_min", "ao_p_mean_mmhg"]),
    ("lv.ees", &["ef", "esv_ml", "sv_ml", "co_l_min", "lv_v_amp_ml", "sbp_mmhg"]),
    ("stressed_volume", &["edv_ml", "edp_mmhg", "cvp_mmhg", "pawp_mmhg", "lv_v_mean_ml", "sv_ml"]),
    ("ao.compliance", &["pp_mmhg", "ao_p_amp_mmhg", "dbp_mmhg"]),
    ("lv.eed", &["edp_mmhg", "pawp_mmhg", "edv_ml"]),
    ("lv.p0", &["edp_mmhg", "pawp_mmhg", "edv_ml"]),
    ("pul.resistance", &["pa_p_mean_mmhg", "rv_map_mmhg"]),
    ("pa.compliance", &["pa_p_amp_mmhg", "rv_pp_mmhg", "rv_sbp_mmhg", "rv_dbp_mmhg"]),
    ("rv.ees", &["rv_ef", "rv_esv_ml", "rv_v_mean_ml", "cvp_mmhg"]),
    ("rv.eed", &["cvp_mmhg", "rv_edp_mmhg"]),
    ("rv.p0", &["cvp_mmhg", "rv_edp_mmhg"]),
];

/// The default parameters to fit for `targets` on `network`: from
/// a fixed candidate list, in order, those the model has and some target
/// informs, at most as many as there are targets besides the heart rate
/// (six with SBP, DBP, EDV, EF: systemic resistance, LV Ees, stressed volume,
/// aortic compliance; with EDP also LV Eed).
pub fn default_params(network: &Network, targets: &[Target]) -> Vec<String> {
    let have: Vec<String> = network.params().into_iter().map(|p| p.path).collect();
    let wanted = targets.iter().filter(|t| t.key != "hr_bpm").count();
    let mut out: Vec<String> = Vec::new();
    for (path, informed_by) in DEFAULT_CANDIDATES {
        if out.len() >= wanted {
            break;
        }
        // One EDPVR parameter per ventricle (linear Eed or exponential P0).
        let same_role = |a: &str, b: &str| a.ends_with(".eed") && b.ends_with(".p0") && a[..3] == b[..3];
        if out.iter().any(|o| same_role(o, path) || same_role(path, o)) {
            continue;
        }
        if have.iter().any(|h| h == path) && targets.iter().any(|t| informed_by.contains(&t.key.as_str())) {
            out.push((*path).to_string());
        }
    }
    out
}

/// What to fit.
#[derive(Clone, Debug, PartialEq)]
pub struct FitSpec {
    /// Read-outs to match.
    pub targets: Vec<Target>,
    /// Parameter paths to adjust (empty: [`default_params`]).
    pub params: Vec<String>,
    /// Levenberg–Marquardt iterations at most.
    pub max_iterations: u32,
    /// Steady-state evaluations at most.
    pub max_evaluations: u32,
}

impl FitSpec {
    /// A spec with the default parameters and budgets.
    pub fn new(targets: Vec<Target>) -> Self {
        Self { targets, params: Vec::new(), max_iterations: MAX_ITERATIONS, max_evaluations: MAX_EVALUATIONS }
    }
}

/// How a fit ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// Every target met, every fitted parameter determined by them.
    Converged,
    /// Every target met, but some parameters move along a flat direction.
    NotIdentifiable,
    /// Some targets could not be met.
    TargetsNotMet,
}

impl Verdict {
    /// The JSON name.
    pub fn name(self) -> &'static str {
        match self {
            Verdict::Converged => "converged",
            Verdict::NotIdentifiable => "not_identifiable",
            Verdict::TargetsNotMet => "targets_not_met",
        }
    }
}

/// A fitted parameter.
#[derive(Clone, Debug, PartialEq)]
pub struct FittedParam {
    /// Path (`lv.ees`).
    pub path: String,
    /// Unit.
    pub unit: Unit,
    /// Value before the fit.
    pub initial: f64,
    /// Value after it.
    pub value: f64,
    /// Sits on a bound of its allowed range (`"min"` / `"max"`).
    pub at_bound: Option<&'static str>,
}

/// A target with what the fit achieved.
#[derive(Clone, Debug, PartialEq)]
pub struct TargetResult {
    /// Metric key.
    pub key: String,
    /// Asked for.
    pub target: f64,
    /// The fitted model's value.
    pub achieved: f64,
    /// (achieved − target) / |target|.
    pub rel_error: f64,
    /// |rel_error| ≤ [`MET_TOLERANCE`] (or within the unit's floor).
    pub met: bool,
}

/// The outcome of a fit.
#[derive(Clone, Debug, PartialEq)]
pub struct FitResult {
    /// How it ended.
    pub verdict: Verdict,
    /// One paragraph a person can read.
    pub message: String,
    /// The fitted parameters (the heart rate first, if a target set it).
    pub params: Vec<FittedParam>,
    /// Each target.
    pub targets: Vec<TargetResult>,
    /// Accepted or rejected Levenberg–Marquardt steps.
    pub iterations: u32,
    /// Steady states computed.
    pub evaluations: u32,
    /// Simulation steps integrated.
    pub steps: u64,
    /// Singular values of J at the end (largest first).
    pub singular_values: Vec<f64>,
    /// Parameters of each flat direction (largest share first).
    pub flat_directions: Vec<Vec<String>>,
    /// The fitted model.
    pub netlist: Netlist,
    /// The time step the fit ran at \[s\]: the model's, or with a heart-rate
    /// target the nearest one that makes a beat a whole number of steps.
    pub dt: f64,
}

impl FitResult {
    /// `--set` arguments that reproduce the fit (`lv.ees=1.234`), heart rate first.
    pub fn set_args(&self) -> Vec<String> {
        self.params.iter().map(|p| format!("{}={}", p.path, p.value)).collect()
    }
}

/// A point of the fit: its unknowns, its evaluation and the orbit it ended on.
#[derive(Clone, Debug)]
struct Point {
    u: Vec<f64>,
    values: Vec<f64>,
    r: Vec<f64>,
    cost: f64,
    sim: Simulation,
}

/// Where a [`FitJob`] stands.
#[derive(Clone, Debug)]
enum Phase {
    /// The starting point is to be evaluated.
    Start,
    /// Jacobian columns done so far at the current point.
    Jacobian { columns: Vec<Vec<f64>> },
    /// A trial step with this damping is to be evaluated.
    Trial { lambda: f64 },
    /// Finished.
    Done,
}

/// What [`FitJob::advance`] reports.
#[derive(Clone, Debug, PartialEq)]
pub enum FitProgress {
    /// Still running: iterations so far, evaluations so far, largest |r_i|.
    Running {
        /// Iterations.
        iterations: u32,
        /// Evaluations.
        evaluations: u32,
        /// max |r_i| at the current point.
        worst: f64,
    },
    /// Finished.
    Done(Box<FitResult>),
}

/// A resumable fit. Made by [`FitJob::new`] (which checks the spec), run by
/// [`FitJob::advance`] until it returns [`FitProgress::Done`].
#[derive(Clone, Debug)]
pub struct FitJob {
    base: Simulation,
    spec: FitSpec,
    params: Vec<String>,
    units: Vec<Unit>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    initial: Vec<f64>,
    scales: Vec<f64>,
    heart_rate: Option<(f64, f64)>,
    targets: Vec<Target>,
    phase: Phase,
    current: Option<Point>,
    jacobian: Option<Vec<Vec<f64>>>,
    lambda: f64,
    iterations: u32,
    evaluations: u32,
    steps: u64,
    stalled: bool,
    result: Option<FitResult>,
}

impl FitJob {
    /// Checks `spec` against the model `sim` runs and prepares the fit
    /// (nothing runs yet). `sim` is the starting model: its parameters are
    /// the initial guess, its state the first warm start.
    pub fn new(sim: &Simulation, spec: FitSpec) -> Result<Self, String> {
        let network = sim.network();
        if network.has_controllers() {
            return Err(format!(
                "model \"{}\" has a reflex, whose controller keeps moving the parameters a fit would set (and each of its steady states takes minutes of simulated time): fit a model without one (six, smith, smith-2004, three)",
                network.netlist().name
            ));
        }
        if spec.targets.is_empty() {
            return Err("give at least one target (e.g. sbp_mmhg=120)".into());
        }
        let mut base = sim.clone();
        let mut heart_rate = None;
        let mut targets = Vec::new();
        let probe = probe_metrics(&base)?;
        for t in &spec.targets {
            if !t.value.is_finite() {
                return Err(format!("target {}: {} is not a number", t.key, t.value));
            }
            if let Some(kind) = target_kind(&t.key)
                && !(kind.min..=kind.max).contains(&t.value)
            {
                return Err(format!(
                    "target {} ({}) = {} is outside the plausible range [{}, {}]{}",
                    t.key,
                    kind.label,
                    t.value,
                    kind.min,
                    kind.max,
                    if kind.unit.is_empty() { String::new() } else { format!(" {}", kind.unit) }
                ));
            }
            if targets.iter().any(|o: &Target| o.key == t.key) {
                return Err(format!("target {} is given twice", t.key));
            }
            if t.key == "hr_bpm" && !spec.params.iter().any(|p| p == "heart_rate") {
                let initial = network.heart_rate_bpm();
                base.set_param("heart_rate", t.value).map_err(|e| e.to_string())?;
                heart_rate = Some((initial, t.value));
                // A beat of a whole number of steps: the shot orbit is then
                // exactly periodic (see the shooting module) and each
                // evaluation one shot, not a beat-by-beat finish.
                let period = 60.0 / t.value;
                let steps = (period / base.dt()).round().max(1.0);
                if (period / steps - base.dt()).abs() > 1e-15 {
                    base.set_dt(period / steps).map_err(|e| e.to_string())?;
                }
                continue;
            }
            if !probe.contains_key(&t.key) {
                let names: Vec<&str> = TARGETS.iter().map(|k| k.key).collect();
                return Err(format!(
                    "model \"{}\" has no read-out \"{}\" (clinical targets: {}; any key of `haemolab simulate`'s metrics also works)",
                    network.netlist().name,
                    t.key,
                    names.join(", ")
                ));
            }
            targets.push(t.clone());
        }
        let params = if spec.params.is_empty() { default_params(network, &targets) } else { spec.params.clone() };
        if params.is_empty() && !targets.is_empty() {
            return Err("no parameter to fit: name some with --fit (e.g. --fit lv.ees,sys.resistance)".into());
        }
        let descs = network.params();
        let (mut units, mut lower, mut upper, mut initial) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for (k, path) in params.iter().enumerate() {
            if params[..k].contains(path) {
                return Err(format!("parameter {path} is listed twice"));
            }
            let d = descs.iter().find(|d| &d.path == path).ok_or_else(|| {
                format!(
                    "model \"{}\" has no parameter \"{path}\" (`haemolab models` lists them)",
                    network.netlist().name
                )
            })?;
            if d.scale != ParamScale::Positive || d.min <= 0.0 || d.value <= 0.0 {
                return Err(format!(
                    "parameter {path} may be zero or negative: a fit moves parameters by factors (on a log scale), pick strictly positive ones (resistances, compliances, elastances, stressed volume)"
                ));
            }
            if path.ends_with(".backflow_factor") {
                return Err(format!("parameter {path} is a valve's competence switch, not a fittable number"));
            }
            units.push(d.unit);
            lower.push(d.min.ln());
            upper.push(d.max.ln());
            initial.push(d.value);
        }
        let scales = targets.iter().map(|t| residual_scale(&t.key, t.value)).collect();
        Ok(Self {
            base,
            spec,
            params,
            units,
            lower,
            upper,
            initial,
            scales,
            heart_rate,
            targets,
            phase: Phase::Start,
            current: None,
            jacobian: None,
            lambda: 1e-3,
            iterations: 0,
            evaluations: 0,
            steps: 0,
            stalled: false,
            result: None,
        })
    }

    /// The parameters being fitted.
    pub fn params(&self) -> &[String] {
        &self.params
    }

    /// The current best model, at its periodic steady state (the starting
    /// model before the first evaluation): what an app shows while it runs.
    pub fn current_simulation(&self) -> &Simulation {
        self.current.as_ref().map_or(&self.base, |p| &p.sim)
    }

    /// Whether the fit has finished.
    pub fn is_done(&self) -> bool {
        matches!(self.phase, Phase::Done)
    }

    /// Runs evaluations (each one steady state) until about `max_steps`
    /// simulation steps have been integrated (at least one evaluation),
    /// then reports. Once done, every further call returns the same result.
    pub fn advance(&mut self, max_steps: u64) -> FitProgress {
        let start = self.steps;
        loop {
            if let Some(result) = &self.result {
                return FitProgress::Done(Box::new(result.clone()));
            }
            self.step_once();
            if self.result.is_none() && self.steps - start >= max_steps {
                let worst = self.current.as_ref().map_or(f64::NAN, |p| max_abs(&p.r));
                return FitProgress::Running { iterations: self.iterations, evaluations: self.evaluations, worst };
            }
        }
    }

    /// Runs the whole fit.
    pub fn run(mut self) -> FitResult {
        loop {
            if let FitProgress::Done(result) = self.advance(u64::MAX) {
                return *result;
            }
        }
    }

    /// One evaluation (or the bookkeeping around it).
    fn step_once(&mut self) {
        match std::mem::replace(&mut self.phase, Phase::Done) {
            Phase::Done => {
                if self.result.is_none() {
                    self.finish();
                }
            }
            Phase::Start => {
                let u: Vec<f64> = self.initial.iter().map(|v| v.ln()).collect();
                let from = self.base.clone();
                match self.evaluate(&from, &u) {
                    Ok(point) => {
                        self.current = Some(point);
                        self.phase = self.next_after_accept();
                    }
                    Err(e) => self.fail(format!("the starting model has no usable steady state: {e}")),
                }
            }
            Phase::Jacobian { mut columns } => {
                let Some(p) = self.current.clone() else { return self.finish() };
                let k = columns.len();
                let mut u = p.u.clone();
                // Step inwards at an upper bound.
                let h = if u[k] + DIFFERENCE_STEP > self.upper[k] { -DIFFERENCE_STEP } else { DIFFERENCE_STEP };
                u[k] += h;
                let column = match self.evaluate(&p.sim, &u) {
                    Ok(q) => q.r.iter().zip(&p.r).map(|(a, b)| (a - b) / h).collect(),
                    // A parameter whose nudge breaks the model: no information along it.
                    Err(_) => vec![0.0; p.r.len()],
                };
                columns.push(column);
                if columns.len() == self.params.len() {
                    self.jacobian = Some(transpose(&columns, p.r.len()));
                    self.phase = Phase::Trial { lambda: self.lambda };
                } else {
                    self.phase = Phase::Jacobian { columns };
                }
            }
            Phase::Trial { lambda } => self.trial(lambda),
        }
    }

    /// After a point is accepted: done, or a Jacobian there.
    fn next_after_accept(&mut self) -> Phase {
        let Some(p) = &self.current else { return Phase::Done };
        if max_abs(&p.r) <= CONVERGED_RESIDUAL || self.params.is_empty() {
            return Phase::Done;
        }
        if self.iterations >= self.spec.max_iterations || self.evaluations >= self.spec.max_evaluations {
            return Phase::Done;
        }
        Phase::Jacobian { columns: Vec::new() }
    }

    fn trial(&mut self, lambda: f64) {
        let (Some(p), Some(j)) = (self.current.clone(), self.jacobian.clone()) else { return self.finish() };
        if self.iterations >= self.spec.max_iterations || self.evaluations >= self.spec.max_evaluations {
            return self.finish();
        }
        self.iterations += 1;
        let n = self.params.len();
        let (a, g) = normal_equations(&j, &p.r, n);
        let mut m = a.clone();
        let largest = (0..n).map(|k| a[k][k]).fold(0.0, f64::max).max(1e-300);
        for (k, row) in m.iter_mut().enumerate() {
            row[k] += lambda * a[k][k].max(1e-12 * largest);
        }
        let neg_g: Vec<f64> = g.iter().map(|v| -v).collect();
        let Some(mut delta) = linalg::solve(&m, &neg_g, LM_PIVOT_FLOOR) else {
            return self.reject(lambda);
        };
        let longest = delta.iter().fold(0.0, |s: f64, v| s.max(v.abs()));
        if longest > MAX_LOG_STEP {
            delta.iter_mut().for_each(|d| *d *= MAX_LOG_STEP / longest);
        }
        let u: Vec<f64> = (0..n).map(|k| (p.u[k] + delta[k]).clamp(self.lower[k], self.upper[k])).collect();
        let moved = u.iter().zip(&p.u).fold(0.0, |s: f64, (a, b)| s.max((a - b).abs()));
        if moved <= 1e-12 {
            // Nothing left to move (at the bounds, or at a minimum).
            self.stalled = true;
            return self.finish();
        }
        match self.evaluate(&p.sim, &u) {
            Ok(q) if q.cost < p.cost => {
                let gain = (p.cost - q.cost) / p.cost.max(1e-300);
                self.lambda = (lambda / 3.0).max(1e-9);
                self.current = Some(q);
                if gain < 1e-10 && moved < 1e-8 {
                    self.stalled = true;
                    return self.finish();
                }
                self.phase = self.next_after_accept();
            }
            _ => self.reject(lambda),
        }
    }

    fn reject(&mut self, lambda: f64) {
        let next = lambda * 4.0;
        if next > 1e10 {
            self.stalled = true;
            return self.finish();
        }
        self.lambda = next;
        self.phase = Phase::Trial { lambda: next };
    }

    /// One steady state at `u`, warm-started from the orbit of `from`.
    fn evaluate(&mut self, from: &Simulation, u: &[f64]) -> Result<Point, String> {
        self.evaluations += 1;
        let mut sim = from.clone();
        for (k, path) in self.params.iter().enumerate() {
            let value = u[k].clamp(self.lower[k], self.upper[k]).exp();
            let (lo, hi) = (self.lower[k].exp(), self.upper[k].exp());
            sim.set_param(path, value.clamp(lo, hi)).map_err(|e| e.to_string())?;
        }
        let state = sim.state().clone();
        sim.set_state(state).map_err(|e| e.to_string())?;
        let before = sim.steps();
        let report = sim.reach_steady_state(SettleMethod::Shooting, MAX_EVALUATION_BEATS, STEADY_STATE_TOLERANCE);
        self.steps += sim.steps().saturating_sub(before).max(1);
        let report = report.map_err(|e| e.to_string())?;
        if !report.converged {
            return Err(report.note.unwrap_or_else(|| "no periodic steady state".into()));
        }
        let metrics = sim.last_beat().map(|b| b.metrics(sim.network())).ok_or("no beat analysed")?;
        let mut values = Vec::with_capacity(self.targets.len());
        for t in &self.targets {
            let v = metrics.get(&t.key).copied().flatten().filter(|v| v.is_finite());
            values.push(v.ok_or_else(|| format!("the read-out {} is missing", t.key))?);
        }
        let r: Vec<f64> =
            values.iter().zip(&self.targets).zip(&self.scales).map(|((y, t), s)| (y - t.value) / s).collect();
        let cost = 0.5 * r.iter().map(|v| v * v).sum::<f64>();
        if !cost.is_finite() {
            return Err("a read-out is not finite".into());
        }
        Ok(Point { u: u.to_vec(), values, r, cost, sim })
    }

    fn fail(&mut self, message: String) {
        self.phase = Phase::Done;
        let netlist = self.base.network().netlist().clone();
        self.result = Some(FitResult {
            verdict: Verdict::TargetsNotMet,
            message,
            params: self.fitted_params(&self.initial.iter().map(|v| v.ln()).collect::<Vec<_>>()),
            targets: self
                .targets
                .iter()
                .map(|t| TargetResult {
                    key: t.key.clone(),
                    target: t.value,
                    achieved: f64::NAN,
                    rel_error: f64::NAN,
                    met: false,
                })
                .collect(),
            iterations: self.iterations,
            evaluations: self.evaluations,
            steps: self.steps,
            singular_values: Vec::new(),
            flat_directions: Vec::new(),
            netlist,
            dt: self.base.dt(),
        });
    }

    fn fitted_params(&self, u: &[f64]) -> Vec<FittedParam> {
        let mut out = Vec::new();
        if let Some((initial, value)) = self.heart_rate {
            out.push(FittedParam { path: "heart_rate".into(), unit: Unit::HeartRate, initial, value, at_bound: None });
        }
        for (k, path) in self.params.iter().enumerate() {
            let at_bound = if u[k] <= self.lower[k] + 1e-9 {
                Some("min")
            } else if u[k] >= self.upper[k] - 1e-9 {
                Some("max")
            } else {
                None
            };
            let value = u[k].exp().clamp(self.lower[k].exp(), self.upper[k].exp());
            out.push(FittedParam {
                path: path.clone(),
                unit: self.units[k],
                initial: self.initial[k],
                value,
                at_bound,
            });
        }
        out
    }

    fn finish(&mut self) {
        self.phase = Phase::Done;
        let Some(p) = self.current.clone() else {
            return self.fail("the fit ended before its first evaluation".into());
        };
        let params = self.fitted_params(&p.u);
        let targets: Vec<TargetResult> = self
            .targets
            .iter()
            .zip(&p.values)
            .zip(&p.r)
            .map(|((t, &y), &r)| TargetResult {
                key: t.key.clone(),
                target: t.value,
                achieved: y,
                rel_error: (y - t.value) / t.value.abs().max(1e-300),
                met: r.abs() <= MET_TOLERANCE,
            })
            .collect();
        let (singular_values, flat_directions) = match &self.jacobian {
            Some(j) if !self.params.is_empty() => self.identifiability(j),
            _ => (Vec::new(), Vec::new()),
        };
        let unmet: Vec<&TargetResult> = targets.iter().filter(|t| !t.met).collect();
        let describe = |t: &TargetResult| {
            format!("{} {} (asked {}, {:+.2} %)", t.key, show(t.achieved), show(t.target), 100.0 * t.rel_error)
        };
        let flats: Vec<String> = flat_directions.iter().map(|d| d.join(" with ")).collect();
        let (verdict, mut message) = if !unmet.is_empty() {
            let list: Vec<String> = unmet.iter().map(|t| describe(t)).collect();
            let bounds: Vec<String> = params
                .iter()
                .filter_map(|p| p.at_bound.map(|b| format!("{} at its allowed {b} {}", p.path, show(p.value))))
                .collect();
            let mut m = format!(
                "targets not all met: {} — the closest the fitted parameters reach{}",
                list.join("; "),
                if self.stalled { "" } else { " within the budget" }
            );
            if !bounds.is_empty() {
                m.push_str(&format!(" ({})", bounds.join(", ")));
            }
            (Verdict::TargetsNotMet, m)
        } else if !flat_directions.is_empty() {
            (
                Verdict::NotIdentifiable,
                format!(
                    "targets met, but not every parameter is identifiable from them: the read-outs barely change along {} — other values of these fit as well (the ones shown are those closest to the starting model); add a target that tells them apart or fit fewer parameters",
                    flats.join("; ")
                ),
            )
        } else {
            (Verdict::Converged, format!("converged: every target within {} %", 100.0 * MET_TOLERANCE))
        };
        if verdict == Verdict::TargetsNotMet && !flats.is_empty() {
            message.push_str(&format!("; also not identifiable: {}", flats.join("; ")));
        }
        let netlist = p.sim.network().netlist().clone();
        self.result = Some(FitResult {
            verdict,
            message,
            params,
            targets,
            iterations: self.iterations,
            evaluations: self.evaluations,
            steps: self.steps,
            singular_values,
            flat_directions,
            netlist,
            dt: self.base.dt(),
        });
    }

    /// Singular values of J and the parameters of each flat direction.
    fn identifiability(&self, j: &[Vec<f64>]) -> (Vec<f64>, Vec<Vec<String>>) {
        let n = self.params.len();
        let (a, _) = normal_equations(j, &vec![0.0; j.len()], n);
        let (values, vectors) = symmetric_eigen(&a);
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&x, &y| values[y].total_cmp(&values[x]));
        let sigma: Vec<f64> = order.iter().map(|&k| values[k].max(0.0).sqrt()).collect();
        let top = sigma.first().copied().unwrap_or(0.0);
        let mut flats = Vec::new();
        for (rank, &k) in order.iter().enumerate() {
            if top > 0.0 && sigma[rank] >= FLAT_SINGULAR_VALUE * top {
                continue;
            }
            let v: Vec<f64> = (0..n).map(|i| vectors[i][k]).collect();
            let mut members: Vec<usize> = (0..n).filter(|&i| v[i].abs() >= 0.3).collect();
            members.sort_by(|&x, &y| v[y].abs().total_cmp(&v[x].abs()));
            flats.push(members.iter().map(|&i| self.params[i].clone()).collect());
        }
        (sigma, flats)
    }
}

/// Runs a fit on `sim`'s model to the end.
pub fn fit(sim: &Simulation, spec: FitSpec) -> Result<FitResult, String> {
    Ok(FitJob::new(sim, spec)?.run())
}

/// The metrics of the model's steady state (to check the target keys).
fn probe_metrics(sim: &Simulation) -> Result<BTreeMap<String, Option<f64>>, String> {
    let mut probe = sim.clone();
    if let Some(beat) = probe.last_beat() {
        return Ok(beat.metrics(probe.network()));
    }
    probe.run_beats(1).map_err(|e| e.to_string())?;
    probe.last_beat().map(|b| b.metrics(probe.network())).ok_or_else(|| "no beat could be analysed".into())
}

fn show(v: f64) -> String {
    if v.abs() >= 100.0 {
        format!("{v:.1}")
    } else if v.abs() >= 1.0 {
        format!("{v:.2}")
    } else {
        format!("{v:.4}")
    }
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m: f64, x| m.max(x.abs()))
}

/// Rows of J from its columns.
fn transpose(columns: &[Vec<f64>], rows: usize) -> Vec<Vec<f64>> {
    (0..rows).map(|i| columns.iter().map(|c| c[i]).collect()).collect()
}

/// JᵀJ and Jᵀr.
#[allow(clippy::needless_range_loop)] // index arithmetic reads as the formulas
fn normal_equations(j: &[Vec<f64>], r: &[f64], n: usize) -> (Vec<Vec<f64>>, Vec<f64>) {
    let mut a = vec![vec![0.0; n]; n];
    let mut g = vec![0.0; n];
    for (row, &ri) in j.iter().zip(r) {
        for k in 0..n {
            g[k] += row[k] * ri;
            for l in 0..n {
                a[k][l] += row[k] * row[l];
            }
        }
    }
    (a, g)
}

/// Eigenvalues and eigenvectors (columns) of a symmetric matrix by cyclic Jacobi rotations.
#[allow(clippy::needless_range_loop)] // index arithmetic reads as the formulas
fn symmetric_eigen(a: &[Vec<f64>]) -> (Vec<f64>, Vec<Vec<f64>>) {
    let n = a.len();
    let mut m = a.to_vec();
    let mut v: Vec<Vec<f64>> = (0..n).map(|i| (0..n).map(|k| if i == k { 1.0 } else { 0.0 }).collect()).collect();
    for _ in 0..100 {
        let off: f64 = (0..n)
            .flat_map(|i| (0..n).filter(move |&k| k != i).map(move |k| (i, k)))
            .map(|(i, k)| m[i][k] * m[i][k])
            .sum();
        let diag: f64 = (0..n).map(|i| m[i][i] * m[i][i]).sum();
        if off <= 1e-30 * diag.max(1e-300) {
            break;
        }
        for p in 0..n {
            for q in p + 1..n {
                if m[p][q].abs() <= 1e-300 {
                    continue;
                }
                let theta = (m[q][q] - m[p][p]) / (2.0 * m[p][q]);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..n {
                    let (mkp, mkq) = (m[k][p], m[k][q]);
                    m[k][p] = c * mkp - s * mkq;
                    m[k][q] = s * mkp + c * mkq;
                }
                for k in 0..n {
                    let (mpk, mqk) = (m[p][k], m[q][k]);
                    m[p][k] = c * mpk - s * mqk;
                    m[q][k] = s * mpk + c * mqk;
                }
                for row in v.iter_mut() {
                    let (vp, vq) = (row[p], row[q]);
                    row[p] = c * vp - s * vq;
                    row[q] = s * vp + c * vq;
                }
            }
        }
    }
    ((0..n).map(|i| m[i][i]).collect(), v)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

    use super::*;

    #[test]
    fn eigen_of_a_hand_computed_matrix() {
        // [[2, 1], [1, 2]] has eigenvalues 1 and 3.
        let (mut values, _) = symmetric_eigen(&[vec![2.0, 1.0], vec![1.0, 2.0]]);
        values.sort_by(f64::total_cmp);
        assert!((values[0] - 1.0).abs() < 1e-12 && (values[1] - 3.0).abs() < 1e-12, "{values:?}");
    }
}
