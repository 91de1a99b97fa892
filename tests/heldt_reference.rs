//! Heldt (2002): an independent integration of the model as
//! docs/models/heldt.md states it (circuit, laws, posture, sequestration) — written from its tables, sharing no engine code — against
//! the engine's `heldt` model, supine and at 75° head-up tilt without reflex.
//!
//! The reference is the spec's volume form (§5): 12 volumes, pressures from
//! §2/§4 with the reference pressures of §6 (P_th = −4 on the thoracic
//! compartments, −P_max·sin α on sp/ll/ab), flows of §3 with the caval
//! junction's single inlet valve, classical RK4 at h = 0.5 ms (a beat of
//! 1 s is 2000 steps), beat-onset volumes settled to 1e-4 ml. Read-outs over
//! the last beat (§9): MAP, SBP, DBP, SV = LV max − min, CO, RAP = mean P_J,
//! mPAP, mean leg volume.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use haemolab::sim::{Scheme, Simulation, presets};
use std::f64::consts::PI;

const N: usize = 12;
// Compartment indices (§2 order).
const LV: usize = 0;
const A: usize = 1;
const UP: usize = 2;
const KID: usize = 3;
const SP: usize = 4;
const LL: usize = 5;
const AB: usize = 6;
const INF: usize = 7;
const SUP: usize = 8;
const RV: usize = 9;
const PA: usize = 10;
const PV: usize = 11;

/// §2: V0 [ml], C or C0 [ml/mmHg], ΔVmax [ml] (0: linear law).
const V0: [f64; N] = [50.0, 715.0, 650.0, 150.0, 1300.0, 350.0, 250.0, 75.0, 10.0, 50.0, 90.0, 490.0];
const C: [f64; N] = [0.0, 2.0, 8.0, 15.0, 55.0, 19.0, 25.0, 2.0, 15.0, 0.0, 4.3, 8.4];
const DVMAX: [f64; N] = [0.0, 0.0, 0.0, 0.0, 1500.0, 1000.0, 650.0, 0.0, 0.0, 0.0, 0.0, 0.0];
/// §2 "ref": on P_th.
const THORACIC: [bool; N] = [true, true, false, false, false, false, false, true, true, true, true, true];
const P_TH: f64 = -4.0;
const TBV: f64 = 5700.0;

struct Model {
    /// Hydrostatic bias at 90° on sp, ll, ab [mmHg] (§6), times sin α.
    bias: [f64; N],
}

impl Model {
    fn tilted(angle_deg: f64) -> Self {
        let s = angle_deg.to_radians().sin();
        let mut bias = [0.0; N];
        bias[LL] = -40.0 * s;
        bias[SP] = -7.0 * s;
        bias[AB] = -5.0 * s;
        Self { bias }
    }

    /// §4: E(τ), T = 1 s, Ts = 0.3 s.
    fn elastance(tau: f64, es: f64, ed: f64) -> f64 {
        let ts = 0.3;
        if tau <= ts {
            ed + (es - ed) / 2.0 * (1.0 - (PI * tau / ts).cos())
        } else if tau <= 1.5 * ts {
            ed + (es - ed) / 2.0 * (1.0 + (2.0 * PI * (tau - ts) / ts).cos())
        } else {
            ed
        }
    }

    fn pressures(&self, v: &[f64; N], tau: f64) -> [f64; N] {
        let mut p = [0.0; N];
        for i in 0..N {
            let reference = if THORACIC[i] { P_TH } else { 0.0 } + self.bias[i];
            let transmural = match i {
                LV => Self::elastance(tau, 2.5, 0.1) * (v[i] - V0[i]),
                RV => Self::elastance(tau, 1.0 / 1.2, 0.05) * (v[i] - V0[i]),
                _ if DVMAX[i] > 0.0 => 2.0 * DVMAX[i] / (PI * C[i]) * (PI * (v[i] - V0[i]) / (2.0 * DVMAX[i])).tan(),
                _ => (v[i] - V0[i]) / C[i],
            };
            p[i] = reference + transmural;
        }
        p
    }

    /// Junction pressure (§3).
    fn junction(p: &[f64; N]) -> f64 {
        let (g_sup, g_inf) = (1.0 / 0.060, 1.0 / 0.015);
        let p0 = (p[SUP] * g_sup + p[INF] * g_inf) / (g_sup + g_inf);
        if p0 > p[RV] { p[RV] } else { p0 }
    }

