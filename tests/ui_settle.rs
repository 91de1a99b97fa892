//! Settling frame by frame (issue 13 point 3): the app built as the desktop
//! and web app are opens ursino with a settle job that the frames advance,
//! says so on the status line, takes commands meanwhile and ends on the
//! steady state of the blocking settle.
#![cfg(all(feature = "gui", not(target_arch = "wasm32")))]
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use haemolab::app::HaemoApp;
use haemolab::app::commands::Command;
use haemolab::app::settings::Settings;

mod common;

fn settling_app(model: &str) -> HaemoApp {
    let settings = Settings { model: model.into(), ..Settings::default() };
    HaemoApp::new_settling_in_frames(settings).unwrap()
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
    let blocking = common::app("ursino");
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
    // It runs on from there, and a reset settles again in frames.
    app.tick(1.0 / 60.0);
    app.apply(None, Command::Reset);
    assert!(app.core.borrow().is_settling());
    app.apply(None, Command::CancelSettle);
    assert!(!app.core.borrow().is_settling());
    // The Steady-state command settles in frames and says how it ended.
    app.apply(None, Command::SetModel("six".into()));
    settle_frames(&mut app, 1000);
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
    let blocking = common::app("ursino");
    let (a, b) = (app.core.borrow(), blocking.core.borrow());
    assert_eq!(format!("{:?}", a.sim.state()), format!("{:?}", b.sim.state()));
    assert!(a.frame.open_ms > 0.0, "the settle time is reported");
}
