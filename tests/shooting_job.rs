//! The resumable shooting run (`ShootingJob`, src/sim/shooting.rs) against
//! the one-shot `shoot`: run a step budget at a time, from the initial
//! state and from mid-beat, on every scheme, a budget of one beat per call
//! or several, it ends on the same state and report, bit for bit, and it
//! really pauses (one beat per call on a budget of one step).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use haemolab::sim::shooting::{ShootingJob, ShootingOptions, shoot};
use haemolab::sim::{Network, Scheme, State, presets};

const DT: f64 = 1e-4;

fn network(model: &str, scenario: &str) -> Network {
    Network::new(presets::model_with_scenario(model, Some(scenario)).unwrap()).unwrap()
}

/// The job run `budget` steps per call: its result, the calls and the most
/// steps one call integrated.
fn chunked(net: &Network, scheme: Scheme, start: &State, budget: u64) -> (String, u64, u64) {
    let mut job = ShootingJob::new(net, scheme, DT, start, ShootingOptions::default());
    let (mut calls, mut most) = (0, 0);
    loop {
        calls += 1;
        assert!(calls < 100_000, "the job never ended");
        let before = job.steps_taken();
        let out = job.advance(budget);
        most = most.max(job.steps_taken() - before);
        if let Some(result) = out {
            assert!(job.is_done());
            assert!(job.advance(budget).is_none(), "a finished job runs no further");
            return (format!("{result:?}"), calls, most);
        }
        assert!(!job.is_done());
    }
}

/// `{:?}` of an f64 is its shortest round-trip form: equal strings, equal bits.
fn check(model: &str, scenario: &str, scheme: Scheme, start: &State) {
    let net = network(model, scenario);
    let once = shoot(&net, scheme, DT, start, ShootingOptions::default());
    // The job runs on its own copy of the model (Smith's septum keeps its
    // warm start in the network): the caller's network is left as it was,
    // so a second run is the same run.
    let again = shoot(&net, scheme, DT, start, ShootingOptions::default());
    assert_eq!(format!("{again:?}"), format!("{once:?}"), "{model}/{scenario}: a second run");
    let label = format!("{model}/{scenario}/{scheme:?}");
    let shot = once.as_ref().unwrap();
    let beat_steps = (60.0 / net.heart_rate_bpm() / DT).round() as u64;
    for budget in [1, 5000, 20_000, u64::MAX] {
        let (result, calls, most) = chunked(&net, scheme, start, budget);
        assert_eq!(result, format!("{once:?}"), "{label}, budget {budget}: not the one-shot result");
        if budget == 1 {
            // One beat per call (the last call may end without one).
            assert!(calls + 1 >= shot.report.beats, "{label}: {calls} calls for {} beats", shot.report.beats);
            assert!(most <= beat_steps + beat_steps / 100, "{label}: {most} steps in one call");
        } else if budget < u64::MAX {
            assert!(
                most < budget + beat_steps + beat_steps / 100,
                "{label}, budget {budget}: {most} steps in one call"
            );
        }
    }
}

#[test]
fn chunked_shooting_is_the_one_shot_bit_for_bit() {
    for (model, scenario) in [("smith", "healthy"), ("smith-2004", "healthy"), ("six", "healthy"), ("three", "healthy")]
    {
        let net = network(model, scenario);
        check(model, scenario, Scheme::GaussSeidel, &net.initial_state());
    }
    // Heart block: the rest state (no Newton on the beat map).
    check("smith", "heart-block", Scheme::GaussSeidel, &network("smith", "heart-block").initial_state());
}

#[test]
fn chunked_shooting_matches_on_every_scheme_and_from_mid_beat() {
    let net = network("six", "healthy");
    for scheme in [Scheme::Jacobi, Scheme::Rk4] {
        check("six", "healthy", scheme, &net.initial_state());
    }
    // Mid-beat: the partial beat first.
    let mut sim = haemolab::sim::Simulation::new(net.netlist().clone(), Scheme::GaussSeidel, DT).unwrap();
    for _ in 0..3210 {
        sim.step();
    }
    check("six", "healthy", Scheme::GaussSeidel, sim.state());
}
