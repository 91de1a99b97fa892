//! UI logic tests: the app driven through its plain methods and, for the
//! widgets, egui_kittest without rendering.
#![cfg(all(feature = "gui", not(target_arch = "wasm32")))]
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use egui_kittest::kittest::Queryable;
use haemolab::app::commands::Command;
use haemolab::app::state::readouts::readouts;
use haemolab::app::state::settings::{PressureUnit, Settings};
use haemolab::app::state::share::{base64_encode, compact_fragment, fragment_for};
use haemolab::app::view::widgets::{ParamGroup, param_rows};
use haemolab::app::{HaemoApp, state::core::CUSTOM};
use haemolab::sim::presets;

mod common;
use common::{app, frame_harness};

/// Runs `seconds` of simulated time (real-time path, one "frame" per 0.1 s at 10×).
fn run(app: &mut HaemoApp, seconds: f64) {
    app.settings.playing = true;
    app.settings.speed = 10.0;
    let frames = (seconds / 1.0).ceil() as usize;
    for _ in 0..frames {
        app.tick(0.1);
    }
}

fn settle(app: &mut HaemoApp) {
    app.apply(None, Command::Settle);
}

fn metric(app: &HaemoApp, key: &str) -> f64 {
    app.core.borrow().metrics().get(key).copied().flatten().unwrap_or(f64::NAN)
}

#[test]
fn sliders_exist_for_every_parameter_of_every_model() {
    for model in presets::model_names() {
        let app = app(model);
        let core = app.core.borrow();
        let rows = param_rows(&core);
        let params = core.sim.network().params();
        assert_eq!(rows.len(), params.len(), "{model}");
        for p in &params {
            let row = rows.iter().find(|r| r.desc.path == p.path).unwrap();
            assert!(row.min < row.max, "{model} {}", p.path);
            if p.value.is_finite() && !row.backflow {
                assert!(row.min <= p.value && p.value <= row.max, "{model} {} default inside range", p.path);
            }
        }
        drop(core);
        // Widgets: one slider per finite-valued parameter, one checkbox per competent valve.
        let competent = rows.iter().filter(|r| r.backflow && r.desc.value.is_infinite()).count();
        // A controller's parameters are the Reflex panel's: switches, and sliders folded away.
        let reflex = rows.iter().filter(|r| r.group == ParamGroup::Reflex).count();
        // The posture's are the Posture panel's: the tilt and LBNP sliders, a
        // switch, the rest folded away.
        let posture = rows.iter().filter(|r| r.group == ParamGroup::Posture).count();
        let posture_sliders = if posture > 0 { 2 } else { 0 };
        // What a running reflex sets is shown greyed with the beat's value, no slider.
        let controlled = rows
            .iter()
            .filter(|r| r.controlled.is_some() && !matches!(r.group, ParamGroup::Reflex | ParamGroup::Posture))
            .count();
        let mut harness = common::builder().with_size([1600.0, 4000.0]).build_ui_state(
            |ui, app: &mut HaemoApp| {
                app.draw(ui);
            },
            app,
        );
        harness.run_steps(2);
        let sliders = harness.query_all_by_role(egui::accesskit::Role::Slider).count();
        // the speed slider in the top bar is one more
        assert_eq!(
            sliders,
            rows.len() - competent - reflex - posture - controlled + posture_sliders + 1,
            "{model}: sliders"
        );
        assert_eq!(harness.query_all_by_label_contains("(set by the reflex)").count(), controlled, "{model}");
        for r in rows.iter().filter(|r| r.backflow && r.desc.value.is_infinite()) {
            let _ = r;
        }
        if competent > 0 {
            assert!(harness.query_all_by_label("competent (no backflow)").count() >= competent, "{model}");
        }
    }
}

