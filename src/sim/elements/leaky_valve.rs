//! Leaking (insufficient) valve — forward like a valve, backward through k·R.
//!
//! ```text
//! Q = (P_from − P_to) / R        if P_from > P_to   (open)
//!   = (P_from − P_to) / (k · R)  otherwise          (regurgitant backflow)
//! ```
//! k is the backflow factor: the thesis models aortic insufficiency with
//! k = 20 \[5.2.1\]. The flow is continuous at ΔP = 0; only its slope jumps.

use serde::{Deserialize, Serialize};

use super::{ParamInfo, ParamScale};
use crate::sim::units::Unit;

/// Valve with regurgitant backflow.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LeakyValve {
    /// Forward resistance R \[mmHg·s/ml\].
    pub resistance: f64,
    /// Backflow factor k (backflow resistance k·R), > 0.
    pub backflow_factor: f64,
}

impl LeakyValve {
    /// Parameters a user may set, with units.
    pub const PARAMS: &'static [ParamInfo] = &[
        ParamInfo::new("resistance", "Resistance", Unit::Resistance, ParamScale::Positive),
        ParamInfo::new("backflow_factor", "Backflow factor k (inf = competent)", Unit::Ratio, ParamScale::Positive)
            .range(1.0, 1e6),
    ];

    /// Q \[ml/s\]; `open` means forward (ΔP > 0).
    #[inline]
    pub fn flow(&self, pressure_drop: f64, open: bool) -> f64 {
        if open { pressure_drop / self.resistance } else { pressure_drop / (self.backflow_factor * self.resistance) }
    }

    pub(crate) fn param_mut(&mut self, key: &str) -> Option<&mut f64> {
        match key {
            "resistance" => Some(&mut self.resistance),
            "backflow_factor" => Some(&mut self.backflow_factor),
            _ => None,
        }
    }
}
