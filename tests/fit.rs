//! The fitter (src/sim/fit.rs): it recovers known parameters from their own
//! read-outs, says honestly when targets cannot be met or parameters not told
//! apart, refuses what it cannot fit, and runs in resumable chunks.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use haemolab::sim::fit::{FitJob, FitProgress, FitSpec, Priors, Target, Verdict, default_params, fit};
use haemolab::sim::{Scheme, Simulation, presets};

fn sim(model: &str) -> Simulation {
    let netlist = presets::model(model).unwrap();
    Simulation::new(netlist, Scheme::default(), Scheme::default().default_dt()).unwrap()
}

/// The steady-state read-outs of `sim` for `keys`.
fn readouts(sim: &Simulation, keys: &[&str]) -> Vec<Target> {
    let mut s = sim.clone();
    s.reach_steady_state(haemolab::sim::SettleMethod::Shooting, 2000, 1e-6).unwrap();
    let m = s.last_beat().unwrap().metrics(s.network());
    keys.iter().map(|k| Target::new(*k, m[*k].unwrap())).collect()
}

/// A fixed-seed xorshift: the perturbations are the same on every run.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

const SIX_PARAMS: [&str; 5] = ["lv.ees", "lv.eed", "sys.resistance", "ao.compliance", "stressed_volume"];
const SIX_TARGETS: [&str; 6] = ["sbp_mmhg", "dbp_mmhg", "map_mmhg", "edv_ml", "esv_ml", "edp_mmhg"];

#[test]
fn recovers_six_from_its_own_readouts_after_20_random_perturbations() {
    let truth = sim("six");
    let targets = readouts(&truth, &SIX_TARGETS);
    let true_values: Vec<f64> = SIX_PARAMS.iter().map(|p| truth.network().param(p).unwrap()).collect();
    let mut rng = Rng(0x5eed_1234_abcd_0001);
    let mut worst_param: f64 = 0.0;
    let mut worst_target: f64 = 0.0;
    for case in 0..20 {
        // 4 or 5 of the five parameters, each by a factor within ±30 %.
        let count = if rng.next() < 0.5 { 4 } else { 5 };
        let skip = if count == 4 { (rng.next() * 5.0) as usize } else { usize::MAX };
        let mut start = truth.clone();
        let mut factors = Vec::new();
        for (k, p) in SIX_PARAMS.iter().enumerate() {
            let f = if k == skip { 1.0 } else { 0.7 + 0.6 * rng.next() };
            factors.push(f);
            start.set_param(p, true_values[k] * f).unwrap();
        }
        let state = start.state().clone();
        start.set_state(state).unwrap();
        let mut spec = FitSpec::new(targets.clone());
        spec.params = SIX_PARAMS.iter().map(|s| s.to_string()).collect();
        let result = fit(&start, spec).unwrap();
        assert_eq!(result.verdict, Verdict::Converged, "case {case} {factors:?}: {}", result.message);
        for (p, truth) in result.params.iter().zip(&true_values) {
            let e = (p.value - truth).abs() / truth;
            worst_param = worst_param.max(e);
            assert!(e < 0.01, "case {case} {factors:?}: {} = {} (true {truth}, {:.3} %)", p.path, p.value, 100.0 * e);
        }
        for t in &result.targets {
            worst_target = worst_target.max(t.rel_error.abs());
            assert!(t.rel_error.abs() < 0.005, "case {case}: {} {} vs {}", t.key, t.achieved, t.target);
        }
        assert!(result.iterations <= 30, "case {case}: {} iterations", result.iterations);
    }
    println!("worst parameter error {worst_param:.2e}, worst target error {worst_target:.2e}");
}

#[test]
fn unreachable_targets_end_with_a_clear_verdict_and_no_nan() {
    // EF 90 % and SV 20 ml cannot both hold with EDV 160 ml (EF · EDV = 144 ml).
    let targets = vec![Target::new("ef", 0.9), Target::new("sv_ml", 20.0), Target::new("edv_ml", 160.0)];
    let result = fit(&sim("six"), FitSpec::new(targets)).unwrap();
    assert_eq!(result.verdict, Verdict::TargetsNotMet, "{}", result.message);
    assert!(result.message.contains("targets not all met"), "{}", result.message);
    assert!(result.targets.iter().any(|t| !t.met));
    for t in &result.targets {
        assert!(t.achieved.is_finite() && t.rel_error.is_finite(), "{t:?}");
        if !t.met {
            assert!(result.message.contains(&t.key), "{} not named in: {}", t.key, result.message);
        }
    }
    // Every value finite; positive but for the EDPVR intercept (a volume that may be negative).
    assert!(result.params.iter().all(|p| p.value.is_finite() && (p.value > 0.0 || p.path.ends_with(".v0"))));
    assert!(result.iterations <= haemolab::sim::fit::MAX_ITERATIONS);
    assert!(result.evaluations <= haemolab::sim::fit::MAX_EVALUATIONS + 1);
}

