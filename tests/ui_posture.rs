//! The Posture panel (issue 15, point 4) and the trend strip on `heldt`,
//! driven through the app's commands and, for the widgets, egui_kittest
//! without rendering.
#![cfg(all(feature = "gui", not(target_arch = "wasm32")))]
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use egui::accesskit::Role;
use egui_kittest::Harness;
use egui_kittest::kittest::{By, Queryable};
use haemolab::app::HaemoApp;
use haemolab::app::panels::posture::{
    ARTERIAL_LABEL, CARDIOPULMONARY_LABEL, LBNP_PATH, REFLEXES_LABEL, SEQUESTRATION_LABEL, TILT_PATH, posture_view,
};
use haemolab::app::state::trend::{POSTURE_TREND_WINDOW_S, TREND_CAPACITY, TREND_WINDOW_S};
use haemolab::app::view::widgets::{ParamGroup, param_rows};

mod common;
use common::{app, frame_harness};

fn param(app: &HaemoApp, path: &str) -> f64 {
    app.core.borrow().param(path).unwrap()
}

fn harness(app: HaemoApp) -> Harness<'static, HaemoApp> {
    let mut h = frame_harness(app, [1600.0, 1400.0]);
    h.run_steps(2);
    h
}

fn tilt_slider_label(app: &HaemoApp) -> String {
    let core = app.core.borrow();
    let row = posture_view(&core).unwrap().tilt.unwrap();
    format!("{} · {} [{}]", row.desc.element, row.desc.label, row.desc.unit.symbol())
}

#[test]
fn the_panel_appears_on_heldt_only() {
    let h = harness(app("heldt"));
    for label in [REFLEXES_LABEL, ARTERIAL_LABEL, CARDIOPULMONARY_LABEL, SEQUESTRATION_LABEL, "Tilt 75°"] {
        assert!(h.query_by_label(label).is_some(), "{label} on heldt");
    }
    assert!(h.query_by_label("Posture").is_some());
    for model in ["ursino", "six"] {
        let h = harness(app(model));
        assert!(h.query_by_label("Posture").is_none(), "{model}");
        assert!(h.query_by_label(REFLEXES_LABEL).is_none(), "{model}");
        assert!(h.query_by_label("Tilt 75°").is_none(), "{model}");
    }
}

#[test]
fn the_panel_is_built_from_the_posture_and_reflex_parameters() {
    let app = app("heldt");
    let core = app.core.borrow();
    let v = posture_view(&core).unwrap();
    // The parameter table's ranges, not the default-centred slider ranges.
    let tilt = v.tilt.as_ref().unwrap();
    assert_eq!((tilt.desc.path.as_str(), tilt.min, tilt.max, tilt.log), (TILT_PATH, 0.0, 90.0, false));
    let lbnp = v.lbnp.as_ref().unwrap();
    assert_eq!((lbnp.desc.path.as_str(), lbnp.min, lbnp.max), (LBNP_PATH, 0.0, 100.0));
    let paths: Vec<&str> = v.switches.iter().map(|s| s.path.as_str()).collect();
    assert_eq!(paths, ["reflex.enabled", "reflex.arterial", "reflex.cardiopulmonary", "sequestration.enabled"]);
    assert_eq!(v.switches.iter().map(|s| s.on).collect::<Vec<_>>(), [true, true, true, false]);
    // Every posture parameter is in exactly one place, none among the sliders of the other groups.
    let rows = param_rows(&core);
    let mut placed: Vec<&str> = vec![TILT_PATH, LBNP_PATH, "sequestration.enabled"];
    placed.extend(v.other.iter().map(|r| r.desc.path.as_str()));
    placed.sort_unstable();
    let mut posture: Vec<&str> =
        rows.iter().filter(|r| r.group == ParamGroup::Posture).map(|r| r.desc.path.as_str()).collect();
    posture.sort_unstable();
    assert_eq!(placed, posture);
    for p in core.sim.network().params().iter().map(|p| p.path.as_str()) {
        let prefix = p.split('.').next().unwrap();
        if ["tilt", "lbnp", "sequestration"].contains(&prefix) {
            assert!(posture.contains(&p), "{p} in the Posture panel");
        }
    }
    assert!(posture.contains(&"tilt.thoracic_drop"), "P_th's fall with tilt is a parameter");
}

