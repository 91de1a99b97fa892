//! Smith et al. (2004) models: septal interaction, pericardium, inertial valves.
//!
//! - agreement (0.5 %) of every read-out between the default scheme at dt 1e-4
//!   and an independent, hand-wired RK4 integration of docs/models/smith.md at
//!   h = 1e-5 s (its own parameters, septum solve and valve logic), for both
//!   parameter sets;
//! - volume conservation over 1000 beats;
//! - physiology: R_pul ↑, pericardial constraint ↑, thoracic pressure −4 → 0;
//! - the scenarios' directional claims on the Smith models;
//! - the septum solver's robustness and the netlist checks;
//! - a comparison table (ours vs Smith's Table 2.5 vs Wiggers targets),
//!   printed and written to `target/smith-report.md`.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::needless_range_loop, missing_docs)]

use std::collections::BTreeMap;
use std::fmt::Write as _;

use haemolab::sim::elements::{Edpvr, ElastanceChamber, SeptalCoupling};
use haemolab::sim::presets;
use haemolab::sim::{Netlist, Network, Scheme, Simulation};

// ---------------------------------------------------------------------------
// Independent reference: the Smith equations wired by hand.
// ---------------------------------------------------------------------------

const PA: f64 = 133.322;

/// Every parameter in mmHg, ml, s.
#[derive(Clone, Copy, Debug)]
struct P {
    ees_lvf: f64,
    p0_lvf: f64,
    l_lvf: f64,
    ees_rvf: f64,
    p0_rvf: f64,
    l_rvf: f64,
    ees_spt: f64,
    vd_spt: f64,
    p0_spt: f64,
    l_spt: f64,
    p0_pcd: f64,
    v0_pcd: f64,
    l_pcd: f64,
    e_ao: f64,
    e_vc: f64,
    e_pa: f64,
    e_pu: f64,
    r_mt: f64,
    r_av: f64,
    r_tc: f64,
    r_pv: f64,
    r_pul: f64,
    r_sys: f64,
    l_mt: f64,
    l_av: f64,
    l_tc: f64,
    l_pv: f64,
    p_th: f64,
    c: f64,
}

/// docs/models/smith.md, thesis set, converted from SI here.
fn thesis_params() -> P {
    let e = |x: f64| x * 1e-6 / PA;
    P {
        ees_lvf: e(377e6),
        p0_lvf: 9.07 / PA,
        l_lvf: 33000e-6,
        ees_rvf: e(87.8e6),
        p0_rvf: 20.7 / PA,
        l_rvf: 23000e-6,
        ees_spt: e(6500e6),
        vd_spt: 2.0,
        p0_spt: 148.0 / PA,
        l_spt: 435000e-6,
        p0_pcd: 66.7 / PA,
        v0_pcd: 200.0,
        l_pcd: 30000e-6,
        e_ao: e(98e6),
        e_vc: e(1.29e6),
        e_pa: e(44.5e6),
        e_pu: e(0.85e6),
        r_mt: e(2.33e6),
        r_av: e(5.33e6),
        r_tc: e(3.3e6),
        r_pv: e(1e6),
        r_pul: e(19.3e6),
        r_sys: e(139.6e6),
        l_mt: e(1.3e4),
        l_av: e(5e4),
        l_tc: e(1.3e4),
        l_pv: e(2e4),
        p_th: -4.0,
        c: 0.27,
    }
}

/// docs/models/smith-2004.md (CellML), already clinical.
fn cellml_params() -> P {
    P {
        ees_lvf: 2.8798,
        p0_lvf: 0.1203,
        l_lvf: 0.033,
        ees_rvf: 0.585,
        p0_rvf: 0.2157,
        l_rvf: 0.023,
        ees_spt: 48.754,
        vd_spt: 2.0,
        p0_spt: 1.1101,
        l_spt: 0.435,
        p0_pcd: 0.5003,
        v0_pcd: 200.0,
        l_pcd: 0.03,
        e_ao: 0.6913,
        e_vc: 0.0059,
        e_pa: 0.369,
        e_pu: 0.0073,
        r_mt: 0.0158,
        r_av: 0.0180,
        r_tc: 0.0237,
        r_pv: 0.0055,
        r_pul: 0.1552,
        r_sys: 1.0889,
        l_mt: 7.6968e-5,
        l_av: 1.2189e-4,
        l_tc: 8.0093e-5,
        l_pv: 1.4868e-4,
        p_th: -4.0,
        c: 0.375,
    }
}

const PERIOD: f64 = 0.75;

/// Reference state: volumes lv ao vc rv pa pu; inertial flows tv pv mv av; valve modes.
#[derive(Clone, Copy, Debug)]
struct RefState {
    v: [f64; 6],
    q: [f64; 4],
    open: [bool; 4],
}

struct Reference {
    p: P,
    spt_guess: f64,
}

/// What the reference sees at one instant.
#[derive(Clone, Copy, Debug)]
struct Algebraic {
    pressure: [f64; 6],
    v_spt: f64,
    p_peri: f64,
}

fn wall(ees: f64, vd: f64, p0: f64, lambda: f64, v0: f64, v: f64, e: f64) -> (f64, f64) {
    let x = (lambda * (v - v0)).exp();
    (e * ees * (v - vd) + (1.0 - e) * p0 * (x - 1.0), e * ees + (1.0 - e) * p0 * lambda * x)
}

