//! The scenario library and the manoeuvres, checked against the models.
//!
//! Every scenario × each of its models is settled (Gauss–Seidel, dt 1e-4 s,
//! up to 500 beats) next to its base model, and every `expect` claim of the
//! scenario file is checked as a direction against the base. Claims of the
//! `look_for` text that the `expect` format cannot carry are in tables here:
//! read-outs named differently per model (the pressure upstream of the mitral
//! valve is `bc` on `three`, `pu` on `six` and `smith`), what only `smith`'s
//! exponential EDPVR shows, the regurgitation grades (ranges of regurgitant
//! fraction), and the isovolumic phases the regurgitant valves abolish
//! (volume change between valve events, from one extra beat traced step by
//! step). The jobs run on all cores (`std::thread::scope`).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::BTreeMap;
use std::sync::Mutex;

use haemolab::sim::manoeuvre::{self, EndSystole, OcclusionParams};
use haemolab::sim::presets::{self, Direction, Scenario};
use haemolab::sim::{Netlist, Scheme, Simulation};

type Metrics = BTreeMap<String, Option<f64>>;

const DT: f64 = 1e-4;
const MAX_BEATS: u64 = 500;

/// Scenarios this file owns: each must apply to at least one model and make claims.
const LIBRARY: &[&str] = &[
    "mitral-stenosis",
    "mitral-regurgitation",
    "aortic-regurgitation-mild",
    "aortic-regurgitation-moderate",
    "aortic-regurgitation-severe",
    "hypertension",
    "haemorrhage",
    "volume-overload",
    "tachycardia",
    "bradycardia",
    "hfref",
    "hfpef",
    "right-heart-failure",
    "pulmonary-hypertension",
    "tricuspid-regurgitation",
    "diastolic-dysfunction",
    "aortic-insufficiency",
];

/// Claims of the `look_for` text whose read-out is named differently per model.
const MODEL_SPECIFIC: &[(&str, &str, &str, Direction)] = &[
    ("mitral-stenosis", "three", "bc_p_mean_mmhg", Direction::Increase),
    ("mitral-stenosis", "six", "pu_p_mean_mmhg", Direction::Increase),
    ("mitral-regurgitation", "three", "bc_p_max_mmhg", Direction::Increase),
    ("mitral-regurgitation", "six", "pu_p_max_mmhg", Direction::Increase),
    ("hfpef", "three", "bc_p_mean_mmhg", Direction::Increase),
    ("hfpef", "six", "pu_p_mean_mmhg", Direction::Increase),
    ("mitral-stenosis", "smith", "pu_p_mean_mmhg", Direction::Increase),
    ("mitral-stenosis", "smith-2004", "pu_p_mean_mmhg", Direction::Increase),
    ("right-heart-failure", "smith", "vc_p_mean_mmhg", Direction::Increase),
    ("right-heart-failure", "smith-2004", "vc_p_mean_mmhg", Direction::Increase),
    ("hfref", "smith", "edp_mmhg", Direction::Increase),
    // Barely (a fraction of a mmHg): three's nearly flat linear EDPVR.
    ("hfref", "three", "edp_mmhg", Direction::Increase),
    ("hfref", "smith", "pu_p_mean_mmhg", Direction::Increase),
    ("mitral-regurgitation", "smith", "pu_p_max_mmhg", Direction::Increase),
    ("mitral-regurgitation", "smith-2004", "pu_p_max_mmhg", Direction::Increase),
    ("hfpef", "smith", "pu_p_mean_mmhg", Direction::Increase),
    ("hfpef", "smith-2004", "pu_p_mean_mmhg", Direction::Increase),
];

/// Claims that a read-out does not rise (scenario ≤ base + 0.1 %).
const NOT_RISING: &[(&str, &str, &str)] = &[("right-heart-failure", "six", "vc_p_mean_mmhg")];

/// ACC/AHA grading by regurgitant fraction: [lo, hi) of `metric` in the scenario.
/// `ar_rf` = backflow / forward volume through the aortic valve; `mr_rf`,
/// `tr_rf` = backflow / total stroke volume (forward through the outflow valve
/// + backflow through the inflow valve), as the scenario texts state.
const GRADES: &[(&str, &str, f64, f64)] = &[
    ("aortic-regurgitation-mild", "ar_rf", 0.0, 0.30),
    ("aortic-regurgitation-moderate", "ar_rf", 0.30, 0.50),
    ("aortic-regurgitation-severe", "ar_rf", 0.50, 1.0),
    ("mitral-regurgitation", "mr_rf", 0.30, 0.50),
    ("tricuspid-regurgitation", "tr_rf", 0.30, 0.50),
];

