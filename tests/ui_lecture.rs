//! Lecture-readiness (issue 11): read-outs that are always true, the right
//! heart on screen, menus for newcomers, layouts that fit a projector, and
//! compact links.
#![cfg(all(feature = "gui", not(target_arch = "wasm32")))]
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use egui_kittest::Harness;
use egui_kittest::kittest::{NodeT, Queryable};
use haemolab::app::HaemoApp;
use haemolab::app::commands::Command;
use haemolab::app::state::core::CUSTOM;
use haemolab::app::state::readouts::{NO_EJECTION, Readout, readout_blocks, readouts};
use haemolab::app::state::settings::PressureUnit;
use haemolab::app::state::share::fragment_for;
use haemolab::app::state::traces::Heart;
use haemolab::app::view::plots::MIN_WIGGERS_PLOT_PT;
use haemolab::sim::presets;

mod common;
use common::app;

fn rows(app: &HaemoApp, unit: PressureUnit) -> Vec<Readout> {
    readouts(&app.core.borrow(), app.baseline.as_ref(), unit)
}

fn row<'a>(rows: &'a [Readout], key: &str) -> &'a Readout {
    rows.iter().find(|r| r.key == key).unwrap_or_else(|| panic!("no row {key}: {rows:?}"))
}

#[test]
fn without_ejection_sv_is_zero_and_ef_ea_say_no_ejection() {
    for model in ["three", "six", "smith"] {
        let mut app = app(model);
        app.apply(None, Command::SetScenario("heart-block".into()));
        let r = rows(&app, PressureUnit::Mmhg);
        assert_eq!(row(&r, "sv_ml").value, Some(0.0), "{model}");
        assert_eq!(row(&r, "sv_ml").text(), "0 ml", "{model}");
        assert_eq!(row(&r, "co_l_min").value, Some(0.0), "{model}");
        for key in ["ef", "ea_mmhg_per_ml", "ees_ea", "esp_mmhg"] {
            assert_eq!(row(&r, key).text(), NO_EJECTION, "{model} {key}");
        }
        // The rate is the driver's, and says so.
        let hr = row(&r, "hr_bpm");
        assert_eq!(hr.text(), "80 bpm (set; no ejection)", "{model}");
        if model != "three" {
            assert!(r.iter().any(|x| x.key == "rv_ef" && x.text() == NO_EJECTION), "{model}: the RV neither");
        }
    }
    // Healthy: numbers again.
    let app = app("three");
    let r = rows(&app, PressureUnit::Mmhg);
    assert!(row(&r, "ef").value.is_some_and(|ef| ef > 10.0), "{r:?}");
    assert!(row(&r, "ea_mmhg_per_ml").note.is_none());
}

#[test]
fn edp_is_the_relaxed_ventricle_at_edv_on_every_model() {
    use haemolab::sim::elements::CompartmentLaw;
    for model in ["three", "six", "smith", "smith-2004"] {
        let app = app(model);
        let core = app.core.borrow();
        let m = core.metrics();
        let edp = m["edp_mmhg"].unwrap();
        // The loop's pressure at its largest volume (1 ms samples of the last beat).
        let (a, b) = core.last_beat_range().unwrap();
        let pv = core.traces.pv[0].ring.as_slice();
        let loop_ = pv.get(a..b).unwrap();
        let at_edv = loop_.iter().max_by(|p, q| p.x.total_cmp(&q.x)).unwrap();
        // On the loop's floor: not above its pressure at EDV (the contraction has
        // begun there on these models), not below its lowest pressure.
        let loop_min = m["lv_p_min_mmhg"].unwrap();
        assert!(edp >= loop_min - 1e-9 && edp <= at_edv.y + 1e-6, "{model}: EDP {edp}, loop at EDV {at_edv:?}");
        assert!(edp < 3.0, "{model}: EDP {edp} mmHg (the healthy models fill at a few mmHg at most)");
        // On three and six (linear EDPVR, no septum): exactly the drawn EDPVR at EDV.
        if let Some(CompartmentLaw::Chamber(c)) = core.sim.network().compartment_laws().first()
            && core.sim.network().netlist().couplings.is_empty()
        {
            let passive = c.edpvr.pressure(m["edv_ml"].unwrap());
            assert!((edp - passive).abs() < 1e-9, "{model}: EDP {edp} vs EDPVR(EDV) {passive}");
        }
    }
}

