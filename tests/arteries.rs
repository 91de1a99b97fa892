//! The 1D arterial tree against known answers: Boileau et al. 2015 case 1 (wave speed,
//! its peak criterion, viscous decay of Eq. 15), linear reflection theory at a
//! bifurcation, the exact steady solution in a uniform tube, the Windkessel's mean
//! pressure and the mass balance at the periodic state, second-order grid convergence,
//! the rest state of the tapered ADAN56, and the lumped R, L, C of thesis eq. 2.12–2.14.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::f64::consts::PI;

use haemolab::sim::arteries::network::{Inflow, Outlet};
use haemolab::sim::arteries::readout::{self, SiteReadout};
use haemolab::sim::arteries::tube_law::{self, TubeLaw};
use haemolab::sim::arteries::{self, ArterialTree, BuildOptions, NetworkFile};

const MMHG: f64 = 133.322;

fn built(file: &NetworkFile, options: &BuildOptions) -> ArterialTree {
    ArterialTree::new(file, options).unwrap()
}

/// Sets dt to the largest stable value that lands exactly on `t`.
fn align_dt(tree: &mut ArterialTree, t: f64) -> u64 {
    let n = (t / tree.dt_stable()).ceil();
    tree.set_dt(t / n).unwrap();
    n as u64
}

/// Position \[m\] and height \[Pa above `base`\] of the pressure peak along a vessel
/// (parabolic refinement at the largest node).
fn spatial_peak(tree: &ArterialTree, v: usize, base: f64) -> (f64, f64) {
    let p = tree.pressures(v);
    let dx = tree.vessels()[v].dx;
    let (i, _) = p.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).unwrap();
    assert!(i > 0 && i + 1 < p.len(), "the peak is at the vessel's end");
    let (l, c, r) = (p[i - 1] - base, p[i] - base, p[i + 1] - base);
    let shift = 0.5 * (l - r) / (l - 2.0 * c + r);
    (dx * (i as f64 + shift), c - 0.25 * (l - r) * shift)
}

/// Boileau case 1 with viscosity `mu` \[mPa·s\]: peak (position, height) at 0.1 s and 1.5 s.
fn case1_peaks(mu: f64) -> ((f64, f64), (f64, f64)) {
    let mut file = arteries::network("boileau-single-pulse").unwrap();
    file.blood.mu_mpa_s = mu;
    let mut tree = built(&file, &BuildOptions::default());
    let n = align_dt(&mut tree, 0.1);
    tree.run(n).unwrap();
    let early = spatial_peak(&tree, 0, 0.0);
    tree.run(14 * n).unwrap();
    assert!((tree.time() - 1.5).abs() < 1e-9);
    (early, spatial_peak(&tree, 0, 0.0))
}

#[test]
fn case1_pulse_travels_at_the_moens_korteweg_speed_and_keeps_its_height_without_viscosity() {
    let c0 = tube_law::moens_korteweg(400e3, 1.5e-3, 0.01, 1050.0);
    assert!((c0 - 6.17).abs() < 0.005, "c0 = {c0}");
    let ((x1, p1), (x2, p2)) = case1_peaks(0.0);
    let speed = (x2 - x1) / 1.4;
    eprintln!("case 1: peak speed {speed} m/s (c0 {c0}), peak {p1} → {p2} Pa ({:+e})", p2 / p1 - 1.0);
    assert!((speed / c0 - 1.0).abs() < 0.002, "peak speed {speed} m/s vs c0 {c0} m/s");
    // Boileau et al.'s criterion: the inviscid peak changes by less than 0.9 % from 0.1 to 1.5 s.
    assert!((p2 / p1 - 1.0).abs() < 0.009, "peak {p1} Pa → {p2} Pa");
}

