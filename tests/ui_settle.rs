//! Settling frame by frame: the app built as the desktop and web app are
//! opens a changed model (here: a saved heart rate; a built-in model as
//! shipped opens on its stored steady state at once, tests/ui_first_frame.rs)
//! with a settle job that the frames advance, says so on the status line,
//! takes commands meanwhile and ends on the steady state of the blocking settle.
#![cfg(all(feature = "gui", not(target_arch = "wasm32")))]
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use haemolab::app::HaemoApp;
use haemolab::app::commands::Command;
use haemolab::app::state::settings::{ParamOverride, Settings};

mod common;

/// Settings that open `model` off its shipped steady state (the heart rate
/// 3 % up, a saved change): it then settles as any changed model does.
fn changed(model: &str) -> Settings {
    let rate = haemolab::app::Core::new(model, "healthy", false).unwrap().param("heart_rate").unwrap();
    let overrides = vec![ParamOverride { path: "heart_rate".into(), value: 1.03 * rate, infinite: false }];
    Settings { model: model.into(), overrides, ..Settings::default() }
}

/// The app as the desktop and web app build it, on `model` changed ([`changed`]).
fn settling_app(model: &str) -> HaemoApp {
    HaemoApp::new_settling_in_frames(changed(model)).unwrap()
}

/// The same opened with the blocking settle.
fn blocking_app(model: &str) -> HaemoApp {
    HaemoApp::new(changed(model)).unwrap()
}

fn status(app: &HaemoApp) -> String {
    app.core.borrow().status.as_ref().map(|s| s.text.clone()).unwrap_or_default()
}

/// Frames (ticks) until the job ends; panics after `limit`.
fn settle_frames(app: &mut HaemoApp, limit: u32) -> u32 {
    let mut frames = 0;
    while app.core.borrow().is_settling() {
        assert!(frames < limit, "still settling after {limit} frames");
        app.tick(1.0 / 60.0);
        frames += 1;
        if app.core.borrow().is_settling() {
            assert!(status(app).starts_with("settling… ("), "status: {}", status(app));
        }
    }
    frames
}

#[test]
fn ursino_settles_over_frames_to_the_blocking_steady_state() {
    let mut app = settling_app("ursino");
    assert!(app.core.borrow().is_settling());
    assert!(status(&app).starts_with("settling"), "status: {}", status(&app));
    let frames = settle_frames(&mut app, 100_000);
    assert!(frames > 3, "ursino should take several frames: {frames}");
    assert!(!status(&app).starts_with("settling"), "status: {}", status(&app));
    let blocking = blocking_app("ursino");
    let (a, b) = (app.core.borrow(), blocking.core.borrow());
    assert_eq!(format!("{:?}", a.sim.state()), format!("{:?}", b.sim.state()));
    assert_eq!(format!("{:?}", a.sim.last_beat()), format!("{:?}", b.sim.last_beat()));
    assert!(!a.beats.is_empty(), "the settled beats are recorded");
}

#[test]
fn a_parameter_change_while_settling_cancels_it_and_takes_effect() {
    let mut app = settling_app("ursino");
    app.tick(1.0 / 60.0);
    app.tick(1.0 / 60.0);
    assert!(app.core.borrow().is_settling());
    let path = app.core.borrow().sim.network().params()[0].path.clone();
    let value = app.core.borrow().param(&path).unwrap() * 1.1;
    app.apply(None, Command::SetParam { path: path.clone(), value });
    assert!(!app.core.borrow().is_settling(), "a parameter change ends the settle job");
    assert_eq!(app.core.borrow().param(&path).unwrap(), value);
    assert!(!status(&app).starts_with("settling"));
    // It runs on from there; a reset opens the model's shipped steady state at once.
    app.tick(1.0 / 60.0);
    app.apply(None, Command::Reset);
    assert!(!app.core.borrow().is_settling());
    // The Steady-state command settles in frames (Esc stops it) and says how it ended.
    app.apply(None, Command::SetParam { path: path.clone(), value });
    app.apply(None, Command::Settle);
    assert!(app.core.borrow().is_settling());
    app.apply(None, Command::CancelSettle);
    assert!(!app.core.borrow().is_settling());
    app.apply(None, Command::SetModel("six".into()));
    assert!(!app.core.borrow().is_settling(), "a model opens on its shipped steady state");
    app.apply(None, Command::SetParam { path: "heart_rate".into(), value: 80.0 });
    app.apply(None, Command::Settle);
    settle_frames(&mut app, 1000);
    assert_eq!(status(&app), "steady state reached");
}

