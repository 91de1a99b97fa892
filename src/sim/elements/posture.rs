//! Posture: head-up tilt, lower-body negative pressure (LBNP) and
//! interstitial sequestration (Heldt 2002/2004; docs/models/heldt.md, "Posture" and "Sequestration").
//!
//! **Bias pressures.** Each listed compartment's reference (extravascular)
//! pressure moves with the tilt angle α(t) and the LBNP level L(t) \[mmHg ≥ 0\]:
//! ```text
//! P_i = P_i,own(V_i) + P_ext,i − P_max,i·sin α(t) − [i ∈ LBNP group]·L(t)
//! ```
//! (Heldt 2002's bias sources: P_max = 40 legs, 7 splanchnic, 5 abdominal
//! veins at 90°; the sign makes dependent veins pool blood.)
//!
//! **Thoracic pressure with tilt** (Heldt 2004 / CVSim; optional,
//! default 0): the external pressure named `thoracic` falls with the tilt,
//! `P_th(t) = P_th,0 − ΔP_th·sin α(t)` (`tilt.thoracic_drop` = ΔP_th; CVSim
//! uses 3.5 mmHg, Ferris's fall at 90°).
//!
//! **Ramps.** A change of the angle (or of the LBNP level) at t0 from x_from
//! to x_to follows a raised cosine over Δt = `tilt.ramp_s`:
//! ```text
//! x(t) = x_from + (x_to − x_from)·(1 − cos(π(t − t0)/Δt))/2    t0 ≤ t ≤ t0 + Δt, x_to after
//! ```
//! **Sequestration** (RC plasma loss, §7). The lost volume V_s follows a
//! first-order lag behind a drive D(t) that moves linearly over Δt to
//! D_to = V85·sin α_to / sin 85° + V70·L_to / 70 mmHg:
//! ```text
//! dV_s/dt = q = (D(t) − V_s)/τ
//! ```
//! From rest this is exactly the thesis's ramp and hold solutions:
//! q = (Vmax/Δt)(1 − e^(−s/τ)), V_s = (Vmax/Δt)(s − τ(1 − e^(−s/τ))) for s ≤ Δt,
//! V_s = Vmax(1 − (τ/Δt)(1 − e^(−Δt/τ))e^(−(s−Δt)/τ)) after. The engine
//! advances V_s exactly over each step for D linear within it (see
//! [`lag_step`]) and withdraws the change from the sequestering compartments
//! in proportion to their weights (7 : 40 : 16 for sp : ll : ab, CVSim), so
//! Σ V_i + V_s stays the total blood volume to rounding.

use serde::{Deserialize, Serialize};

use super::{ParamInfo, ParamScale};
use crate::sim::units::Unit;

/// One compartment's hydrostatic bias at 90°.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HydrostaticBias {
    /// Compartment name.
    pub compartment: String,
    /// P_max \[mmHg\]: the bias at 90° (scaled by sin α).
    pub pmax: f64,
}

/// Where sequestered plasma comes from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SequestrationSite {
    /// Compartment name.
    pub compartment: String,
    /// Relative weight of its share of the leak.
    pub weight: f64,
}

fn default_ramp() -> f64 {
    2.0
}
fn default_tau() -> f64 {
    276.0
}
fn default_v85() -> f64 {
    300.0
}
fn default_v70() -> f64 {
    491.0
}

/// The posture element of a netlist.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Posture {
    /// Tilt angle α \[deg\], 0 supine, 90 upright (`tilt.angle`).
    #[serde(default)]
    pub angle_deg: f64,
    /// Ramp duration Δt \[s\] of tilt and LBNP changes (`tilt.ramp_s`).
    #[serde(default = "default_ramp")]
    pub ramp_s: f64,
    /// LBNP level \[mmHg\] (`lbnp.pressure`).
    #[serde(default)]
    pub lbnp_mmhg: f64,
    /// Sequestration on (1) or off (0) (`sequestration.enabled`).
    #[serde(default)]
    pub sequestration: f64,
    /// Sequestration time constant τ \[s\] (`sequestration.time_constant`).
    #[serde(default = "default_tau")]
    pub sequestration_tau_s: f64,
    /// Sequestered volume at 85° \[ml\] (`sequestration.volume_85`).
    #[serde(default = "default_v85")]
    pub sequestration_85_ml: f64,
    /// Sequestered volume at 70 mmHg LBNP \[ml\] (`sequestration.volume_lbnp_70`).
    #[serde(default = "default_v70")]
    pub sequestration_lbnp_70_ml: f64,
    /// Hydrostatic biases (`tilt.pmax_NAME`).
    pub hydrostatic: Vec<HydrostaticBias>,
    /// Compartments LBNP acts on.
    pub lbnp: Vec<String>,
    /// Where the sequestered volume is withdrawn.
    pub sequestration_sites: Vec<SequestrationSite>,
    /// The external pressure that falls with the tilt (`thorax`), if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub thoracic: Option<String>,
    /// Its fall at 90° ΔP_th \[mmHg\] (`tilt.thoracic_drop`; 0: constant).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub thoracic_drop_mmhg: f64,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