#[test]
fn case1_viscous_decay_follows_boileau_eq_15() {
    let (_, (x_inv, p_inv)) = case1_peaks(0.0);
    let (_, (x_visc, p_visc)) = case1_peaks(4.0);
    assert!((x_inv - x_visc).abs() < 0.05, "peaks at {x_inv} m and {x_visc} m");
    let (zeta, mu, rho, a0) = (9.0, 4e-3, 1050.0, PI * 1e-4);
    let c0 = tube_law::moens_korteweg(400e3, 1.5e-3, 0.01, rho);
    let expected = (-(zeta + 2.0) * PI * mu * x_visc / (rho * c0 * a0)).exp();
    let ratio = p_visc / p_inv;
    eprintln!("case 1 viscous: ratio {ratio} at x = {x_visc} m, Eq. 15 {expected} ({:+e})", ratio / expected - 1.0);
    assert!((ratio / expected - 1.0).abs() < 0.01, "viscous/inviscid {ratio} vs Eq. 15 {expected}");
}

fn reflection_network() -> NetworkFile {
    let text = r#"{
      "name": "bifurcation-reflection", "blood": { "rho_kg_m3": 1050, "mu_mPa_s": 0 },
      "defaults": { "zeta": 2, "alpha": 1, "p_ref_mmHg": 0, "p_init_mmHg": 0, "dx_mm": 2.5 },
      "inflow": { "kind": "gaussian", "peak_ml_s": 1.0, "centre_s": 0.05, "rate_per_s2": 1e4 },
      "duration_s": 0.8,
      "vessels": [
        { "id": "parent", "from": 1, "to": 2, "length_mm": 2000, "r_prox_mm": 10, "r_dist_mm": 10, "E_kPa": 400, "h_mm": 1 },
        { "id": "d5", "from": 2, "to": 3, "length_mm": 1000, "r_prox_mm": 5, "r_dist_mm": 5, "E_kPa": 400, "h_mm": 1,
          "outlet": { "kind": "absorbing" } },
        { "id": "d6", "from": 2, "to": 4, "length_mm": 1000, "r_prox_mm": 6, "r_dist_mm": 6, "E_kPa": 400, "h_mm": 1,
          "outlet": { "kind": "absorbing" } } ],
      "sites": { "parent_mid": ["parent", 0.5], "d5_mid": ["d5", 0.5], "d6_mid": ["d6", 0.5] }
    }"#;
    NetworkFile::from_json(text).unwrap()
}

#[test]
fn bifurcation_reflects_and_transmits_as_linear_theory() {
    // 1.25 mm: the scheme's own damping over the reflected wave's extra 2 m stays ≪ 0.5 %.
    let file = reflection_network();
    let mut tree = built(&file, &BuildOptions { dx_mm: Some(1.25), ..BuildOptions::default() });
    let n = align_dt(&mut tree, 0.8);
    let probes: Vec<_> =
        ["parent_mid", "d5_mid", "d6_mid"].iter().map(|s| (s.to_string(), tree.site(s).unwrap())).collect();
    let traces = readout::record(&mut tree, &probes, n).unwrap();
    let admittance = |r: f64| {
        let law = TubeLaw::elastic(400e3, 1e-3, r, 0.0);
        let a = law.a_ref();
        a / (1050.0 * law.wave_speed(a, 1050.0))
    };
    let (yp, yd) = (admittance(0.010), admittance(0.005) + admittance(0.006));
    let r_theory = (yp - yd) / (yp + yd);
    let peak = |tr: &readout::SiteTrace, from: f64, to: f64| {
        tr.t.iter().zip(&tr.p).filter(|(t, _)| **t >= from && **t < to).map(|(_, p)| *p).fold(f64::MIN, f64::max)
    };
    // Incident peak at the parent's middle near 0.25 s, reflected near 0.65 s.
    let incident = peak(&traces[0], 0.0, 0.45);
    let reflected = peak(&traces[0], 0.45, 0.8);
    let r = reflected / incident;
    eprintln!("reflection {r} (theory {r_theory})");
    assert!((r / r_theory - 1.0).abs() < 0.005, "R = {r} vs theory {r_theory}");
    for tr in &traces[1..] {
        let t = peak(tr, 0.0, 0.8) / incident;
        eprintln!("transmission {}: {t} (theory {})", tr.name, 1.0 + r_theory);
        assert!((t / (1.0 + r_theory) - 1.0).abs() < 0.005, "{}: T = {t} vs theory {}", tr.name, 1.0 + r_theory);
    }
}

