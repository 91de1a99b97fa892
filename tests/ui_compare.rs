//! The two-scenario comparison: the table against direct
//! simulations, the CSV export, the PNG encoder, model switches, and the
//! view drawn with egui_kittest.
#![cfg(all(feature = "gui", not(target_arch = "wasm32")))]
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::collections::BTreeMap;

use egui_kittest::kittest::Queryable;
use haemolab::app::HaemoApp;
use haemolab::app::commands::Command;
use haemolab::app::state::compare::{Choice, Side};
use haemolab::app::state::core::DT;
use haemolab::app::state::readouts::{Readout, fmt};
use haemolab::app::state::settings::PressureUnit;
use haemolab::app::state::share::encode_png;
use haemolab::sim::beat::STEADY_STATE_TOLERANCE;
use haemolab::sim::{Scheme, SettleMethod, Simulation, presets};

mod common;
use common::app;

/// Opens the comparison and sets A and B, then computes both to the end.
fn compare(app: &mut HaemoApp, a: Choice, b: Choice) {
    app.apply(None, Command::OpenCompare);
    app.apply(None, Command::SetCompareChoice { side: Side::A, choice: a });
    app.apply(None, Command::SetCompareChoice { side: Side::B, choice: b });
    app.compare.as_mut().unwrap().finish();
}

/// Ticks frames until the comparison is done; how many (fewer than `most`).
fn frames_until_done(app: &mut HaemoApp, most: u32) -> u32 {
    let mut frames = 0;
    while app.compare_busy() {
        app.tick(0.0);
        frames += 1;
        assert!(frames < most, "finishes within {most} frames");
    }
    frames
}

fn scenario(name: &str) -> Choice {
    Choice::Scenario(name.into())
}

/// What the CLI does: a fresh simulation run to the periodic steady state.
fn steady_metrics(model: &str, scenario: &str) -> BTreeMap<String, Option<f64>> {
    let netlist = presets::model_with_scenario(model, Some(scenario)).unwrap();
    let mut sim = Simulation::new(netlist, Scheme::GaussSeidel, DT).unwrap();
    let report = sim.reach_steady_state(SettleMethod::Shooting, 500, STEADY_STATE_TOLERANCE).unwrap();
    assert!(report.converged, "{model}/{scenario} settles");
    assert!(sim.is_steady(STEADY_STATE_TOLERANCE), "{model}/{scenario} settles");
    sim.last_beat().unwrap().metrics(sim.network())
}

fn row<'a>(rows: &'a [Readout], key: &str) -> &'a Readout {
    rows.iter().find(|r| r.key == key).unwrap_or_else(|| panic!("no row {key}"))
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1.0)
}

