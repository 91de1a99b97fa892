//! Resistor with inertance — the blood column's mass delays the flow.
//!
//! ```text
//! L · dQ/dt = P_from − P_to − R · Q      L \[mmHg·s²/ml\], R \[mmHg·s/ml\]
//! ```
//! The flow Q is a state variable. Gauss–Seidel-like update [thesis 4.10]:
//! Q⁽ⁿ⁺¹⁾ = Q⁽ⁿ⁾ + δt/L · (ΔP⁽ⁿ⁺¹⁾ − R·Q⁽ⁿ⁾).

use serde::{Deserialize, Serialize};

use super::{ParamInfo, ParamScale};
use crate::sim::units::Unit;

/// Resistor in series with an inertance.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InertialResistor {
    /// R \[mmHg·s/ml\].
    pub resistance: f64,
    /// L \[mmHg·s²/ml\].
    pub inertance: f64,
}

impl InertialResistor {
    /// Parameters a user may set, with units.
    pub const PARAMS: &'static [ParamInfo] = &[
        ParamInfo::new("resistance", "Resistance", Unit::Resistance, ParamScale::Positive),
        ParamInfo::new("inertance", "Inertance", Unit::Inertance, ParamScale::Positive),
    ];

    /// dQ/dt \[ml/s²\].
    #[inline]
    pub fn flow_rate_of_change(&self, pressure_drop: f64, flow: f64) -> f64 {
        (pressure_drop - self.resistance * flow) / self.inertance
    }

    pub(crate) fn param_mut(&mut self, key: &str) -> Option<&mut f64> {
        match key {
            "resistance" => Some(&mut self.resistance),
            "inertance" => Some(&mut self.inertance),
            _ => None,
        }
    }
}
