//! The thesis's Gauss–Seidel-like scheme [4.4, 4.10, 4.13].
//!
//! ```text
//! V⁽ⁿ⁺¹⁾ = V⁽ⁿ⁾ + δt (Q_in⁽ⁿ⁾ − Q_out⁽ⁿ⁾)
//! P⁽ⁿ⁺¹⁾ = P(V⁽ⁿ⁺¹⁾, e(t⁽ⁿ⁺¹⁾))             (active: (C⁽ⁿ⁾P⁽ⁿ⁾ + δtΔQ)/C⁽ⁿ⁺¹⁾)
//! Q⁽ⁿ⁺¹⁾ = (P_from⁽ⁿ⁺¹⁾ − P_to⁽ⁿ⁺¹⁾)/R         (valves: 0 when the drop is ≤ 0)
//! Q⁽ⁿ⁺¹⁾ = Q⁽ⁿ⁾ + δt/L (ΔP⁽ⁿ⁺¹⁾ − R Q⁽ⁿ⁾)      (inertial connections)
//! ```
//! Stable for the single passive compartment while δt < 2·C·R1R2/(R1+R2).

use super::{Kernel, StepReport, advance_clock, move_volumes, update_flows};
use crate::sim::network::{Network, State};

/// One step.
#[inline]
pub(super) fn step(network: &Network, kernel: &mut Kernel, state: &mut State, dt: f64) -> StepReport {
    if kernel.element {
        return super::element_step::<false>(network, kernel, state, dt);
    }
    let report = advance_clock(network, kernel, state, dt);
    move_volumes(kernel, state, dt);
    kernel.compute_pressures(network, &state.volumes, state.activation, &mut state.pressures);
    update_flows(network, kernel, state, dt);
    report
}
