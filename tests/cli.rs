//! The `haemolab` command line: its JSON keys, its errors, its trace.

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
fn simulate_prints_the_documented_keys() {
    let v = json(&["simulate", "--model", "three", "--beats", "3"]);
    for key in [
        "model",
        "scenario",
        "scheme",
        "dt_s",
        "beats",
        "steps",
        "converged",
        "wall_time_s",
        "total_volume_ml",
        "volume_drift_rel",
        "metrics",
        "final",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    assert_eq!(v["beats"], 3);
    assert_eq!(v["scheme"], "gauss-seidel");
    assert_eq!(v["steps"], 3 * 7500);
    let metrics = &v["metrics"];
    for key in
        ["hr_bpm", "sv_ml", "ef", "co_l_min", "edv_ml", "esv_ml", "edp_mmhg", "stroke_work_mmhg_ml", "ea_mmhg_per_ml"]
    {
        assert!(metrics[key].is_number(), "metrics.{key} = {}", metrics[key]);
    }
    for site in ["lv", "ao", "bc"] {
        for stat in ["p_max_mmhg", "p_min_mmhg", "p_mean_mmhg", "v_max_ml", "v_min_ml", "v_mean_ml"] {
            assert!(metrics[format!("{site}_{stat}")].is_number(), "metrics.{site}_{stat}");
        }
        assert!(v["final"][format!("{site}_p_mmhg")].is_number());
        assert!(v["final"][format!("{site}_v_ml")].is_number());
    }
    for conn in ["av", "sys", "mv"] {
        assert!(v["final"][format!("{conn}_q_ml_s")].is_number());
    }
}

#[test]
fn set_and_scenario_change_the_result() {
    let base = json(&["simulate", "--model", "three", "--beats", "20"]);
    let stiff = json(&["simulate", "--model", "three", "--beats", "20", "--set", "sys.resistance=3"]);
    let as_ = json(&["simulate", "--model", "three", "--beats", "20", "--scenario", "aortic-stenosis"]);
    let p = |v: &serde_json::Value, k: &str| v["metrics"][k].as_f64().unwrap_or(f64::NAN);
    assert!(p(&stiff, "map_mmhg") > p(&base, "map_mmhg") + 10.0);
    assert!(p(&as_, "lv_p_max_mmhg") > p(&base, "lv_p_max_mmhg"));
    assert_eq!(as_["scenario"], "aortic-stenosis");
}

#[test]
fn without_length_it_runs_to_steady_state() {
    let v = json(&["simulate", "--model", "three"]);
    assert_eq!(v["converged"], true);
    assert!(v["volume_drift_rel"].as_f64().is_some_and(|d| d.abs() < 1e-12));
    // It says how: shooting, a few iterations, fewer beats than beat by beat.
    let settle = &v["settle"];
    assert_eq!(settle["method"], "shooting");
    assert!(settle["residual"].as_f64().is_some_and(|r| r <= 1e-11), "{settle}");
    assert!(settle["iterations"].as_u64().is_some_and(|i| i >= 1));
    let beats = json(&["simulate", "--model", "three", "--settle", "beats"]);
    assert_eq!(beats["settle"]["method"], "beats");
    assert_eq!(beats["converged"], true);
    assert!(settle["beats"].as_u64() < beats["settle"]["beats"].as_u64(), "{settle} vs {}", beats["settle"]);
    assert_eq!(beats["settle"]["beats"], beats["beats"]);
    let sv = |v: &serde_json::Value| v["metrics"]["sv_ml"].as_f64().unwrap_or(f64::NAN);
    assert!((sv(&v) - sv(&beats)).abs() < 1e-4 * sv(&v), "SV {} vs {}", sv(&v), sv(&beats));
    // A run of given length does not settle.
    assert!(json(&["simulate", "--model", "three", "--beats", "2"])["settle"].is_null());
}

#[test]
fn bad_arguments_exit_2_with_one_line_and_no_json() {
    for args in [
        vec!["simulate"],
        vec!["simulate", "--model", "seven"],
        vec!["simulate", "--model", "three", "--scheme", "euler"],
        vec!["simulate", "--model", "three", "--set", "lv.ees=-1"],
        vec!["simulate", "--model", "three", "--set", "nonsense=1"],
        vec!["simulate", "--model", "three", "--set", "lv.ees"],
        vec!["simulate", "--model", "three", "--beats", "0"],
        vec!["simulate", "--model", "three", "--dt", "abc"],
        vec!["simulate", "--model", "three", "--dt", "-1"],
        vec!["simulate", "--model", "three", "--scenario", "flu"],
        vec!["simulate", "--model", "three", "--beats", "2", "--duration", "1"],
        vec!["simulate", "--model", "three", "--settle", "newton"],
        vec!["simulate", "--model", "three", "--settle", "beats", "--beats", "3"],
        vec!["simulate", "--model", "three", "--settle", "shooting", "--trace", "x.csv"],
        vec!["frobnicate"],
    ] {
        let out = haemolab(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(out.stdout.is_empty(), "{args:?} printed {}", String::from_utf8_lossy(&out.stdout));
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
        assert!(err.starts_with("haemolab: error: "), "{err}");
    }
}

#[test]
fn models_lists_parameters_with_units() {
    let out = haemolab(&["models"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for needle in ["three", "six", "single-passive", "lv.ees", "mmHg/ml", "av.resistance", "mmHg·s/ml", "heart_rate"] {
        assert!(text.contains(needle), "models output lacks {needle}");
    }
}

#[test]
fn trace_writes_a_csv_with_named_columns() {
    let path = std::env::temp_dir().join(format!("haemolab-trace-{}.csv", std::process::id()));
    let p = path.to_string_lossy().to_string();
    let _ = json(&["simulate", "--model", "three", "--duration", "0.1", "--trace", &p]);
    let text = std::fs::read_to_string(&path).unwrap_or_default();
    let _ = std::fs::remove_file(&path);
    let mut lines = text.lines();
    let header = lines.next().unwrap_or_default();
    assert!(header.starts_with("t_s,beat,activation,lv_p_mmhg,lv_v_ml"), "{header}");
    assert!(header.contains("av_q_ml_s"));
    assert_eq!(lines.count(), 100, "one row per millisecond");
}

#[test]
fn ursino_settles_with_its_reflex_and_reports_the_effectors() {
    let v = json(&["simulate", "--model", "ursino", "--set", "blood.total_volume=4770"]);
    assert_eq!(v["converged"], true);
    let total = v["total_volume_ml"].as_f64().unwrap();
    assert!((total - 4770.0).abs() < 1e-6, "{total}");
    for key in ["emax_lv", "emax_rv", "r_sp", "r_ep", "vu_sv_ml", "vu_ev_ml", "heart_period_s"] {
        let now = v["final"][key].as_f64().unwrap_or_else(|| panic!("final.{key}"));
        let mean = v["metrics"][key].as_f64().unwrap_or_else(|| panic!("metrics.{key}"));
        assert!((now - mean).abs() <= 0.05 * mean.abs(), "{key}: {now} vs beat mean {mean}");
    }
    // metrics.hr_bpm is the last beat's actual rate.
    let hr = v["metrics"]["hr_bpm"].as_f64().unwrap();
    let period = v["metrics"]["heart_period_s"].as_f64().unwrap();
    assert!((hr - 60.0 / period).abs() < 0.05 * hr, "{hr} bpm vs period {period} s");
    // Bled 10 %: the reflex raises the rate and the resistances above the 5300 ml state.
    let base = json(&["simulate", "--model", "ursino"]);
    assert!(hr > base["metrics"]["hr_bpm"].as_f64().unwrap());
    assert!(v["final"]["r_sp"].as_f64().unwrap() > base["final"]["r_sp"].as_f64().unwrap());
    for key in ["la_p_mean_mmhg", "mv_gradient_mean_mmhg", "av_gradient_peak_mmhg"] {
        assert!(v["metrics"][key].is_f64(), "metrics.{key}");
    }
}

// `haemolab fit`: its JSON, its `set_args` that rebuild the fitted model, its errors.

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
    // With EDV a target the LV remodelling parameters join the default set.
    assert_eq!(
        params,
        ["heart_rate", "sys.resistance", "lv.ees", "stressed_volume", "ao.compliance", "lv.v0", "lv.eed"]
    );
    assert_eq!(v["priors"], true);
    for p in &v["params"].as_array().unwrap()[1..] {
        assert!(p["sd"].as_f64().unwrap() > 0.0 && p["range"].as_array().unwrap().len() == 2, "{p}");
        assert!(p["prior"]["basis"].is_string() && p["prior_share"].is_f64(), "{p}");
    }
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
fn clinical_inputs_are_converted_as_stated() {
    // LVIDd 6 cm: Teichholz 7/8.4 · 216 = 180 ml; CI 2.5 at 180 cm, 80 kg: BSA 2 m², CO 5 L/min.
    let v = json(&[
        "fit",
        "--model",
        "six",
        "--target",
        "lvidd_cm=6",
        "--target",
        "ci_l_min_m2=2.5",
        "--height-cm",
        "180",
        "--weight-kg",
        "80",
        "--target",
        "ef_percent=40",
        "--target",
        "e_over_e_prime=15",
        "--max-iterations",
        "1",
    ]);
    let targets = v["targets"].as_array().unwrap();
    let get = |k: &str| targets.iter().find(|t| t["metric"] == k).unwrap()["target"].as_f64().unwrap();
    assert!((get("edv_ml") - 180.0).abs() < 1e-9, "{}", get("edv_ml"));
    assert!((get("co_l_min") - 5.0).abs() < 1e-9, "{}", get("co_l_min"));
    assert!((get("ef") - 0.4).abs() < 1e-12);
    // E/e′ 15: Nagueh's wedge 1.24 · 15 + 1.9 = 20.5 mmHg.
    assert!((get("pawp_mmhg") - 20.5).abs() < 1e-9, "{}", get("pawp_mmhg"));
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
        (vec!["fit", "--model", "heldt", "--target", "sbp_mmhg=120"], "reflex"),
        (vec!["fit", "--model", "six", "--target", "ci_l_min_m2=2.5"], "--height-cm"),
        (vec!["fit", "--model", "six", "--target", "sbp_mmhg=120", "--priors", "maybe"], "--priors"),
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