/// Tilt angle (`tilt.angle`) \[deg\].
pub const TILT_ANGLE: ParamInfo =
    ParamInfo::new("tilt.angle", "Tilt angle", Unit::Angle, ParamScale::NonNegative).range(0.0, 90.0);
/// Ramp duration (`tilt.ramp_s`) \[s\].
pub const TILT_RAMP: ParamInfo =
    ParamInfo::new("tilt.ramp_s", "Tilt/LBNP ramp duration", Unit::Time, ParamScale::NonNegative).range(0.0, 120.0);
/// LBNP level (`lbnp.pressure`) \[mmHg\].
pub const LBNP: ParamInfo =
    ParamInfo::new("lbnp.pressure", "Lower-body negative pressure", Unit::Pressure, ParamScale::NonNegative)
        .range(0.0, 100.0);
/// Sequestration switch (`sequestration.enabled`).
pub const SEQ_ENABLED: ParamInfo = ParamInfo::new(
    "sequestration.enabled",
    "Interstitial sequestration (0 off, 1 on)",
    Unit::Switch,
    ParamScale::NonNegative,
)
.range(0.0, 1.0);
/// Sequestration time constant (`sequestration.time_constant`) \[s\].
pub const SEQ_TAU: ParamInfo =
    ParamInfo::new("sequestration.time_constant", "Sequestration time constant τ", Unit::Time, ParamScale::Positive)
        .range(1.0, 3600.0);
/// Sequestered volume at 85° (`sequestration.volume_85`) \[ml\].
pub const SEQ_V85: ParamInfo =
    ParamInfo::new("sequestration.volume_85", "Sequestered volume at 85°", Unit::Volume, ParamScale::NonNegative)
        .range(0.0, 1500.0);
/// Sequestered volume at 70 mmHg LBNP (`sequestration.volume_lbnp_70`) \[ml\].
pub const SEQ_V70: ParamInfo = ParamInfo::new(
    "sequestration.volume_lbnp_70",
    "Sequestered volume at 70 mmHg LBNP",
    Unit::Volume,
    ParamScale::NonNegative,
)
.range(0.0, 1500.0);
/// The thoracic pressure's fall at 90° (`tilt.thoracic_drop`) \[mmHg\].
pub const THORACIC_DROP: ParamInfo =
    ParamInfo::new("tilt.thoracic_drop", "Thoracic pressure fall at 90°", Unit::Pressure, ParamScale::NonNegative)
        .range(0.0, 20.0);
/// A hydrostatic bias at 90° (`tilt.pmax_NAME`) \[mmHg\].
pub const PMAX: ParamInfo =
    ParamInfo::new("pmax", "Hydrostatic bias at 90°", Unit::Pressure, ParamScale::NonNegative).range(0.0, 150.0);

/// The posture's parameter prefixes, reserved for it in a netlist.
pub const POSTURE_PREFIXES: [&str; 3] = ["tilt", "lbnp", "sequestration"];

/// A raised-cosine ramp of one quantity.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Ramp {
    /// Value at the ramp's start.
    pub from: f64,
    /// Value at its end (and after).
    pub to: f64,
    /// Start time \[s\].
    pub start: f64,
}

impl Ramp {
    /// A quantity at rest at `value`.
    pub fn at_rest(value: f64) -> Self {
        Self { from: value, to: value, start: f64::NEG_INFINITY }
    }

    /// Raised-cosine value at time `t` for a ramp of `duration` s.
    #[inline]
    pub fn raised_cosine(&self, t: f64, duration: f64) -> f64 {
        let s = t - self.start;
        if s >= duration || duration <= 0.0 || duration.is_nan() || self.from == self.to {
            self.to
        } else if s <= 0.0 {
            self.from
        } else {
            let w = 0.5 * (1.0 - (std::f64::consts::PI * s / duration).cos());
            self.from + (self.to - self.from) * w
        }
    }