#[test]
fn steady_flow_matches_the_exact_steady_solution_and_the_outlet_resistance() {
    let text = r#"{
      "name": "steady-tube", "blood": { "rho_kg_m3": 1050, "mu_mPa_s": 4 },
      "defaults": { "zeta": 2, "alpha": 1.3333333333333333, "p_ref_mmHg": 0, "p_init_mmHg": 18.75, "dx_mm": 1 },
      "inflow": { "kind": "constant", "q_ml_s": 5.0, "ramp_s": 0.1 },
      "duration_s": 1.5,
      "vessels": [ { "id": "tube", "from": 1, "to": 2, "length_mm": 200, "r_prox_mm": 2, "r_dist_mm": 2,
                     "E_kPa": 400, "h_mm": 0.3, "outlet": { "kind": "resistance", "R_mmHg_s_ml": 3.75, "p_out_mmHg": 1.0 } } ]
    }"#;
    let file = NetworkFile::from_json(text).unwrap();
    let mut tree = built(&file, &BuildOptions::default());
    let n = align_dt(&mut tree, 1.5);
    tree.run(n).unwrap();
    let (q, p) = (tree.flows(0), tree.pressures(0));
    let q_in = 5e-6;
    assert!(q.iter().all(|x| (x / q_in - 1.0).abs() < 1e-6), "flow not uniform: {:?}", &q[..3]);
    let r_out = 3.75 * MMHG / 1e-6;
    let p_out = 1.0 * MMHG;
    let p_end = p[p.len() - 1];
    assert!(((p_end - p_out) / (r_out * q_in) - 1.0).abs() < 1e-6, "outlet {p_end} Pa");
    // Exact steady solution: (c² − αu²) dA/dx = −K_R Q/A from the outlet back to the inlet (RK4).
    let law = tree.laws(0)[0];
    let (rho, alpha) = (1050.0, 4.0 / 3.0);
    let k_r = tube_law::friction_coefficient(2.0, 4e-3, rho);
    let slope = |a: f64| {
        let c2 = law.wave_speed(a, rho).powi(2);
        let u = q_in / a;
        -k_r * q_in / a / (c2 - alpha * u * u)
    };
    let steps = 20_000;
    let h = -0.2 / steps as f64;
    let mut a = law.area(p_end).unwrap();
    for _ in 0..steps {
        let k1 = slope(a);
        let k2 = slope(a + 0.5 * h * k1);
        let k3 = slope(a + 0.5 * h * k2);
        let k4 = slope(a + h * k3);
        a += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
    }
    let exact_drop = law.pressure(a) - p_end;
    let drop = p[0] - p_end;
    eprintln!("steady drop {drop} Pa, exact {exact_drop} Pa, relative {:e}", drop / exact_drop - 1.0);
    assert!((drop / exact_drop - 1.0).abs() < 1e-4, "drop {drop} Pa vs exact {exact_drop} Pa");
    // Close to Poiseuille's 8μLQ/(πr⁴) at the distended radius of the outlet.
    let r_out = (law.area(p_end).unwrap() / PI).sqrt();
    let poiseuille = 8.0 * 4e-3 * 0.2 * q_in / (PI * r_out.powi(4));
    assert!((exact_drop / poiseuille - 1.0).abs() < 0.05, "exact {exact_drop} Pa vs Poiseuille {poiseuille} Pa");
}

fn case4(options: &BuildOptions) -> ArterialTree {
    built(&arteries::network("boileau-aortic-bifurcation").unwrap(), options)
}

