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
//! With priors ([`Priors`]; on for the default parameter set) the fit is a
//! maximum a posteriori one: target rows weighted 1/[`TARGET_SIGMA`], plus
//! one row (u_k − μ_k)/σ_k per parameter ([`crate::sim::priors`]), each
//! parameter within its plausible range; the Jacobian is refreshed every
//! fifth step and Broyden-updated in between; the end
//! reports each parameter's uncertainty and drivers and, with targets
//! missed, the parameters that limited them (docs/fitting.md).
//! The heart rate is no unknown: a `hr_bpm` target sets `heart_rate` at once.
//! A [`FitJob`] is resumable ([`FitJob::advance`] runs evaluations up to a
//! step budget), so an app can spread a fit over frames; it reads no clock.
//! A model with a carotid baroreflex is fitted open loop and closed with a
//! reset reflex (`reflex_fit`); Heldt's sampled reflex is refused.

use std::collections::BTreeMap;

use super::beat::STEADY_STATE_TOLERANCE;
use super::elements::ParamScale;
use super::linalg;
use super::netlist::Netlist;
use super::network::Network;
use super::presets;
use super::priors::{
    Axis, Prior, filling_pressure, has_linear_prior, measurement_sd, prior_for, widen_to_filling_pressure,
};
use super::reflex_fit::ReflexLoop;
use super::shooting::SettleMethod;
use super::simulation::Simulation;
use super::steady_states;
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
/// With priors, a target's residual is its relative error over this: the
/// targets weigh (1e-3/σ_prior)² ≈ 1e-5 against the priors, so a target the
/// parameters can reach is met (to ~1e-6) and the priors choose among the
/// parameter sets that reach it, or the compromise when none does.
pub const TARGET_SIGMA: f64 = 1e-3;
/// With priors: stop when a step (on a fresh Jacobian) promises less than
/// this decrease of the cost, i.e. of −ln posterior \[nats\]: the posterior
/// would change by a factor below 1.0001.
const MAP_COST_TOLERANCE: f64 = 1e-4;
/// With priors: accepted steps between finite-difference Jacobians, the
/// Jacobian updated by Broyden's rank-one formula in between.
const BROYDEN_UPDATES: u32 = 4;
/// A posterior SD of u above this (a factor e³ either way): undetermined.
const UNDETERMINED_SD_U: f64 = 3.0;
/// Probe step of a parameter not fitted, in u.
const PROBE_STEP: f64 = 0.02;
/// A probed parameter is named if moving it alone would remove this share
/// of the unmet targets' squared error.
const HELPFUL_SHARE: f64 = 0.1;
/// Steps of the closed loop's settle per slice (a reflex model, after the fit).
const CLOSE_CHUNK_STEPS: u64 = 20_000;
/// Beats the closed loop may take to settle from the fitted orbit.
const MAX_CLOSE_BEATS: u64 = 1500;
/// Times a reflex model's fit is resumed with the closed loop's read-outs'
/// difference from the open loop's ([`FitJob`]'s closure bias).
const MAX_CLOSURE_CORRECTIONS: u32 = 2;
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
    TargetKind {
        key: "av_gradient_mean_mmhg",
        label: "Mean aortic-valve gradient",
        unit: "mmHg",
        min: 0.0,
        max: 150.0,
    },
];

/// A clinical input that is not itself a read-out: how the clinic writes a
/// measurement the model shows under another name (converted by
/// [`clinical_targets`]). `height_cm` and `weight_kg` go with the cardiac index.
pub const CLINICAL_INPUTS: &[TargetKind] = &[
    TargetKind {
        key: "lvidd_cm", label: "LV diastolic diameter (→ EDV, Teichholz)", unit: "cm", min: 2.0, max: 10.0
    },
    TargetKind { key: "e_over_e_prime", label: "E/e′ (→ wedge, Nagueh)", unit: "", min: 3.0, max: 40.0 },
    TargetKind {
        key: "ci_l_min_m2",
        label: "Cardiac index (→ CO with the BSA)",
        unit: "L/min/m²",
        min: 0.5,
        max: 10.0,
    },
    TargetKind { key: "height_cm", label: "Height (for the BSA)", unit: "cm", min: 100.0, max: 230.0 },
    TargetKind { key: "weight_kg", label: "Weight (for the BSA)", unit: "kg", min: 20.0, max: 300.0 },
];

/// Clinical inputs as the clinic writes them, turned into the model's
/// read-outs: `lvidd_cm` (LV internal diameter in diastole) → `edv_ml` by
/// Teichholz; `ci_l_min_m2` (cardiac index) → `co_l_min` with the BSA by
/// Mosteller from `height_cm` and `weight_kg`; `e_over_e_prime` (the Doppler
/// E/e′) → `pawp_mmhg` by Nagueh; `ef_percent` → `ef`. Other targets pass
/// unchanged. An input out of its range ([`CLINICAL_INPUTS`]) is an error
/// naming it.
pub fn clinical_targets(
    targets: Vec<Target>,
    height_cm: Option<f64>,
    weight_kg: Option<f64>,
) -> Result<Vec<Target>, String> {
    use super::units::{
        cardiac_output_from_index, mosteller_bsa_m2, percent_to_fraction, teichholz_volume_ml,
        wedge_from_e_over_e_prime_mmhg,
    };
    let within = |key: &str, value: f64| -> Result<f64, String> {
        match CLINICAL_INPUTS.iter().find(|k| k.key == key) {
            Some(k) if !(k.min..=k.max).contains(&value) => {
                Err(format!("{key} = {value} is outside [{}, {}] {}", k.min, k.max, k.unit).trim_end().to_string())
            }
            _ => Ok(value),
        }
    };
    let mut out = Vec::with_capacity(targets.len());
    for t in targets {
        let converted = match t.key.as_str() {
            "lvidd_cm" => Target::new("edv_ml", teichholz_volume_ml(within("lvidd_cm", t.value)?)),
            "ci_l_min_m2" => {
                let (Some(h), Some(w)) = (height_cm, weight_kg) else {
                    return Err(
                        "ci_l_min_m2 needs the height and weight (on the command line --height-cm and --weight-kg; BSA by Mosteller)"
                            .into(),
                    );
                };
                let (h, w) = (within("height_cm", h)?, within("weight_kg", w)?);
                Target::new(
                    "co_l_min",
                    cardiac_output_from_index(within("ci_l_min_m2", t.value)?, mosteller_bsa_m2(h, w)),
                )
            }
            "ef_percent" => Target::new("ef", percent_to_fraction(t.value)),
            "e_over_e_prime" => {
                Target::new("pawp_mmhg", wedge_from_e_over_e_prime_mmhg(within("e_over_e_prime", t.value)?))
            }
            _ => t,
        };
        out.push(converted);
    }
    Ok(out)
}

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
    // Ursino's beds: the splanchnic arterioles in the systemic resistance's place.
    ("sp.resistance", &["map_mmhg", "sbp_mmhg", "dbp_mmhg", "co_l_min", "sa_p_mean_mmhg"]),
    ("lv.ees", &["ef", "esv_ml", "sv_ml", "co_l_min", "lv_v_amp_ml", "sbp_mmhg"]),
    ("stressed_volume", &["edv_ml", "edp_mmhg", "cvp_mmhg", "pawp_mmhg", "lv_v_mean_ml", "sv_ml"]),
    ("blood.total_volume", &["edv_ml", "edp_mmhg", "cvp_mmhg", "pawp_mmhg", "lv_v_mean_ml", "sv_ml"]),
    ("ao.compliance", &["pp_mmhg", "ao_p_amp_mmhg", "dbp_mmhg"]),
    ("sa.compliance", &["pp_mmhg", "sa_p_amp_mmhg", "dbp_mmhg"]),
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
    // Both of Ursino's arteriolar beds move together in a patient: the
    // extrasplanchnic one joins the splanchnic (the priors share the change).
    if out.iter().any(|o| o == "sp.resistance") && have.iter().any(|h| h == "ep.resistance") {
        out.push("ep.resistance".into());
    }
    // Likewise Ursino's arterial compliance is the large arteries' and the
    // peripheral arterioles' together.
    if out.iter().any(|o| o == "sa.compliance") && have.iter().any(|h| h == "p.compliance") {
        out.push("p.compliance".into());
    }
    // The pulse pressure is the arterial compliance's and the proximal
    // aorta's characteristic impedance's (Ursino's resistance between its
    // large arteries and the periphery): a stiff old aorta raises both.
    let pulse = ["sbp_mmhg", "dbp_mmhg"].iter().all(|k| targets.iter().any(|t| t.key == *k));
    if pulse && out.iter().any(|o| o == "sa.compliance") && have.iter().any(|h| h == "sa_p.resistance") {
        out.push("sa_p.resistance".into());
    }
    // Ventricular remodelling: with a ventricular volume or filling pressure
    // among the targets the LV's EDPVR intercept and its stiffness (or scale)
    // are always fitted, beyond the count — the priors decide between a
    // remodelled ventricle and more blood.
    if targets.iter().any(|t| REMODELLING_TARGETS.contains(&t.key.as_str())) {
        for path in ["lv.v0", "lv.eed", "lv.p0", "pcd.v0"] {
            let is_edpvr = path == "lv.eed" || path == "lv.p0";
            let edpvr_taken = is_edpvr && out.iter().any(|o| o == "lv.eed" || o == "lv.p0");
            if !edpvr_taken && !out.iter().any(|o| o == path) && have.iter().any(|h| h == path) {
                out.push(path.to_string());
            }
        }
    }
    // A stenosis: a gradient across the aortic valve among the targets
    // brings the valve's resistance in.
    let gradient = targets.iter().any(|t| t.key.starts_with("av_gradient"));
    if gradient && have.iter().any(|h| h == "av.resistance") && !out.iter().any(|o| o == "av.resistance") {
        out.push("av.resistance".into());
    }
    out
}

