//! Pericardium (Smith 2004) — a stiff sac around both ventricles.
//!
//! ```text
//! V_pcd  = Σ V_i                         over the enclosed compartments (lv, rv)
//! P_pcd  = P0 · (exp(λ (V_pcd − V0)) − 1)
//! P_peri = P_pcd + P_ext                  P_ext: the named external pressure (thorax), if any
//! P_i   += P_peri                         for every enclosed compartment
//! ```
//! Parameters: `p0` \[mmHg\], `lambda` \[1/ml\], `v0` \[ml\]. Smith's thesis set
//! (Table 2.2): P0 66.7 Pa (0.500 mmHg), λ 30000 m⁻³ (0.030 /ml), V0 200 ml
//! — the published CellML set has P0 0.5003 mmHg, λ 0.03 /ml, V0 200 ml.
//!
//! The surrounding pressure (Smith: thoracic P_th = −4 mmHg) is *named*
//! (`external: "thorax"`) rather than copied: the pericardium passes it on to
//! the ventricles, so the external pressure's own group must not list them
//! too (the netlist check rejects that, as it would count P_th twice). A
//! tamponade raises P0 (a stiffer, fluid-filled sac) or lowers V0.
//!
//! Optional `atria` (an extension, not Smith's): compartments the sac also
//! encloses while the switch `atria_on` is 1 — V_pcd then sums them too and
//! they take P_peri as well (the pericardium's anatomy: it holds both atria
//! and both ventricles). With `atria_on` 0 (the default) the sac is Smith's,
//! exactly. A model whose lumped atria also stand for the great veins (their
//! compliance ten times an atrium's) keeps them out of the slack sac of
//! health and switches them in where an effusion surrounds the whole heart,
//! so that the sac's volume no longer swings by both stroke volumes each
//! beat and its pressure stays up through systole.

use serde::{Deserialize, Serialize};

use super::{ParamInfo, ParamScale};
use crate::sim::units::Unit;

/// The pericardial sac.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pericardium {
    /// Names of the enclosed compartments.
    pub compartments: Vec<String>,
    /// P0 \[mmHg\].
    pub p0: f64,
    /// λ \[1/ml\].
    pub lambda: f64,
    /// V0 \[ml\].
    #[serde(default)]
    pub v0: f64,
    /// The external pressure surrounding the sac (`thorax`), if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub external: Option<String>,
    /// Compartments the sac also encloses while [`Self::atria_on`] is 1.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub atria: Vec<String>,
    /// 1: the `atria` are inside the sac; 0: outside (Smith's sac).
    #[serde(default, skip_serializing_if = "is_off")]
    pub atria_on: f64,
}

fn is_off(x: &f64) -> bool {
    *x == 0.0
}

impl Pericardium {
    /// Parameters a user may set, with units.
    pub const PARAMS: &'static [ParamInfo] = &[
        ParamInfo::new("p0", "Pericardium P0", Unit::Pressure, ParamScale::Positive),
        ParamInfo::new("lambda", "Pericardium λ (stiffness)", Unit::Stiffness, ParamScale::Positive).range(1e-3, 0.06),
        ParamInfo::new("v0", "Pericardium V0", Unit::Volume, ParamScale::Any),
        ParamInfo::new(
            "atria_on",
            "Pericardium encloses the atria (1) / not (0)",
            Unit::Switch,
            ParamScale::NonNegative,
        )
        .range(0.0, 1.0),
    ];

    /// The compartments inside the sac now: `compartments`, and `atria` while switched on.
    pub fn enclosed(&self) -> Vec<&str> {
        let atria = if self.atria_on >= 0.5 { &self.atria[..] } else { &[] };
        self.compartments.iter().chain(atria).map(String::as_str).collect()
    }

    /// P_pcd \[mmHg\] for the enclosed volume `volume` \[ml\] (the surrounding pressure excluded).
    #[inline]
    pub fn pressure(&self, volume: f64) -> f64 {
        super::exponential_compartment::exponential_law(self.p0, self.lambda, self.v0, volume)
    }

    pub(crate) fn param_mut(&mut self, key: &str) -> Option<&mut f64> {
        match key {
            "p0" => Some(&mut self.p0),
            "lambda" => Some(&mut self.lambda),
            "v0" => Some(&mut self.v0),
            "atria_on" => Some(&mut self.atria_on),
            _ => None,
        }
    }
}
