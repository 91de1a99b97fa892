//! A running simulation: network + state + scheme + beat analysis.
//!
//! The caller owns time: [`Simulation::step`] advances one step of the
//! configured `dt`, nothing reads a clock. A health check at every beat
//! start keeps the last good state; if the numbers ever blow up (an
//! extreme parameter makes the explicit scheme unstable), the simulation
//! restores that state and its parameters and says why.

use std::fmt;

use super::beat::{BeatAnalyzer, BeatSummary, STEADY_STATE_TOLERANCE};
use super::netlist::{ModelError, Netlist};
use super::network::{Network, State};
use super::schemes::{Integrator, RunReport, Scheme, StepReport};

/// Beats [`Simulation::settle_reflex`] runs at most (per phase).
pub const MAX_REFLEX_SETTLE_BEATS: u64 = 5000;
/// The step of [`Simulation::settle_reflex`]'s coarse phase \[s\].
pub const REFLEX_SETTLE_DT: f64 = 1e-3;
/// The beat-to-beat tolerance of that phase.
pub const REFLEX_COARSE_TOLERANCE: f64 = 1e-5;

/// Largest |pressure| \[mmHg\] a healthy state may hold.
pub const PRESSURE_LIMIT_MMHG: f64 = 1e5;

/// Why a simulation refused to go on.
#[derive(Clone, Debug, PartialEq)]
pub enum SimError {
    /// The model or a parameter is invalid.
    Model(ModelError),
    /// The state stopped being finite or physical; the last good state was restored.
    Unstable {
        /// Simulated time at which it was detected \[s\].
        time: f64,
        /// What was wrong.
        reason: String,
    },
}

impl fmt::Display for SimError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SimError::Model(e) => write!(f, "{e}"),
            SimError::Unstable { time, reason } => write!(
                f,
                "the simulation became unstable at t = {time:.3} s ({reason}); the last stable state and parameters were restored — try a smaller time step or a less extreme value"
            ),
        }
    }
}

impl std::error::Error for SimError {}

impl From<ModelError> for SimError {
    fn from(e: ModelError) -> Self {
        SimError::Model(e)
    }
}

/// A simulation run.
#[derive(Clone, Debug)]
pub struct Simulation {
    network: Network,
    state: State,
    integrator: Integrator,
    dt: f64,
    analyzer: BeatAnalyzer,
    last_beat: Option<BeatSummary>,
    steps: u64,
    good: Option<(Network, State)>,
    instability: Option<SimError>,
}

impl Simulation {
    /// Assembles a netlist and starts it at its initial state.
    pub fn new(netlist: Netlist, scheme: Scheme, dt: f64) -> Result<Self, ModelError> {
        check_dt(dt)?;
        let network = Network::new(netlist)?;
        let state = network.initial_state();
        let analyzer = BeatAnalyzer::new(&network, &state);
        Ok(Self {
            good: Some((network.clone(), state.clone())),
            network,
            state,
            integrator: Integrator::new(scheme),
            dt,
            analyzer,
            last_beat: None,
            steps: 0,
            instability: None,
        })
    }

    /// The assembled model.
    pub fn network(&self) -> &Network {
        &self.network
    }

    /// The current state.
    pub fn state(&self) -> &State {
        &self.state
    }

    /// Replaces the state (e.g. a chosen initial condition); analysis restarts.
    pub fn set_state(&mut self, state: State) -> Result<(), ModelError> {
        if state.volumes.len() != self.network.compartment_count()
            || state.flows.len() != self.network.connection_count()
            || state.controllers.len() != self.network.netlist().controllers.len()
        {
            return Err(ModelError::new("state", "does not match the model's compartments and connections"));
        }
        self.state = state;
        self.network.refresh_algebraic(&mut self.state);
        self.analyzer = BeatAnalyzer::new(&self.network, &self.state);
        self.last_beat = None;
        Ok(())
    }

    /// The scheme in use.
    pub fn scheme(&self) -> Scheme {
        self.integrator.scheme
    }

    /// Changes the scheme (keeps the state).
    pub fn set_scheme(&mut self, scheme: Scheme) {
        self.integrator = Integrator::new(scheme);
    }