/// Targets that bring the remodelling parameters into the default set.
const REMODELLING_TARGETS: &[&str] = &["edv_ml", "esv_ml", "edp_mmhg", "lv_v_mean_ml"];

/// Whether a fit adds the physiological priors ([`crate::sim::priors`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Priors {
    /// With the default parameter set: on; with a list given: off (a plain
    /// least-squares fit of exactly those parameters).
    #[default]
    Auto,
    /// Maximum a posteriori: target error plus the prior penalty, each
    /// parameter within its plausible range.
    On,
    /// Least squares on the targets only, within the allowed ranges.
    Off,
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
    /// With or without priors.
    pub priors: Priors,
}

impl FitSpec {
    /// A spec with the default parameters and budgets.
    pub fn new(targets: Vec<Target>) -> Self {
        Self {
            targets,
            params: Vec::new(),
            max_iterations: MAX_ITERATIONS,
            max_evaluations: MAX_EVALUATIONS,
            priors: Priors::Auto,
        }
    }

    /// Whether this spec fits with priors.
    pub fn uses_priors(&self) -> bool {
        match self.priors {
            Priors::Auto => self.params.is_empty(),
            Priors::On => true,
            Priors::Off => false,
        }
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
    /// Sits on a bound of its range (`"min"` / `"max"`): the plausible
    /// range with priors, the allowed range without.
    pub at_bound: Option<&'static str>,
    /// Its prior (with priors).
    pub prior: Option<Prior>,
    /// The range it was kept in.
    pub range: (f64, f64),
    /// One SD of its uncertainty (parameter's unit, first order): how far
    /// it moves for the targets' typical measurement errors
    /// ([`crate::sim::priors::measurement_sd`]) and, with priors, the
    /// prior's spread; `None` if the data leave it undetermined.
    pub sd: Option<f64>,
    /// The share of its variance each target accounts for (largest first,
    /// those of at least 5 %); the rest is the prior's.
    pub drivers: Vec<(String, f64)>,
    /// The prior's share of its variance (1: the targets say nothing about
    /// it, 0: they fix it).
    pub prior_share: f64,
}

/// A parameter whose range, or absence from the fit, kept a target from
/// being met.
#[derive(Clone, Debug, PartialEq)]
pub struct Limit {
    /// The parameter.
    pub path: String,
    /// `"at_max"`, `"at_min"` (it sits on its range's end) or `"not_fitted"`.
    pub kind: &'static str,
    /// The unmet targets it would bring closer.
    pub targets: Vec<String>,
    /// Which way it would have to go: +1 higher, −1 lower.
    pub direction: f64,
    /// One sentence.
    pub advice: String,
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
    /// Whether the fit used priors (maximum a posteriori).
    pub priors: bool,
    /// Parameters that limited the fit (when targets are not met).
    pub limits: Vec<Limit>,
    /// A reflex model: the reflex's targets, fitted as open-loop parameters
    /// (their closed-loop values follow from `reflex_settings`).
    pub controlled: Vec<String>,
    /// A reflex model: the reset reflex (set points, basal values) that
    /// holds the fitted state as its rest.
    pub reflex_settings: Vec<(String, f64)>,
    /// The fitted model.
    pub netlist: Netlist,
    /// The time step the fit ran at \[s\]: the model's, or with a heart-rate
    /// target the nearest one that makes a beat a whole number of steps.
    pub dt: f64,
}

impl FitResult {
    /// `--set` arguments that reproduce the fit (`lv.ees=1.234`), heart rate first.
    pub fn set_args(&self) -> Vec<String> {
        self.settings().iter().map(|(path, v)| format!("{path}={v}")).collect()
    }

