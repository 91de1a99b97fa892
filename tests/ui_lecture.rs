//! Lecture-readiness: read-outs that are always true, the right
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
        common::builder().with_size([1600.0, 3000.0]).build_ui_state(|ui, app: &mut HaemoApp| app.draw(ui), app);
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
    common::builder().with_size(size).build_ui_state(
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
/// What spills out of the panel holding its centre, horizontally (every text and control).
fn spills(harness: &Harness<'_, HaemoApp>, what: &str) -> Vec<String> {
    let mut out = Vec::new();
    let panels = harness.state().layout.panels.clone();
    if panels.len() < 3 {
        out.push(format!("{what}: panels {panels:?}"));
    }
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
        // The help window lies over the panels: what is under it may be a
        // panel's (checked against that panel) or the window's own (inside it).
        let help = harness.state().layout.help.filter(|h| h.contains(centre));
        let inside_help = help.is_some_and(|h| rect.left() >= h.left() - 1.0 && rect.right() <= h.right() + 1.0);
        let Some((name, panel)) = panels.iter().find(|(_, p)| p.contains(centre)) else { continue };
        if inside_help {
            continue;
        }
        // Vertical overflow scrolls; horizontal overflow clips a label.
        if !(rect.left() >= panel.left() - 1.0 && rect.right() <= panel.right() + 1.0) {
            out.push(format!("{what}: {label:?} ({:?}) {rect:?} spills out of {name} {panel:?}", ak.role()));
        }
        if rect.right() > screen.right() + 1.0 {
            out.push(format!("{what}: {label:?} off screen"));
        }
    }
    out
}

/// Every built-in model, from the model menu's own list: a model added to
/// the presets is covered without touching this file.
fn every_model() -> Vec<&'static str> {
    presets::model_menu().into_iter().map(|e| e.name).collect()
}

/// Pins the baseline, then makes a real change and runs three beats, so
/// every Δ is populated (a zero Δ is narrower than a real one).
fn pin_then_change(app: &mut HaemoApp) {
    app.apply(None, Command::PinBaseline);
    let (path, value) = {
        let core = app.core.borrow();
        let path = ["stressed_volume", "blood.total_volume", "lv.ees"]
            .into_iter()
            .find(|p| core.param(p).is_some())
            .map(str::to_string)
            .or_else(|| core.sim.network().params().into_iter().find(|p| p.value > 0.0).map(|p| p.path));
        let path = path.unwrap_or_else(|| panic!("{}: no parameter to change", core.model));
        let value = core.param(&path).unwrap() * 1.25;
        (path, value)
    };
    app.apply(None, Command::SetParam { path, value });
    for _ in 0..3 {
        app.apply(None, Command::StepBeat);
    }
}

/// The rectangle of a node in points (AccessKit bounds are pixels; presenter mode zooms).
fn node_rect(harness: &Harness<'_, HaemoApp>, node: &egui_kittest::Node<'_>) -> Option<egui::Rect> {
    let b = node.accesskit_node().bounding_box()?;
    let ppp = harness.ctx.pixels_per_point();
    let rect = egui::Rect::from_min_max(egui::pos2(b.x0 as f32, b.y0 as f32), egui::pos2(b.x1 as f32, b.y1 as f32));
    Some(egui::Rect::from_min_max(rect.min / ppp, rect.max / ppp))
}

/// The right heart's read-outs a lecturer points at: on screen in the
/// read-outs panel, without scrolling.
const RIGHT_HEART_ON_SCREEN: [&str; 3] = ["PA", "CVP", "Wedge / LA"];

