//! Valve with inertia (Smith 2004) — blood in the valve plane has mass —
//! optionally leaking (regurgitant) when it should be shut.
//!
//! Competent (no backflow factor, the default):
//! ```text
//! open:   L · dQ/dt = P_from − P_to − R · Q
//! shut:   Q = 0,  dQ/dt = 0
//! opens  when P_from > P_to (while shut)
//! closes when Q returns to zero (while open)
//! ```
//! Because of inertia the flow keeps going for a moment after the pressure
//! drop reverses (the dicrotic notch); the valve shuts only when the flow
//! itself reaches zero, and the flow is clamped there.
//!
//! Leaking, with backflow factor k (`backflow_factor`, > 0; +∞ = competent),
//! the same blood column now also flows backwards through k·R:
//! ```text
//! open (forward):    L · dQ/dt = ΔP − R · Q        Q ≥ 0
//! shut (backflow):   L · dQ/dt = ΔP − k·R · Q      Q ≤ 0
//! switches when Q crosses zero (either way); at Q = 0 the sign of ΔP picks the branch
//! ```
//! Q is continuous: a closing valve's flow decelerates to zero and only then
//! reverses, so closure makes no jump and no oscillation. Under a constant
//! ΔP < 0 the backflow relaxes with time constant L/(k·R) to ΔP/(k·R), the
//! leaky (non-inertial) valve's backflow. The explicit schemes advance the
//! backflow branch linearly implicitly in k·R,
//! Q⁽ⁿ⁺¹⁾ = (Q⁽ⁿ⁾ + δt·ΔP/L) / (1 + δt·k·R/L), because a large k makes
//! L/(k·R) shorter than the step; the forward branch is the thesis's
//! explicit update \[4.10\], unchanged.

use serde::{Deserialize, Serialize};

use super::{ParamInfo, ParamScale};
use crate::sim::units::Unit;

/// Valve with inertance, closing on zero flow; optionally regurgitant.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InertialValve {
    /// R \[mmHg·s/ml\].
    pub resistance: f64,
    /// L \[mmHg·s²/ml\].
    pub inertance: f64,
    /// Backflow factor k (backflow resistance k·R, > 0); `None` = competent (k = +∞).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub backflow_factor: Option<f64>,
}

