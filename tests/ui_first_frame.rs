//! Whole loops in the first frame: the app as the desktop and web app build
//! it (settling in frames) opens every built-in model × scenario on its
//! stored steady state at once, so what the first frame draws is already a
//! whole beat (the PV loop, the Wiggers diagram) and a trend strip of the
//! steady state's values, with no settle job left; so do a scenario or model
//! switch, a link and a reset. A parameter change keeps its live transient.
#![cfg(all(feature = "gui", not(target_arch = "wasm32")))]
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use haemolab::app::HaemoApp;
use haemolab::app::commands::Command;
use haemolab::app::state::core::{Core, STEADY_DISPLAY_TOLERANCE};
use haemolab::app::state::settings::Settings;
use haemolab::sim::steady_states;

mod common;

/// Trend samples the first frame shows at least: the strip holds the
/// steady state's values back to time 0 (or its whole window), a beat each.
fn expected_trend(core: &Core) -> usize {
    let time = core.sim.state().time;
    let period = core.sim.state().clock.beat_period;
    ((time.min(core.trend.window_s) / period).floor() as usize).saturating_sub(2).max(2)
}

/// What the first frame would draw, checked: a whole beat of traces (the
/// PV loop and the Wiggers window cover it), the beat's read-outs, a full
/// trend, no settle job running.
fn assert_whole_beat(core: &Core, label: &str) {
    assert!(!core.is_settling(), "{label}: still settling");
    let (a, b) = core.last_beat_range().unwrap_or_else(|| panic!("{label}: no whole beat traced"));
    let period = core.beats.back().unwrap().duration;
    let samples = b - a;
    let expected = (period / haemolab::app::state::traces::SAMPLE_INTERVAL_S).round() as usize;
    assert!(samples + 2 >= expected, "{label}: {samples} samples in the beat, {expected} expected");
    for pv in &core.traces.pv {
        assert!(pv.ring.len() >= expected, "{label}: PV loop of {} samples", pv.ring.len());
    }
    assert!(core.sim.last_beat().is_some(), "{label}: no read-outs");
    // Steady as the read-outs say it, or (Heldt's sampled reflex, periodic to
    // about 1e-3) to its settle tolerance.
    let change = core.sim.last_beat().unwrap().periodicity_error;
    let steady = STEADY_DISPLAY_TOLERANCE.max(core.sim.settle_tolerance());
    assert!(change < steady, "{label}: the shown beat changes by {change:e} from the one before");
    let trend = expected_trend(core);
    assert!(core.trend.len() >= trend, "{label}: {} trend samples, {trend} expected", core.trend.len());
    // The strip holds the steady state's values: every sample the last beat's.
    for ring in [&core.trend.hr, &core.trend.map, &core.trend.sv] {
        let last = ring.last().unwrap().y;
        let first = ring.as_slice().first().unwrap().y;
        let same = (first - last).abs() <= 1e-3 * last.abs() || (first.is_nan() && last.is_nan());
        assert!(same, "{label}: trend {first} … {last}");
    }
}

fn frame_app(model: &str, scenario: &str) -> HaemoApp {
    let settings = Settings { model: model.into(), scenario: scenario.into(), ..Settings::default() };
    HaemoApp::new_settling_in_frames(settings).unwrap()
}

#[test]
fn every_model_and_scenario_opens_on_a_whole_steady_beat() {
    for (model, scenario) in steady_states::preset_pairs() {
        let app = frame_app(model, &scenario);
        let core = app.core.borrow();
        assert_eq!((core.model.as_str(), core.scenario.as_str()), (model, scenario.as_str()));
        assert_whole_beat(&core, &format!("{model} / {scenario} opened"));
        assert!(core.frame.open_ms >= 0.0 && core.frame.open_ms.is_finite());
    }
}

#[test]
fn switching_scenario_or_model_a_link_and_reset_show_a_whole_beat_at_once() {
    let mut app = frame_app("three", "healthy");
    for (model, scenario) in steady_states::preset_pairs() {
        if app.core.borrow().model != model {
            app.apply(None, Command::SetModel(model.into()));
            assert_whole_beat(&app.core.borrow(), &format!("model {model}"));
        }
        app.apply(None, Command::SetScenario(scenario.clone()));
        assert_whole_beat(&app.core.borrow(), &format!("{model} / {scenario} chosen"));
    }
    // A link to a scenario, then a reset after a parameter change.
    app.load_link("#m=ursino&s=haemorrhage-class-ii");
    assert_whole_beat(&app.core.borrow(), "link");
    assert_eq!(app.core.borrow().scenario, "haemorrhage-class-ii");
    let path = "blood.total_volume";
    let value = app.core.borrow().param(path).unwrap();
    app.apply(None, Command::SetParam { path: path.into(), value: 0.9 * value });
    app.tick(0.05);
    app.apply(None, Command::Reset);
    assert_whole_beat(&app.core.borrow(), "reset");
    assert_eq!(app.core.borrow().param(path), Some(value));
}

#[test]
fn a_parameter_change_keeps_its_live_transient() {
    let mut app = frame_app("ursino", "healthy");
    let before = app.core.borrow().metrics()["map_mmhg"].unwrap();
    let path = "blood.total_volume";
    let value = app.core.borrow().param(path).unwrap();
    app.apply(None, Command::SetParam { path: path.into(), value: 0.85 * value });
    let time = app.core.borrow().sim.state().time;
    app.settings.playing = true;
    app.tick(0.05);
    assert!(!app.core.borrow().is_settling(), "a parameter change does not settle");
    assert!(app.core.borrow_mut().run_script(5.0).unwrap());
    let core = app.core.borrow();
    assert!(!core.is_settling());
    assert!(core.sim.state().time - time > 5.0, "it ran on from the change in real time");
    let after = core.metrics()["map_mmhg"].unwrap();
    assert!(after < before - 5.0, "MAP {before} → {after}: the haemorrhage's transient shows");
    assert!(!core.is_steady(), "still in its transient");
}

/// The blocking open (tests, the scripting hook) opens on the same stored
/// state as the one the frames draw.
#[test]
fn the_blocking_open_shows_the_same_state() {
    for model in ["three", "smith", "ursino", "heldt"] {
        let split = frame_app(model, "healthy");
        let blocking = common::app(model);
        let (a, b) = (split.core.borrow(), blocking.core.borrow());
        assert_eq!(format!("{:?}", a.sim.state()), format!("{:?}", b.sim.state()), "{model}");
        assert_eq!(format!("{:?}", a.sim.last_beat()), format!("{:?}", b.sim.last_beat()), "{model}");
    }
}