#[test]
fn a_tight_budget_is_kept() {
    let targets = vec![Target::new("sbp_mmhg", 180.0), Target::new("dbp_mmhg", 110.0)];
    let mut spec = FitSpec::new(targets);
    spec.max_iterations = 2;
    let result = fit(&sim("six"), spec).unwrap();
    assert!(result.iterations <= 2, "{}", result.iterations);
    assert_eq!(result.verdict, Verdict::TargetsNotMet, "two iterations cannot get there: {}", result.message);
    assert!(result.message.contains("within the budget"), "{}", result.message);
}

#[test]
fn more_parameters_than_targets_are_reported_not_identifiable() {
    let targets = vec![Target::new("sbp_mmhg", 140.0), Target::new("dbp_mmhg", 90.0)];
    let mut spec = FitSpec::new(targets);
    spec.params = SIX_PARAMS.iter().map(|s| s.to_string()).collect();
    let result = fit(&sim("six"), spec).unwrap();
    assert_eq!(result.verdict, Verdict::NotIdentifiable, "{}", result.message);
    assert!(result.targets.iter().all(|t| t.met));
    // Two targets fix at most two directions of five parameters.
    assert!(result.flat_directions.len() >= 3, "{:?}", result.flat_directions);
    assert!(result.message.contains("not every parameter is identifiable"), "{}", result.message);
    assert!(SIX_PARAMS.iter().any(|p| result.message.contains(p)), "{}", result.message);
}

#[test]
fn a_well_posed_fit_is_converged_and_its_set_args_reproduce_it() {
    let targets = vec![
        Target::new("hr_bpm", 72.0),
        Target::new("sbp_mmhg", 150.0),
        Target::new("dbp_mmhg", 95.0),
        Target::new("edv_ml", 160.0),
        Target::new("ef", 0.35),
    ];
    let result = fit(&sim("six"), FitSpec::new(targets.clone())).unwrap();
    assert_eq!(result.verdict, Verdict::Converged, "{}", result.message);
    assert_eq!(result.params[0].path, "heart_rate");
    assert_eq!(result.params[0].value, 72.0);
    assert!(result.singular_values.iter().all(|s| *s > 0.0));
    // The fitted values applied to a fresh six at the fit's dt give the targets.
    let mut check = Simulation::new(presets::model("six").unwrap(), Scheme::default(), result.dt).unwrap();
    for arg in result.set_args() {
        let (name, value) = arg.split_once('=').unwrap();
        check.set_param(name, value.parse().unwrap()).unwrap();
    }
    let state = check.state().clone();
    check.set_state(state).unwrap();
    let keys: Vec<&str> = targets.iter().map(|t| t.key.as_str()).collect();
    for (got, want) in readouts(&check, &keys).iter().zip(&targets) {
        assert!((got.value - want.value).abs() <= 1e-3 * want.value, "{}: {} vs {}", want.key, got.value, want.value);
    }
}

#[test]
fn resumable_chunks_end_exactly_where_one_run_ends() {
    let targets = vec![Target::new("sbp_mmhg", 130.0), Target::new("dbp_mmhg", 85.0), Target::new("sv_ml", 60.0)];
    let whole = fit(&sim("six"), FitSpec::new(targets.clone())).unwrap();
    let mut job = FitJob::new(&sim("six"), FitSpec::new(targets)).unwrap();
    let mut chunks = 0;
    let chunked = loop {
        chunks += 1;
        match job.advance(50_000) {
            FitProgress::Done(r) => break *r,
            FitProgress::Running { evaluations, .. } => assert!(evaluations > 0),
        }
        assert!(chunks < 10_000);
    };
    assert!(chunks > 10, "the fit should take many chunks, took {chunks}");
    assert_eq!(chunked, whole);
    assert!(job.is_done());
}