#[test]
fn moving_a_slider_changes_the_readouts() {
    let mut app = app("three");
    settle(&mut app);
    let sv = metric(&app, "sv_ml");
    let ees = app.core.borrow().param("lv.ees").unwrap();
    app.apply(None, Command::SetParam { path: "lv.ees".into(), value: ees * 2.0 });
    run(&mut app, 3.0);
    let sv2 = metric(&app, "sv_ml");
    assert!(sv2 > sv + 1.0, "SV {sv} → {sv2}");
    assert!(app.core.borrow().status.is_none());
}

#[test]
fn scenario_switch_changes_readouts() {
    let mut app = app("three");
    settle(&mut app);
    let sbp = metric(&app, "sbp_mmhg");
    let peak = metric(&app, "lv_p_max_mmhg");
    app.apply(None, Command::SetScenario("aortic-stenosis".into()));
    assert_eq!(app.core.borrow().scenario, "aortic-stenosis");
    settle(&mut app);
    let peak2 = metric(&app, "lv_p_max_mmhg");
    assert!(peak2 > peak + 5.0, "LV peak {peak} → {peak2} (SBP was {sbp})");
    // Reset restores the scenario's values.
    app.apply(None, Command::SetParam { path: "heart_rate".into(), value: 120.0 });
    app.apply(None, Command::Reset);
    assert_eq!(app.core.borrow().param("heart_rate"), app.core.borrow().default_of("heart_rate"));
}

#[test]
fn pin_baseline_shows_deltas() {
    let mut app = app("three");
    settle(&mut app);
    app.apply(None, Command::PinBaseline);
    assert!(app.baseline.is_some());
    let rows = readouts(&app.core.borrow(), app.baseline.as_ref(), PressureUnit::Mmhg);
    let sv = rows.iter().find(|r| r.key == "sv_ml").unwrap();
    assert!(sv.delta.unwrap().abs() < 1e-6);
    app.apply(None, Command::SetParam { path: "sys.resistance".into(), value: 3.0 });
    run(&mut app, 4.0);
    let rows = readouts(&app.core.borrow(), app.baseline.as_ref(), PressureUnit::Mmhg);
    let map = rows.iter().find(|r| r.key == "map_mmhg").unwrap();
    assert!(map.delta.unwrap() > 5.0, "{map:?}");
    assert!(map.delta_text().contains('%'), "{}", map.delta_text());
    // kPa toggle converts values and deltas.
    app.apply(None, Command::SetPressureUnit(PressureUnit::Kpa));
    let rows = readouts(&app.core.borrow(), app.baseline.as_ref(), PressureUnit::Kpa);
    let map_kpa = rows.iter().find(|r| r.key == "map_mmhg").unwrap();
    assert_eq!(map_kpa.unit, "kPa");
    assert!((map_kpa.value.unwrap() - haemolab::sim::units::mmhg_to_kpa(map.value.unwrap())).abs() < 1e-9);
}

#[test]
fn links_round_trip_and_bad_links_are_rejected() {
    let mut app = app("three");
    app.apply(None, Command::SetParam { path: "lv.ees".into(), value: 1.234_567_890_123 });
    app.apply(None, Command::CopyLink);
    let link = app.last_link.clone().unwrap();
    let netlist = app.core.borrow().sim.network().netlist().clone();
    // A built-in scenario travels as its name and the changed parameters.
    assert_eq!(link, compact_fragment("three", presets::HEALTHY, &[("lv.ees".into(), 1.234_567_890_123)]));

    let mut other = self::app("six");
    other.load_link(&link);
    assert_eq!(other.core.borrow().model, "three");
    assert_eq!(other.core.borrow().scenario, presets::HEALTHY);
    assert_eq!(other.core.borrow().sim.network().netlist(), &netlist, "restored exactly");
    assert_eq!(other.core.borrow().param("lv.ees"), Some(1.234_567_890_123));

    for bad in [
        "#scenario=!!!notbase64".to_string(),
        format!("#scenario={}", base64_encode(b"{\"name\": 3}")),
        format!("#scenario={}", base64_encode(b"not json at all")),
        "https://example.org/page".to_string(),
    ] {
        let before = other.core.borrow().sim.network().netlist().clone();
        let time = other.core.borrow().sim.state().time;
        other.load_link(&bad);
        let core = other.core.borrow();
        let status = core.status.clone().unwrap();
        assert!(status.error, "{bad}: {status:?}");
        assert!(!status.text.is_empty());
        assert_eq!(core.sim.network().netlist(), &before, "{bad} changed nothing");
        assert_eq!(core.sim.state().time, time);
    }
    // A malformed file likewise.
    other.apply(None, Command::LoadScenarioText("{ broken".into()));
    assert!(other.core.borrow().status.as_ref().unwrap().text.contains("could not load"));
}

