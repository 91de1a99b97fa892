//! The scenario library on `ursino` against what a clinician expects to see
//! (`spec/CLINICAL.md`): the healthy state in the adult resting ranges, each
//! scenario in the range that defines its condition at the severity its title
//! names, and the carotid baroreflex at work — every disturbance buffered
//! (compensated) against the same disturbance with the reflex frozen
//! (uncompensated), and the open-loop sigmoid of pressure and heart rate
//! against the clamped carotid sinus pressure.
//!
//! Every run is settled with [`Simulation::settle_reflex`] (Gauss–Seidel,
//! dt 1e-4 s) once, on its own thread, and shared by the tests
//! ([`OnceLock`]). Core only:
//! `cargo test --no-default-features --test all ursino_scenarios:: -- --nocapture`
//! (prints the achieved numbers).
//!
//! "Reflex frozen at the healthy operating point": the healthy closed loop is
//! settled, `baroreflex.enabled` set to 0 (every effector and the heart period
//! hold their values), then the scenario's changes are applied. A change of an
//! effector's basal value θ0 (`baroreflex.emax_lv_basal`, …) is the disease
//! acting on the part of the effector the reflex does not set, so while frozen
//! it shifts the effector's value by the same amount (θ = θ0 + Δθ with Δθ held);
//! a scenario's direct setting of a controlled parameter (`lv.ees`) only gives
//! the closed loop a nearer start and is not applied.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::BTreeMap;
use std::sync::OnceLock;

use haemolab::sim::presets::{self, Scenario};
use haemolab::sim::{Scheme, Simulation};

type Metrics = BTreeMap<String, Option<f64>>;

const MODEL: &str = "ursino";
const DT: f64 = 1e-4;

