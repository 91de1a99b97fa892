//! Fuzz target 2: mutated model and scenario JSON.
//!
//! Each case takes a preset model (or scenario) file and applies a few
//! mutations: truncation, a node replaced by a value of the wrong type, a
//! missing field, a huge array, duplicated names, a dangling connection, a
//! 10 MB string, a special number, a flipped byte. Properties: parsing,
//! assembling and starting the model never panic; a refusal is one short line
//! that names the field or element at fault (or, for broken syntax, the
//! position); an accepted model starts and steps.
//!
//! Short run: 1,000 cases (`cargo test`); long: `bash .ci/fuzz-long`.

#![cfg(not(target_arch = "wasm32"))]
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

mod fuzz_common;

use haemolab::sim::presets::{self, Scenario};
use haemolab::sim::{Netlist, Scheme, Simulation};
use proptest::prelude::*;
use serde_json::Value;

/// Size \[bytes\] beyond which a mutation no longer grows the document (> the 1 MiB cap).
const GROW_LIMIT: usize = 12 << 20;

/// Every JSON pointer of a document (the root included).
fn pointers(v: &Value, at: String, out: &mut Vec<String>) {
    out.push(at.clone());
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                pointers(x, format!("{at}/{}", k.replace('~', "~0").replace('/', "~1")), out);
            }
        }
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                pointers(x, format!("{at}/{i}"), out);
            }
        }
        _ => {}
    }
}

fn pick(doc: &Value, index: usize, want: impl Fn(&Value) -> bool) -> Option<String> {
    let mut all = Vec::new();
    pointers(doc, String::new(), &mut all);
    let fitting: Vec<String> = all.into_iter().filter(|p| doc.pointer(p).is_some_and(&want)).collect();
    (!fitting.is_empty()).then(|| fitting[index % fitting.len()].clone())
}

fn wrong_type(kind: u8) -> Value {
    match kind % 7 {
        0 => Value::Null,
        1 => Value::Bool(true),
        2 => serde_json::json!(-1.5e300),
        3 => Value::String("lv".into()),
        4 => serde_json::json!([]),
        5 => serde_json::json!({}),
        _ => serde_json::json!([1, "two", null]),
    }
}

/// Applies mutation `op` (with its parameters `index`, `kind`, `u`) to the document text.
fn mutate(text: &str, op: u8, index: usize, kind: u8, u: f64) -> String {
    // Keep the test's own memory bounded: a document already past the product's
    // 1 MiB cap is refused whole, so growing it further tests nothing.
    if text.len() > GROW_LIMIT && matches!(op % 10, 3 | 6) {
        return text.to_string();
    }
    let mut doc: Value = match serde_json::from_str(text) {
        Ok(d) => d,
        Err(_) => return text.to_string(),
    };
    match op % 10 {
        0 => {
            // Truncation (on a character boundary).
            let mut cut = ((text.len() as f64) * u) as usize;
            while !text.is_char_boundary(cut) {
                cut -= 1;
            }
            return text[..cut].to_string();
        }
        1 => {
            if let Some(p) = pick(&doc, index, |_| true)
                && let Some(slot) = doc.pointer_mut(&p)
            {
                *slot = wrong_type(kind);
            }
        }
        2 => {
            // A missing field.
            if let Some(p) = pick(&doc, index, Value::is_object)
                && let Some(Value::Object(m)) = doc.pointer_mut(&p)
                && !m.is_empty()
            {
                let key = m.keys().nth(kind as usize % m.len()).cloned().unwrap_or_default();
                m.remove(&key);
            }
        }
        3 => {
            // A huge array: many copies of an element, or many numbers.
            if let Some(p) = pick(&doc, index, Value::is_array)
                && let Some(Value::Array(a)) = doc.pointer_mut(&p)
            {
                let n = 2000 + (u * 50_000.0) as usize;
                match a.first().cloned() {
                    Some(first) if kind.is_multiple_of(2) => {
                        // At most GROW_LIMIT bytes of copies.
                        let size = serde_json::to_string(&first).map_or(1, |t| t.len().max(1));
                        a.extend(std::iter::repeat_n(first, n.min(5000).min(GROW_LIMIT / size)));
                    }
                    _ => a.extend((0..n).map(|i| serde_json::json!(i))),
                }
            }
        }
        4 => {
            // Duplicated names.
            let names = pick(&doc, index, |v| v.get("name").is_some_and(Value::is_string));
            let other = pick(&doc, index + 1 + kind as usize, |v| v.get("name").is_some_and(Value::is_string));
            if let (Some(a), Some(b)) = (names, other) {
                let name = doc.pointer(&a).and_then(|v| v.get("name")).cloned().unwrap_or(Value::Null);
                if let Some(Value::Object(m)) = doc.pointer_mut(&b) {
                    m.insert("name".into(), name);
                }
            }
        }
        5 => {
            // A dangling connection.
            if let Some(Value::Array(conns)) = doc.get_mut("connections")
                && !conns.is_empty()
            {
                let n = conns.len();
                if let Some(Value::Object(c)) = conns.get_mut(index % n) {
                    let end = if kind.is_multiple_of(2) { "from" } else { "to" };
                    c.insert(end.into(), Value::String("nowhere".into()));
                }
            }
        }
        6 => {
            // A 10 MB string.
            if let Some(p) = pick(&doc, index, Value::is_string)
                && let Some(slot) = doc.pointer_mut(&p)
            {
                *slot = Value::String("x".repeat(10 << 20));
            }
        }
        7 => {
            // A special or random number.
            if let Some(p) = pick(&doc, index, Value::is_number)
                && let Some(slot) = doc.pointer_mut(&p)
            {
                let x = fuzz_common::value_in_and_beyond(1e-3, 1e3, kind, u);
                // JSON has no NaN/inf: they become a huge number or a string.
                *slot = serde_json::Number::from_f64(x).map_or(Value::String(format!("{x}")), Value::Number);
            }
        }
        8 => {
            // A flipped byte (syntax damage), kept valid UTF-8.
            let mut bytes = text.as_bytes().to_vec();
            if !bytes.is_empty() {
                let i = index % bytes.len();
                let damage = b"{}[],:\"0a \\";
                bytes[i] = damage[kind as usize % damage.len()];
            }
            return String::from_utf8_lossy(&bytes).into_owned();
        }
        _ => {
            // An unknown field.
            if let Some(p) = pick(&doc, index, Value::is_object)
                && let Some(Value::Object(m)) = doc.pointer_mut(&p)
            {
                m.insert("surprise".into(), serde_json::json!(1));
            }
        }
    }
    serde_json::to_string(&doc).unwrap_or_default()
}