#[test]
fn numbers_have_sensible_digits_and_no_minus_zero() {
    let mut app = app("six");
    app.apply(None, Command::PinBaseline);
    let r = rows(&app, PressureUnit::Mmhg);
    for x in &r {
        let text = x.text();
        let digits = text.chars().filter(char::is_ascii_digit).count();
        assert!(digits <= 5, "{}: {text}", x.label);
        assert!(!x.delta_text().contains("-0 ") && !x.delta_text().contains("-0.0"), "{}", x.delta_text());
    }
    let ef = row(&r, "ef");
    assert_eq!(ef.delta_text(), "Δ 0 pts", "Δ EF in points");
    assert!(!row(&r, "sbp_mmhg").text().contains('.'), "SBP in whole mmHg: {}", row(&r, "sbp_mmhg").text());
    assert_eq!(haemolab::app::state::readouts::fmt(Some(-0.00001)), "0");
    // EF rises by points, not percent.
    let ees = app.core.borrow().param("lv.ees").unwrap();
    app.apply(None, Command::SetParam { path: "lv.ees".into(), value: 2.0 * ees });
    app.settings.playing = true;
    app.settings.speed = 10.0;
    for _ in 0..6 {
        app.tick(0.1);
    }
    let r = rows(&app, PressureUnit::Mmhg);
    let ef = row(&r, "ef");
    assert!(ef.delta_text().ends_with(" pts") && ef.percent.is_none(), "{}", ef.delta_text());
}

#[test]
fn the_kpa_toggle_switches_every_unit() {
    let mut app = app("six");
    app.apply(None, Command::SetPressureUnit(PressureUnit::Kpa));
    for r in rows(&app, PressureUnit::Kpa) {
        assert!(!r.unit.contains("mmHg"), "{}: {}", r.label, r.unit);
    }
    let sw = row(&rows(&app, PressureUnit::Kpa), "stroke_work_mmhg_ml").clone();
    let sw_mmhg = row(&rows(&app, PressureUnit::Mmhg), "stroke_work_mmhg_ml").value.unwrap();
    assert_eq!(sw.unit, "mJ");
    assert!((sw.value.unwrap() - sw_mmhg * 0.133_322).abs() < 1e-6 * sw_mmhg);
    // The sliders' labels and values too.
    let mut harness =
        Harness::builder().with_size([1600.0, 3000.0]).build_ui_state(|ui, app: &mut HaemoApp| app.draw(ui), app);
    harness.run_steps(2);
    assert!(harness.query_all_by_label_contains("Ees (contractility) [kPa/ml]").next().is_some());
    assert!(harness.query_all_by_label_contains("Compliance [ml/kPa]").next().is_some());
    assert!(harness.query_all_by_label_contains("[mmHg").next().is_none(), "no slider left in mmHg");
}

#[test]
fn the_test_beds_are_not_healthy_patients() {
    for model in ["single-passive", "single-inertia", "single-active"] {
        let app = app(model);
        let r = rows(&app, PressureUnit::Mmhg);
        assert!(r.iter().all(|x| !["co_l_min", "sv_ml", "ef", "sbp_mmhg"].contains(&x.key)), "{model}: {r:?}");
        assert!(r.iter().any(|x| x.key == "c_p_mean_mmhg" && x.value.is_some()), "{model}");
        let mut harness = common::frame_harness(app, [1600.0, 1000.0]);
        harness.run_steps(2);
        assert!(harness.query_all_by_label("Healthy").next().is_none(), "{model}: not labelled Healthy");
        assert!(harness.query_all_by_label_contains("Test case").next().is_some(), "{model}");
    }
}