impl Reference {
    fn new(p: P) -> Self {
        Self { p, spt_guess: p.vd_spt }
    }

    fn activation(&self, tb: f64) -> f64 {
        (-80.0 * (tb - self.p.c).powi(2)).exp()
    }

    /// Septum: plain Newton from the last root to full precision; bisection on
    /// a wide bracket if Newton misbehaves.
    fn septum(&mut self, v_lv: f64, v_rv: f64, e: f64) -> f64 {
        let p = self.p;
        let r = |x: f64| {
            let (ps, es) = wall(p.ees_spt, p.vd_spt, p.p0_spt, p.l_spt, p.vd_spt, x, e);
            let (pl, el) = wall(p.ees_lvf, 0.0, p.p0_lvf, p.l_lvf, 0.0, v_lv - x, e);
            let (pr, er) = wall(p.ees_rvf, 0.0, p.p0_rvf, p.l_rvf, 0.0, v_rv + x, e);
            (ps - pl + pr, es + el + er)
        };
        let mut x = self.spt_guess;
        for _ in 0..50 {
            let (f, df) = r(x);
            let dx = f / df;
            x -= dx;
            if !x.is_finite() {
                break;
            }
            if dx.abs() < 1e-13 {
                self.spt_guess = x;
                return x;
            }
        }
        let (mut lo, mut hi) = (-v_rv - 1000.0, v_lv + 1000.0);
        assert!(r(lo).0 < 0.0 && r(hi).0 > 0.0, "reference bracket");
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if r(mid).0 > 0.0 { hi = mid } else { lo = mid }
        }
        self.spt_guess = 0.5 * (lo + hi);
        self.spt_guess
    }

    fn algebraic(&mut self, v: &[f64; 6], e: f64) -> Algebraic {
        let p = self.p;
        let [lv, ao, vc, rv, pa, pu] = *v;
        let x = self.septum(lv, rv, e);
        let p_lvf = wall(p.ees_lvf, 0.0, p.p0_lvf, p.l_lvf, 0.0, lv - x, e).0;
        let p_rvf = wall(p.ees_rvf, 0.0, p.p0_rvf, p.l_rvf, 0.0, rv + x, e).0;
        let p_peri = p.p0_pcd * ((p.l_pcd * (lv + rv - p.v0_pcd)).exp() - 1.0) + p.p_th;
        Algebraic {
            pressure: [
                p_lvf + p_peri,
                p.e_ao * ao,
                p.e_vc * vc,
                p_rvf + p_peri,
                p.e_pa * pa + p.p_th,
                p.e_pu * pu + p.p_th,
            ],
            v_spt: x,
            p_peri,
        }
    }

    /// (dV/dt, dQ/dt) with the valve modes fixed.
    fn rhs(&mut self, s: &RefState, tb: f64) -> ([f64; 6], [f64; 4]) {
        let p = self.p;
        let a = self.algebraic(&s.v, self.activation(tb));
        let [p_lv, p_ao, p_vc, p_rv, p_pa, p_pu] = a.pressure;
        let q_pul = (p_pa - p_pu) / p.r_pul;
        let q_sys = (p_ao - p_vc) / p.r_sys;
        let [q_tv, q_pv, q_mv, q_av] = s.q;
        let drops = [p_vc - p_rv, p_rv - p_pa, p_pu - p_lv, p_lv - p_ao];
        let rl = [(p.r_tc, p.l_tc), (p.r_pv, p.l_pv), (p.r_mt, p.l_mt), (p.r_av, p.l_av)];
        let mut dq = [0.0; 4];
        for k in 0..4 {
            if s.open[k] {
                dq[k] = (drops[k] - rl[k].0 * s.q[k]) / rl[k].1;
            }
        }
        let dv = [q_mv - q_av, q_av - q_sys, q_sys - q_tv, q_tv - q_pv, q_pv - q_pul, q_pul - q_mv];
        (dv, dq)
    }

    /// One classical RK4 step; then the valve logic: an open valve whose flow
    /// reached zero shuts (flow clamped), a shut valve with a forward drop opens.
    fn step(&mut self, s: &mut RefState, tb: f64, h: f64) {
        let add = |s: &RefState, dv: &[f64; 6], dq: &[f64; 4], c: f64| {
            let mut out = *s;
            for i in 0..6 {
                out.v[i] += c * dv[i];
            }
            for k in 0..4 {
                out.q[k] += c * dq[k];
            }
            out
        };
        let (v1, q1) = self.rhs(s, tb);
        let (v2, q2) = self.rhs(&add(s, &v1, &q1, 0.5 * h), tb + 0.5 * h);
        let (v3, q3) = self.rhs(&add(s, &v2, &q2, 0.5 * h), tb + 0.5 * h);
        let (v4, q4) = self.rhs(&add(s, &v3, &q3, h), tb + h);
        for i in 0..6 {
            s.v[i] += h / 6.0 * (v1[i] + 2.0 * v2[i] + 2.0 * v3[i] + v4[i]);
        }
        for k in 0..4 {
            s.q[k] += h / 6.0 * (q1[k] + 2.0 * q2[k] + 2.0 * q3[k] + q4[k]);
        }
        let a = self.algebraic(&s.v, self.activation(tb + h));
        let [p_lv, p_ao, p_vc, p_rv, p_pa, p_pu] = a.pressure;
        let drops = [p_vc - p_rv, p_rv - p_pa, p_pu - p_lv, p_lv - p_ao];
        for k in 0..4 {
            if s.open[k] && s.q[k] <= 0.0 {
                s.open[k] = false;
                s.q[k] = 0.0;
            } else if !s.open[k] && drops[k] > 0.0 {
                s.open[k] = true;
            }
        }
    }

    /// Runs `beats` beats of `steps` steps each from `s` (at a beat start);
    /// returns the read-outs of the last beat.
    fn run(&mut self, s: &mut RefState, beats: usize, steps: usize) -> BTreeMap<&'static str, f64> {
        let h = PERIOD / steps as f64;
        let mut out = BTreeMap::new();
        for beat in 0..beats {
            let last = beat + 1 == beats;
            let mut st = Stats::default();
            let a0 = self.algebraic(&s.v, self.activation(0.0));
            st.sample(s, &a0, 0.0);
            for n in 0..steps {
                self.step(s, n as f64 * h, h);
                if last {
                    let a = self.algebraic(&s.v, self.activation((n + 1) as f64 * h));
                    st.sample(s, &a, h);
                }
            }
            if last {
                out = st.finish();
                // EDP: the relaxed LV's pressure (activation 0) at the volumes of EDV.
                out.insert("edp_mmhg", self.algebraic(&st.v_at_vmax, 0.0).pressure[0]);
            }
        }
        out
    }
}