    fn derivative(&self, v: &[f64; N], tau: f64) -> [f64; N] {
        let p = self.pressures(v, tau);
        let diode = |up: f64, down: f64, r: f64| (up - down).max(0.0) / r;
        let lin = |up: f64, down: f64, r: f64| (up - down) / r;
        let pj = Self::junction(&p);
        let mut d = [0.0; N];
        let mut flow = |from: usize, to: usize, q: f64| {
            d[from] -= q;
            d[to] += q;
        };
        flow(LV, A, diode(p[LV], p[A], 0.006));
        flow(A, UP, lin(p[A], p[UP], 3.9));
        flow(A, KID, lin(p[A], p[KID], 4.1));
        flow(A, SP, lin(p[A], p[SP], 3.0));
        flow(A, LL, lin(p[A], p[LL], 3.6));
        flow(UP, SUP, diode(p[UP], p[SUP], 0.23));
        flow(KID, AB, lin(p[KID], p[AB], 0.30));
        flow(SP, AB, lin(p[SP], p[AB], 0.18));
        flow(LL, AB, diode(p[LL], p[AB], 0.30));
        flow(AB, INF, lin(p[AB], p[INF], 0.010));
        flow(SUP, RV, lin(p[SUP], pj, 0.060));
        flow(INF, RV, lin(p[INF], pj, 0.015));
        flow(RV, PA, diode(p[RV], p[PA], 0.003));
        flow(PA, PV, lin(p[PA], p[PV], 0.080));
        flow(PV, LV, diode(p[PV], p[LV], 0.010));
        d
    }
}

#[derive(Debug, Clone, Copy)]
struct Readouts {
    map: f64,
    sbp: f64,
    dbp: f64,
    sv: f64,
    co: f64,
    rap: f64,
    mpap: f64,
    ll_mean: f64,
}

const H: f64 = 5e-4;
const STEPS_PER_BEAT: usize = 2000;