#[test]
fn finishing_a_settle_at_once_gives_the_blocking_steady_state() {
    // What the web scripting hook does before any call.
    let app = settling_app("ursino");
    app.core.borrow_mut().finish_settling();
    assert!(!app.core.borrow().is_settling());
    let blocking = blocking_app("ursino");
    let (a, b) = (app.core.borrow(), blocking.core.borrow());
    assert_eq!(format!("{:?}", a.sim.state()), format!("{:?}", b.sim.state()));
    assert!(a.frame.open_ms > 0.0, "the settle time is reported");
}

/// The state and last beat as text (bit-for-bit comparisons).
fn snapshot(app: &HaemoApp) -> (String, String) {
    let core = app.core.borrow();
    (format!("{:?}", core.sim.state()), format!("{:?}", core.sim.last_beat()))
}

/// ursino settling, two frames in (the job is well under way).
fn ursino_mid_settle() -> HaemoApp {
    let mut app = settling_app("ursino");
    app.tick(1.0 / 60.0);
    app.tick(1.0 / 60.0);
    assert!(app.core.borrow().is_settling());
    app
}

#[test]
fn a_model_switch_while_settling_supersedes_the_job() {
    let mut app = ursino_mid_settle();
    app.apply(None, Command::SetModel("six".into()));
    {
        let core = app.core.borrow();
        assert_eq!(core.model, "six");
        assert!(!core.is_settling(), "the new model opens on its shipped steady state");
    }
    // Nothing of ursino's job is applied: the steady state six opens on, bit for bit.
    assert_eq!(snapshot(&app), snapshot(&common::app("six")));
    // Many frames later ursino's result never arrives.
    for _ in 0..5 {
        app.tick(1.0 / 60.0);
    }
    assert_eq!(app.core.borrow().model, "six");
    assert!(!status(&app).starts_with("settling"), "status: {}", status(&app));
}

#[test]
fn a_scenario_switch_or_reset_while_settling_starts_over() {
    // A scenario of six chosen while six's Steady-state job is queued.
    let mut app = settling_app("six");
    settle_frames(&mut app, 100);
    app.apply(None, Command::Settle);
    assert!(app.core.borrow().is_settling());
    app.apply(None, Command::SetScenario("aortic-stenosis".into()));
    assert!(!app.core.borrow().is_settling(), "the scenario opens on its shipped steady state");
    let mut blocking = common::app("six");
    blocking.apply(None, Command::SetScenario("aortic-stenosis".into()));
    assert_eq!(app.core.borrow().scenario, "aortic-stenosis");
    assert_eq!(snapshot(&app), snapshot(&blocking));
    // Reset mid-settle on ursino: the job ends, the scenario's shipped steady
    // state is shown at once, as the blocking open shows it.
    let mut app = ursino_mid_settle();
    app.apply(None, Command::Reset);
    assert!(!app.core.borrow().is_settling());
    assert_eq!(snapshot(&app), snapshot(&common::app("ursino")));
    assert_eq!(status(&app), "reset to the scenario's values");
}

#[test]
fn a_manoeuvre_while_settling_cancels_the_job() {
    for command in [Command::StartOcclusion, Command::AfterloadStep(1.2), Command::Inotrope(1.2), Command::UndoStep] {
        // The Steady-state command and the manoeuvre in the same frame.
        let mut app = settling_app("six");
        settle_frames(&mut app, 100);
        app.tick(0.3); // off the steady state's beat start
        app.apply(None, Command::SetParam { path: "lv.ees".into(), value: 1.5 });
        app.tick(0.5);
        app.apply(None, Command::Settle);
        assert!(app.core.borrow().is_settling());
        let before = snapshot(&app);
        let label = format!("{command:?}");
        app.apply(None, command);
        assert!(!app.core.borrow().is_settling(), "{label} ends the settle job");
        assert!(!status(&app).starts_with("settling"), "{label}: status {}", status(&app));
        if label == "StartOcclusion" {
            assert!(app.core.borrow().manoeuvre.occlusion.is_some(), "the occlusion runs");
        }
        if label == "UndoStep" {
            assert_eq!(status(&app), "no step to go back from");
        }
        // The state is where it was (no jump to the steady state), and it
        // runs on from there in real time: the settle's result never arrives.
        assert_eq!(snapshot(&app).0, before.0, "{label}: the state did not move");
        let time = app.core.borrow().sim.state().time;
        app.tick(1.0 / 60.0);
        let core = app.core.borrow();
        assert!((core.sim.state().time - time - 1.0 / 60.0).abs() < 2e-4, "{label}: one frame of real time");
        assert!(!core.is_settling(), "{label}");
    }
}