#[test]
fn settings_restore_model_scenario_and_overrides() {
    let mut app = app("three");
    app.apply(None, Command::SetScenario("aortic-stenosis".into()));
    app.apply(None, Command::SetParam { path: "heart_rate".into(), value: 95.0 });
    app.apply(None, Command::SetParam { path: "av.backflow_factor".into(), value: 30.0 });
    let json = serde_json::to_string(&app.settings_snapshot()).unwrap();
    let restored = HaemoApp::new(Settings::from_json(&json)).unwrap();
    let core = restored.core.borrow();
    assert_eq!(core.scenario, "aortic-stenosis");
    assert_eq!(core.param("heart_rate"), Some(95.0));
    assert_eq!(core.param("av.backflow_factor"), Some(30.0));
    drop(core);
    // Competent again (+∞ survives JSON through the `infinite` flag).
    let mut app = restored;
    app.apply(None, Command::SetParam { path: "av.backflow_factor".into(), value: f64::INFINITY });
    let json = serde_json::to_string(&app.settings_snapshot()).unwrap();
    let restored = HaemoApp::new(Settings::from_json(&json)).unwrap();
    assert_eq!(restored.core.borrow().param("av.backflow_factor"), Some(f64::INFINITY));
}

fn no_nan_on_screen(app: &HaemoApp) {
    let core = app.core.borrow();
    for r in readouts(&core, None, PressureUnit::Mmhg) {
        assert!(r.value.is_none_or(f64::is_finite), "{r:?}");
        assert!(!r.value_text().contains("NaN") && !r.value_text().contains("inf"), "{r:?}");
    }
    for c in &core.traces.channels {
        assert!(c.ring.as_slice().iter().all(|p| p.x.is_finite() && p.y.is_finite()), "{}", c.label);
    }
}

#[test]
fn extreme_slider_values_never_give_nan_or_panic() {
    for model in ["three", "six"] {
        for extreme in ["min", "max"] {
            let mut app = app(model);
            let rows = param_rows(&app.core.borrow());
            for r in &rows {
                let value = if extreme == "min" { r.min } else { r.max };
                app.apply(None, Command::SetParam { path: r.desc.path.clone(), value });
            }
            run(&mut app, 4.0);
            no_nan_on_screen(&app);
            // Draw a frame with whatever state resulted: no panic.
            let mut harness =
                common::builder().with_size([1400.0, 900.0]).build_ui_state(|ui, app: &mut HaemoApp| app.draw(ui), app);
            harness.run_steps(2);
            let app = harness.into_state();
            let core = app.core.borrow();
            println!("{model} all {extreme}: {:?}", core.status.as_ref().map(|s| &s.text));
            if let Some(s) = &core.status {
                assert!(!s.text.contains("NaN") || s.text.contains("restored"), "{model} {extreme}: {}", s.text);
            }
        }
    }
}

