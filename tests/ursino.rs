//! Ursino (1998) under carotid baroreflex control (issue 10): the engine's
//! own checks — the self-check against the basal values of Tables 2.9–2.10,
//! open loop, the frozen reflex, volume conservation with moving unstressed
//! volumes in every scheme, random reflex parameters, and time-based delays.
//! Core only: `cargo test --no-default-features --test all ursino:: -- --nocapture`.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::BTreeMap;

use haemolab::sim::{Scheme, Simulation, presets};

const DT: f64 = 1e-4;

fn ursino(scheme: Scheme, dt: f64) -> Simulation {
    Simulation::new(presets::model("ursino").unwrap(), scheme, dt).unwrap()
}

/// Settles (fast path) and returns the last beat's metrics.
fn settled(sim: &mut Simulation) -> BTreeMap<String, Option<f64>> {
    let (t0, steps0) = (sim.state().time, sim.steps());
    let began = std::time::Instant::now();
    let converged = sim.settle_reflex().unwrap();
    println!(
        "settle: {:.1} s simulated, {} steps, {:.3} s wall (this test build)",
        sim.state().time - t0,
        sim.steps() - steps0,
        began.elapsed().as_secs_f64()
    );
    let beat = sim.last_beat().unwrap();
    println!(
        "settled: {converged} after {:.1} s simulated, {} beats, {} steps, change {:.2e}",
        sim.state().time,
        sim.state().clock.beats,
        sim.steps(),
        beat.periodicity_error
    );
    assert!(converged, "did not settle");
    sim.last_beat().unwrap().metrics(sim.network())
}

fn get(m: &BTreeMap<String, Option<f64>>, key: &str) -> f64 {
    m.get(key).copied().flatten().unwrap_or_else(|| panic!("no metric {key}"))
}

#[test]
fn closed_loop_settles_on_the_basal_values() {
    let mut sim = ursino(Scheme::GaussSeidel, DT);
    let m = settled(&mut sim);
    let basal = [
        ("emax_lv", 2.95),
        ("emax_rv", 1.75),
        ("r_sp", 3.307),
        ("r_ep", 1.407),
        ("vu_sv_ml", 1121.0),
        ("vu_ev_ml", 1375.0),
    ];
    for key in [
        "hr_bpm",
        "map_mmhg",
        "sbp_mmhg",
        "dbp_mmhg",
        "co_l_min",
        "sv_ml",
        "edv_ml",
        "esv_ml",
        "ef",
        "ra_p_mean_mmhg",
        "la_p_mean_mmhg",
        "pa_p_mean_mmhg",
        "heart_period_s",
    ] {
        println!("{key:16} {:10.4}", get(&m, key));
    }
    let mut worst: f64 = 0.0;
    for (key, want) in basal {
        let got = get(&m, key);
        let rel = (got - want) / want;
        println!("{key:16} {got:10.4}  basal {want:9.4}  {:+.3} %", 100.0 * rel);
        worst = worst.max(rel.abs());
    }
    let hr = get(&m, "hr_bpm");
    let map = get(&m, "map_mmhg");
    let co = get(&m, "co_l_min");
    assert!((55.0..=90.0).contains(&hr), "HR {hr}");
    assert!((70.0..=110.0).contains(&map), "MAP {map}");
    assert!((4.0..=7.0).contains(&co), "CO {co}");
    assert!(worst < 0.01, "an effector is {:.2} % off its basal value", 100.0 * worst);
}

/// The effectors' current values by name.
fn effectors(sim: &Simulation) -> BTreeMap<String, f64> {
    sim.network().controller_values().into_iter().collect()
}

#[test]
fn moving_unstressed_volumes_conserve_blood_in_every_scheme() {
    for (scheme, dt) in [(Scheme::GaussSeidel, 1e-4), (Scheme::Jacobi, 1e-4), (Scheme::Rk4, 1e-3)] {
        let mut sim = ursino(scheme, dt);
        let start = sim.network().total_volume(sim.state());
        assert!((start - 5300.0).abs() < 1e-9, "{scheme:?}: starts with {start} ml");
        // A 10 % haemorrhage: the reflex works for minutes (Vu,sv moves by > 50 ml).
        sim.set_param("blood.total_volume", 4770.0).unwrap();
        let start = sim.network().total_volume(sim.state());
        assert!((start - 4770.0).abs() < 1e-9, "{scheme:?}: bled to {start} ml");
        let vu0 = effectors(&sim)["vu_sv_ml"];
        sim.run_for(300.0).unwrap();
        let end = sim.network().total_volume(sim.state());
        let moved = (effectors(&sim)["vu_sv_ml"] - vu0).abs();
        let drift = (end - start) / start;
        println!("{scheme:?}: drift {drift:.2e} over 300 s, Vu,sv moved {moved:.1} ml");
        assert!(moved > 50.0, "{scheme:?}: the reflex should move Vu,sv ({moved} ml)");
        assert!(drift.abs() < 1e-9, "{scheme:?}: volume drift {drift:.3e}");
    }
}