/// Beat statistics of the reference (same definitions as the analyzer).
#[derive(Default)]
struct Stats {
    lv_max: Option<f64>,
    lv_min: f64,
    rv_max: f64,
    rv_min: f64,
    lv_int: f64,
    rv_int: f64,
    ao_max: f64,
    ao_min: f64,
    ao_int: f64,
    pa_max: f64,
    pa_min: f64,
    pa_int: f64,
    pu_int: f64,
    vc_int: f64,
    spt_min: f64,
    spt_max: f64,
    peri_int: f64,
    forward: f64,
    /// Every volume at the LV's EDV (its relaxed pressure there is the EDP).
    v_at_vmax: [f64; 6],
    time: f64,
}

impl Stats {
    fn sample(&mut self, s: &RefState, a: &Algebraic, w: f64) {
        let [lv, _, _, rv, _, _] = s.v;
        let [_, ao, vc, _, pa, pu] = a.pressure;
        if self.lv_max.is_none() {
            self.lv_max = Some(f64::NEG_INFINITY);
            (self.lv_min, self.rv_max, self.rv_min) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY);
            (self.ao_max, self.ao_min, self.pa_max, self.pa_min) =
                (f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY);
            (self.spt_min, self.spt_max) = (f64::INFINITY, f64::NEG_INFINITY);
        }
        // The first moment of the largest volume (it stays there through the
        // isovolumic contraction, while the other volumes move on).
        if lv > self.lv_max.unwrap_or(f64::NEG_INFINITY) {
            self.v_at_vmax = s.v;
        }
        self.lv_max = self.lv_max.map(|m| m.max(lv));
        self.lv_min = self.lv_min.min(lv);
        self.rv_max = self.rv_max.max(rv);
        self.rv_min = self.rv_min.min(rv);
        self.ao_max = self.ao_max.max(ao);
        self.ao_min = self.ao_min.min(ao);
        self.pa_max = self.pa_max.max(pa);
        self.pa_min = self.pa_min.min(pa);
        self.spt_min = self.spt_min.min(a.v_spt);
        self.spt_max = self.spt_max.max(a.v_spt);
        self.lv_int += lv * w;
        self.rv_int += rv * w;
        self.ao_int += ao * w;
        self.pa_int += pa * w;
        self.pu_int += pu * w;
        self.vc_int += vc * w;
        self.peri_int += a.p_peri * w;
        self.forward += s.q[3] * w;
        self.time += w;
    }

    fn finish(&self) -> BTreeMap<&'static str, f64> {
        let t = self.time;
        let edv = self.lv_max.unwrap_or(0.0);
        let sv = edv - self.lv_min;
        BTreeMap::from([
            ("sv_ml", sv),
            ("ef", sv / edv),
            ("co_l_min", self.forward * 60.0 / t / 1000.0),
            ("edv_ml", edv),
            ("esv_ml", self.lv_min),
            ("sbp_mmhg", self.ao_max),
            ("dbp_mmhg", self.ao_min),
            ("map_mmhg", self.ao_int / t),
            ("pa_p_max_mmhg", self.pa_max),
            ("pa_p_min_mmhg", self.pa_min),
            ("pa_p_mean_mmhg", self.pa_int / t),
            ("pu_p_mean_mmhg", self.pu_int / t),
            ("vc_p_mean_mmhg", self.vc_int / t),
            ("lv_v_mean_ml", self.lv_int / t),
            ("rv_v_max_ml", self.rv_max),
            ("rv_v_min_ml", self.rv_min),
            ("rv_v_mean_ml", self.rv_int / t),
            ("spt_v_min_ml", self.spt_min),
            ("spt_v_max_ml", self.spt_max),
            ("peri_p_mean_mmhg", self.peri_int / t),
        ])
    }
}

