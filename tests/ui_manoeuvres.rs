#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
//! Manoeuvres in the app (issue 5) and the Smith views (issue 4): the app
//! driven through its commands and, for the widgets, egui_kittest.
#![cfg(all(feature = "gui", not(target_arch = "wasm32")))]
#![allow(missing_docs)]

use egui_kittest::Harness;
use egui_kittest::kittest::{NodeT, Queryable};
use haemolab::app::HaemoApp;
use haemolab::app::commands::Command;
use haemolab::app::state::readouts::{Readout, readouts};
use haemolab::app::state::settings::PressureUnit;
use haemolab::app::state::traces::Group;

mod common;
use common::{app, frame_harness};

fn param(app: &HaemoApp, path: &str) -> f64 {
    app.core.borrow().param(path).unwrap()
}

fn row(app: &HaemoApp, key: &str) -> Readout {
    let core = app.core.borrow();
    readouts(&core, app.baseline.as_ref(), PressureUnit::Mmhg).into_iter().find(|r| r.key == key).unwrap()
}

fn status(app: &HaemoApp) -> String {
    app.core.borrow().status.as_ref().map(|s| s.text.clone()).unwrap_or_default()
}

/// Plays frames (0.1 s of wall time at 10× each) until `done` or `max_frames`.
fn play_until(app: &mut HaemoApp, max_frames: usize, done: impl Fn(&HaemoApp) -> bool) -> usize {
    app.settings.playing = true;
    app.settings.speed = 10.0;
    for frame in 0..max_frames {
        if done(app) {
            return frame;
        }
        app.tick(0.1);
    }
    panic!("not done after {max_frames} frames; status: {}", status(app));
}

fn harness(app: HaemoApp) -> Harness<'static, HaemoApp> {
    let mut h = frame_harness(app, [1600.0, 1100.0]);
    h.run_steps(2);
    h
}

#[test]
fn occlusion_in_the_app_recovers_ees_on_six() {
    let mut app = app("six");
    app.apply(None, Command::Settle);
    let stressed = param(&app, "stressed_volume");
    let samples_before = app.core.borrow().traces.channels[0].ring.len();
    // Started from the button, as a lecturer would.
    let mut h = harness(app);
    h.get_by_label("Vena cava occlusion").click();
    h.run_steps(1);
    let mut app = h.into_state();
    assert!(app.core.borrow().manoeuvre.occlusion.is_some(), "the click queued and applied the start");

    let frames = play_until(&mut app, 5000, |app| app.core.borrow().traces.family.fit.is_some());
    {
        let core = app.core.borrow();
        assert!(core.manoeuvre.occlusion.is_none(), "finished");
        let family = &core.traces.family;
        assert_eq!(family.loops.len(), 8, "one loop per beat of the ramp");
        assert_eq!(family.es_points.len(), 8);
        // The loops shrink leftwards: each end-systolic point below and left of the one before.
        for pair in family.es_points.windows(2) {
            assert!(pair[1].x < pair[0].x && pair[1].y < pair[0].y, "{pair:?}");
        }
        let fit = family.fit.as_ref().unwrap();
        let ees = fit.model_ees_mmhg_per_ml.unwrap();
        assert!((ees - core.param("lv.ees").unwrap()).abs() < 1e-12);
        let error = fit.slope_mmhg_per_ml / ees - 1.0;
        println!(
            "six in the app: ESPVR slope {:.4} vs Ees {ees:.4} mmHg/ml ({:+.4} %), r² {:.6}, {frames} frames",
            fit.slope_mmhg_per_ml,
            100.0 * error,
            fit.r_squared
        );
        assert!(error.abs() < 0.05, "slope {} vs Ees {ees}", fit.slope_mmhg_per_ml);
        assert!(fit.r_squared > 0.99);
        // The balloon is deflated.
        assert_eq!(core.param("stressed_volume"), Some(stressed));
        // The traces kept recording through the occlusion (about 8 beats of 1 ms samples).
        let ring = &core.traces.channels[0].ring;
        assert!(ring.len() > samples_before + 5000, "{} → {} samples", samples_before, ring.len());
        assert!((ring.last().unwrap().x - core.sim.state().time).abs() < 2e-3);
    }
    assert!(status(&app).contains("ESPVR slope (fit)"), "{}", status(&app));

    // The read-out text is on screen, with both numbers and units.
    let h = harness(app);
    let texts: Vec<String> = h
        .query_all_by_label_contains("ESPVR slope (fit)")
        .filter(|n| n.accesskit_node().role() == egui::accesskit::Role::Label)
        .filter_map(|n| n.accesskit_node().value().or_else(|| n.accesskit_node().label()))
        .collect();
    assert!(texts.len() >= 2, "in the Manoeuvres panel and the status line: {texts:?}");
    assert!(texts.iter().all(|t| t.contains("mmHg/ml · model Ees") && t.contains("r²")), "{texts:?}");
    let mut app = h.into_state();

    // kPa converts the kept loops in place; Clear forgets them.
    let y = app.core.borrow().traces.family.loops[0][0].y;
    app.apply(None, Command::SetPressureUnit(PressureUnit::Kpa));
    let y_kpa = app.core.borrow().traces.family.loops[0][0].y;
    assert!((y_kpa - haemolab::sim::units::mmhg_to_kpa(y)).abs() < 1e-12);
    app.apply(None, Command::ClearLoopFamily);
    assert!(app.core.borrow().traces.family.is_empty());
    assert!(app.core.borrow().traces.family.fit.is_none());
}

