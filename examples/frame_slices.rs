//! What the heavy work costs each frame on the drawing thread: the app as
//! the web app builds it, driven frame by frame (`tick` at 30 fps), timing
//! each frame's share of the Steady-state command after a change on ursino,
//! of a Compare on ursino (two reflex settles) and of a fit on six, and
//! opening every model on its shipped steady state. Natively, as a proxy for
//! the tab (the web app runs the same code as WebAssembly).
//!
//! ```text
//! cargo run --release --example frame_slices
//! ```
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::time::Instant;

use haemolab::app::HaemoApp;
use haemolab::app::commands::Command;
use haemolab::app::state::settings::Settings;
use haemolab::sim::fit::Target;
use haemolab::sim::steady_states;

/// Frame times \[ms\] while `busy` holds, one `tick` of a 30 fps frame each.
fn frames(app: &mut HaemoApp, busy: impl Fn(&HaemoApp) -> bool) -> Vec<f64> {
    let mut out = Vec::new();
    while busy(app) && out.len() < 100_000 {
        let start = Instant::now();
        app.tick(1.0 / 30.0);
        out.push(start.elapsed().as_secs_f64() * 1e3);
    }
    out
}

fn report(what: &str, ms: &[f64]) {
    let total: f64 = ms.iter().sum();
    let max = ms.iter().copied().fold(0.0, f64::max);
    let mean = total / ms.len().max(1) as f64;
    println!(
        "{what:<44} {:>5} frames  {total:>8.1} ms in all  mean {mean:>6.2} ms  max {max:>6.2} ms  → {:>6.0} ms at 30 fps",
        ms.len(),
        ms.len() as f64 * 1000.0 / 30.0
    );
}

fn web_app(model: &str) -> HaemoApp {
    let settings = Settings { model: model.into(), ..Settings::default() };
    HaemoApp::new_settling_in_frames(settings).unwrap()
}

fn main() {
    // Opening: every model × scenario on its shipped state (blocking: before the first frame).
    let mut worst = (0.0, String::new());
    let mut all = 0.0;
    let pairs = steady_states::preset_pairs();
    for (model, scenario) in &pairs {
        let start = Instant::now();
        let settings = Settings { model: (*model).into(), scenario: scenario.clone(), ..Settings::default() };
        let app = HaemoApp::new_settling_in_frames(settings).unwrap();
        let ms = start.elapsed().as_secs_f64() * 1e3;
        assert!(!app.core.borrow().is_settling());
        all += ms;
        if ms > worst.0 {
            worst = (ms, format!("{model} / {scenario}"));
        }
    }
    println!(
        "open on the shipped steady state: {} models × scenarios, mean {:.2} ms, worst {:.2} ms ({})",
        pairs.len(),
        all / pairs.len() as f64,
        worst.0,
        worst.1
    );

    // The Steady-state command after a 10 % haemorrhage on ursino.
    let mut app = web_app("ursino");
    app.settings.playing = false;
    let volume = app.core.borrow().param("blood.total_volume").unwrap();
    app.apply(None, Command::SetParam { path: "blood.total_volume".into(), value: 0.9 * volume });
    app.apply(None, Command::Settle);
    let ms = frames(&mut app, |a| a.core.borrow().is_settling());
    report("Steady state, ursino −10 % blood volume", &ms);

    // The same command on the steady state it opened on.
    let mut app = web_app("ursino");
    app.apply(None, Command::Settle);
    let ms = frames(&mut app, |a| a.core.borrow().is_settling());
    report("Steady state, ursino already steady", &ms);

    // Compare on ursino: its two sides settle within their frame budget.
    let mut app = web_app("ursino");
    app.settings.playing = false;
    app.apply(None, Command::OpenCompare);
    let ms = frames(&mut app, HaemoApp::compare_busy);
    report("Compare, ursino (two reflex settles)", &ms);

    // A fit on six: systolic and diastolic pressure.
    let mut app = web_app("six");
    app.settings.playing = false;
    let targets = vec![Target { key: "sbp_mmhg".into(), value: 135.0 }, Target { key: "dbp_mmhg".into(), value: 85.0 }];
    app.apply(None, Command::StartFit(targets));
    let ms = frames(&mut app, HaemoApp::is_fitting);
    report("Fit, six (SBP 135, DBP 85)", &ms);

    // Playing ursino at ×10 (the live path), for scale.
    let mut app = web_app("ursino");
    app.settings.playing = true;
    app.settings.speed = 10.0;
    let mut ms = Vec::new();
    for _ in 0..90 {
        let start = Instant::now();
        app.tick(1.0 / 30.0);
        ms.push(start.elapsed().as_secs_f64() * 1e3);
    }
    report("Playing ursino at ×10 (3 s of frames)", &ms);
}
