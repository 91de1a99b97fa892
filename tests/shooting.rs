//! The periodic steady state by shooting (`src/sim/shooting.rs`) against
//! beat-by-beat settling, for every model × library scenario pair
//! (Gauss–Seidel, dt 1e-4 s, as the app and the CLI run):
//!
//! - every CLI read-out (`metrics` and `final`) of the shot orbit equals the
//!   beat-by-beat result to 1e-6 relative, the beat-by-beat run settled far
//!   tighter than the CLI's 1e-6 ([`REFERENCE_TOLERANCE`]) so that its own
//!   distance from the orbit does not count;
//! - the beat after the jump repeats the first one (every read-out to 1e-9
//!   relative, volumes to 1e-9 of the loop volume);
//! - degenerate and awkward cases end with a clear result, never a NaN.

#![cfg(not(target_arch = "wasm32"))] // the CLI's read-outs (`cli::final_values`) are native
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::BTreeMap;
use std::sync::Mutex;

use haemolab::cli::final_values;
use haemolab::sim::beat::STEADY_STATE_TOLERANCE;
use haemolab::sim::{Netlist, Network, Scheme, SettleMethod, Simulation, presets};

const DT: f64 = 1e-4;
/// The CLI's beat budget.
const MAX_BEATS: u64 = 2000;
/// Beat-to-beat change at which the beat-by-beat reference stops.
const REFERENCE_TOLERANCE: f64 = 1e-12;
/// Beats the reference may take to get there (heart block decays slowly).
const REFERENCE_MAX_BEATS: u64 = 4000;

type Readouts = BTreeMap<String, Option<f64>>;

/// The CLI's read-outs of a simulation: `metrics` of the last beat and `final`.
fn readouts(sim: &Simulation) -> Readouts {
    let mut out: Readouts = sim.last_beat().unwrap().metrics(sim.network());
    for (k, v) in final_values(sim.network(), sim.state()) {
        out.insert(format!("final.{k}"), Some(v));
    }
    out
}

/// `a` and `b` agree to `rel` relative; `floor` is the magnitude below which
/// a value counts as zero (a shut valve's flow, a competent valve's
/// regurgitant fraction), in the read-out's clinical unit.
fn close(a: Option<f64>, b: Option<f64>, rel: f64, floor: f64) -> bool {
    match (a, b) {
        (None, None) => true,
        (Some(a), Some(b)) => (a - b).abs() <= rel * a.abs().max(b.abs()).max(floor),
        _ => false,
    }
}

fn differences(a: &Readouts, b: &Readouts, rel: f64, floor: f64) -> Vec<String> {
    let mut out = Vec::new();
    if a.keys().ne(b.keys()) {
        out.push("the read-outs have different keys".to_string());
    }
    for (k, va) in a {
        let vb = b.get(k).copied().flatten();
        if !close(*va, vb, rel, floor) {
            out.push(format!("{k}: {va:?} vs {vb:?}"));
        }
    }
    out
}

/// The heart does not eject (heart block): no stroke volume on either side.
fn at_rest(r: &Readouts) -> bool {
    ["sv_ml", "rv_sv_ml"].iter().all(|k| r.get(*k).copied().flatten().is_none_or(|v| v.abs() < 1e-6))
}

/// Read-outs divided by the stroke volume or a valve's forward volume.
fn is_ratio_to_ejection(key: &str) -> bool {
    ["ea_mmhg_per_ml", "ees_ea", "_rf", "regurgitant_fraction"].iter().any(|s| key.ends_with(s))
        // Transvalvular gradients are defined while a valve is open: never at
        // the exact rest state, for a few steps of residual flow in the reference.
        || key.contains("_gradient_")
}

