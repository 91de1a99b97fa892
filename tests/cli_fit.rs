//! `haemolab fit`: its JSON, its `set_args` that rebuild the fitted model, its errors.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::process::Command;

fn haemolab(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_haemolab")).args(args).output().expect("run haemolab")
}

fn json(args: &[&str]) -> serde_json::Value {
    let out = haemolab(args);
    assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("one JSON object")
}

#[test]
fn fit_prints_the_fit_and_its_set_args_rebuild_it() {
    let v = json(&[
        "fit",
        "--model",
        "six",
        "--target",
        "sbp_mmhg=150",
        "--target",
        "dbp_mmhg=95",
        "--target",
        "hr_bpm=72",
        "--target",
        "edv_ml=160",
        "--target",
        "ef=0.35",
    ]);
    for key in [
        "model",
        "scenario",
        "verdict",
        "message",
        "params",
        "targets",
        "iterations",
        "evaluations",
        "wall_time_s",
        "dt_s",
        "set_args",
        "singular_values",
        "flat_directions",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    assert_eq!(v["verdict"], "converged", "{}", v["message"]);
    let targets = v["targets"].as_array().unwrap();
    assert_eq!(targets.len(), 4, "hr_bpm is set, not fitted");
    for t in targets {
        assert!(t["rel_error"].as_f64().unwrap().abs() < 1e-3, "{t}");
    }
    let params: Vec<&str> = v["params"].as_array().unwrap().iter().map(|p| p["path"].as_str().unwrap()).collect();
    assert_eq!(params, ["heart_rate", "sys.resistance", "lv.ees", "stressed_volume", "ao.compliance"]);
    // simulate with the printed --set arguments (and dt) shows the targets.
    let dt = v["dt_s"].as_f64().unwrap().to_string();
    let mut args = vec!["simulate".to_string(), "--model".into(), "six".into(), "--dt".into(), dt];
    for s in v["set_args"].as_array().unwrap() {
        args.push("--set".into());
        args.push(s.as_str().unwrap().into());
    }
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let sim = json(&args);
    for (key, want) in [("sbp_mmhg", 150.0), ("dbp_mmhg", 95.0), ("edv_ml", 160.0), ("ef", 0.35), ("hr_bpm", 72.0)] {
        let got = sim["metrics"][key].as_f64().unwrap();
        assert!((got - want).abs() <= 1e-3 * want, "{key}: {got} vs {want}");
    }
}

#[test]
fn fit_takes_a_scenario_a_parameter_list_and_sets() {
    let v = json(&[
        "fit",
        "--model",
        "six",
        "--scenario",
        "hfref",
        "--set",
        "av.resistance=0.05",
        "--target",
        "sbp_mmhg=110",
        "--target",
        "dbp_mmhg=70",
        "--fit",
        "sys.resistance,ao.compliance",
    ]);
    assert_eq!(v["scenario"], "hfref");
    assert_eq!(v["verdict"], "converged", "{}", v["message"]);
    let set_args: Vec<&str> = v["set_args"].as_array().unwrap().iter().map(|s| s.as_str().unwrap()).collect();
    assert_eq!(set_args[0], "av.resistance=0.05", "the given --set comes first: {set_args:?}");
    assert!(set_args[1].starts_with("sys.resistance=") && set_args[2].starts_with("ao.compliance="), "{set_args:?}");
}

#[test]
fn unreachable_targets_say_so_without_nan() {
    let out =
        haemolab(&["fit", "--model", "six", "--target", "ef=0.9", "--target", "sv_ml=20", "--target", "edv_ml=160"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(!text.contains("NaN") && !text.contains("null"), "{text}");
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["verdict"], "targets_not_met");
}

#[test]
fn bad_fit_arguments_are_one_line_errors() {
    for (args, needle) in [
        (vec!["fit", "--target", "sbp_mmhg=120"], "needs --model"),
        (vec!["fit", "--model", "six"], "at least one --target"),
        (vec!["fit", "--model", "six", "--target", "sbp_mmhg"], "NAME=VALUE"),
        (vec!["fit", "--model", "six", "--target", "sbp_mmhg=abc"], "not a number"),
        (vec!["fit", "--model", "six", "--target", "sbp_mmhg=900"], "plausible range"),
        (vec!["fit", "--model", "six", "--target", "sbp_mmhg=120", "--fit", "lv.vd"], "zero or negative"),
        (vec!["fit", "--model", "ursino", "--target", "sbp_mmhg=120"], "reflex"),
        (vec!["fit", "--model", "six", "--target", "sbp_mmhg=120", "--max-iterations", "0"], "--max-iterations"),
        (vec!["fit", "--model", "six", "--bogus"], "unknown option"),
    ] {
        let out = haemolab(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(out.stdout.is_empty(), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{err}");
    }
}
