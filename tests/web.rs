//! wasm-bindgen tests in headless Chromium:
//! `cargo test --release --target wasm32-unknown-unknown --test web` (runner from .cargo/config.toml,
//! CHROMEDRIVER=/usr/bin/chromedriver; `bash .ci/test` sets both up).
//!
//! - parity: the core compiled to wasm gives the native read-outs stored in
//!   `tests/cases/parity.json` (written and checked natively by `tests/parity.rs`) to
//!   1e-9 relative, for `three` and `six`;
//! - the scripting hook behind `window.haemolab` (`haemolab::web::HaemoLabHook`).
#![cfg(target_arch = "wasm32")]
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::BTreeMap;

use haemolab::sim::{Scheme, Simulation, presets};
use serde_json::Value;
use wasm_bindgen_test::{wasm_bindgen_test, wasm_bindgen_test_configure};

wasm_bindgen_test_configure!(run_in_browser);

const REFERENCE: &str = include_str!("cases/parity.json");
const WASM_REL_TOL: f64 = 1e-9;

/// Steps and last-beat read-outs of `model`, exactly as tests/parity.rs computes them.
fn run(model: &str, beats: u64, dt: f64) -> Result<(u64, BTreeMap<String, Option<f64>>), String> {
    let netlist = presets::model(model).map_err(|e| format!("{model}: {e:?}"))?;
    let mut sim = Simulation::new(netlist, Scheme::GaussSeidel, dt).map_err(|e| format!("{model}: {e:?}"))?;
    sim.run_beats(beats).map_err(|e| format!("{model}: {e:?}"))?;
    let beat = sim.last_beat().ok_or_else(|| format!("{model}: no complete beat"))?;
    Ok((sim.steps(), beat.metrics(sim.network())))
}

fn check_parity(model: &str) {
    let reference: Value = serde_json::from_str(REFERENCE).expect("parity.json is JSON");
    assert_eq!(reference["scheme"].as_str(), Some(Scheme::GaussSeidel.name()), "scheme");
    let beats = reference["beats"].as_u64().expect("beats");
    let dt = reference["dt_s"].as_f64().expect("dt_s");
    let case = &reference["cases"][model];
    let (steps, metrics) = run(model, beats, dt).expect("model runs in wasm");
    assert_eq!(Some(steps), case["steps"].as_u64(), "{model}: steps");
    let expected = case["metrics"].as_object().expect("metrics");
    let got: Vec<_> = metrics.keys().collect();
    let want: Vec<_> = expected.keys().collect();
    assert_eq!(got, want, "{model}: metric keys");
    let mut bad = Vec::new();
    for (k, v) in &metrics {
        let (a, b) = (*v, expected[k].as_f64());
        let ok = match (a, b) {
            (None, None) => true,
            (Some(a), Some(b)) => a == b || (a - b).abs() <= WASM_REL_TOL * a.abs().max(b.abs()),
            _ => false,
        };
        if !ok {
            bad.push(format!("{model}.{k}: wasm {a:?}, native {b:?}"));
        }
    }
    assert!(bad.is_empty(), "wasm differs from native beyond 1e-9:\n{}", bad.join("\n"));
}

#[wasm_bindgen_test]
fn parity_three() {
    check_parity("three");
}

#[wasm_bindgen_test]
fn parity_six() {
    check_parity("six");
}

#[wasm_bindgen_test]
fn runs_in_a_browser() {
    assert!(web_sys::window().is_some(), "no window: not running in the browser");
}

/// The scripting hook (`window.haemolab`), through its Rust names.
#[cfg(feature = "gui")]
mod hook {
    use haemolab::web::HaemoLabHook;
    use serde_json::Value;
    use wasm_bindgen_test::wasm_bindgen_test;

    fn metrics(hook: &HaemoLabHook) -> Value {
        serde_json::from_str(&hook.metrics()).expect("metrics() is JSON")
    }

    fn lv_peak(hook: &HaemoLabHook) -> f64 {
        metrics(hook)["lv_p_max_mmhg"].as_f64().expect("lv_p_max_mmhg is a number")
    }

    #[wasm_bindgen_test]
    fn aortic_stenosis_raises_lv_peak_pressure() {
        let hook = HaemoLabHook::new().expect("HaemoLabHook::new()");
        hook.set_model("six").expect("setModel('six')");
        hook.set_scenario("healthy").expect("setScenario('healthy')");
        let json: serde_json::Value =
            serde_json::from_str(&hook.steady_state().expect("steadyState() healthy")).expect("steadyState() is JSON");
        assert!(json.get("lv_p_max_mmhg").is_some(), "steadyState() returns the metrics: {json}");
        let healthy = lv_peak(&hook);
        assert!(healthy > 60.0 && healthy < 250.0, "healthy LV peak {healthy} mmHg");
        hook.set_scenario("aortic-stenosis").expect("setScenario('aortic-stenosis')");
        hook.steady_state().expect("steadyState() stenosis");
        let stenosis = lv_peak(&hook);
        assert!(stenosis > healthy, "LV peak {stenosis} not above healthy {healthy}");
    }

    #[wasm_bindgen_test]
    fn set_param_rejects_an_unknown_name_and_accepts_a_known_one() {
        let hook = HaemoLabHook::new().expect("HaemoLabHook::new()");
        hook.set_model("six").expect("setModel('six')");
        assert!(hook.set_param("no.such_param", 1.0).is_err(), "unknown parameter accepted");
        hook.set_param("lv.ees", 1.0).expect("setParam('lv.ees', 1.0)");
    }

    #[wasm_bindgen_test]
    fn metrics_params_and_frame_stats_are_json() {
        let hook = HaemoLabHook::new().expect("HaemoLabHook::new()");
        hook.set_model("three").expect("setModel('three')");
        let m = metrics(&hook);
        assert!(m.get("hr_bpm").is_some(), "metrics lacks hr_bpm: {m}");
        let params: Value = serde_json::from_str(&hook.params()).expect("params() is JSON");
        assert!(params.to_string().contains("lv.ees"), "params() does not list lv.ees: {params}");
        let _: Value = serde_json::from_str(&hook.frame_stats()).expect("frameStats() is JSON");
    }

    #[wasm_bindgen_test]
    fn benchmark_reports_positive_milliseconds() {
        let hook = HaemoLabHook::new().expect("HaemoLabHook::new()");
        hook.set_model("six").expect("setModel('six')");
        let ms = hook.benchmark(2).expect("benchmark(2)");
        assert!(ms.is_finite() && ms > 0.0, "benchmark(2) = {ms} ms");
        // An endless benchmark is refused, not run (issue 12).
        assert!(hook.benchmark(0).is_err() && hook.benchmark(u32::MAX).is_err());
    }

    #[wasm_bindgen_test]
    fn run_is_capped_and_the_memory_size_is_reported() {
        let hook = HaemoLabHook::new().expect("HaemoLabHook::new()");
        let t0 = hook.sim_time();
        assert!(hook.run(0.5).expect("run(0.5)"));
        assert!((hook.sim_time() - t0 - 0.5).abs() < 1e-3, "run(0.5) moved the time by {}", hook.sim_time() - t0);
        for bad in [1e9, -1.0, f64::NAN, f64::INFINITY] {
            assert!(hook.run(bad).is_err(), "run({bad}) accepted");
        }
        let bytes = hook.memory_bytes();
        assert!(bytes >= 65_536.0 && bytes % 65_536.0 == 0.0, "memoryBytes() = {bytes}");
    }
}
