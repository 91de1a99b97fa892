//! Exponential passive compartment — a vessel whose wall stiffens as it fills.
//!
//! ```text
//! P = P0 · (exp(λ (V − V0)) − 1)
//! dV/dt = Σ Q_in − Σ Q_out
//! ```
//! P0 \[mmHg\] scales the curve, λ \[1/ml\] sets how fast it stiffens, V0 \[ml\] is
//! the volume at zero pressure. Its local compliance is
//! dV/dP = 1 / (λ (P + P0)).

use serde::{Deserialize, Serialize};

use super::{ParamInfo, ParamScale};
use crate::sim::units::Unit;

/// Exponential vessel compartment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExponentialCompartment {
    /// P0 \[mmHg\].
    pub p0: f64,
    /// λ \[1/ml\].
    pub lambda: f64,
    /// V0 \[ml\].
    #[serde(default)]
    pub unstressed_volume: f64,
}

/// The exponential pressure–volume law P0·(e^{λ(V − V0)} − 1) \[mmHg\], shared by
/// this compartment, the exponential EDPVR of [`super::Edpvr`] and the
/// [`super::Pericardium`] (one formula, so the three cannot drift apart).
#[inline]
pub(crate) fn exponential_law(p0: f64, lambda: f64, v0: f64, volume: f64) -> f64 {
    p0 * ((lambda * (volume - v0)).exp() - 1.0)
}

impl ExponentialCompartment {
    /// Parameters a user may set, with units.
    pub const PARAMS: &'static [ParamInfo] = &[
        ParamInfo::new("p0", "P0 (scale)", Unit::Pressure, ParamScale::Positive),
        ParamInfo::new("lambda", "λ (stiffness)", Unit::Stiffness, ParamScale::Positive),
        ParamInfo::new("unstressed_volume", "Unstressed volume", Unit::Volume, ParamScale::NonNegative),
    ];

    /// P(V) \[mmHg\].
    #[inline]
    pub fn pressure(&self, volume: f64) -> f64 {
        exponential_law(self.p0, self.lambda, self.unstressed_volume, volume)
    }

    /// V(P) \[ml\]; pressures at or below −P0 map to the asymptote's edge.
    pub fn volume_at(&self, pressure: f64) -> f64 {
        let ratio = (1.0 + pressure / self.p0).max(1e-12);
        self.unstressed_volume + ratio.ln() / self.lambda
    }

    /// dV/dP \[ml/mmHg\] at a volume.
    pub fn compliance_at(&self, volume: f64) -> f64 {
        1.0 / (self.lambda * (self.pressure(volume) + self.p0))
    }

    pub(crate) fn param_mut(&mut self, key: &str) -> Option<&mut f64> {
        match key {
            "p0" => Some(&mut self.p0),
            "lambda" => Some(&mut self.lambda),
            "unstressed_volume" => Some(&mut self.unstressed_volume),
            _ => None,
        }
    }
}
