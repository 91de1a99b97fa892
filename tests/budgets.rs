//! Every run the app makes is bounded (issue 12, point 2), checked by its
//! step, beat or simulated-time budget (deterministic), not by timing: a
//! frame after an hour hidden, the hook's `run` and `benchmark`, "step one
//! beat", a vena cava occlusion, the steady-state search and a comparison side.
#![cfg(all(feature = "gui", not(target_arch = "wasm32")))]
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use haemolab::app::commands::Command;
use haemolab::app::state::budgets::{MAX_BENCHMARK_BEATS, MAX_SCRIPT_RUN_S, check_benchmark_beats};
use haemolab::app::state::core::{DT, SETTLE_MAX_BEATS, settle_message};
use haemolab::app::{Core, MAX_FRAME_WALL_S};
use haemolab::sim::presets;

mod common;
use common::app;

fn time(app: &haemolab::app::HaemoApp) -> f64 {
    app.core.borrow().sim.state().time
}

#[test]
fn a_frame_after_an_hour_hidden_simulates_at_most_its_cap() {
    let mut app = app("three");
    app.settings.playing = true;
    for speed in [1.0_f32, 10.0] {
        app.settings.speed = speed;
        let t0 = time(&app);
        // The first frame after the tab was hidden for an hour (or a clock gone wrong).
        app.tick(3600.0);
        let advanced = time(&app) - t0;
        let cap = MAX_FRAME_WALL_S * f64::from(speed);
        assert!(advanced <= cap + DT, "×{speed}: one frame after an hour simulated {advanced} s (cap {cap} s)");
        assert!(advanced >= cap - 2.0 * DT, "×{speed}: the frame did not resume ({advanced} s)");
        assert!(app.settings.playing);
        // The next frames go on at their own pace: no debt was kept.
        let t1 = time(&app);
        app.tick(1.0 / 60.0);
        let next = time(&app) - t1;
        assert!(next <= f64::from(speed) / 60.0 + 2.0 * DT, "×{speed}: the frame after caught up ({next} s)");
    }
    // A clock that jumps back, or is not a number, moves nothing.
    for bad in [-3600.0, f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let t0 = time(&app);
        app.tick(bad);
        assert!(time(&app) - t0 <= DT, "tick({bad}) moved the clock by {}", time(&app) - t0);
    }
    let m = app.core.borrow().metrics();
    assert!(m.get("sv_ml").copied().flatten().is_some_and(|v| v.is_finite() && v > 0.0));
}

#[test]
fn script_runs_are_capped_in_simulated_time_and_wall_time() {
    let mut core = Core::new("three", presets::HEALTHY, false).unwrap();
    for bad in [MAX_SCRIPT_RUN_S * 1.01, 1e9, 1e308, -1.0, f64::NAN, f64::INFINITY] {
        let t0 = core.sim.state().time;
        let err = core.run_script(bad).unwrap_err();
        assert!(err.contains("[0, 600]"), "run({bad}): {err}");
        assert_eq!(core.sim.state().time, t0, "run({bad}) took steps before refusing");
    }
    let t0 = core.sim.state().time;
    assert!(core.run_script(1.0).unwrap());
    assert!((core.sim.state().time - t0 - 1.0).abs() < 2.0 * DT);
    // A wall-time budget of 0 ms stops the run after its first chunk of steps, with
    // how far it got; what ran is kept, the app goes on from there.
    let t0 = core.sim.state().time;
    let err = core.run_script_within(60.0, 0.0).unwrap_err();
    let ran = core.sim.state().time - t0;
    assert!(err.contains("wall-time budget") && err.contains("of 60 s simulated"), "{err}");
    assert!(ran > 0.0 && ran < 1.0, "ran {ran} s within a 0 ms budget");
    assert!(core.run_script(0.5).unwrap());
}

#[test]
fn benchmarks_are_capped() {
    assert_eq!(check_benchmark_beats(1), Ok(1));
    assert_eq!(check_benchmark_beats(MAX_BENCHMARK_BEATS), Ok(u64::from(MAX_BENCHMARK_BEATS)));
    for bad in [0, MAX_BENCHMARK_BEATS + 1, u32::MAX] {
        let err = check_benchmark_beats(bad).unwrap_err();
        assert!(err.contains("[1, 10000]") && err.contains(&bad.to_string()), "{err}");
    }
}

