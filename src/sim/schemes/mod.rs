//! Time-stepping schemes.
//!
//! | name | order | what it does |
//! |---|---|---|
//! | `gauss-seidel` (default) | 1 | the thesis's scheme: volumes from the old flows, pressures from the new volumes, flows from the **new** pressures [4.4, 4.13] |
//! | `jacobi` | 1 | the same with flows from the **old** pressures [4.2]; half the stable step |
//! | `rk4` | 4 | classical Runge–Kutta with valve switching located as events and steps ending on beat boundaries, so its order survives the valves |
//!
//! Every scheme moves each connection's flow out of one compartment and into
//! another in the same update, so total blood volume is conserved to rounding.

mod gauss_seidel;
mod jacobi;
mod rk4_events;

use serde::{Deserialize, Serialize};

use super::network::{Network, State};

pub use rk4_events::Rk4Workspace;

/// A time-stepping scheme.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Scheme {
    /// The thesis's Gauss–Seidel-like scheme.
    #[default]
    GaussSeidel,
    /// The thesis's Jacobi-like scheme.
    Jacobi,
    /// RK4 with located valve events.
    Rk4,
}

impl Scheme {
    /// Every scheme, in menu order.
    pub const ALL: [Scheme; 3] = [Scheme::GaussSeidel, Scheme::Jacobi, Scheme::Rk4];

    /// The CLI name.
    pub fn name(self) -> &'static str {
        match self {
            Scheme::GaussSeidel => "gauss-seidel",
            Scheme::Jacobi => "jacobi",
            Scheme::Rk4 => "rk4",
        }
    }

    /// Parses a CLI name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|s| s.name() == name)
    }

    /// A step size that is accurate and stable for everyday use [s].
    pub fn default_dt(self) -> f64 {
        match self {
            Scheme::GaussSeidel | Scheme::Jacobi => 1e-4,
            Scheme::Rk4 => 1e-3,
        }
    }
}

/// What one step did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepReport {
    /// Time actually advanced [s] (≤ dt: the RK4 scheme stops on beat ends).
    pub dt: f64,
    /// A new beat started during (or at the end of) this step.
    pub beat_started: bool,
    /// Fraction of the step at which the beat started (1 = at its end).
    pub beat_fraction: f64,
}

/// A scheme with the scratch memory it needs, reused across steps.
#[derive(Clone, Debug, Default)]
pub struct Integrator {
    /// The scheme.
    pub scheme: Scheme,
    rk4: Rk4Workspace,
}

impl Integrator {
    /// An integrator for a scheme.
    pub fn new(scheme: Scheme) -> Self {
        Self { scheme, rk4: Rk4Workspace::default() }
    }

    /// Advances the state by (at most) `dt` seconds.
    #[inline]
    pub fn step(&mut self, network: &Network, state: &mut State, dt: f64) -> StepReport {
        match self.scheme {
            Scheme::GaussSeidel => gauss_seidel::step(network, state, dt),
            Scheme::Jacobi => jacobi::step(network, state, dt),
            Scheme::Rk4 => self.rk4.step(network, state, dt),
        }
    }
}

/// Shared by the two explicit schemes: advance the beat clock and activation.
#[inline]
fn advance_clock(network: &Network, state: &mut State, dt: f64) -> StepReport {
    let fired = state.clock.advance(dt, network.heart_rate_bpm());
    state.time += dt;
    state.activation = network.activation(state.clock.time_in_beat, state.clock.beat_period);
    StepReport { dt, beat_started: fired.is_some(), beat_fraction: fired.unwrap_or(1.0) }
}

/// Shared by the two explicit schemes: V⁽ⁿ⁺¹⁾ = V⁽ⁿ⁾ + δt·(Q_in − Q_out).
#[inline]
fn move_volumes(network: &Network, state: &mut State, dt: f64) {
    let volumes = &mut state.volumes;
    for ((&q, &from), &to) in state.flows.iter().zip(network.connection_from()).zip(network.connection_to()) {
        let moved = dt * q;
        volumes[from] -= moved;
        volumes[to] += moved;
    }
}

/// Shared by the two explicit schemes: each connection's new flow from the
/// pressures currently in `state.pressures`.
#[inline]
fn update_flows(network: &Network, state: &mut State, dt: f64) {
    let pressures = &state.pressures;
    let laws = network.connection_laws();
    let from = network.connection_from();
    let to = network.connection_to();
    for (j, (q, open)) in state.flows.iter_mut().zip(state.open.iter_mut()).enumerate() {
        let drop = pressures[from[j]] - pressures[to[j]];
        *q = laws[j].explicit_step(drop, *q, open, dt);
    }
}
