//! Fuzz target 1: random parameter sets for every model through
//! `Simulation::set_param` and a few beats.
//!
//! Values: log-uniform across and two decades beyond each parameter's range,
//! its ends, and 0, negatives, ±inf, NaN, 1e308, subnormals. Properties:
//! - a refused value leaves every parameter bit-identical and names the parameter;
//! - an accepted one lies within the parameter table's range;
//! - never a panic, never NaN/inf in the state sampled as the traces sample it
//!   (every 10 steps) or in the read-outs;
//! - a run that succeeds conserves the loop's volume to 1e-9 (relative) and
//!   passes the plausibility check;
//! - a run that fails reports an instability and leaves a finite, healthy,
//!   rolled-back state whose read-outs (if any) are plausible.
//!
//! Short run: 1,000 cases (`cargo test`); long: `bash .ci/fuzz-long`.

#![cfg(not(target_arch = "wasm32"))]
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

mod fuzz_common;

use std::cell::Cell;

use haemolab::sim::{Scheme, SimError, Simulation, presets};
use proptest::prelude::*;
use proptest::test_runner::TestRunner;

/// What the cases did, printed at the end (the figures in docs/hardening.md).
#[derive(Default)]
struct Tally {
    cases: Cell<u64>,
    accepted: Cell<u64>,
    refused: Cell<u64>,
    ran: Cell<u64>,
    unstable: Cell<u64>,
}

fn bump(c: &Cell<u64>) {
    c.set(c.get() + 1);
}

/// Steps between two trace samples (the app samples every 1 ms at dt = 0.1 ms).
const SAMPLE_EVERY: u64 = 10;
/// Beats run per case, at most this much simulated time \[s\].
const BEATS: u64 = 2;
const MAX_SECONDS: f64 = 3.0;

fn bits(sim: &Simulation) -> Vec<(String, u64)> {
    sim.network().params().into_iter().map(|p| (p.path, p.value.to_bits())).collect()
}

fn all_finite(sim: &Simulation) -> bool {
    let s = sim.state();
    s.pressures.iter().chain(&s.volumes).chain(&s.flows).all(|x| x.is_finite()) && s.time.is_finite()
}

/// Runs up to [`BEATS`] beats (at most [`MAX_SECONDS`]), sampling the state as the traces do.
fn run(sim: &mut Simulation) -> Result<(), SimError> {
    let target = sim.state().clock.beats + BEATS;
    let end = sim.state().time + MAX_SECONDS;
    while sim.state().clock.beats < target && sim.state().time < end {
        sim.step();
        if let Some(e) = sim.instability().cloned() {
            sim.clear_instability();
            return Err(e);
        }
        if sim.steps().is_multiple_of(SAMPLE_EVERY) && !all_finite(sim) {
            // What the app and the CLI do before recording a sample.
            let e = sim.check_health().expect_err("a non-finite sample passed the health check");
            return Err(e);
        }
    }
    sim.check_health()
}

fn check_case(model: &str, changes: &[(usize, u8, f64)], tally: &Tally) -> Result<(), TestCaseError> {
    bump(&tally.cases);
    let mut sim = Simulation::new(presets::model(model).unwrap(), Scheme::GaussSeidel, 1e-4).unwrap();
    let params = sim.network().params();
    let closed = !sim.network().compartment_laws().iter().any(|l| l.is_boundary());
    for &(index, selector, u) in changes {
        let p = &params[index % params.len()];
        let value = fuzz_common::value_in_and_beyond(p.min, p.max, selector, u);
        let before = bits(&sim);
        match sim.set_param(&p.path, value) {
            Ok(()) => {
                bump(&tally.accepted);
                let competent = p.path.ends_with(".backflow_factor") && value == f64::INFINITY;
                prop_assert!(competent || (p.min..=p.max).contains(&value), "{} = {value} accepted", p.path);
            }
            Err(e) => {
                bump(&tally.refused);
                prop_assert_eq!(&bits(&sim), &before, "{} = {} refused but changed something", p.path, value);
                prop_assert!(e.to_string().contains(&p.path), "{e} does not name {}", p.path);
            }
        }
    }
    let volume = sim.network().total_volume(sim.state());
    match run(&mut sim) {
        Ok(()) => {
            bump(&tally.ran);
            prop_assert!(all_finite(&sim));
            if closed {
                let drift = (sim.network().total_volume(sim.state()) - volume).abs() / volume.abs().max(1.0);
                prop_assert!(drift < 1e-9, "{model}: volume drift {drift:e}");
            }
            if let Some(b) = sim.last_beat() {
                prop_assert!(b.check_physical().is_ok(), "{model}: {:?}", b.check_physical());
                for (k, v) in b.metrics(sim.network()) {
                    prop_assert!(v.is_none_or(f64::is_finite), "{model}: {k} = {v:?}");
                }
            }
        }
        Err(e) => {
            bump(&tally.unstable);
            prop_assert!(matches!(e, SimError::Unstable { .. }), "{e}");
            prop_assert!(all_finite(&sim), "{model}: not rolled back to a finite state");
            prop_assert!(sim.check_health().is_ok(), "{model}: the restored state is unhealthy");
            if let Some(b) = sim.last_beat() {
                prop_assert!(b.check_physical().is_ok(), "{model}: shows {:?} after the rollback", b.check_physical());
            }
            for p in sim.network().params() {
                let competent = p.path.ends_with(".backflow_factor") && p.value == f64::INFINITY;
                prop_assert!(competent || (p.min..=p.max).contains(&p.value), "{} = {}", p.path, p.value);
            }
        }
    }
    Ok(())
}

#[test]
fn random_parameter_sets_never_panic_and_never_show_nonsense() {
    let mut runner = TestRunner::new(fuzz_common::config(1000));
    let strategy = (0usize..64, prop::collection::vec((0usize..1000, any::<u8>(), 0.0f64..1.0), 1..6));
    let tally = Tally::default();
    let names = presets::model_names();
    let result = runner.run(&strategy, |(model, changes)| check_case(names[model % names.len()], &changes, &tally));
    eprintln!(
        "fuzz_params: {} cases; values accepted {}, refused {}; runs ok {}, unstable and rolled back {}",
        tally.cases.get(),
        tally.accepted.get(),
        tally.refused.get(),
        tally.ran.get(),
        tally.unstable.get()
    );
    if let Err(e) = result {
        panic!("{e}");
    }
}