    /// The parameter values that make the fitted patient, by path: what
    /// [`Self::set_args`] writes.
    pub fn settings(&self) -> Vec<(String, f64)> {
        self.params
            .iter()
            .filter(|p| !self.controlled.contains(&p.path))
            .map(|p| (p.path.clone(), p.value))
            .chain(self.reflex_settings.iter().cloned())
            .collect()
    }
}

/// The largest relative difference between two lists of set-changes on the
/// same parameters in the same order (`None`: the lists differ otherwise).
pub fn changes_drift(shipped: &[presets::Change], fitted: &[presets::Change]) -> Option<f64> {
    if shipped.len() != fitted.len() {
        return None;
    }
    shipped.iter().zip(fitted).try_fold(0.0_f64, |worst, (a, b)| {
        let (Some(x), Some(y)) = (a.set, b.set) else { return None };
        (a.param == b.param && a.models == b.models).then(|| worst.max((x - y).abs() / x.abs().max(1e-300)))
    })
}

/// A fitted patient ([`presets::ScenarioFit`]) fitted again from its base
/// model with the default parameters and priors: the fit's result and the
/// scenario changes it gives (every setting of [`FitResult::settings`], on
/// that model only). An error if the scenario has no fit or it does not
/// converge.
pub fn refit_scenario(scenario: &presets::Scenario) -> Result<(FitResult, Vec<presets::Change>), String> {
    let recipe =
        scenario.fit.as_ref().ok_or_else(|| format!("scenario \"{}\" is not a fitted patient", scenario.name))?;
    let netlist = presets::model(&recipe.model).map_err(|e| e.to_string())?;
    let scheme = super::Scheme::default();
    let sim = Simulation::new(netlist, scheme, scheme.default_dt()).map_err(|e| e.to_string())?;
    let targets = recipe.targets.iter().map(|t| Target::new(t.metric.clone(), t.value)).collect();
    let result = fit(&sim, FitSpec::new(targets))?;
    if result.verdict != Verdict::Converged {
        return Err(format!("scenario \"{}\": {}", scenario.name, result.message));
    }
    let changes = result
        .settings()
        .into_iter()
        .map(|(param, value)| presets::Change {
            param: Some(param),
            scale: None,
            set: Some(value),
            driver: None,
            models: vec![recipe.model.clone()],
        })
        .collect();
    Ok((result, changes))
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
    /// After the fit, targets unmet: probing the parameters not fitted
    /// (the next candidate, the columns found so far).
    Probe { next: usize, found: Vec<(usize, Vec<f64>)> },
    /// A reflex model: the closed loop settling from the fitted orbit.
    Close { sim: Box<Simulation>, beats: u64, settings: Vec<(String, f64)> },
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
    axes: Vec<Axis>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    initial: Vec<f64>,
    scales: Vec<f64>,
    /// With priors: each parameter's, and the target rows' weight 1/[`TARGET_SIGMA`].
    priors: Option<Vec<Prior>>,
    weight: f64,
    /// Parameters not fitted that might help an unmet target (probed at the end).
    probe: Vec<(String, Axis)>,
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
    /// Broyden updates since the last finite-difference Jacobian.
    jacobian_age: u32,
    /// The probes' columns, once done.
    probed: Option<Vec<(usize, Vec<f64>)>>,
    /// A reflex model's loop (the fit runs on its open loop).
    reflex: Option<ReflexLoop>,
    /// A reflex model as given (shown until the loop is closed).
    original: Option<Simulation>,
    /// The closed loop at the end: the model, the reflex's settings, its read-outs.
    closed: Option<ClosedLoop>,
    /// Beats the closed loop took to settle (the last closing).
    close_beats: u64,
    /// A reflex model: the closed loop's read-outs minus the open loop's at
    /// the same fitted point, added to the open loop's read-outs in the
    /// residuals (zero until a closing shows a difference).
    closure_bias: Vec<f64>,
    /// Times the fit was resumed with a new closure bias.
    closure_corrections: u32,
    result: Option<FitResult>,
}

impl FitJob {
    /// Checks `spec` against the model `sim` runs and prepares the fit
    /// (nothing runs yet). `sim` is the starting model: its parameters are
    /// the initial guess, its state the first warm start.
    pub fn new(sim: &Simulation, spec: FitSpec) -> Result<Self, String> {
        if spec.targets.is_empty() {
            return Err("give at least one target (e.g. sbp_mmhg=120)".into());
        }
        if !sim.network().has_controllers() {
            let readouts = healthy_readouts(sim);
            return Self::build(sim, spec, healthy_values(sim.network()), readouts, None);
        }
        // A reflex model: fit the open loop at its operating point, then close it.
        let (reflex, open, _) = ReflexLoop::open(sim)?;
        let mut healthy = healthy_values(open.network());
        if let Some(h) = presets::model(&sim.network().netlist().name)
            .ok()
            .and_then(|n| Simulation::new(n, sim.scheme(), sim.dt()).ok())
            .and_then(|h| ReflexLoop::open(&h).ok())
        {
            healthy.extend(h.2);
        }
        let readouts = healthy_readouts(sim);
        let mut job = Self::build(&open, spec, healthy, readouts, Some(reflex))?;
        job.original = Some(sim.clone());
        Ok(job)
    }

    /// [`Self::new`] on a model without a reflex (the open loop of one with
    /// `reflex`), the priors centred on `healthy`, the EDPVR ranges reaching
    /// plausible filling pressures from the healthy model's `readouts`
    /// (`None`: the starting model's).
    fn build(
        sim: &Simulation,
        spec: FitSpec,
        healthy: BTreeMap<String, f64>,
        readouts: Option<BTreeMap<String, Option<f64>>>,
        reflex: Option<ReflexLoop>,
    ) -> Result<Self, String> {
        let network = sim.network();
        let mut base = sim.clone();
        let mut heart_rate = None;
        let mut targets = Vec::new();
        let probe = probe_metrics(&base)?;
        let healthy_readouts = readouts.as_ref().unwrap_or(&probe);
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
        let with_priors = spec.uses_priors();
        let (mut units, mut lower, mut upper, mut initial) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let (mut axes, mut priors) = (Vec::new(), Vec::new());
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
            let linear = has_linear_prior(path);
            if !linear && (d.scale != ParamScale::Positive || d.min <= 0.0 || d.value <= 0.0) {
                return Err(format!(
                    "parameter {path} may be zero or negative: a fit moves parameters by factors (on a log scale), pick strictly positive ones (resistances, compliances, elastances, stressed volume) or a ventricle's EDPVR intercept (lv.v0, rv.v0)"
                ));
            }
            if path.ends_with(".backflow_factor") {
                return Err(format!("parameter {path} is a valve's competence switch, not a fittable number"));
            }
            let centre = healthy.get(path).copied().unwrap_or(d.value);
            let prior = prior_for(path, centre, d.min, d.max).or_else(|| prior_for(path, d.value, d.min, d.max));
            // An EDPVR stiffness or scale may reach a real ventricle's filling
            // pressures even where the healthy model's is far from them.
            let prior = prior.map(|p| match filling_pressure(path) {
                Some((key, plausible)) => match healthy_readouts.get(key).copied().flatten() {
                    Some(edp) => widen_to_filling_pressure(p, edp, plausible, d.min, d.max),
                    None => p,
                },
                None => p,
            });
            if with_priors && prior.is_none() {
                return Err(format!("parameter {path} has no prior: its healthy value {centre} does not suit one"));
            }
            let axis = prior.as_ref().map_or(Axis::Log, |p| p.axis);
            let (lo, hi) = match &prior {
                Some(p) if with_priors => (p.min, p.max),
                _ => (d.min, d.max),
            };
            if axis == Axis::Log && lo <= 0.0 {
                return Err(format!("parameter {path}: its range reaches zero"));
            }
            units.push(d.unit);
            axes.push(axis);
            lower.push(axis.to_u(lo));
            upper.push(axis.to_u(hi));
            initial.push(d.value.clamp(lo, hi));
            priors.push(prior);
        }
        let priors: Vec<Prior> = if with_priors { priors.into_iter().flatten().collect() } else { Vec::new() };
        let scales = targets.iter().map(|t| residual_scale(&t.key, t.value)).collect();
        let m = targets.len();
        let probe = probe_candidates(network, &params, &targets, &healthy);
        Ok(Self {
            base,
            spec,
            params,
            units,
            axes,
            lower,
            upper,
            initial,
            scales,
            priors: with_priors.then_some(priors),
            weight: if with_priors { 1.0 / TARGET_SIGMA } else { 1.0 },
            probe,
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
            jacobian_age: 0,
            probed: None,
            reflex,
            original: None,
            closed: None,
            close_beats: 0,
            closure_bias: vec![0.0; m],
            closure_corrections: 0,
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
        if let Some(original) = &self.original {
            // A reflex model: its open loop is not the model the user runs.
            return self.closed.as_ref().map_or(original, |c| &c.sim);
        }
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
                let u = self.initial_u();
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
                let m = self.targets.len();
                let mut column: Vec<f64> = match self.evaluate(&p.sim, &u) {
                    Ok(q) => q.r[..m].iter().zip(&p.r[..m]).map(|(a, b)| (a - b) / h).collect(),
                    // A parameter whose nudge breaks the model: no information along it.
                    Err(_) => vec![0.0; m],
                };
                // The prior's rows, exactly: ∂((u_l − μ_l)/σ_l)/∂u_k = δ_kl/σ_l.
                if let Some(priors) = &self.priors {
                    column.extend((0..priors.len()).map(|l| if l == k { 1.0 / priors[l].sd_u() } else { 0.0 }));
                }
                columns.push(column);
                if columns.len() == self.params.len() {
                    self.jacobian = Some(transpose(&columns, p.r.len()));
                    self.jacobian_age = 0;
                    self.phase = Phase::Trial { lambda: self.lambda };
                } else {
                    self.phase = Phase::Jacobian { columns };
                }
            }
            Phase::Trial { lambda } => self.trial(lambda),
            Phase::Probe { next, found } => self.probe_step(next, found),
            Phase::Close { sim, beats, settings } => self.close_step(*sim, beats, settings),
        }
    }

