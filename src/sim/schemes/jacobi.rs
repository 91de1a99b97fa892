//! The thesis's Jacobi-like scheme \[4.2\].
//!
//! ```text
//! V⁽ⁿ⁺¹⁾ = V⁽ⁿ⁾ + δt (Q_in⁽ⁿ⁾ − Q_out⁽ⁿ⁾)
//! Q⁽ⁿ⁺¹⁾ = Q(P⁽ⁿ⁾)                          (flows from the OLD pressures)
//! P⁽ⁿ⁺¹⁾ = P(V⁽ⁿ⁺¹⁾, e(t⁽ⁿ⁺¹⁾))
//! ```
//! The flows lag one step behind the pressures, which halves the stable step:
//! δt < C·R1R2/(R1+R2) for the single passive compartment.

use super::{Kernel, StepReport, advance_clock, move_volumes, update_flows};
use crate::sim::network::{Network, State};

/// One step.
#[inline]
pub(super) fn step(network: &Network, kernel: &mut Kernel, state: &mut State, dt: f64) -> StepReport {
    if kernel.element {
        return super::element_step::<true>(network, kernel, state, dt);
    }
    move_volumes(kernel, state, dt);
    // state.pressures still holds P⁽ⁿ⁾ here.
    update_flows(network, kernel, state, dt);
    let report = advance_clock(network, kernel, state, dt);
    kernel.compute_pressures(network, &state.volumes, state.activation, &mut state.pressures);
    report
}