/// Volume change [ml] during the two phases that are isovolumic with competent
/// valves: `[left, right]` × (contraction, relaxation).
type PhaseVolumes = [Option<(f64, f64)>; 2];

/// Looks for the phases the regurgitation scenarios say are lost: the
/// ventricle's volume must change by more than [`ISOVOLUMIC_LOSS_ML`] during
/// the phase (and by less than [`ISOVOLUMIC_BASE_ML`] in the base model).
const ISOVOLUMIC: &[(&str, Side, Phase, Direction)] = &[
    ("aortic-insufficiency", Side::Left, Phase::Relaxation, Direction::Increase),
    ("mitral-regurgitation", Side::Left, Phase::Contraction, Direction::Decrease),
    ("aortic-regurgitation-mild", Side::Left, Phase::Relaxation, Direction::Increase),
    ("aortic-regurgitation-moderate", Side::Left, Phase::Relaxation, Direction::Increase),
    ("aortic-regurgitation-severe", Side::Left, Phase::Relaxation, Direction::Increase),
    ("tricuspid-regurgitation", Side::Right, Phase::Contraction, Direction::Decrease),
];
const ISOVOLUMIC_LOSS_ML: f64 = 0.2;

/// Severe aortic regurgitation on the Smith models shuts the mitral valve in
/// late diastole, before the ventricle contracts (premature mitral closure:
/// the backflow lifts LV pressure above the pulmonary venous pressure), as its
/// `look_for` text says: in the beat the mitral valve closes after the aortic
/// valve (base: before the aortic valve opens). The phase read-outs take that
/// order too (end-diastole is then the closure after ejection), so the
/// isovolumic-relaxation check runs on these models as on the others.
const PREMATURE_MITRAL_CLOSURE: &[(&str, &str)] =
    &[("aortic-regurgitation-severe", "smith"), ("aortic-regurgitation-severe", "smith-2004")];
const ISOVOLUMIC_BASE_ML: f64 = 0.05;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Side {
    Left,
    Right,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    Contraction,
    Relaxation,
}

struct Settled {
    metrics: Metrics,
    steady: bool,
    phases: PhaseVolumes,
}

fn settle(netlist: Netlist) -> Result<Settled, String> {
    let mut sim = Simulation::new(netlist, Scheme::GaussSeidel, DT).map_err(|e| e.to_string())?;
    let steady = sim.settle(MAX_BEATS).map_err(|e| e.to_string())?;
    let beat = sim.last_beat().ok_or("no beat completed")?;
    let metrics = beat.metrics(sim.network());
    let phases = isovolumic_volume_changes(&mut sim)?;
    Ok(Settled { metrics, steady, phases })
}

/// Runs one more beat, step by step, and measures each ventricle's volume
/// change between its valve events (interpolated to the event times).
fn isovolumic_volume_changes(sim: &mut Simulation) -> Result<PhaseVolumes, String> {
    let roles = sim.network().roles();
    let sides = [roles.left.map(|s| s.ventricle), roles.right.map(|s| s.ventricle)];
    let mut trace: Vec<(f64, [f64; 2])> = Vec::new();
    let volume = |sim: &Simulation, i: Option<usize>| i.map(|i| sim.state().volumes[i]).unwrap_or(f64::NAN);
    let beat = loop {
        trace.push((sim.state().time, [volume(sim, sides[0]), volume(sim, sides[1])]));
        if let Some(beat) = sim.step().cloned() {
            break beat;
        }
        if let Some(e) = sim.instability() {
            return Err(e.to_string());
        }
    };
    let at = |t_in_beat: f64, k: usize| -> Option<f64> {
        let t = beat.start_time + t_in_beat;
        let i = trace.iter().position(|(ti, _)| *ti >= t)?;
        if i == 0 {
            return Some(trace[0].1[k]);
        }
        let ((t0, v0), (t1, v1)) = ((trace[i - 1].0, trace[i - 1].1[k]), (trace[i].0, trace[i].1[k]));
        Some(v0 + (v1 - v0) * (t - t0) / (t1 - t0))
    };
    let mut out: PhaseVolumes = [None, None];
    for (k, metrics) in [beat.left, beat.right].iter().enumerate() {
        let Some(m) = metrics else { continue };
        let times = m.times;
        let (Some(ic), Some(oo), Some(oc), Some(io)) =
            (times.inflow_close, times.outflow_open, times.outflow_close, times.inflow_open)
        else {
            continue;
        };
        if let (Some(a), Some(b), Some(c), Some(d)) = (at(ic, k), at(oo, k), at(oc, k), at(io, k)) {
            out[k] = Some((b - a, d - c));
        }
    }
    Ok(out)
}