// ---------------------------------------------------------------------------
// Helpers on the engine.
// ---------------------------------------------------------------------------

fn settled(netlist: Netlist, scheme: Scheme, dt: f64) -> Simulation {
    let mut sim = Simulation::new(netlist, scheme, dt).unwrap();
    assert!(sim.run_to_steady_state(3000, 1e-8).unwrap(), "{} did not settle", sim.network().netlist().name);
    sim
}

fn metrics(sim: &Simulation) -> BTreeMap<String, f64> {
    sim.last_beat().unwrap().metrics(sim.network()).into_iter().filter_map(|(k, v)| v.map(|v| (k, v))).collect()
}

fn model_with(name: &str, sets: &[(&str, f64)]) -> Netlist {
    let mut network = Network::new(presets::model(name).unwrap()).unwrap();
    let mut state = network.initial_state();
    for (path, value) in sets {
        network.set_param(path, *value, &mut state).unwrap();
    }
    network.netlist().clone()
}

fn steady_metrics(name: &str, sets: &[(&str, f64)]) -> BTreeMap<String, f64> {
    metrics(&settled(model_with(name, sets), Scheme::GaussSeidel, 1e-4))
}

const COMPARED: &[&str] = &[
    "sv_ml",
    "ef",
    "co_l_min",
    "edv_ml",
    "esv_ml",
    "edp_mmhg",
    "sbp_mmhg",
    "dbp_mmhg",
    "map_mmhg",
    "pa_p_mean_mmhg",
    "pu_p_mean_mmhg",
    "vc_p_mean_mmhg",
    "spt_v_min_ml",
    "spt_v_max_ml",
    "peri_p_mean_mmhg",
];

/// Engine (default scheme, dt 1e-4) and reference read-outs for one model.
fn engine_and_reference(name: &str, p: P) -> (BTreeMap<String, f64>, BTreeMap<&'static str, f64>) {
    let sim = settled(presets::model(name).unwrap(), Scheme::default(), 1e-4);
    let ours = metrics(&sim);
    // Start the reference on the engine's periodic state (any start converges
    // to the same orbit; this one only saves beats), then let it settle.
    let st = sim.state();
    let net = sim.network();
    let idx = |n: &str| (0..net.compartment_count()).find(|&i| net.compartment_name(i) == n).unwrap();
    let cdx = |n: &str| (0..net.connection_count()).find(|&j| net.connection_name(j) == n).unwrap();
    let mut s = RefState {
        v: ["lv", "ao", "vc", "rv", "pa", "pu"].map(|n| st.volumes[idx(n)]),
        q: ["tv", "pv", "mv", "av"].map(|n| st.flows[cdx(n)]),
        open: ["tv", "pv", "mv", "av"].map(|n| st.open[cdx(n)]),
    };
    let mut reference = Reference::new(p);
    let theirs = reference.run(&mut s, 30, 75_000);
    (ours, theirs)
}

fn check_agreement(name: &str, p: P) {
    let (ours, theirs) = engine_and_reference(name, p);
    let mut worst = (0.0, "");
    for key in COMPARED {
        let (a, b) = (ours[*key], theirs[key]);
        // A pressure near 0 (EDP with the thorax at −4 mmHg) is compared per mmHg.
        let scale = if key.ends_with("_mmhg") { b.abs().max(1.0) } else { b.abs() };
        let rel = (a - b).abs() / scale;
        eprintln!("{name:>10} {key:<18} engine {a:>12.5} reference {b:>12.5} rel {rel:.2e}");
        if rel > worst.0 {
            worst = (rel, key);
        }
    }
    assert!(worst.0 < 5e-3, "{name}: {} differs by {:.3} %", worst.1, worst.0 * 100.0);
}

// ---------------------------------------------------------------------------
// Tests.
// ---------------------------------------------------------------------------

#[test]
fn thesis_set_agrees_with_independent_integration() {
    check_agreement("smith", thesis_params());
}

#[test]
fn cellml_set_agrees_with_independent_integration() {
    check_agreement("smith-2004", cellml_params());
}

#[test]
fn presets_match_model_md_values() {
    // The JSON holds what the reference hand-wires (both sets).
    for (name, p) in [("smith", thesis_params()), ("smith-2004", cellml_params())] {
        let net = Network::new(presets::model(name).unwrap()).unwrap();
        let close = |path: &str, want: f64| {
            let got = net.param(path).unwrap();
            assert!((got - want).abs() <= 1e-9 * want.abs().max(1e-9), "{name} {path}: {got} vs {want}");
        };
        close("lv.ees", p.ees_lvf);
        close("lv.p0", p.p0_lvf);
        close("lv.lambda", p.l_lvf);
        close("rv.ees", p.ees_rvf);
        close("rv.p0", p.p0_rvf);
        close("rv.lambda", p.l_rvf);
        close("spt.ees", p.ees_spt);
        close("spt.vd", p.vd_spt);
        close("spt.v0", p.vd_spt);
        close("spt.p0", p.p0_spt);
        close("spt.lambda", p.l_spt);
        close("pcd.p0", p.p0_pcd);
        close("pcd.v0", p.v0_pcd);
        close("pcd.lambda", p.l_pcd);
        close("ao.compliance", 1.0 / p.e_ao);
        close("vc.compliance", 1.0 / p.e_vc);
        close("pa.compliance", 1.0 / p.e_pa);
        close("pu.compliance", 1.0 / p.e_pu);
        for (v, r, l) in
            [("mv", p.r_mt, p.l_mt), ("av", p.r_av, p.l_av), ("tv", p.r_tc, p.l_tc), ("pv", p.r_pv, p.l_pv)]
        {
            close(&format!("{v}.resistance"), r);
            close(&format!("{v}.inertance"), l);
        }
        close("pul.resistance", p.r_pul);
        close("sys.resistance", p.r_sys);
        close("thorax.pressure", p.p_th);
        close("driver.c", p.c);
        close("driver.b", 80.0);
        close("stressed_volume", 1500.0);
    }
}

