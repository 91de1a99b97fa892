//! "Fit to patient": type the measurements you have, press Fit, and the
//! model's parameters move until its steady state shows them
//! ([`crate::sim::fit`]). The fit runs a step budget per frame (the tab never
//! freezes); each time it finds a better point the loop and read-outs show
//! that model. The result is the running simulation with changed
//! parameters, so it shares, saves, pins and compares like any other.

use crate::sim::fit::{CLINICAL_INPUTS, FitJob, FitResult, TARGETS, Target, TargetKind, Verdict, clinical_targets};
use crate::sim::units::{fraction_to_percent, percent_to_fraction};

use super::core::{Core, DT};

/// Steps a fit takes per frame before the frame timing knows the rate.
pub const FIT_FRAME_STEPS: u64 = 20_000;
/// Wall-time budget of a fit in one frame \[ms\]: half a 30 fps frame, as
/// the Steady-state command's settle, so the frames go on being drawn.
pub const FIT_FRAME_BUDGET_MS: f64 = 16.0;

/// The form's text for each clinical target (empty: not measured).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FitForm {
    /// One entry per [`TARGETS`], as typed (EF in %).
    pub fields: Vec<String>,
    /// One entry per [`CLINICAL_INPUTS`] (LVIDd, E/e′, cardiac index, height,
    /// weight), as typed.
    pub clinical: Vec<String>,
}

impl FitForm {
    /// An empty form.
    pub fn new() -> Self {
        Self { fields: vec![String::new(); TARGETS.len()], clinical: vec![String::new(); CLINICAL_INPUTS.len()] }
    }
}

/// How a target is shown and typed: EF in %, the rest in the metric's unit.
pub fn shown_unit(kind: &TargetKind) -> &'static str {
    if kind.key == "ef" { "%" } else { kind.unit }
}

/// The typed value in the metric's unit.
fn from_shown(kind: &TargetKind, typed: f64) -> f64 {
    if kind.key == "ef" { percent_to_fraction(typed) } else { typed }
}

/// A metric value as shown.
pub fn to_shown(key: &str, value: f64) -> f64 {
    if key == "ef" { fraction_to_percent(value) } else { value }
}

/// The targets the form holds; a field that is not a number or out of its
/// range is an error naming it (clinical units, range in the shown unit).
pub fn parse_form(form: &FitForm) -> Result<Vec<Target>, String> {
    let mut out = Vec::new();
    for (kind, text) in TARGETS.iter().zip(&form.fields) {
        let text = text.trim();
        if text.is_empty() {
            continue;
        }
        let unit = shown_unit(kind);
        let typed: f64 =
            text.replace(',', ".").parse().map_err(|_| format!("{}: \"{text}\" is not a number", kind.label))?;
        let value = from_shown(kind, typed);
        if !value.is_finite() || !(kind.min..=kind.max).contains(&value) {
            return Err(format!(
                "{} must be within {}–{} {unit}, got {text}",
                kind.label,
                to_shown(kind.key, kind.min),
                to_shown(kind.key, kind.max)
            ));
        }
        out.push(Target::new(kind.key, value));
    }
    // The clinic's own forms, converted as the command line converts them.
    let (mut height, mut weight) = (None, None);
    for (kind, text) in CLINICAL_INPUTS.iter().zip(&form.clinical) {
        let text = text.trim();
        if text.is_empty() {
            continue;
        }
        let value: f64 =
            text.replace(',', ".").parse().map_err(|_| format!("{}: \"{text}\" is not a number", kind.label))?;
        if !value.is_finite() || !(kind.min..=kind.max).contains(&value) {
            return Err(format!("{} must be within {}–{} {}, got {text}", kind.label, kind.min, kind.max, kind.unit));
        }
        match kind.key {
            "height_cm" => height = Some(value),
            "weight_kg" => weight = Some(value),
            key => out.push(Target::new(key, value)),
        }
    }
    let out = clinical_targets(out, height, weight)?;
    for (i, t) in out.iter().enumerate() {
        if out[..i].iter().any(|o| o.key == t.key) {
            let label = TARGETS.iter().find(|k| k.key == t.key).map_or(t.key.as_str(), |k| k.label);
            return Err(format!("{label} is given twice (directly and from a clinical input): keep one"));
        }
    }
    if out.is_empty() {
        return Err("type at least one measurement (e.g. systolic and diastolic pressure)".into());
    }
    Ok(out)
}

/// The panel's state: the form, the fit in progress, the last result.
#[derive(Debug, Default)]
pub struct FitPanel {
    /// What is typed.
    pub form: FitForm,
    /// The fit in progress.
    pub job: Option<FitJob>,
    /// The last finished fit.
    pub result: Option<FitResult>,
    /// The job's evaluations when the loop last showed its current point.
    pub shown: Option<u64>,
    /// Most steps one frame may spend on the fit (`None`: 20 × [`FIT_FRAME_STEPS`]);
    /// tests set it low so that a fit surely lasts many frames on any machine.
    pub frame_step_cap: Option<u64>,
}

impl FitPanel {
    /// An empty form, no fit.
    pub fn new() -> Self {
        Self { form: FitForm::new(), ..Self::default() }
    }
}

/// How a fit ended, in words (the panel's heading and the status line).
pub fn verdict_word(v: Verdict) -> &'static str {
    match v {
        Verdict::Converged => "converged",
        Verdict::NotIdentifiable => "met the targets (some parameters not identifiable)",
        Verdict::TargetsNotMet => "did not meet every target",
    }
}

/// Puts a fitted simulation on screen at the app's step, from a fresh plot.
pub fn show_fitted(core: &mut Core, mut sim: crate::sim::Simulation) {
    // The fit may run at a step that makes a beat whole; the app runs at DT
    // (the orbit moves by ~1e-5, invisibly).
    if (sim.dt() - DT).abs() > 0.0 && sim.set_dt(DT).is_err() {
        return;
    }
    core.show_simulation(sim);
}