#[test]
fn instability_is_reported_and_the_state_restored() {
    let mut app = app("three");
    run(&mut app, 2.0);
    // Out of its range, a tiny aortic compliance is refused with the range.
    app.apply(None, Command::SetParam { path: "ao.compliance".into(), value: 1e-6 });
    let refused = app.core.borrow().status.clone().expect("a message");
    assert!(refused.error && refused.text.contains("[0.01, 10000] ml/mmHg"), "{refused:?}");
    // In range, the stiffest aorta behind the smallest systemic resistance makes the
    // explicit scheme unstable at dt = 1e-4.
    app.apply(None, Command::SetParam { path: "sys.resistance".into(), value: 1e-4 });
    app.apply(None, Command::SetParam { path: "ao.compliance".into(), value: 0.01 });
    run(&mut app, 4.0);
    let core = app.core.borrow();
    let status = core.status.clone().expect("an instability message");
    assert!(status.error && status.text.contains("unstable"), "{status:?}");
    assert!(core.sim.state().pressures.iter().all(|p| p.is_finite()));
    drop(core);
    no_nan_on_screen(&app);
    assert!(!app.settings.playing, "paused after an instability");
}

#[test]
fn keyboard_shortcuts_queue_commands() {
    let app = app("three");
    let mut harness = common::builder().with_size([1400.0, 900.0]).build_ui_state(
        |ui, app: &mut HaemoApp| {
            app.handle_shortcuts(ui.ctx());
            app.draw(ui);
            let ctx = ui.ctx().clone();
            app.apply_queued(Some(&ctx));
        },
        app,
    );
    harness.run_steps(1);
    assert!(harness.state().settings.playing);
    harness.key_press(egui::Key::Space);
    harness.run_steps(1);
    assert!(!harness.state().settings.playing);
    harness.key_press(egui::Key::U);
    harness.run_steps(1);
    assert_eq!(harness.state().settings.pressure_unit, PressureUnit::Kpa);
}

#[test]
fn every_scenario_and_panel_draws_with_the_default_fonts() {
    for model in presets::model_names() {
        let mut app = app(model);
        app.settings.show_help = true;
        let mut harness = frame_harness(app, [1600.0, 1200.0]);
        harness.run_steps(1);
        for s in presets::scenarios_for(model) {
            harness.state_mut().apply(None, Command::SetScenario(s.name.clone()));
            harness.state_mut().tick(0.05);
            harness.run_steps(1);
            assert_eq!(harness.state().core.borrow().scenario, s.name);
        }
    }
}

#[test]
fn real_time_frames_stay_within_budget() {
    // `six` at 1× for one second of 60 Hz frames: each frame steps ~167 times.
    let mut app = app("six");
    app.settings.playing = true;
    app.settings.speed = 1.0;
    let mut worst: f64 = 0.0;
    let mut total = 0.0;
    // The app opens on the steady state, so the clock does not start at 0.
    let t0 = app.core.borrow().sim.state().time;
    for _ in 0..60 {
        app.tick(1.0 / 60.0);
        let f = app.core.borrow().frame;
        worst = worst.max(f.sim_ms);
        total += f.sim_ms;
    }
    println!("six, 1x: sim {:.3} ms/frame mean, {worst:.3} ms worst", total / 60.0);
    let t = app.core.borrow().sim.state().time - t0;
    assert!((t - 1.0).abs() < 0.01, "one simulated second per wall second, got {t}");
    // The mean, not the worst frame: a loaded test machine preempts single frames.
    assert!(total / 60.0 < haemolab::app::FRAME_BUDGET_MS, "mean sim time per frame");
}