#[test]
fn compare_while_settling_leaves_the_job_and_its_messages_alone() {
    let mut app = ursino_mid_settle();
    // Paused: the frames after the settle (Compare may still compute) take no live steps.
    app.settings.playing = false;
    app.apply(None, Command::OpenCompare);
    assert!(app.core.borrow().is_settling(), "Compare settles its own copies");
    let mut frames = 0;
    let mut checked = false;
    while app.core.borrow().is_settling() || app.compare_busy() {
        app.tick(1.0 / 60.0);
        frames += 1;
        assert!(frames < 100_000, "compare and settle never ended");
        if !checked && !app.core.borrow().is_settling() {
            // The settle just ended: it did not put back its old status over Compare's.
            checked = true;
            let expected = if app.compare_busy() { "comparing" } else { "comparison ready" };
            assert!(status(&app).starts_with(expected), "status: {}", status(&app));
        }
    }
    // The settle ended on the blocking steady state; what Compare said last is
    // still shown (the job put back no stale status line).
    assert_eq!(snapshot(&app), snapshot(&blocking_app("ursino")));
    assert_eq!(status(&app), "comparison ready");
    let compare = app.compare.as_ref().unwrap();
    assert!(!compare.rows(haemolab::app::state::settings::PressureUnit::Mmhg).is_empty());
}

#[test]
fn the_tab_benchmark_and_settle_timing_run_what_the_cli_runs() {
    use haemolab::app::state::core::{DT, benchmark_beats, timed_settle};
    use haemolab::sim::beat::STEADY_STATE_TOLERANCE;
    use haemolab::sim::{Scheme, SettleMethod, Simulation, presets};
    for model in ["three", "six", "smith"] {
        let netlist = presets::model(model).unwrap();
        // benchmark(): the batch kernel with the last beat analysed ends on the
        // state and read-outs of as many analysed beats, bit for bit.
        let (batched, ms) = benchmark_beats(netlist.clone(), 7).unwrap();
        assert!(ms.is_finite() && ms >= 0.0);
        let mut analysed = Simulation::new(netlist.clone(), Scheme::GaussSeidel, DT).unwrap();
        analysed.run_beats(7).unwrap();
        assert_eq!(batched.steps(), analysed.steps(), "{model}");
        assert_eq!(format!("{:?}", batched.state()), format!("{:?}", analysed.state()), "{model}");
        let metrics = |s: &Simulation| s.last_beat().map(|b| b.metrics(s.network()));
        assert!(metrics(&batched).is_some(), "{model}: a beat was analysed");
        assert_eq!(metrics(&batched), metrics(&analysed), "{model}");
        // settleTime(): the app's settle from the scenario's start, for either method.
        for method in [SettleMethod::Shooting, SettleMethod::Beats] {
            let (sim, report, _) = timed_settle(netlist.clone(), method).unwrap();
            let mut direct = Simulation::new(netlist.clone(), Scheme::GaussSeidel, DT).unwrap();
            let expected = direct.reach_steady_state(method, 500, STEADY_STATE_TOLERANCE).unwrap();
            assert_eq!(report, expected, "{model} {method:?}");
            assert!(report.converged, "{model} {method:?}");
            assert_eq!(format!("{:?}", sim.state()), format!("{:?}", direct.state()), "{model} {method:?}");
        }
    }
}

#[test]
fn smiths_shot_runs_over_frames_to_the_blocking_steady_state() {
    // Issue 13 point 3: the shooting solve itself pauses between its beats
    // (a Smith shot took 22–48 ms in one frame in the tab).
    for model in ["smith", "smith-2004"] {
        let mut app = settling_app(model);
        app.tick(1.0 / 60.0);
        {
            let core = app.core.borrow();
            assert!(core.is_settling(), "{model}: the shot ended in the first frame");
            assert!(status(&app).contains("finding the orbit"), "{model}: status {}", status(&app));
            // The frame's steps count the shot's (the next frame's budget comes from them).
            assert!(core.frame.steps >= 7000, "{model}: {} steps in the first frame", core.frame.steps);
        }
        // More than one frame is the point; how many more depends on the
        // model's shot (smith-2004's takes 2, smith's 3 or more).
        let frames = 1 + settle_frames(&mut app, 10_000);
        assert!(frames >= 2, "{model}: settled in {frames} frames");
        assert_eq!(snapshot(&app), snapshot(&blocking_app(model)), "{model}: not the blocking steady state");
        assert_eq!(app.core.borrow().last_settle.as_ref().map(|r| r.converged), Some(true), "{model}");
    }
}