#[test]
fn the_tilt_slider_and_buttons_set_the_angle_through_the_command_path() {
    let app = app("heldt");
    let label = tilt_slider_label(&app);
    let mut h = harness(app);
    assert_eq!(param(h.state(), TILT_PATH), 0.0);
    // A click at the slider's middle: about half of 0–90°.
    h.get(By::new().label(&label).role(Role::Slider)).click();
    h.run_steps(2);
    let angle = param(h.state(), TILT_PATH);
    assert!((35.0..=55.0).contains(&angle), "tilt.angle {angle} after a click mid-slider");
    // The quick button: exactly 75°. The figure follows the ramped angle, not the target.
    h.get_by_label("Tilt 75°").click();
    h.run_steps(2);
    assert_eq!(param(h.state(), TILT_PATH), 75.0);
    let now = posture_view(&h.state().core.borrow()).unwrap().angle_now_deg;
    assert!(now < 75.0, "ramping: {now}° a few frames after the click");
    assert!(h.state().core.borrow_mut().advance(3.0, f64::INFINITY));
    h.run_steps(1);
    let view = posture_view(&h.state().core.borrow()).unwrap();
    assert!((view.angle_now_deg - 75.0).abs() < 1e-9, "{}", view.angle_now_deg);
    assert_eq!(h.state().core.borrow().sim.network().tilt_angle_deg(), view.angle_now_deg);
    h.get_by_label("Supine 0°").click();
    h.run_steps(2);
    assert_eq!(param(h.state(), TILT_PATH), 0.0);
}

#[test]
fn the_switches_toggle_the_reflexes_and_the_sequestration() {
    let mut h = harness(app("heldt"));
    for (label, path) in [
        (ARTERIAL_LABEL, "reflex.arterial"),
        (CARDIOPULMONARY_LABEL, "reflex.cardiopulmonary"),
        (SEQUESTRATION_LABEL, "sequestration.enabled"),
        (REFLEXES_LABEL, "reflex.enabled"),
    ] {
        let before = param(h.state(), path);
        h.get(By::new().label(label).role(Role::CheckBox)).click();
        h.run_steps(2);
        assert_eq!(param(h.state(), path), 1.0 - before, "{label}");
        h.get(By::new().label(label).role(Role::CheckBox)).click();
        h.run_steps(2);
        assert_eq!(param(h.state(), path), before, "{label} back");
    }
    assert!(h.state().core.borrow().status.is_none(), "{:?}", h.state().core.borrow().status);
}

#[test]
fn the_trend_shows_hr_map_and_sv_over_five_minutes_on_heldt() {
    let app = app("heldt");
    {
        let core = app.core.borrow();
        assert_eq!(core.trend.window_s, POSTURE_TREND_WINDOW_S);
        assert!(core.trend.effectors.is_empty(), "Heldt's effectors are not trended as % of basal");
    }
    const { assert!(TREND_CAPACITY as f64 >= POSTURE_TREND_WINDOW_S * 300.0 / 60.0) };
    assert_eq!(common::app("ursino").core.borrow().trend.window_s, TREND_WINDOW_S);
    let (hr0, sv0) = {
        let c = app.core.borrow();
        (c.trend.hr.last().unwrap().y, c.trend.sv.last().unwrap().y)
    };
    let mut h = harness(app);
    h.get_by_label("Tilt 75°").click();
    h.run_steps(2);
    assert!(h.state().core.borrow_mut().advance(60.0, f64::INFINITY));
    h.run_steps(1);
    let core = h.state().core.borrow();
    let (hr, sv) = (core.trend.hr.last().unwrap().y, core.trend.sv.last().unwrap().y);
    assert!(hr > hr0 + 8.0, "HR {hr0:.1} → {hr:.1}");
    assert!(sv < 0.8 * sv0, "SV {sv0:.1} → {sv:.1}");
    assert!(core.trend.len() > 60 && core.trend.sv.len() == core.trend.hr.len());
    drop(core);
    for text in ["Trend, last 300 s", "SV, left ventricle", "tilt started"] {
        assert!(h.query_by_label_contains(text).is_some(), "{text}");
    }
    assert!(h.query_by_label_contains("SV ").is_some());
}