    /// The step size \[s\].
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Changes the step size \[s\].
    pub fn set_dt(&mut self, dt: f64) -> Result<(), ModelError> {
        check_dt(dt)?;
        self.dt = dt;
        Ok(())
    }

    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// The last completed beat's analysis.
    pub fn last_beat(&self) -> Option<&BeatSummary> {
        self.last_beat.as_ref()
    }

    /// The error that stopped the run, if any (cleared by [`Self::clear_instability`]).
    pub fn instability(&self) -> Option<&SimError> {
        self.instability.as_ref()
    }

    /// Forgets a reported instability.
    pub fn clear_instability(&mut self) {
        self.instability = None;
    }

    /// Whether the last beat met the periodic-steady-state tolerance.
    pub fn is_steady(&self, tolerance: f64) -> bool {
        self.last_beat.as_ref().is_some_and(|b| b.periodicity_error < tolerance)
    }

    /// Sets a parameter (clinical units). On error nothing changes.
    pub fn set_param(&mut self, path: &str, value: f64) -> Result<(), ModelError> {
        self.integrator.invalidate();
        self.network.set_param(path, value, &mut self.state)
    }

    /// Replaces the model, keeping nothing of the old state.
    pub fn set_netlist(&mut self, netlist: Netlist) -> Result<(), ModelError> {
        let fresh = Simulation::new(netlist, self.integrator.scheme, self.dt)?;
        *self = fresh;
        Ok(())
    }

    /// One step. Returns the finished beat when one ended.
    #[inline]
    pub fn step(&mut self) -> Option<&BeatSummary> {
        let report = self.integrator.step(&self.network, &mut self.state, self.dt);
        if self.network.has_controllers() {
            self.network.control_step(&mut self.state, report.dt);
        }
        self.steps += 1;
        self.after_step(report)
    }

    /// One step without beat analysis (the benchmark's bare step).
    #[inline]
    pub fn step_unobserved(&mut self) -> StepReport {
        self.steps += 1;
        let report = self.integrator.step(&self.network, &mut self.state, self.dt);
        if self.network.has_controllers() {
            self.network.control_step(&mut self.state, report.dt);
        }
        report
    }

    /// `steps` steps without beat analysis or health checks, as one batch
    /// ([`Integrator::run`]: the same numbers as as many
    /// [`Self::step_unobserved`] calls, with the per-step overhead hoisted
    /// out of the loop). Check [`Self::check_health`] afterwards if the
    /// parameters may be unstable.
    pub fn run_steps_unobserved(&mut self, steps: u64) -> RunReport {
        if self.network.has_controllers() {
            let mut report = RunReport::default();
            for _ in 0..steps {
                let step = self.step_unobserved();
                report.time += step.dt;
                report.beats_started += u64::from(step.beat_started);
            }
            return report;
        }
        self.steps += steps;
        self.integrator.run(&self.network, &mut self.state, self.dt, steps)
    }

    fn after_step(&mut self, report: StepReport) -> Option<&BeatSummary> {
        let mut beat = self.analyzer.record(&self.network, &self.state, report)?;
        if let Some(previous) = self.last_beat.as_ref().filter(|_| self.network.has_controllers()) {
            beat.periodicity_error = beat.periodicity_error.max(reflex_change(previous, &beat));
        }
        self.last_beat = Some(beat);
        if let Err(e) = self.check_health() {
            self.instability = Some(e);
            return None;
        }
        self.good = Some((self.network.clone(), self.state.clone()));
        self.last_beat.as_ref()
    }

    /// Checks the state; if it is not finite or physical, restores the last
    /// good state and parameters and returns why.
    pub fn check_health(&mut self) -> Result<(), SimError> {
        let bad = self
            .state
            .pressures
            .iter()
            .chain(&self.state.volumes)
            .chain(&self.state.flows)
            .chain(self.state.controllers.iter().flat_map(|c| c.delta.iter().chain([&c.filter])))
            .find(|x| !x.is_finite() || x.abs() > PRESSURE_LIMIT_MMHG * 10.0)
            .copied()
            .or_else(|| self.state.pressures.iter().find(|p| p.abs() > PRESSURE_LIMIT_MMHG).copied());
        let Some(bad) = bad else { return Ok(()) };
        let time = self.state.time;
        let reason = if bad.is_finite() {
            format!("a value reached {bad:.3e}")
        } else {
            "a value became NaN or infinite".into()
        };
        if let Some((network, state)) = self.good.clone() {
            self.network = network;
            self.integrator.invalidate();
            self.state = state;
            self.analyzer = BeatAnalyzer::new(&self.network, &self.state);
        }
        Err(SimError::Unstable { time, reason })
    }

