//! The resumable settle (`Simulation::start_settle` / `continue_settle`)
//! against the blocking `Simulation::reach_steady_state`: for the shooting
//! models (six, smith, smith-2004; the shooting run itself pauses between
//! beats), the beat-by-beat method and the reflex model
//! (ursino: a coarse and a fine phase) the chunked run ends on the same
//! state and last beat, bit for bit, with the same report, whatever the
//! step budget per call.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use haemolab::sim::beat::STEADY_STATE_TOLERANCE;
use haemolab::sim::{Scheme, SettleMethod, SettleReport, Simulation, presets};

const DT: f64 = 1e-4;
/// The app's beat budget.
const MAX_BEATS: u64 = 500;

fn sim(model: &str) -> Simulation {
    Simulation::new(presets::model(model).unwrap(), Scheme::GaussSeidel, DT).unwrap()
}

/// Runs the resumable settle with `budget` steps per call; returns the
/// report and the number of calls.
fn chunked(sim: &mut Simulation, method: SettleMethod, budget: u64) -> (SettleReport, u64) {
    let mut job = sim.start_settle(method, MAX_BEATS, STEADY_STATE_TOLERANCE);
    let mut calls = 0;
    loop {
        calls += 1;
        assert!(calls < 1_000_000, "the settle never ended");
        if let Some(report) = sim.continue_settle(&mut job, budget).unwrap() {
            assert!(job.is_done());
            assert_eq!(sim.continue_settle(&mut job, budget).unwrap(), None, "a finished job runs no further");
            return (report, calls);
        }
    }
}

/// Bit-identical comparison: `{:?}` of an f64 is its shortest round-trip
/// form, so equal strings mean equal bits.
fn same(a: &Simulation, b: &Simulation, label: &str) {
    assert_eq!(format!("{:?}", a.state()), format!("{:?}", b.state()), "{label}: state");
    assert_eq!(format!("{:?}", a.last_beat()), format!("{:?}", b.last_beat()), "{label}: last beat");
    assert_eq!(a.steps(), b.steps(), "{label}: steps");
    assert_eq!(a.dt(), b.dt(), "{label}: dt restored");
}

fn check(model: &str, method: SettleMethod, budgets: &[u64]) -> Vec<u64> {
    let mut blocking = sim(model);
    let expected = blocking.reach_steady_state(method, MAX_BEATS, STEADY_STATE_TOLERANCE).unwrap();
    let mut calls = Vec::new();
    for &budget in budgets {
        let label = format!("{model}/{method:?}/budget {budget}");
        let mut split = sim(model);
        let (report, n) = chunked(&mut split, method, budget);
        same(&blocking, &split, &label);
        assert_eq!(format!("{report:?}"), format!("{expected:?}"), "{label}: report");
        calls.push(n);
    }
    calls
}

#[test]
fn shooting_models_settle_identically_in_chunks() {
    for model in ["six", "smith", "smith-2004"] {
        let report = sim(model).reach_steady_state(SettleMethod::Shooting, MAX_BEATS, STEADY_STATE_TOLERANCE).unwrap();
        assert_eq!(report.method, SettleMethod::Shooting, "{model}: {report:?}");
        let calls = check(model, SettleMethod::Shooting, &[5000, 1]);
        // The shooting run pauses between its beats too: on a budget of one
        // step, one beat per call (the last also runs the analysed beat).
        assert!(calls[1] + 2 >= report.beats && report.beats > 5, "{model}: {calls:?} calls, {report:?}");
        assert!(calls[0] > 1, "{model}: a budget under a beat's steps must pause: {calls:?}");
    }
}

#[test]
fn beat_by_beat_settle_is_chunked_and_identical() {
    let mut blocking = sim("six");
    let report = blocking.reach_steady_state(SettleMethod::Beats, MAX_BEATS, STEADY_STATE_TOLERANCE).unwrap();
    assert!(report.beats > 3, "the beat-by-beat settle should take several beats: {report:?}");
    let calls = check("six", SettleMethod::Beats, &[5000, 1]);
    // One beat at 1e-4 s is thousands of steps: a budget of 1 pauses after each beat.
    assert_eq!(calls[1], report.beats, "budget 1: one beat per call");
    assert!(calls[0] > 1, "budget 5000 must take more than one call: {calls:?}");
}

#[test]
fn reflex_model_settles_identically_in_chunks() {
    let mut blocking = sim("ursino");
    let report = blocking.reach_steady_state(SettleMethod::Shooting, MAX_BEATS, STEADY_STATE_TOLERANCE).unwrap();
    assert_eq!(report.method, SettleMethod::Reflex);
    let calls = check("ursino", SettleMethod::Shooting, &[5000, 20_000]);
    // Both phases pause: far more calls than the one a blocking run is.
    assert!(calls[0] > 10 && calls[0] >= calls[1], "{calls:?}");
}
