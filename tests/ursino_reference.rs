//! Ursino (1998) under carotid baroreflex control: an independent reference
//! integration of MODEL.md §3.5 (issue 10, "An independent high-accuracy
//! integration … agrees with the engine to 0.5 % on every read-out").
//!
//! The reference ([`reference`]) is hand-wired from MODEL.md §3.5 and
//! `notes/URSINO-DEFS.md` (Tables 2.9–2.11, mmHg, ml, s) and shares no code
//! with the engine. Its state: the 11 compartment volumes (atria, ventricles,
//! the peripheral node `p` holding the splanchnic and extrasplanchnic
//! peripheral volumes at one pressure), the two inertial flows, the afferent
//! filter, the eight effector states and the beat phase u, plus histories of
//! the delayed efferent signals. A fixed-step classical RK4 advances it: the
//! right-hand side is continuous (ideal valves and the Voigt outflow open and
//! close at zero flow), only its derivative jumps, so a fixed step keeps a
//! high accuracy without event location. The delayed signals are sampled on
//! the step grid and interpolated linearly. Each case is settled to its
//! periodic steady state with a coarse step first, then refined; step halving
//! shows the accuracy.
//!
//! Tests:
//! - the spec's self-check: the closed loop at 5300 ml settles with its six
//!   effectors within 1 % of the Tables 2.9–2.10 basal values;
//! - step halving changes every read-out of every case by far less than 0.5 %,
//!   and 30 s more of the settled state move none;
//! - total blood volume conserved to 1e-9 relative over the whole run;
//! - the reflex's directions in the reference (open loop 60 vs 150 mmHg,
//!   haemorrhage vs closed loop);
//! - the reference's steady state does not depend on where it starts;
//! - the engine (`ursino` model, Gauss–Seidel, dt 1e-4), right after its
//!   `settle_reflex` and settled further, agrees with the reference within
//!   0.5 % on every read-out of the four cases and conserves volume; an
//!   engine with its set point off by 1 % does not.
//!
//! `cargo test --no-default-features --test all ursino_reference:: -- --nocapture`
//! prints the tables and writes them to `$CARGO_TARGET_DIR/ursino-reference.md`.

// An integration-test crate: its helpers and the reference integrator fail
// a test by panicking, like the #[test] functions themselves.
#![allow(clippy::panic, clippy::expect_used, clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::sync::{Mutex, OnceLock};
use std::time::Instant;

use haemolab::sim::{Scheme, Simulation, presets};
use reference::{Case, READOUTS, Readouts, Reference, SETTLING, largest_change};

// ---------------------------------------------------------------------------
// The reference integrator
// ---------------------------------------------------------------------------

mod reference {
    //! MODEL.md §3.5 wired by hand: 12 compartments (the peripheral pair as
    //! one node), two inertances, Voigt ventricles, integrate-and-fire
    //! activation, carotid baroreflex with delayed efferent signals.

    use std::collections::VecDeque;
    use std::f64::consts::PI;

    // State indices: volumes [ml] …
    const V_SA: usize = 0;
    const V_P: usize = 1;
    const V_SV: usize = 2;
    const V_EV: usize = 3;
    const V_RA: usize = 4;
    const V_RV: usize = 5;
    const V_PA: usize = 6;
    const V_PP: usize = 7;
    const V_PV: usize = 8;
    const V_LA: usize = 9;
    const V_LV: usize = 10;
    /// Number of volumes (the first entries of the state).
    pub const VOLUMES: usize = 11;
    // … inertial flows [ml/s] …
    const F_SA: usize = 11;
    const F_PA: usize = 12;
    // … the afferent filter's derivative-free state y = P̃ − (τz/τp)·P_cs [mmHg] …
    const Y_AFF: usize = 13;
    // … the effector deviations Δθ (Emax,lv, Emax,rv, R_sp, R_ep, Vu,sv, Vu,ev, T_s), then ΔT_v …
    const D_EFF: usize = 14;
    const SYMPATHETIC: usize = 7;
    const D_TV: usize = D_EFF + SYMPATHETIC;
    // … and the beat phase u ∈ [0, 1).
    const PHASE: usize = 22;
    const N: usize = 23;
    type State = [f64; N];

    /// A sympathetic effector: θ = θ0 + Δθ, τ·dΔθ/dt = G·ln(f_es(t − D) − f_es,min + 1) − Δθ.
    #[derive(Clone, Copy, Debug)]
    pub struct Effector {
        pub gain: f64,
        pub tau: f64,
        pub delay: f64,
        pub theta0: f64,
    }

    /// Voigt ventricle: P_max = φ·Emax·(V − Vu) + (1 − φ)·P0·(exp(k_E·V) − 1).
    #[derive(Clone, Copy, Debug)]
    pub struct Ventricle {
        pub p0: f64,
        pub k_e: f64,
        pub vu: f64,
        pub k_r: f64,
    }

    impl Ventricle {
        /// (ventricular pressure, outflow) against the arterial pressure `p_art`.
        fn pressure_and_outflow(&self, phi: f64, emax: f64, v: f64, p_art: f64) -> (f64, f64) {
            let p_max = phi * emax * (v - self.vu) + (1.0 - phi) * self.p0 * ((self.k_e * v).exp() - 1.0);
            if p_max > p_art {
                let q = (p_max - p_art) / (self.k_r * p_max);
                (p_max - self.k_r * p_max * q, q)
            } else {
                (p_max, 0.0)
            }
        }
    }