#[test]
fn windkessel_means_and_mass_balance_at_the_periodic_state() {
    let mut tree = case4(&BuildOptions::default());
    let probes: Vec<_> = [("inlet", "aorta", 0.0), ("out_R", "iliac_R", 1.0), ("out_L", "iliac_L", 1.0)]
        .iter()
        .map(|(name, v, f)| (name.to_string(), tree.probe(tree.file().vessel_index(v).unwrap(), *f)))
        .collect();
    let steps = tree.steps_per_period().unwrap();
    tree.run(19 * steps).unwrap();
    let v0 = tree.volume();
    let mut r2_flow = [0.0; 2];
    let mut traces = Vec::new();
    for (name, probe) in &probes {
        traces.push(readout::SiteTrace {
            name: name.clone(),
            probe: *probe,
            t: vec![],
            p: vec![],
            q: vec![],
            a: vec![],
        });
    }
    for _ in 0..steps {
        tree.step().unwrap();
        for tr in &mut traces {
            let (p, q, a) = tree.sample(&tr.probe);
            tr.t.push(tree.time());
            tr.p.push(p);
            tr.q.push(q);
            tr.a.push(a);
        }
        for (k, (_, _, out, _, _)) in tree.outlet_states().iter().enumerate() {
            r2_flow[k] += out / steps as f64;
        }
    }
    let period = tree.period().unwrap();
    let mean = |x: &[f64]| x.iter().sum::<f64>() / x.len() as f64;
    let q_in = mean(&traces[0].q);
    assert!((q_in / 7.9853e-6 - 1.0).abs() < 1e-3, "mean inflow {q_in}");
    let (r1, r2) = (6.8123e7, 3.1013e9);
    let mut q_wk = 0.0;
    for (k, tr) in traces[1..].iter().enumerate() {
        let (p_mean, q_mean) = (mean(&tr.p), mean(&tr.q));
        eprintln!("{}: mean P / ((R1+R2) Q) − 1 = {:e}", tr.name, p_mean / ((r1 + r2) * q_mean) - 1.0);
        assert!((p_mean / ((r1 + r2) * q_mean) - 1.0).abs() < 1e-3, "{}: {p_mean} Pa vs (R1+R2)Q", tr.name);
        assert!((r2_flow[k] / q_mean - 1.0).abs() < 1e-3, "{}: through R2 {} vs in {q_mean}", tr.name, r2_flow[k]);
        q_wk += q_mean;
    }
    // Volume of the vessels and the capacitors; what leaves goes through the R2s.
    let dv = tree.volume() - v0;
    let balance = (q_in - dv / period - (r2_flow[0] + r2_flow[1])) / q_in;
    eprintln!("mass balance {balance:e} of the inflow; into the Windkessels {:e}", q_wk / q_in - 1.0);
    assert!((q_wk / q_in - 1.0).abs() < 1e-3);
    assert!(balance.abs() < 1e-3, "mass balance off by {balance} of the inflow");
    // And the two iliacs carry the same flow (symmetric network).
    assert!((mean(&traces[1].q) / mean(&traces[2].q) - 1.0).abs() < 1e-9);
}

/// Case 4 pressures \[mmHg\] at its sites during the second beat, on the coarse grid's steps.
fn case4_second_beat(dx_mm: f64, steps_per_beat: u64) -> Vec<f64> {
    let mut tree = case4(&BuildOptions { dx_mm: Some(dx_mm), ..BuildOptions::default() });
    tree.set_dt(1.1 / steps_per_beat as f64).unwrap();
    let names = ["inlet", "aorta_mid", "junction", "iliac_mid"];
    let probes: Vec<_> = names.iter().map(|s| (s.to_string(), tree.site(s).unwrap())).collect();
    let run = readout::run_beats(&mut tree, 2, &probes).unwrap();
    let stride = (steps_per_beat / 50) as usize;
    run.traces.iter().flat_map(|tr| tr.p.iter().skip(stride - 1).step_by(stride).map(|p| p / MMHG)).collect()
}

#[test]
fn halving_the_grid_converges_at_second_order() {
    let coarse = case4(&BuildOptions { dx_mm: Some(5.0), ..BuildOptions::default() });
    let n = (50.0 * (1.1 / coarse.dt_stable() / 50.0).ceil()) as u64;
    let p5 = case4_second_beat(5.0, n);
    let p25 = case4_second_beat(2.5, 2 * n);
    let p125 = case4_second_beat(1.25, 4 * n);
    let diff = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    let (e1, e2) = (diff(&p5, &p25), diff(&p25, &p125));
    eprintln!("grid: 5 → 2.5 mm {e1} mmHg, 2.5 → 1.25 mm {e2} mmHg, ratio {}", e1 / e2);
    assert!(e2 < 0.5, "halving 2.5 → 1.25 mm changes pressures by {e2} mmHg");
    assert!(e1 / e2 > 3.0, "changes {e1} → {e2} mmHg: ratio {} (second order: ~4)", e1 / e2);
}

