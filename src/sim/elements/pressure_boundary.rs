//! Fixed-pressure boundary — a reservoir whose pressure does not depend on its volume.
//!
//! ```text
//! P = P_fixed
//! ```
//! Used for the thesis's single-compartment tests (upstream P1, downstream P3).
//! Its volume is not part of the circulating blood volume.

use serde::{Deserialize, Serialize};

use super::{ParamInfo, ParamScale};
use crate::sim::units::Unit;

/// Fixed-pressure boundary node.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PressureBoundary {
    /// P \[mmHg\].
    pub pressure: f64,
}

impl PressureBoundary {
    /// Parameters a user may set, with units.
    pub const PARAMS: &'static [ParamInfo] = &[ParamInfo::new("pressure", "Pressure", Unit::Pressure, ParamScale::Any)];

    pub(crate) fn param_mut(&mut self, key: &str) -> Option<&mut f64> {
        match key {
            "pressure" => Some(&mut self.pressure),
            _ => None,
        }
    }
}
