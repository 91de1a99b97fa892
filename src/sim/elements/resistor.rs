//! Resistor — Poiseuille flow through a vessel segment, no inertia.
//!
//! ```text
//! Q = (P_from − P_to) / R        R \[mmHg·s/ml\]
//! ```
//! Flow may run either way. [thesis 3.63]

use serde::{Deserialize, Serialize};

use super::{ParamInfo, ParamScale};
use crate::sim::units::Unit;

/// Linear resistor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Resistor {
    /// R \[mmHg·s/ml\].
    pub resistance: f64,
}

impl Resistor {
    /// Parameters a user may set, with units.
    pub const PARAMS: &'static [ParamInfo] =
        &[ParamInfo::new("resistance", "Resistance", Unit::Resistance, ParamScale::Positive)];

    /// Q \[ml/s\] for a pressure difference P_from − P_to \[mmHg\].
    #[inline]
    pub fn flow(&self, pressure_drop: f64) -> f64 {
        pressure_drop / self.resistance
    }

    pub(crate) fn param_mut(&mut self, key: &str) -> Option<&mut f64> {
        match key {
            "resistance" => Some(&mut self.resistance),
            _ => None,
        }
    }
}