    /// Runs whole beats (the first beat counted from now). Stops early on instability.
    pub fn run_beats(&mut self, beats: u64) -> Result<(), SimError> {
        let target = self.state.clock.beats + beats;
        while self.state.clock.beats < target {
            self.step();
            if let Some(e) = self.instability.take() {
                return Err(e);
            }
        }
        Ok(())
    }

    /// Runs for a simulated duration \[s\].
    pub fn run_for(&mut self, seconds: f64) -> Result<(), SimError> {
        let end = self.state.time + seconds;
        while self.state.time < end - 1e-12 {
            self.step();
            if let Some(e) = self.instability.take() {
                return Err(e);
            }
        }
        self.check_health()
    }

    /// Runs until the beat-to-beat change is below `tolerance` (or `max_beats`
    /// pass); returns whether it converged.
    pub fn run_to_steady_state(&mut self, max_beats: u64, tolerance: f64) -> Result<bool, SimError> {
        for _ in 0..max_beats {
            self.run_beats(1)?;
            if self.is_steady(tolerance) {
                return Ok(true);
            }
        }
        Ok(self.is_steady(tolerance))
    }

    /// Runs to the periodic steady state, the reflex included (see
    /// [`Self::is_steady`]); on a model without a controller the same as
    /// [`Self::settle`]. Returns whether it converged.
    ///
    /// With a reflex (minutes of simulated time) the explicit schemes first
    /// run at the larger step [`REFLEX_SETTLE_DT`] to a looser tolerance
    /// ([`REFLEX_COARSE_TOLERANCE`]), then at the configured step to the
    /// default tolerance: the coarse run takes the slow effectors most of the
    /// way for a tenth of the steps, the fine run removes its step-size error.
    /// If the coarse step proves unstable, the fine run starts from the last
    /// stable state instead.
    pub fn settle_reflex(&mut self) -> Result<bool, SimError> {
        let dt = self.dt;
        let explicit = matches!(self.scheme(), Scheme::GaussSeidel | Scheme::Jacobi);
        if self.network.has_controllers() && explicit && dt < REFLEX_SETTLE_DT {
            self.dt = REFLEX_SETTLE_DT;
            let coarse = self.run_to_steady_state(MAX_REFLEX_SETTLE_BEATS, REFLEX_COARSE_TOLERANCE);
            self.dt = dt;
            match coarse {
                Ok(_) | Err(SimError::Unstable { .. }) => {}
                Err(e) => return Err(e),
            }
        }
        self.run_to_steady_state(MAX_REFLEX_SETTLE_BEATS, STEADY_STATE_TOLERANCE)
    }

    /// [`Self::run_to_steady_state`] with the default tolerance; on a model
    /// with a reflex, [`Self::settle_reflex`] (its own beat limit per phase).
    pub fn settle(&mut self, max_beats: u64) -> Result<bool, SimError> {
        if self.network.has_controllers() {
            return self.settle_reflex();
        }
        self.run_to_steady_state(max_beats, STEADY_STATE_TOLERANCE)
    }
}

/// With a reflex, "steady" also needs the heart period, MAP and every
/// effector's beat mean to change by less than the tolerance (relative)
/// from one beat to the next: the largest such change.
fn reflex_change(previous: &BeatSummary, beat: &BeatSummary) -> f64 {
    let relative = |a: f64, b: f64| (a - b).abs() / b.abs().max(1e-12);
    let map = |b: &BeatSummary| b.left.map_or(0.0, |s| s.mean_arterial);
    let mut change = relative(beat.duration, previous.duration).max(relative(map(beat), map(previous)));
    for ((_, a), (_, b)) in beat.controls.iter().zip(&previous.controls) {
        change = change.max(relative(*a, *b));
    }
    if change.is_nan() { f64::INFINITY } else { change }
}

fn check_dt(dt: f64) -> Result<(), ModelError> {
    if dt > 0.0 && dt <= 0.1 && dt.is_finite() {
        Ok(())
    } else {
        Err(ModelError::new("dt", format!("the time step must be in (0, 0.1] s, got {dt}")))
    }
}
