//! Time-varying elastance chamber — a ventricle driven by the cardiac activation.
//!
//! ```text
//! P(V, t) = e(t) · Ees · (V − Vd) + (1 − e(t)) · Ped(V)
//! Ped(V)  = Eed · (V − V0)                      (linear EDPVR, the thesis's choice)
//!         | P0 · (exp(λ (V − V0)) − 1)           (exponential EDPVR, Smith)
//! dV/dt   = Q_in − Q_out
//! ```
//! Ees \[mmHg/ml\] is the end-systolic elastance (contractility, the ESPVR slope),
//! Vd \[ml\] its volume intercept; e(t) ∈ [0, 1] comes from the cardiac driver.
//! With Vd = V0 = 0 and a linear EDPVR this is the thesis's C(t)·P = V with
//! C(t) = 1/(e·Ees + (1 − e)·Eed), and the thesis's update
//! P⁽ⁿ⁺¹⁾ = (C⁽ⁿ⁾P⁽ⁿ⁾ + δt(Q_in − Q_out)) / C⁽ⁿ⁺¹⁾ is exactly "advance V,
//! then evaluate P(V, e⁽ⁿ⁺¹⁾)".
//!
//! **Voigt viscoelastic wall (Ursino 1998)**, when `k_r` \[s/ml\] > 0. The law
//! above is then the isometric pressure P_max; the wall's viscosity adds a
//! resistance k_R·P_max in series with the chamber's outflow valve (the one
//! connection leaving it that is a valve, resistance R_v ≥ 0, Ursino: 0):
//! ```text
//! P_max = e·Ees·(V − Vd) + (1 − e)·P0·(exp(λ (V − V0)) − 1)     (Ursino: Vd = Vu, V0 = 0, λ = k_E)
//! Q_o   = (P_max − P_down) / (k_R·P_max + R_v)   if P_max > P_down, else 0
//! P     = P_max − k_R·P_max·Q_o                   (= P_down + R_v·Q_o while ejecting)
//! ```
//! P (not P_max) is the chamber pressure every read-out shows and the inflow
//! valve sees; the outflow valve is open exactly while P_max > P_down.
//! A chamber inside a pericardium (or under an external pressure) has
//! P_max = P_tm + P_around, P_tm its own law above: the wall's viscosity
//! scales with the wall's own (transmural) pressure, so k_R·P_tm replaces
//! k_R·P_max in both lines (identical when nothing surrounds the chamber).

use serde::{Deserialize, Serialize};

use super::{ParamInfo, ParamScale};
use crate::sim::units::Unit;

/// The end-diastolic pressure–volume relation of a chamber.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Edpvr {
    /// Ped = Eed·(V − V0).
    Linear {
        /// Eed \[mmHg/ml\].
        eed: f64,
        /// V0 \[ml\].
        #[serde(default)]
        v0: f64,
    },
    /// Ped = P0·(exp(λ(V − V0)) − 1).
    Exponential {
        /// P0 \[mmHg\].
        p0: f64,
        /// λ \[1/ml\].
        lambda: f64,
        /// V0 \[ml\].
        #[serde(default)]
        v0: f64,
    },
}

impl Edpvr {
    /// Ped(V) \[mmHg\].
    #[inline]
    pub fn pressure(&self, volume: f64) -> f64 {
        match *self {
            Edpvr::Linear { eed, v0 } => eed * (volume - v0),
            Edpvr::Exponential { p0, lambda, v0 } => {
                super::exponential_compartment::exponential_law(p0, lambda, v0, volume)
            }
        }
    }

    /// dPed/dV \[mmHg/ml\].
    pub fn slope(&self, volume: f64) -> f64 {
        match *self {
            Edpvr::Linear { eed, .. } => eed,
            Edpvr::Exponential { p0, lambda, v0 } => p0 * lambda * (lambda * (volume - v0)).exp(),
        }
    }

    /// V(Ped) \[ml\], the relaxed chamber's volume at a pressure.
    pub fn volume_at(&self, pressure: f64) -> f64 {
        match *self {
            Edpvr::Linear { eed, v0 } => v0 + pressure / eed,
            Edpvr::Exponential { p0, lambda, v0 } => v0 + (1.0 + pressure / p0).max(1e-12).ln() / lambda,
        }
    }
}

/// Time-varying elastance chamber.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ElastanceChamber {
    /// Ees \[mmHg/ml\].
    pub ees: f64,
    /// Vd \[ml\].
    #[serde(default)]
    pub vd: f64,
    /// End-diastolic relation.
    pub edpvr: Edpvr,
    /// Voigt viscosity k_R \[s/ml\] (0: none, the default; see the module doc).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub k_r: f64,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

/// The Voigt chamber's outflow Q_o \[ml/s\] from its isometric pressure
/// P_max, the downstream pressure and the valve's resistance R_v (module doc).
#[inline]
pub fn voigt_outflow(p_max: f64, p_down: f64, k_r: f64, r_valve: f64) -> f64 {
    if p_max > p_down { (p_max - p_down) / (k_r * p_max + r_valve) } else { 0.0 }
}