#[test]
fn healthy_vs_aortic_stenosis_matches_direct_simulations() {
    let mut app = app("three");
    compare(&mut app, scenario(presets::HEALTHY), scenario("aortic-stenosis"));
    let c = app.compare.as_ref().unwrap();
    assert!(!c.busy());
    assert_eq!(c.a.title, "Healthy");
    assert!(c.b.title.to_lowercase().contains("stenosis"), "{}", c.b.title);
    assert!(!c.b.description.is_empty(), "B shows its scenario's description");
    let rows = c.rows(PressureUnit::Mmhg);
    assert!(rows.len() >= 14, "the main panel's read-outs and LV peak: {}", rows.len());

    let healthy = steady_metrics("three", presets::HEALTHY);
    let stenosis = steady_metrics("three", "aortic-stenosis");
    // The aortic valve's resistance raises the LV's systolic pressure.
    let lv_peak_a = c.a.result().unwrap().metrics["lv_p_max_mmhg"].unwrap();
    let lv_peak_b = c.b.result().unwrap().metrics["lv_p_max_mmhg"].unwrap();
    assert!(lv_peak_b > lv_peak_a + 5.0, "LV systolic pressure {lv_peak_a} → {lv_peak_b}");
    assert!(close(lv_peak_a, healthy["lv_p_max_mmhg"].unwrap()));
    assert!(close(lv_peak_b, stenosis["lv_p_max_mmhg"].unwrap()));

    for r in &rows {
        let want_a = healthy.get(r.key).copied().flatten();
        let want_b = stenosis.get(r.key).copied().flatten();
        let scale = if r.unit == "%" { 100.0 } else { 1.0 };
        match (r.baseline, want_a) {
            (Some(got), Some(want)) => assert!(close(got, want * scale), "A {}: {got} vs {want}", r.key),
            (None, None) => {}
            other => panic!("A {}: {other:?}", r.key),
        }
        match (r.value, want_b) {
            (Some(got), Some(want)) => assert!(close(got, want * scale), "B {}: {got} vs {want}", r.key),
            (None, None) => {}
            other => panic!("B {}: {other:?}", r.key),
        }
        if let (Some(a), Some(b), Some(d)) = (r.baseline, r.value, r.delta) {
            assert!(close(d, b - a), "Δ {} = B − A", r.key);
            // A percentage's Δ is in points, with no relative change.
            match r.percent {
                Some(p) => assert!(close(p, 100.0 * (b - a) / a.abs()), "Δ % {}", r.key),
                None => assert!(r.points, "Δ % {}", r.key),
            }
        }
    }
    // Directions a cardiologist expects from aortic stenosis at fixed contractility.
    assert!(row(&rows, "esv_ml").delta.unwrap() > 0.0, "ESV rises");
    assert!(row(&rows, "sv_ml").delta.unwrap() < 0.0, "SV falls");
    // Loops and traces: one closed beat each, LV only on `three`.
    let (a, b) = (c.a.result().unwrap(), c.b.result().unwrap());
    assert_eq!(a.pv.len(), 1);
    assert_eq!(a.pressures.iter().map(|c| c.label.as_str()).collect::<Vec<_>>().len(), 2);
    let period = 60.0 / a.metrics["hr_bpm"].unwrap();
    let t_end = a.pressures[0].points.last().unwrap().x;
    assert!((t_end - period).abs() < 2e-3, "one beat: {t_end} s of {period} s");
    let first = a.pv[0].points.first().unwrap();
    let last = a.pv[0].points.last().unwrap();
    assert!((first.x - last.x).abs() < 0.05 && (first.y - last.y).abs() < 0.05, "loop closes");
    let peak_drawn = b.pressures[1].points.iter().map(|p| p.y).fold(f64::MIN, f64::max);
    assert!((peak_drawn - lv_peak_b).abs() < 0.5, "the drawn LV trace peaks at the tabulated peak");
}

#[test]
fn systolic_pressure_delta_in_the_table_is_positive() {
    // The brief's case, read off the table rows shown: LV systolic (peak) pressure rises.
    let mut app = app("three");
    compare(&mut app, scenario(presets::HEALTHY), scenario("aortic-stenosis"));
    let c = app.compare.as_ref().unwrap();
    let rows = c.rows(PressureUnit::Mmhg);
    let lv = row(&rows, "lv_p_max_mmhg");
    assert_eq!((lv.label, lv.unit), ("LV peak", "mmHg"));
    assert!(lv.delta.unwrap() > 5.0, "{lv:?}");
    let want = c.b.result().unwrap().metrics["lv_p_max_mmhg"].unwrap()
        - c.a.result().unwrap().metrics["lv_p_max_mmhg"].unwrap();
    assert!(close(lv.delta.unwrap(), want));
    // Right after MAP; `three` has no RV row, `six` would.
    let keys: Vec<&str> = rows.iter().map(|r| r.key).collect();
    let map = keys.iter().position(|k| *k == "map_mmhg").unwrap();
    assert_eq!(keys[map + 1], "lv_p_max_mmhg");
    assert!(!keys.contains(&"rv_p_max_mmhg"));
    // kPa: the pressure rows convert, the others do not.
    let mmhg = c.rows(PressureUnit::Mmhg);
    let kpa = c.rows(PressureUnit::Kpa);
    let (m, k) = (row(&mmhg, "edp_mmhg"), row(&kpa, "edp_mmhg"));
    assert_eq!(k.unit, "kPa");
    assert!(close(k.value.unwrap(), haemolab::sim::units::mmhg_to_kpa(m.value.unwrap())));
    assert_eq!(row(&kpa, "sv_ml").value, row(&mmhg, "sv_ml").value);
}

