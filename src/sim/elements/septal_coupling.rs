//! Septal coupling (Smith 2004) — two ventricles sharing an interventricular septum.
//!
//! The two coupled compartments (`left` = lv, `right` = rv) are elastance
//! chambers whose own laws are the **free walls**. The septum is a third
//! elastance between them whose volume V_spt (the septum's displacement into
//! the right ventricle) is algebraic:
//! ```text
//! V_lvf = V_lv − V_spt                       V_rvf = V_rv + V_spt
//! P_lvf = e·Ees_lvf·(V_lvf − Vd_lvf) + (1 − e)·P0_lvf·(exp(λ_lvf (V_lvf − V0_lvf)) − 1)
//! P_rvf = e·Ees_rvf·(V_rvf − Vd_rvf) + (1 − e)·P0_rvf·(exp(λ_rvf (V_rvf − V0_rvf)) − 1)
//! P_spt = e·Ees_spt·(V_spt − Vd_spt) + (1 − e)·P0_spt·(exp(λ_spt (V_spt − V0_spt)) − 1)
//! V_spt solves  r(V_spt) = P_spt(V_spt) − P_lvf(V_lv − V_spt) + P_rvf(V_rv + V_spt) = 0
//! P_lv  = P_lvf (+ pericardium, + external)   P_rv = P_rvf (+ pericardium, + external)
//! ```
//! Parameters (this element): septum `ees` \[mmHg/ml\], `vd` \[ml\], `p0`
//! \[mmHg\], `lambda` \[1/ml\], `v0` \[ml\]. Smith's thesis set: Ees 6500e6 Pa/m³
//! (48.75 mmHg/ml), Vd = V0 = 2 ml, λ 435000 m⁻³ (0.435 /ml), P0 148 Pa
//! (1.110 mmHg) — the published CellML set has the same numbers.
//!
//! **Solver.** r is strictly increasing in V_spt (dr/dV_spt = E_spt + E_lvf +
//! E_rvf > 0 for e ∈ [0, 1]) and tends to ∓∞ as V_spt → ∓∞, so exactly one root
//! exists. Newton starts from the last root (warm start); every evaluation
//! narrows a bracket [lo, hi] with r(lo) < 0 < r(hi). A Newton step that
//! leaves the bracket (or is not finite) is replaced by a bisection, and while
//! one side of the bracket is still open the search expands by doubling steps
//! towards the root — so it can neither diverge nor loop. It stops when the
//! Newton correction is below [`SEPTUM_TOLERANCE_ML`]: that correction is
//! applied with the free-wall pressures linearised, which is exact to
//! O(correction²) < 1e-10 ml (so a warm-started solve costs two residual
//! evaluations), when the bracket is below 1e-12 ml, or after
//! [`SEPTUM_MAX_ITERATIONS`]. Each residual evaluation counts as one iteration.

use std::sync::atomic::{AtomicU64, Ordering};

use serde::{Deserialize, Serialize};

use super::{Edpvr, ElastanceChamber, ParamInfo, ParamScale};
use crate::sim::units::Unit;

/// Newton stops once its correction is below this \[ml\]; that last correction is
/// applied (pressures linearised), leaving an error ≈ (r''/2r')·dx² < 1e-10 ml.
pub const SEPTUM_TOLERANCE_ML: f64 = 1e-5;
/// Hard cap on residual evaluations per solve.
pub const SEPTUM_MAX_ITERATIONS: u32 = 200;

/// The septum between two elastance chambers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SeptalCoupling {
    /// The left ventricle compartment (its law is the LV free wall).
    pub left: String,
    /// The right ventricle compartment (its law is the RV free wall).
    pub right: String,
    /// Septum Ees \[mmHg/ml\].
    pub ees: f64,
    /// Septum Vd \[ml\].
    #[serde(default)]
    pub vd: f64,
    /// Septum P0 \[mmHg\].
    pub p0: f64,
    /// Septum λ \[1/ml\].
    pub lambda: f64,
    /// Septum V0 \[ml\].
    #[serde(default)]
    pub v0: f64,
}

/// The septum's root and the free-wall pressures there.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SeptumSolution {
    /// V_spt \[ml\].
    pub volume: f64,
    /// P_lvf(V_lv − V_spt) \[mmHg\].
    pub p_left: f64,
    /// P_rvf(V_rv + V_spt) \[mmHg\].
    pub p_right: f64,
    /// Residual evaluations used.
    pub iterations: u32,
    /// ∂V_spt/∂V_lv, ∂V_spt/∂V_rv, ∂V_spt/∂e at the root (implicit-function
    /// theorem), for predicting the next root.
    pub sensitivity: [f64; 3],
}