#[test]
fn volume_is_conserved_over_1000_beats() {
    for name in ["smith", "smith-2004"] {
        let mut sim = Simulation::new(presets::model(name).unwrap(), Scheme::GaussSeidel, 1e-4).unwrap();
        let v0 = sim.network().total_volume(sim.state());
        while sim.state().clock.beats < 1000 {
            sim.step_unobserved();
        }
        let drift = (sim.network().total_volume(sim.state()) - v0) / v0;
        eprintln!("{name}: relative volume drift over 1000 beats {drift:.2e}");
        assert!(drift.abs() < 1e-9, "{name}: drift {drift:e}");
        assert!(sim.check_health().is_ok());
    }
}

#[test]
fn rk4_conserves_volume_and_agrees_with_gauss_seidel() {
    let name = "smith-2004";
    let rk4 = settled(presets::model(name).unwrap(), Scheme::Rk4, 1e-3);
    let v0 = 1500.0;
    let drift = (rk4.network().total_volume(rk4.state()) - v0) / v0;
    assert!(drift.abs() < 1e-9, "rk4 drift {drift:e}");
    let gs = steady_metrics(name, &[]);
    let rk = metrics(&rk4);
    for key in ["sv_ml", "edv_ml", "map_mmhg", "pa_p_mean_mmhg", "spt_v_max_ml"] {
        let rel = (gs[key] - rk[key]).abs() / rk[key].abs();
        assert!(rel < 5e-3, "{key}: gs {} rk4 {}", gs[key], rk[key]);
    }
}

#[test]
fn raising_pulmonary_resistance_raises_rv_pressure() {
    for name in ["smith", "smith-2004"] {
        let base = steady_metrics(name, &[]);
        let r = Network::new(presets::model(name).unwrap()).unwrap().param("pul.resistance").unwrap();
        let high = steady_metrics(name, &[("pul.resistance", 2.0 * r)]);
        assert!(high["rv_p_max_mmhg"] > base["rv_p_max_mmhg"] + 5.0, "{name}: {high:?}");
        assert!(high["rv_edp_mmhg"] > base["rv_edp_mmhg"], "{name}");
    }
}

#[test]
fn raising_pulmonary_resistance_moves_the_septum_toward_the_lv() {
    for name in ["smith", "smith-2004"] {
        let base = steady_metrics(name, &[]);
        let r = Network::new(presets::model(name).unwrap()).unwrap().param("pul.resistance").unwrap();
        let high = steady_metrics(name, &[("pul.resistance", 2.0 * r)]);
        assert!(high["spt_v_min_ml"] < base["spt_v_min_ml"], "{name}: V_spt min");
        assert!(high["spt_v_max_ml"] < base["spt_v_max_ml"], "{name}: V_spt max");
    }
}

#[test]
fn raising_the_pericardial_constraint_lowers_both_edv_and_sv() {
    for name in ["smith", "smith-2004"] {
        let base = steady_metrics(name, &[]);
        // The sac's slack volume V0 falls by 50 ml (P0 alone is ambiguous: Smith's law
        // gives a slack sac a suction of up to −P0, which scales with P0 too).
        let v0 = Network::new(presets::model(name).unwrap()).unwrap().param("pcd.v0").unwrap();
        let stiff = steady_metrics(name, &[("pcd.v0", v0 - 50.0)]);
        for key in ["edv_ml", "rv_edv_ml", "sv_ml", "rv_sv_ml"] {
            assert!(stiff[key] < base[key], "{name}: {key} {} → {}", base[key], stiff[key]);
        }
    }
}

#[test]
fn thoracic_pressure_from_minus_4_to_0_lowers_cardiac_output() {
    for name in ["smith", "smith-2004"] {
        let base = steady_metrics(name, &[]);
        let zero = steady_metrics(name, &[("thorax.pressure", 0.0)]);
        assert!(zero["co_l_min"] < base["co_l_min"], "{name}: {} → {}", base["co_l_min"], zero["co_l_min"]);
        // P_th reaches the ventricles once, through the pericardium.
        assert!((zero["peri_p_mean_mmhg"] - base["peri_p_mean_mmhg"] - 4.0).abs() < 1.0, "{name}");
    }
}

