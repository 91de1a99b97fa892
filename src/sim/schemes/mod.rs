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

use super::driver::{DriverShape, REFERENCE_PERIOD_S, Timing};
use super::elements::{CompartmentLaw, ConnectionLaw, Edpvr};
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
///
/// The explicit schemes keep a [`Kernel`] derived from the network's
/// parameters; after changing the parameters of the network passed to
/// [`Self::step`], call [`Self::invalidate`] ([`crate::sim::Simulation`] does).
#[derive(Clone, Debug, Default)]
pub struct Integrator {
    /// The scheme.
    pub scheme: Scheme,
    rk4: Rk4Workspace,
    kernel: Kernel,
}

impl Integrator {
    /// An integrator for a scheme.
    pub fn new(scheme: Scheme) -> Self {
        Self { scheme, rk4: Rk4Workspace::default(), kernel: Kernel::default() }
    }

    /// Forgets what was derived from the network's parameters (call after changing them).
    pub fn invalidate(&mut self) {
        self.kernel.built = false;
    }

    /// Advances the state by (at most) `dt` seconds.
    #[inline]
    pub fn step(&mut self, network: &Network, state: &mut State, dt: f64) -> StepReport {
        match self.scheme {
            Scheme::GaussSeidel => gauss_seidel::step(network, self.kernel.prepare(network), state, dt),
            Scheme::Jacobi => jacobi::step(network, self.kernel.prepare(network), state, dt),
            Scheme::Rk4 => self.rk4.step(network, state, dt),
        }
    }
}

/// The explicit schemes' hot-loop form of a network: each law reduced to the
/// numbers its update needs, divisions turned into multiplications
/// (elastance E = 1/C, conductance G = 1/R). Results differ from evaluating
/// the element laws only by rounding. Laws without a reduced form (inertial
/// connections, nonlinear compartments) and models with couplings or external
/// pressures use the element code, so every model runs; none is special-cased.
#[derive(Clone, Debug, Default)]
struct Kernel {
    built: bool,
    /// Compartment pressure laws; `None`: use [`Network::compute_pressures`].
    pressures: Option<Vec<PressureOp>>,
    /// Connection flow laws.
    flows: Vec<FlowOp>,
    /// The Gaussian driver's terms scaled to the current beat's period.
    gaussian: Option<GaussianCache>,
}

/// A Gaussian driver e = Σ A·exp(−B′(t_b − C′)²) with B′, C′ already scaled
/// to one beat period by the driver's timing rule (src/sim/driver.rs), so a
/// step costs one `exp` per term instead of also a square root and two
/// divisions. Evaluated in exactly the driver's order: the same bits.
#[derive(Clone, Debug, Default)]
struct GaussianCache {
    /// The period the scaled terms are for (NaN: none yet).
    period: f64,
    timing: Timing,
    /// (A, B, C) as given.
    terms: Vec<(f64, f64, f64)>,
    /// (A, −B′, C′) at `period`.
    scaled: Vec<(f64, f64, f64)>,
}

impl GaussianCache {
    #[inline]
    fn activation(&mut self, time_in_beat: f64, period_s: f64) -> f64 {
        if period_s != self.period {
            let s = match self.timing {
                Timing::Bazett => (period_s / REFERENCE_PERIOD_S).sqrt(),
                Timing::Fixed => 1.0,
            };
            self.scaled.clear();
            self.scaled.extend(self.terms.iter().map(|&(a, b, c)| (a, -(b / (s * s)), c * s)));
            self.period = period_s;
        }
        let mut e = 0.0;
        for &(a, minus_b, c) in &self.scaled {
            let d = time_in_beat - c;
            e += a * (minus_b * d * d).exp();
        }
        e
    }
}

/// A compartment's pressure law in hot-loop form.
#[derive(Clone, Copy, Debug)]
enum PressureOp {
    /// P = E·(V − V0).
    Linear { elastance: f64, v0: f64 },
    /// P = e·Ees·(V − Vd) + (1 − e)·Eed·(V − V0).
    Chamber { ees: f64, vd: f64, eed: f64, v0: f64 },
    /// A fixed pressure.
    Fixed(f64),
}

/// A connection's explicit update in hot-loop form.
#[derive(Clone, Copy, Debug)]
enum FlowOp {
    /// Q = G·ΔP.
    Resistor { g: f64 },
    /// Q = G·ΔP while ΔP > 0, else 0.
    Valve { g: f64 },
    /// Q = G·ΔP while ΔP > 0, else G_back·ΔP.
    Leaky { g: f64, g_back: f64 },
    /// The element's own [`ConnectionLaw::explicit_step`].
    Law,
}