fn phase_change(p: &PhaseVolumes, side: Side, phase: Phase) -> Option<f64> {
    let pair = p[if side == Side::Left { 0 } else { 1 }]?;
    Some(if phase == Phase::Contraction { pair.0 } else { pair.1 })
}

fn get(m: &Metrics, key: &str) -> Option<f64> {
    m.get(key).copied().flatten()
}

/// Runs `jobs` on every core, collecting results in order.
fn parallel<T: Send, R: Send>(jobs: Vec<T>, f: impl Fn(T) -> R + Sync) -> Vec<R> {
    let threads = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(4).min(jobs.len().max(1));
    let queue = Mutex::new(jobs.into_iter().enumerate().collect::<Vec<_>>());
    let out = Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| {
                loop {
                    let Some((i, job)) = queue.lock().map(|mut q| q.pop()).ok().flatten() else { break };
                    let r = f(job);
                    if let Ok(mut o) = out.lock() {
                        o.push((i, r));
                    }
                }
            });
        }
    });
    let mut out = out.into_inner().unwrap_or_default();
    out.sort_by_key(|(i, _)| *i);
    out.into_iter().map(|(_, r)| r).collect()
}

fn direction_word(d: Direction) -> &'static str {
    match d {
        Direction::Increase => "increase",
        Direction::Decrease => "decrease",
    }
}

fn check_claim(
    failures: &mut Vec<String>,
    lines: &mut Vec<String>,
    label: &str,
    base: &Metrics,
    scen: &Metrics,
    metric: &str,
    d: Direction,
) {
    let (Some(b), Some(s)) = (get(base, metric), get(scen, metric)) else {
        failures.push(format!(
            "{label}: {metric} is missing (base {:?}, scenario {:?})",
            base.get(metric),
            scen.get(metric)
        ));
        return;
    };
    let ok = match d {
        Direction::Increase => s > b,
        Direction::Decrease => s < b,
    };
    let line = format!("{label}: {metric} should {}: {b:.4} → {s:.4}", direction_word(d));
    if !ok {
        failures.push(line.clone());
    }
    lines.push(format!("{} {line}", if ok { "ok  " } else { "FAIL" }));
}