    /// The unknowns of the starting values.
    fn initial_u(&self) -> Vec<f64> {
        self.initial.iter().zip(&self.axes).map(|(v, a)| a.to_u(*v)).collect()
    }

    /// After a point is accepted: done, or a Jacobian there.
    fn next_after_accept(&mut self) -> Phase {
        let Some(p) = &self.current else { return Phase::Done };
        let m = self.targets.len();
        if max_abs(&p.r[..m]) <= CONVERGED_RESIDUAL * self.weight || self.params.is_empty() {
            return Phase::Done;
        }
        if self.iterations >= self.spec.max_iterations || self.evaluations >= self.spec.max_evaluations {
            return Phase::Done;
        }
        Phase::Jacobian { columns: Vec::new() }
    }

    #[allow(clippy::needless_range_loop)] // index arithmetic reads as the formulas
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
        let solved = if self.priors.is_some() {
            // Active set: a parameter on a bound that the gradient pushes
            // outwards stays there; the step solves for the others (so it is
            // a descent step, not a projection of one).
            let free: Vec<usize> = (0..n)
                .filter(|&k| {
                    let at_upper = p.u[k] >= self.upper[k] - 1e-12 && g[k] < 0.0;
                    let at_lower = p.u[k] <= self.lower[k] + 1e-12 && g[k] > 0.0;
                    !(at_upper || at_lower)
                })
                .collect();
            let reduced: Vec<Vec<f64>> = free.iter().map(|&k| free.iter().map(|&l| m[k][l]).collect()).collect();
            let rhs: Vec<f64> = free.iter().map(|&k| neg_g[k]).collect();
            linalg::solve(&reduced, &rhs, LM_PIVOT_FLOOR).map(|x| {
                let mut full = vec![0.0; n];
                for (i, &k) in free.iter().enumerate() {
                    full[k] = x[i];
                }
                full
            })
        } else {
            linalg::solve(&m, &neg_g, LM_PIVOT_FLOOR)
        };
        let Some(mut delta) = solved else {
            return self.reject(lambda);
        };
        let longest = delta.iter().fold(0.0, |s: f64, v| s.max(v.abs()));
        if longest > MAX_LOG_STEP {
            delta.iter_mut().for_each(|d| *d *= MAX_LOG_STEP / longest);
        }
        let u: Vec<f64> = (0..n).map(|k| (p.u[k] + delta[k]).clamp(self.lower[k], self.upper[k])).collect();
        let moved = u.iter().zip(&p.u).fold(0.0, |s: f64, (a, b)| s.max((a - b).abs()));
        if self.priors.is_some() {
            // A posterior's minimum has a cost above zero: stop when the
            // linear model promises (almost) nothing more.
            let step: Vec<f64> = (0..n).map(|k| u[k] - p.u[k]).collect();
            let predicted = -(0..n)
                .map(|k| g[k] * step[k] + 0.5 * step[k] * (0..n).map(|l| a[k][l] * step[l]).sum::<f64>())
                .sum::<f64>();
            let clipped = (0..n).any(|k| (u[k] - (p.u[k] + delta[k])).abs() > 1e-12);
            if predicted <= MAP_COST_TOLERANCE && clipped {
                // A bound cut the step short: try a more cautious one.
                return self.reject(lambda);
            }
            if predicted <= MAP_COST_TOLERANCE {
                if self.jacobian_age > 0 {
                    // Confirm on a fresh Jacobian (the one the uncertainty uses).
                    self.iterations -= 1;
                    self.phase = Phase::Jacobian { columns: Vec::new() };
                    return;
                }
                self.stalled = true;
                return self.finish();
            }
        }
        if moved <= 1e-12 {
            // Nothing left to move (at the bounds, or at a minimum).
            self.stalled = true;
            return self.finish();
        }
        match self.evaluate(&p.sim, &u) {
            Ok(q) if q.cost < p.cost => {
                let gain = (p.cost - q.cost) / p.cost.max(1e-300);
                self.lambda = (lambda / 3.0).max(1e-9);
                let m = self.targets.len();
                let broyden = self.priors.is_some() && self.jacobian_age < BROYDEN_UPDATES;
                if broyden {
                    // J += (Δr − J δ) δᵀ / δᵀδ on the target rows (the prior's are exact).
                    let step: Vec<f64> = (0..n).map(|k| q.u[k] - p.u[k]).collect();
                    let dd: f64 = step.iter().map(|v| v * v).sum();
                    if let Some(jm) = &mut self.jacobian
                        && dd > 0.0
                    {
                        for i in 0..m {
                            let predicted: f64 = (0..n).map(|k| jm[i][k] * step[k]).sum();
                            let miss = (q.r[i] - p.r[i]) - predicted;
                            for k in 0..n {
                                jm[i][k] += miss * step[k] / dd;
                            }
                        }
                    }
                }
                self.current = Some(q);
                if gain < 1e-10 && moved < 1e-8 {
                    self.stalled = true;
                    return self.finish();
                }
                self.phase = self.next_after_accept();
                if broyden && matches!(self.phase, Phase::Jacobian { .. }) {
                    self.jacobian_age += 1;
                    self.phase = Phase::Trial { lambda: self.lambda };
                }
            }
            _ if self.jacobian_age > 0 => {
                // An updated Jacobian misled the step: a fresh one first.
                self.phase = Phase::Jacobian { columns: Vec::new() };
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
            sim.set_param(path, self.value_of(k, u[k])).map_err(|e| e.to_string())?;
        }
        let values = self.settle_and_read(&mut sim)?;
        let (r, cost) = self.residuals(&values, u);
        if !cost.is_finite() {
            return Err("a read-out is not finite".into());
        }
        Ok(Point { u: u.to_vec(), values, r, cost, sim })
    }