#[test]
fn tapered_adan56_at_rest_stays_at_rest() {
    let mut file = arteries::network("adan56").unwrap();
    file.inflow = Inflow::Constant { q_ml_s: 0.0, ramp_s: 0.1 };
    file.duration_s = Some(1.0);
    file.defaults.p_init_mmhg = Some(100.0);
    for v in &mut file.vessels {
        if let Some(Outlet::Wk3 { p_out, .. }) = &mut v.outlet {
            *p_out = 100.0;
        }
    }
    let mut tree = built(&file, &BuildOptions::default());
    let n = align_dt(&mut tree, 1.0);
    tree.run(n).unwrap();
    let worst = (0..tree.vessels().len()).flat_map(|v| tree.flows(v).iter().map(|q| q.abs())).fold(0.0, f64::max);
    eprintln!("ADAN56 at rest: largest |Q| after 1 s {worst:e} m³/s");
    assert!(worst < 1e-12, "largest flow after 1 s at rest: {worst} m³/s");
}

#[test]
fn lumped_r_l_c_of_a_vessel_follow_thesis_2_12_to_2_14() {
    // r = 1 cm, l = 10 cm, E = 400 kPa, h = 1 mm, μ = 4 mPa·s, ρ = 1050 kg/m³, written out.
    let lumped = tube_law::lumped(0.01, 0.1, 400e3, 1e-3, 4e-3, 1050.0);
    assert!((lumped.resistance / 1.018_591_6e5 - 1.0).abs() < 1e-6, "R {}", lumped.resistance);
    assert!((lumped.inertance / 3.342_254_e5 - 1.0).abs() < 1e-6, "L {}", lumped.inertance);
    assert!((lumped.compliance / 1.178_097_2e-9 - 1.0).abs() < 1e-6, "C {}", lumped.compliance);
    // The vessel's ∫ 2√A/β dx at A_ref is exactly eq. 2.14 for a uniform vessel.
    let file = reflection_network();
    let tree = built(&file, &BuildOptions::default());
    for (v, r) in [(0, 0.010), (1, 0.005), (2, 0.006)] {
        let l = tree.vessels()[v].length;
        let c = tube_law::lumped(r, l, 400e3, 1e-3, 0.0, 1050.0).compliance;
        assert!((tree.vessel_compliance(v) / c - 1.0).abs() < 1e-12, "vessel {v}");
    }
}

#[test]
fn formaggia_single_artery_pulse_travels_faster_and_damps_less_than_linear_theory() {
    let file = arteries::network("formaggia-single").unwrap();
    let mut tree = built(&file, &BuildOptions::default());
    let n = align_dt(&mut tree, 0.25);
    let names = ["x0", "x_quarter", "x_half", "x_three_quarters", "x_end"];
    let probes: Vec<_> = names.iter().map(|s| (s.to_string(), tree.site(s).unwrap())).collect();
    let traces = readout::record(&mut tree, &probes, n).unwrap();
    let peak = |tr: &readout::SiteTrace| tr.p.iter().copied().fold(f64::MIN, f64::max);
    let crossing = |tr: &readout::SiteTrace, level: f64| {
        let i = tr.p.iter().position(|p| *p >= level).unwrap();
        tr.t[i - 1] + (tr.t[i] - tr.t[i - 1]) * (level - tr.p[i - 1]) / (tr.p[i] - tr.p[i - 1])
    };
    let peaks: Vec<f64> = traces.iter().map(peak).collect();
    assert!((peaks[0] / 2000.0 - 1.0).abs() < 1e-3, "inlet peak {}", peaks[0]);
    assert!(peaks.windows(2).all(|w| w[1] < w[0]), "peaks {peaks:?}");
    let (rho, mu, r0, h, e, l) = (1021.0, 3.5e-3, 0.005, 5e-4, 3e5, 0.15);
    let c0 = tube_law::moens_korteweg(e, h, r0, rho);
    let a0 = PI * r0 * r0;
    let travel = crossing(&traces[4], 1000.0) - crossing(&traces[0], 1000.0);
    assert!(travel < l / c0 && travel > 0.9 * l / c0, "50 % travel {travel} s vs L/c0 {} s", l / c0);
    let damping = (-tube_law::friction_coefficient(2.0, mu, rho) * l / (2.0 * c0 * a0)).exp();
    let ratio = peaks[4] / peaks[0];
    assert!(ratio >= damping && ratio < 1.0, "peak ratio {ratio} vs linear damping {damping}");
}

