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

    /// Parameters of this chamber.
    pub fn params(&self) -> &'static [ParamInfo] {
        match self.edpvr {
            Edpvr::Linear { .. } => Self::PARAMS_LINEAR,
            Edpvr::Exponential { .. } => Self::PARAMS_EXPONENTIAL,
        }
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
            ("eed", Edpvr::Linear { eed, .. }) => Some(eed),
            ("v0", Edpvr::Linear { v0, .. } | Edpvr::Exponential { v0, .. }) => Some(v0),
            ("p0", Edpvr::Exponential { p0, .. }) => Some(p0),
            ("lambda", Edpvr::Exponential { lambda, .. }) => Some(lambda),
            _ => None,
        }
    }
}