/// Settles the reference; returns the last beat's read-outs, the beats taken
/// and the total volume drift.
fn reference(angle_deg: f64) -> (Readouts, usize, f64) {
    let m = Model::tilted(angle_deg);
    // Guessed pressures (5 mmHg transmural in vessels, relaxed ventricles),
    // splanchnic volume adjusted to TBV.
    let mut v = [0.0; N];
    for i in 0..N {
        v[i] = if C[i] > 0.0 { V0[i] + C[i] * 5.0 } else { V0[i] + 60.0 };
    }
    v[SP] = 0.0;
    let rest: f64 = v.iter().sum();
    v[SP] = TBV - rest;
    let mut beats = 0;
    loop {
        let start = v;
        let (mut sum_pa, mut sum_pj, mut sum_ppa, mut sum_ll) = (0.0, 0.0, 0.0, 0.0);
        let (mut sbp, mut dbp, mut vmax, mut vmin) = (f64::MIN, f64::MAX, f64::MIN, f64::MAX);
        for n in 0..STEPS_PER_BEAT {
            let tau = n as f64 * H;
            let k1 = m.derivative(&v, tau);
            let mut y = v;
            (0..N).for_each(|i| y[i] = v[i] + 0.5 * H * k1[i]);
            let k2 = m.derivative(&y, tau + 0.5 * H);
            (0..N).for_each(|i| y[i] = v[i] + 0.5 * H * k2[i]);
            let k3 = m.derivative(&y, tau + 0.5 * H);
            (0..N).for_each(|i| y[i] = v[i] + H * k3[i]);
            let k4 = m.derivative(&y, tau + H);
            (0..N).for_each(|i| v[i] += H / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
            // Samples at the step ends (τ = 0 is the previous beat's end).
            let p = m.pressures(&v, tau + H);
            sum_pa += p[A];
            sum_pj += Model::junction(&p);
            sum_ppa += p[PA];
            sum_ll += v[LL];
            sbp = sbp.max(p[A]);
            dbp = dbp.min(p[A]);
            vmax = vmax.max(v[LV]);
            vmin = vmin.min(v[LV]);
        }
        beats += 1;
        let change = (0..N).map(|i| (v[i] - start[i]).abs()).fold(0.0, f64::max);
        if change < 1e-4 || beats >= 3000 {
            let k = STEPS_PER_BEAT as f64;
            let sv = vmax - vmin;
            let r = Readouts {
                map: sum_pa / k,
                sbp,
                dbp,
                sv,
                co: sv * 60.0 / 1000.0,
                rap: sum_pj / k,
                mpap: sum_ppa / k,
                ll_mean: sum_ll / k,
            };
            let drift = (v.iter().sum::<f64>() - TBV) / TBV;
            return (r, beats, drift);
        }
    }
}

fn engine(angle_deg: f64, scheme: Scheme, dt: f64) -> Readouts {
    let netlist = presets::model("heldt").expect("heldt model");
    let mut sim = Simulation::new(netlist, scheme, dt).expect("simulation");
    // The core model (§1–§7): reflex frozen at its basal values.
    sim.set_param("reflex.enabled", 0.0).expect("reflex off");
    if angle_deg != 0.0 {
        sim.set_param("tilt.angle", angle_deg).expect("tilt");
    }
    let converged = sim.settle(3000).expect("settles");
    assert!(converged, "engine did not settle at {angle_deg}°");
    let b = sim.last_beat().expect("a beat");
    let m = b.metrics(sim.network());
    let get = |k: &str| m.get(k).copied().flatten().unwrap_or_else(|| panic!("no metric {k}"));
    Readouts {
        map: get("a_p_mean_mmhg"),
        sbp: get("a_p_max_mmhg"),
        dbp: get("a_p_min_mmhg"),
        sv: get("sv_ml"),
        co: get("co_l_min"),
        rap: get("junction_p_mean_mmhg"),
        mpap: get("pa_p_mean_mmhg"),
        ll_mean: get("ll_v_mean_ml"),
    }
}

/// Relative difference, against a floor for quantities near zero (RAP).
fn rel(a: f64, b: f64, floor: f64) -> f64 {
    (a - b).abs() / b.abs().max(floor)
}

fn compare(angle_deg: f64) -> (Readouts, Readouts) {
    let (r, beats, drift) = reference(angle_deg);
    assert!(beats < 3000, "reference did not settle at {angle_deg}°");
    assert!(drift.abs() < 1e-12, "reference volume drift {drift:e}");
    let mut worst = 0.0_f64;
    for (scheme, dt) in [(Scheme::GaussSeidel, 1e-4), (Scheme::Rk4, 1e-3)] {
        let e = engine(angle_deg, scheme, dt);
        println!("{angle_deg}° {}: engine {e:?}\n    reference {r:?} ({beats} beats)", scheme.name());
        let pairs = [
            ("MAP", e.map, r.map, 1.0),
            ("SBP", e.sbp, r.sbp, 1.0),
            ("DBP", e.dbp, r.dbp, 1.0),
            ("SV", e.sv, r.sv, 1.0),
            ("CO", e.co, r.co, 0.1),
            // RAP within 0.5 % of a 5 mmHg scale (it is near zero).
            ("RAP", e.rap, r.rap, 5.0),
            ("mPAP", e.mpap, r.mpap, 1.0),
            ("ll volume", e.ll_mean, r.ll_mean, 1.0),
        ];
        for (name, got, want, floor) in pairs {
            let d = rel(got, want, floor);
            worst = worst.max(d);
            assert!(
                d < 5e-3,
                "{angle_deg}° {}: {name} engine {got:.4} vs reference {want:.4} ({:.3} %)",
                scheme.name(),
                100.0 * d
            );
        }
    }
    println!("{angle_deg}°: worst relative difference {:.3} %", 100.0 * worst);
    (engine(angle_deg, Scheme::GaussSeidel, 1e-4), r)
}

#[test]
fn supine_agrees_with_the_reference_and_is_physiological() {
    let (e, _) = compare(0.0);
    // A resting adult: MAP 70–105 mmHg, CO 4–7 L/min, SV 60–110 ml,
    // RAP (P_J, absolute) −2–8 mmHg, mPAP 10–25 mmHg.
    assert!((70.0..105.0).contains(&e.map), "MAP {}", e.map);
    assert!((4.0..7.0).contains(&e.co), "CO {}", e.co);
    assert!((60.0..110.0).contains(&e.sv), "SV {}", e.sv);
    assert!((-2.0..8.0).contains(&e.rap), "RAP {}", e.rap);
    assert!((10.0..25.0).contains(&e.mpap), "mPAP {}", e.mpap);
}

#[test]
fn tilt_75_without_reflex_agrees_and_pools_blood_in_the_legs() {
    let (tilt, _) = compare(75.0);
    let supine = engine(0.0, Scheme::GaussSeidel, 1e-4);
    let pooled = tilt.ll_mean - supine.ll_mean;
    assert!((200.0..1000.0).contains(&pooled), "legs gain {pooled} ml");
    assert!(tilt.sv < 0.8 * supine.sv, "SV {} → {}", supine.sv, tilt.sv);
    assert!(tilt.co < 0.8 * supine.co, "CO {} → {}", supine.co, tilt.co);
    assert!(tilt.map < supine.map - 10.0, "MAP {} → {}", supine.map, tilt.map);
}
