//! Ideal valve — a diode with a forward resistance.
//!
//! ```text
//! Q = (P_from − P_to) / R   if P_from > P_to
//!   = 0                      otherwise              [thesis 3.76]
//! ```
//! Open exactly while the pressure drop is positive; the event-locating
//! scheme uses ΔP as the switching function.

use serde::{Deserialize, Serialize};

use super::{ParamInfo, ParamScale};
use crate::sim::units::Unit;

/// Ideal (competent) valve.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Valve {
    /// Forward resistance R \[mmHg·s/ml\].
    pub resistance: f64,
}

impl Valve {
    /// Parameters a user may set, with units. `backflow_factor` turns the valve
    /// into a [`super::LeakyValve`].
    pub const PARAMS: &'static [ParamInfo] = &[
        ParamInfo::new("resistance", "Resistance", Unit::Resistance, ParamScale::Positive),
        ParamInfo::new("backflow_factor", "Backflow factor k (inf = competent)", Unit::Ratio, ParamScale::Positive)
            .range(1.0, 1e6),
    ];

    /// Q \[ml/s\] with the valve open or shut.
    #[inline]
    pub fn flow(&self, pressure_drop: f64, open: bool) -> f64 {
        if open { pressure_drop / self.resistance } else { 0.0 }
    }

    pub(crate) fn param_mut(&mut self, key: &str) -> Option<&mut f64> {
        match key {
            "resistance" => Some(&mut self.resistance),
            _ => None,
        }
    }
}
