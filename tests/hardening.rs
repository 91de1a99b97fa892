//! Hardening: every parameter within its table's range, every run
//! bounded, nothing implausible in the read-outs — the regression tests of the
//! defects found while hardening (docs/hardening.md), and of those the fuzz targets (tests/fuzz_*.rs) found.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::process::Command;

use haemolab::sim::beat::BeatSummary;
use haemolab::sim::elements::show_value;
use haemolab::sim::limits;
use haemolab::sim::{Netlist, Network, Scheme, SimError, Simulation, presets};

fn sim(model: &str) -> Simulation {
    Simulation::new(presets::model(model).unwrap(), Scheme::GaussSeidel, 1e-4).unwrap()
}

fn haemolab(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_haemolab")).args(args).output().expect("run haemolab")
}

/// The slider span the app gives a parameter (ui::slider_range clamped to the table's range),
/// restated for the core: ×/÷ 10 around the default for a positive parameter.
fn slider_max(network: &Network, path: &str) -> f64 {
    let p = network.params().into_iter().find(|p| p.path == path).unwrap();
    (p.value * 10.0).min(p.max)
}

#[test]
fn tiny_heart_rates_are_refused_with_the_range_and_unit() {
    for model in presets::model_names() {
        let mut s = sim(model);
        let before = s.network().heart_rate_bpm();
        for bad in [8e-5, 1e-300, 0.001, 9.99, 300.01, 1e308, 0.0, -80.0, f64::NAN, f64::INFINITY] {
            let err = s.set_param("heart_rate", bad).expect_err("accepted");
            let text = err.to_string();
            assert!(text.contains("heart_rate") && text.contains("[10, 300] bpm"), "{model} {bad}: {text}");
            assert_eq!(s.network().heart_rate_bpm(), before, "{model}: last good value kept");
        }
        s.set_param("heart_rate", 10.0).unwrap();
        s.set_param("heart_rate", 300.0).unwrap();
    }
}