#[test]
fn default_open_compares_current_settings_with_healthy() {
    let mut app = app("three");
    app.apply(None, Command::SetScenario("aortic-stenosis".into()));
    app.apply(None, Command::SetParam { path: "heart_rate".into(), value: 90.0 });
    app.apply(None, Command::OpenCompare);
    let c = app.compare.as_mut().unwrap();
    assert_eq!(c.a.choice, Choice::Current);
    assert_eq!(c.b.choice, scenario(presets::HEALTHY));
    assert!(c.a.title.contains("your settings"), "{}", c.a.title);
    assert!(c.a.description.contains("heart_rate"), "{}", c.a.description);
    assert!(c.busy(), "computed after the frame, not at once");
    // Split over frames within the budget: each tick does a slice of the work.
    let frames = frames_until_done(&mut app, 400);
    let c = app.compare.as_ref().unwrap();
    assert!((c.a.result().unwrap().metrics["hr_bpm"].unwrap() - 90.0).abs() < 1e-9, "A has the slider's HR");
    assert!((c.b.result().unwrap().metrics["hr_bpm"].unwrap() - 80.0).abs() < 1e-9);
    println!("healthy vs current on three: {frames} frames");
    // On the healthy scenario, B defaults to another scenario of the model.
    let mut app2 = app_healthy_three();
    app2.apply(None, Command::OpenCompare);
    let c = app2.compare.as_ref().unwrap();
    let first = presets::scenarios_for("three").first().unwrap().name.clone();
    assert_eq!(c.b.choice, scenario(&first));
}

fn app_healthy_three() -> HaemoApp {
    app("three")
}

#[test]
fn csv_export_parses_and_matches_the_table() {
    let mut app = app("three");
    compare(&mut app, scenario(presets::HEALTHY), scenario("aortic-stenosis"));
    let c = app.compare.as_ref().unwrap();
    for unit in [PressureUnit::Mmhg, PressureUnit::Kpa] {
        let csv = c.csv(unit).unwrap();
        let sections: Vec<&str> = csv.split("\n\n").collect();
        assert_eq!(sections.len(), 3, "header, table, loops");
        // Header: model, scenarios, unit.
        let header: BTreeMap<&str, &str> = sections[0].lines().skip(1).filter_map(|l| l.split_once(',')).collect();
        assert_eq!(sections[0].lines().next(), Some("field,value"));
        assert_eq!(header["model"], "three");
        assert_eq!(header["a_scenario"], "healthy");
        assert_eq!(header["b_scenario"], "aortic-stenosis");
        assert_eq!(header["pressure_unit"], unit.symbol());
        assert_eq!(header["a_steady"], "true");
        // Table: one row per read-out, numbers equal the table's to the last bit.
        let rows = c.rows(unit);
        let mut lines = sections[1].lines();
        assert_eq!(lines.next(), Some("readout,key,unit,a,b,delta,delta_percent"));
        let table: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
        assert_eq!(table.len(), rows.len());
        for (cells, r) in table.iter().zip(&rows) {
            assert_eq!(cells.len(), 7, "{cells:?}");
            assert_eq!(cells[0], r.label);
            assert_eq!(cells[2], r.unit);
            let num = |s: &str| if s.is_empty() { None } else { Some(s.parse::<f64>().unwrap()) };
            assert_eq!(num(cells[3]), r.baseline, "{} A", r.key);
            assert_eq!(num(cells[4]), r.value, "{} B", r.key);
            assert_eq!(num(cells[5]), r.delta, "{} Δ", r.key);
            assert_eq!(num(cells[6]), r.percent, "{} Δ%", r.key);
            if unit == PressureUnit::Kpa && r.unit == "kPa" {
                assert!(cells[1].ends_with("_kpa"), "{}", cells[1]);
            }
        }
        // Loops: both sides, in the export's unit.
        let mut lines = sections[2].lines();
        let loop_header = format!("side,chamber,sample,volume_ml,pressure_{}", unit.symbol().to_lowercase());
        assert_eq!(lines.next(), Some(loop_header.as_str()));
        let loops: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
        let b_loop = &c.b.result().unwrap().pv[0].points;
        let b_rows: Vec<&Vec<&str>> = loops.iter().filter(|r| r[0] == "B").collect();
        assert_eq!(b_rows.len(), b_loop.len());
        assert!(loops.iter().any(|r| r[0] == "A"));
        let p_max: f64 = b_rows.iter().map(|r| r[4].parse::<f64>().unwrap()).fold(f64::MIN, f64::max);
        let lv_peak = c.b.result().unwrap().metrics["lv_p_max_mmhg"].unwrap();
        let want = if unit == PressureUnit::Kpa { haemolab::sim::units::mmhg_to_kpa(lv_peak) } else { lv_peak };
        assert!((p_max - want).abs() < 0.01 * want, "loop peak {p_max} vs {want}");
    }
}