    /// Target `i`'s residual for the read-out `y` of the fitted (open-loop)
    /// model: its miss, closure bias included, in units of the target's scale
    /// times the fit's weight.
    fn target_residual(&self, i: usize, y: f64) -> f64 {
        (y + self.closure_bias[i] - self.targets[i].value) / self.scales[i] * self.weight
    }

    /// The residual vector (targets, then priors) and the cost at `u` with read-outs `values`.
    fn residuals(&self, values: &[f64], u: &[f64]) -> (Vec<f64>, f64) {
        let mut r: Vec<f64> = values.iter().enumerate().map(|(i, &y)| self.target_residual(i, y)).collect();
        if let Some(priors) = &self.priors {
            r.extend(priors.iter().zip(u).map(|(prior, &uk)| (uk - prior.axis.to_u(prior.centre)) / prior.sd_u()));
        }
        let cost = 0.5 * r.iter().map(|v| v * v).sum::<f64>();
        (r, cost)
    }

    /// The parameter value of unknown `k` at `u`, within its range.
    fn value_of(&self, k: usize, u: f64) -> f64 {
        let axis = self.axes[k];
        let (lo, hi) = (axis.from_u(self.lower[k]), axis.from_u(self.upper[k]));
        axis.from_u(u.clamp(self.lower[k], self.upper[k])).clamp(lo, hi)
    }

    fn fail(&mut self, message: String) {
        self.phase = Phase::Done;
        let netlist = self.base.network().netlist().clone();
        self.result = Some(FitResult {
            verdict: Verdict::TargetsNotMet,
            message,
            params: self.fitted_params(&self.initial_u(), None),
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
            priors: self.priors.is_some(),
            limits: Vec::new(),
            controlled: Vec::new(),
            reflex_settings: Vec::new(),
            netlist,
            dt: self.base.dt(),
        });
    }

    /// The fitted parameters at `u`; with the data Jacobian `j` (target rows,
    /// as the fit weighs them) also their uncertainty and drivers.
    fn fitted_params(&self, u: &[f64], j: Option<&[Vec<f64>]>) -> Vec<FittedParam> {
        let mut out = Vec::new();
        if let Some((initial, value)) = self.heart_rate {
            out.push(FittedParam {
                path: "heart_rate".into(),
                unit: Unit::HeartRate,
                initial,
                value,
                at_bound: None,
                prior: None,
                range: (value, value),
                sd: None,
                drivers: Vec::new(),
                prior_share: 0.0,
            });
        }
        let spread = j.and_then(|j| self.posterior_spread(j));
        for (k, path) in self.params.iter().enumerate() {
            let at_bound = if u[k] <= self.lower[k] + 1e-9 {
                Some("min")
            } else if u[k] >= self.upper[k] - 1e-9 {
                Some("max")
            } else {
                None
            };
            let value = self.value_of(k, u[k]);
            let axis = self.axes[k];
            let (sd, drivers, prior_share) = match &spread {
                Some((sd_u, shares, prior_shares)) => {
                    let mut drivers: Vec<(String, f64)> = self
                        .targets
                        .iter()
                        .zip(&shares[k])
                        .filter(|(_, s)| **s >= 0.05)
                        .map(|(t, s)| (t.key.clone(), *s))
                        .collect();
                    drivers.sort_by(|a, b| b.1.total_cmp(&a.1));
                    let sd = (sd_u[k].is_finite() && sd_u[k] < UNDETERMINED_SD_U).then(|| axis.spread(value, sd_u[k]));
                    (sd, drivers, prior_shares[k])
                }
                None => (None, Vec::new(), if self.priors.is_some() { 1.0 } else { 0.0 }),
            };
            out.push(FittedParam {
                path: path.clone(),
                unit: self.units[k],
                initial: self.initial[k],
                value,
                at_bound,
                prior: self.priors.as_ref().map(|p| p[k].clone()),
                range: (axis.from_u(self.lower[k]), axis.from_u(self.upper[k])),
                sd,
                drivers,
                prior_share,
            });
        }
        out
    }

    /// Posterior spread at the optimum (Laplace): Σ = (J_cᵀJ_c + P)⁻¹ with
    /// J_c the target rows in units of each target's measurement SD and P
    /// the priors' precision (none without priors). Returns each unknown's
    /// SD, the share of its variance each target accounts for and the
    /// prior's share (they add up to 1). `None` if Σ does not exist.
    #[allow(clippy::needless_range_loop)] // index arithmetic reads as the formulas
    fn posterior_spread(&self, j: &[Vec<f64>]) -> Option<Spread> {
        let (n, m) = (self.params.len(), self.targets.len());
        if n == 0 || j.len() < m {
            return None;
        }
        // ∂y_i/∂u_k in measurement SDs: J_ik / weight · s_i / σ_i.
        let jc: Vec<Vec<f64>> = (0..m)
            .map(|i| {
                let t = &self.targets[i];
                let f = self.scales[i] / self.weight / measurement_sd(&t.key, t.value);
                (0..n).map(|k| j[i][k] * f).collect()
            })
            .collect();
        let prior_precision: Vec<f64> = match &self.priors {
            Some(p) => p.iter().map(|p| 1.0 / (p.sd_u() * p.sd_u())).collect(),
            None => vec![0.0; n],
        };
        let mut h = vec![vec![0.0; n]; n];
        for k in 0..n {
            for l in 0..n {
                h[k][l] = (0..m).map(|i| jc[i][k] * jc[i][l]).sum();
            }
            h[k][k] += prior_precision[k];
        }
        let mut sigma = vec![vec![0.0; n]; n];
        for l in 0..n {
            let e: Vec<f64> = (0..n).map(|k| if k == l { 1.0 } else { 0.0 }).collect();
            let col = linalg::solve(&h, &e, LM_PIVOT_FLOOR)?;
            for k in 0..n {
                sigma[k][l] = col[k];
            }
        }
        let mut sd = Vec::with_capacity(n);
        let mut shares = Vec::with_capacity(n);
        let mut prior_shares = Vec::with_capacity(n);
        for k in 0..n {
            let var = sigma[k][k];
            if !(var.is_finite() && var > 0.0) {
                return None;
            }
            sd.push(var.sqrt());
            // Σ = Σ (J_cᵀJ_c + P) Σ: target i's part (Σ J_cᵀ)_ki², the prior's Σ_kl² P_l.
            shares.push(
                (0..m)
                    .map(|i| {
                        let kki: f64 = (0..n).map(|l| sigma[k][l] * jc[i][l]).sum();
                        kki * kki / var
                    })
                    .collect(),
            );
            prior_shares.push((0..n).map(|l| sigma[k][l] * sigma[k][l] * prior_precision[l]).sum::<f64>() / var);
        }
        Some((sd, shares, prior_shares))
    }