#[test]
fn scenarios_keep_their_claims_on_smith_models() {
    for name in ["smith", "smith-2004"] {
        let scenarios = presets::scenarios_for(name);
        let names: Vec<&str> = scenarios.iter().map(|s| s.name.as_str()).collect();
        for want in [
            "systolic-dysfunction",
            "aortic-stenosis",
            "heart-block",
            "tamponade",
            "pulmonary-hypertension",
            "diastolic-dysfunction",
            "aortic-insufficiency",
            "aortic-regurgitation-mild",
            "aortic-regurgitation-moderate",
            "aortic-regurgitation-severe",
            "mitral-regurgitation",
            "tricuspid-regurgitation",
            "hfpef",
            "tachycardia",
        ] {
            assert!(names.contains(&want), "{name} lacks {want}");
        }
        let base = steady_metrics(name, &[]);
        for s in &scenarios {
            let netlist = presets::model_with_scenario(name, Some(&s.name)).unwrap();
            let m = metrics(&settled(netlist, Scheme::GaussSeidel, 1e-4));
            for e in s.expect.iter().filter(|e| e.applies_to(name)) {
                let (b, x) = (base[&e.metric], m[&e.metric]);
                let ok = match e.change {
                    presets::Direction::Increase => x > b,
                    presets::Direction::Decrease => x < b,
                };
                assert!(ok, "{name} / {}: {} {b} → {x} should {:?}", s.name, e.metric, e.change);
            }
        }
    }
}

#[test]
fn septum_solver_is_robust_from_any_start() {
    let p = cellml_params();
    let wall_law = |ees, p0, lambda| ElastanceChamber {
        ees,
        vd: 0.0,
        edpvr: Edpvr::Exponential { p0, lambda, v0: 0.0 },
        k_r: 0.0,
    };
    let lvf = wall_law(p.ees_lvf, p.p0_lvf, p.l_lvf);
    let rvf = wall_law(p.ees_rvf, p.p0_rvf, p.l_rvf);
    let spt = SeptalCoupling {
        left: "lv".into(),
        right: "rv".into(),
        ees: p.ees_spt,
        vd: 2.0,
        p0: p.p0_spt,
        lambda: p.l_spt,
        v0: 2.0,
    };
    for &(v_lv, v_rv) in &[(94.68, 90.73), (150.0, 40.0), (40.0, 200.0), (5.0, 5.0), (300.0, 300.0)] {
        for &e in &[0.0, 0.3, 1.0] {
            let reference = spt.solve(&lvf, &rvf, v_lv, v_rv, e, 2.0).volume;
            for &guess in &[2.0, -1e3, 1e3, 1e8, -1e8, f64::NAN, f64::INFINITY] {
                let sol = spt.solve(&lvf, &rvf, v_lv, v_rv, e, guess);
                assert!(sol.iterations < 200, "no convergence from {guess}: {sol:?}");
                assert!(
                    (sol.volume - reference).abs() < 1e-8,
                    "{v_lv} {v_rv} {e} from {guess}: {sol:?} vs {reference}"
                );
                let residual = spt.pressure(sol.volume, e) - sol.p_left + sol.p_right;
                assert!(residual.abs() < 1e-6, "residual {residual}");
            }
        }
    }
    // Warm start: one or two evaluations from the last root.
    let first = spt.solve(&lvf, &rvf, 100.0, 100.0, 0.5, 2.0);
    let again = spt.solve(&lvf, &rvf, 100.01, 99.99, 0.5, first.volume);
    assert!(again.iterations <= 3, "{again:?}");
}

#[test]
fn netlist_checks_name_the_coupling() {
    let text = presets::MODEL_FILES.iter().find(|(n, _)| *n == "smith").unwrap().1;
    let base: serde_json::Value = serde_json::from_str(text).unwrap();
    let broken = |edit: &dyn Fn(&mut serde_json::Value)| {
        let mut v = base.clone();
        edit(&mut v);
        Netlist::from_json(&v.to_string()).unwrap_err()
    };
    let e = broken(&|v| v["external_pressures"][0]["compartments"] = serde_json::json!(["pa", "pu", "lv"]));
    assert_eq!(e.element, "coupling \"pcd\"", "{e}");
    assert!(e.message.contains("twice"), "{e}");
    let e = broken(&|v| v["couplings"][0]["law"]["right"] = serde_json::json!("pa"));
    assert_eq!(e.element, "coupling \"spt\"", "{e}");
    let e = broken(&|v| v["couplings"][0]["law"]["left"] = serde_json::json!("nowhere"));
    assert_eq!(e.element, "coupling \"spt\"", "{e}");
    let e = broken(&|v| v["couplings"][1]["law"]["external"] = serde_json::json!("gravity"));
    assert_eq!(e.element, "coupling \"pcd\"", "{e}");
    let e = broken(&|v| v["couplings"][0]["law"]["ees"] = serde_json::json!(-1.0));
    assert_eq!(e.element, "coupling \"spt\"", "{e}");
    let e = broken(&|v| v["couplings"][1]["name"] = serde_json::json!("lv"));
    assert!(e.element.contains("lv") && e.message.contains("duplicated"), "{e}");
}

