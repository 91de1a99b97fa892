#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
//! The "Fit to patient" panel: typed measurements, the Fit button,
//! the fit spread over frames with the loop following it, the table, Cancel,
//! range checks, pinning the fitted patient and sharing it.
#![cfg(all(feature = "gui", not(target_arch = "wasm32")))]
#![allow(missing_docs)]

use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use haemolab::app::HaemoApp;
use haemolab::app::commands::Command;
use haemolab::sim::fit::{TARGETS, Target};

mod common;
use common::{app, frame_harness};

fn status(app: &HaemoApp) -> (String, bool) {
    app.core.borrow().status.as_ref().map(|s| (s.text.clone(), s.error)).unwrap_or_default()
}

fn field(key: &str) -> usize {
    TARGETS.iter().position(|t| t.key == key).unwrap()
}

fn harness(app: HaemoApp) -> Harness<'static, HaemoApp> {
    let mut h = frame_harness(app, [1600.0, 1400.0]);
    h.run_steps(2);
    h
}

#[test]
fn the_panel_fits_six_over_frames_and_the_patient_can_be_pinned_and_shared() {
    let mut app = app("six");
    for (key, text) in [("sbp_mmhg", "150"), ("dbp_mmhg", "95"), ("hr_bpm", "72"), ("edv_ml", "160"), ("ef", "35")] {
        app.fit.form.fields[field(key)] = text.into();
    }
    let mut h = harness(app);
    h.get_by_label("Fit to patient").click();
    h.run_steps(2);
    h.get_by_label("Fit").click();
    h.run_steps(1);
    let mut app = h.into_state();
    assert!(app.is_fitting(), "status: {:?}", status(&app));
    // Frames: each advances a budget of steps, and the loop on screen follows the best point.
    let mut frames = 0;
    let mut shown_models = Vec::new();
    while app.is_fitting() {
        app.tick(1.0 / 60.0);
        frames += 1;
        let r = app.core.borrow().sim.network().param("sys.resistance").unwrap();
        if shown_models.last() != Some(&r) {
            shown_models.push(r);
        }
        assert!(frames < 5000, "the fit does not end");
    }
    assert!(frames > 5, "the fit should be spread over frames, took {frames}");
    assert!(shown_models.len() > 2, "the loop should move as the fit proceeds: {shown_models:?}");
    let (text, error) = status(&app);
    assert!(text.contains("converged") && !error, "{text}");
    // The running model shows the measurements (EF typed in %, fitted as a fraction).
    let m = app.core.borrow().metrics();
    for (key, want) in [("sbp_mmhg", 150.0), ("dbp_mmhg", 95.0), ("edv_ml", 160.0), ("ef", 0.35)] {
        let got = m[key].unwrap();
        assert!((got - want).abs() <= 2e-3 * want, "{key}: {got} vs {want}");
    }
    assert!((m["hr_bpm"].unwrap() - 72.0).abs() < 1e-6);
    // The fitted patient is the running scenario with changed parameters: a link carries them.
    let changed = app.core.borrow().changed_params();
    for p in ["heart_rate", "sys.resistance", "lv.ees", "stressed_volume", "ao.compliance"] {
        assert!(changed.iter().any(|(path, _)| path == p), "{p} not in {changed:?}");
    }
    // The table and the pin button.
    let mut h = harness(app);
    h.get_by_label("Fit to patient").click();
    h.run_steps(2);
    h.get_by_label("measured");
    assert_eq!(h.get_all_by_label("Systolic pressure").count(), 2, "the form's row and the table's");
    h.get_by_label("Pin as baseline").click();
    h.run_steps(1);
    let app = h.into_state();
    assert!(app.baseline.is_some(), "pinned: {:?}", status(&app));
}

#[test]
fn out_of_range_or_garbled_measurements_are_refused_with_their_name() {
    let mut app = app("six");
    app.fit.form.fields[field("sbp_mmhg")] = "900".into();
    let mut h = harness(app);
    h.get_by_label("Fit to patient").click();
    h.run_steps(2);
    h.get_by_label("Fit").click();
    h.run_steps(1);
    let mut app = h.into_state();
    assert!(!app.is_fitting());
    let (text, error) = status(&app);
    assert!(error && text.contains("Systolic pressure must be within 40–300 mmHg"), "{text}");
    app.fit.form.fields[field("sbp_mmhg")] = "1x0".into();
    let e = haemolab::app::state::fit::parse_form(&app.fit.form).unwrap_err();
    assert!(e.contains("not a number"), "{e}");
    app.fit.form.fields[field("sbp_mmhg")] = String::new();
    app.fit.form.fields[field("ef")] = "35".into();
    assert_eq!(haemolab::app::state::fit::parse_form(&app.fit.form).unwrap(), [Target::new("ef", 0.35)]);
    // Heldt's sampled reflex: a clear message, nothing runs.
    let mut heldt = common::app("heldt");
    heldt.apply(None, Command::StartFit(vec![Target::new("sbp_mmhg", 130.0)]));
    assert!(!heldt.is_fitting());
    let (text, error) = status(&heldt);
    assert!(error && text.contains("reflex"), "{text}");
}

