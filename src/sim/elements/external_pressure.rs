//! External pressure on a group of compartments (thoracic pressure, ...).
//!
//! ```text
//! P_i = P_i,own(V_i, e) + P_ext      for every compartment i in the group
//! ```
//! The pressure surrounding intrathoracic compartments (Smith: P_th = −4
//! mmHg on the pericardium, pulmonary artery and veins) shifts their
//! transmural relation. It is a parameter that may change during a run
//! (breathing, Valsalva, lower-body negative pressure).

use serde::{Deserialize, Serialize};

use super::{ParamInfo, ParamScale};
use crate::sim::units::Unit;

/// A pressure added to every compartment of a group.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExternalPressure {
    /// P_ext \[mmHg\].
    pub pressure: f64,
    /// Names of the compartments it surrounds.
    pub compartments: Vec<String>,
}

impl ExternalPressure {
    /// Parameters a user may set, with units.
    pub const PARAMS: &'static [ParamInfo] =
        &[ParamInfo::new("pressure", "External pressure", Unit::Pressure, ParamScale::Any)];
}