#[test]
fn right_heart_models_show_the_right_heart() {
    let mut app = app("six");
    let blocks = readout_blocks(&app.core.borrow(), None, PressureUnit::Mmhg);
    let titles: Vec<&str> = blocks.iter().map(|(t, _)| *t).collect();
    assert_eq!(titles, ["Left heart", "Right heart and lungs"]);
    app.apply(None, Command::SetScenario("pulmonary-hypertension".into()));
    assert_eq!(app.settings.wiggers, Heart::Right, "a right-heart scenario opens the right heart's Wiggers");
    let r = rows(&app, PressureUnit::Mmhg);
    let pa_sys = row(&r, "rv_sbp_mmhg").value.unwrap();
    assert!(pa_sys > 35.0, "PH: PA systolic {pa_sys}");
    for key in ["rv_p_max_mmhg", "rv_ef", "rv_dbp_mmhg", "rv_map_mmhg", "cvp_mmhg", "pawp_mmhg", "rv_edp_mmhg"] {
        assert!(row(&r, key).value.is_some(), "{key}");
    }
    // PA mean between diastolic and systolic; wedge below PA diastolic.
    let (mean, dia) = (row(&r, "rv_map_mmhg").value.unwrap(), row(&r, "rv_dbp_mmhg").value.unwrap());
    assert!(dia < mean && mean < pa_sys);
    assert!(row(&r, "pawp_mmhg").value.unwrap() < dia);
    // The right heart's traces are drawn; a left-heart scenario goes back.
    let mut harness = common::frame_harness(app, [1600.0, 1000.0]);
    harness.run_steps(2);
    assert!(harness.query_all_by_label("Right heart").next().is_some());
    harness.state_mut().apply(None, Command::SetScenario("aortic-stenosis".into()));
    assert_eq!(harness.state().settings.wiggers, Heart::Left);
    // Three has no right heart: no block.
    let three = common::app("three");
    assert_eq!(readout_blocks(&three.core.borrow(), None, PressureUnit::Mmhg).len(), 1);
}

#[test]
fn menus_list_models_and_scenarios_with_summaries() {
    let app = app("smith");
    let mut harness = common::frame_harness(app, [1600.0, 1000.0]);
    harness.run_steps(1);
    harness.get_by_label("scenario").click();
    harness.run_steps(2);
    // Every group smith has a scenario in (the reflex's are ursino's alone).
    for group in
        presets::SCENARIO_GROUPS.iter().filter(|g| presets::scenarios_for("smith").iter().any(|s| s.group == **g))
    {
        assert!(harness.query_all_by_label(group).next().is_some(), "group heading {group}");
    }
    assert!(harness.query_all_by_label_contains("Aortic insufficiency (thesis, k = 20)").next().is_some());
    assert!(harness.query_all_by_label_contains("Narrow aortic valve").next().is_some(), "summaries shown");
}

/// The sizes a lecture meets: projectors and laptops.
const SIZES: [[f32; 2]; 4] = [[1280.0, 720.0], [1366.0, 768.0], [1920.0, 1080.0], [1400.0, 900.0]];

/// A harness that runs the app's frame as eframe does: style (presenter zoom), draw, apply.
fn styled_harness(app: HaemoApp, size: [f32; 2]) -> Harness<'static, HaemoApp> {
    Harness::builder().with_size(size).build_ui_state(
        |ui, app: &mut HaemoApp| {
            app.apply_style(ui.ctx());
            app.draw(ui);
            let ctx = ui.ctx().clone();
            app.apply_queued(Some(&ctx));
        },
        app,
    )
}

/// Every text and control lies inside the panel holding its centre, horizontally.
fn nothing_spills(harness: &Harness<'_, HaemoApp>, what: &str) {
    let panels = harness.state().layout.panels.clone();
    assert!(panels.len() >= 3, "{what}: panels {panels:?}");
    let screen = harness.ctx.content_rect();
    for node in harness.query_all_by(|_| true) {
        let ak = node.accesskit_node();
        let Some(b) = ak.bounding_box() else { continue };
        // AccessKit bounds are in pixels, the panels in points (presenter mode zooms).
        let ppp = harness.ctx.pixels_per_point();
        let (min, max) = (egui::pos2(b.x0 as f32, b.y0 as f32), egui::pos2(b.x1 as f32, b.y1 as f32));
        let rect = egui::Rect::from_min_max(min / ppp, max / ppp);
        let label = ak.label().unwrap_or_default();
        // A panel's resize handle straddles its edge by design.
        if !rect.is_finite() || rect.width() <= 0.0 || label.is_empty() || label == "Resize panel" {
            continue;
        }
        let centre = rect.center();
        let Some((name, panel)) = panels.iter().find(|(_, p)| p.contains(centre)) else { continue };
        // Vertical overflow scrolls; horizontal overflow clips a label.
        assert!(
            rect.left() >= panel.left() - 1.0 && rect.right() <= panel.right() + 1.0,
            "{what}: {label:?} ({:?}) {rect:?} spills out of {name} {panel:?}",
            ak.role()
        );
        assert!(rect.right() <= screen.right() + 1.0, "{what}: {label:?} off screen");
    }
}

