//! The Reflex panel, the trend strip, the speed presets and the default
//! model, driven through the app's commands and, for the
//! widgets, egui_kittest without rendering.
#![cfg(all(feature = "gui", not(target_arch = "wasm32")))]
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use egui_kittest::Harness;
use egui_kittest::kittest::{By, Queryable};
use haemolab::app::HaemoApp;
use haemolab::app::commands::Command;
use haemolab::app::panels::reflex::reflex_views;
use haemolab::app::state::settings::{PressureUnit, Settings};
use haemolab::app::state::trend::{TREND_CAPACITY, effectors};
use haemolab::sim::units::mmhg_to_kpa;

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

fn sliders(h: &Harness<'_, HaemoApp>) -> usize {
    h.query_all_by_role(egui::accesskit::Role::Slider).count()
}

/// Simulated seconds without the frame budget (a debug build would drop most of them).
fn advance(app: &HaemoApp, seconds: f64) {
    assert!(app.core.borrow_mut().advance(seconds, f64::INFINITY));
}

#[test]
fn the_panel_and_the_trend_appear_on_ursino_and_not_on_six() {
    let h = harness(app("ursino"));
    assert!(h.query_by_label("Reflex on").is_some());
    assert!(h.query_by_label("Open loop: clamp the sinus pressure").is_some());
    assert!(h.query_by_label_contains("Trend, last").is_some());
    assert!(h.query_by_label("Effectors, % of basal").is_some());
    // One switch per effector, each named after what it moves (the trend's key
    // repeats the labels of the targets).
    for e in effectors(h.state().core.borrow().sim.network()) {
        let n = h.query_all_by_label(&e.label).count();
        assert!(n >= 1, "switch for {}", e.name);
    }
    for s in &h.state().core.borrow().trend.effectors {
        assert!(h.query_all_by_label(&s.label).count() >= 1, "key for {}", s.label);
    }
    let h = harness(app("six"));
    assert!(h.query_by_label("Reflex on").is_none());
    assert!(h.query_by_label_contains("Trend, last").is_none());
}

#[test]
fn the_panel_is_built_from_the_controllers_parameters() {
    let app = app("ursino");
    let core = app.core.borrow();
    let views = reflex_views(&core);
    assert_eq!(views.len(), 1);
    let v = &views[0];
    assert_eq!(v.enabled.as_ref().unwrap().path, "baroreflex.enabled");
    assert_eq!(v.open_loop.as_ref().unwrap().path, "baroreflex.open_loop");
    let clamp = v.clamp.as_ref().unwrap();
    assert_eq!((clamp.desc.path.as_str(), clamp.min, clamp.max), ("baroreflex.carotid_pressure", 40.0, 200.0));
    // Every controller parameter is in exactly one place of the panel.
    let all: Vec<String> =
        core.sim.network().params().into_iter().map(|p| p.path).filter(|p| p.starts_with("baroreflex.")).collect();
    let mut placed: Vec<String> =
        [&v.enabled, &v.open_loop].iter().filter_map(|s| s.as_ref().map(|s| s.path.clone())).collect();
    placed.push(clamp.desc.path.clone());
    placed.extend(v.effector_switches.iter().map(|s| s.path.clone()));
    placed.extend(v.other.iter().map(|r| r.desc.path.clone()));
    placed.sort();
    let mut want = all.clone();
    want.sort();
    assert_eq!(placed, want);
    // 8 effector switches plus the heart period's own switch, all on.
    assert_eq!(v.effector_switches.len(), 9);
    assert!(v.effector_switches.iter().all(|s| s.on));
    assert!(
        v.effector_switches.iter().any(|s| s.path == "baroreflex.heart_period_on" && s.label == "Heart period control")
    );
}

#[test]
fn the_switches_change_the_parameters_through_the_command_path() {
    let mut h = harness(app("ursino"));
    let closed = sliders(&h);
    h.get_by_label("Open loop: clamp the sinus pressure").click();
    h.run_steps(2);
    assert_eq!(param(h.state(), "baroreflex.open_loop"), 1.0);
    // Open: the clamp's slider appears.
    assert_eq!(sliders(&h), closed + 1);
    // The effector's checkbox (its label is also the trend's key entry).
    let r_sp = effectors(h.state().core.borrow().sim.network()).into_iter().find(|e| e.name == "r_sp").unwrap();
    h.get(By::new().label(&r_sp.label).role(egui::accesskit::Role::CheckBox)).click();
    h.run_steps(2);
    assert_eq!(param(h.state(), "baroreflex.r_sp_on"), 0.0);
    h.get_by_label("Reflex on").click();
    h.run_steps(2);
    assert_eq!(param(h.state(), "baroreflex.enabled"), 0.0);
    h.get_by_label("Reflex on").click();
    h.run_steps(2);
    assert_eq!(param(h.state(), "baroreflex.enabled"), 1.0);
}