#[test]
fn layouts_fit_every_model_size_mode_and_theme_with_a_real_delta() {
    let mut heights = Vec::new();
    // Every failure of every layout, reported together (one layout's first
    // failure would hide what the others do).
    let mut failures: Vec<String> = Vec::new();
    macro_rules! check {
        ($ok:expr, $($msg:tt)+) => {
            let ok: bool = $ok;
            if !ok {
                failures.push(format!($($msg)+));
            }
        };
    }
    for model in every_model() {
        let mut app = app(model);
        pin_then_change(&mut app);
        let deltas = rows(&app, PressureUnit::Mmhg)
            .iter()
            .filter(|r| r.delta_text().chars().any(|c| matches!(c, '1'..='9')))
            .count();
        let right_heart = app.core.borrow().metrics().contains_key("rv_sv_ml");
        let test_bed = app.core.borrow().sim.network().netlist().is_numerical_test();
        check!(deltas > 0 || test_bed, "{model}: the change moved no read-out");
        let mut app = Some(app);
        for size in SIZES {
            for presenter in [false, true] {
                for dark in [false, true] {
                    let what = format!("{model} {size:?} presenter {presenter} dark {dark}");
                    // A fresh window of this size for the app as it is (Δ kept):
                    // one frame in the other theme, so the app styles the new
                    // context (it restyles only on a change), then this one.
                    let mut state = app.take().unwrap();
                    state.settings.presenter = presenter;
                    state.settings.dark = !dark;
                    state.settings.show_help = false;
                    let mut harness = styled_harness(state, size);
                    harness.run_steps(1);
                    harness.state_mut().settings.dark = dark;
                    harness.run_steps(3);
                    failures.extend(spills(&harness, &what).into_iter().take(2));
                    let layout = harness.state().layout.clone();
                    heights.push((what.clone(), layout.wiggers_heights.first().copied()));
                    // No key over a plot or its axis labels.
                    for key in &layout.key_rects {
                        for plot in &layout.plot_rects {
                            // The plot's area with its axes: the y axis's labels
                            // at its left, the x axis's below.
                            let axes = egui::Rect::from_min_max(
                                plot.min - egui::vec2(56.0, 0.0),
                                plot.max + egui::vec2(0.0, 36.0),
                            );
                            let overlap = key.intersect(axes);
                            check!(
                                overlap.width() <= 1.0 || overlap.height() <= 1.0,
                                "{what}: a key {key:?} over a plot {plot:?}"
                            );
                        }
                    }
                    // The status message never runs under the timing.
                    let (message, timing) = layout.status.unwrap_or((egui::Rect::NOTHING, egui::Rect::NOTHING));
                    let overlap = message.intersect(timing);
                    check!(
                        overlap.width() <= 0.0 || overlap.height() <= 0.0,
                        "{what}: status {message:?} under {timing:?}"
                    );
                    check!(
                        layout.wiggers_heights.iter().all(|&h| h >= MIN_WIGGERS_PLOT_PT),
                        "{what}: Wiggers plots {:?} (panels {:?}, keys {:?}, plots {:?})",
                        layout.wiggers_heights,
                        layout.panels,
                        layout.key_rects,
                        layout.plot_rects
                    );
                    if presenter {
                        // Text ≥ 18 pixels: the smallest style × the zoom.
                        let ctx = &harness.ctx;
                        let smallest = ctx.global_style().text_styles.values().map(|f| f.size).fold(f32::MAX, f32::min);
                        let px = smallest * ctx.zoom_factor();
                        check!(px >= 18.0, "{what}: smallest text {px} px");
                    }
                    // The right heart's read-outs on screen at the smallest size, no scrolling.
                    let readouts = layout.panels.iter().find(|(n, _)| *n == "readouts").map(|p| p.1);
                    if right_heart
                        && size == SIZES[0]
                        && let Some(panel) = readouts
                    {
                        for label in RIGHT_HEART_ON_SCREEN {
                            let Some(node) = harness.query_by_label(label) else {
                                failures.push(format!("{what}: no {label}"));
                                continue;
                            };
                            let rect = node_rect(&harness, &node).unwrap();
                            check!(
                                rect.bottom() <= panel.bottom() + 1.0 && rect.top() >= panel.top(),
                                "{what}: {label} at {rect:?}, below the read-outs panel {panel:?} (Δ below the values: {}, needs {})",
                                layout.readouts_two_line,
                                layout.readouts_needed
                            );
                        }
                    }
                    // No heading cut short: a collapsing header's text fits its row.
                    for node in harness.query_all_by_label_contains("Gains") {
                        let label = node.accesskit_node().label().unwrap_or_default();
                        let rect = node_rect(&harness, &node).unwrap();
                        let font = egui::TextStyle::Button.resolve(&harness.ctx.global_style());
                        let text = harness
                            .ctx
                            .fonts_mut(|f| f.layout_no_wrap(label.clone(), font, egui::Color32::WHITE).size().x);
                        check!(text <= rect.width(), "{what}: {label:?} ({text} points) cut to {rect:?}");
                    }
                    // Help opens where it is seen, and its text fits.
                    if !dark {
                        harness.state_mut().settings.show_help = true;
                        harness.run_steps(3);
                        let what = format!("{what} with help");
                        failures.extend(spills(&harness, &what).into_iter().take(2));
                        let screen = harness.ctx.content_rect();
                        let help = harness.state().layout.help.unwrap();
                        check!(screen.contains_rect(help), "{what}: the help window {help:?} off screen {screen:?}");
                        for label in ["Keyboard", "play / pause", "presenter mode (large)"] {
                            let Some(node) = harness.query_by_label(label) else {
                                failures.push(format!("{what}: help has no {label:?}"));
                                continue;
                            };
                            let rect = node_rect(&harness, &node).unwrap();
                            check!(
                                help.contains_rect(rect),
                                "{what}: help's {label:?} at {rect:?}, outside its window {help:?}"
                            );
                        }
                    }
                    app = Some(harness.into_state());
                }
            }
        }
        println!("{model}: Wiggers pressure plot heights [points]:");
        for (what, h) in heights.drain(..) {
            println!("  {what}: {h:?}");
        }
    }
    for f in &failures {
        println!("FAIL {f}");
    }
    assert!(failures.is_empty(), "{} layout failures (listed above)", failures.len());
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
    // The defining read-outs of the disease ranges in docs/scenarios.md, on the physiological adult.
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

#[test]
fn a_state_beyond_physiology_is_marked_and_never_shown_as_a_patient() {
    use haemolab::app::state::readouts::{BEYOND_FLAG, BEYOND_PHYSIOLOGY, beyond_physiology};
    use haemolab::app::view::widgets::param_rows;
    for model in ["three", "six"] {
        let mut app = app(model);
        let max = param_rows(&app.core.borrow()).into_iter().find(|r| r.desc.path == "stressed_volume").unwrap().max;
        app.apply(None, Command::SetParam { path: "stressed_volume".into(), value: max });
        app.settings.playing = true;
        app.settings.speed = 10.0;
        for _ in 0..30 {
            app.tick(0.1);
        }
        let core = app.core.borrow();
        let metrics = core.metrics();
        let status = core.status.clone();
        drop(core);
        let r = rows(&app, PressureUnit::Mmhg);
        let beyond = beyond_physiology(&metrics);
        println!("{model} at {max} ml: status {status:?}; beyond {beyond:?}");
        for x in &r {
            let limit = BEYOND_PHYSIOLOGY.iter().find(|(k, _)| *k == x.key).map(|l| l.1);
            if let (Some(v), Some(limit)) = (x.value, limit) {
                assert_eq!(v > limit, x.flag() == BEYOND_FLAG, "{model}: {} {}", x.label, x.display_text());
            }
        }
        // A beat on screen is a beat: its stroke volume within its ventricle,
        // its stroke work not negative (the unstable beat's were not).
        let sv = row(&r, "sv_ml").value.unwrap();
        assert!(sv <= row(&r, "edv_ml").value.unwrap() + 1e-6, "{model}: {r:?}");
        assert!(row(&r, "stroke_work_mmhg_ml").value.unwrap() >= 0.0, "{model}: {r:?}");
        // The status line and the read-outs say so.
        let mut harness = common::frame_harness(app, [1600.0, 1000.0]);
        harness.run_steps(2);
        let marked = harness.query_all_by_label_contains("Beyond physiology").count();
        assert_eq!(marked > 0, !beyond.is_empty(), "{model}: {beyond:?}");
        if !beyond.is_empty() {
            assert!(marked >= 2, "{model}: the status line and the read-outs both say it");
        }
    }
    // A patient is never marked.
    let app = app("ursino");
    assert!(beyond_physiology(&app.core.borrow().metrics()).is_empty());
}

#[test]
fn the_default_model_opens_without_effector_noise() {
    // A fresh open: the reflex moved its effectors, the user changed nothing.
    let mut app = app("ursino");
    assert_eq!(app.core.borrow().overrides(), vec![], "no parameter changed on a fresh open");
    app.apply(None, Command::OpenCompare);
    let a = app.compare.as_ref().unwrap().a.clone();
    assert!(!a.description.contains("parameter"), "{}: {}", a.title, a.description);
    // The link names the scenario and nothing else (no 16-digit effector values).
    app.apply(None, Command::CloseCompare);
    app.apply(None, Command::CopyLink);
    let link = app.last_link.clone().unwrap();
    println!("ursino's link on a fresh open: {} characters: {link}", link.len());
    assert!(link.len() < 40 && !link.contains("p="), "{link}");
    // Frozen, the reflex's targets are settings (where it froze them, or as
    // set by hand), in six digits.
    app.apply(None, Command::SetParam { path: "baroreflex.enabled".into(), value: 0.0 });
    app.apply(None, Command::SetParam { path: "lv.ees".into(), value: 2.512_345_678 });
    let changed = app.core.borrow().changed_params();
    assert!(changed.contains(&("baroreflex.enabled".to_string(), 0.0)), "{changed:?}");
    assert!(changed.contains(&("lv.ees".to_string(), 2.512_35)), "{changed:?}");
    app.apply(None, Command::CopyLink);
    let link = app.last_link.clone().unwrap();
    println!("ursino frozen, Emax set: {} characters: {link}", link.len());
    assert!(link.len() < 200, "{link}");
    for (path, value) in &changed {
        let digits = format!("{value}").chars().filter(char::is_ascii_digit).count();
        assert!(digits <= 6, "{path}: {value}");
    }
}

#[test]
fn small_things_a_lecturer_meets() {
    // Esc while Compare computes: the comparison and its "computing…" go.
    let mut app = app("six");
    app.apply(None, Command::OpenCompare);
    assert!(app.core.borrow().status.as_ref().is_some_and(|s| s.text.contains("computing")));
    app.apply(None, Command::CloseCompare);
    assert!(app.core.borrow().status.as_ref().is_none_or(|s| !s.text.contains("computing")));
    // The comparison table has the right heart (PA, CVP, wedge).
    app.apply(None, Command::OpenCompare);
    app.compare.as_mut().unwrap().finish();
    let keys: Vec<&str> = app.compare.as_ref().unwrap().rows(PressureUnit::Mmhg).iter().map(|r| r.key).collect();
    for key in ["rv_sbp_mmhg", "rv_map_mmhg", "cvp_mmhg", "pawp_mmhg"] {
        assert!(keys.contains(&key), "{key}: {keys:?}");
    }
    // Typed "inf" is refused in words, the value kept.
    let before = app.core.borrow().param("lv.ees");
    let e = app.core.borrow_mut().set_param("lv.ees", f64::INFINITY).unwrap_err();
    assert!(e.contains("finite number") && !e.contains("got inf"), "{e}");
    assert_eq!(app.core.borrow().param("lv.ees"), before);
    // MAP's mark alike in mmHg and kPa, at the range's edge (100.4 mmHg reads 100).
    let r = rows(&app, PressureUnit::Mmhg);
    let map = row(&r, "map_mmhg").clone();
    let mmhg = Readout { value: Some(100.4), ..map };
    let kpa_row = row(&rows(&app, PressureUnit::Kpa), "map_mmhg").clone();
    let kpa = Readout { value: Some(haemolab::sim::units::mmhg_to_kpa(100.4)), ..kpa_row };
    assert_eq!((mmhg.flag(), kpa.flag()), ("", ""), "{mmhg:?} {kpa:?}");
    let kpa = Readout { value: Some(haemolab::sim::units::mmhg_to_kpa(100.6)), ..kpa };
    assert_eq!(kpa.flag(), "H");
    // The reflex's heart rate: greyed, the beat's rate (not the step's).
    let ursino = common::app("ursino");
    let rows = haemolab::app::view::widgets::param_rows(&ursino.core.borrow());
    let hr = rows.iter().find(|r| r.desc.path == "heart_rate").unwrap();
    let beat = ursino.core.borrow().sim.last_beat().unwrap().heart_rate_bpm();
    assert_eq!(hr.controlled, Some(beat));
}