#[test]
fn csv_quotes_text_with_commas() {
    use haemolab::app::state::compare::csv_text;
    assert_eq!(csv_text("plain"), "plain");
    assert_eq!(csv_text("a, b"), "\"a, b\"");
    assert_eq!(csv_text("say \"hi\""), "\"say \"\"hi\"\"\"");
}

#[test]
fn png_encoder_makes_a_small_valid_file() {
    // A 1400×900 plot-like screenshot: white, a grid, two loops.
    let (w, h) = (1400u32, 900u32);
    let mut rgba = vec![255u8; (w * h * 4) as usize];
    for y in 0..h {
        for x in 0..w {
            let i = ((y * w + x) * 4) as usize;
            let grid = x % 100 == 0 || y % 100 == 0;
            let r = ((x as f64 - 700.0).powi(2) / 9e4 + (y as f64 - 450.0).powi(2) / 4e4).sqrt();
            let on_loop = (r - 1.0).abs() < 0.01;
            if grid {
                rgba[i..i + 3].copy_from_slice(&[220, 220, 220]);
            }
            if on_loop {
                rgba[i..i + 3].copy_from_slice(&[0x1f, 0x66, 0xc4]);
            }
        }
    }
    let png = encode_png(w, h, &rgba).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    assert_eq!(&png[12..16], b"IHDR");
    assert_eq!(u32::from_be_bytes(png[16..20].try_into().unwrap()), w);
    assert_eq!(u32::from_be_bytes(png[20..24].try_into().unwrap()), h);
    assert_eq!(&png[png.len() - 8..png.len() - 4], b"IEND");
    println!("1400×900 PNG: {} bytes (raw {} bytes)", png.len(), rgba.len());
    assert!(png.len() < 200_000, "{} bytes", png.len());
}

#[test]
fn switching_model_resets_the_comparison_to_the_new_model() {
    let mut app = app("three");
    compare(&mut app, scenario(presets::HEALTHY), scenario("aortic-stenosis"));
    app.apply(None, Command::SetModel("six".into()));
    app.tick(0.0);
    let c = app.compare.as_mut().unwrap();
    assert_eq!(c.model, "six");
    assert_eq!(c.a.choice, Choice::Current);
    c.finish();
    let a = c.a.result().unwrap();
    assert_eq!(a.pv.iter().map(|l| l.label.as_str()).collect::<Vec<_>>(), ["LV", "RV"], "six has two ventricles");
    let rows = c.rows(PressureUnit::Mmhg);
    assert!(rows.iter().all(|r| r.value.is_none_or(f64::is_finite)));
    assert!(rows.iter().any(|r| r.key == "rv_p_max_mmhg"), "six: RV systolic row");
    // Closing forgets it.
    app.apply(None, Command::CloseCompare);
    assert!(app.compare.is_none());
}