#[test]
fn cli_refuses_tiny_heart_rates_and_endless_runs_with_one_line() {
    for args in [
        vec!["simulate", "--model", "three", "--set", "heart_rate=8e-5", "--beats", "10"],
        vec!["simulate", "--model", "three", "--set", "heart_rate=1e-300"],
        vec!["simulate", "--model", "smith", "--set", "mv.backflow_factor=1e-9"],
        vec!["simulate", "--model", "three", "--duration", "1e9"],
        vec!["simulate", "--model", "three", "--beats", "100000000"],
        vec!["simulate", "--model", "three", "--dt", "1e-9"],
        vec!["simulate", "--model", "smith", "--dt", "0.05"],
        vec!["simulate", "--model", "three", "--dt", "1e-6", "--duration", "600000"],
        vec!["simulate", "--model", "three", "--set", "lv.ees=1e308"],
    ] {
        let t0 = std::time::Instant::now();
        let out = haemolab(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(out.stdout.is_empty(), "{args:?}");
        assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
        // Refused before running, not after a long run.
        assert!(t0.elapsed().as_secs_f64() < 5.0, "{args:?} took {:?}", t0.elapsed());
    }
    let err = String::from_utf8_lossy(&haemolab(&["simulate", "--model", "three", "--set", "heart_rate=8e-5"]).stderr)
        .to_string();
    assert!(err.contains("heart_rate") && err.contains("[10, 300] bpm") && err.contains("8e-5"), "{err}");
}

#[test]
fn models_prints_every_range() {
    let out = haemolab(&["models"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("heart_rate") && text.contains("[10, 300]"), "no heart-rate range");
    for model in presets::model_names() {
        let network = Network::new(presets::model(model).unwrap()).unwrap();
        // The model's own section: from its heading line to the next unindented one.
        let section: Vec<&str> = text
            .lines()
            .skip_while(|l| !l.starts_with(&format!("{model} ")))
            .skip(1)
            .take_while(|l| l.is_empty() || l.starts_with(' '))
            .collect();
        for p in network.params() {
            let line = section.iter().find(|l| l.trim_start().starts_with(&format!("{} ", p.path))).unwrap();
            let range = format!("[{}, {}]", show_value(p.min), show_value(p.max));
            assert!(line.contains(&range), "{model} {}: {line}", p.path);
        }
    }
}

#[test]
fn every_default_lies_inside_its_range_and_the_range_is_sane() {
    for model in presets::model_names() {
        let network = Network::new(presets::model(model).unwrap()).unwrap();
        for p in network.params() {
            assert!(p.min < p.max && p.min.is_finite() && p.max.is_finite(), "{model} {}", p.path);
            let competent = p.path.ends_with(".backflow_factor") && p.value == f64::INFINITY;
            assert!(competent || (p.min..=p.max).contains(&p.value), "{model} {} = {}", p.path, p.value);
        }
    }
    // Every scenario of every model too (scenario values pass the same check).
    for s in presets::scenarios() {
        for model in &s.models {
            presets::model_with_scenario(model, Some(&s.name)).unwrap_or_else(|e| panic!("{} on {model}: {e}", s.name));
        }
    }
}

#[test]
fn mitral_backflow_factor_below_one_is_refused() {
    for model in ["three", "six", "smith", "smith-2004"] {
        let mut s = sim(model);
        let Ok(before) = s.network().param("mv.backflow_factor") else { continue };
        for bad in [1e-9, 0.5, 0.0, -1.0, f64::NAN, f64::NEG_INFINITY] {
            let err = s.set_param("mv.backflow_factor", bad).expect_err("accepted").to_string();
            assert!(err.contains("backflow_factor") && err.contains("[1, 1000000]"), "{model}: {err}");
        }
        assert_eq!(s.network().param("mv.backflow_factor").unwrap().to_bits(), before.to_bits());
        // The smallest allowed factor leaks heavily but shows plausible numbers.
        s.set_param("mv.backflow_factor", 1.0).unwrap();
        match s.run_beats(5) {
            Ok(()) => s.last_beat().unwrap().check_physical().unwrap(),
            Err(e) => panic!("{model}: k = 1 unstable: {e}"),
        }
    }
}

/// After an instability the read-outs are the restored state's (or none), never the failed beat's.
fn assert_outcome_plausible(s: &Simulation, result: Result<(), SimError>, what: &str) {
    if let Some(b) = s.last_beat() {
        b.check_physical().unwrap_or_else(|e| panic!("{what}: implausible read-out shown ({e}) after {result:?}"));
    }
    for x in s.state().pressures.iter().chain(&s.state().volumes).chain(&s.state().flows) {
        assert!(x.is_finite(), "{what}: non-finite state after {result:?}");
    }
}

#[test]
fn smith_lambda_at_its_slider_maximum_never_leaves_absurd_readouts() {
    for model in ["smith", "smith-2004"] {
        let mut s = sim(model);
        s.settle(300).unwrap();
        let good = s.last_beat().unwrap().clone();
        for path in ["lv.lambda", "rv.lambda", "spt.lambda", "pcd.lambda"] {
            let Ok(before) = s.network().param(path) else { continue };
            let max = slider_max(s.network(), path);
            s.set_param(path, max).unwrap();
            let result = s.run_beats(10);
            assert_outcome_plausible(&s, result.clone(), &format!("{model} {path} = {max}"));
            if let Err(e) = result {
                assert!(matches!(e, SimError::Unstable { .. }), "{e}");
                // Rolled back: the parameter and the read-outs of the last good beat.
                assert_eq!(s.network().param(path).unwrap(), before, "{model} {path} restored");
            }
            s.set_param(path, before).unwrap();
        }
        let _ = good;
    }
}

#[test]
fn a_failed_beat_restores_the_last_good_beats_readouts() {
    // A time step just inside the allowed 2× the stability limit blows up; the
    // read-outs then are those of the last good beat, never of the failed one.
    let mut unstable = 0;
    for model in ["single-passive", "single-active", "three", "six", "smith"] {
        let mut s = sim(model);
        s.run_beats(3).unwrap();
        let good = s.last_beat().unwrap().clone();
        let (limit, _) = limits::stability_limit(s.network(), s.state(), Scheme::GaussSeidel).unwrap();
        let dt = (1.9 * limit).min(limits::DT_MAX_S);
        s.set_dt(dt).unwrap();
        let result = s.run_beats(3);
        assert_outcome_plausible(&s, result.clone(), &format!("{model} dt {dt}"));
        let Err(e) = result else { continue };
        assert!(matches!(e, SimError::Unstable { .. }), "{e}");
        assert_eq!(s.last_beat(), Some(&good), "{model}: the read-outs are not the last good beat's");
        assert!(e.to_string().contains("restored"), "{e}");
        unstable += 1;
    }
    assert!(unstable >= 1, "no model became unstable at 1.9× its stability limit");
    // Unstable from the start: no read-outs at all (cleared), and the message.
    let netlist = presets::model("single-passive").unwrap();
    let network = Network::new(netlist.clone()).unwrap();
    let (limit, _) = limits::stability_limit(&network, &network.initial_state(), Scheme::GaussSeidel).unwrap();
    let mut s = Simulation::new(netlist, Scheme::GaussSeidel, (1.9 * limit).min(limits::DT_MAX_S)).unwrap();
    let result = s.run_beats(2);
    assert!(result.is_err(), "single-passive at 1.9× its limit ran");
    assert!(s.last_beat().is_none(), "read-outs of a failed beat shown");
}

#[test]
fn check_physical_flags_each_kind_of_nonsense() {
    let mut s = sim("three");
    s.run_beats(3).unwrap();
    let good: BeatSummary = s.last_beat().unwrap().clone();
    good.check_physical().unwrap();
    let side = |f: &dyn Fn(&mut haemolab::sim::beat::SideMetrics)| {
        let mut b = good.clone();
        if let Some(m) = b.left.as_mut() {
            f(m);
        }
        b
    };
    let cases: Vec<(&str, BeatSummary)> = vec![
        ("EF 12 605", side(&|m| m.ef = 12_604.93)),
        ("ESV −21 346 ml", side(&|m| m.esv = -21_346.0)),
        ("EDP 7.76e8 mmHg", side(&|m| m.edp = 7.76e8)),
        ("SV NaN", side(&|m| m.sv = f64::NAN)),
        ("ESV > EDV", side(&|m| m.esv = m.edv + 1.0)),
        ("SBP inf", side(&|m| m.systolic = f64::INFINITY)),
        ("site pressure 1e6", {
            let mut b = good.clone();
            b.sites[0].p_max = 1e6;
            b
        }),
        ("flow NaN", {
            let mut b = good.clone();
            b.flows[0].q_mean = f64::NAN;
            b
        }),
    ];
    for (what, b) in cases {
        assert!(b.check_physical().is_err(), "{what} passed the plausibility check");
    }
}

#[test]
fn netlist_files_are_range_checked_with_the_field_named() {
    let base = presets::model("three").unwrap().to_json();
    for (from, to, field) in [
        ("\"heart_rate_bpm\": 80.0", "\"heart_rate_bpm\": 8e-5", "heart_rate_bpm"),
        ("\"heart_rate_bpm\": 80.0", "\"heart_rate_bpm\": 1e308", "heart_rate_bpm"),
        ("\"resistance\": ", "\"resistance\": 1e9, \"x_\": ", "resistance"),
    ] {
        assert!(base.contains(from), "{from}");
        let text = base.replacen(from, to, 1);
        let err = Netlist::from_json(&text).expect_err(to).to_string();
        assert!(err.contains(field), "{to}: {err}");
    }
    let text = base.replacen("\"heart_rate_bpm\": 80.0", "\"heart_rate_bpm\": 8e-5", 1);
    assert!(Netlist::from_json(&text).unwrap_err().to_string().contains("[10, 300] bpm"));
}

#[test]
fn dt_far_beyond_the_stability_limit_is_refused() {
    for model in presets::model_names() {
        let network = Network::new(presets::model(model).unwrap()).unwrap();
        let state = network.initial_state();
        let Some((limit, _)) = limits::stability_limit(&network, &state, Scheme::GaussSeidel) else { continue };
        let dt = (3.0 * limit).min(limits::DT_MAX_S);
        if dt > 2.0 * limit {
            let err = Simulation::new(presets::model(model).unwrap(), Scheme::GaussSeidel, dt).unwrap_err();
            assert!(err.to_string().contains("stability limit"), "{model}: {err}");
        }
    }
}

/// The page's Content-Security-Policy stays strict: the
/// e2e test checks the browser reports no violation; this one that the policy
/// itself allows nothing from elsewhere and nothing inline or evaluated.
#[test]
fn the_page_keeps_its_strict_content_security_policy() {
    let html = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/index.html")).unwrap();
    let start = html.find("http-equiv=\"Content-Security-Policy\"").expect("a CSP meta tag");
    let content = &html[start..];
    let content = &content[content.find("content=\"").unwrap() + 9..];
    let policy = &content[..content.find('"').unwrap()];
    let directives: Vec<(&str, Vec<&str>)> = policy
        .split(';')
        .map(str::trim)
        .filter(|d| !d.is_empty())
        .map(|d| {
            let mut words = d.split_whitespace();
            (words.next().unwrap(), words.collect())
        })
        .collect();
    let get = |name: &str| directives.iter().find(|(n, _)| *n == name).map(|(_, v)| v.clone());
    assert_eq!(get("default-src"), Some(vec!["'none'"]), "{policy}");
    assert_eq!(get("connect-src"), Some(vec!["'self'"]), "nothing leaves the tab: {policy}");
    assert_eq!(get("script-src"), Some(vec!["'self'", "'wasm-unsafe-eval'"]), "{policy}");
    assert_eq!(get("object-src"), Some(vec!["'none'"]), "{policy}");
    assert_eq!(get("form-action"), Some(vec!["'none'"]), "{policy}");
    for (name, sources) in &directives {
        for s in sources {
            assert!(
                !matches!(*s, "'unsafe-inline'" | "'unsafe-eval'" | "*" | "http:" | "https:" | "data:" | "blob:")
                    || (*name == "img-src" && matches!(*s, "data:" | "blob:")),
                "{name} allows {s}"
            );
        }
    }
    // No inline script for the policy to forbid, and no script from elsewhere.
    for tag in html.split("<script").skip(1) {
        let head = &tag[..tag.find('>').unwrap()];
        assert!(head.contains("src=") && !head.contains("http"), "inline or foreign script: <script{head}>");
    }
}

/// A diverging run's trace stops at the first unhealthy row (finite, within the
/// health check's limits), not at the end of the beat with 10⁵-mmHg rows in the file.
#[test]
fn a_diverging_runs_trace_holds_only_healthy_rows() {
    let path = std::env::temp_dir().join(format!("haemolab-diverging-{}.csv", std::process::id()));
    let p = path.to_string_lossy().to_string();
    let out = haemolab(&["simulate", "--model", "single-passive", "--dt", "0.1", "--duration", "20", "--trace", &p]);
    let text = std::fs::read_to_string(&path).unwrap_or_default();
    let _ = std::fs::remove_file(&path);
    assert_eq!(out.status.code(), Some(1), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("unstable"));
    for line in text.lines().skip(1) {
        for x in line.split(',').map(|v| v.parse::<f64>().unwrap()) {
            assert!(x.is_finite() && x.abs() <= 1e6, "trace row {line}");
        }
    }
}

/// Found by the long run (`.ci/long-run`): `single-active` stopped as "unstable" after
/// 1029 s because its fixed-pressure boundaries' volumes — the running sum of what
/// they gave or took, not blood in the loop — passed the health check's 10⁶ limit.
#[test]
fn boundary_volumes_do_not_trip_the_health_check() {
    let mut s = sim("single-active");
    s.run_beats(2).unwrap();
    let mut state = s.state().clone();
    for (v, law) in state.volumes.iter_mut().zip(s.network().compartment_laws()) {
        if law.is_boundary() {
            *v = if *v < 0.0 { -5e7 } else { 5e7 };
        }
    }
    s.set_state(state).unwrap();
    s.check_health().unwrap();
    s.run_beats(2).unwrap();
    // And through the CLI, past the point where the long run stopped.
    let out = haemolab(&["simulate", "--model", "single-active", "--duration", "1100"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn cli_stops_at_its_wall_time_limit_with_one_line() {
    // The core reads no clock: the CLI looks at it between chunks (65,536 steps, or
    // 1000 beats with --beats), so a limit of 1 ns stops every long run at its first
    // look, whatever the machine's speed.
    for args in [
        vec!["simulate", "--model", "three", "--duration", "60", "--max-wall", "1e-9"],
        vec!["simulate", "--model", "three", "--beats", "1500", "--dt", "1e-3", "--max-wall", "1e-9"],
        vec!["simulate", "--model", "three", "--settle", "beats", "--set", "lv.ees=0.5", "--max-wall", "1e-9"],
    ] {
        let out = haemolab(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
        assert!(out.stdout.is_empty(), "{args:?}");
        assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
        assert!(err.contains("wall-time limit of 0.000000001 s (--max-wall)") && err.contains("s simulated"), "{err}");
    }
    for bad in ["0", "-1", "1e9", "NaN", "soon"] {
        let out = haemolab(&["simulate", "--model", "three", "--beats", "2", "--max-wall", bad]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "--max-wall {bad}: {err}");
        assert!(err.contains("--max-wall"), "{err}");
    }
    let out = haemolab(&["simulate", "--model", "three", "--beats", "2", "--max-wall", "600"]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn cli_beats_in_chunks_are_the_same_run_bit_for_bit() {
    // --beats runs in chunks of 1000 beats with a look at the wall clock between: the
    // same steps and read-outs as one run of the core.
    let out = haemolab(&["simulate", "--model", "three", "--beats", "1200", "--dt", "1e-3"]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let mut s = Simulation::new(presets::model("three").unwrap(), Scheme::GaussSeidel, 1e-3).unwrap();
    s.run_beats(1200).unwrap();
    assert_eq!(json["steps"].as_u64(), Some(s.steps()));
    let metrics = s.last_beat().unwrap().metrics(s.network());
    for key in ["sbp_mmhg", "dbp_mmhg", "sv_ml", "ef", "edv_ml"] {
        assert_eq!(json["metrics"][key].as_f64(), metrics[key], "{key}");
    }
}

/// Found by the long command fuzz run: a reflex with extreme gains held
/// Emax,rv at 1e-6 mmHg/ml (and could drive the heart to 400 bpm), outside the
/// ranges `set_param` enforces; Reset then showed a parameter no slider can
/// hold. A controller now pins each effector at its parameter's range.
#[test]
fn a_reflex_with_extreme_gains_keeps_every_parameter_in_its_range() {
    for (gain, value) in [
        ("baroreflex.emax_rv_gain", 10_000.0),
        ("baroreflex.emax_rv_gain", -10_000.0),
        ("baroreflex.emax_lv_gain", 10_000.0),
        ("baroreflex.r_sp_gain", 10_000.0),
        ("baroreflex.t_s_gain", 10_000.0),
        ("baroreflex.t_s_gain", -10_000.0),
    ] {
        let netlist = presets::model("ursino").unwrap();
        let mut sim = Simulation::new(netlist, Scheme::GaussSeidel, 1e-4).unwrap();
        sim.set_param(gain, value).unwrap();
        // Drive the carotid pressure to both ends (open loop), so the effectors saturate.
        sim.set_param("baroreflex.open_loop", 1.0).unwrap();
        for p_cs in [200.0, 40.0] {
            sim.set_param("baroreflex.carotid_pressure", p_cs).unwrap();
            let _ = sim.run_for(8.0); // may be refused as unstable; the parameters must hold either way
            for p in sim.network().params() {
                let competent = p.path.ends_with(".backflow_factor") && p.value == f64::INFINITY;
                assert!(
                    competent || (p.min..=p.max).contains(&p.value),
                    "{gain} = {value}, P_cs {p_cs}: {} = {} outside [{}, {}]",
                    p.path,
                    p.value,
                    p.min,
                    p.max
                );
            }
        }
    }
}

/// Long command fuzz run (seed 1797356615, near case 7,000): a comparison's
/// reflex settle never returned — a beat that does not end (a heart period
/// gone non-finite) kept `run_beats` stepping for ever. Every beat is now
/// bounded by `MAX_BEAT_S` (twice the slowest heart's period): past it the
/// run stops with a message and the last good state.
#[test]
fn a_beat_that_never_ends_stops_with_a_message() {
    use haemolab::sim::simulation::MAX_BEAT_S;
    for model in ["six", "ursino"] {
        let netlist = presets::model(model).unwrap();
        let mut sim = Simulation::new(netlist, Scheme::GaussSeidel, 1e-3).unwrap();
        sim.run_beats(2).unwrap();
        let good_time = sim.state().time;
        let mut stuck = sim.state().clone();
        stuck.clock.beat_period = f64::NAN;
        stuck.clock.phase = f64::NAN;
        sim.set_state(stuck).unwrap();
        let before = sim.state().time;
        let err = sim.run_beats(1).expect_err("a beat that never ends is an error").to_string();
        // The beat's NaN may reach the state (then the health check names it) or not.
        assert!(err.contains("without ending") || err.contains("NaN"), "{model}: {err}");
        println!("{model}: {err}");
        let ran = sim.state().time - before;
        assert!(ran <= MAX_BEAT_S + 1e-9, "{model}: stopped after {ran} s");
        assert!(sim.state().clock.beat_period.is_finite(), "{model}: a finite state restored");
        assert!(sim.state().time <= good_time + MAX_BEAT_S, "{model}");
    }
}

/// A reflex settle whose coarse step goes unstable right after a parameter
/// change used to roll back to the last good state — from before the change,
/// with the old parameters — and settle *that*: `--set pcd.v0=50` on the
/// adult printed the healthy adult's numbers. Now the fine run starts again
/// from the changed model (a tight sac: pericardial pressure up, output
/// down), and a change that the fine step cannot take either is an error
/// naming the instability, exit code 1.
#[test]
fn a_settle_after_an_unstable_coarse_phase_keeps_the_new_parameters() {
    let healthy = json_of(&haemolab(&["simulate", "--model", "adult"]));
    let tight = json_of(&haemolab(&["simulate", "--model", "adult", "--set", "pcd.v0=50"]));
    let metric = |j: &serde_json::Value, k: &str| j["metrics"][k].as_f64().unwrap();
    let (peri0, peri) = (metric(&healthy, "peri_p_mean_mmhg"), metric(&tight, "peri_p_mean_mmhg"));
    let (map0, map) = (metric(&healthy, "map_mmhg"), metric(&tight, "map_mmhg"));
    println!("pcd.v0 = 50 ml: pericardial {peri0:.2} → {peri:.2} mmHg, MAP {map0:.1} → {map:.1} mmHg");
    assert!(peri > peri0 + 3.0, "the tight sac's pressure: {peri:.2} (healthy {peri0:.2}) mmHg");
    assert!(map < map0 - 20.0, "the tight sac's MAP: {map:.1} (healthy {map0:.1}) mmHg");
    assert_eq!(tight["converged"], serde_json::Value::Bool(true));

    let out = haemolab(&["simulate", "--model", "adult", "--set", "pcd.v0=0"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    println!("pcd.v0 = 0 ml: {stderr}");
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(out.stdout.is_empty(), "no JSON for a failed settle");
    assert!(stderr.contains("unstable"), "{stderr}");
}

fn json_of(out: &std::process::Output) -> serde_json::Value {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}