#[test]
fn smith_report_table() {
    // Smith's reported model values and the Wiggers targets (Table 2.5).
    let rows: [(&str, f64, f64); 10] = [
        ("Aortic pressure amplitude [mmHg]", 41.407, 40.0),
        ("Aortic pressure mean [mmHg]", 119.168, 100.0),
        ("PA pressure amplitude [mmHg]", 20.414, 17.0),
        ("PA pressure mean [mmHg]", 20.314, 16.5),
        ("LV volume amplitude [ml]", 69.508, 70.0),
        ("LV volume mean [ml]", 84.042, 80.0),
        ("RV volume amplitude [ml]", 69.569, 70.0),
        ("RV volume mean [ml]", 121.185, 80.0),
        ("PU pressure mean [mmHg]", 10.112, 2.0),
        ("VC pressure mean [mmHg]", 1.050, 2.0),
    ];
    let ours = |name: &str| {
        let m = steady_metrics(name, &[]);
        [
            m["ao_p_max_mmhg"] - m["ao_p_min_mmhg"],
            m["ao_p_mean_mmhg"],
            m["pa_p_max_mmhg"] - m["pa_p_min_mmhg"],
            m["pa_p_mean_mmhg"],
            m["lv_v_max_ml"] - m["lv_v_min_ml"],
            m["lv_v_mean_ml"],
            m["rv_v_max_ml"] - m["rv_v_min_ml"],
            m["rv_v_mean_ml"],
            m["pu_p_mean_mmhg"],
            m["vc_p_mean_mmhg"],
        ]
    };
    let (a, b) = (ours("smith"), ours("smith-2004"));
    let mut t = String::new();
    let _ = writeln!(
        t,
        "| Read-out | `smith` (thesis set) | `smith-2004` (CellML) | Smith's model [Table 2.5] | Wiggers target | smith − target | smith-2004 − target |"
    );
    let _ = writeln!(t, "|---|---:|---:|---:|---:|---:|---:|");
    for (k, (label, reported, target)) in rows.iter().enumerate() {
        let _ = writeln!(
            t,
            "| {label} | {:.1} | {:.1} | {reported:.1} | {target:.1} | {:+.1} | {:+.1} |",
            a[k],
            b[k],
            a[k] - target,
            b[k] - target
        );
    }
    println!("{t}");
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("target");
    let _ = std::fs::create_dir_all(&dir);
    std::fs::write(dir.join("smith-report.md"), &t).unwrap();
    for v in a.iter().chain(&b) {
        assert!(v.is_finite());
    }
}

// ---------------------------------------------------------------------------
// The leaking inertial valve (regurgitation on the Smith models).
// ---------------------------------------------------------------------------

/// Two fixed pressures joined by a leaking inertial valve: ΔP = 10 − 90 mmHg.
fn valve_between_boundaries(k: f64) -> Netlist {
    Netlist::from_json(&valve_between_boundaries_json(k)).unwrap()
}

fn valve_between_boundaries_json(k: f64) -> String {
    let json = serde_json::json!({
        "name": "valve-test", "heart_rate_bpm": 80.0, "driver": { "kind": "off" },
        "compartments": [
            { "name": "up", "law": { "kind": "boundary", "pressure": 10.0 } },
            { "name": "down", "law": { "kind": "boundary", "pressure": 90.0 } }
        ],
        "connections": [
            { "name": "v", "from": "up", "to": "down",
              "law": { "kind": "inertial_valve", "resistance": 0.04, "inertance": 4e-4, "backflow_factor": k } }
        ]
    });
    json.to_string()
}

#[test]
fn leaking_inertial_valve_backflow_relaxes_to_dp_over_kr() {
    // L dQ/dt = ΔP − kR·Q from Q = 0: Q(t) = Q∞(1 − e^{−t/τ}), Q∞ = ΔP/(kR) = −80/0.8
    // = −100 ml/s, τ = L/(kR) = 0.5 ms.
    let (dp, k, r, l) = (-80.0, 20.0, 0.04, 4e-4);
    let (q_inf, tau) = (dp / (k * r), l / (k * r));
    let exact = |t: f64| q_inf * (1.0 - (-t / tau).exp());
    let flow_at = |scheme: Scheme, dt: f64, t_end: f64| {
        let mut sim = Simulation::new(valve_between_boundaries(k), scheme, dt).unwrap();
        assert!(!sim.state().open[0], "starts shut (backflow mode)");
        while sim.state().time < t_end - 1e-12 {
            sim.step();
        }
        (sim.state().flows[0], sim.state().time)
    };
    // Every scheme reaches the leaky valve's backflow ΔP/(kR).
    for scheme in Scheme::ALL {
        let (q, _) = flow_at(scheme, 1e-4, 0.05);
        assert!((q - q_inf).abs() < 1e-9, "{}: {q} vs {q_inf}", scheme.name());
    }
    // The transient: RK4 to its order, Gauss–Seidel to first order.
    let mut errors = Vec::new();
    for dt in [2e-4, 1e-4, 5e-5] {
        let (q, t) = flow_at(Scheme::Rk4, dt, 1e-3);
        errors.push((q - exact(t)).abs());
    }
    let orders: Vec<f64> = errors.windows(2).map(|e| (e[0] / e[1]).log2()).collect();
    eprintln!("leaky inertial valve transient, rk4 errors {errors:?}, orders {orders:.2?}");
    assert!(errors[2] < 1e-3 && orders.iter().all(|&p| p > 3.5 && p < 5.0), "{errors:?} {orders:?}");
    let (q, t) = flow_at(Scheme::GaussSeidel, 1e-5, 1e-3);
    assert!((q - exact(t)).abs() < 0.02 * q_inf.abs(), "gauss-seidel {q} vs {}", exact(t));
}