#[test]
fn layouts_fit_every_projector_size_mode_and_theme() {
    for model in ["smith", "three"] {
        for size in SIZES {
            for presenter in [false, true] {
                for baseline in [false, true] {
                    for dark in [false, true] {
                        let mut app = app(model);
                        app.settings.presenter = presenter;
                        app.settings.dark = dark;
                        if baseline {
                            app.apply(None, Command::PinBaseline);
                        }
                        let what = format!("{model} {size:?} presenter {presenter} baseline {baseline} dark {dark}");
                        let mut harness = styled_harness(app, size);
                        harness.run_steps(3);
                        nothing_spills(&harness, &what);
                        let layout = harness.state().layout.clone();
                        if size == [1280.0, 720.0] {
                            println!("{what}: {layout:?}");
                        }
                        assert!(
                            layout.wiggers_heights.iter().all(|&h| h >= MIN_WIGGERS_PLOT_PT),
                            "{what}: Wiggers plots {:?}",
                            layout.wiggers_heights
                        );
                        if presenter {
                            // Text ≥ 18 pixels: the smallest style × the zoom.
                            let ctx = &harness.ctx;
                            let smallest =
                                ctx.global_style().text_styles.values().map(|f| f.size).fold(f32::MAX, f32::min);
                            let px = smallest * ctx.zoom_factor();
                            assert!(px >= 18.0, "{what}: smallest text {px} px");
                        }
                    }
                }
            }
        }
    }
}

/// (model, scenario, parameters changed) of a typical link.
type LinkCase = (&'static str, &'static str, &'static [(&'static str, f64)]);

#[test]
fn compact_links_are_short_keep_the_scenario_and_old_links_still_work() {
    let base = "https://haemolab.example.org/";
    let mut lengths = Vec::new();
    let cases: [LinkCase; 4] = [
        ("three", "healthy", &[]),
        ("six", "aortic-stenosis", &[("heart_rate", 95.0)]),
        ("smith", "pulmonary-hypertension", &[("pul.resistance", 0.3), ("rv.ees", 0.45)]),
        ("smith-2004", "hfref", &[("lv.ees", 1.234_567_890_123), ("heart_rate", 100.0), ("sys.resistance", 1.1)]),
    ];
    for (model, scenario, params) in cases {
        let mut a = app(model);
        a.apply(None, Command::SetScenario(scenario.into()));
        for (path, value) in params {
            a.apply(None, Command::SetParam { path: (*path).into(), value: *value });
        }
        a.apply(None, Command::CopyLink);
        let fragment = a.last_link.clone().unwrap();
        let link = format!("{base}{fragment}");
        println!("link {} characters: {link}", link.len());
        lengths.push(link.len());
        assert!(link.len() < 300, "{link}");
        // Opening it elsewhere: the same scenario (title and texts kept), the same values.
        let mut b = app("three");
        b.load_link(&link);
        let core = b.core.borrow();
        assert_eq!((core.model.as_str(), core.scenario.as_str()), (model, scenario), "{link}");
        assert!(!core.status.as_ref().is_some_and(|s| s.error), "{:?}", core.status);
        for (path, value) in params {
            assert_eq!(core.param(path), Some(*value), "{path}");
        }
        assert_eq!(core.sim.network().netlist(), a.core.borrow().sim.network().netlist(), "{link}: exactly");
    }
    println!("compact link lengths (with a {}-character page address): {lengths:?}", base.len());
    // An old long link (the whole netlist) still opens, as a custom scenario.
    let mut a = app("six");
    a.apply(None, Command::SetParam { path: "lv.ees".into(), value: 1.5 });
    let netlist = a.core.borrow().sim.network().netlist().clone();
    let old = format!("{base}{}", fragment_for(&netlist));
    println!("the same scenario as an old link: {} characters", old.len());
    let mut b = app("three");
    b.load_link(&old);
    assert_eq!(b.core.borrow().scenario, CUSTOM);
    assert_eq!(b.core.borrow().sim.network().netlist(), &netlist);
    // A damaged one says so in plain words and changes nothing.
    let cut = &old[..old.len() / 2];
    b.load_link(cut);
    let status = b.core.borrow().status.clone().unwrap();
    assert!(status.error && status.text.contains("cut off"), "{status:?}");
    assert!(!status.text.contains("line") && !status.text.contains("column"), "{status:?}");
    assert_eq!(b.core.borrow().sim.network().netlist(), &netlist);
}