/// `[lo, hi]` of a read-out (inclusive; ±∞ for a one-sided bound).
type Range = (&'static str, f64, f64);
const INF: f64 = f64::INFINITY;

/// The healthy adult at rest (CLINICAL.md), the read-outs `ursino` reaches
/// with its published parameters.
const HEALTHY: &[Range] = &[
    ("hr_bpm", 60.0, 80.0),
    ("co_l_min", 4.0, 7.0),
    ("sv_ml", 60.0, 100.0),
    ("edv_ml", 100.0, 160.0),
    ("esv_ml", 35.0, 65.0),
    ("ef", 0.55, 0.70),
    ("edp_mmhg", 5.0, 12.0),
    ("la_p_mean_mmhg", 6.0, 12.0),
    ("ra_p_mean_mmhg", 2.0, 8.0),
    ("pa_p_max_mmhg", 15.0, 30.0),
    ("pa_p_mean_mmhg", 10.0, 20.0),
    ("ivc_s", 0.03, 0.07),
];

/// Healthy read-outs the published parameters put just outside the adult
/// range (not calibrated: they are the published model's): the CLINICAL.md
/// range, and a band around the value `ursino` gives, so a change shows.
/// (read-out, adult range, band around ursino's value, why).
type Outside = (&'static str, (f64, f64), (f64, f64), &'static str);
const HEALTHY_OUTSIDE: &[Outside] = &[
    ("sbp_mmhg", (100.0, 130.0), (130.0, 132.5), "131 mmHg, 1 above the range"),
    ("dbp_mmhg", (60.0, 85.0), (86.5, 89.0), "88 mmHg, 3 above the range"),
    ("map_mmhg", (70.0, 100.0), (99.5, 101.0), "100.2 mmHg, at the top"),
    ("pa_p_min_mmhg", (4.0, 12.0), (12.5, 13.5), "13 mmHg, 1 above the range"),
    (
        "ejection_s",
        (0.25, 0.32),
        (0.17, 0.20),
        "0.18 s: the sin² activation (T_sys 0.41 s at 71 bpm) ends systole early",
    ),
    ("ivr_s", (0.06, 0.11), (0.12, 0.14), "0.13 s: the same activation relaxes slowly after ejection ends"),
];

/// Each scenario's defining ranges (CLINICAL.md) at steady state, reflex on.
/// Where `ursino` cannot reach a range (its only reflex is the carotid
/// baroreflex: no cardiopulmonary, chemoreceptor or hormonal responses, no
/// capillary refill, so the heart rate after blood loss rises less than a
/// patient's), the range it reaches is tested and the scenario text says so.
const RANGES: &[(&str, &[Range])] = &[
    (
        "hfref",
        &[
            ("ef", 0.0, 0.40),
            ("edv_ml", 180.0, INF),
            ("edp_mmhg", 15.0, INF),
            ("la_p_mean_mmhg", 15.0, INF),
            ("co_l_min", 3.0, 4.5),
            ("hr_bpm", 80.0, 100.0),
        ],
    ),
    (
        "hfpef",
        &[
            ("ef", 0.50, 1.0),
            ("edv_ml", 0.0, 140.0),
            ("edp_mmhg", 15.0, INF),
            ("la_p_mean_mmhg", 15.0, INF),
            ("sbp_mmhg", 130.0, 160.0),
        ],
    ),
    (
        "aortic-stenosis",
        &[("av_gradient_peak_mmhg", 64.0, INF), ("av_gradient_mean_mmhg", 40.0, INF), ("ef", 0.50, 1.0)],
    ),
    ("aortic-regurgitation-mild", &[("ar_rf", 0.05, 0.30)]),
    ("aortic-regurgitation-moderate", &[("ar_rf", 0.30, 0.50)]),
    // "LV EDV raised": above the healthy adult's 160 ml.
    ("aortic-regurgitation-severe", &[("ar_rf", 0.50, 1.0), ("dbp_mmhg", 0.0, 60.0), ("edv_ml", 160.0, INF)]),
    ("mitral-regurgitation", &[("mr_rf", 0.30, 0.50)]),
    // "Forward SV falls": below the healthy adult's 60 ml.
    (
        "mitral-regurgitation-severe",
        &[("mr_rf", 0.50, 1.0), ("la_p_mean_mmhg", 15.0, INF), ("forward_sv_ml", 0.0, 60.0)],
    ),
    ("mitral-stenosis", &[("mv_gradient_mean_mmhg", 10.0, INF), ("la_p_mean_mmhg", 20.0, 30.0)]),
    ("tricuspid-regurgitation", &[("tr_rf", 0.30, 0.50)]),
    ("pulmonary-hypertension", &[("pa_p_mean_mmhg", 25.0, INF)]),
    ("hypertension", &[("sbp_mmhg", 140.0, INF), ("dbp_mmhg", 90.0, INF)]),
    // Class II: SBP near normal (in the adult range), pulse pressure narrowed
    // (healthy 43 mmHg); HR > 100 in a patient, ursino reaches about 81.
    ("haemorrhage-class-ii", &[("sbp_mmhg", 100.0, 130.0), ("pp_mmhg", 0.0, 35.0), ("hr_bpm", 78.0, 100.0)]),
    // Class III: SBP < 90; HR > 120 in a patient, ursino reaches about 100.
    ("haemorrhage-class-iii", &[("sbp_mmhg", 0.0, 90.0), ("hr_bpm", 97.0, 120.0)]),
    ("tachycardia", &[("hr_bpm", 119.5, 120.5)]),
    ("bradycardia", &[("hr_bpm", 49.5, 50.5)]),
];

/// Open loop at the clamps of the carotid scenarios: MAP and HR of the
/// independent RK4 integration of MODEL.md §3.5 (notes/reference-status.md),
/// to 1 %.
const CAROTID_REFERENCE: &[(&str, f64, f64)] =
    &[("carotid-sinus-low", 174.24567, 103.10982), ("carotid-sinus-high", 47.19966, 52.87843)];

/// Effector name → the parameter it sets (the heart period's is `heart_rate`).
const TARGETS: &[(&str, &str)] = &[
    ("emax_lv", "lv.ees"),
    ("emax_rv", "rv.ees"),
    ("r_sp", "sp.resistance"),
    ("r_ep", "ep.resistance"),
    ("vu_sv", "sv.unstressed_volume"),
    ("vu_ev", "ev.unstressed_volume"),
    ("t_s", "heart_rate"),
];

struct Runs {
    healthy: Metrics,
    /// The healthy state with the reflex frozen at the end of a settled beat:
    /// the baseline of the frozen runs. (Frozen means held at the values of
    /// that instant; the heart period and the effectors vary within a beat,
    /// so these differ from the healthy beat means by up to 1 %.)
    frozen: Metrics,
    /// Per scenario on ursino: (reflex on, reflex frozen at the healthy point;
    /// `None` in open loop, where a frozen reflex means nothing).
    scenarios: Vec<(Scenario, Metrics, Option<Metrics>)>,
}

fn settled(mut sim: Simulation, label: &str) -> (Simulation, Metrics) {
    let converged = sim.settle_reflex().unwrap_or_else(|e| panic!("{label}: {e}"));
    assert!(converged, "{label}: no steady state");
    let metrics = sim.last_beat().unwrap_or_else(|| panic!("{label}: no beat")).metrics(sim.network());
    (sim, metrics)
}

fn healthy_sim() -> Simulation {
    Simulation::new(presets::model(MODEL).unwrap(), Scheme::GaussSeidel, DT).unwrap()
}

fn is_open_loop(s: &Scenario) -> bool {
    s.changes.iter().any(|c| c.param.as_deref() == Some("baroreflex.open_loop") && c.set == Some(1.0))
}

/// The effector whose basal value θ0 `path` names (`baroreflex.r_sp_basal` → `r_sp`).
fn basal_of(path: &str) -> Option<&str> {
    path.strip_prefix("baroreflex.")?.strip_suffix("_basal")
}

/// The scenario's changes on a settled healthy simulation whose reflex is
/// frozen (see the module doc).
fn apply_frozen(sim: &mut Simulation, s: &Scenario) {
    let changes: Vec<_> = s.changes.iter().filter(|c| c.applies_to(MODEL)).collect();
    let shifted: Vec<&str> = changes
        .iter()
        .filter_map(|c| basal_of(c.param.as_deref()?))
        .filter_map(|e| TARGETS.iter().find(|(n, _)| *n == e).map(|(_, t)| *t))
        .collect();
    for c in changes {
        let path = c.param.as_deref().unwrap_or_else(|| panic!("{}: a driver change", s.name));
        let old = sim.network().param(path).unwrap();
        let new = c.set.unwrap_or_else(|| old * c.scale.unwrap_or(1.0));
        if let Some((_, target)) = basal_of(path).and_then(|e| TARGETS.iter().find(|(n, _)| *n == e)) {
            let now = sim.network().param(target).unwrap();
            let value = if *target == "heart_rate" { 60.0 / (60.0 / now + new - old) } else { now + new - old };
            sim.set_param(target, value).unwrap();
        } else if shifted.contains(&path) {
            continue;
        }
        sim.set_param(path, new).unwrap_or_else(|e| panic!("{}: {path}: {e}", s.name));
    }
}

fn runs() -> &'static Runs {
    static RUNS: OnceLock<Runs> = OnceLock::new();
    RUNS.get_or_init(|| {
        let (healthy_settled, healthy) = settled(healthy_sim(), "healthy");
        let scenarios = presets::scenarios_for(MODEL);
        let scenarios = std::thread::scope(|scope| {
            let handles: Vec<_> = scenarios
                .into_iter()
                .map(|s| {
                    let base = healthy_settled.clone();
                    scope.spawn(move || {
                        let netlist = presets::model_with_scenario(MODEL, Some(&s.name)).unwrap();
                        let on = settled(Simulation::new(netlist, Scheme::GaussSeidel, DT).unwrap(), &s.name).1;
                        let off = (!is_open_loop(&s)).then(|| {
                            let mut sim = base;
                            sim.set_param("baroreflex.enabled", 0.0).unwrap();
                            apply_frozen(&mut sim, &s);
                            settled(sim, &format!("{} (reflex frozen)", s.name)).1
                        });
                        (s, on, off)
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().unwrap()).collect::<Vec<_>>()
        });
        let mut frozen = healthy_settled;
        frozen.set_param("baroreflex.enabled", 0.0).unwrap();
        let (_, frozen) = settled(frozen, "healthy (reflex frozen)");
        let runs = Runs { healthy, frozen, scenarios };
        print_table(&runs);
        runs
    })
}

fn get(m: &Metrics, key: &str) -> f64 {
    m.get(key).copied().flatten().unwrap_or_else(|| panic!("no read-out {key}"))
}

const TABLE: &[&str] = &[
    "hr_bpm",
    "sbp_mmhg",
    "dbp_mmhg",
    "map_mmhg",
    "co_l_min",
    "sv_ml",
    "edv_ml",
    "ef",
    "edp_mmhg",
    "la_p_mean_mmhg",
    "ra_p_mean_mmhg",
    "pa_p_mean_mmhg",
];

fn print_table(runs: &Runs) {
    let row = |name: &str, m: &Metrics| {
        let cells: Vec<String> = TABLE.iter().map(|k| format!("{:8.2}", get(m, k))).collect();
        format!("{name:32}{}", cells.join(""))
    };
    println!("{:32}{}", "", TABLE.iter().map(|k| format!("{:>8}", &k[..k.len().min(7)])).collect::<String>());
    println!("{}", row("healthy", &runs.healthy));
    println!("{}", row("  reflex frozen", &runs.frozen));
    for (s, on, off) in &runs.scenarios {
        println!("{}", row(&s.name, on));
        if let Some(off) = off {
            println!("{}", row("  reflex frozen", off));
        }
    }
}

fn in_range(failures: &mut Vec<String>, label: &str, m: &Metrics, (key, lo, hi): Range) {
    let v = get(m, key);
    let ok = v >= lo && v <= hi;
    println!("{} {label}: {key} {v:.4} in [{lo}, {hi}]", if ok { "ok  " } else { "FAIL" });
    if !ok {
        failures.push(format!("{label}: {key} {v:.4} not in [{lo}, {hi}]"));
    }
}

fn scenario(name: &str) -> &'static (Scenario, Metrics, Option<Metrics>) {
    runs().scenarios.iter().find(|(s, ..)| s.name == name).unwrap_or_else(|| panic!("{name} is not on {MODEL}"))
}

#[test]
fn healthy_state_is_in_the_adult_ranges() {
    let m = &runs().healthy;
    let mut failures = Vec::new();
    for &r in HEALTHY {
        in_range(&mut failures, "healthy", m, r);
    }
    for &(key, (lo, hi), (band_lo, band_hi), why) in HEALTHY_OUTSIDE {
        let v = get(m, key);
        println!("note healthy: {key} {v:.4} outside the adult [{lo}, {hi}]: {why}");
        if !(band_lo..=band_hi).contains(&v) || (lo..=hi).contains(&v) {
            failures.push(format!("healthy: {key} {v:.4} has left its known band [{band_lo}, {band_hi}] ({why})"));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn each_scenario_lands_in_its_clinical_range() {
    let mut failures = Vec::new();
    for (name, ranges) in RANGES {
        let (_, on, _) = scenario(name);
        for &r in *ranges {
            in_range(&mut failures, name, on, r);
        }
    }
    for (name, map, hr) in CAROTID_REFERENCE {
        let (_, on, _) = scenario(name);
        for (key, want) in [("map_mmhg", map), ("hr_bpm", hr)] {
            let got = get(on, key);
            println!("{name}: {key} {got:.3} vs reference {want:.3}");
            if ((got - want) / want).abs() > 0.01 {
                failures.push(format!("{name}: {key} {got:.3} is not within 1 % of the reference {want:.3}"));
            }
        }
    }
    assert!(failures.is_empty(), "{} range(s) missed:\n{}", failures.len(), failures.join("\n"));
}

/// Every scenario the tables name is offered on ursino, and every ursino
/// scenario makes directional claims there (checked against the healthy
/// state by tests/scenarios.rs).
#[test]
fn the_tables_name_ursino_scenarios_that_make_claims() {
    let offered: Vec<String> = presets::scenarios_for(MODEL).into_iter().map(|s| s.name).collect();
    for name in RANGES.iter().map(|(n, _)| n).chain(CAROTID_REFERENCE.iter().map(|(n, ..)| n)) {
        assert!(offered.iter().any(|o| o == name), "{name} is not offered on {MODEL}");
    }
    for s in presets::scenarios_for(MODEL) {
        let claims = s.expect.iter().filter(|e| e.applies_to(MODEL)).count();
        assert!(claims >= 3, "{}: only {claims} claims on {MODEL}", s.name);
    }
}

/// Negative feedback: the reflex shrinks every disturbance of the mean
/// pressure (same sign, smaller size than with the reflex frozen at the
/// healthy operating point) and moves the heart rate against it unless the
/// heart is paced; frozen, the heart rate stays where it was frozen unless
/// the scenario changes the basal heart period.
#[test]
fn the_reflex_buffers_every_disturbance() {
    let (healthy, frozen) = (&runs().healthy, &runs().frozen);
    let (map0, map0_frozen, hr0_frozen) = (get(healthy, "map_mmhg"), get(frozen, "map_mmhg"), get(frozen, "hr_bpm"));
    let mut failures = Vec::new();
    for (s, on, off) in &runs().scenarios {
        let Some(off) = off else { continue };
        let changes = |p: &str| s.changes.iter().any(|c| c.applies_to(MODEL) && c.param.as_deref() == Some(p));
        let paced = changes("baroreflex.heart_period_on");
        let (d_on, d_off) = (get(on, "map_mmhg") - map0, get(off, "map_mmhg") - map0_frozen);
        let (hr_on, hr_off) = (get(on, "hr_bpm"), get(off, "hr_bpm"));
        println!(
            "{:30} ΔMAP reflex on {d_on:+7.2}, frozen {d_off:+7.2} mmHg; HR on {hr_on:6.2}, frozen {hr_off:6.2} bpm",
            s.name
        );
        if d_off.abs() < 2.0 {
            continue;
        }
        if !(d_on * d_off > 0.0 && d_on.abs() < d_off.abs()) {
            failures.push(format!("{}: ΔMAP with the reflex {d_on:+.2} is not a buffered {d_off:+.2}", s.name));
        }
        if paced {
            continue;
        }
        if !changes("baroreflex.t_s_basal") && (hr_off - hr0_frozen).abs() > 1e-3 {
            failures.push(format!("{}: frozen reflex, HR {hr_off:.4} is not the frozen {hr0_frozen:.4}", s.name));
        }
        if (hr_on - hr_off) * d_off >= 0.0 {
            failures.push(format!("{}: HR {hr_off:.2} → {hr_on:.2} does not oppose ΔMAP {d_off:+.2}", s.name));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Blood loss compensated (reflex on) and uncompensated (frozen): the
/// sympathetic response — faster heart, higher resistance and contractility,
/// venoconstriction — holds the pressure up.
#[test]
fn haemorrhage_is_compensated_by_the_reflex() {
    let frozen = &runs().frozen;
    for name in ["haemorrhage-class-ii", "haemorrhage-class-iii"] {
        let (_, on, off) = scenario(name);
        let off = off.as_ref().unwrap();
        for key in ["map_mmhg", "sbp_mmhg", "co_l_min", "hr_bpm", "r_sp", "r_ep", "emax_lv"] {
            assert!(get(on, key) > get(off, key), "{name}: {key} should be higher with the reflex");
        }
        for key in ["vu_sv_ml", "vu_ev_ml", "heart_period_s"] {
            assert!(get(on, key) < get(off, key), "{name}: {key} should be lower with the reflex");
        }
        for key in ["r_sp", "emax_lv", "vu_sv_ml", "heart_period_s"] {
            let (h, f) = (get(frozen, key), get(off, key));
            assert!((f - h).abs() <= 1e-9 * h.abs(), "{name}: frozen {key} {f} moved from {h}");
        }
    }
    let (_, ii, _) = scenario("haemorrhage-class-ii");
    let (_, iii, _) = scenario("haemorrhage-class-iii");
    assert!(get(iii, "hr_bpm") > get(ii, "hr_bpm") && get(iii, "sbp_mmhg") < get(ii, "sbp_mmhg"));
}

/// The isolated carotid sinus (open loop): MAP and HR against the clamped
/// sinus pressure form the classic falling sigmoid — monotone, steepest near
/// the set point (92 mmHg), flat at both ends where the efferent drives
/// saturate.
#[test]
fn carotid_sinus_sigmoid() {
    let pressures = [40.0, 60.0, 80.0, 92.0, 104.0, 120.0, 150.0, 180.0, 200.0];
    let points: Vec<(f64, f64, f64)> = std::thread::scope(|scope| {
        let handles: Vec<_> = pressures
            .iter()
            .map(|&p| {
                scope.spawn(move || {
                    let mut sim = healthy_sim();
                    sim.set_param("baroreflex.open_loop", 1.0).unwrap();
                    sim.set_param("baroreflex.carotid_pressure", p).unwrap();
                    let (_, m) = settled(sim, &format!("open loop {p} mmHg"));
                    (p, get(&m, "map_mmhg"), get(&m, "hr_bpm"))
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for (p, map, hr) in &points {
        println!("carotid sinus {p:5.1} mmHg: MAP {map:7.2} mmHg, HR {hr:6.2} bpm");
    }
    let slope = |i: usize, k: usize| {
        let (a, b) = (points[i], points[i + 1]);
        let (ya, yb) = if k == 0 { (a.1, b.1) } else { (a.2, b.2) };
        (yb - ya) / (b.0 - a.0)
    };
    for (k, what) in [(0, "MAP"), (1, "HR")] {
        let slopes: Vec<f64> = (0..points.len() - 1).map(|i| slope(i, k)).collect();
        // Flat where the drives saturate: "falls" within the settle tolerance there.
        assert!(slopes.iter().all(|s| *s < 1e-3), "{what} does not fall monotonically: slopes {slopes:?}");
        let middle = slope(2, k).abs().max(slope(3, k).abs());
        let (low_end, high_end) = (slopes[0].abs(), slopes[slopes.len() - 1].abs());
        println!(
            "{what}: slope {middle:.3} at the set point, {low_end:.3} at 40–60, {high_end:.3} at 180–200 per mmHg"
        );
        assert!(middle > 2.0 * low_end && middle > 2.0 * high_end, "{what}: no sigmoid, slopes {slopes:?}");
    }
}