#[test]
fn every_built_in_network_loads_and_takes_steps() {
    for name in arteries::networks() {
        let file = arteries::network(name).unwrap();
        let mut tree = built(&file, &BuildOptions { dx_mm: Some(5.0), ..BuildOptions::default() });
        tree.run(200).unwrap();
        let p = tree.pressures(0);
        assert!(p.iter().all(|x| x.is_finite()), "{name}");
        for site in file.sites.keys() {
            assert!(tree.site(site).is_some(), "{name}: site {site}");
        }
    }
}

#[test]
fn bad_networks_are_refused_with_a_reason() {
    let good = reflection_network();
    let mut no_outlet = good.clone();
    no_outlet.vessels[1].outlet = None;
    let mut two_inlets = good.clone();
    two_inlets.vessels[2].from = 9;
    let mut bad_radius = good.clone();
    bad_radius.vessels[0].r_prox_mm = -1.0;
    let mut unknown_site = good.clone();
    unknown_site.sites.insert("nowhere".into(), ("no_such_vessel".into(), 0.5));
    for (case, file, words) in [
        ("no outlet", no_outlet, "no outlet"),
        ("two inlets", two_inlets, "more than one inlet"),
        ("bad radius", bad_radius, "must be positive"),
        ("unknown site", unknown_site, "no vessel"),
    ] {
        let err = ArterialTree::new(&file, &BuildOptions::default()).unwrap_err();
        assert!(err.0.contains(words), "{case}: {err}");
    }
    assert!(NetworkFile::from_json("{\"name\": 1}").is_err());
    assert!(arteries::network("no-such-network").is_err());
}

#[test]
fn a_run_that_breaks_down_keeps_its_last_good_state() {
    let mut file = arteries::network("boileau-single-pulse").unwrap();
    // A huge, steep inflow: the wave breaks and the solution fails.
    file.inflow = Inflow::Gaussian { peak_ml_s: 5e6, centre_s: 0.01, rate_per_s2: 1e6 };
    let mut tree = built(&file, &BuildOptions { dx_mm: Some(20.0), ..BuildOptions::default() });
    let mut failed = None;
    for _ in 0..20_000 {
        let (t, a) = (tree.time(), tree.areas(0).to_vec());
        if let Err(e) = tree.step() {
            failed = Some(e);
            assert_eq!(tree.time(), t);
            assert_eq!(tree.areas(0), &a[..]);
            break;
        }
    }
    assert!(failed.is_some(), "the steep pulse never failed");
}

#[test]
fn beat_read_outs_of_the_aortic_bifurcation() {
    let mut tree = case4(&BuildOptions::default());
    let names = ["inlet", "aorta_mid", "iliac_mid"];
    let probes: Vec<_> = names.iter().map(|s| (s.to_string(), tree.site(s).unwrap())).collect();
    let run = readout::run_beats(&mut tree, 20, &probes).unwrap();
    assert!(run.residual_mmhg < 0.05, "not periodic: {} mmHg", run.residual_mmhg);
    let r: Vec<SiteReadout> = run.traces.iter().map(|tr| SiteReadout::of_beat(tr, 1.1).unwrap()).collect();
    for s in &r {
        assert!(s.sys_mmhg > s.mean_mmhg && s.mean_mmhg > s.dia_mmhg, "{s:?}");
    }
    // Arrival later downstream; the apparent PWV is above the slower vessel's wave speed
    // (≈ 6.1 m/s at diastole): the near outlets' reflections steepen the upstroke everywhere.
    let (a, m, b) = (r[0].arrival_20_s.unwrap(), r[1].arrival_20_s.unwrap(), r[2].arrival_20_s.unwrap());
    assert!(a < m && m < b, "arrivals {a} {m} {b}");
    let pwv = readout::pulse_wave_velocity(&r[0], &r[2]).unwrap();
    eprintln!("case 4: residual {} mmHg, PWV inlet → iliac mid {pwv} m/s, {r:?}", run.residual_mmhg);
    assert!(pwv > 6.0, "PWV {pwv} m/s");
    // The wave-speed PWV at the diastolic state: P_dia ≈ P_d, so ≈ the Moens–Korteweg speeds
    // of the given E, h, r over the path (8.6 cm of aorta, 4.25 cm of iliac).
    let c_aorta = tube_law::moens_korteweg(500e3, 1.032e-3, 8.6e-3, 1060.0);
    let c_iliac = tube_law::moens_korteweg(700e3, 0.72e-3, 6e-3, 1060.0);
    let expected_pwv = 0.1285 / (0.086 / c_aorta + 0.0425 / c_iliac);
    let theory = readout::wave_speed_pwv(&tree, &run, &probes[0].1, &probes[2].1).unwrap();
    eprintln!("case 4: wave-speed PWV {theory} m/s, Moens–Korteweg over the path {expected_pwv} m/s");
    assert!((theory / expected_pwv - 1.0).abs() < 0.01, "wave-speed PWV {theory} vs {expected_pwv} m/s");
    // Mean pressure at the inlet ≈ mean inflow × (R1 + R2)/2 plus the small friction drop.
    let expected = 7.9853e-6 * (6.8123e7 + 3.1013e9) / 2.0 / MMHG;
    assert!(r[0].mean_mmhg > expected && r[0].mean_mmhg < expected + 0.5, "mean {} vs {expected}", r[0].mean_mmhg);
}