/// Every model × (healthy and every scenario that applies to it).
fn pairs() -> Vec<(String, String)> {
    let mut out = Vec::new();
    // Models with a reflex keep delay lines outside the beat map: they settle
    // by `settle_reflex` (tests/ursino.rs), not by shooting.
    let shootable =
        |m: &str| presets::model(m).ok().and_then(|n| Network::new(n).ok()).is_some_and(|n| n.is_shootable());
    for model in presets::model_names().into_iter().filter(|m| shootable(m)) {
        out.push((model.to_string(), presets::HEALTHY.to_string()));
        for s in presets::scenarios_for(model) {
            out.push((model.to_string(), s.name));
        }
    }
    out
}

/// Runs `jobs` on every core, results in order.
fn parallel<T: Send, R: Send>(jobs: Vec<T>, f: impl Fn(T) -> R + Sync) -> Vec<R> {
    let threads = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(2).min(jobs.len().max(1));
    let queue = Mutex::new(jobs.into_iter().enumerate().collect::<Vec<_>>());
    let out = Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| {
                while let Some((i, job)) = queue.lock().unwrap().pop() {
                    let r = f(job);
                    out.lock().unwrap().push((i, r));
                }
            });
        }
    });
    let mut out = out.into_inner().unwrap();
    out.sort_by_key(|(i, _)| *i);
    out.into_iter().map(|(_, r)| r).collect()
}

fn netlist(model: &str, scenario: &str) -> Netlist {
    presets::model_with_scenario(model, Some(scenario)).unwrap()
}

/// Shoots one pair and checks it; returns the failures.
fn check_pair(model: &str, scenario: &str, scheme: Scheme, dt: f64, reference: bool) -> Vec<String> {
    let label = format!("{model}/{scenario}/{}", scheme.name());
    let mut failures = Vec::new();
    let mut shot = Simulation::new(netlist(model, scenario), scheme, dt).unwrap();
    let report = match shot.reach_steady_state(SettleMethod::Shooting, MAX_BEATS, STEADY_STATE_TOLERANCE) {
        Ok(r) => r,
        Err(e) => return vec![format!("{label}: {e}")],
    };
    if report.method != SettleMethod::Shooting
        || !report.converged
        || report.residual.is_nan()
        || report.residual > 1e-11
    {
        failures.push(format!("{label}: not shot ({report:?})"));
    }
    let first = readouts(&shot);
    // The loop's volumes (a boundary's reservoir fills and empties for ever).
    let in_loop = |sim: &Simulation| -> Vec<f64> {
        let laws = sim.network().compartment_laws();
        sim.state().volumes.iter().zip(laws).filter(|(_, l)| !l.is_boundary()).map(|(v, _)| *v).collect()
    };
    let volumes = in_loop(&shot);
    shot.run_beats(1).unwrap();
    let next = readouts(&shot);
    let total: f64 = volumes.iter().map(|v| v.abs()).sum();
    let moved = in_loop(&shot).iter().zip(&volumes).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    if moved > 1e-9 * total {
        failures.push(format!("{label}: the next beat moves a volume by {moved:.3e} ml"));
    }
    for d in differences(&first, &next, 1e-9, 1e-3) {
        failures.push(format!("{label}: next beat differs: {d} ({report:?})"));
    }
    if reference {
        let mut beats = Simulation::new(netlist(model, scenario), scheme, dt).unwrap();
        beats.run_to_steady_state(REFERENCE_MAX_BEATS, REFERENCE_TOLERANCE).unwrap();
        let error = beats.last_beat().unwrap().periodicity_error;
        if error > 1e-10 {
            failures.push(format!("{label}: the reference only reached {error:.2e}"));
        }
        let mut reference = readouts(&beats);
        let mut shot = first.clone();
        if at_rest(&first) {
            // No ejection: the ratios to the stroke volume or the forward flow
            // are undefined (null) at the rest state, while the reference,
            // 1e-9 ml/s from rest, still divides by its residual flows.
            for k in first.keys().filter(|k| is_ratio_to_ejection(k)) {
                shot.remove(k);
                reference.remove(k);
            }
        }
        // A floor of 1e-2 (1e-8 in the read-out's unit): the reference's residual flows at rest.
        for d in differences(&shot, &reference, 1e-6, 1e-2) {
            failures.push(format!("{label}: shooting vs beat by beat: {d}"));
        }
    }
    failures
}