#[test]
fn open_loop_map_and_heart_rate_fall_as_carotid_pressure_rises() {
    let mut sim = ursino(Scheme::GaussSeidel, DT);
    sim.set_param("baroreflex.open_loop", 1.0).unwrap();
    let mut last: Option<(f64, f64)> = None;
    let mut first = None;
    for p_cs in (40..=200).step_by(20) {
        sim.set_param("baroreflex.carotid_pressure", f64::from(p_cs)).unwrap();
        let m = settled(&mut sim);
        let (map, hr) = (get(&m, "map_mmhg"), get(&m, "hr_bpm"));
        println!("P_cs {p_cs:3} mmHg: MAP {map:7.2} mmHg, HR {hr:6.2} bpm");
        if let Some((map0, hr0)) = last {
            assert!(map <= map0 + 1e-6 * map0, "MAP rose from {map0} to {map} at P_cs {p_cs}");
            assert!(hr <= hr0 + 1e-6 * hr0, "HR rose from {hr0} to {hr} at P_cs {p_cs}");
        }
        first.get_or_insert((map, hr));
        last = Some((map, hr));
    }
    let ((map40, hr40), (map200, hr200)) = (first.unwrap(), last.unwrap());
    assert!(map40 - map200 > 30.0, "the sigmoid spans {map40} → {map200} mmHg");
    assert!(hr40 - hr200 > 10.0, "the sigmoid spans {hr40} → {hr200} bpm");
}

#[test]
fn frozen_reflex_reproduces_the_closed_loop_state() {
    let mut sim = ursino(Scheme::GaussSeidel, DT);
    let closed = settled(&mut sim);
    sim.set_param("baroreflex.enabled", 0.0).unwrap();
    // Frozen at the operating point: the beat means (the effectors ripple
    // within a beat; the heart period's ripple alone moves HR by ≈ 1 %).
    for (path, key) in [
        ("lv.ees", "emax_lv"),
        ("rv.ees", "emax_rv"),
        ("sp.resistance", "r_sp"),
        ("ep.resistance", "r_ep"),
        ("sv.unstressed_volume", "vu_sv_ml"),
        ("ev.unstressed_volume", "vu_ev_ml"),
        ("heart_rate", "hr_bpm"),
    ] {
        sim.set_param(path, get(&closed, key)).unwrap();
    }
    let frozen_at = effectors(&sim);
    let frozen = settled(&mut sim);
    // Frozen: the effectors hold the values they had.
    assert_eq!(effectors(&sim), frozen_at);
    for key in ["hr_bpm", "map_mmhg", "sbp_mmhg", "dbp_mmhg", "co_l_min", "edv_ml", "esv_ml", "la_p_mean_mmhg"] {
        let (a, b) = (get(&closed, key), get(&frozen, key));
        println!("{key:16} closed {a:10.4}  frozen {b:10.4}  {:+.4} %", 100.0 * (b - a) / a);
        assert!((b - a).abs() <= 5e-3 * a.abs(), "{key}: closed {a} vs frozen {b}");
    }
    // Back on: it resumes from the frozen values and returns to the same state.
    sim.set_param("baroreflex.enabled", 1.0).unwrap();
    let again = settled(&mut sim);
    for key in ["hr_bpm", "map_mmhg", "emax_lv", "vu_ev_ml"] {
        let (a, b) = (get(&closed, key), get(&again, key));
        assert!((b - a).abs() <= 1e-3 * a.abs(), "{key}: closed {a} vs re-enabled {b}");
    }
}

/// A small deterministic generator for the random-parameter test.
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

#[test]
fn random_reflex_parameters_give_no_nan_or_panic() {
    let mut rng = Lcg(0x5eed_1998);
    let base = ursino(Scheme::GaussSeidel, 2e-4);
    let params: Vec<(String, f64)> = base
        .network()
        .params()
        .into_iter()
        .filter(|p| p.path.starts_with("baroreflex."))
        .map(|p| (p.path, p.value))
        .collect();
    assert!(params.len() > 50, "every Table 2.11 value is a parameter ({})", params.len());
    let (mut ran, mut refused, mut unstable) = (0, 0, 0);
    for trial in 0..24 {
        let mut sim = base.clone();
        for (path, value) in &params {
            let v = if path.ends_with("_on") || path.ends_with("enabled") || path.ends_with("open_loop") {
                (rng.next() < 0.5) as u8 as f64
            } else if rng.next() < 0.1 {
                // Now and then a wild value, sign flipped or zero.
                [0.0, -value, 1e3 * value, f64::NAN][(rng.next() * 4.0) as usize % 4]
            } else {
                value * (0.2 + 4.8 * rng.next())
            };
            match sim.set_param(path, v) {
                Ok(()) => {}
                Err(e) => {
                    refused += 1;
                    assert!(!e.to_string().is_empty());
                }
            }
        }
        match sim.run_for(20.0) {
            Ok(()) => {
                ran += 1;
                let s = sim.state();
                assert!(s.volumes.iter().chain(&s.pressures).chain(&s.flows).all(|x| x.is_finite()), "trial {trial}");
                let total = sim.network().total_volume(s);
                assert!((total - 5300.0).abs() < 1e-6 * 5300.0, "trial {trial}: {total} ml");
            }
            Err(e) => {
                unstable += 1;
                // The last good state was restored: finite.
                assert!(sim.state().pressures.iter().all(|p| p.is_finite()), "trial {trial}: {e}");
            }
        }
    }
    println!("random parameters: {ran} runs finite, {unstable} stopped as unstable, {refused} values refused");
    assert!(ran > 0);
}