/// P, dP/dV and dP/de of a chamber law, with one exponential.
#[inline]
fn chamber_eval(c: &ElastanceChamber, volume: f64, e: f64) -> (f64, f64, f64) {
    let active = c.ees * (volume - c.vd);
    match c.edpvr {
        Edpvr::Exponential { p0, lambda, v0 } => {
            if e >= 1.0 {
                return (active, c.ees, active); // no 0·∞ when the exponential overflows
            }
            let x = p0 * (lambda * (volume - v0)).exp();
            (e * active + (1.0 - e) * (x - p0), e * c.ees + (1.0 - e) * lambda * x, active - (x - p0))
        }
        Edpvr::Linear { eed, v0 } => {
            (e * active + (1.0 - e) * eed * (volume - v0), e * c.ees + (1.0 - e) * eed, active - eed * (volume - v0))
        }
    }
}

impl SeptalCoupling {
    /// Parameters a user may set, with units.
    pub const PARAMS: &'static [ParamInfo] = &[
        ParamInfo::new("ees", "Septum Ees", Unit::Elastance, ParamScale::Positive),
        ParamInfo::new("p0", "Septum P0 (EDPVR scale)", Unit::Pressure, ParamScale::Positive),
        ParamInfo::new("lambda", "Septum λ (EDPVR stiffness)", Unit::Stiffness, ParamScale::Positive),
        ParamInfo::new("vd", "Septum Vd (ESPVR intercept)", Unit::Volume, ParamScale::Any),
        ParamInfo::new("v0", "Septum V0 (EDPVR intercept)", Unit::Volume, ParamScale::Any),
    ];

    /// The septum as a chamber law (same P(V, e) form).
    fn as_chamber(&self) -> ElastanceChamber {
        ElastanceChamber {
            ees: self.ees,
            vd: self.vd,
            edpvr: Edpvr::Exponential { p0: self.p0, lambda: self.lambda, v0: self.v0 },
            k_r: 0.0,
        }
    }

    /// P_spt(V_spt, e) \[mmHg\].
    pub fn pressure(&self, volume: f64, activation: f64) -> f64 {
        chamber_eval(&self.as_chamber(), volume, activation).0
    }

    /// Solves r(V_spt) = 0 for ventricle volumes `v_left`, `v_right`, free
    /// walls `left`, `right` and activation `e`, starting from `guess`.
    #[inline]
    pub fn solve(
        &self,
        left: &ElastanceChamber,
        right: &ElastanceChamber,
        v_left: f64,
        v_right: f64,
        e: f64,
        guess: f64,
    ) -> SeptumSolution {
        let septum = self.as_chamber();
        let eval = |x: f64| {
            let (ps, es, ps_e) = chamber_eval(&septum, x, e);
            let (pl, el, pl_e) = chamber_eval(left, v_left - x, e);
            let (pr, er, pr_e) = chamber_eval(right, v_right + x, e);
            (ps - pl + pr, es + el + er, (pl, el), (pr, er), ps_e - pl_e + pr_e)
        };
        let mut x = if guess.is_finite() { guess } else { self.vd };
        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        let mut last_step = f64::INFINITY;
        let mut expand = 1.0_f64;
        let mut iterations = 0;
        loop {
            iterations += 1;
            let (r, dr, (pl, el), (pr, er), r_e) = eval(x);
            let inv = 1.0 / dr;
            let sensitivity = [el * inv, -er * inv, -r_e * inv];
            let done = |x| SeptumSolution { volume: x, p_left: pl, p_right: pr, iterations, sensitivity };
            if r == 0.0 || r.is_nan() || iterations >= SEPTUM_MAX_ITERATIONS {
                return done(x);
            }
            if r > 0.0 {
                hi = x;
            } else {
                lo = x;
            }
            let newton = x - r * inv;
            let dx = newton - x;
            if dx.abs() <= SEPTUM_TOLERANCE_ML {
                // Last Newton correction, applied with the free-wall pressures
                // linearised: exact to O(dx²) ≈ 1e-11 ml, no further evaluation.
                return SeptumSolution {
                    volume: newton,
                    p_left: pl - el * dx,
                    p_right: pr + er * dx,
                    iterations,
                    sensitivity,
                };
            }
            // Newton is taken while it stays inside the bracket and at least
            // halves the previous step; otherwise bisect (closed bracket) or
            // expand by doubling steps towards the root (open bracket).
            let next = if newton.is_finite() && newton > lo && newton < hi && dx.abs() <= 0.5 * last_step {
                newton
            } else if lo.is_finite() && hi.is_finite() {
                if hi - lo <= 1e-12 * (1.0 + x.abs()) {
                    return done(x);
                }
                0.5 * (lo + hi)
            } else {
                if last_step.is_finite() {
                    expand = expand.max(2.0 * last_step);
                }
                let next = if r > 0.0 { x - expand } else { x + expand };
                expand *= 2.0;
                next
            };
            last_step = (next - x).abs();
            x = next;
        }
    }

    pub(crate) fn param_mut(&mut self, key: &str) -> Option<&mut f64> {
        match key {
            "ees" => Some(&mut self.ees),
            "vd" => Some(&mut self.vd),
            "p0" => Some(&mut self.p0),
            "lambda" => Some(&mut self.lambda),
            "v0" => Some(&mut self.v0),
            _ => None,
        }
    }
}