#[test]
fn refuses_what_it_cannot_fit_with_a_message() {
    let six = sim("six");
    let bad = |targets: Vec<Target>, params: &[&str]| {
        let mut spec = FitSpec::new(targets);
        spec.params = params.iter().map(|s| s.to_string()).collect();
        FitJob::new(&six, spec).err().unwrap()
    };
    let e = bad(vec![Target::new("sbp_mmhg", 1000.0)], &[]);
    assert!(e.contains("plausible range"), "{e}");
    let e = bad(vec![Target::new("no_such_mmhg", 10.0)], &[]);
    assert!(e.contains("no read-out"), "{e}");
    let e = bad(vec![Target::new("sbp_mmhg", 120.0)], &["lv.vd"]);
    assert!(e.contains("zero or negative"), "{e}");
    let e = bad(vec![Target::new("sbp_mmhg", 120.0)], &["nope.ees"]);
    assert!(e.contains("no parameter"), "{e}");
    let e = bad(vec![], &[]);
    assert!(e.contains("at least one target"), "{e}");
    let e = bad(vec![Target::new("sbp_mmhg", f64::NAN)], &[]);
    assert!(e.contains("not a number"), "{e}");
    // Heldt's sampled reflex cannot be opened (the carotid baroreflex models can: see below).
    let e = FitJob::new(&sim("heldt"), FitSpec::new(vec![Target::new("sbp_mmhg", 120.0)])).err().unwrap();
    assert!(e.contains("reflex"), "{e}");
}

#[test]
fn default_sets_follow_the_targets() {
    let six = sim("six");
    let t = |keys: &[&str]| keys.iter().map(|k| Target::new(*k, 1.0)).collect::<Vec<_>>();
    // With a ventricular volume among the targets the remodelling parameters
    // (EDPVR intercept and stiffness) join the default set beyond the count.
    assert_eq!(
        default_params(six.network(), &t(&["hr_bpm", "sbp_mmhg", "dbp_mmhg", "edv_ml", "ef"])),
        ["sys.resistance", "lv.ees", "stressed_volume", "ao.compliance", "lv.v0", "lv.eed"]
    );
    assert_eq!(
        default_params(six.network(), &t(&["sbp_mmhg", "dbp_mmhg", "edv_ml", "ef", "edp_mmhg"])),
        ["sys.resistance", "lv.ees", "stressed_volume", "ao.compliance", "lv.eed", "lv.v0"]
    );
    // Without one, the set is as long as the targets.
    assert_eq!(default_params(six.network(), &t(&["sbp_mmhg", "dbp_mmhg"])), ["sys.resistance", "lv.ees"]);
    // Smith's exponential EDPVR: its scale P0 instead of Eed, and the pericardium's size.
    let smith = sim("smith");
    let p = default_params(smith.network(), &t(&["sbp_mmhg", "dbp_mmhg", "edv_ml", "ef", "edp_mmhg"]));
    assert!(p.iter().any(|x| x == "lv.p0") && !p.iter().any(|x| x == "lv.eed"), "{p:?}");
    assert_eq!(&p[p.len() - 2..], ["lv.v0", "pcd.v0"], "{p:?}");
}

/// Smith's Wiggers targets (thesis Table 2.5, docs/models/smith.md).
const TABLE_2_5: [(&str, f64); 10] = [
    ("ao_p_amp_mmhg", 40.0),
    ("ao_p_mean_mmhg", 100.0),
    ("pa_p_amp_mmhg", 17.0),
    ("pa_p_mean_mmhg", 16.5),
    ("lv_v_amp_ml", 70.0),
    ("lv_v_mean_ml", 80.0),
    ("rv_v_amp_ml", 70.0),
    ("rv_v_mean_ml", 80.0),
    ("pu_p_mean_mmhg", 2.0),
    ("vc_p_mean_mmhg", 2.0),
];

