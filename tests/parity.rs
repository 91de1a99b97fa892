//! Native half of the wasm-vs-native parity check.
//!
//! `tests/cases/parity.json` holds the read-outs of `three` and `six` after 20 beats
//! (Gauss–Seidel, dt 1e-4 s) computed natively. This test recomputes them and compares at
//! 1e-12 relative; `tests/web.rs` runs the same computation compiled to wasm in headless
//! Chromium and compares with the same file at 1e-9. After an intended change of the
//! core's numbers, regenerate the file with `UPDATE_PARITY=1 cargo test --test all parity::`.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::BTreeMap;

use haemolab::sim::{Scheme, Simulation, presets};
use serde_json::{Value, json};

const PATH: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/cases/parity.json");
const MODELS: [&str; 2] = ["three", "six"];
const BEATS: u64 = 20;
const DT: f64 = 1e-4;
const NATIVE_REL_TOL: f64 = 1e-12;

/// Steps and last-beat read-outs of `model` after [`BEATS`] beats.
fn run(model: &str) -> Result<(u64, BTreeMap<String, Option<f64>>), String> {
    let netlist = presets::model(model).map_err(|e| format!("{model}: {e:?}"))?;
    let mut sim = Simulation::new(netlist, Scheme::GaussSeidel, DT).map_err(|e| format!("{model}: {e:?}"))?;
    sim.run_beats(BEATS).map_err(|e| format!("{model}: {e:?}"))?;
    let beat = sim.last_beat().ok_or_else(|| format!("{model}: no complete beat"))?;
    Ok((sim.steps(), beat.metrics(sim.network())))
}

/// `a` and `b` agree to `rel` relative (exact zeros and nulls must match exactly).
fn close(a: Option<f64>, b: Option<f64>, rel: f64) -> bool {
    match (a, b) {
        (None, None) => true,
        (Some(a), Some(b)) => a == b || (a - b).abs() <= rel * a.abs().max(b.abs()),
        _ => false,
    }
}

fn current() -> Result<Value, String> {
    let mut cases = serde_json::Map::new();
    for model in MODELS {
        let (steps, metrics) = run(model)?;
        cases.insert(model.to_string(), json!({ "steps": steps, "metrics": metrics }));
    }
    Ok(json!({
        "about": "Native read-outs for the wasm parity test (tests/web.rs). Regenerate: UPDATE_PARITY=1 cargo test --test all parity::",
        "scheme": Scheme::GaussSeidel.name(),
        "dt_s": DT,
        "beats": BEATS,
        "cases": cases,
    }))
}

#[test]
fn native_matches_reference_file() {
    let now = current().expect("models run");
    if std::env::var("UPDATE_PARITY").is_ok_and(|v| v == "1") {
        let text = serde_json::to_string_pretty(&now).expect("serialise") + "\n";
        std::fs::write(PATH, text).expect("write tests/cases/parity.json");
        eprintln!("rewrote {PATH}");
        return;
    }
    let text = std::fs::read_to_string(PATH).expect("tests/cases/parity.json (UPDATE_PARITY=1 creates it)");
    let reference: Value = serde_json::from_str(&text).expect("parity.json is JSON");
    assert_eq!(reference["beats"], now["beats"], "beats");
    assert_eq!(reference["dt_s"], now["dt_s"], "dt_s");
    assert_eq!(reference["scheme"], now["scheme"], "scheme");
    let mut bad = Vec::new();
    for model in MODELS {
        let (r, n) = (&reference["cases"][model], &now["cases"][model]);
        assert_eq!(r["steps"], n["steps"], "{model}: steps");
        let (rm, nm) = (r["metrics"].as_object().expect("metrics"), n["metrics"].as_object().expect("metrics"));
        let rk: Vec<_> = rm.keys().collect();
        let nk: Vec<_> = nm.keys().collect();
        assert_eq!(rk, nk, "{model}: metric keys changed (UPDATE_PARITY=1 if intended)");
        for (k, rv) in rm {
            let nv = &nm[k];
            if !close(rv.as_f64(), nv.as_f64(), NATIVE_REL_TOL) {
                bad.push(format!("{model}.{k}: file {rv}, now {nv}"));
            }
        }
    }
    assert!(
        bad.is_empty(),
        "read-outs differ from tests/cases/parity.json at 1e-12 (UPDATE_PARITY=1 if intended):\n{}",
        bad.join("\n")
    );
}

#[test]
fn reference_covers_the_key_readouts() {
    if std::env::var("UPDATE_PARITY").is_ok_and(|v| v == "1") {
        return; // the other test is rewriting the file
    }
    let text = std::fs::read_to_string(PATH).expect("tests/cases/parity.json");
    let reference: Value = serde_json::from_str(&text).expect("JSON");
    for model in MODELS {
        let m = &reference["cases"][model]["metrics"];
        for key in ["hr_bpm", "sv_ml", "ef", "co_l_min", "lv_p_max_mmhg", "ao_p_mean_mmhg"] {
            let v = m[key].as_f64().unwrap_or(f64::NAN);
            assert!(v.is_finite() && v > 0.0, "{model}.{key} = {v}");
        }
    }
}