// The command line is native only (not built for wasm32).
#[cfg(not(target_arch = "wasm32"))]
#[test]
fn the_arteries_command_prints_read_outs_and_refuses_bad_arguments() {
    let args = |a: &[&str]| a.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let list = haemolab::cli::run(&args(&["arteries"])).unwrap();
    for name in arteries::networks() {
        assert!(list.contains(name), "{list}");
    }
    let text = haemolab::cli::run(&args(&[
        "arteries",
        "boileau-aortic-bifurcation",
        "--beats",
        "3",
        "--pwv",
        "inlet:iliac_mid",
        "--trace",
        "aorta_mid",
    ]))
    .unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    for key in
        ["network", "nodes", "dt_s", "beats", "steps", "periodic_residual_mmhg", "sites", "pwv", "lumped", "traces"]
    {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    let site = &v["sites"]["aorta_mid"];
    for key in ["sys_mmhg", "dia_mmhg", "mean_mmhg", "q_mean_ml_s", "arrival_20_s", "path_mm"] {
        assert!(site[key].is_number(), "aorta_mid.{key}: {site}");
    }
    assert_eq!(v["steps"].as_u64().unwrap(), 3 * case4(&BuildOptions::default()).steps_per_period().unwrap());
    assert!(v["pwv"][0]["pwv_m_s"].is_number() && v["pwv"][0]["pwv_wave_speed_m_s"].is_number());
    // About one sample per millisecond (every round(1 ms/Δt) steps) over the 1.1 s beat.
    let t: Vec<f64> = v["traces"][0]["t_s"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    assert_eq!(t.len(), v["traces"][0]["p_mmhg"].as_array().unwrap().len());
    let spacing = t[1] - t[0];
    assert!((0.5e-3..1.5e-3).contains(&spacing), "trace spacing {spacing} s");
    assert!(t[t.len() - 1] - t[0] > 1.1 - 2.0 * spacing, "trace covers {} s", t[t.len() - 1] - t[0]);
    let pulse: serde_json::Value =
        serde_json::from_str(&haemolab::cli::run(&args(&["arteries", "formaggia-single"])).unwrap()).unwrap();
    let x0 = pulse["sites"]["x0"]["peak_mmhg"].as_f64().unwrap();
    assert!((x0 / (2000.0 / MMHG) - 1.0).abs() < 1e-3, "inlet peak {x0} mmHg");
    for bad in [
        &["arteries", "no-such-network"][..],
        &["arteries", "adan56", "--trace", "nowhere"],
        &["arteries", "adan56", "--dx", "0"],
        &["arteries", "adan56", "--junction", "sideways"],
        &["arteries", "formaggia-single", "--beats", "2"],
        &["arteries", "adan56", "--pwv", "carotid_R_mid"],
    ] {
        let err = haemolab::cli::run(&args(bad)).unwrap_err();
        assert_eq!(err.code, 2, "{bad:?}: {}", err.message);
    }
}