#[test]
fn every_scenario_claim_holds_at_steady_state() {
    let scenarios = presets::scenarios();
    let mut models: Vec<String> = scenarios.iter().flat_map(|s| s.models.clone()).collect();
    models.sort();
    models.dedup();
    let bases: BTreeMap<String, Result<Settled, String>> = models
        .iter()
        .cloned()
        .zip(parallel(models.clone(), |m| presets::model(&m).map_err(|e| e.to_string()).and_then(settle)))
        .collect();
    let jobs: Vec<(Scenario, String)> =
        scenarios.iter().flat_map(|s| s.models.iter().map(move |m| (s.clone(), m.clone()))).collect();
    let results = parallel(jobs, |(s, m)| {
        let r = presets::model_with_scenario(&m, Some(&s.name)).map_err(|e| e.to_string()).and_then(settle);
        (s, m, r)
    });

    let mut failures = Vec::new();
    let mut lines = Vec::new();
    for (name, base) in &bases {
        match base {
            Ok(b) if !b.steady => failures.push(format!("base model {name} did not reach steady state")),
            Ok(_) => {}
            Err(e) => failures.push(format!("base model {name}: {e}")),
        }
    }
    for (scenario, model, result) in &results {
        let label = format!("{} on {model}", scenario.name);
        let scen = match result {
            Ok(r) => r,
            Err(e) => {
                failures.push(format!("{label}: {e}"));
                continue;
            }
        };
        let Some(Ok(base)) = bases.get(model) else { continue };
        if !scen.steady {
            failures.push(format!("{label}: no steady state within {MAX_BEATS} beats"));
        }
        for (k, v) in &scen.metrics {
            if let Some(v) = v
                && !v.is_finite()
            {
                failures.push(format!("{label}: {k} is not finite ({v})"));
            }
        }
        for e in scenario.expect.iter().filter(|e| e.applies_to(model)) {
            check_claim(&mut failures, &mut lines, &label, &base.metrics, &scen.metrics, &e.metric, e.change);
        }
        for (_, _, metric, d) in MODEL_SPECIFIC.iter().filter(|(s, m, ..)| *s == scenario.name && *m == model) {
            check_claim(&mut failures, &mut lines, &label, &base.metrics, &scen.metrics, metric, *d);
        }
        for (_, _, metric) in NOT_RISING.iter().filter(|(s, m, _)| *s == scenario.name && *m == model) {
            let (b, v) = (get(&base.metrics, metric), get(&scen.metrics, metric));
            let ok = matches!((b, v), (Some(b), Some(v)) if v <= b + 1e-3 * b.abs());
            let line = format!("{label}: {metric} should not rise: {b:?} → {v:?}");
            if !ok {
                failures.push(line.clone());
            }
            lines.push(format!("{} {line}", if ok { "ok  " } else { "FAIL" }));
        }
        for _ in PREMATURE_MITRAL_CLOSURE.iter().filter(|(s, m)| *s == scenario.name && *m == model) {
            let t = |m: &Metrics, k: &str| get(m, k).unwrap_or(f64::NAN);
            let (bc, bo) = (t(&base.metrics, "inflow_close_s"), t(&base.metrics, "outflow_open_s"));
            let (sc, so) = (t(&scen.metrics, "inflow_close_s"), t(&scen.metrics, "outflow_close_s"));
            let ok = bc < bo && sc > so;
            let line = format!(
                "{label}: mitral valve should close in diastole (after the aortic valve closes, {so:.4} s): {sc:.4} s (base: {bc:.4} s, before the aortic valve opens at {bo:.4} s)"
            );
            if !ok {
                failures.push(line.clone());
            }
            lines.push(format!("{} {line}", if ok { "ok  " } else { "FAIL" }));
        }
        // The adult's activation rises from the beat's first step, so its mitral
        // valve shuts at the beat boundary and a one-beat trace from a beat start
        // sees no closure event: its isovolumic phases are checked by their
        // durations (tests/adult_clinical.rs), not here.
        let isovolumic = ISOVOLUMIC.iter().filter(|(s, ..)| *s == scenario.name && model.as_str() != "adult");
        for (_, side, phase, d) in isovolumic {
            let (b, v) = (phase_change(&base.phases, *side, *phase), phase_change(&scen.phases, *side, *phase));
            let ok = match (b, v, d) {
                (Some(b), Some(v), Direction::Decrease) => b.abs() < ISOVOLUMIC_BASE_ML && v < -ISOVOLUMIC_LOSS_ML,
                (Some(b), Some(v), Direction::Increase) => b.abs() < ISOVOLUMIC_BASE_ML && v > ISOVOLUMIC_LOSS_ML,
                _ => false,
            };
            let line = format!(
                "{label}: {side:?} ventricular volume should {} during isovolumic {phase:?} (> {ISOVOLUMIC_LOSS_ML} ml): {b:?} → {v:?} ml",
                direction_word(*d)
            );
            if !ok {
                failures.push(line.clone());
            }
            lines.push(format!("{} {line}", if ok { "ok  " } else { "FAIL" }));
        }
        for (_, metric, lo, hi) in GRADES.iter().filter(|(s, ..)| *s == scenario.name) {
            let v = get(&scen.metrics, metric);
            let ok = v.is_some_and(|v| v >= *lo && v < *hi);
            let line = format!("{label}: {metric} should be in [{lo:.2}, {hi:.2}): {v:?}");
            if !ok {
                failures.push(line.clone());
            }
            lines.push(format!("{} {line}", if ok { "ok  " } else { "FAIL" }));
        }
    }
    println!("{}", lines.join("\n"));
    assert!(failures.is_empty(), "{} scenario claim(s) failed:\n{}", failures.len(), failures.join("\n"));
}