#[test]
fn cancel_keeps_the_best_model_so_far_and_a_model_change_ends_the_fit() {
    let mut app = app("six");
    let before = app.core.borrow().sim.network().param("sys.resistance").unwrap();
    // At most 5000 steps a frame, whatever this machine's speed: the fit (hundreds of
    // thousands of steps) surely outlasts 20 frames.
    app.fit.frame_step_cap = Some(5000);
    app.apply(None, Command::StartFit(vec![Target::new("sbp_mmhg", 170.0), Target::new("dbp_mmhg", 110.0)]));
    assert!(app.is_fitting());
    // Frames until the loop shows a better point than the start, the fit still running.
    let mut frames = 0;
    while app.core.borrow().sim.network().param("sys.resistance").unwrap() == before {
        app.tick(1.0 / 60.0);
        frames += 1;
        assert!(app.is_fitting() && frames < 5000, "{frames} frames, fitting: {}", app.is_fitting());
    }
    assert!(frames >= 2, "a better point after {frames} frame(s) at 5000 steps a frame");
    let shown = app.core.borrow().sim.network().param("sys.resistance").unwrap();
    app.apply(None, Command::CancelFit);
    assert!(!app.is_fitting());
    assert!(status(&app).0.contains("fit cancelled"));
    let after = app.core.borrow().sim.network().param("sys.resistance").unwrap();
    assert!(after == shown && after != before, "the best point so far runs: {before} → {shown} → {after}");
    // Switching model while a fit runs ends it.
    app.apply(None, Command::StartFit(vec![Target::new("sbp_mmhg", 170.0)]));
    assert!(app.is_fitting());
    app.apply(None, Command::SetModel("three".into()));
    assert!(!app.is_fitting());
}

#[test]
fn the_clinics_own_measurements_are_converted_as_the_command_line_converts_them() {
    use haemolab::app::state::fit::parse_form;
    use haemolab::sim::fit::CLINICAL_INPUTS;
    let clinical = |key: &str| CLINICAL_INPUTS.iter().position(|t| t.key == key).unwrap();
    let mut app = app("six");
    // LVIDd 6 cm: Teichholz 7/8.4 · 216 = 180 ml; E/e′ 15: Nagueh 1.24 · 15 + 1.9 = 20.5 mmHg;
    // CI 2.5 at 180 cm and 80 kg: BSA 2 m², CO 5 L/min.
    for (key, text) in
        [("lvidd_cm", "6"), ("e_over_e_prime", "15"), ("ci_l_min_m2", "2,5"), ("height_cm", "180"), ("weight_kg", "80")]
    {
        app.fit.form.clinical[clinical(key)] = text.into();
    }
    let targets = parse_form(&app.fit.form).unwrap();
    let get = |k: &str| targets.iter().find(|t| t.key == k).unwrap_or_else(|| panic!("{k}: {targets:?}")).value;
    assert!((get("edv_ml") - 180.0).abs() < 1e-9 && (get("pawp_mmhg") - 20.5).abs() < 1e-9, "{targets:?}");
    assert!((get("co_l_min") - 5.0).abs() < 1e-9, "{targets:?}");
    assert_eq!(targets.len(), 3, "height and weight are not targets: {targets:?}");
    // The same read-out twice (EDV typed and from LVIDd) and a cardiac index without the BSA are refused.
    app.fit.form.fields[field("edv_ml")] = "170".into();
    assert!(parse_form(&app.fit.form).unwrap_err().contains("given twice"));
    app.fit.form.fields[field("edv_ml")] = String::new();
    app.fit.form.clinical[clinical("weight_kg")] = String::new();
    assert!(parse_form(&app.fit.form).unwrap_err().contains("height and weight"));
    app.fit.form.clinical[clinical("lvidd_cm")] = "12".into();
    assert!(parse_form(&app.fit.form).unwrap_err().contains("LV diastolic diameter"));
    // The panel shows the clinical rows.
    let mut h = harness(app);
    h.get_by_label("Fit to patient").click();
    h.run_steps(2);
    let _ = h.get_by_label("E/e′ (→ wedge, Nagueh)");
}