    /// Linear value at time `t` for a ramp of `duration` s.
    #[inline]
    pub fn linear(&self, t: f64, duration: f64) -> f64 {
        let s = t - self.start;
        if s >= duration || duration <= 0.0 || duration.is_nan() || self.from == self.to {
            self.to
        } else if s <= 0.0 {
            self.from
        } else {
            self.from + (self.to - self.from) * s / duration
        }
    }

    /// True once the ramp has ended at time `t`.
    pub fn done(&self, t: f64, duration: f64) -> bool {
        self.from == self.to || t - self.start >= duration
    }
}

/// V_s after a step of `h` s from `v` with the drive moving linearly from
/// `d0` to `d1` (exact solution of dV/dt = (D − V)/τ).
#[inline]
pub fn lag_step(v: f64, d0: f64, d1: f64, h: f64, tau: f64) -> f64 {
    if h <= 0.0 || h.is_nan() {
        return v;
    }
    let k = (d1 - d0) / h;
    let decay = (-h / tau).exp();
    d1 - k * tau + (v - d0 + k * tau) * decay
}

impl Posture {
    /// The sequestration drive's end value for an angle and LBNP level \[ml\].
    pub fn drive_for(&self, angle_deg: f64, lbnp: f64) -> f64 {
        if self.sequestration == 0.0 {
            return 0.0;
        }
        self.sequestration_85_ml * angle_deg.to_radians().sin() / 85f64.to_radians().sin()
            + self.sequestration_lbnp_70_ml * lbnp / 70.0
    }

    /// Checks the parameter ranges and the lists.
    pub fn validate(&self) -> Result<(), String> {
        for (info, v) in [
            (TILT_ANGLE, self.angle_deg),
            (TILT_RAMP, self.ramp_s),
            (LBNP, self.lbnp_mmhg),
            (SEQ_ENABLED, self.sequestration),
            (SEQ_TAU, self.sequestration_tau_s),
            (SEQ_V85, self.sequestration_85_ml),
            (SEQ_V70, self.sequestration_lbnp_70_ml),
            (THORACIC_DROP, self.thoracic_drop_mmhg),
        ] {
            info.check(v)?;
        }
        if self.sequestration != 0.0 && self.sequestration != 1.0 {
            return Err(format!("sequestration.enabled must be 0 or 1, got {}", self.sequestration));
        }
        for h in &self.hydrostatic {
            PMAX.check(h.pmax).map_err(|m| format!("hydrostatic bias of \"{}\": {m}", h.compartment))?;
        }
        let total: f64 = self.sequestration_sites.iter().map(|s| s.weight).sum();
        if self.sequestration_sites.iter().any(|s| !(s.weight >= 0.0 && s.weight.is_finite()))
            || (!self.sequestration_sites.is_empty() && (total <= 0.0 || total.is_nan()))
        {
            return Err("sequestration site weights must be ≥ 0 with a positive sum".into());
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lag_follows_the_thesis_ramp_and_hold_formulas() {
        let (vmax, ramp, tau) = (300.0, 2.0, 276.0);
        let drive = Ramp { from: 0.0, to: vmax, start: 0.0 };
        let (mut v, mut t, h) = (0.0, 0.0, 0.01);
        while t < 600.0 - 1e-9 {
            let (d0, d1) = (drive.linear(t, ramp), drive.linear(t + h, ramp));
            v = lag_step(v, d0, d1, h, tau);
            t += h;
            let s = t;
            let expect = if s <= ramp {
                vmax / ramp * (s - tau * (1.0 - (-s / tau).exp()))
            } else {
                vmax * (1.0 - tau / ramp * (1.0 - (-ramp / tau).exp()) * (-(s - ramp) / tau).exp())
            };
            assert!((v - expect).abs() < 1e-9 * vmax, "t {t}: {v} vs {expect}");
        }
    }

    #[test]
    fn raised_cosine_ramp() {
        let r = Ramp { from: 0.0, to: 75.0, start: 10.0 };
        assert_eq!(r.raised_cosine(9.0, 2.0), 0.0);
        assert!((r.raised_cosine(11.0, 2.0) - 37.5).abs() < 1e-12);
        assert_eq!(r.raised_cosine(12.5, 2.0), 75.0);
        assert_eq!(r.raised_cosine(10.0, 0.0), 75.0);
    }
}