fn assert_clear(e: &haemolab::sim::ModelError) -> Result<(), TestCaseError> {
    let text = e.to_string();
    prop_assert!(!e.element.is_empty() && !e.message.is_empty(), "empty error part: {text:?}");
    prop_assert!(!text.contains('\n') && text.chars().count() < 600, "not one short line: {} chars", text.len());
    Ok(())
}

fn check_netlist(text: &str) -> Result<(), TestCaseError> {
    match Netlist::from_json(text) {
        Ok(netlist) => match Simulation::new(netlist, Scheme::GaussSeidel, 1e-4) {
            Ok(mut sim) => {
                for _ in 0..200 {
                    sim.step();
                }
                let s = sim.state();
                prop_assert!(
                    s.volumes.iter().chain(&s.pressures).all(|x| x.is_finite()) || sim.check_health().is_err()
                );
            }
            Err(e) => assert_clear(&e)?,
        },
        Err(e) => assert_clear(&e)?,
    }
    Ok(())
}

fn check_scenario(text: &str) -> Result<(), TestCaseError> {
    if let Ok(s) = serde_json::from_str::<Scenario>(text) {
        for model in s.models.iter().take(3) {
            let Ok(base) = presets::model(model) else { continue };
            if let Err(e) = s.apply(&base) {
                assert_clear(&e)?;
            }
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(fuzz_common::config(1000))]

    #[test]
    fn mutated_model_and_scenario_files_give_a_clear_error_never_a_panic(
        file in 0usize..1000,
        mutations in prop::collection::vec((any::<u8>(), 0usize..10_000, any::<u8>(), 0.0f64..1.0), 1..4),
    ) {
        let models = presets::model_names();
        let scenario_files = presets::SCENARIO_FILES;
        let scenario = file % 3 == 2;
        let mut text = if scenario {
            scenario_files[file % scenario_files.len()].1.to_string()
        } else {
            presets::model(models[file % models.len()]).unwrap().to_json()
        };
        for &(op, index, kind, u) in &mutations {
            text = mutate(&text, op, index, kind, u);
        }
        if scenario { check_scenario(&text)?; } else { check_netlist(&text)?; }
    }
}

#[test]
fn each_kind_of_damage_is_named() {
    let base = presets::model("three").unwrap().to_json();
    let cases: [(&str, String, &str); 6] = [
        ("truncated", base[..base.len() / 2].to_string(), "EOF"),
        (
            "wrong type",
            base.replacen("\"compliance\": ", "\"compliance\": \"soft\", \"x\": ", 1),
            "compartments[1].law",
        ),
        ("missing field", base.replacen("\"heart_rate_bpm\"", "\"heart_rate\"", 1), "heart_rate_bpm"),
        ("10 MB string", base.replacen("\"three\"", &format!("\"{}\"", "x".repeat(10 << 20)), 1), "kB"),
        ("dangling", base.replacen("\"to\": \"ao\"", "\"to\": \"nowhere\"", 1), "nowhere"),
        (
            "huge array",
            {
                let mut v: Value = serde_json::from_str(&base).unwrap();
                let first = v["compartments"][1].clone();
                let arr = v["compartments"].as_array_mut().unwrap();
                for i in 0..1500 {
                    let mut c = first.clone();
                    c["name"] = Value::String(format!("c{i}"));
                    arr.push(c);
                }
                serde_json::to_string(&v).unwrap()
            },
            "at most 1000",
        ),
    ];
    for (what, text, needle) in cases {
        let e = Netlist::from_json(&text).expect_err(what);
        let shown = e.to_string();
        assert!(shown.contains(needle), "{what}: {shown}");
        assert!(shown.chars().count() < 600, "{what}: {} chars", shown.len());
    }
}