    /// The fit has ended at its best point: probes the parameters not
    /// fitted if targets are unmet (and the budget allows), then concludes.
    fn finish(&mut self) {
        self.phase = Phase::Done;
        let Some(p) = &self.current else {
            return self.fail("the fit ended before its first evaluation".into());
        };
        let m = self.targets.len();
        let unmet = p.r[..m].iter().any(|r| r.abs() > MET_TOLERANCE * self.weight);
        let room = self.evaluations as usize + self.probe.len() <= self.spec.max_evaluations as usize;
        if unmet && room && !self.probe.is_empty() && self.probed.is_none() {
            self.phase = Phase::Probe { next: 0, found: Vec::new() };
            return;
        }
        if let Some(reflex) = &self.reflex
            && self.closed.is_none()
        {
            let fitted: Vec<(String, f64)> =
                self.params.iter().enumerate().map(|(k, path)| (path.clone(), self.value_of(k, p.u[k]))).collect();
            let mut fitted = fitted;
            fitted.push(("heart_rate".into(), p.sim.network().heart_rate_bpm()));
            match reflex.close(&p.sim, &fitted) {
                Ok(c) => self.phase = Phase::Close { sim: Box::new(c.sim), beats: 0, settings: c.settings },
                Err(e) => {
                    let sim = self.original.clone().unwrap_or_else(|| self.base.clone());
                    self.closed = Some(ClosedLoop { sim, settings: Vec::new(), values: Err(e) });
                    self.finish();
                }
            }
            return;
        }
        let found = self.probed.clone().unwrap_or_default();
        self.conclude(&found);
    }

    /// A slice of the closed loop's settle (a reflex model, after the fit):
    /// beats at the model's step from the warm start at the fitted orbit,
    /// until the beat-to-beat change is below the steady-state tolerance.
    fn close_step(&mut self, mut sim: Simulation, mut beats: u64, settings: Vec<(String, f64)>) {
        let before = sim.steps();
        let values = loop {
            if let Err(e) = sim.run_beats(1) {
                break Err(e.to_string());
            }
            beats += 1;
            if sim.is_steady(STEADY_STATE_TOLERANCE) {
                self.close_beats = beats;
                break self.read(&sim);
            }
            if beats >= MAX_CLOSE_BEATS {
                self.close_beats = beats;
                break Err(format!("the closed loop did not settle within {MAX_CLOSE_BEATS} beats"));
            }
            if sim.steps() - before >= CLOSE_CHUNK_STEPS {
                self.steps += sim.steps() - before;
                self.phase = Phase::Close { sim: Box::new(sim), beats, settings };
                return;
            }
        };
        self.steps += sim.steps().saturating_sub(before).max(1);
        if let Ok(closed) = &values
            && self.resume_with_closure_bias(closed)
        {
            return;
        }
        self.closed = Some(ClosedLoop { sim, settings, values });
        self.finish();
    }

    /// After a closing whose read-outs `closed` differ from the open loop's
    /// at the same point by more than a quarter of the tolerance, while the
    /// open loop met every target: the difference (the beat's ripple of the
    /// effectors, which the closing's mean-value reset does not hold) joins
    /// the closure bias and the fit resumes from its best point, on its last
    /// Jacobian (a constant shift does not change it), to be closed again.
    /// At most [`MAX_CLOSURE_CORRECTIONS`] times. Returns whether it resumed.
    fn resume_with_closure_bias(&mut self, closed: &[f64]) -> bool {
        let Some(p) = self.current.clone() else { return false };
        let m = self.targets.len();
        let open_met = p.r[..m].iter().all(|r| r.abs() <= MET_TOLERANCE * self.weight);
        let differs = (0..m).any(|i| ((closed[i] - p.values[i]) / self.scales[i]).abs() > 0.25 * MET_TOLERANCE);
        if !open_met || !differs || self.closure_corrections >= MAX_CLOSURE_CORRECTIONS || self.jacobian.is_none() {
            return false;
        }
        self.closure_corrections += 1;
        // The closed loop's read-outs are the open loop's plus a difference
        // that varies slowly with the parameters: its latest value.
        for (bias, (c, o)) in self.closure_bias.iter_mut().zip(closed.iter().zip(&p.values)) {
            *bias = c - o;
        }
        let (r, cost) = self.residuals(&p.values, &p.u);
        self.current = Some(Point { r, cost, ..p });
        self.stalled = false;
        self.phase = Phase::Trial { lambda: self.lambda };
        true
    }