    /// Every parameter of MODEL.md §3.5 (thesis Tables 2.9–2.11 with the two print
    /// errors fixed), in mmHg, ml, s.
    #[derive(Clone, Debug)]
    pub struct Params {
        pub c_sa: f64,
        pub r_sa: f64,
        pub l_sa: f64,
        pub c_sp: f64,
        pub vu_sp: f64,
        pub c_ep: f64,
        pub vu_ep: f64,
        pub c_sv: f64,
        pub r_sv: f64,
        pub c_ev: f64,
        pub r_ev: f64,
        pub c_ra: f64,
        pub vu_ra: f64,
        pub r_ra: f64,
        pub c_pa: f64,
        pub r_pa: f64,
        pub l_pa: f64,
        pub c_pp: f64,
        pub vu_pp: f64,
        pub r_pp: f64,
        pub c_pv: f64,
        pub vu_pv: f64,
        pub r_pv: f64,
        pub c_la: f64,
        pub vu_la: f64,
        pub r_la: f64,
        pub lv: Ventricle,
        pub rv: Ventricle,
        pub t_sys0: f64,
        pub k_sys: f64,
        pub p_n: f64,
        pub f_min: f64,
        pub f_max: f64,
        pub k_a: f64,
        pub tau_z: f64,
        pub tau_p: f64,
        pub f_es_inf: f64,
        pub f_es_0: f64,
        pub k_es: f64,
        pub f_es_min: f64,
        pub f_ev_0: f64,
        pub f_ev_inf: f64,
        pub k_ev: f64,
        pub f_cs_0: f64,
        /// Emax,lv, Emax,rv, R_sp, R_ep, Vu,sv, Vu,ev, T_s (θ0 of T_s unused: 0).
        pub sympathetic: [Effector; SYMPATHETIC],
        /// T_v: σ = G·f_ev(t − D) (θ0 unused: 0).
        pub vagal: Effector,
        pub t0: f64,
    }

    impl Params {
        pub fn ursino() -> Self {
            let eff = |gain, tau, delay, theta0| Effector { gain, tau, delay, theta0 };
            Self {
                c_sa: 0.28,
                r_sa: 0.06,
                l_sa: 0.22e-3,
                c_sp: 2.05,
                vu_sp: 274.4,
                c_ep: 1.67,
                vu_ep: 336.6,
                c_sv: 61.11,
                r_sv: 0.038,
                c_ev: 50.0,
                r_ev: 0.016,
                c_ra: 31.25,
                vu_ra: 25.0,
                r_ra: 2.5e-3,
                c_pa: 0.76,
                r_pa: 0.023,
                l_pa: 0.18e-3,
                c_pp: 5.80,
                vu_pp: 123.0,
                r_pp: 0.0894,
                c_pv: 25.37,
                vu_pv: 120.0,
                r_pv: 0.0056,
                c_la: 19.23,
                vu_la: 25.0,
                r_la: 2.5e-3,
                lv: Ventricle { p0: 1.5, k_e: 0.014, vu: 16.77, k_r: 3.75e-4 },
                rv: Ventricle { p0: 1.5, k_e: 0.011, vu: 40.8, k_r: 1.4e-3 },
                t_sys0: 0.5,
                k_sys: 0.075,
                p_n: 92.0,
                f_min: 2.52,
                f_max: 47.78,
                k_a: 11.758,
                tau_z: 6.37,
                tau_p: 2.076,
                f_es_inf: 2.10,
                f_es_0: 16.11,
                k_es: 0.0675,
                f_es_min: 2.66,
                f_ev_0: 3.2,
                f_ev_inf: 6.3,
                k_ev: 7.06,
                f_cs_0: 25.0,
                sympathetic: [
                    eff(0.475, 8.0, 2.0, 2.392),
                    eff(0.282, 8.0, 2.0, 1.412),
                    eff(0.695, 6.0, 2.0, 2.49),
                    eff(0.53, 6.0, 2.0, 0.78),
                    eff(-265.4, 20.0, 5.0, 1435.4),
                    eff(-132.5, 20.0, 5.0, 1537.0),
                    eff(-0.13, 2.0, 2.0, 0.0),
                ],
                vagal: eff(0.09, 1.5, 0.2, 0.0),
                t0: 0.58,
            }
        }

        /// (f_es, f_ev) for the afferent output P̃.
        fn efferent(&self, p_tilde: f64) -> (f64, f64) {
            let ea = ((p_tilde - self.p_n) / self.k_a).exp();
            let f_cs = (self.f_min + self.f_max * ea) / (1.0 + ea);
            let f_es = self.f_es_inf + (self.f_es_0 - self.f_es_inf) * (-self.k_es * f_cs).exp();
            let ev = ((f_cs - self.f_cs_0) / self.k_ev).exp();
            let f_ev = (self.f_ev_0 + self.f_ev_inf * ev) / (1.0 + ev);
            (f_es, f_ev)
        }

        /// ln(f_es − f_es,min + 1) above threshold, else 0: σ_θ = G_θ × this.
        fn sympathetic_drive(&self, f_es: f64) -> f64 {
            if f_es >= self.f_es_min { (f_es - self.f_es_min + 1.0).ln() } else { 0.0 }
        }
    }

    /// A run: total blood volume and carotid sinus pressure (None: closed loop).
    #[derive(Clone, Copy, Debug)]
    pub struct Case {
        pub name: &'static str,
        pub total_volume: f64,
        pub carotid: Option<f64>,
    }

    /// The read-outs, in the engine's metric names (URSINO-DEFS.md).
    pub const READOUTS: [&str; 21] = [
        "hr_bpm",
        "sbp_mmhg",
        "dbp_mmhg",
        "map_mmhg",
        "edv_ml",
        "esv_ml",
        "sv_ml",
        "ef",
        "co_l_min",
        "ra_p_mean_mmhg",
        "la_p_mean_mmhg",
        "pa_p_mean_mmhg",
        "pa_p_max_mmhg",
        "pa_p_min_mmhg",
        "emax_lv",
        "emax_rv",
        "r_sp",
        "r_ep",
        "vu_sv_ml",
        "vu_ev_ml",
        "heart_period_s",
    ];
    pub type Readouts = [f64; READOUTS.len()];

    // Signals recorded over a beat: P_sa, V_lv, P_ra, P_la, P_pa, the six effectors, T.
    const S_PSA: usize = 0;
    const S_VLV: usize = 1;
    const S_PRA: usize = 2;
    const S_PLA: usize = 3;
    const S_PPA: usize = 4;
    const S_EFF: usize = 5;
    const S_T: usize = 11;
    const NS: usize = 12;
    type Signals = [f64; NS];