impl InertialValve {
    /// Parameters a user may set, with units.
    pub const PARAMS: &'static [ParamInfo] = &[
        ParamInfo::new("resistance", "Resistance", Unit::Resistance, ParamScale::Positive),
        ParamInfo::new("inertance", "Inertance", Unit::Inertance, ParamScale::Positive),
        ParamInfo::new("backflow_factor", "Backflow factor k (inf = competent)", Unit::Ratio, ParamScale::Positive)
            .range(1.0, 1e6),
    ];

    /// A competent valve.
    pub fn new(resistance: f64, inertance: f64) -> Self {
        Self { resistance, inertance, backflow_factor: None }
    }

    /// The backflow factor k; +∞ for a competent valve.
    pub fn backflow_factor_or_infinity(&self) -> f64 {
        self.backflow_factor.unwrap_or(f64::INFINITY)
    }

    /// Sets k; +∞ makes the valve competent.
    pub fn set_backflow_factor(&mut self, k: f64) {
        self.backflow_factor = if k.is_finite() { Some(k) } else { None };
    }

    /// The backflow factor if the valve leaks (finite k).
    #[inline]
    fn leak(&self) -> Option<f64> {
        self.backflow_factor.filter(|k| k.is_finite())
    }

    /// True if the valve leaks when shut.
    #[inline]
    pub fn leaks(&self) -> bool {
        self.leak().is_some()
    }

    /// dQ/dt \[ml/s²\]: forward law while open; while shut 0 (competent) or
    /// the backflow law.
    #[inline]
    pub fn flow_rate_of_change(&self, pressure_drop: f64, flow: f64, open: bool) -> f64 {
        if open {
            (pressure_drop - self.resistance * flow) / self.inertance
        } else if let Some(k) = self.leak() {
            (pressure_drop - k * self.resistance * flow) / self.inertance
        } else {
            0.0
        }
    }

    /// One Gauss–Seidel-like step: advances the flow and the open/shut state.
    #[inline]
    pub fn step(&self, pressure_drop: f64, flow: f64, open: &mut bool, dt: f64) -> f64 {
        if let Some(k) = self.leak() {
            return self.leaky_step(k, pressure_drop, flow, open, dt);
        }
        Self::competent_step(self.resistance, 1.0 / self.inertance, pressure_drop, flow, open, dt)
    }

    /// [`Self::step`] of a competent valve with R and 1/L given, so the
    /// explicit schemes' kernel can keep 1/L instead of dividing every step
    /// (one formula for both, hence the same bits):
    /// open: Q + δt·(ΔP − R·Q)·(1/L), shutting where that is ≤ 0; shut: δt·ΔP·(1/L) once ΔP > 0.
    #[inline(always)]
    pub fn competent_step(
        resistance: f64,
        inverse_inertance: f64,
        pressure_drop: f64,
        flow: f64,
        open: &mut bool,
        dt: f64,
    ) -> f64 {
        if *open {
            let next = flow + dt * ((pressure_drop - resistance * flow) * inverse_inertance);
            if next <= 0.0 {
                *open = false;
                0.0
            } else {
                next
            }
        } else if pressure_drop > 0.0 {
            *open = true;
            dt * pressure_drop * inverse_inertance
        } else {
            0.0
        }
    }

    /// The leaking valve's step: the branch of the flow's sign (of ΔP's at
    /// Q = 0); a step that would carry the flow through zero stops it there
    /// and switches branch (the next step goes on from Q = 0).
    #[inline]
    fn leaky_step(&self, k: f64, pressure_drop: f64, flow: f64, open: &mut bool, dt: f64) -> f64 {
        let forward = if flow == 0.0 { pressure_drop > 0.0 } else { flow > 0.0 };
        let next = if forward {
            flow + dt * (pressure_drop - self.resistance * flow) / self.inertance
        } else {
            (flow + dt * pressure_drop / self.inertance) / (1.0 + dt * k * self.resistance / self.inertance)
        };
        if (forward && next < 0.0) || (!forward && next > 0.0) {
            *open = !forward;
            0.0
        } else {
            *open = forward;
            next
        }
    }

    /// The mode consistent with a state (at start, after jumps and beat ends).
    pub fn consistent_mode(&self, pressure_drop: f64, flow: f64, open: bool) -> bool {
        if self.leaks() {
            if flow == 0.0 { pressure_drop > 0.0 } else { flow > 0.0 }
        } else if open {
            flow > 0.0 || pressure_drop > 0.0
        } else {
            pressure_drop > 0.0
        }
    }

    /// Switching function for event location, positive while the mode holds:
    /// the flow while open; −ΔP while shut and competent; −Q while leaking
    /// backwards. At Q = 0 a leaking valve's mode follows ΔP's sign.
    #[inline]
    pub fn switching_function(&self, pressure_drop: f64, flow: f64, open: bool) -> f64 {
        let leaks = self.leaks();
        match (open, leaks) {
            (true, false) => flow,
            (false, false) => -pressure_drop,
            (true, true) => {
                if flow == 0.0 {
                    pressure_drop
                } else {
                    flow
                }
            }
            (false, true) => {
                if flow == 0.0 {
                    -pressure_drop
                } else {
                    -flow
                }
            }
        }
    }

    pub(crate) fn param_mut(&mut self, key: &str) -> Option<&mut f64> {
        match key {
            "resistance" => Some(&mut self.resistance),
            "inertance" => Some(&mut self.inertance),
            "backflow_factor" => self.backflow_factor.as_mut(),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn valve(k: Option<f64>) -> InertialValve {
        InertialValve { resistance: 0.04, inertance: 4e-4, backflow_factor: k }
    }

    #[test]
    fn backflow_settles_at_dp_over_kr() {
        // Constant ΔP = −80 mmHg from rest: Q → ΔP/(k·R) = −80/(20·0.04) = −100 ml/s.
        let v = valve(Some(20.0));
        let (mut q, mut open) = (0.0, true);
        for _ in 0..20_000 {
            q = v.step(-80.0, q, &mut open, 1e-4);
        }
        assert!(!open);
        assert!((q + 100.0).abs() < 1e-9, "{q}");
        // The same drop forward: ΔP/R = 2000 ml/s.
        let (mut q, mut open) = (0.0, false);
        for _ in 0..20_000 {
            q = v.step(80.0, q, &mut open, 1e-4);
        }
        assert!(open && (q - 2000.0).abs() < 1e-6, "{q}");
    }

    #[test]
    fn backflow_step_is_stable_when_l_over_kr_is_below_the_step() {
        // L/(kR) = 4e-4/(1000·0.04) = 1e-5 s, a tenth of the step: no oscillation.
        let v = valve(Some(1000.0));
        let (mut q, mut open) = (0.0, false);
        let mut last = 0.0;
        for _ in 0..1000 {
            q = v.step(-40.0, q, &mut open, 1e-4);
            assert!(q <= 0.0 && q <= last + 1e-12, "monotone approach: {last} → {q}");
            last = q;
        }
        assert!((q + 1.0).abs() < 1e-9, "{q}");
    }

    #[test]
    fn flow_reverses_through_zero_without_a_jump() {
        let v = valve(Some(10.0));
        // Forward flow decelerating under a reversed drop: clamps at 0, then goes negative.
        let mut open = true;
        let q1 = v.step(-50.0, 1.0, &mut open, 1e-4);
        assert_eq!((q1, open), (0.0, false));
        let q2 = v.step(-50.0, q1, &mut open, 1e-4);
        assert!(q2 < 0.0 && !open);
        // And back: backflow decelerating under a forward drop.
        let q3 = v.step(50.0, -0.5, &mut open, 1e-4);
        assert_eq!((q3, open), (0.0, true));
        let q4 = v.step(50.0, q3, &mut open, 1e-4);
        assert!(q4 > 0.0 && open);
    }

    #[test]
    fn competent_valve_never_flows_backwards() {
        let v = valve(None);
        let mut open = true;
        let mut q = 5.0;
        for _ in 0..100 {
            q = v.step(-50.0, q, &mut open, 1e-4);
            assert!(q >= 0.0);
        }
        assert!(!open && q == 0.0);
        assert_eq!(v.flow_rate_of_change(-50.0, 0.0, false), 0.0);
        assert_eq!(valve(Some(10.0)).flow_rate_of_change(-50.0, -1.0, false), (-50.0 + 10.0 * 0.04) / 4e-4);
    }
}