#[test]
fn shooting_equals_tightly_settled_beats_for_every_model_and_scenario() {
    let jobs = pairs();
    assert!(jobs.len() > 40, "the library has its pairs ({})", jobs.len());
    let failures: Vec<String> =
        parallel(jobs, |(m, s)| check_pair(&m, &s, Scheme::GaussSeidel, DT, true)).into_iter().flatten().collect();
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn shooting_finds_the_orbit_of_every_scheme() {
    let jobs: Vec<(&str, Scheme)> =
        ["six", "smith"].into_iter().flat_map(|m| [(m, Scheme::Jacobi), (m, Scheme::Rk4)]).collect();
    let failures: Vec<String> = parallel(jobs, |(m, scheme)| {
        check_pair(m, presets::HEALTHY, scheme, scheme.default_dt(), scheme == Scheme::Rk4)
    })
    .into_iter()
    .flatten()
    .collect();
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn shooting_is_far_cheaper_than_beats() {
    // Beats integrated (difference beats included) against beat-by-beat at
    // the CLI's tolerance: the count, not a timing.
    for (model, scenario) in
        [("six", "healthy"), ("six", "heart-block"), ("smith", "healthy"), ("smith-2004", "healthy")]
    {
        let mut shot = Simulation::new(netlist(model, scenario), Scheme::GaussSeidel, DT).unwrap();
        let r = shot.reach_steady_state(SettleMethod::Shooting, MAX_BEATS, STEADY_STATE_TOLERANCE).unwrap();
        let mut beats = Simulation::new(netlist(model, scenario), Scheme::GaussSeidel, DT).unwrap();
        let b = beats.reach_steady_state(SettleMethod::Beats, MAX_BEATS, STEADY_STATE_TOLERANCE).unwrap();
        assert!(b.converged && b.method == SettleMethod::Beats, "{model}/{scenario}: {b:?}");
        assert!(r.beats * 2 < b.beats, "{model}/{scenario}: shooting {} beats, beat by beat {}", r.beats, b.beats);
    }
}

#[test]
fn beats_method_is_the_old_settle_bit_for_bit() {
    let mut old = Simulation::new(netlist("six", "healthy"), Scheme::GaussSeidel, DT).unwrap();
    assert!(old.settle(500).unwrap());
    let mut new = Simulation::new(netlist("six", "healthy"), Scheme::GaussSeidel, DT).unwrap();
    let r = new.reach_steady_state(SettleMethod::Beats, 500, STEADY_STATE_TOLERANCE).unwrap();
    assert_eq!(old.state(), new.state());
    assert_eq!(old.last_beat(), new.last_beat());
    assert_eq!((r.beats, r.steps, r.iterations), (old.state().clock.beats, old.steps(), 0));
    assert_eq!(r.residual, old.last_beat().unwrap().periodicity_error);
}

#[test]
fn a_period_off_the_step_grid_finishes_beat_by_beat() {
    // 73 bpm: a beat is 8219.18 steps, so the discrete orbit repeats only
    // approximately; the shot gets close and plain beats finish it.
    let mut sim = Simulation::new(netlist("six", "healthy"), Scheme::GaussSeidel, DT).unwrap();
    sim.set_param("heart_rate", 73.0).unwrap();
    let r = sim.reach_steady_state(SettleMethod::Shooting, MAX_BEATS, STEADY_STATE_TOLERANCE).unwrap();
    assert!(r.converged, "{r:?}");
    assert!(sim.is_steady(STEADY_STATE_TOLERANCE));
    assert!(r.residual.is_finite() && r.beats < 100, "{r:?}");
}

#[test]
fn from_mid_beat_and_on_a_budget_it_ends_cleanly() {
    // Mid-beat (the Steady state button during a run): the partial beat first.
    let mut sim = Simulation::new(netlist("three", "healthy"), Scheme::GaussSeidel, DT).unwrap();
    for _ in 0..3210 {
        sim.step();
    }
    let r = sim.reach_steady_state(SettleMethod::Shooting, MAX_BEATS, STEADY_STATE_TOLERANCE).unwrap();
    assert!(r.converged && r.method == SettleMethod::Shooting, "{r:?}");
    assert!(sim.state().clock.phase < 1e-6, "ends on a beat start");
    // Two beats allowed: no orbit, a finite residual, the read-outs of the last beat.
    let mut sim = Simulation::new(netlist("smith", "healthy"), Scheme::GaussSeidel, DT).unwrap();
    let r = sim.reach_steady_state(SettleMethod::Shooting, 2, STEADY_STATE_TOLERANCE).unwrap();
    assert!(!r.converged && r.beats <= 2, "{r:?}");
    assert!(r.residual.is_finite() && r.note.is_some(), "{r:?}");
    let m = sim.last_beat().unwrap().metrics(sim.network());
    assert!(m.values().flatten().all(|v| v.is_finite()));
}

#[test]
fn heart_block_reaches_its_equilibrium() {
    // No activation: the orbit is the rest state, every pressure equal, no flow.
    for model in ["three", "six", "smith", "smith-2004"] {
        let mut sim = Simulation::new(netlist(model, "heart-block"), Scheme::GaussSeidel, DT).unwrap();
        let r = sim.reach_steady_state(SettleMethod::Shooting, MAX_BEATS, STEADY_STATE_TOLERANCE).unwrap();
        assert!(r.converged && r.method == SettleMethod::Shooting && r.beats < 60, "{model}: {r:?}");
        let m = sim.last_beat().unwrap().metrics(sim.network());
        let sv = m["sv_ml"].unwrap();
        assert!(sv.abs() < 1e-6, "{model}: SV {sv}");
        assert!(sim.state().flows.iter().all(|q| q.abs() < 1e-6), "{model}: flows {:?}", sim.state().flows);
    }
}

#[test]
fn analysing_only_the_last_beat_changes_nothing() {
    // The CLI's `--beats N` runs all but the last beat in the batch kernel:
    // the same state, steps and last beat as N analysed beats, bit for bit.
    for model in presets::model_names() {
        for scheme in [Scheme::GaussSeidel, Scheme::Jacobi] {
            for (offset, beats) in [(0, 2), (0, 5), (1234, 3)] {
                let fresh = || {
                    let mut sim = Simulation::new(netlist(model, "healthy"), scheme, DT).unwrap();
                    for _ in 0..offset {
                        sim.step();
                    }
                    sim
                };
                let (mut all, mut last) = (fresh(), fresh());
                all.run_beats(beats).unwrap();
                last.run_beats_analysing_last(beats).unwrap();
                let label = format!("{model}/{}/{offset}+{beats}", scheme.name());
                assert_eq!(all.steps(), last.steps(), "{label}: steps");
                assert_eq!(format!("{:?}", all.state()), format!("{:?}", last.state()), "{label}: state");
                assert_eq!(all.last_beat(), last.last_beat(), "{label}: last beat");
            }
        }
    }
}

#[test]
fn a_model_with_a_reflex_is_settled_by_its_own_method() {
    let mut sim = Simulation::new(netlist("ursino", presets::HEALTHY), Scheme::GaussSeidel, DT).unwrap();
    assert!(!sim.network().is_shootable());
    let r = sim.reach_steady_state(SettleMethod::Shooting, MAX_BEATS, STEADY_STATE_TOLERANCE).unwrap();
    assert!(r.converged && r.method == SettleMethod::Reflex && r.beats > 0, "{r:?}");
    assert!(r.residual <= STEADY_STATE_TOLERANCE, "{r:?}");
}