    /// Integral, maximum and minimum of the signals since the beat started.
    #[derive(Clone, Debug)]
    struct BeatAccumulator {
        start: f64,
        integral: Signals,
        max: Signals,
        min: Signals,
    }

    impl BeatAccumulator {
        fn new(start: f64, s: &Signals) -> Self {
            Self { start, integral: [0.0; NS], max: *s, min: *s }
        }
        /// Trapezoid from `a` to `b` over `dt`.
        fn add(&mut self, a: &Signals, b: &Signals, dt: f64) {
            for i in 0..NS {
                self.integral[i] += 0.5 * (a[i] + b[i]) * dt;
                self.max[i] = self.max[i].max(b[i]);
                self.min[i] = self.min[i].min(b[i]);
            }
        }
        fn finish(&self, end: f64) -> Readouts {
            let d = end - self.start;
            let mean = |i: usize| self.integral[i] / d;
            let hr = 60.0 / d;
            let (edv, esv) = (self.max[S_VLV], self.min[S_VLV]);
            let sv = edv - esv;
            [
                hr,
                self.max[S_PSA],
                self.min[S_PSA],
                mean(S_PSA),
                edv,
                esv,
                sv,
                sv / edv,
                sv * hr / 1000.0,
                mean(S_PRA),
                mean(S_PLA),
                mean(S_PPA),
                self.max[S_PPA],
                self.min[S_PPA],
                mean(S_EFF),
                mean(S_EFF + 1),
                mean(S_EFF + 2),
                mean(S_EFF + 3),
                mean(S_EFF + 4),
                mean(S_EFF + 5),
                mean(S_T),
            ]
        }
    }

    /// The delayed signals (sympathetic drive, f_ev) at the step grid, newest last.
    #[derive(Clone, Debug)]
    struct History {
        h: f64,
        capacity: usize,
        samples: VecDeque<[f64; 2]>,
    }

    impl History {
        fn new(h: f64, max_delay: f64, first: [f64; 2]) -> Self {
            let capacity = (max_delay / h).ceil() as usize + 4;
            let mut samples = VecDeque::with_capacity(capacity + 1);
            samples.push_back(first);
            Self { h, capacity, samples }
        }
        fn push(&mut self, s: [f64; 2]) {
            if self.samples.len() == self.capacity {
                self.samples.pop_front();
            }
            self.samples.push_back(s);
        }
        /// Component `k`, `back` seconds before the newest sample (linear
        /// interpolation; before the first sample: the first value).
        fn at(&self, back: f64, k: usize) -> f64 {
            let newest = self.samples.len() - 1;
            let x = back / self.h;
            let j = x.floor();
            let frac = x - j;
            let j = j as usize;
            if j >= newest {
                return self.samples[0][k];
            }
            let a = self.samples[newest - j][k];
            let b = self.samples[newest - j - 1][k];
            a + (b - a) * frac
        }
        /// The same history on a grid of step `h`.
        fn resampled(&self, h: f64) -> Self {
            let span = (self.samples.len() - 1) as f64 * self.h;
            let count = (span / h).floor() as usize + 1;
            let capacity = ((self.capacity - 4) as f64 * self.h / h).ceil() as usize + 4;
            let mut samples: VecDeque<[f64; 2]> =
                (0..count).rev().map(|i| [self.at(i as f64 * h, 0), self.at(i as f64 * h, 1)]).collect();
            while samples.len() > capacity {
                samples.pop_front();
            }
            Self { h, capacity, samples }
        }
    }

    /// One case being integrated.
    #[derive(Clone, Debug)]
    pub struct Reference {
        p: Params,
        case: Case,
        x: State,
        t: f64,
        h: f64,
        history: History,
        signals: Signals,
        beat: Option<BeatAccumulator>,
        /// Delay of each history lookup: the seven sympathetic effectors, then T_v.
        delays: [f64; SYMPATHETIC + 1],
    }

    impl Reference {
        /// A start away from the answer: every effector at its static equilibrium
        /// for a constant carotid pressure (P_n in closed loop, the clamp in open
        /// loop), pressures near normal, the rest of the volume in the veins.
        pub fn new(case: Case, h: f64) -> Self {
            let p = Params::ursino();
            let mut x = [0.0; N];
            let p_start = case.carotid.unwrap_or(p.p_n);
            x[Y_AFF] = (1.0 - p.tau_z / p.tau_p) * p_start;
            let (f_es, f_ev) = p.efferent(p_start);
            let drive = p.sympathetic_drive(f_es);
            for (i, e) in p.sympathetic.iter().enumerate() {
                x[D_EFF + i] = e.gain * drive;
            }
            x[D_TV] = p.vagal.gain * f_ev;
            let vu_sv = p.sympathetic[4].theta0 + x[D_EFF + 4];
            let vu_ev = p.sympathetic[5].theta0 + x[D_EFF + 5];
            x[V_SA] = p.c_sa * 90.0;
            x[V_P] = (p.c_sp + p.c_ep) * 85.0 + p.vu_sp + p.vu_ep;
            x[V_RA] = p.c_ra * 4.0 + p.vu_ra;
            x[V_RV] = 100.0;
            x[V_PA] = p.c_pa * 16.0;
            x[V_PP] = p.c_pp * 14.0 + p.vu_pp;
            x[V_PV] = p.c_pv * 8.0 + p.vu_pv;
            x[V_LA] = p.c_la * 7.0 + p.vu_la;
            x[V_LV] = 100.0;
            // The veins take the rest at one pressure.
            let fixed: f64 = x[..VOLUMES].iter().sum();
            let p_venous = (case.total_volume - fixed - vu_sv - vu_ev) / (p.c_sv + p.c_ev);
            x[V_SV] = p.c_sv * p_venous + vu_sv;
            x[V_EV] = p.c_ev * p_venous + vu_ev;
            x[F_SA] = 5.0 / p.r_sa;
            x[F_PA] = 2.0 / p.r_pa;
            let mut delays = [0.0; SYMPATHETIC + 1];
            for (d, e) in delays.iter_mut().zip(p.sympathetic.iter().chain([&p.vagal])) {
                *d = e.delay;
            }
            let max_delay = delays.iter().copied().fold(0.0, f64::max);
            let first = Self::afferent_sample(&p, case, &x);
            let signals = Self::signals_of(&p, &x);
            Self { history: History::new(h, max_delay, first), p, case, x, t: 0.0, h, signals, beat: None, delays }
        }