#[test]
fn step_one_beat_runs_one_beat() {
    let mut app = app("smith");
    let beats = app.core.borrow().sim.state().clock.beats;
    let t0 = time(&app);
    app.apply(None, Command::StepBeat);
    let core = app.core.borrow();
    assert_eq!(core.sim.state().clock.beats, beats + 1);
    // At most one beat's length (≤ 6 s with heart rates ≥ 10 bpm), never the 20 s cap.
    assert!(core.sim.state().time - t0 <= 60.0 / core.sim.network().heart_rate_bpm() + DT);
}

#[test]
fn a_vena_cava_occlusion_runs_its_planned_beats_and_no_more() {
    let mut core = Core::new("smith", presets::HEALTHY, false).unwrap();
    let beats = core.sim.state().clock.beats;
    let json = core.run_manoeuvre_json("occlusion").unwrap();
    let fit: serde_json::Value = serde_json::from_str(&json).unwrap();
    let planned = fit["beats"].as_u64().unwrap();
    let ran = core.sim.state().clock.beats - beats;
    // One beat to reach the ramp's start, then the ramp's beats: bounded by planned + 2.
    assert!(planned >= 2 && ran <= planned + 2, "{ran} beats for a {planned}-beat occlusion");
    assert!(core.manoeuvre.occlusion.is_none());
}

#[test]
fn the_steady_state_search_stops_at_its_beat_cap_with_a_message() {
    // The app's cap and what it says when it is reached.
    assert!(settle_message(false).contains(&format!("{SETTLE_MAX_BEATS} beats")));
    assert_eq!(haemolab::app::state::compare::MAX_COMPARE_BEATS, SETTLE_MAX_BEATS);
    // The settle job the app runs frame by frame ends within its beat budget, converged
    // or not: a budget of 3 beats on six, beat by beat (which needs about 37 from a
    // change), ends after 3 beats. (A reflex model settles under its own cap.)
    let mut core = Core::new("six", presets::HEALTHY, false).unwrap();
    // Off its steady state (the app opens settled).
    core.sim.set_param("sys.resistance", 1.8).unwrap();
    let mut job = core.sim.start_settle(haemolab::sim::SettleMethod::Beats, 3, 1e-12);
    let start = core.sim.state().clock.beats;
    let mut calls = 0;
    let report = loop {
        calls += 1;
        assert!(calls < 10_000, "the settle job did not end");
        if let Some(r) = core.sim.continue_settle(&mut job, 5_000).unwrap() {
            break r;
        }
    };
    assert!(!report.converged);
    assert!(
        core.sim.state().clock.beats - start <= 3,
        "{} beats for a budget of 3",
        core.sim.state().clock.beats - start
    );
}

#[test]
fn oversized_links_are_refused_with_their_size_in_one_short_line() {
    use haemolab::app::state::share::{MAX_LINK_BYTES, parse_link};
    let big = "A".repeat(4 << 20);
    for link in [
        format!("#m={big}"),
        format!("#m=three&s={big}"),
        format!("#scenario={big}"),
        format!("https://example.org/haemolab/#m=three&p=lv.ees:{big}"),
    ] {
        let err = parse_link(&link).err().unwrap_or_else(|| panic!("a {} kB link accepted", link.len() / 1024));
        assert!(err.contains("kB") && err.contains(&format!("{} kB", MAX_LINK_BYTES / 1024)), "{err}");
        assert!(err.len() < 200 && !err.contains('\n'), "{} characters: {}", err.len(), &err[..200.min(err.len())]);
    }
    // Under the cap, a name too long to be one is quoted short.
    for link in [
        format!("#m={}", "B".repeat(500_000)),
        format!("#m=three&s={}", "C".repeat(500_000)),
        format!("#m=three&p={}", "D".repeat(500_000)),
        format!("#m=three&p=lv.ees:{}", "E".repeat(500_000)),
    ] {
        let err = parse_link(&link).err().unwrap_or_else(|| panic!("accepted: {}…", &link[..40]));
        assert!(err.chars().count() < 300, "{} characters", err.len());
    }
}
