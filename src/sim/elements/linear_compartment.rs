//! Linear passive compartment — a vessel segment with constant compliance.
//!
//! ```text
//! P = (V − V0) / C          C = 1/E, compliance \[ml/mmHg\]
//! dV/dt = Σ Q_in − Σ Q_out   V0: unstressed volume \[ml\]
//! ```
//! The thesis uses V0 = 0 and gives E = 1/C in Pa/m³ (e.g. aorta 98e6 Pa/m³ =
//! 1.360 ml/mmHg).

use serde::{Deserialize, Serialize};

use super::{ParamInfo, ParamScale};
use crate::sim::units::Unit;

/// Linear vessel compartment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinearCompartment {
    /// C \[ml/mmHg\].
    pub compliance: f64,
    /// V0 \[ml\].
    #[serde(default)]
    pub unstressed_volume: f64,
}

impl LinearCompartment {
    /// Parameters a user may set, with units.
    pub const PARAMS: &'static [ParamInfo] = &[
        ParamInfo::new("compliance", "Compliance", Unit::Compliance, ParamScale::Positive),
        ParamInfo::new("unstressed_volume", "Unstressed volume", Unit::Volume, ParamScale::NonNegative),
    ];

    /// P(V) \[mmHg\].
    #[inline]
    pub fn pressure(&self, volume: f64) -> f64 {
        (volume - self.unstressed_volume) / self.compliance
    }

    /// V(P) \[ml\], the inverse of [`Self::pressure`].
    pub fn volume_at(&self, pressure: f64) -> f64 {
        self.unstressed_volume + self.compliance * pressure
    }

    /// dV/dP \[ml/mmHg\].
    pub fn compliance_at(&self, _volume: f64) -> f64 {
        self.compliance
    }

    pub(crate) fn param_mut(&mut self, key: &str) -> Option<&mut f64> {
        match key {
            "compliance" => Some(&mut self.compliance),
            "unstressed_volume" => Some(&mut self.unstressed_volume),
            _ => None,
        }
    }
}