        /// Moves every effector to θ0 and the heart period to T0 (Δ = 0): a start
        /// far from the closed-loop operating point (blood volume unchanged).
        pub fn reset_effectors(&mut self) {
            for d in &mut self.x[D_EFF..=D_TV] {
                *d = 0.0;
            }
            self.signals = Self::signals_of(&self.p, &self.x);
            self.beat = None;
        }

        /// Simulated time [s].
        pub fn time(&self) -> f64 {
            self.t
        }

        /// Total blood volume [ml].
        pub fn total_volume(&self) -> f64 {
            self.x[..VOLUMES].iter().sum()
        }

        /// Changes the step; the delay histories are resampled, the beat in
        /// progress continues.
        pub fn set_step(&mut self, h: f64) {
            self.history = self.history.resampled(h);
            self.h = h;
        }

        fn carotid_pressure(case: Case, p_sa: f64) -> f64 {
            case.carotid.unwrap_or(p_sa)
        }

        /// (sympathetic drive, f_ev) now: what the history records.
        fn afferent_sample(p: &Params, case: Case, x: &State) -> [f64; 2] {
            let p_cs = Self::carotid_pressure(case, x[V_SA] / p.c_sa);
            let p_tilde = x[Y_AFF] + p.tau_z / p.tau_p * p_cs;
            let (f_es, f_ev) = p.efferent(p_tilde);
            [p.sympathetic_drive(f_es), f_ev]
        }

        fn period_of(p: &Params, x: &State) -> f64 {
            p.t0 + x[D_EFF + 6] + x[D_TV]
        }

        fn signals_of(p: &Params, x: &State) -> Signals {
            let theta = |i: usize| p.sympathetic[i].theta0 + x[D_EFF + i];
            [
                x[V_SA] / p.c_sa,
                x[V_LV],
                (x[V_RA] - p.vu_ra) / p.c_ra,
                (x[V_LA] - p.vu_la) / p.c_la,
                x[V_PA] / p.c_pa,
                theta(0),
                theta(1),
                theta(2),
                theta(3),
                theta(4),
                theta(5),
                Self::period_of(p, x),
            ]
        }

        /// The delayed inputs of the eight effectors at time `t_stage`.
        fn delayed(&self, t_stage: f64) -> [f64; SYMPATHETIC + 1] {
            let mut out = [0.0; SYMPATHETIC + 1];
            for (i, o) in out.iter_mut().enumerate() {
                let back = self.t - (t_stage - self.delays[i]);
                *o = self.history.at(back, usize::from(i == SYMPATHETIC));
            }
            out
        }

        fn rhs(&self, x: &State, delayed: &[f64; SYMPATHETIC + 1]) -> State {
            let p = &self.p;
            let theta = |i: usize| p.sympathetic[i].theta0 + x[D_EFF + i];
            let (emax_lv, emax_rv, r_sp, r_ep, vu_sv, vu_ev) =
                (theta(0), theta(1), theta(2), theta(3), theta(4), theta(5));
            let period = Self::period_of(p, x);

            let p_sa = x[V_SA] / p.c_sa;
            let p_p = (x[V_P] - p.vu_sp - p.vu_ep) / (p.c_sp + p.c_ep);
            let p_sv = (x[V_SV] - vu_sv) / p.c_sv;
            let p_ev = (x[V_EV] - vu_ev) / p.c_ev;
            let p_ra = (x[V_RA] - p.vu_ra) / p.c_ra;
            let p_pa = x[V_PA] / p.c_pa;
            let p_pp = (x[V_PP] - p.vu_pp) / p.c_pp;
            let p_pv = (x[V_PV] - p.vu_pv) / p.c_pv;
            let p_la = (x[V_LA] - p.vu_la) / p.c_la;

            // Integrate-and-fire activation (u may pass 1 inside a step: its fraction counts).
            let t_sys = p.t_sys0 - p.k_sys / period;
            let t_beat = (x[PHASE] - x[PHASE].floor()) * period;
            let phi = if t_beat <= t_sys {
                let s = (PI * t_beat / t_sys).sin();
                s * s
            } else {
                0.0
            };
            let (p_lv, q_ao) = p.lv.pressure_and_outflow(phi, emax_lv, x[V_LV], p_sa);
            let (p_rv, q_po) = p.rv.pressure_and_outflow(phi, emax_rv, x[V_RV], p_pa);
            let q_mi = if p_la > p_lv { (p_la - p_lv) / p.r_la } else { 0.0 };
            let q_tr = if p_ra > p_rv { (p_ra - p_rv) / p.r_ra } else { 0.0 };
            let q_sp = (p_p - p_sv) / r_sp;
            let q_ep = (p_p - p_ev) / r_ep;
            let q_sv = (p_sv - p_ra) / p.r_sv;
            let q_ev = (p_ev - p_ra) / p.r_ev;
            let q_pp = (p_pp - p_pv) / p.r_pp;
            let q_pv = (p_pv - p_la) / p.r_pv;
            let (q_sa, q_pa) = (x[F_SA], x[F_PA]);

            let mut d = [0.0; N];
            d[V_SA] = q_ao - q_sa;
            d[V_P] = q_sa - q_sp - q_ep;
            d[V_SV] = q_sp - q_sv;
            d[V_EV] = q_ep - q_ev;
            d[V_RA] = q_sv + q_ev - q_tr;
            d[V_RV] = q_tr - q_po;
            d[V_PA] = q_po - q_pa;
            d[V_PP] = q_pa - q_pp;
            d[V_PV] = q_pp - q_pv;
            d[V_LA] = q_pv - q_mi;
            d[V_LV] = q_mi - q_ao;
            d[F_SA] = (p_sa - p_p - p.r_sa * q_sa) / p.l_sa;
            d[F_PA] = (p_pa - p_pp - p.r_pa * q_pa) / p.l_pa;
            let p_cs = Self::carotid_pressure(self.case, p_sa);
            d[Y_AFF] = ((1.0 - p.tau_z / p.tau_p) * p_cs - x[Y_AFF]) / p.tau_p;
            for (i, e) in p.sympathetic.iter().enumerate() {
                d[D_EFF + i] = (e.gain * delayed[i] - x[D_EFF + i]) / e.tau;
            }
            d[D_TV] = (p.vagal.gain * delayed[SYMPATHETIC] - x[D_TV]) / p.vagal.tau;
            d[PHASE] = 1.0 / period;
            d
        }

