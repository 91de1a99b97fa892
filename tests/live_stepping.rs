//! The app's live stepping in chunks (`Simulation::run_steps_analysed`)
//! against one `Simulation::step` at a time: the same state,
//! every beat's summary, every trace sample and every instability (step,
//! message, rolled-back state), bit for bit, for every built-in model.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use haemolab::sim::elements::{ConnectionLaw, Resistor};
use haemolab::sim::{Scheme, Simulation, State, limits, presets};

/// Steps between trace samples in the app (1 ms at dt 1e-4 s).
const SAMPLE_EVERY: u64 = 10;

/// Every number of a state, as bits (−0 and +0 differ, NaN equals NaN).
fn bits(state: &State) -> Vec<u64> {
    let mut out = vec![state.time.to_bits(), state.activation.to_bits(), state.clock.phase.to_bits()];
    out.extend([state.clock.time_in_beat.to_bits(), state.clock.beat_period.to_bits(), state.clock.beats]);
    out.extend(state.volumes.iter().chain(&state.pressures).chain(&state.flows).map(|x| x.to_bits()));
    out.extend(state.open.iter().map(|&o| u64::from(o)));
    for c in &state.controllers {
        out.extend(c.delta.iter().chain([&c.filter]).map(|x| x.to_bits()));
    }
    out
}

/// What the app records, in order: finished beats (their `Debug` text:
/// shortest round-trip digits, so equal text is equal bits, NaN included),
/// trace samples (the state's bits at every `SAMPLE_EVERY`-th step) and
/// instabilities (step, message, the restored state).
#[derive(Debug, Default, PartialEq)]
struct Record {
    events: Vec<String>,
}

impl Record {
    fn after(&mut self, sim: &mut Simulation, beat_ended: bool) {
        if beat_ended {
            self.events.push(format!("beat at step {}: {:?}", sim.steps(), sim.last_beat().unwrap()));
        }
        if let Some(e) = sim.instability().cloned() {
            sim.clear_instability();
            self.events.push(format!("unstable at step {}: {e}; state {:?}", sim.steps(), bits(sim.state())));
        }
        if sim.steps().is_multiple_of(SAMPLE_EVERY) {
            self.events.push(format!("sample at step {}: {:?}", sim.steps(), bits(sim.state())));
        }
    }
}

/// `steps` steps one at a time.
fn by_step(sim: &mut Simulation, steps: u64, record: &mut Record) {
    for _ in 0..steps {
        let ended = sim.step().is_some();
        record.after(sim, ended);
    }
}

/// `steps` steps in chunks as the app asks for them: at most `cap` steps a
/// call (the frame's budget checks), each call stopping at beat ends and
/// trace samples. Returns the calls made.
fn by_chunks(sim: &mut Simulation, steps: u64, cap: u64, record: &mut Record) -> u64 {
    let (mut left, mut calls) = (steps, 0);
    while left > 0 {
        let run = sim.run_steps_analysed(left.min(cap), SAMPLE_EVERY);
        assert!(run.steps >= 1 && run.steps <= left.min(cap), "{run:?}");
        assert!(run.beat_ended <= run.beat_started);
        left -= run.steps;
        calls += 1;
        record.after(sim, run.beat_ended);
    }
    calls
}

fn fresh(model: &str) -> Simulation {
    Simulation::new(presets::model(model).unwrap(), Scheme::GaussSeidel, 1e-4).unwrap()
}

fn assert_same(model: &str, what: &str, a: &(Simulation, Record), b: &(Simulation, Record)) {
    assert_eq!(a.0.steps(), b.0.steps(), "{model} {what}: steps");
    assert_eq!(bits(a.0.state()), bits(b.0.state()), "{model} {what}: state");
    assert_eq!(format!("{:?}", a.0.last_beat()), format!("{:?}", b.0.last_beat()), "{model} {what}: last beat");
    assert_eq!(a.1.events.len(), b.1.events.len(), "{model} {what}: events recorded");
    for (k, (x, y)) in a.1.events.iter().zip(&b.1.events).enumerate() {
        assert_eq!(x, y, "{model} {what}: event {k}");
    }
}

#[test]
fn chunked_live_stepping_equals_single_steps_for_every_model() {
    for model in presets::model_names() {
        let mut one = (fresh(model), Record::default());
        let mut chunked = (fresh(model), Record::default());
        // Four beats or more, in uneven chunk caps, a heart-rate change
        // between two calls (mid-beat) and then a different cap.
        let beat_steps = (60.0 / chunked.0.network().heart_rate_bpm() / 1e-4).round() as u64;
        let (first, second) = (2 * beat_steps + 1234, 2 * beat_steps + 567);
        by_step(&mut one.0, first, &mut one.1);
        let calls = by_chunks(&mut chunked.0, first, 256, &mut chunked.1);
        assert_same(model, "first part", &one, &chunked);
        for sim in [&mut one.0, &mut chunked.0] {
            sim.set_param("heart_rate", 95.0).unwrap();
        }
        by_step(&mut one.0, second, &mut one.1);
        by_chunks(&mut chunked.0, second, 7, &mut chunked.1);
        assert_same(model, "after the heart-rate change", &one, &chunked);
        let beats = one.1.events.iter().filter(|e| e.starts_with("beat")).count();
        assert!(beats >= 4, "{model}: {beats} beats");
        assert!(one.1.events.iter().all(|e| !e.starts_with("unstable")), "{model}: unstable");
        // Chunks, not steps: about one call per trace sample.
        assert!(calls <= first / SAMPLE_EVERY + 20, "{model}: {calls} calls for {first} steps");
    }
}