/// The warm start and iteration counters of one septum, shared by `&self`
/// pressure evaluations (atomics keep the network `Sync`; results depend
/// only on the sequence of evaluations, so runs are deterministic).
///
/// The warm start is a first-order prediction from the last root:
/// V_spt ≈ V_spt,last + ∂V_spt/∂V_lv·ΔV_lv + ∂V_spt/∂V_rv·ΔV_rv + ∂V_spt/∂e·Δe,
/// so a step of the explicit schemes usually needs a single evaluation.
#[derive(Debug, Default)]
pub struct SeptumCache {
    /// Last root, its inputs (V_lv, V_rv, e) and sensitivities, as f64 bits.
    last: [AtomicU64; 7],
    solves: AtomicU64,
    iterations: AtomicU64,
}

/// V_spt ≈ V_spt,last + ∂V_spt/∂V_lv·ΔV_lv + ∂V_spt/∂V_rv·ΔV_rv + ∂V_spt/∂e·Δe
/// from `last` = (root, V_lv, V_rv, e, sensitivities); the last root if that
/// is not finite (no solve yet).
#[inline(always)]
fn prediction(last: &[f64; 7], v_left: f64, v_right: f64, e: f64) -> f64 {
    let x = last[0];
    let guess = x + last[4] * (v_left - last[1]) + last[5] * (v_right - last[2]) + last[6] * (e - last[3]);
    if guess.is_finite() { guess } else { x }
}

/// What a solve stores as the next warm start, if all of it is finite.
#[inline(always)]
fn storable(solution: &SeptumSolution, v_left: f64, v_right: f64, e: f64) -> Option<[f64; 7]> {
    let [a, b, c] = solution.sensitivity;
    let values = [solution.volume, v_left, v_right, e, a, b, c];
    // One test for all seven: their sum is finite only if each is (a sum
    // of finite values overflows only past 1e308, and then the old warm
    // start is kept, which is harmless).
    values.iter().sum::<f64>().is_finite().then_some(values)
}

/// A [`SeptumCache`] as plain numbers ([`SeptumCache::load`]): the same
/// prediction, solve and record on locals, so a batch loop gives the bits of
/// step-by-step solves through the cache.
#[derive(Clone, Copy, Debug)]
pub struct WarmStart {
    last: [f64; 7],
    solves: u64,
    iterations: u64,
}

impl WarmStart {
    /// [`SeptumCache::solve`] on the locals.
    #[inline(always)]
    pub fn solve(
        &mut self,
        septum: &SeptalCoupling,
        left: &ElastanceChamber,
        right: &ElastanceChamber,
        v_left: f64,
        v_right: f64,
        e: f64,
    ) -> SeptumSolution {
        let solution = septum.solve(left, right, v_left, v_right, e, prediction(&self.last, v_left, v_right, e));
        if let Some(values) = storable(&solution, v_left, v_right, e) {
            self.last = values;
        }
        self.solves = self.solves.wrapping_add(1);
        self.iterations = self.iterations.wrapping_add(u64::from(solution.iterations));
        solution
    }
}

impl Clone for SeptumCache {
    fn clone(&self) -> Self {
        let copy = |a: &AtomicU64| AtomicU64::new(a.load(Ordering::Relaxed));
        Self {
            last: std::array::from_fn(|k| copy(&self.last[k])),
            solves: copy(&self.solves),
            iterations: copy(&self.iterations),
        }
    }
}

