//! Valve with inertia (Smith 2004) — blood in the valve plane has mass.
//!
//! ```text
//! open:   L · dQ/dt = P_from − P_to − R · Q
//! shut:   Q = 0,  dQ/dt = 0
//! opens  when P_from > P_to (while shut)
//! closes when Q returns to zero (while open)
//! ```
//! Because of inertia the flow keeps going for a moment after the pressure
//! drop reverses (the dicrotic notch); the valve shuts only when the flow
//! itself reaches zero, and the flow is clamped there.

use serde::{Deserialize, Serialize};

use super::{ParamInfo, ParamScale};
use crate::sim::units::Unit;

/// Valve with inertance, closing on zero flow.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InertialValve {
    /// R \[mmHg·s/ml\].
    pub resistance: f64,
    /// L \[mmHg·s²/ml\].
    pub inertance: f64,
}

impl InertialValve {
    /// Parameters a user may set, with units.
    pub const PARAMS: &'static [ParamInfo] = &[
        ParamInfo::new("resistance", "Resistance", Unit::Resistance, ParamScale::Positive),
        ParamInfo::new("inertance", "Inertance", Unit::Inertance, ParamScale::Positive),
    ];

    /// dQ/dt \[ml/s²\] while open (0 while shut).
    #[inline]
    pub fn flow_rate_of_change(&self, pressure_drop: f64, flow: f64, open: bool) -> f64 {
        if open { (pressure_drop - self.resistance * flow) / self.inertance } else { 0.0 }
    }

    /// One Gauss–Seidel-like step: advances the flow and the open/shut state.
    #[inline]
    pub fn step(&self, pressure_drop: f64, flow: f64, open: &mut bool, dt: f64) -> f64 {
        if *open {
            let next = flow + dt * self.flow_rate_of_change(pressure_drop, flow, true);
            if next <= 0.0 {
                *open = false;
                0.0
            } else {
                next
            }
        } else if pressure_drop > 0.0 {
            *open = true;
            dt * pressure_drop / self.inertance
        } else {
            0.0
        }
    }

    pub(crate) fn param_mut(&mut self, key: &str) -> Option<&mut f64> {
        match key {
            "resistance" => Some(&mut self.resistance),
            "inertance" => Some(&mut self.inertance),
            _ => None,
        }
    }
}