        /// One RK4 step; returns the read-outs of a beat that ended in it.
        pub fn step(&mut self) -> Option<Readouts> {
            let h = self.h;
            let x = self.x;
            let axpy = |a: f64, k: &State| -> State {
                let mut y = x;
                for i in 0..N {
                    y[i] += a * k[i];
                }
                y
            };
            let d0 = self.delayed(self.t);
            let d1 = self.delayed(self.t + 0.5 * h);
            let d2 = self.delayed(self.t + h);
            let k1 = self.rhs(&x, &d0);
            let k2 = self.rhs(&axpy(0.5 * h, &k1), &d1);
            let k3 = self.rhs(&axpy(0.5 * h, &k2), &d1);
            let k4 = self.rhs(&axpy(h, &k3), &d2);
            let mut next = x;
            for i in 0..N {
                next[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
            let u_old = x[PHASE];
            let fired = next[PHASE] >= 1.0;
            let u_new = next[PHASE];
            if fired {
                next[PHASE] -= 1.0;
            }
            self.x = next;
            let t_old = self.t;
            self.t += h;
            self.history.push(Self::afferent_sample(&self.p, self.case, &self.x));

            let old = self.signals;
            let new = Self::signals_of(&self.p, &self.x);
            self.signals = new;
            if !fired {
                if let Some(b) = &mut self.beat {
                    b.add(&old, &new, h);
                }
                return None;
            }
            // The beat boundary inside the step, u linear in between.
            let alpha = (1.0 - u_old) / (u_new - u_old);
            let mut at = old;
            for i in 0..NS {
                at[i] += alpha * (new[i] - old[i]);
            }
            let t_fire = t_old + alpha * h;
            let done = self.beat.take().map(|mut b| {
                b.add(&old, &at, alpha * h);
                b.finish(t_fire)
            });
            let mut next_beat = BeatAccumulator::new(t_fire, &at);
            next_beat.add(&at, &new, (1.0 - alpha) * h);
            self.beat = Some(next_beat);
            done
        }

        /// Steps until the next beat ends; its read-outs.
        pub fn run_beat(&mut self) -> Readouts {
            loop {
                if let Some(r) = self.step() {
                    assert!(r.iter().all(|v| v.is_finite()), "{}: not finite {r:?}", self.case.name);
                    return r;
                }
            }
        }

        /// Runs beats until HR, the mean pressures, the effectors and the heart
        /// period ([`SETTLING`]) change by less than `tol` (relative) for three
        /// beats in a row; returns the last beat, the beats run and whether it
        /// settled within `max_beats`. (The extremes are left out: a minimum at
        /// a valve's corner is sampled on the step grid, so it jitters by up to
        /// h × its slope from beat to beat.)
        pub fn settle(&mut self, tol: f64, max_beats: usize) -> (Readouts, usize, bool) {
            let mut last = self.run_beat();
            let mut quiet = 0;
            for n in 1..=max_beats {
                let r = self.run_beat();
                let change = largest_change(&r, &last, SETTLING);
                if std::env::var_os("URSINO_REF_TRACE").is_some() && n % 25 == 0 {
                    eprintln!(
                        "{} h {:e} beat {n} t {:.1}: change {change:.2e} hr {:.5} map {:.5} emax_lv {:.6} vu_sv {:.4}",
                        self.case.name, self.h, self.t, r[0], r[3], r[14], r[18]
                    );
                }
                last = r;
                quiet = if change < tol { quiet + 1 } else { 0 };
                if quiet >= 3 {
                    return (last, n + 1, true);
                }
            }
            (last, max_beats + 1, false)
        }
    }

    /// The read-outs the settling criterion watches: HR, MAP, the mean atrial
    /// and pulmonary pressures, the six effectors and the heart period.
    pub const SETTLING: [usize; 12] = [0, 3, 9, 10, 11, 14, 15, 16, 17, 18, 19, 20];

    /// Largest |a − b|/|b| over the read-outs `which`.
    pub fn largest_change(a: &Readouts, b: &Readouts, which: impl IntoIterator<Item = usize>) -> f64 {
        which.into_iter().map(|i| (a[i] - b[i]).abs() / b[i].abs()).fold(0.0, f64::max)
    }
}

// ---------------------------------------------------------------------------
// The four cases, settled once and shared by the tests
// ---------------------------------------------------------------------------

const CASES: [Case; 4] = [
    Case { name: "closed loop 5300 ml", total_volume: 5300.0, carotid: None },
    Case { name: "open loop P_cs 60", total_volume: 5300.0, carotid: Some(60.0) },
    Case { name: "open loop P_cs 150", total_volume: 5300.0, carotid: Some(150.0) },
    Case { name: "haemorrhage -10 % (4770 ml)", total_volume: 4770.0, carotid: None },
];

/// Settling: coarse step, then the reference step, then half of it.
const H_COARSE: f64 = 2.5e-4;
const H_REFERENCE: f64 = 4e-5;
const H_HALF: f64 = 2e-5;
const TOL_COARSE: f64 = 1e-6;
const TOL_FINE: f64 = 1e-7;
/// How long the settled state is run on to show it does not drift [s].
const DRIFT_S: f64 = 30.0;

struct Settled {
    case: Case,
    /// Read-outs at H_REFERENCE and at H_HALF.
    reference: Readouts,
    half: Readouts,
    beats: [usize; 3],
    /// Whether each stage met its tolerance.
    converged: [bool; 3],
    /// Largest relative change of a read-out over DRIFT_S more at H_REFERENCE.
    drift: f64,
    simulated_s: f64,
    /// |total volume − prescribed| / prescribed at the end of the H_HALF run.
    volume_error: f64,
    wall_s: f64,
}

fn settle_case(case: Case) -> Settled {
    let started = Instant::now();
    let mut sim = Reference::new(case, H_COARSE);
    let (reference, [coarse_beats, fine_beats], [coarse_ok, fine_ok]) = settle_reference(&mut sim);
    // Settled means settled: 30 s more at the same step move no read-out.
    let mut longer = sim.clone();
    let stop = longer.time() + DRIFT_S;
    let mut later = reference;
    while longer.time() < stop {
        later = longer.run_beat();
    }
    let drift = largest_change(&later, &reference, 0..READOUTS.len());
    let mut half_sim = sim.clone();
    half_sim.set_step(H_HALF);
    let (half, half_beats, half_ok) = half_sim.settle(TOL_FINE, 500);
    let volume_error = (half_sim.total_volume() - case.total_volume).abs() / case.total_volume;
    Settled {
        case,
        reference,
        half,
        beats: [coarse_beats, fine_beats, half_beats],
        converged: [coarse_ok, fine_ok, half_ok],
        drift,
        simulated_s: half_sim.time(),
        volume_error,
        wall_s: started.elapsed().as_secs_f64(),
    }
}

/// The four cases, settled in parallel on first use.
fn settled() -> &'static [Settled] {
    static SETTLED: OnceLock<Vec<Settled>> = OnceLock::new();
    SETTLED.get_or_init(|| {
        std::thread::scope(|s| {
            let handles: Vec<_> = CASES.iter().map(|&c| s.spawn(move || settle_case(c))).collect();
            handles.into_iter().map(|h| h.join().expect("case thread")).collect()
        })
    })
}

fn readout(r: &Readouts, name: &str) -> f64 {
    r[READOUTS.iter().position(|n| *n == name).unwrap_or_else(|| panic!("no read-out {name}"))]
}

/// Settles at H_COARSE to TOL_COARSE, then at H_REFERENCE to TOL_FINE: the
/// read-outs, the beats of each stage and whether each converged.
fn settle_reference(sim: &mut Reference) -> (Readouts, [usize; 2], [bool; 2]) {
    let (_, coarse_beats, coarse_ok) = sim.settle(TOL_COARSE, 1500);
    sim.set_step(H_REFERENCE);
    let (r, fine_beats, fine_ok) = sim.settle(TOL_FINE, 500);
    (r, [coarse_beats, fine_beats], [coarse_ok, fine_ok])
}

// ---------------------------------------------------------------------------
// Report
// ---------------------------------------------------------------------------

static REPORT: Mutex<BTreeMap<String, String>> = Mutex::new(BTreeMap::new());

/// Prints a section and rewrites `$CARGO_TARGET_DIR/ursino-reference.md` with
/// every section so far (sections of earlier runs kept in a side directory).
fn report(key: &str, text: &str) {
    println!("{text}");
    let mut sections = REPORT.lock().unwrap_or_else(|e| e.into_inner());
    sections.insert(key.to_string(), text.to_string());
    let dir = std::env::var("CARGO_TARGET_DIR")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|_| std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("target"));
    let parts = dir.join("ursino-reference.d");
    let _ = std::fs::create_dir_all(&parts);
    let _ = std::fs::write(parts.join(format!("{key}.md")), text);
    let mut all: BTreeMap<String, String> = BTreeMap::new();
    if let Ok(entries) = std::fs::read_dir(&parts) {
        for entry in entries.flatten() {
            let name = entry.file_name().to_string_lossy().trim_end_matches(".md").to_string();
            if let Ok(body) = std::fs::read_to_string(entry.path()) {
                all.insert(name, body);
            }
        }
    }
    all.extend(sections.iter().map(|(k, v)| (k.clone(), v.clone())));
    let mut out = String::from(
        "# Ursino (1998): independent reference integration\n\nGenerated by `cargo test --no-default-features --test all ursino_reference::`.\n\n",
    );
    for body in all.values() {
        out.push_str(body);
        out.push_str("\n\n");
    }
    let _ = std::fs::write(dir.join("ursino-reference.md"), out);
}