impl SeptumCache {
    /// A cache starting from `guess` \[ml\] (no prediction until the first solve).
    pub fn new(guess: f64) -> Self {
        let cache = Self::default();
        cache.last[0].store(guess.to_bits(), Ordering::Relaxed);
        for k in 1..4 {
            cache.last[k].store(f64::NAN.to_bits(), Ordering::Relaxed);
        }
        cache
    }

    #[inline]
    fn get(&self, k: usize) -> f64 {
        f64::from_bits(self.last[k].load(Ordering::Relaxed))
    }

    /// The last root \[ml\].
    #[inline]
    pub fn last_root(&self) -> f64 {
        self.get(0)
    }

    /// The predicted root for new inputs (the last root if that is all there is).
    #[inline]
    pub fn predict(&self, v_left: f64, v_right: f64, e: f64) -> f64 {
        prediction(&std::array::from_fn(|k| self.get(k)), v_left, v_right, e)
    }

    /// Stores a root with its inputs and counts its solve.
    #[inline]
    pub fn record(&self, solution: &SeptumSolution, v_left: f64, v_right: f64, e: f64) {
        if let Some(values) = storable(solution, v_left, v_right, e) {
            for (slot, v) in self.last.iter().zip(values) {
                slot.store(v.to_bits(), Ordering::Relaxed);
            }
        }
        // Plain load + store, not a locked read-modify-write: the counters are
        // statistics, and a network is stepped by one thread at a time.
        let bump = |a: &AtomicU64, by: u64| a.store(a.load(Ordering::Relaxed).wrapping_add(by), Ordering::Relaxed);
        bump(&self.solves, 1);
        bump(&self.iterations, u64::from(solution.iterations));
    }

    /// The warm start and counters as plain numbers, for a batch loop to keep
    /// in locals ([`WarmStart`]; [`Self::store`] puts them back).
    #[inline]
    pub fn load(&self) -> WarmStart {
        let (solves, iterations) = self.counts();
        WarmStart { last: std::array::from_fn(|k| self.get(k)), solves, iterations }
    }

    /// Takes the warm start and counters of [`Self::load`], as a batch loop left them.
    #[inline]
    pub fn store(&self, w: &WarmStart) {
        for (slot, v) in self.last.iter().zip(w.last) {
            slot.store(v.to_bits(), Ordering::Relaxed);
        }
        self.solves.store(w.solves, Ordering::Relaxed);
        self.iterations.store(w.iterations, Ordering::Relaxed);
    }

    /// Solves `septum` from the predicted root ([`Self::predict`]) and
    /// records the root ([`Self::record`]): the one way every path solves it.
    #[inline]
    pub fn solve(
        &self,
        septum: &SeptalCoupling,
        left: &ElastanceChamber,
        right: &ElastanceChamber,
        v_left: f64,
        v_right: f64,
        e: f64,
    ) -> SeptumSolution {
        let solution = septum.solve(left, right, v_left, v_right, e, self.predict(v_left, v_right, e));
        self.record(&solution, v_left, v_right, e);
        solution
    }

    /// The stored root if it was solved for exactly these inputs (the state
    /// whose pressures were just computed), else `None`.
    #[inline]
    pub fn lookup(&self, v_left: f64, v_right: f64, e: f64) -> Option<f64> {
        let same = |k: usize, v: f64| self.last[k].load(Ordering::Relaxed) == v.to_bits();
        (same(1, v_left) && same(2, v_right) && same(3, e)).then(|| self.get(0))
    }

    /// (solves, residual evaluations) since the start or the last reset.
    pub fn counts(&self) -> (u64, u64) {
        (self.solves.load(Ordering::Relaxed), self.iterations.load(Ordering::Relaxed))
    }

    /// Takes `other`'s warm start and counters (as if its solves had been this one's).
    pub fn copy_from(&self, other: &SeptumCache) {
        let copy = |to: &AtomicU64, from: &AtomicU64| to.store(from.load(Ordering::Relaxed), Ordering::Relaxed);
        for (to, from) in self.last.iter().zip(&other.last) {
            copy(to, from);
        }
        copy(&self.solves, &other.solves);
        copy(&self.iterations, &other.iterations);
    }

    /// Zeroes the counters (the warm start is kept).
    pub fn reset_counts(&self) {
        self.solves.store(0, Ordering::Relaxed);
        self.iterations.store(0, Ordering::Relaxed);
    }
}