#[test]
fn bad_selections_give_a_clear_message_and_no_panic() {
    let mut app = app("three");
    // Not open yet.
    app.apply(None, Command::SetCompareChoice { side: Side::B, choice: scenario("aortic-stenosis") });
    assert!(app.core.borrow().status.as_ref().unwrap().error);
    app.apply(None, Command::ExportCompareCsv);
    assert!(app.core.borrow().status.as_ref().unwrap().text.contains("no comparison"));
    app.apply(None, Command::OpenCompare);
    // Exporting while computing says so.
    app.apply(None, Command::ExportCompareCsv);
    assert!(app.core.borrow().status.as_ref().unwrap().text.contains("still being computed"));
    // A scenario that does not apply to this model (tamponade is Smith's).
    app.apply(None, Command::SetCompareChoice { side: Side::B, choice: scenario("tamponade") });
    let status = app.core.borrow().status.clone().unwrap();
    assert!(status.error && status.text.contains("tamponade"), "{status:?}");
    let c = app.compare.as_mut().unwrap();
    assert!(c.b.error().is_some());
    c.finish();
    assert!(c.rows(PressureUnit::Mmhg).is_empty());
    assert!(c.csv(PressureUnit::Mmhg).unwrap_err().contains("could not be computed"));
    // PNG export needs a window.
    app.apply(None, Command::ExportComparePng);
    assert!(app.core.borrow().status.as_ref().unwrap().error);
    // Swapping keeps both.
    app.apply(None, Command::SwapCompare);
    assert!(app.compare.as_ref().unwrap().a.error().is_some());
}

#[test]
fn the_view_draws_table_legend_and_buttons() {
    let mut app = app("six");
    app.settings.playing = false;
    let mut harness = common::builder().with_size([1400.0, 900.0]).build_ui_state(
        |ui, app: &mut HaemoApp| {
            app.draw(ui);
            let ctx = ui.ctx().clone();
            app.apply_queued(Some(&ctx));
            app.tick(0.0);
        },
        app,
    );
    harness.run_steps(1);
    harness.get_by_label("Compare").click();
    harness.run_steps(1);
    assert!(harness.state().compare.is_some(), "the toolbar button opens it");
    harness.state_mut().compare.as_mut().unwrap().finish();
    harness.run_steps(2);
    for label in ["read-out", "Δ (B-A)", "Δ %", "Export CSV", "Export PNG", "Swap A/B", "SV", "EDP"] {
        assert!(harness.query_by_label(label).is_some(), "{label} shown");
    }
    // The table's text equals the rows' formatted numbers.
    let rows = harness.state().compare.as_ref().unwrap().rows(PressureUnit::Mmhg);
    let sv = row(&rows, "sv_ml");
    assert!(harness.query_all_by_label(&fmt(sv.value)).count() >= 1);
    // Close from the view.
    harness.get_by_label("Close").click();
    harness.run_steps(1);
    assert!(harness.state().compare.is_none());
}

#[test]
fn a_reflex_model_settles_over_frames_to_the_clis_steady_state() {
    // Ursino's settle is minutes of simulated time: split over frames (it
    // used to run as one blocking call in the first frame), and it ends on
    // the same steady state as the CLI's `reach_steady_state`.
    let mut app = app("ursino");
    app.apply(None, Command::OpenCompare);
    app.apply(None, Command::SetCompareChoice { side: Side::B, choice: scenario("haemorrhage-class-ii") });
    // With no time left in the frame, one slice (a chunk of whole beats) of each side.
    app.compare.as_mut().unwrap().advance(0.0);
    let first = app.compare.as_ref().unwrap().a.status_text();
    let beat: u64 = first.strip_prefix("computing… beat ").and_then(|n| n.parse().ok()).unwrap_or(u64::MAX);
    assert!(beat <= 5, "one slice in the first frame, not the whole settle: {first}");
    let frames = 1 + frames_until_done(&mut app, 100_000);
    let c = app.compare.as_ref().unwrap();
    for (side, name) in [(&c.a, presets::HEALTHY), (&c.b, "haemorrhage-class-ii")] {
        let got = &side.result().unwrap_or_else(|| panic!("{name}: {}", side.status_text())).metrics;
        let want = steady_metrics("ursino", name);
        for key in ["hr_bpm", "map_mmhg", "sv_ml", "co_l_min"] {
            let (g, w) = (got[key].unwrap(), want[key].unwrap());
            assert!((g - w).abs() <= 1e-2 * w.abs(), "{name} {key}: compare {g}, CLI {w}");
        }
    }
    println!("ursino compare: {frames} frames");
}