#[test]
fn after_a_haemorrhage_the_trend_shows_the_heart_rate_rise() {
    let app = app("ursino");
    let (hr0, samples0, beats0) = {
        let core = app.core.borrow();
        (core.trend.hr.last().unwrap().y, core.trend.len(), core.sim.state().clock.beats)
    };
    // It opens settled, the trend holding the steady state's beat back in time
    // (the strip's window from time 0), the two recorded beats last.
    let time = app.core.borrow().sim.state().time;
    assert!(samples0 as f64 >= time.min(app.core.borrow().trend.window_s) / 1.2, "{samples0} samples at t = {time}");
    let volume = param(&app, "blood.total_volume");
    let mut app = app;
    app.apply(None, Command::SetParam { path: "blood.total_volume".into(), value: 0.9 * volume });
    advance(&app, 40.0);
    let core = app.core.borrow();
    let trend = &core.trend;
    // One sample per finished beat.
    let finished = usize::try_from(core.sim.state().clock.beats - beats0).unwrap();
    assert_eq!(trend.len(), samples0 + finished);
    assert!(finished > 40, "{finished} beats in 40 s");
    for s in &trend.effectors {
        assert_eq!(s.ring.len(), trend.len(), "{}", s.label);
    }
    // The trend holds the beats' own read-outs.
    let last = core.sim.last_beat().unwrap();
    assert_eq!(trend.hr.last().unwrap().y, last.heart_rate_bpm());
    assert_eq!(trend.map.last().unwrap().y, core.metrics()["map_mmhg"].unwrap());
    let hr = trend.hr.last().unwrap().y;
    println!("haemorrhage −10 %: HR {hr0:.1} → {hr:.1} bpm over {finished} beats");
    assert!(hr > hr0 + 3.0, "HR {hr0:.1} → {hr:.1} bpm after −10 % blood volume");
    // Sympathetic: the splanchnic resistance rises above where it was.
    let r_sp = trend.effectors.iter().find(|s| s.label == "R splanchnic").unwrap();
    let first = r_sp.ring.as_slice().first().unwrap().y;
    assert!(r_sp.ring.last().unwrap().y > first + 1.0, "R_sp {first:.1} → {:.1} %", r_sp.ring.last().unwrap().y);
    // Beat ends, oldest first, inside the run.
    let xs: Vec<f64> = trend.hr.as_slice().iter().map(|p| p.x).collect();
    assert!(xs.windows(2).all(|w| w[0] < w[1]));
    assert!(xs.last().unwrap() <= &core.sim.state().time);
    drop(core);
    // The MAP follows the pressure unit.
    let mmhg = app.core.borrow().trend.map.last().unwrap().y;
    app.apply(None, Command::SetPressureUnit(PressureUnit::Kpa));
    assert!((app.core.borrow().trend.map.last().unwrap().y - mmhg_to_kpa(mmhg)).abs() < 1e-12);
}

#[test]
fn the_trend_keeps_its_capacity_and_the_percentages_refer_to_basal() {
    let app = app("ursino");
    let core = app.core.borrow();
    let network = core.sim.network();
    // One series per controlled target: 7 (the heart period has two effectors).
    assert_eq!(core.trend.effectors.len(), network.controller_values().len());
    let last = core.sim.last_beat().unwrap();
    for (s, (name, mean)) in core.trend.effectors.iter().zip(&last.controls) {
        let pct = s.ring.last().unwrap().y;
        assert!((pct - 100.0 * mean / s.basal).abs() < 1e-9, "{name}");
    }
    let period = core.trend.effectors.iter().find(|s| s.label == "Heart period").unwrap();
    // Basal: the model's resting values (Tables 2.9–2.10), where the closed loop settles.
    assert_eq!(period.basal, 60.0 / core.default_of("heart_rate").unwrap());
    let emax = core.trend.effectors.iter().find(|s| s.label == "Emax LV").unwrap();
    assert_eq!(emax.basal, core.default_of("lv.ees").unwrap());
    for s in &core.trend.effectors {
        let pct = s.ring.last().unwrap().y;
        assert!((pct - 100.0).abs() < 2.0, "{} settles at {pct:.2} % of basal", s.label);
    }
    drop(core);
    // A window of 120 s even at 300 bpm fits; beyond, the oldest go.
    const { assert!(TREND_CAPACITY >= 120 * 300 / 60) };
}

#[test]
fn the_app_opens_on_the_adult_at_its_steady_state() {
    let app = HaemoApp::new(Settings::default()).unwrap();
    let core = app.core.borrow();
    assert_eq!(core.model, "adult");
    assert!(core.status.is_none(), "{:?}", core.status);
    assert!(core.is_steady(), "the reflex included");
    let m = core.metrics();
    let hr = m["hr_bpm"].unwrap();
    assert!((50.0..100.0).contains(&hr), "HR {hr}");
}

#[test]
fn speed_presets_set_the_speed() {
    let mut h = harness(app("ursino"));
    h.get_by_label("×10").click();
    h.run_steps(2);
    assert_eq!(h.state().settings.speed, 10.0);
    h.get_by_label("×2").click();
    h.run_steps(2);
    assert_eq!(h.state().settings.speed, 2.0);
}