fn readout_table(title: &str, columns: &[(&str, &Readouts)]) -> String {
    let mut t = format!("## {title}\n\n| read-out |");
    for (name, _) in columns {
        let _ = write!(t, " {name} |");
    }
    t.push_str("\n|---|");
    t.push_str(&"---:|".repeat(columns.len()));
    t.push('\n');
    for (i, name) in READOUTS.iter().enumerate() {
        let _ = write!(t, "| {name} |");
        for (_, r) in columns {
            let _ = write!(t, " {:.5} |", r[i]);
        }
        t.push('\n');
    }
    t
}

// ---------------------------------------------------------------------------
// Tests of the reference alone
// ---------------------------------------------------------------------------

#[test]
fn reference_read_outs_of_the_four_cases() {
    let s = settled();
    let columns: Vec<(&str, &Readouts)> = s.iter().map(|c| (c.case.name, &c.reference)).collect();
    let mut text = readout_table(
        &format!("Reference read-outs (RK4, h = {H_REFERENCE:e} s, settled to {TOL_FINE:e} beat to beat)"),
        &columns,
    );
    text.push_str("\n| case | beats (coarse / fine / half) | simulated s | wall s |\n|---|---:|---:|---:|\n");
    for c in s {
        let _ = writeln!(
            text,
            "| {} | {} / {} / {} | {:.1} | {:.1} |",
            c.case.name, c.beats[0], c.beats[1], c.beats[2], c.simulated_s, c.wall_s
        );
    }
    report("1-readouts", &text);
    for c in s {
        assert_eq!(c.converged, [true; 3], "{}: not settled (coarse, fine, half)", c.case.name);
        assert!(c.reference.iter().all(|v| v.is_finite() && *v > 0.0), "{}: {:?}", c.case.name, c.reference);
        // A physiological adult heart in every case.
        let hr = readout(&c.reference, "hr_bpm");
        assert!((40.0..140.0).contains(&hr), "{}: HR {hr}", c.case.name);
    }
}