#[test]
fn occlusion_shows_progress_and_cancel_restores_the_volume() {
    let mut app = app("three");
    app.apply(None, Command::Settle);
    let stressed = param(&app, "stressed_volume");
    app.apply(None, Command::StartOcclusion);
    play_until(&mut app, 2000, |app| app.core.borrow().traces.family.loops.len() >= 3);
    assert!(param(&app, "stressed_volume") < 0.95 * stressed, "the ramp is running");
    // One 10× frame can finish more than one beat (and a loaded machine fewer steps
    // per frame), so the count shown is 3 or a little more.
    let shown = status(&app);
    let beat: Option<u32> =
        shown.split("beat ").nth(1).and_then(|r| r.split(" of 8").next()).and_then(|n| n.trim().parse().ok());
    assert!(beat.is_some_and(|b| (3..=5).contains(&b)), "{shown}");
    // The panel shows the progress and a Cancel button.
    let mut h = harness(app);
    assert!(h.query_all_by_label_contains("occlusion: beat").count() >= 2, "panel and status line");
    h.get_by_label("Cancel").click();
    h.run_steps(1);
    let app = h.into_state();
    let core = app.core.borrow();
    assert!(core.manoeuvre.occlusion.is_none());
    assert_eq!(core.param("stressed_volume"), Some(stressed), "balloon deflated");
    assert!(core.traces.family.is_empty());
}

#[test]
fn afterload_up_raises_esp_and_pins_a_baseline() {
    let mut app = app("six");
    app.apply(None, Command::Settle);
    let r = param(&app, "sys.resistance");
    let esp = row(&app, "esp_mmhg").value.unwrap();
    let ea = row(&app, "ea_mmhg_per_ml").value.unwrap();
    app.apply(None, Command::AfterloadStep(1.5));
    assert!(app.baseline.is_some(), "the loop before the step is pinned");
    assert!((param(&app, "sys.resistance") - 1.5 * r).abs() < 1e-12);
    app.apply(None, Command::Settle);
    let esp_row = row(&app, "esp_mmhg");
    let ea_row = row(&app, "ea_mmhg_per_ml");
    println!("afterload ×1.5 on six: ESP {esp:.2} → {:?}, Ea {ea:.3} → {:?}", esp_row.value, ea_row.value);
    assert!(esp_row.value.unwrap() > esp + 5.0, "{esp_row:?}");
    assert!(esp_row.delta.unwrap() > 5.0 && esp_row.delta_text().contains('%'), "{esp_row:?}");
    assert!(ea_row.delta.unwrap() > 0.3 * ea, "{ea_row:?}");
    // Back restores the value before the step.
    app.apply(None, Command::UndoStep);
    assert_eq!(param(&app, "sys.resistance"), r);
    assert!(app.core.borrow().manoeuvre.steps.is_empty());
    // Afterload down lowers the pressure.
    app.apply(None, Command::AfterloadStep(1.0 / 1.5));
    app.apply(None, Command::Settle);
    assert!(row(&app, "esp_mmhg").delta.unwrap() < -5.0);
}

#[test]
fn inotrope_raises_sv_and_ef_on_both_ventricles() {
    let mut app = app("six");
    app.apply(None, Command::Settle);
    let (lv, rv) = (param(&app, "lv.ees"), param(&app, "rv.ees"));
    let mut h = harness(app);
    h.get_by_label("Inotrope ×1.5").click();
    h.run_steps(1);
    let mut app = h.into_state();
    assert!(app.baseline.is_some());
    assert!((param(&app, "lv.ees") - 1.5 * lv).abs() < 1e-12);
    assert!((param(&app, "rv.ees") - 1.5 * rv).abs() < 1e-12);
    app.apply(None, Command::Settle);
    let (sv, ef) = (row(&app, "sv_ml"), row(&app, "ef"));
    println!("inotrope ×1.5 on six: SV Δ {:?} ml, EF Δ {:?} %", sv.delta, ef.delta);
    assert!(sv.delta.unwrap() > 1.0, "{sv:?}");
    assert!(ef.delta.unwrap() > 1.0, "{ef:?}");
    app.apply(None, Command::UndoStep);
    assert_eq!((param(&app, "lv.ees"), param(&app, "rv.ees")), (lv, rv));
    // Nothing left to undo: an error message, nothing changes.
    app.apply(None, Command::UndoStep);
    assert!(app.core.borrow().status.as_ref().unwrap().error);
    assert_eq!(param(&app, "lv.ees"), lv);
}