impl Kernel {
    #[inline]
    fn prepare(&mut self, network: &Network) -> &mut Kernel {
        if !self.built || self.flows.len() != network.connection_count() {
            self.build(network);
        }
        self
    }

    /// e(t_b) of the network's driver.
    #[inline]
    fn activation(&mut self, network: &Network, time_in_beat: f64, period_s: f64) -> f64 {
        let e = match &mut self.gaussian {
            Some(g) => g.activation(time_in_beat, period_s),
            None => network.activation(time_in_beat, period_s),
        };
        debug_assert!(e.to_bits() == network.activation(time_in_beat, period_s).to_bits() || e.is_nan());
        e
    }

    fn build(&mut self, network: &Network) {
        let reduced: Option<Vec<PressureOp>> =
            if network.has_couplings() || !network.netlist().external_pressures.is_empty() {
                None
            } else {
                network
                    .compartment_laws()
                    .iter()
                    .map(|law| match law {
                        CompartmentLaw::Linear(c) => {
                            Some(PressureOp::Linear { elastance: 1.0 / c.compliance, v0: c.unstressed_volume })
                        }
                        CompartmentLaw::Chamber(c) => match c.edpvr {
                            Edpvr::Linear { eed, v0 } => Some(PressureOp::Chamber { ees: c.ees, vd: c.vd, eed, v0 }),
                            Edpvr::Exponential { .. } => None,
                        },
                        CompartmentLaw::Boundary(b) => Some(PressureOp::Fixed(b.pressure)),
                        CompartmentLaw::Exponential(_) => None,
                    })
                    .collect()
            };
        self.pressures = reduced;
        self.gaussian = match &network.netlist().driver {
            DriverShape::Gaussian { terms, timing } => Some(GaussianCache {
                period: f64::NAN,
                timing: *timing,
                terms: terms.iter().map(|t| (t.a, t.b, t.c)).collect(),
                scaled: Vec::new(),
            }),
            _ => None,
        };
        self.flows = network
            .connection_laws()
            .iter()
            .map(|law| match law {
                ConnectionLaw::Resistor(c) => FlowOp::Resistor { g: 1.0 / c.resistance },
                ConnectionLaw::Valve(c) => FlowOp::Valve { g: 1.0 / c.resistance },
                ConnectionLaw::LeakyValve(c) => {
                    FlowOp::Leaky { g: 1.0 / c.resistance, g_back: 1.0 / (c.backflow_factor * c.resistance) }
                }
                ConnectionLaw::InertialResistor(_) | ConnectionLaw::InertialValve(_) => FlowOp::Law,
            })
            .collect();
        self.built = true;
    }

    /// Every pressure from the volumes at activation `e`.
    #[inline]
    fn compute_pressures(&self, network: &Network, volumes: &[f64], e: f64, pressures: &mut [f64]) {
        let Some(ops) = &self.pressures else {
            network.compute_pressures(volumes, e, pressures);
            return;
        };
        for ((p, op), &v) in pressures.iter_mut().zip(ops).zip(volumes) {
            *p = match *op {
                PressureOp::Linear { elastance, v0 } => elastance * (v - v0),
                PressureOp::Chamber { ees, vd, eed, v0 } => e * ees * (v - vd) + (1.0 - e) * (eed * (v - v0)),
                PressureOp::Fixed(pressure) => pressure,
            };
        }
    }
}

/// Shared by the two explicit schemes: advance the beat clock and activation.
#[inline]
fn advance_clock(network: &Network, kernel: &mut Kernel, state: &mut State, dt: f64) -> StepReport {
    let fired = state.clock.advance(dt, network.heart_rate_bpm());
    state.time += dt;
    state.activation = kernel.activation(network, state.clock.time_in_beat, state.clock.beat_period);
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
fn update_flows(network: &Network, kernel: &Kernel, state: &mut State, dt: f64) {
    let pressures = &state.pressures;
    let ends = network.connection_from().iter().zip(network.connection_to());
    let flows = state.flows.iter_mut().zip(state.open.iter_mut());
    for (j, (((q, open), op), (&from, &to))) in flows.zip(&kernel.flows).zip(ends).enumerate() {
        let drop = pressures[from] - pressures[to];
        *q = match *op {
            FlowOp::Resistor { g } => g * drop,
            FlowOp::Valve { g } => {
                *open = drop > 0.0;
                if *open { g * drop } else { 0.0 }
            }
            FlowOp::Leaky { g, g_back } => {
                *open = drop > 0.0;
                if *open { g * drop } else { g_back * drop }
            }
            FlowOp::Law => network.connection_laws()[j].explicit_step(drop, *q, open, dt),
        };
    }
}