/// Sympathetic drive through R_sp after a carotid pressure step at t0: the
/// time of the first step at which R_sp differs from an unstepped twin.
fn first_response_time(heart_rate: f64, rate_change: Option<f64>, dt: f64) -> (f64, f64) {
    let mut a = ursino(Scheme::GaussSeidel, dt);
    a.set_param("baroreflex.open_loop", 1.0).unwrap();
    a.set_param("baroreflex.heart_period_on", 0.0).unwrap();
    a.set_param("heart_rate", heart_rate).unwrap();
    a.run_for(8.0).unwrap();
    let mut b = a.clone();
    let t0 = a.state().time;
    a.set_param("baroreflex.carotid_pressure", 150.0).unwrap();
    let r = |s: &Simulation| s.network().param("sp.resistance").unwrap();
    let mut changed_rate = false;
    while a.state().time < t0 + 4.0 {
        if let Some(hr) = rate_change
            && !changed_rate
            && a.state().time >= t0 + 1.0
        {
            a.set_param("heart_rate", hr).unwrap();
            b.set_param("heart_rate", hr).unwrap();
            changed_rate = true;
        }
        a.step();
        b.step();
        if r(&a) != r(&b) {
            return (t0, a.state().time);
        }
    }
    panic!("R_sp never responded");
}

#[test]
fn controller_delays_are_times_whatever_the_heart_rate_or_step() {
    let delay = presets::model("ursino")
        .map(|n| Simulation::new(n, Scheme::GaussSeidel, DT).unwrap().network().param("baroreflex.r_sp_delay").unwrap())
        .unwrap();
    for (hr, change, dt) in [(60.0, None, 1e-4), (120.0, None, 1e-4), (60.0, Some(130.0), 1e-4), (90.0, None, 5e-4)] {
        let (t0, t) = first_response_time(hr, change, dt);
        let lag = t - t0;
        println!("HR {hr} bpm (then {change:?}), dt {dt}: R_sp responds {lag:.4} s after the step (D = {delay} s)");
        let grid = haemolab::sim::elements::HISTORY_INTERVAL_S;
        assert!(lag >= delay - grid - dt, "responded too early: {lag} s");
        assert!(lag <= delay + grid + 2.0 * dt, "responded too late: {lag} s");
    }
}

#[test]
fn every_scheme_reaches_the_same_operating_point() {
    let mut reference = ursino(Scheme::GaussSeidel, DT);
    let gs = settled(&mut reference);
    for (scheme, dt) in [(Scheme::Jacobi, 1e-4), (Scheme::Rk4, 1e-3)] {
        let mut sim = ursino(scheme, dt);
        let m = settled(&mut sim);
        for key in ["hr_bpm", "map_mmhg", "co_l_min", "edv_ml", "esv_ml", "emax_lv", "r_sp", "vu_sv_ml", "vu_ev_ml"] {
            let (a, b) = (get(&gs, key), get(&m, key));
            println!("{scheme:?} {key:10} {b:10.4} (GS {a:10.4}, {:+.3} %)", 100.0 * (b - a) / a);
            assert!((b - a).abs() <= 5e-3 * a.abs(), "{scheme:?} {key}: {b} vs Gauss–Seidel {a}");
        }
    }
}

#[test]
fn a_controlled_parameter_set_by_hand_moves_at_once_then_the_reflex_takes_over() {
    let mut sim = ursino(Scheme::GaussSeidel, DT);
    let before = settled(&mut sim);
    sim.set_param("sp.resistance", 5.0).unwrap();
    sim.set_param("heart_rate", 100.0).unwrap();
    sim.run_for(0.01).unwrap();
    // Within the delay the effectors have not answered yet: the values hold.
    let now = effectors(&sim);
    assert!((now["r_sp"] - 5.0).abs() < 0.01, "R_sp {}", now["r_sp"]);
    assert!((now["heart_period_s"] - 0.6).abs() < 0.01, "T {}", now["heart_period_s"]);
    // Then the reflex brings them back to its operating point.
    let after = settled(&mut sim);
    for key in ["r_sp", "heart_period_s", "map_mmhg"] {
        let (a, b) = (get(&before, key), get(&after, key));
        assert!((b - a).abs() <= 1e-3 * a.abs(), "{key}: {a} before, {b} after");
    }
}
