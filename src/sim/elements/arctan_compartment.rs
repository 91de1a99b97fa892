//! Arctan (saturating) venous compartment — Heldt's nonlinear capacitance.
//!
//! ```text
//! V  = V0 + (2ΔVmax/π)·atan(π·C0·ΔP / (2ΔVmax))        ΔP = P − P_ref (transmural)
//! ΔP = (2ΔVmax/(π·C0))·tan(π·(V − V0) / (2ΔVmax))       (the law the engine evaluates)
//! C(ΔP) = dV/dΔP = C0 / (1 + (π·C0·ΔP/(2ΔVmax))²)
//! dV/dt = Σ Q_in − Σ Q_out − Q_loss
//! ```
//! C0 \[ml/mmHg\] is the compliance at zero transmural pressure, ΔVmax \[ml\]
//! the most volume the vessel can take up above (or give up below) V0: the
//! law is odd in ΔP and saturates at V0 ± ΔVmax (Heldt 2002, thesis eq. 2.21;
//! CVSim `equation.c`). The reference pressure P_ref (thoracic, hydrostatic
//! bias, LBNP) is added by the external pressures and the posture element.
//! Near saturation the tangent grows without bound; the argument is capped
//! at ±(π/2)(1 − 10⁻⁹) so the pressure stays finite (≈ 10⁹ × C0 scale, which
//! the health check reports as unstable) rather than becoming ±∞ or NaN.

use serde::{Deserialize, Serialize};

use super::{ParamInfo, ParamScale};
use crate::sim::units::Unit;

/// Largest |π(V − V0)/(2ΔVmax)| evaluated (just below π/2).
const MAX_ARGUMENT: f64 = std::f64::consts::FRAC_PI_2 * (1.0 - 1e-9);

/// Arctan vessel compartment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArctanCompartment {
    /// C0, the compliance at zero transmural pressure \[ml/mmHg\].
    pub compliance: f64,
    /// ΔVmax, the largest volume change from V0 \[ml\].
    pub max_volume_change: f64,
    /// V0 \[ml\].
    #[serde(default)]
    pub unstressed_volume: f64,
}

impl ArctanCompartment {
    /// Parameters a user may set, with units.
    pub const PARAMS: &'static [ParamInfo] = &[
        ParamInfo::new("compliance", "Compliance at 0 mmHg C0", Unit::Compliance, ParamScale::Positive),
        ParamInfo::new("max_volume_change", "Largest volume change ΔVmax", Unit::Volume, ParamScale::Positive)
            .range(10.0, 10000.0),
        ParamInfo::new("unstressed_volume", "Unstressed volume", Unit::Volume, ParamScale::NonNegative),
    ];

    /// ΔP(V) \[mmHg\], transmural.
    #[inline]
    pub fn pressure(&self, volume: f64) -> f64 {
        let half_pi_over = std::f64::consts::FRAC_PI_2 / self.max_volume_change;
        let x = ((volume - self.unstressed_volume) * half_pi_over).clamp(-MAX_ARGUMENT, MAX_ARGUMENT);
        x.tan() / (half_pi_over * self.compliance)
    }

    /// V(ΔP) \[ml\], the inverse of [`Self::pressure`].
    pub fn volume_at(&self, pressure: f64) -> f64 {
        let k = std::f64::consts::FRAC_PI_2 / self.max_volume_change;
        self.unstressed_volume + (k * self.compliance * pressure).atan() / k
    }

    /// dV/dP \[ml/mmHg\] at a volume.
    pub fn compliance_at(&self, volume: f64) -> f64 {
        let k = std::f64::consts::FRAC_PI_2 / self.max_volume_change;
        let x = k * self.compliance * self.pressure(volume);
        self.compliance / (1.0 + x * x)
    }

    pub(crate) fn param_mut(&mut self, key: &str) -> Option<&mut f64> {
        match key {
            "compliance" => Some(&mut self.compliance),
            "max_volume_change" => Some(&mut self.max_volume_change),
            "unstressed_volume" => Some(&mut self.unstressed_volume),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_and_slope_agree_with_the_arctan_law() {
        let c = ArctanCompartment { compliance: 55.0, max_volume_change: 1500.0, unstressed_volume: 1300.0 };
        for p in [-20.0, -3.0, 0.0, 2.5, 10.0, 40.0] {
            let v = c.volume_at(p);
            let expect =
                1300.0 + 2.0 * 1500.0 / std::f64::consts::PI * (std::f64::consts::PI * 55.0 * p / 3000.0).atan();
            assert!((v - expect).abs() < 1e-9, "V({p}) = {v}, want {expect}");
            assert!((c.pressure(v) - p).abs() < 1e-9);
            let h = 1e-4;
            let slope = (c.volume_at(p + h) - c.volume_at(p - h)) / (2.0 * h);
            assert!((c.compliance_at(v) - slope).abs() < 1e-6 * slope);
        }
        assert_eq!(c.compliance_at(1300.0), 55.0);
        assert!(c.pressure(1e9).is_finite() && c.pressure(-1e9).is_finite());
    }
}
