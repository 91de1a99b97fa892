//! The shipped steady states (`assets/steady-states.json`, which the app
//! opens on): every built-in model × scenario has one, and each is the
//! periodic steady state of today's code to the settle tolerance, so a
//! change to a model, a scenario or the equations cannot leave the app
//! opening on a stale state unnoticed.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use haemolab::sim::steady_states::{self, MAX_FINISH_BEATS, REGENERATE, SteadyState};
use haemolab::sim::{Simulation, presets};

fn regenerate() -> String {
    format!("rewrite them with `{REGENERATE}` (from the repository's root) and commit assets/steady-states.json")
}

fn fresh(entry: &SteadyState) -> Simulation {
    let netlist = presets::model_with_scenario(&entry.model, Some(&entry.scenario)).unwrap();
    Simulation::new(netlist, steady_states::SCHEME, steady_states::DT).unwrap()
}

#[test]
fn the_shipped_file_parses_and_covers_every_model_and_scenario() {
    let file = steady_states::parse(steady_states::SHIPPED_JSON).unwrap_or_else(|e| panic!("{e}; {}", regenerate()));
    assert_eq!(steady_states::shipped().len(), file.states.len());
    let mut missing = Vec::new();
    for (model, scenario) in steady_states::preset_pairs() {
        let netlist = presets::model_with_scenario(model, Some(&scenario)).unwrap();
        let sim = Simulation::new(netlist, steady_states::SCHEME, steady_states::DT).unwrap();
        match steady_states::find(sim.network().netlist()) {
            Some(entry) => assert_eq!((entry.model.as_str(), entry.scenario.as_str()), (model, scenario.as_str())),
            None => missing.push(format!("{model} / {scenario}")),
        }
    }
    assert!(
        missing.is_empty(),
        "no shipped steady state (new, or the model or scenario changed) for: {}; {}",
        missing.join(", "),
        regenerate()
    );
    // Nothing stale kept: one entry per preset.
    assert_eq!(
        file.states.len(),
        steady_states::preset_pairs().len(),
        "entries for presets that are gone; {}",
        regenerate()
    );
}

/// Each entry restored (a reflex model's finished, which must meet the
/// settle tolerance within its few beats), then two more beats: the
/// beat-to-beat change (the reflex's included) is still that small. A state computed by older code, or for other
/// parameters, is not periodic under today's and fails here.
#[test]
fn every_shipped_state_is_the_steady_state_of_todays_code() {
    let mut stale = Vec::new();
    for entry in steady_states::shipped() {
        let mut sim = fresh(entry);
        let tolerance = sim.settle_tolerance();
        let name = format!("{} / {}", entry.model, entry.scenario);
        let restored = match steady_states::restore(&mut sim, entry) {
            Ok(r) => r,
            Err(e) => {
                stale.push(format!("{name}: {e}"));
                continue;
            }
        };
        if !entry.converged {
            continue; // the app shows where its settle stopped; nothing to hold it to
        }
        if !restored.converged {
            stale.push(format!("{name}: not steady after {MAX_FINISH_BEATS} beats from the stored state"));
            continue;
        }
        // And it stays there: the beats after it change as little (a reflex's
        // discrete orbit repeats only to about its tolerance, so within 3×).
        sim.run_beats(2).unwrap();
        let change = sim.last_beat().unwrap().periodicity_error;
        if change.is_nan() || change > 3.0 * tolerance {
            stale.push(format!("{name}: beat-to-beat change {change:.2e} two beats on (tolerance {tolerance:.0e})"));
        }
    }
    assert!(stale.is_empty(), "shipped steady states that are not today's: {}; {}", stale.join("; "), regenerate());
}

/// A stale entry is caught: the healthy `three` state under another
/// parameter is neither found (its fingerprint differs) nor periodic.
#[test]
fn a_changed_model_finds_no_state_and_an_old_state_is_not_periodic() {
    let entry = steady_states::shipped().iter().find(|s| s.model == "three" && s.scenario == presets::HEALTHY).unwrap();
    let mut netlist = presets::model("three").unwrap();
    netlist.heart_rate_bpm *= 1.1;
    let mut sim = Simulation::new(netlist, steady_states::SCHEME, steady_states::DT).unwrap();
    assert!(steady_states::find(sim.network().netlist()).is_none());
    steady_states::restore(&mut sim, entry).unwrap();
    sim.run_beats(2).unwrap();
    let change = sim.last_beat().unwrap().periodicity_error;
    assert!(change > 100.0 * sim.settle_tolerance(), "a state for 10 % slower beats looks periodic: {change:e}");
}

/// The stored state is the one the app's settle reaches (what `steady-states
/// --write` stores), to the stored digits: recomputed for the models
/// without a reflex whose settle is quick, each restored state's read-outs
/// match the fresh settle's.
#[test]
fn restored_read_outs_match_a_fresh_settle() {
    for (model, scenario) in
        [("three", presets::HEALTHY), ("six", "aortic-stenosis"), ("single-active", presets::HEALTHY)]
    {
        let (computed, report) = steady_states::compute(model, scenario).unwrap();
        assert!(report.converged, "{model} / {scenario}");
        let shipped = steady_states::shipped().iter().find(|s| s.model == model && s.scenario == scenario).unwrap();
        let metrics = |entry: &SteadyState| {
            let mut sim = fresh(entry);
            steady_states::restore(&mut sim, entry).unwrap();
            sim.run_beats(1).unwrap();
            sim.last_beat().unwrap().metrics(sim.network())
        };
        let (a, b) = (metrics(&computed), metrics(shipped));
        for (key, value) in &a {
            let (Some(x), Some(Some(y))) = (value, b.get(key)) else { continue };
            assert!(
                (x - y).abs() <= 1e-6 * x.abs().max(1.0),
                "{model} / {scenario} {key}: {x} vs shipped {y}; {}",
                regenerate()
            );
        }
    }
}
