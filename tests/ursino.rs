//! Ursino (1998) under carotid baroreflex control (issue 10): the engine's
//! own checks — the self-check against the basal values of Tables 2.9–2.10,
//! open loop, the frozen reflex, volume conservation with moving unstressed
//! volumes in every scheme, random reflex parameters, and time-based delays.
//! Core only: `cargo test --no-default-features --test ursino -- --nocapture`.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::BTreeMap;

use haemolab::sim::{Scheme, Simulation, presets};

const DT: f64 = 1e-4;

fn ursino(scheme: Scheme, dt: f64) -> Simulation {
    Simulation::new(presets::model("ursino").unwrap(), scheme, dt).unwrap()
}

/// Settles (fast path) and returns the last beat's metrics.
fn settled(sim: &mut Simulation) -> BTreeMap<String, Option<f64>> {
    let converged = sim.settle_reflex().unwrap();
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