#[test]
fn library_scenarios_are_complete() {
    let scenarios = presets::scenarios();
    assert_eq!(scenarios.len(), presets::SCENARIO_FILES.len(), "a scenario file does not parse");
    for name in LIBRARY {
        let Some(s) = scenarios.iter().find(|s| s.name == *name) else {
            panic!("scenario {name} is missing from SCENARIO_FILES");
        };
        assert!(!s.models.is_empty(), "{name}: no models");
        assert!(!s.description.is_empty() && !s.title.is_empty(), "{name}: no title or description");
        assert!(!s.look_for.is_empty(), "{name}: nothing to look for");
        assert!(s.expect.len() >= s.look_for.len(), "{name}: fewer machine-checked claims than look-for lines");
        for m in &s.models {
            assert!(presets::model_names().contains(&m.as_str()), "{name}: unknown model {m}");
        }
    }
    let specific = MODEL_SPECIFIC.iter().map(|(s, m, ..)| (s, m)).chain(NOT_RISING.iter().map(|(s, m, _)| (s, m)));
    for (s, m) in specific {
        let scenario = scenarios.iter().find(|x| x.name == *s);
        assert!(scenario.is_some_and(|x| x.models.iter().any(|y| y == m)), "{s} does not apply to {m}");
    }
}