#[test]
fn smith_fitted_meets_table_2_5_and_is_what_the_fit_finds() {
    let netlist = presets::model_with_scenario("smith", Some("smith-fitted")).unwrap();
    let preset = Simulation::new(netlist, Scheme::default(), Scheme::default().default_dt()).unwrap();
    let keys: Vec<&str> = TABLE_2_5.iter().map(|(k, _)| *k).collect();
    for (got, (key, want)) in readouts(&preset, &keys).iter().zip(TABLE_2_5) {
        assert!((got.value - want).abs() <= 1e-6 * want, "{key}: {} vs {want}", got.value);
    }
    // The fit of docs/models/smith.md, from the thesis set, lands on the shipped values.
    let targets = TABLE_2_5.iter().map(|(k, v)| Target::new(*k, *v)).collect();
    let mut spec = FitSpec::new(targets);
    spec.params = [
        "ao.compliance",
        "sys.resistance",
        "pa.compliance",
        "pul.resistance",
        "lv.ees",
        "lv.p0",
        "rv.ees",
        "rv.p0",
        "stressed_volume",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let result = fit(&sim("smith"), spec).unwrap();
    assert_eq!(result.verdict, Verdict::Converged, "{}", result.message);
    for p in &result.params {
        let shipped = preset.network().param(&p.path).unwrap();
        assert!((p.value - shipped).abs() <= 1e-6 * shipped, "{}: fit {} vs shipped {shipped}", p.path, p.value);
    }
}

/// The heart-failure clinic's patient: BP 150/90 mmHg, HR 88 bpm, EF 35 %, EDV 190 ml.
fn clinic_patient() -> Vec<Target> {
    vec![
        Target::new("sbp_mmhg", 150.0),
        Target::new("dbp_mmhg", 90.0),
        Target::new("hr_bpm", 88.0),
        Target::new("ef", 0.35),
        Target::new("edv_ml", 190.0),
    ]
}

#[test]
fn the_clinic_patient_converges_on_smith_to_a_remodelled_ventricle_not_six_litres_of_blood() {
    let start = sim("smith");
    let healthy_stressed = start.network().param("stressed_volume").unwrap();
    let result = fit(&start, FitSpec::new(clinic_patient())).unwrap();
    assert_eq!(result.verdict, Verdict::Converged, "{}", result.message);
    assert!(result.priors);
    for t in &result.targets {
        assert!(t.met && t.rel_error.abs() <= 1e-3, "{t:?}");
    }
    for p in result.params.iter().filter(|p| p.path != "heart_rate") {
        let prior = p.prior.as_ref().unwrap();
        assert!(
            p.value >= prior.min && p.value <= prior.max,
            "{} = {} outside [{}, {}]",
            p.path,
            p.value,
            prior.min,
            prior.max
        );
        assert!(p.at_bound.is_none(), "{} at its {:?}", p.path, p.at_bound);
        let sd = p.sd.unwrap();
        assert!(sd.is_finite() && sd > 0.0, "{}: sd {sd}", p.path);
        assert!((0.0..=1.0 + 1e-9).contains(&p.prior_share), "{}: {}", p.path, p.prior_share);
    }
    let get = |path: &str| result.params.iter().find(|p| p.path == path).unwrap();
    let stressed = get("stressed_volume").value;
    assert!(
        (stressed / healthy_stressed - 1.0).abs() <= 0.2,
        "stressed volume {stressed} vs healthy {healthy_stressed}"
    );
    // The ventricle is what dilated (the old fit ran the stressed volume to its 6000 ml ceiling).
    assert!(get("lv.v0").value > 20.0, "lv.v0 {}", get("lv.v0").value);
    // EF is what tells the contractility: it is among lv.ees's drivers.
    assert!(get("lv.ees").drivers.iter().any(|(k, _)| k == "ef"), "{:?}", get("lv.ees").drivers);
    assert!(result.evaluations <= 150, "{} evaluations", result.evaluations);
}

#[test]
fn without_the_remodelling_parameters_the_fit_names_lv_v0() {
    let mut spec = FitSpec::new(clinic_patient());
    spec.params =
        ["sys.resistance", "lv.ees", "stressed_volume", "ao.compliance"].iter().map(|s| s.to_string()).collect();
    let result = fit(&sim("smith"), spec).unwrap();
    assert_eq!(result.verdict, Verdict::TargetsNotMet, "{}", result.message);
    let v0 = result.limits.iter().find(|l| l.path == "lv.v0").unwrap_or_else(|| panic!("{:?}", result.limits));
    assert_eq!((v0.kind, v0.direction), ("not_fitted", 1.0));
    assert!(v0.targets.iter().any(|t| t == "edv_ml"), "{v0:?}");
    assert!(
        result.message.contains("a larger ventricle") && result.message.contains("allow lv.v0"),
        "{}",
        result.message
    );
    // The stressed volume at its allowed ceiling is named too.
    assert!(result.limits.iter().any(|l| l.path == "stressed_volume" && l.kind == "at_max"), "{:?}", result.limits);
}

#[test]
fn an_impossible_patient_on_smith_is_named_as_such_within_the_budget() {
    let targets = vec![Target::new("ef", 0.9), Target::new("sv_ml", 20.0), Target::new("edv_ml", 160.0)];
    let result = fit(&sim("smith"), FitSpec::new(targets)).unwrap();
    assert_eq!(result.verdict, Verdict::TargetsNotMet, "{}", result.message);
    assert!(result.message.contains("contradict each other"), "{}", result.message);
    assert!(result.message.contains("EF × EDV = 144.0 ml"), "{}", result.message);
    for t in &result.targets {
        assert!(t.achieved.is_finite() && t.rel_error.is_finite(), "{t:?}");
    }
    for p in &result.params {
        assert!(p.value.is_finite() && p.sd.is_none_or(f64::is_finite), "{p:?}");
        let prior = p.prior.as_ref().unwrap();
        assert!(p.value >= prior.min && p.value <= prior.max, "{p:?}");
    }
    assert!(result.iterations <= haemolab::sim::fit::MAX_ITERATIONS);
    assert!(result.evaluations <= haemolab::sim::fit::MAX_EVALUATIONS);
}

#[test]
fn map_fits_recover_perturbed_patients_within_their_reported_uncertainty() {
    // Seeded patients: six's healthy set with four parameters perturbed by up to ±30 %;
    // their read-outs are the targets; the MAP fit (priors on, default set) must
    // meet them and land within 3 reported SDs of the truth.
    let mut rng = Rng(0x5eed_0000_fade_0002);
    let params = ["sys.resistance", "lv.ees", "ao.compliance", "stressed_volume"];
    let keys = ["sbp_mmhg", "dbp_mmhg", "sv_ml", "edv_ml", "ef"];
    for case in 0..3 {
        let mut truth = sim("six");
        for p in params {
            let v = truth.network().param(p).unwrap();
            truth.set_param(p, v * (0.7 + 0.6 * rng.next())).unwrap();
        }
        let state = truth.state().clone();
        truth.set_state(state).unwrap();
        let targets = readouts(&truth, &keys);
        let result = fit(&sim("six"), FitSpec::new(targets)).unwrap();
        assert_eq!(result.verdict, Verdict::Converged, "case {case}: {}", result.message);
        for t in &result.targets {
            assert!(t.rel_error.abs() <= 1e-3, "case {case}: {t:?}");
        }
        for p in result.params.iter().filter(|p| params.contains(&p.path.as_str())) {
            let want = truth.network().param(&p.path).unwrap();
            let sd = p.sd.unwrap();
            assert!((p.value - want).abs() <= 3.0 * sd, "case {case}: {} = {} ± {sd}, truth {want}", p.path, p.value);
        }
    }
}

/// Runs `job` to its end; the result and the model it leaves running.
fn run_job(mut job: FitJob) -> (haemolab::sim::fit::FitResult, Simulation) {
    loop {
        if let FitProgress::Done(r) = job.advance(u64::MAX) {
            return (*r, job.current_simulation().clone());
        }
    }
}

#[test]
fn the_clinic_patient_on_ursino_is_a_closed_loop_rest_with_plausible_parameters() {
    clinic_patient_on_a_reflex_model("ursino");
}

#[test]
fn the_clinic_patient_on_the_default_adult_is_a_closed_loop_rest_with_plausible_parameters() {
    clinic_patient_on_a_reflex_model("adult");
}

/// The heart-failure clinic's patient on a reflex model: converged to 0.1 % in
/// the closed loop, every parameter inside its plausible range, the stressed
/// volume within 20 % of the healthy adult's, and the reset reflex's settings
/// reproduce the patient on a fresh model.
fn clinic_patient_on_a_reflex_model(model: &str) {
    let start = sim(model);
    let mut healthy = start.clone();
    healthy.settle_reflex().unwrap();
    let healthy_stressed = healthy.network().stressed_volume(healthy.state());
    let job = FitJob::new(&start, FitSpec::new(clinic_patient())).unwrap();
    let (result, fitted) = run_job(job);
    assert!(fitted.network().has_controllers(), "the result runs closed loop");
    assert!(result.message.contains("closed loop"), "{}", result.message);
    assert_eq!(result.verdict, Verdict::Converged, "{}", result.message);
    // The closed loop itself within a quarter of the tolerance: the open
    // loop's fit was corrected for the closing's difference.
    for t in &result.targets {
        assert!(t.achieved.is_finite() && t.rel_error.abs() <= 2.5e-4, "{t:?}: {}", result.message);
    }
    for p in result.params.iter().filter(|p| p.path != "heart_rate") {
        let prior = p.prior.as_ref().unwrap();
        // (a parameter on its bound may sit a rounding off it)
        assert!(
            p.value >= prior.min * (1.0 - 1e-12) && p.value <= prior.max * (1.0 + 1e-12),
            "{} = {} outside [{}, {}]",
            p.path,
            p.value,
            prior.min,
            prior.max
        );
    }
    let stressed = fitted.network().stressed_volume(fitted.state());
    assert!(
        (stressed / healthy_stressed - 1.0).abs() <= 0.2,
        "stressed volume {stressed} vs healthy {healthy_stressed}"
    );
    // The reset reflex holds the fitted patient: its settings on a fresh ursino settle there.
    let mut check = Simulation::new(presets::model(model).unwrap(), Scheme::default(), result.dt).unwrap();
    for arg in result.set_args() {
        let (name, value) = arg.split_once('=').unwrap();
        check.set_param(name, value.parse().unwrap()).unwrap();
    }
    assert!(result.set_args().iter().any(|a| a.starts_with("baroreflex.p_n=")), "{:?}", result.set_args());
    check.settle_reflex().unwrap();
    let m = check.last_beat().unwrap().metrics(check.network());
    for t in &result.targets {
        let got = m[&t.key].unwrap();
        assert!((got - t.achieved).abs() <= 5e-3 * t.achieved.abs(), "{}: {got} vs the fit's {}", t.key, t.achieved);
    }
    // Reset, not only re-based: the carotid set point moved with the mean sensed
    // (systemic arterial) pressure, so the patient rests where the healthy adult
    // does on the reflex's curve (any set point would hold the orbit with matching
    // basal values; only this one keeps the healthy gain around rest).
    let p_n = |s: &Simulation| s.network().param("baroreflex.p_n").unwrap();
    let sa_mean = |s: &Simulation| s.last_beat().unwrap().metrics(s.network())["sa_p_mean_mmhg"].unwrap();
    let (healthy_offset, fitted_offset) = (p_n(&healthy) - sa_mean(&healthy), p_n(&check) - sa_mean(&check));
    assert!(
        (fitted_offset - healthy_offset).abs() < 0.5,
        "set point − mean pressure: {fitted_offset} mmHg fitted, {healthy_offset} healthy"
    );
    assert!((p_n(&check) - p_n(&healthy)).abs() > 2.0, "the set point did not move: {}", p_n(&check));
}

/// Ursino patients for the recovery checks: the healthy adult with five
/// parameters perturbed by up to ±30 % (seeded), each read back as the fit
/// reports it — contractility and splanchnic resistance at their operating
/// values (the reflex's basal value and gain scaled together, the truth the
/// beat mean the reflex holds), the rest as set.
const URSINO_PERTURBED: [(&str, &[&str], &str); 5] = [
    ("lv.ees", &["baroreflex.emax_lv_basal", "baroreflex.emax_lv_gain"], "emax_lv"),
    ("sp.resistance", &["baroreflex.r_sp_basal", "baroreflex.r_sp_gain"], "r_sp"),
    ("sa.compliance", &["sa.compliance"], ""),
    ("sa_p.resistance", &["sa_p.resistance"], ""),
    ("lv.p0", &["lv.p0"], ""),
];
const URSINO_TARGETS: [&str; 6] = ["sbp_mmhg", "dbp_mmhg", "hr_bpm", "ef", "edv_ml", "edp_mmhg"];

/// Fits `patients` seeded ursino patients (seed `seed`); per patient and
/// perturbed parameter, |fitted − truth| in reported SDs.
fn ursino_recovery(seed: u64, patients: usize) -> Vec<f64> {
    let mut rng = Rng(seed);
    let mut errors_in_sd = Vec::new();
    for case in 0..patients {
        let mut truth = sim("ursino");
        for (_, set, _) in URSINO_PERTURBED {
            let factor = 0.7 + 0.6 * rng.next();
            for p in set {
                let v = truth.network().param(p).unwrap();
                truth.set_param(p, v * factor).unwrap();
            }
        }
        truth.settle_reflex().unwrap();
        let m = truth.last_beat().unwrap().metrics(truth.network());
        let targets: Vec<Target> = URSINO_TARGETS.iter().map(|k| Target::new(*k, m[*k].unwrap())).collect();
        let result = fit(&sim("ursino"), FitSpec::new(targets)).unwrap();
        assert_eq!(result.verdict, Verdict::Converged, "patient {seed:x}/{case}: {}", result.message);
        for t in &result.targets {
            assert!(t.rel_error.abs() <= 5e-3, "patient {seed:x}/{case}: {t:?}");
        }
        for (path, set, operating) in URSINO_PERTURBED {
            let want =
                if operating.is_empty() { truth.network().param(set[0]).unwrap() } else { m[operating].unwrap() };
            let p = result.params.iter().find(|p| p.path == path).unwrap_or_else(|| panic!("{path} not fitted"));
            let sd = p.sd.unwrap_or_else(|| panic!("patient {seed:x}/{case}: {path} has no SD"));
            let off = (p.value - want).abs() / sd;
            assert!(off <= 3.0, "patient {seed:x}/{case}: {path} = {} ± {sd}, truth {want}", p.value);
            errors_in_sd.push(off);
        }
    }
    errors_in_sd
}

/// Twenty seeded patients in four groups (so the groups run in parallel):
/// targets met to 0.5 %, every perturbed parameter within three reported SDs
/// of its truth, and the SDs honest — most errors within one SD (a Gaussian
/// posterior puts 68 % there; the check asks for half).
fn ursino_recovery_group(seed: u64) {
    let errors = ursino_recovery(seed, 5);
    let within = errors.iter().filter(|e| **e <= 1.0).count();
    assert!(2 * within >= errors.len(), "only {within} of {} errors within one SD: {errors:?}", errors.len());
}

#[test]
fn ursino_recovers_perturbed_patients_within_their_reported_uncertainty_1() {
    ursino_recovery_group(0x5eed_0000_0001);
}
#[test]
fn ursino_recovers_perturbed_patients_within_their_reported_uncertainty_2() {
    ursino_recovery_group(0x5eed_0000_0002);
}
#[test]
fn ursino_recovers_perturbed_patients_within_their_reported_uncertainty_3() {
    ursino_recovery_group(0x5eed_0000_0003);
}
#[test]
fn ursino_recovers_perturbed_patients_within_their_reported_uncertainty_4() {
    ursino_recovery_group(0x5eed_0000_0004);
}

#[test]
fn an_impossible_patient_on_ursino_ends_with_what_limited_it_and_no_nan() {
    let targets = vec![Target::new("ef", 0.9), Target::new("sv_ml", 20.0), Target::new("edv_ml", 160.0)];
    let result = fit(&sim("ursino"), FitSpec::new(targets)).unwrap();
    assert_eq!(result.verdict, Verdict::TargetsNotMet, "{}", result.message);
    assert!(result.message.contains("contradict each other"), "{}", result.message);
    for t in &result.targets {
        assert!(t.achieved.is_finite() && t.rel_error.is_finite(), "{t:?}");
    }
    for p in &result.params {
        assert!(p.value.is_finite() && p.sd.is_none_or(f64::is_finite), "{p:?}");
    }
    assert!(result.iterations <= haemolab::sim::fit::MAX_ITERATIONS);
    assert!(result.evaluations <= haemolab::sim::fit::MAX_EVALUATIONS);
}

#[test]
fn a_single_parameters_sd_and_prior_share_are_the_laplace_formula_on_an_independent_derivative() {
    // sys.resistance alone fitted to MAP 110 mmHg on six, priors on. The posterior of
    // u = ln R (Laplace): 1/sd_u² = (∂MAP/∂u / 5 mmHg)² + 1/σ_prior² (5 mmHg: a cuff's
    // SD), the prior's share of the variance (1/σ_prior²)·sd_u², the target's the rest.
    let mut spec = FitSpec::new(vec![Target::new("map_mmhg", 110.0)]);
    spec.params = vec!["sys.resistance".into()];
    spec.priors = Priors::On;
    let result = fit(&sim("six"), spec).unwrap();
    assert_eq!(result.verdict, Verdict::Converged, "{}", result.message);
    let p = &result.params[0];
    // ∂MAP/∂ln R from two steady states of their own (central difference, ±1 %).
    let map_at = |r: f64| {
        let mut s = sim("six");
        s.set_param("sys.resistance", r).unwrap();
        let state = s.state().clone();
        s.set_state(state).unwrap();
        readouts(&s, &["map_mmhg"])[0].value
    };
    let h = 0.01_f64;
    let slope = (map_at(p.value * h.exp()) - map_at(p.value * (-h).exp())) / (2.0 * h);
    let prior_sd = p.prior.as_ref().unwrap().sd;
    let precision = (slope / 5.0).powi(2) + prior_sd.powi(-2);
    let sd = p.value / precision.sqrt();
    assert!((p.sd.unwrap() / sd - 1.0).abs() < 0.01, "sd {:?}, Laplace {sd} (slope {slope} mmHg)", p.sd);
    let prior_share = prior_sd.powi(-2) / precision;
    assert!((p.prior_share - prior_share).abs() < 0.01, "prior share {}, Laplace {prior_share}", p.prior_share);
    assert_eq!(p.drivers.len(), 1, "{:?}", p.drivers);
    assert!((p.drivers[0].1 - (1.0 - prior_share)).abs() < 0.01 && p.drivers[0].0 == "map_mmhg", "{:?}", p.drivers);
}

#[test]
fn the_browser_checks_five_target_fit_on_six_converges_with_priors_inside_their_ranges() {
    // The tab's fitTime() case (tests/e2e/app.test.mjs): a stiff, hypertensive
    // ventricle (EDP 15 mmHg at EDV 160 ml) on six, whose healthy EDPVR is so
    // compliant that its EDP is below 1 mmHg; default set, priors on.
    let targets = vec![
        Target::new("sbp_mmhg", 150.0),
        Target::new("dbp_mmhg", 95.0),
        Target::new("edv_ml", 160.0),
        Target::new("ef", 0.35),
        Target::new("edp_mmhg", 15.0),
    ];
    let result = fit(&sim("six"), FitSpec::new(targets)).unwrap();
    assert!(result.priors);
    assert_eq!(result.verdict, Verdict::Converged, "{}", result.message);
    for t in &result.targets {
        assert!(t.met && t.rel_error.abs() <= 1e-3, "{t:?}");
    }
    for p in &result.params {
        let prior = p.prior.as_ref().unwrap();
        assert!(p.value >= prior.min && p.value <= prior.max, "{p:?}");
    }
    // The stiffening is the EDPVR's, within its widened plausible range.
    let eed = result.params.iter().find(|p| p.path == "lv.eed").unwrap();
    assert!(eed.value > 6.0 * eed.initial && eed.at_bound.is_none(), "{eed:?}");
    assert!(result.evaluations <= 150, "{} evaluations", result.evaluations);
}

/// A shipped fitted patient: the fit run again from its base model converges
/// and gives the shipped changes (to 1e-9: the fit is deterministic), and the
/// scenario, settled afresh from the model's initial state, shows its targets
/// to 0.5 %.
fn fitted_patient_is_what_the_fit_gives(name: &str) {
    let scenario = presets::scenarios().into_iter().find(|s| s.name == name).unwrap();
    let recipe = scenario.fit.clone().unwrap();
    assert_eq!(scenario.models, vec![recipe.model.clone()], "a fitted patient is one model's");
    let (result, changes) = haemolab::sim::fit::refit_scenario(&scenario).unwrap();
    let drift = haemolab::sim::fit::changes_drift(&scenario.changes, &changes);
    assert!(
        drift.is_some_and(|d| d <= 1e-9),
        "{name}: the shipped changes are not what the fit gives (drift {drift:?}): run `cargo run --release --no-default-features -- fit-scenarios --write`, then `steady-states --write`"
    );
    assert!(result.iterations <= haemolab::sim::fit::MAX_ITERATIONS);
    let netlist = presets::model_with_scenario(&recipe.model, Some(name)).unwrap();
    let mut patient = Simulation::new(netlist, Scheme::default(), Scheme::default().default_dt()).unwrap();
    patient.settle_reflex().unwrap();
    let m = patient.last_beat().unwrap().metrics(patient.network());
    for t in &recipe.targets {
        let got = m[&t.metric].unwrap();
        assert!((got - t.value).abs() <= 5e-3 * t.value.abs(), "{name}: {} = {got}, asked {}", t.metric, t.value);
    }
}

#[test]
fn the_fitted_hfref_patient_is_what_the_fit_gives() {
    fitted_patient_is_what_the_fit_gives("fitted-hfref");
}
#[test]
fn the_fitted_hfpef_patient_is_what_the_fit_gives() {
    fitted_patient_is_what_the_fit_gives("fitted-hfpef");
}
#[test]
fn the_fitted_aortic_stenosis_patient_is_what_the_fit_gives() {
    fitted_patient_is_what_the_fit_gives("fitted-aortic-stenosis");
}
#[test]
fn the_fitted_hypertensive_heart_patient_is_what_the_fit_gives() {
    fitted_patient_is_what_the_fit_gives("fitted-hypertensive-heart");
}

#[test]
fn a_changed_fitted_patient_is_caught() {
    // The drift check can fail: one shipped value nudged by 1e-6.
    let scenario = presets::scenarios().into_iter().find(|s| s.name == "fitted-hfref").unwrap();
    let mut nudged = scenario.changes.clone();
    nudged[0].set = nudged[0].set.map(|v| v * (1.0 + 1e-6));
    let drift = haemolab::sim::fit::changes_drift(&scenario.changes, &nudged).unwrap();
    assert!(drift > 1e-9, "{drift}");
    assert!(haemolab::sim::fit::changes_drift(&scenario.changes, &nudged[1..]).is_none());
}
