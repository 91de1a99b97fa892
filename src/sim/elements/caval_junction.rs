//! Caval junction branch — an inlet to a zero-capacitance node feeding one valve.
//!
//! Every `junction` connection into the same compartment (Heldt: SVC → RV
//! and IVC → RV, resistances R_sup and R_inf) is one branch of a node J
//! without capacitance, joined to that compartment by one ideal valve (the
//! tricuspid). With branches k of conductance G_k = 1/R_k from pressures P_k
//! into a downstream pressure P_d:
//! ```text
//! P_J0 = Σ G_k·P_k / Σ G_k                  (the node's pressure with the valve shut)
//! open  ⇔ P_J0 > P_d  (⇔ Σ G_k·(P_k − P_d) > 0),  then P_J = P_d, else P_J = P_J0
//! Q_k  = G_k·(P_k − P_J)
//! ```
//! While the valve is shut the branch flows sum to zero: blood crosses from
//! the fuller cava to the other (SVC ↔ IVC). The flows are a continuous,
//! piecewise-linear function of the pressures, so no event is located for
//! the valve (the RK4 scheme integrates across its kink); each branch moves
//! its own flow from its cava into the downstream compartment, so volume is
//! conserved exactly. A lone branch is an ideal valve with series R.

use serde::{Deserialize, Serialize};

use super::{ParamInfo, ParamScale};
use crate::sim::units::Unit;

/// One branch of a caval junction.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JunctionBranch {
    /// R_k \[mmHg·s/ml\], from the branch's compartment to the node J.
    pub resistance: f64,
}

impl JunctionBranch {
    /// Parameters a user may set, with units.
    pub const PARAMS: &'static [ParamInfo] =
        &[ParamInfo::new("resistance", "Resistance to the junction", Unit::Resistance, ParamScale::Positive)];

    pub(crate) fn param_mut(&mut self, key: &str) -> Option<&mut f64> {
        match key {
            "resistance" => Some(&mut self.resistance),
            _ => None,
        }
    }
}

/// The node pressure P_J and whether the valve is open, from the branches'
/// (conductance, upstream pressure) and the downstream pressure P_d.
#[inline]
pub fn junction_pressure(branches: impl Iterator<Item = (f64, f64)>, downstream: f64) -> (f64, bool) {
    let (mut gp, mut g) = (0.0, 0.0);
    for (gk, pk) in branches {
        gp += gk * pk;
        g += gk;
    }
    let p0 = if g > 0.0 { gp / g } else { downstream };
    if p0 > downstream { (downstream, true) } else { (p0, false) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn open_and_shut_junction() {
        // Open: both cavae drain into the ventricle.
        let (pj, open) = junction_pressure([(1.0 / 0.06, 4.0), (1.0 / 0.015, 5.0)].into_iter(), 2.0);
        assert!(open && pj == 2.0);
        // Shut: the node sits at the conductance-weighted mean, flows cancel.
        let b = [(1.0 / 0.06, 4.0), (1.0 / 0.015, 5.0)];
        let (pj, open) = junction_pressure(b.into_iter(), 10.0);
        assert!(!open);
        let q: f64 = b.iter().map(|(g, p)| g * (p - pj)).sum();
        assert!(q.abs() < 1e-12 && (pj - 4.8).abs() < 1e-12);
    }
}