#[test]
fn parameters_are_grouped_heart_valves_vessels_blood() {
    let app = app("six");
    let rows = param_rows(&app.core.borrow());
    let group = |path: &str| rows.iter().find(|r| r.desc.path == path).map(|r| r.group);
    assert_eq!(group("heart_rate"), Some(ParamGroup::Heart));
    assert_eq!(group("lv.ees"), Some(ParamGroup::Heart));
    assert_eq!(group("rv.ees"), Some(ParamGroup::Heart));
    assert_eq!(group("av.resistance"), Some(ParamGroup::Valves));
    assert_eq!(group("av.backflow_factor"), Some(ParamGroup::Valves));
    assert_eq!(group("sys.resistance"), Some(ParamGroup::Vessels));
    assert_eq!(group("ao.compliance"), Some(ParamGroup::Vessels));
    assert_eq!(group("stressed_volume"), Some(ParamGroup::Blood));
    let av = rows.iter().find(|r| r.desc.path == "av.backflow_factor").unwrap();
    assert!(av.backflow && av.desc.value.is_infinite(), "competent by default");
    let ees = rows.iter().find(|r| r.desc.path == "lv.ees").unwrap();
    // A clinical model's contractility slider spans ÷5 … ×3 (sim::limits::physiological_span).
    assert!(ees.log && (ees.max / ees.min - 15.0).abs() < 1e-9, "log, value/5..value*3");
}

#[test]
fn regurgitant_fraction_rows_appear_only_while_a_valve_leaks() {
    let mut app = app("six");
    settle(&mut app);
    let labels = |app: &HaemoApp| -> Vec<(&'static str, Option<f64>)> {
        readouts(&app.core.borrow(), app.baseline.as_ref(), PressureUnit::Mmhg)
            .into_iter()
            .map(|r| (r.label, r.value))
            .collect()
    };
    assert!(labels(&app).iter().all(|(l, _)| !l.ends_with("RF")), "healthy: no RF rows");
    app.apply(None, Command::SetScenario("aortic-regurgitation-severe".into()));
    settle(&mut app);
    let rows = labels(&app);
    let ar = rows.iter().find(|(l, _)| *l == "Aortic RF").and_then(|r| r.1).unwrap();
    // Severe AR: RF ≥ 50 % (ACC/AHA), shown in percent.
    assert!((50.0..100.0).contains(&ar), "aortic RF {ar} %");
    assert!(rows.iter().all(|(l, _)| *l != "Mitral RF"), "the mitral valve does not leak");
    assert!((ar / 100.0 - metric(&app, "ar_rf")).abs() < 1e-12);
}

#[test]
fn the_app_opens_on_the_periodic_steady_state() {
    for model in ["three", "six", "smith"] {
        let app = app(model);
        let core = app.core.borrow();
        assert!(core.is_steady(), "{model}: steady on opening");
        let sv = core.metrics().get("sv_ml").copied().flatten();
        assert!(sv.is_some_and(|v| v > 10.0), "{model}: read-outs from the first frame ({sv:?})");
        assert!(core.last_beat_range().is_some(), "{model}: a whole beat of traces to draw");
    }
}

#[test]
fn scenarios_models_and_links_open_on_the_steady_state_too() {
    let steady = |app: &HaemoApp, what: &str| {
        let core = app.core.borrow();
        assert!(core.is_steady(), "{what}: steady once loaded");
        assert!(core.metrics().get("sv_ml").copied().flatten().is_some(), "{what}: read-outs at once");
    };
    let time = |app: &HaemoApp| app.core.borrow().sim.state().time;
    let mut app = app("three");
    app.apply(None, Command::SetScenario("aortic-stenosis".into()));
    steady(&app, "scenario");
    let t = time(&app);
    app.apply(None, Command::SetModel("smith".into()));
    steady(&app, "model");
    assert!(time(&app) > t + 1.0, "loading settles: beats run");
    // A slider move does not settle: its transient is what a class watches.
    let t = time(&app);
    app.apply(None, Command::SetParam { path: "heart_rate".into(), value: 50.0 });
    assert_eq!(time(&app), t, "a parameter change runs no beats");
    let link = fragment_for(app.core.borrow().sim.network().netlist());
    app.apply(None, Command::LoadLink(link));
    steady(&app, "link");
    assert_eq!(app.core.borrow().scenario, CUSTOM);
    assert_eq!(app.core.borrow().param("heart_rate"), Some(50.0));
}