    /// The targets' read-outs of `sim`'s last beat.
    fn read(&self, sim: &Simulation) -> Result<Vec<f64>, String> {
        let metrics = sim.last_beat().map(|b| b.metrics(sim.network())).ok_or("no beat analysed")?;
        self.targets
            .iter()
            .map(|t| {
                metrics
                    .get(&t.key)
                    .copied()
                    .flatten()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| format!("the read-out {} is missing", t.key))
            })
            .collect()
    }

    /// One probe: the target rows' change along candidate `next`.
    fn probe_step(&mut self, next: usize, mut found: Vec<(usize, Vec<f64>)>) {
        let (Some(p), Some((path, axis))) = (self.current.clone(), self.probe.get(next).cloned()) else {
            self.probed = Some(found);
            return self.finish();
        };
        let m = self.targets.len();
        if let Ok(value) = p.sim.network().param(&path) {
            let nudged = axis.from_u(axis.to_u(value) + PROBE_STEP);
            let mut sim = p.sim.clone();
            self.evaluations += 1;
            if sim.set_param(&path, nudged).is_ok()
                && let Ok(values) = self.settle_and_read(&mut sim)
            {
                let column: Vec<f64> = (0..m)
                    .map(|i| {
                        let r = self.target_residual(i, values[i]);
                        (r - p.r[i]) / PROBE_STEP
                    })
                    .collect();
                found.push((next, column));
            }
        }
        if next + 1 >= self.probe.len() {
            self.probed = Some(found);
            self.finish();
        } else {
            self.phase = Phase::Probe { next: next + 1, found };
        }
    }

    /// The result at the best point.
    fn conclude(&mut self, found: &[(usize, Vec<f64>)]) {
        self.phase = Phase::Done;
        let Some(p) = self.current.clone() else {
            return self.fail("the fit ended before its first evaluation".into());
        };
        let params = self.fitted_params(&p.u, self.jacobian.as_deref());
        // A reflex model's read-outs are its closed loop's.
        let closed_values = self.closed.as_ref().and_then(|c| c.values.as_ref().ok()).cloned();
        let values = closed_values.clone().unwrap_or_else(|| p.values.clone());
        let targets: Vec<TargetResult> = self
            .targets
            .iter()
            .zip(&values)
            .zip(&self.scales)
            .map(|((t, &y), &s)| TargetResult {
                key: t.key.clone(),
                target: t.value,
                achieved: y,
                rel_error: (y - t.value) / t.value.abs().max(1e-300),
                met: ((y - t.value) / s).abs() <= MET_TOLERANCE,
            })
            .collect();
        let (singular_values, mut flat_directions) = match &self.jacobian {
            Some(j) if !self.params.is_empty() => self.identifiability(j),
            _ => (Vec::new(), Vec::new()),
        };
        // With priors the posterior has no flat direction; the data's own
        // flat directions are those the priors settle (named in the message).
        let mut settled_by_prior: Vec<Vec<String>> = Vec::new();
        if self.priors.is_some()
            && let Some(j) = &self.jacobian
        {
            settled_by_prior = self.identifiability(&j[..self.targets.len()]).1;
            flat_directions.clear();
        }
        let unmet: Vec<&TargetResult> = targets.iter().filter(|t| !t.met).collect();
        let limits = if unmet.is_empty() { Vec::new() } else { self.limits(&p, &params, found) };
        let describe = |t: &TargetResult| {
            format!("{} {} (asked {}, {:+.2} %)", t.key, show(t.achieved), show(t.target), 100.0 * t.rel_error)
        };
        let flats: Vec<String> = flat_directions.iter().map(|d| d.join(" with ")).collect();
        let range_word = if self.priors.is_some() { "plausible" } else { "allowed" };
        let (verdict, mut message) = if !unmet.is_empty() {
            let list: Vec<String> = unmet.iter().map(|t| describe(t)).collect();
            let bounds: Vec<String> = params
                .iter()
                .filter_map(|p| p.at_bound.map(|b| format!("{} at its {range_word} {b} {}", p.path, show(p.value))))
                .collect();
            let mut m = format!(
                "targets not all met: {} — the closest the fitted parameters reach{}",
                list.join("; "),
                if self.stalled { "" } else { " within the budget" }
            );
            if !bounds.is_empty() {
                m.push_str(&format!(" ({})", bounds.join(", ")));
            }
            if let Some(c) = contradiction(&self.targets) {
                m.push_str(&format!("; {c}"));
            }
            if !limits.is_empty() {
                let advice: Vec<&str> = limits.iter().map(|l| l.advice.as_str()).collect();
                m.push_str(&format!("; limited by: {}", advice.join("; ")));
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
        } else if self.priors.is_some() {
            let by_prior: Vec<&str> = params.iter().filter(|p| p.prior_share > 0.9).map(|p| p.path.as_str()).collect();
            let mut m = format!(
                "converged: every target within {} %, the most probable patient given the priors",
                100.0 * MET_TOLERANCE
            );
            if !by_prior.is_empty() {
                m.push_str(&format!(
                    " ({} set mostly by the prior: the targets say little about {})",
                    by_prior.join(", "),
                    if by_prior.len() == 1 { "it" } else { "them" }
                ));
            }
            (Verdict::Converged, m)
        } else {
            (Verdict::Converged, format!("converged: every target within {} %", 100.0 * MET_TOLERANCE))
        };
        if verdict == Verdict::TargetsNotMet && !flats.is_empty() {
            message.push_str(&format!("; also not identifiable: {}", flats.join("; ")));
        }
        if !settled_by_prior.is_empty() {
            let list: Vec<String> = settled_by_prior.iter().map(|d| d.join(" with ")).collect();
            message.push_str(&format!("; the targets alone do not tell apart {} — the priors choose", list.join("; ")));
        }
        if let Some(c) = &self.closed {
            match &c.values {
                Ok(_) => message.push_str(&format!(
                    "; closed loop (settled in {} beats{}): the reflex reset to rest at the fitted state ({})",
                    self.close_beats,
                    match self.closure_corrections {
                        0 => String::new(),
                        n => format!(
                            ", after {n} correction{} for its difference from the open loop",
                            if n == 1 { "" } else { "s" }
                        ),
                    },
                    c.settings.iter().map(|(k, v)| format!("{k} = {}", show(*v))).collect::<Vec<_>>().join(", ")
                )),
                Err(e) => message
                    .push_str(&format!("; closing the reflex's loop failed ({e}): the values are the open loop's")),
            }
        }
        let netlist = match &self.closed {
            Some(c) if c.values.is_ok() => c.sim.network().netlist().clone(),
            _ => p.sim.network().netlist().clone(),
        };
        let (controlled, reflex_settings) = match (&self.reflex, &self.closed) {
            (Some(r), Some(c)) if c.values.is_ok() => (r.controlled(), c.settings.clone()),
            _ => (Vec::new(), Vec::new()),
        };
        self.result = Some(FitResult {
            controlled,
            reflex_settings,
            verdict,
            message,
            params,
            targets,
            iterations: self.iterations,
            evaluations: self.evaluations,
            steps: self.steps,
            singular_values,
            flat_directions,
            priors: self.priors.is_some(),
            limits,
            netlist,
            dt: self.base.dt(),
        });
    }

    /// The parameters that limited the fit: fitted ones on their range's
    /// end that the unmet targets push outwards, and probed ones not fitted
    /// whose change alone would cut the unmet error by at least
    /// [`HELPFUL_SHARE`].
    #[allow(clippy::needless_range_loop)] // index arithmetic reads as the formulas
    fn limits(&self, p: &Point, params: &[FittedParam], found: &[(usize, Vec<f64>)]) -> Vec<Limit> {
        let m = self.targets.len();
        let unmet: Vec<usize> = (0..m).filter(|&i| p.r[i].abs() > MET_TOLERANCE * self.weight).collect();
        let r: Vec<f64> = (0..m).map(|i| if unmet.contains(&i) { p.r[i] } else { 0.0 }).collect();
        let rr: f64 = r.iter().map(|v| v * v).sum();
        let helped = |column: &dyn Fn(usize) -> f64, direction: f64| -> Vec<String> {
            let mut named: Vec<(usize, f64)> =
                unmet.iter().map(|&i| (i, -column(i) * direction * r[i])).filter(|(_, gain)| *gain > 0.0).collect();
            named.sort_by(|a, b| b.1.total_cmp(&a.1));
            named.into_iter().map(|(i, _)| self.targets[i].key.clone()).collect()
        };
        let mut out = Vec::new();
        let offset = usize::from(self.heart_rate.is_some());
        if let Some(j) = &self.jacobian {
            for k in 0..self.params.len() {
                let Some(bound) = params.get(k + offset).and_then(|q| q.at_bound) else { continue };
                let g: f64 = (0..m).map(|i| j[i][k] * r[i]).sum();
                let direction = if bound == "max" { 1.0 } else { -1.0 };
                // Moving outwards (direction) lowers the unmet cost: g·direction < 0.
                if g * direction >= 0.0 {
                    continue;
                }
                let targets = helped(&|i| j[i][k], direction);
                if targets.is_empty() {
                    continue;
                }
                let path = &self.params[k];
                let advice = format!(
                    "{} needs {} {} ({}), but it sits at its {} {} {} {}",
                    targets.join(", "),
                    path,
                    if direction > 0.0 { "higher" } else { "lower" },
                    meaning(path, direction),
                    if self.priors.is_some() { "plausible" } else { "allowed" },
                    bound,
                    show(self.value_of(k, p.u[k])),
                    self.units[k].symbol()
                );
                out.push(Limit {
                    path: path.clone(),
                    kind: if bound == "max" { "at_max" } else { "at_min" },
                    targets,
                    direction,
                    advice,
                });
            }
        }
        for (q, column) in found {
            let Some((path, _)) = self.probe.get(*q) else { continue };
            let cr: f64 = column.iter().zip(&r).map(|(c, v)| c * v).sum();
            let cc: f64 = column.iter().map(|c| c * c).sum();
            if cc <= 0.0 || rr <= 0.0 || cr * cr / cc < HELPFUL_SHARE * rr {
                continue;
            }
            let direction = if cr < 0.0 { 1.0 } else { -1.0 };
            let targets = helped(&|i| column[i], direction);
            if targets.is_empty() {
                continue;
            }
            let advice = format!(
                "{} needs {} ({}): allow {} (fit it, e.g. --fit …,{})",
                targets.join(", "),
                meaning(path, direction),
                if direction > 0.0 { format!("{path} higher") } else { format!("{path} lower") },
                path,
                path
            );
            out.push(Limit { path: path.clone(), kind: "not_fitted", targets, direction, advice });
        }
        out
    }

    /// One steady state of `sim` (its parameters set) and the targets' read-outs.
    fn settle_and_read(&mut self, sim: &mut Simulation) -> Result<Vec<f64>, String> {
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
        Ok(values)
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

/// Each unknown's posterior SD, each target's share of its variance, the prior's share.
type Spread = (Vec<f64>, Vec<Vec<f64>>, Vec<f64>);

/// A reflex model's closed loop after the fit.
#[derive(Clone, Debug)]
struct ClosedLoop {
    sim: Simulation,
    settings: Vec<(String, f64)>,
    values: Result<Vec<f64>, String>,
}

/// The healthy adult's parameter values of `network`'s model: the built-in
/// model of that name, its healthy set (empty for a model that is not one).
fn healthy_values(network: &Network) -> BTreeMap<String, f64> {
    let name = &network.netlist().name;
    let Ok(netlist) = presets::model(name) else { return BTreeMap::new() };
    let Ok(healthy) = Network::new(netlist) else { return BTreeMap::new() };
    healthy.params().into_iter().map(|d| (d.path, d.value)).collect()
}

/// The read-outs of the healthy adult of `sim`'s model (the built-in model of
/// that name, at its shipped steady state or settled), for the EDPVR's
/// plausible range; `None` for a model that is not built in or whose
/// healthy state is not at hand without a reflex settle.
fn healthy_readouts(sim: &Simulation) -> Option<BTreeMap<String, Option<f64>>> {
    let netlist = presets::model(&sim.network().netlist().name).ok()?;
    let mut healthy = Simulation::new(netlist, sim.scheme(), sim.dt()).ok()?;
    let shipped = steady_states::find(healthy.network().netlist());
    match shipped {
        Some(entry) if steady_states::restore(&mut healthy, entry).is_ok() => {}
        _ if !healthy.network().has_controllers() => {
            let report = healthy
                .reach_steady_state(SettleMethod::Shooting, MAX_EVALUATION_BEATS, STEADY_STATE_TOLERANCE)
                .ok()?;
            if !report.converged {
                return None;
            }
        }
        _ => return None,
    }
    healthy.run_beats(1).ok()?;
    healthy.last_beat().map(|b| b.metrics(healthy.network()))
}

/// Parameters not fitted that an unmet target might need: the default
/// candidates and the remodelling ones the model has, informed by a target.
fn probe_candidates(
    network: &Network,
    params: &[String],
    targets: &[Target],
    healthy: &BTreeMap<String, f64>,
) -> Vec<(String, Axis)> {
    let descs = network.params();
    let remodelling: &[(&str, &[&str])] = &[
        ("lv.v0", &["edv_ml", "esv_ml", "edp_mmhg", "sv_ml", "ef", "lv_v_mean_ml"]),
        ("lv.eed", &["edp_mmhg", "edv_ml"]),
        ("lv.p0", &["edp_mmhg", "edv_ml"]),
        ("lv.lambda", &["edp_mmhg", "edv_ml"]),
    ];
    let mut out: Vec<(String, Axis)> = Vec::new();
    for (path, informed_by) in DEFAULT_CANDIDATES.iter().chain(remodelling) {
        if params.iter().any(|p| p == path) || out.iter().any(|(p, _)| p == path) {
            continue;
        }
        if !targets.iter().any(|t| informed_by.contains(&t.key.as_str())) {
            continue;
        }
        let Some(d) = descs.iter().find(|d| d.path == *path) else { continue };
        let centre = healthy.get(*path).copied().unwrap_or(d.value);
        if let Some(prior) = prior_for(path, centre, d.min, d.max).or_else(|| prior_for(path, d.value, d.min, d.max))
            && (prior.axis != Axis::Log || d.value > 0.0)
        {
            out.push((path.to_string(), prior.axis));
        }
    }
    out
}

/// Targets that contradict each other by definition (EF = SV/EDV,
/// SV = EDV − ESV), in words; `None` if they agree within 2 %.
fn contradiction(targets: &[Target]) -> Option<String> {
    let get = |k: &str| targets.iter().find(|t| t.key == k).map(|t| t.value);
    if let (Some(ef), Some(sv), Some(edv)) = (get("ef"), get("sv_ml"), get("edv_ml"))
        && (ef * edv - sv).abs() > 0.02 * sv.max(ef * edv)
    {
        return Some(format!(
            "the targets contradict each other: EF × EDV = {} ml but SV = {} ml is asked (EF = SV/EDV), so no parameter can meet all three",
            show(ef * edv),
            show(sv)
        ));
    }
    if let (Some(ef), Some(edv), Some(co), Some(hr)) = (get("ef"), get("edv_ml"), get("co_l_min"), get("hr_bpm")) {
        let sv = co * 1000.0 / hr;
        if (ef * edv - sv).abs() > 0.05 * sv.max(ef * edv) {
            return Some(format!(
                "the targets contradict each other: EF × EDV = {} ml but CO/HR = {} ml (SV = CO/HR = EF·EDV without regurgitation)",
                show(ef * edv),
                show(sv)
            ));
        }
    }
    if let (Some(sv), Some(edv), Some(esv)) = (get("sv_ml"), get("edv_ml"), get("esv_ml"))
        && (edv - esv - sv).abs() > 0.02 * sv.max(1.0)
    {
        return Some(format!(
            "the targets contradict each other: EDV − ESV = {} ml but SV = {} ml is asked",
            show(edv - esv),
            show(sv)
        ));
    }
    None
}

/// What moving a parameter means, in words.
fn meaning(path: &str, direction: f64) -> &'static str {
    let up = direction > 0.0;
    match path.rsplit('.').next().unwrap_or(path) {
        "v0" | "vd" => {
            if up {
                "a larger ventricle"
            } else {
                "a smaller ventricle"
            }
        }
        "ees" => {
            if up {
                "a stronger contraction"
            } else {
                "a weaker contraction"
            }
        }
        "eed" | "p0" | "lambda" => {
            if up {
                "a stiffer ventricle"
            } else {
                "a more compliant ventricle"
            }
        }
        "resistance" => {
            if up {
                "a higher resistance"
            } else {
                "a lower resistance"
            }
        }
        "compliance" => {
            if up {
                "more compliant vessels"
            } else {
                "stiffer vessels"
            }
        }
        "stressed_volume" | "total_volume" => {
            if up {
                "more blood"
            } else {
                "less blood"
            }
        }
        _ => {
            if up {
                "a higher value"
            } else {
                "a lower value"
            }
        }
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