/// The Voigt chamber's pressure P = P_max − k_R·P_max·Q_o \[mmHg\].
#[inline]
pub fn voigt_pressure(p_max: f64, k_r: f64, outflow: f64) -> f64 {
    p_max - k_r * p_max * outflow
}

impl ElastanceChamber {
    /// Parameters of a chamber with a linear EDPVR.
    pub const PARAMS_LINEAR: &'static [ParamInfo] = &[
        ParamInfo::new("ees", "Ees (contractility)", Unit::Elastance, ParamScale::Positive),
        ParamInfo::new("eed", "Eed (diastolic stiffness)", Unit::Elastance, ParamScale::Positive),
        ParamInfo::new("vd", "Vd (ESPVR intercept)", Unit::Volume, ParamScale::Any),
        ParamInfo::new("v0", "V0 (EDPVR intercept)", Unit::Volume, ParamScale::Any),
    ];
    /// Parameters of a chamber with an exponential EDPVR.
    pub const PARAMS_EXPONENTIAL: &'static [ParamInfo] = &[
        ParamInfo::new("ees", "Ees (contractility)", Unit::Elastance, ParamScale::Positive),
        ParamInfo::new("p0", "P0 (EDPVR scale)", Unit::Pressure, ParamScale::Positive).range(1e-3, 10.0),
        ParamInfo::new("lambda", "λ (EDPVR stiffness)", Unit::Stiffness, ParamScale::Positive).range(1e-3, 0.08),
        ParamInfo::new("vd", "Vd (ESPVR intercept)", Unit::Volume, ParamScale::Any),
        ParamInfo::new("v0", "V0 (EDPVR intercept)", Unit::Volume, ParamScale::Any),
    ];
    /// Parameters of a Voigt chamber (exponential EDPVR, `k_r` > 0).
    pub const PARAMS_VOIGT: &'static [ParamInfo] = &[
        ParamInfo::new("ees", "Emax (contractility)", Unit::Elastance, ParamScale::Positive),
        ParamInfo::new("p0", "P0 (EDPVR scale)", Unit::Pressure, ParamScale::Positive).range(1e-3, 10.0),
        ParamInfo::new("lambda", "k_E (EDPVR stiffness)", Unit::Stiffness, ParamScale::Positive).range(1e-3, 0.08),
        ParamInfo::new("vd", "Vu (unstressed volume, ESPVR intercept)", Unit::Volume, ParamScale::Any),
        ParamInfo::new("v0", "V0 (EDPVR intercept)", Unit::Volume, ParamScale::Any),
        ParamInfo::new("k_r", "k_R (wall viscosity)", Unit::Viscosity, ParamScale::Positive).range(1e-5, 0.02),
    ];

    /// Parameters of this chamber.
    pub fn params(&self) -> &'static [ParamInfo] {
        match self.edpvr {
            Edpvr::Linear { .. } => Self::PARAMS_LINEAR,
            Edpvr::Exponential { .. } if self.k_r > 0.0 => Self::PARAMS_VOIGT,
            Edpvr::Exponential { .. } => Self::PARAMS_EXPONENTIAL,
        }
    }

    /// True for a Voigt viscoelastic chamber (`k_r` > 0).
    pub fn is_voigt(&self) -> bool {
        self.k_r > 0.0
    }

    /// P(V, e) \[mmHg\].
    #[inline]
    pub fn pressure(&self, volume: f64, activation: f64) -> f64 {
        activation * self.ees * (volume - self.vd) + (1.0 - activation) * self.edpvr.pressure(volume)
    }

    /// ∂P/∂V \[mmHg/ml\] at a volume and activation.
    pub fn elastance_at(&self, volume: f64, activation: f64) -> f64 {
        activation * self.ees + (1.0 - activation) * self.edpvr.slope(volume)
    }

    /// End-systolic pressure–volume line: P = Ees·(V − Vd).
    pub fn espvr(&self, volume: f64) -> f64 {
        self.ees * (volume - self.vd)
    }

    pub(crate) fn param_mut(&mut self, key: &str) -> Option<&mut f64> {
        match (key, &mut self.edpvr) {
            ("ees", _) => Some(&mut self.ees),
            ("vd", _) => Some(&mut self.vd),
            ("k_r", _) if self.k_r > 0.0 => Some(&mut self.k_r),
            ("eed", Edpvr::Linear { eed, .. }) => Some(eed),
            ("v0", Edpvr::Linear { v0, .. } | Edpvr::Exponential { v0, .. }) => Some(v0),
            ("p0", Edpvr::Exponential { p0, .. }) => Some(p0),
            ("lambda", Edpvr::Exponential { lambda, .. }) => Some(lambda),
            _ => None,
        }
    }
}