#[test]
fn an_instability_mid_chunk_rolls_back_at_the_same_step_with_the_same_message() {
    let mut unstable = 0;
    for model in presets::model_names() {
        let mut one = (fresh(model), Record::default());
        let mut chunked = (fresh(model), Record::default());
        let warm = 15_000;
        by_step(&mut one.0, warm, &mut one.1);
        by_chunks(&mut chunked.0, warm, 1000, &mut chunked.1);
        let Some((limit, _)) = limits::stability_limit(one.0.network(), one.0.state(), Scheme::GaussSeidel) else {
            continue;
        };
        let dt = (1.9 * limit).min(limits::DT_MAX_S);
        if one.0.set_dt(dt).is_err() {
            continue;
        }
        chunked.0.set_dt(dt).unwrap();
        let steps = (4.0 / dt) as u64;
        by_step(&mut one.0, steps, &mut one.1);
        by_chunks(&mut chunked.0, steps, 1000, &mut chunked.1);
        assert_same(model, &format!("dt {dt}"), &one, &chunked);
        if one.1.events.iter().any(|e| e.starts_with("unstable")) {
            unstable += 1;
        }
    }
    assert!(unstable >= 2, "only {unstable} models became unstable at 1.9× their stability limit");
}

#[test]
fn chunks_stop_at_beat_ends_and_trace_samples() {
    let mut sim = fresh("six");
    let mut stops = 0;
    while sim.state().clock.beats < 3 {
        let beats = sim.state().clock.beats;
        let run = sim.run_steps_analysed(u64::MAX, SAMPLE_EVERY);
        // Either the step count is a multiple of the sample interval, or a beat started at the last step.
        assert!(
            sim.steps().is_multiple_of(SAMPLE_EVERY) || run.beat_started,
            "stopped at step {} without a reason",
            sim.steps()
        );
        assert_eq!(run.beat_started, sim.state().clock.beats > beats, "at step {}", sim.steps());
        assert!(run.steps <= SAMPLE_EVERY);
        stops += 1;
    }
    // Without a sample interval: one call per beat (at most 1024 steps a call).
    let before = sim.state().clock.beats;
    let mut calls = 0;
    while sim.state().clock.beats == before {
        let run = sim.run_steps_analysed(u64::MAX, 0);
        calls += 1;
        assert_eq!(run.steps == 1024, !run.beat_started);
    }
    assert!(stops > 3 && calls <= 8, "{stops} stops, {calls} calls");
}

#[test]
fn chunked_live_stepping_equals_single_steps_for_every_scenario() {
    // Valve lesions (backflow), stenoses, heart block (no ejection: ESP from
    // the smallest volume), reflex and posture scenarios: two beats each.
    let mut pairs = 0;
    for model in presets::model_names() {
        for scenario in presets::scenarios_for(model) {
            let netlist = presets::model_with_scenario(model, Some(&scenario.name)).unwrap();
            let sim = Simulation::new(netlist, Scheme::GaussSeidel, 1e-4).unwrap();
            let mut one = (sim.clone(), Record::default());
            let mut chunked = (sim, Record::default());
            let steps = (2.0 * 60.0 / one.0.network().heart_rate_bpm() / 1e-4) as u64 + 100;
            by_step(&mut one.0, steps, &mut one.1);
            by_chunks(&mut chunked.0, steps, 256, &mut chunked.1);
            assert_same(&format!("{model} / {}", scenario.name), "two beats", &one, &chunked);
            pairs += 1;
        }
    }
    assert!(pairs >= 30, "{pairs} model × scenario pairs");
}

#[test]
fn chunked_live_stepping_equals_single_steps_without_an_outflow_valve() {
    // Six with its aortic valve a plain resistor: the outflow never closes,
    // so the ESP is the pressure at the smallest volume (inside a chunk).
    let mut netlist = presets::model("six").unwrap();
    let av = netlist.connections.iter_mut().find(|c| c.name == "av").unwrap();
    av.law = ConnectionLaw::Resistor(Resistor { resistance: 0.05 });
    let sim = Simulation::new(netlist, Scheme::GaussSeidel, 1e-4).unwrap();
    let mut one = (sim.clone(), Record::default());
    let mut chunked = (sim, Record::default());
    by_step(&mut one.0, 30_000, &mut one.1);
    by_chunks(&mut chunked.0, 30_000, 256, &mut chunked.1);
    assert_same("six, resistive outflow", "four beats", &one, &chunked);
    let beat = one.0.last_beat().unwrap().left.unwrap();
    assert!(beat.times.outflow_close.is_none(), "{:?}", beat.times);
}