#[test]
fn aortic_regurgitation_grades_are_ordered() {
    let fraction = |name: &str, model: &str| -> f64 {
        let netlist = presets::model_with_scenario(model, Some(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        let s = settle(netlist).unwrap_or_else(|e| panic!("{name} on {model}: {e}"));
        get(&s.metrics, "ar_rf").unwrap_or(f64::NAN)
    };
    for model in ["three", "six", "smith", "smith-2004"] {
        let grades: Vec<f64> = ["mild", "moderate", "severe"]
            .iter()
            .map(|g| fraction(&format!("aortic-regurgitation-{g}"), model))
            .collect();
        assert!(
            grades[0] < grades[1] && grades[1] < grades[2],
            "{model}: regurgitant fractions {grades:?} not increasing"
        );
    }
}

fn settled(model: &str) -> Result<Simulation, String> {
    let netlist = presets::model(model).map_err(|e| format!("{model}: {e}"))?;
    let mut sim = Simulation::new(netlist, Scheme::GaussSeidel, DT).map_err(|e| format!("{model}: {e}"))?;
    if !sim.settle(MAX_BEATS).map_err(|e| format!("{model}: {e}"))? {
        return Err(format!("{model} did not settle"));
    }
    Ok(sim)
}

#[test]
fn vena_cava_occlusion_recovers_ees() {
    let fits = parallel(vec!["three", "six"], |model| {
        let fit = settled(model).and_then(|mut sim| {
            manoeuvre::vena_cava_occlusion(&mut sim, OcclusionParams::default()).map_err(|e| e.to_string())
        });
        (model, fit)
    });
    for (model, fit) in fits {
        let fit = fit.unwrap_or_else(|e| panic!("{model}: {e}"));
        let ees = fit.model_ees.unwrap_or(f64::NAN);
        let error = fit.slope / ees - 1.0;
        println!(
            "{model}: ESPVR slope {:.4} vs Ees {ees:.4} mmHg/ml ({:+.3} %), Vd {:.3} ml, r² {:.6}",
            fit.slope,
            100.0 * error,
            fit.intercept_ml,
            fit.r_squared
        );
        assert!(error.abs() < 0.05, "{model}: fitted slope {:.4} is not within 5 % of Ees {ees:.4}", fit.slope);
        assert!(fit.r_squared > 0.99, "{model}: r² {}", fit.r_squared);
        assert_eq!(fit.beats.len(), 8);
        // The family of loops: each smaller than the last, the ES points moving down and left.
        for pair in fit.beats.windows(2) {
            assert!(pair[1].es_volume < pair[0].es_volume && pair[1].es_pressure < pair[0].es_pressure, "{model}");
            assert!(pair[1].stressed_volume_ml < pair[0].stressed_volume_ml, "{model}");
        }
        for b in &fit.beats {
            assert!(
                b.samples.len() > 500 && b.samples.len() < 1000,
                "{model}: {} samples in a 0.75 s beat",
                b.samples.len()
            );
        }
        let last = fit.beats.last().map(|b| b.stressed_volume_ml).unwrap_or(f64::NAN);
        let expected = 0.7 * fit.baseline_stressed_volume_ml;
        assert!((last - expected).abs() < 0.01 * expected, "{model}: ramp ended at {last}, expected {expected}");
    }
}

#[test]
fn vena_cava_occlusion_finds_a_shifted_vd() {
    let mut netlist = presets::model("three").unwrap_or_else(|e| panic!("{e}"));
    let mut sim = Simulation::new(netlist.clone(), Scheme::GaussSeidel, DT).unwrap_or_else(|e| panic!("{e}"));
    sim.set_param("lv.vd", 25.0).unwrap_or_else(|e| panic!("{e}"));
    netlist = sim.network().netlist().clone();
    sim.set_netlist(netlist).unwrap_or_else(|e| panic!("{e}"));
    assert!(sim.settle(MAX_BEATS).unwrap_or(false));
    let fit = manoeuvre::vena_cava_occlusion(&mut sim, OcclusionParams::default()).unwrap_or_else(|e| panic!("{e}"));
    let ees = fit.model_ees.unwrap_or(f64::NAN);
    assert!((fit.slope / ees - 1.0).abs() < 0.05, "slope {} vs Ees {ees}", fit.slope);
    assert!((fit.intercept_ml - 25.0).abs() < 2.0, "Vd {} vs 25 ml", fit.intercept_ml);
}

#[test]
fn valve_closure_points_give_a_line_too() {
    let mut sim = settled("six").unwrap();
    let params = OcclusionParams { end_systole: EndSystole::ValveClosure, ..Default::default() };
    let fit = manoeuvre::vena_cava_occlusion(&mut sim, params).unwrap_or_else(|e| panic!("{e}"));
    let ees = fit.model_ees.unwrap_or(f64::NAN);
    println!(
        "six, valve-closure ES points: slope {:.4} vs Ees {ees:.4} ({:+.2} %)",
        fit.slope,
        100.0 * (fit.slope / ees - 1.0)
    );
    assert!(fit.slope > 0.0 && fit.r_squared > 0.99);
    assert!(
        manoeuvre::vena_cava_occlusion(&mut sim, OcclusionParams { reduction: 1.5, ..Default::default() }).is_err()
    );
}

#[test]
fn afterload_step_and_inotrope() {
    let mut sim = settled("six").unwrap();
    let before = manoeuvre::record_beat(&mut sim, 1e-3).unwrap_or_else(|e| panic!("{e}"));
    let b = before.summary.left.unwrap_or_default();
    assert!(before.samples.len() > 500, "a pinned loop needs its samples");

    let step = manoeuvre::afterload_step(&mut sim, 1.5).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(step.path, "sys.resistance");
    assert!((step.after - 1.5 * step.before).abs() < 1e-12);
    assert!(sim.settle(MAX_BEATS).unwrap_or(false));
    let a = sim.last_beat().and_then(|s| s.left).unwrap_or_default();
    assert!(a.mean_arterial > b.mean_arterial && a.esv > b.esv && a.sv < b.sv, "afterload up: {b:?} → {a:?}");
    step.undo(&mut sim).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(sim.network().param("sys.resistance").ok(), Some(step.before));

    let step = manoeuvre::inotrope(&mut sim, 1.5).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(step.path, "lv.ees");
    assert!(sim.settle(MAX_BEATS).unwrap_or(false));
    let i = sim.last_beat().and_then(|s| s.left).unwrap_or_default();
    assert!(i.sv > b.sv && i.esv < b.esv && i.ef > b.ef, "inotrope: {b:?} → {i:?}");
}

/// A stressed-volume scenario starts with the changed volume also on models
/// whose every compartment has an initial volume (`six`, `smith-2004`).
/// (`hfref` is not offered on `six`: its very compliant LV turns the extra
/// volume into more output.)
#[test]
fn stressed_volume_scenarios_reach_six() {
    let Some(s) = presets::scenarios().into_iter().find(|s| s.name == "haemorrhage") else { panic!("no haemorrhage") };
    for model in ["six", "smith-2004"] {
        let base = presets::model(model).unwrap();
        let before = Simulation::new(base.clone(), Scheme::GaussSeidel, DT).unwrap();
        let expected = 0.7 * before.network().stressed_volume(before.state());
        let sim = Simulation::new(s.apply(&base).unwrap(), Scheme::GaussSeidel, DT).unwrap();
        let total = sim.network().stressed_volume(sim.state());
        assert!((total - expected).abs() < 1e-6, "haemorrhage on {model} starts with {total} ml, not {expected}");
    }
}

#[test]
fn occlusion_in_slices_matches_one_shot() {
    let sim = settled("three").unwrap();
    let one_shot = manoeuvre::vena_cava_occlusion(&mut sim.clone(), OcclusionParams::default()).unwrap();
    let mut sliced_sim = sim.clone();
    let mut run = manoeuvre::Occlusion::start(&sliced_sim, OcclusionParams::default()).unwrap();
    let mut slices = 0;
    while !run.advance(&mut sliced_sim, 1000).unwrap() {
        slices += 1;
        assert!(run.beats().len() <= 8);
    }
    let sliced = run.fit().unwrap();
    assert!(slices > 10, "{slices} slices");
    assert_eq!(sliced.slope, one_shot.slope);
    assert_eq!(sliced.beats.len(), one_shot.beats.len());
}

/// `mr_rf` / `tr_rf` / `ar_rf` against a hand calculation: one more beat traced
/// step by step (0.75 s = 7500 whole steps, so no step straddles the beat
/// boundary), each valve's forward and backward volume summed as Σ q·δt; and
/// the echo formula RF = (total SV − forward SV) / total SV.
#[test]
fn clinical_regurgitant_fractions_match_a_hand_calculation() {
    for (model, scenario, valve_in, valve_out, key, prefix) in [
        ("six", "mitral-regurgitation", "mv", "av", "mr_rf", ""),
        ("smith", "mitral-regurgitation", "mv", "av", "mr_rf", ""),
        ("smith-2004", "tricuspid-regurgitation", "tv", "pv", "tr_rf", "rv_"),
        ("smith", "aortic-regurgitation-moderate", "mv", "av", "ar_rf", ""),
    ] {
        let netlist = presets::model_with_scenario(model, Some(scenario)).unwrap();
        let mut sim = Simulation::new(netlist, Scheme::GaussSeidel, DT).unwrap();
        assert!(sim.settle(MAX_BEATS).unwrap(), "{scenario} on {model}");
        let (jin, jout) = (
            sim.network().netlist().connection_index(valve_in).unwrap(),
            sim.network().netlist().connection_index(valve_out).unwrap(),
        );
        let (mut in_back, mut out_fwd, mut out_back) = (0.0, 0.0, 0.0);
        let beat = loop {
            let done = sim.step().cloned();
            let q = &sim.state().flows;
            in_back += DT * (-q[jin]).max(0.0);
            out_fwd += DT * q[jout].max(0.0);
            out_back += DT * (-q[jout]).max(0.0);
            if let Some(b) = done {
                break b;
            }
        };
        let m = beat.metrics(sim.network());
        let got = get(&m, key).unwrap();
        let hand = if key == "ar_rf" { out_back / out_fwd } else { in_back / (out_fwd + in_back) };
        println!("{scenario} on {model}: {key} {got:.6}, by hand {hand:.6}");
        assert!((got - hand).abs() < 1e-9, "{scenario} on {model}: {key} {got} vs hand {hand}");
        let (sv, fsv) =
            (get(&m, &format!("{prefix}sv_ml")).unwrap(), get(&m, &format!("{prefix}forward_sv_ml")).unwrap());
        if key != "ar_rf" {
            let echo = (sv - fsv) / sv;
            assert!((got - echo).abs() < 0.02, "{scenario} on {model}: {key} {got} vs (SV − forward SV)/SV {echo}");
        }
    }
    // Competent valves: zero; no outflow valve (heart block ejects nothing): absent.
    let mut sim = Simulation::new(presets::model("smith").unwrap(), Scheme::GaussSeidel, DT).unwrap();
    assert!(sim.settle(MAX_BEATS).unwrap());
    let m = sim.last_beat().unwrap().metrics(sim.network());
    for key in ["mr_rf", "ar_rf", "tr_rf", "pr_rf"] {
        assert_eq!(get(&m, key), Some(0.0), "{key}");
    }
    let single = Simulation::new(presets::model("single-active").unwrap(), Scheme::GaussSeidel, DT).unwrap();
    assert!(single.last_beat().is_none());
}