#[test]
fn reference_self_check_settles_on_the_basal_effectors() {
    let closed = &settled()[0];
    let basal = [
        ("emax_lv", 2.95),
        ("emax_rv", 1.75),
        ("r_sp", 3.307),
        ("r_ep", 1.407),
        ("vu_sv_ml", 1121.0),
        ("vu_ev_ml", 1375.0),
    ];
    let mut text = String::from(
        "## Self-check (closed loop, 5300 ml): effectors vs the Tables 2.9–2.10 basal values\n\n| effector | reference | basal | deviation |\n|---|---:|---:|---:|\n",
    );
    let mut worst: f64 = 0.0;
    for (name, value) in basal {
        let got = readout(&closed.reference, name);
        let dev = (got - value) / value;
        worst = worst.max(dev.abs());
        let _ = writeln!(text, "| {name} | {got:.4} | {value} | {:+.3} % |", 100.0 * dev);
    }
    let r = &closed.reference;
    let _ = write!(
        text,
        "\nAt HR {:.1} bpm, MAP {:.1} mmHg, CO {:.2} L/min.\n",
        readout(r, "hr_bpm"),
        readout(r, "map_mmhg"),
        readout(r, "co_l_min")
    );
    report("0-self-check", &text);
    assert!(worst < 0.01, "an effector is {:.3} % off its basal value", 100.0 * worst);
    // Physiological resting adult.
    assert!((55.0..90.0).contains(&readout(r, "hr_bpm")));
    assert!((80.0..105.0).contains(&readout(r, "map_mmhg")));
    assert!((4.0..7.0).contains(&readout(r, "co_l_min")));
}

#[test]
fn reference_is_step_converged_and_settled() {
    let s = settled();
    let mut text = format!(
        "## Step halving: h = {H_REFERENCE:e} → {H_HALF:e} s, relative change of each read-out\n\n| read-out |"
    );
    for c in s {
        let _ = write!(text, " {} |", c.case.name);
    }
    text.push_str("\n|---|");
    text.push_str(&"---:|".repeat(s.len()));
    text.push('\n');
    let mut worst: f64 = 0.0;
    for (i, name) in READOUTS.iter().enumerate() {
        let _ = write!(text, "| {name} |");
        for c in s {
            let d = (c.half[i] - c.reference[i]).abs() / c.reference[i].abs();
            worst = worst.max(d);
            let _ = write!(text, " {d:.1e} |");
        }
        text.push('\n');
    }
    let _ = write!(
        text,
        "\nLargest: {worst:.2e} (the comparison tolerance is 5e-3).\n\nLargest change of a read-out over {DRIFT_S} s more at h = {H_REFERENCE:e} s:"
    );
    for c in s {
        let _ = write!(text, " {} {:.1e};", c.case.name, c.drift);
    }
    text.push('\n');
    report("2-step-halving", &text);
    assert!(worst < 5e-5, "step halving moved a read-out by {worst:.2e}");
    for c in s {
        assert!(c.drift < 1e-5, "{}: drifts by {:.2e} over {DRIFT_S} s", c.case.name, c.drift);
    }
}

#[test]
fn reference_conserves_blood_volume() {
    for c in settled() {
        println!("{}: total volume error {:.2e} after {:.0} s", c.case.name, c.volume_error, c.simulated_s);
        assert!(c.volume_error < 1e-9, "{}: {:.2e}", c.case.name, c.volume_error);
    }
}

#[test]
fn reference_reflex_directions() {
    let s = settled();
    let (closed, low, high, bleed) = (&s[0].reference, &s[1].reference, &s[2].reference, &s[3].reference);
    let r = readout;
    // A low carotid pressure reads as hypotension: faster, stronger heart, more tone.
    assert!(r(low, "hr_bpm") > r(closed, "hr_bpm") && r(closed, "hr_bpm") > r(high, "hr_bpm"));
    assert!(r(low, "map_mmhg") > r(closed, "map_mmhg") && r(closed, "map_mmhg") > r(high, "map_mmhg"));
    for name in ["emax_lv", "emax_rv", "r_sp", "r_ep"] {
        assert!(r(low, name) > r(closed, name) && r(closed, name) > r(high, name), "{name}");
    }
    for name in ["vu_sv_ml", "vu_ev_ml"] {
        assert!(r(low, name) < r(closed, name) && r(closed, name) < r(high, name), "{name}");
    }
    // Haemorrhage: pressure falls; the reflex answers with rate, resistance and venous tone.
    assert!(r(bleed, "map_mmhg") < r(closed, "map_mmhg"));
    assert!(r(bleed, "hr_bpm") > r(closed, "hr_bpm"));
    assert!(r(bleed, "r_sp") > r(closed, "r_sp"));
    assert!(r(bleed, "vu_sv_ml") < r(closed, "vu_sv_ml"));
}

#[test]
fn reference_steady_state_does_not_depend_on_the_start() {
    // The closed loop from every effector at θ0 and T = T0 (HR 103, the weakest
    // heart and lowest tone) lands on the same operating point.
    let mut sim = Reference::new(CASES[0], H_COARSE);
    sim.reset_effectors();
    let (far, _, converged) = settle_reference(&mut sim);
    assert_eq!(converged, [true; 2], "not settled");
    let near = &settled()[0].reference;
    let worst = largest_change(&far, near, 0..READOUTS.len());
    println!("closed loop from θ0: largest read-out difference {worst:.2e}");
    assert!(worst < 1e-5, "{worst:.2e}");
}

// ---------------------------------------------------------------------------
// The engine against the reference
// ---------------------------------------------------------------------------

/// The engine's scheme and step for the comparison (issue 10).
const ENGINE_SCHEME: Scheme = Scheme::GaussSeidel;
const ENGINE_DT: f64 = 1e-4;

/// [`ENGINE_DT`], or `HAEMOLAB_URSINO_ENGINE_DT` to see the engine's error
/// shrink with its step (the tolerance stays 0.5 %).
fn engine_dt() -> f64 {
    std::env::var("HAEMOLAB_URSINO_ENGINE_DT").ok().and_then(|v| v.parse().ok()).unwrap_or(ENGINE_DT)
}
/// Every read-out within 0.5 % of the reference.
const AGREEMENT: f64 = 5e-3;