#[test]
fn smith_shows_septal_volume_and_pericardial_pressure_and_three_does_not() {
    for (model, smith) in [("smith", true), ("smith-2004", true), ("three", false), ("six", false)] {
        let mut app = app(model);
        app.apply(None, Command::Settle);
        {
            let core = app.core.borrow();
            let septum: Vec<_> = core.traces.channels.iter().filter(|c| c.group == Group::Septum).collect();
            let peri: Vec<_> = core.traces.channels.iter().filter(|c| c.key == "peri_p").collect();
            assert_eq!(septum.len(), usize::from(smith), "{model}: septal trace");
            assert_eq!(peri.len(), usize::from(smith), "{model}: pericardial trace");
            if smith {
                // Recorded values: finite and moving over the beat.
                let v: Vec<f64> = septum[0].ring.as_slice().iter().map(|p| p.y).collect();
                let (lo, hi) = v.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
                assert!(lo.is_finite() && hi > lo + 0.5, "{model}: V_spt {lo}..{hi} ml");
                let m = core.metrics();
                let (mlo, mhi) = (m["spt_v_min_ml"].unwrap(), m["spt_v_max_ml"].unwrap());
                println!("{model}: V_spt trace {lo:.2}..{hi:.2} ml, metrics {mlo:.2}..{mhi:.2} ml");
                assert!((lo - mlo).abs() < 1.0 && (hi - mhi).abs() < 1.0, "trace agrees with the beat's metrics");
            }
        }
        let keys: Vec<&str> = {
            let core = app.core.borrow();
            readouts(&core, None, PressureUnit::Mmhg).into_iter().map(|r| r.key).collect()
        };
        for key in ["peri_p_mean_mmhg", "spt_v_min_ml", "spt_v_max_ml"] {
            assert_eq!(keys.contains(&key), smith, "{model}: read-out {key}");
        }
        if smith {
            let peri = row(&app, "peri_p_mean_mmhg");
            assert!(peri.value.unwrap().is_finite() && peri.unit == "mmHg", "{peri:?}");
        }
        let h = harness(app);
        assert_eq!(h.query_by_label("Pericardial P").is_some(), smith, "{model}");
    }
}

#[test]
fn single_compartment_models_disable_the_manoeuvres_without_panicking() {
    for model in ["single-passive", "single-inertia", "single-active"] {
        let mut app = app(model);
        assert!(app.core.borrow().occlusion_unavailable().is_some());
        let h = harness(app);
        let button = h.get_by_label("Vena cava occlusion");
        assert!(button.accesskit_node().is_disabled(), "{model}: occlusion disabled");
        assert!(h.get_by_label("Inotrope ×1.5").accesskit_node().is_disabled());
        app = h.into_state();
        // Commands from a script or a stale queue: a clear error, nothing changes.
        for command in [Command::StartOcclusion, Command::AfterloadStep(1.5), Command::Inotrope(1.5), Command::UndoStep]
        {
            let netlist = app.core.borrow().sim.network().netlist().clone();
            app.apply(None, command.clone());
            let core = app.core.borrow();
            let s = core.status.clone().unwrap();
            assert!(s.error && !s.text.is_empty(), "{model} {command:?}: {s:?}");
            assert_eq!(core.sim.network().netlist(), &netlist);
            assert!(app.baseline.is_none());
        }
        app.apply(None, Command::CancelOcclusion);
        app.apply(None, Command::ClearLoopFamily);
        app.tick(0.05);
        let _ = harness(app);
    }
}

#[test]
fn scripted_occlusion_runs_to_the_end_and_returns_the_fit() {
    let mut app = app("three");
    app.apply(None, Command::Settle);
    let stressed = param(&app, "stressed_volume");
    let json = app.core.borrow_mut().run_manoeuvre_json("occlusion").unwrap();
    let fit: serde_json::Value = serde_json::from_str(&json).unwrap();
    let (slope, ees) = (fit["slope_mmhg_per_ml"].as_f64().unwrap(), fit["model_ees_mmhg_per_ml"].as_f64().unwrap());
    assert!((slope / ees - 1.0).abs() < 0.05, "{json}");
    assert_eq!(fit["beats"], 8, "{json}");
    assert_eq!(param(&app, "stressed_volume"), stressed, "balloon deflated");
    assert!(app.core.borrow_mut().run_manoeuvre_json("no-such").unwrap_err().contains("unknown manoeuvre"));
    assert_eq!(app.core.borrow_mut().run_manoeuvre_json("clear").unwrap(), "{}");
    assert!(app.core.borrow().traces.family.is_empty());
    // A model without a ventricle: an error, not a panic.
    let single = self::app("single-active");
    assert!(single.core.borrow_mut().run_manoeuvre_json("occlusion").is_err());
}