#[test]
fn backflow_factor_is_validated_and_infinity_makes_the_valve_competent() {
    let e = Netlist::from_json(&valve_between_boundaries_json(0.0)).unwrap_err();
    assert!(e.element.contains("\"v\"") && e.message.contains("backflow_factor"), "{e}");
    let mut sim = Simulation::new(presets::model("smith").unwrap(), Scheme::GaussSeidel, 1e-4).unwrap();
    assert_eq!(sim.network().param("av.backflow_factor").unwrap(), f64::INFINITY);
    for bad in [0.0, -3.0, f64::NAN] {
        assert!(sim.set_param("av.backflow_factor", bad).is_err(), "{bad}");
    }
    sim.set_param("av.backflow_factor", 20.0).unwrap();
    assert_eq!(sim.network().param("av.backflow_factor").unwrap(), 20.0);
    assert!(sim.network().netlist().to_json().contains("\"backflow_factor\": 20.0"));
    sim.set_param("av.backflow_factor", f64::INFINITY).unwrap();
    assert!(!sim.network().netlist().to_json().contains("backflow_factor"), "competent again: no factor saved");
}

/// Volumes after one beat from the preset's start, `smith` with leaking
/// aortic and mitral valves, at `steps` RK4 steps per beat.
fn leaky_smith_volumes(steps: usize) -> Vec<f64> {
    let netlist = model_with("smith", &[("av.backflow_factor", 5.0), ("mv.backflow_factor", 5.0)]);
    let mut sim = Simulation::new(netlist, Scheme::Rk4, PERIOD / steps as f64).unwrap();
    while sim.state().time < PERIOD - 1e-9 {
        sim.step_unobserved();
    }
    assert!((sim.state().time - PERIOD).abs() < 1e-9);
    sim.state().volumes.clone()
}

#[test]
fn rk4_keeps_fourth_order_with_leaking_inertial_valves() {
    // Below the stiffness cap at every step tried (2·L/(k·R) = 2.2 ms for the mitral backflow).
    let reference = leaky_smith_volumes(12800);
    let total: f64 = reference.iter().sum();
    assert!((total - 1500.0).abs() < 1e-9 * 1500.0, "volume {total}");
    let mut points = Vec::new();
    for steps in [400usize, 800, 1600, 3200] {
        let v = leaky_smith_volumes(steps);
        let err = v.iter().zip(&reference).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        points.push((PERIOD / steps as f64, err));
    }
    let orders: Vec<f64> = points.windows(2).map(|p| (p[0].1 / p[1].1).ln() / (p[0].0 / p[1].0).ln()).collect();
    eprintln!("leaky smith, rk4 (dt, max volume error ml): {points:?}, orders {orders:.2?}");
    let fitted = orders.iter().sum::<f64>() / orders.len() as f64;
    assert!(fitted > 3.5 && fitted < 5.0, "fitted order {fitted}: {points:?}");
}

#[test]
fn leaking_inertial_valves_conserve_volume_under_every_scheme() {
    let netlist = model_with("smith-2004", &[("av.backflow_factor", 15.0), ("tv.backflow_factor", 4.0)]);
    for scheme in Scheme::ALL {
        let mut sim = Simulation::new(netlist.clone(), scheme, scheme.default_dt()).unwrap();
        let v0 = sim.network().total_volume(sim.state());
        sim.run_beats(200).unwrap();
        let drift = (sim.network().total_volume(sim.state()) - v0) / v0;
        assert!(drift.abs() < 1e-10, "{}: drift {drift:e}", scheme.name());
        let q = sim.last_beat().unwrap().flows[sim.network().netlist().connection_index("av").unwrap()];
        assert!(q.backward_ml > 10.0, "{}: aortic backflow {} ml", scheme.name(), q.backward_ml);
    }
}

/// At 50 bpm the Smith models' inertial inflow stops in diastasis and the
/// valve stays shut into the next contraction, so within a beat it closes
/// *after* ejection. The phase read-outs still exist on both sides and tile
/// the beat, and the EDP is the pressure at that closure (the ventricle's
/// volume no longer changes after it: EDV is reached there).
#[test]
fn phase_readouts_survive_diastasis_at_slow_rates() {
    for name in ["smith", "smith-2004"] {
        let m = steady_metrics(name, &[("heart_rate", 50.0)]);
        let period = 60.0 / 50.0;
        assert!(m["inflow_close_s"] > m["outflow_close_s"], "{name}: the mitral valve shuts in diastasis: {m:?}");
        for side in ["", "rv_"] {
            let phases = ["ivc_s", "ejection_s", "ivr_s", "filling_s"].map(|k| m.get(&format!("{side}{k}")).copied());
            let Some(total) = phases.iter().copied().sum::<Option<f64>>() else {
                panic!("{name}: {side}phases missing: {phases:?}");
            };
            assert!((total - period).abs() < 1e-9, "{name}: {side}phases tile the beat: {total} s");
            assert!(phases.iter().flatten().all(|&p| p > 0.0), "{name}: {side}phases {phases:?}");
        }
        // EDP is the relaxed LV's pressure at EDV: within the loop's diastolic
        // pressures (thorax −4 mmHg), a few mmHg at most.
        let edp = m["edp_mmhg"];
        assert!(edp > m["lv_p_min_mmhg"] && edp < 5.0, "{name}: EDP {edp}: {m:?}");
    }
}