/// The engine's `ursino` model on `case`, settled (the same criterion as the
/// reference: HR, mean pressures, effectors and period change < 1e-6 for three
/// beats in a row); its read-outs in [`READOUTS`] order and its total volume.
fn engine_case(case: Case) -> EngineRun {
    let netlist = presets::model("ursino").expect("model ursino");
    let mut sim = Simulation::new(netlist, ENGINE_SCHEME, engine_dt()).expect("simulation");
    if let Some(p_cs) = case.carotid {
        sim.set_param("baroreflex.open_loop", 1.0).expect("open_loop");
        sim.set_param("baroreflex.carotid_pressure", p_cs).expect("carotid_pressure");
    }
    sim.set_param("blood.total_volume", case.total_volume).expect("total_volume");
    engine_settled(sim, case)
}

/// The engine settled two ways: by its own `settle_reflex` (what the app and
/// CLI open on), then on by the reference's criterion (see [`engine_case`]).
struct EngineRun {
    fast: Readouts,
    settled: Readouts,
    total_volume: f64,
}

fn engine_settled(mut sim: Simulation, case: Case) -> EngineRun {
    let read = |sim: &Simulation| -> Readouts {
        let beat = sim.last_beat().expect("a beat");
        let m = beat.metrics(sim.network());
        let mut r = [0.0; READOUTS.len()];
        for (v, name) in r.iter_mut().zip(READOUTS) {
            *v =
                m.get(name).copied().flatten().unwrap_or_else(|| panic!("{}: engine metric {name} missing", case.name));
        }
        r
    };
    assert!(sim.settle_reflex().expect("settle_reflex"), "{}: settle_reflex did not converge", case.name);
    let fast = read(&sim);
    let mut last = fast;
    let mut quiet = 0;
    for _ in 0..3000 {
        sim.run_beats(1).expect("run");
        let r = read(&sim);
        let change = largest_change(&r, &last, SETTLING);
        last = r;
        quiet = if change < TOL_COARSE { quiet + 1 } else { 0 };
        if quiet >= 3 {
            let total_volume = sim.state().volumes.iter().sum();
            return EngineRun { fast, settled: last, total_volume };
        }
    }
    panic!("{}: the engine did not settle to {TOL_COARSE:e} in 3000 beats", case.name);
}

#[test]
fn engine_agrees_with_the_reference_on_every_read_out() {
    let reference = settled();
    let engine: Vec<EngineRun> = std::thread::scope(|s| {
        let handles: Vec<_> = CASES.iter().map(|&c| s.spawn(move || engine_case(c))).collect();
        handles.into_iter().map(|h| h.join().expect("engine case")).collect()
    });
    let mut text = format!(
        "## Engine ({ENGINE_SCHEME:?}, dt {:e} s) vs reference: relative difference (tolerance {AGREEMENT:e})\n\n\
         Engine settled by `settle_reflex`, then on until HR, means, effectors and period change < {TOL_COARSE:e} \
         for three beats.\n\n| read-out |",
        engine_dt()
    );
    for c in reference {
        let _ = write!(text, " {} engine | ref | diff |", c.case.name);
    }
    text.push_str("\n|---|");
    text.push_str(&"---:|---:|---:|".repeat(reference.len()));
    text.push('\n');
    let mut failures = Vec::new();
    let mut check = |what: &str, case: &Case, name: &str, e: f64, r: f64| {
        let d = (e - r) / r;
        if d.abs() > AGREEMENT || !d.is_finite() {
            failures.push(format!("{} {what} {name}: engine {e:.5} reference {r:.5} ({:+.3} %)", case.name, 100.0 * d));
        }
        d
    };
    let mut fast_worst = vec![0.0_f64; reference.len()];
    for (i, name) in READOUTS.iter().enumerate() {
        let _ = write!(text, "| {name} |");
        for (k, (c, e)) in reference.iter().zip(&engine).enumerate() {
            let d = check("settled", &c.case, name, e.settled[i], c.reference[i]);
            let _ = write!(text, " {:.5} | {:.5} | {:+.2e} |", e.settled[i], c.reference[i], d);
            let d_fast = check("settle_reflex", &c.case, name, e.fast[i], c.reference[i]);
            fast_worst[k] = fast_worst[k].max(d_fast.abs());
        }
        text.push('\n');
    }
    text.push('\n');
    for ((c, e), fast) in reference.iter().zip(&engine).zip(&fast_worst) {
        let err = (e.total_volume - c.case.total_volume).abs() / c.case.total_volume;
        let _ = writeln!(
            text,
            "- {}: right after `settle_reflex` the largest difference is {fast:.1e}; engine total volume {:.9} ml (error {err:.1e})",
            c.case.name, e.total_volume
        );
        if err > 1e-9 {
            failures.push(format!(
                "{}: engine total volume {} ml, expected {}",
                c.case.name, e.total_volume, c.case.total_volume
            ));
        }
    }
    report("3-engine", &text);
    assert!(failures.is_empty(), "engine vs reference:\n{}", failures.join("\n"));
}

#[test]
fn the_comparison_tells_a_one_percent_error() {
    // The comparison is not blind: an engine whose set point is off by 1 %
    // (P_n 92.92 mmHg) is caught by the 0.5 % tolerance.
    let netlist = presets::model("ursino").expect("model ursino");
    let mut sim = Simulation::new(netlist, ENGINE_SCHEME, engine_dt()).expect("simulation");
    sim.set_param("baroreflex.p_n", 92.0 * 1.01).expect("p_n");
    let engine = engine_settled(sim, CASES[0]).settled;
    let reference = &settled()[0].reference;
    let worst = largest_change(&engine, reference, 0..READOUTS.len());
    println!("engine with P_n +1 %: largest read-out difference {:.2} %", 100.0 * worst);
    assert!(worst > AGREEMENT, "a 1 % set-point error went unnoticed ({worst:.2e})");
}