#[test]
fn valve_gradients_are_read_out_where_a_valve_narrows() {
    // Severe aortic stenosis and mitral stenosis on ursino: the clinical
    // gradients are in the table; a healthy valve's few mmHg are not.
    let mut app = app("ursino");
    let r = rows(&app, PressureUnit::Mmhg);
    assert!(!r.iter().any(|x| x.key.contains("_gradient_")), "healthy: {r:?}");
    app.apply(None, Command::SetScenario("aortic-stenosis".into()));
    let r = rows(&app, PressureUnit::Mmhg);
    let mean = row(&r, "av_gradient_mean_mmhg").value.unwrap();
    let peak = row(&r, "av_gradient_peak_mmhg").value.unwrap();
    assert!(mean >= 40.0 && peak >= 64.0 && peak > mean, "severe AS: peak {peak}, mean {mean}");
    app.apply(None, Command::SetScenario("mitral-stenosis".into()));
    let r = rows(&app, PressureUnit::Mmhg);
    assert!(row(&r, "mv_gradient_mean_mmhg").value.unwrap() >= 10.0, "{r:?}");
    assert!(!r.iter().any(|x| x.key.starts_with("av_gradient")), "MS: no aortic gradient row");
}

#[test]
fn read_outs_outside_the_resting_adult_range_are_marked() {
    // Smith 2004 as published: EDP ≈ −0.2 mmHg, below the resting 5–12.
    let app = app("smith");
    let r = rows(&app, PressureUnit::Mmhg);
    let edp = row(&r, "edp_mmhg");
    assert_eq!(edp.flag(), "L", "{edp:?}");
    assert_eq!(edp.range_note().as_deref(), Some("below the resting adult range 5–12 mmHg"));
    assert!(edp.display_text().ends_with(" L"));
    let sbp = row(&r, "sbp_mmhg");
    assert_eq!(sbp.flag(), "", "{sbp:?}");
    assert_eq!(sbp.range_note(), None);
    // In kPa the range is converted too (5–12 mmHg = 0.667–1.60 kPa).
    let r = rows(&app, PressureUnit::Kpa);
    let (lo, hi) = row(&r, "edp_mmhg").resting.unwrap();
    assert!((lo - 0.6666).abs() < 1e-3 && (hi - 1.5999).abs() < 1e-3, "{lo} {hi}");
    assert_eq!(row(&r, "edp_mmhg").flag(), "L");
    // A percentage's range is in % like its value (55–70 %).
    let ef = row(&r, "ef");
    let (lo, hi) = ef.resting.unwrap();
    assert!((lo - 55.0).abs() < 1e-9 && (hi - 70.0).abs() < 1e-9, "{lo} {hi}");
    // Compared as shown: 80.04 bpm reads "80" and is not above 60–80; 80.6 reads "81".
    let hr = Readout { value: Some(80.04), ..row(&r, "hr_bpm").clone() };
    assert_eq!(hr.flag(), "");
    let hr = Readout { value: Some(80.6), ..hr };
    assert_eq!(hr.flag(), "H");
    // The marks, the key below the table and the teaching-circuit note are on screen.
    let mut harness = common::frame_harness(app, [1600.0, 1000.0]);
    harness.run_steps(2);
    assert!(harness.query_all_by_label_contains(" mmHg L").next().is_some());
    assert!(harness.query_all_by_label_contains("above / below a resting adult's range").next().is_some());
    assert!(harness.query_all_by_label_contains("teaching circuit").next().is_some());
}

#[test]
fn each_disease_is_marked_where_it_leaves_the_resting_range() {
    // The defining read-outs of CLINICAL.md's disease ranges, on the physiological adult.
    let cases: [(&str, &[(&str, &str)]); 4] = [
        ("hfref", &[("ef", "L"), ("edv_ml", "H"), ("edp_mmhg", "H")]),
        ("hypertension", &[("sbp_mmhg", "H"), ("dbp_mmhg", "H")]),
        ("haemorrhage-class-iii", &[("hr_bpm", "H"), ("sbp_mmhg", "L")]),
        ("pulmonary-hypertension", &[("rv_map_mmhg", "H")]),
    ];
    for (scenario, marks) in cases {
        let mut app = app("ursino");
        app.apply(None, Command::SetScenario(scenario.into()));
        assert_eq!(app.core.borrow().scenario, scenario);
        let r = rows(&app, PressureUnit::Mmhg);
        for &(key, flag) in marks {
            let x = row(&r, key);
            assert_eq!(x.flag(), flag, "{scenario}: {key} {}", x.display_text());
        }
    }
}
