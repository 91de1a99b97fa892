//! A running simulation: network + state + scheme + beat analysis.
//!
//! The caller owns time: [`Simulation::step`] advances one step of the
//! configured `dt`, nothing reads a clock. A health check at every beat
//! start keeps the last good state; if the numbers ever blow up (an
//! extreme parameter makes the explicit scheme unstable), the simulation
//! restores that state and its parameters and says why.

use std::fmt;

use super::beat::{BeatAnalyzer, BeatSummary, STEADY_STATE_TOLERANCE};
pub use super::limits::PRESSURE_LIMIT_MMHG;
use super::limits::{check_dt, check_dt_range, unhealthy_value};
use super::netlist::{ModelError, Netlist};
use super::network::{Network, ReflexSnapshot, State};
use super::schemes::{Integrator, RunReport, Scheme, StepReport, StepRow};
use super::shooting::{SettleMethod, SettleReport, ShootingJob, ShootingOptions, Shot};

/// Beats [`Simulation::settle_reflex`] runs at most (per phase).
pub const MAX_REFLEX_SETTLE_BEATS: u64 = 5000;
/// Longest beat any run may take \[s\]: twice the slowest heart's period
/// (10 bpm, 6 s); [`Simulation::run_beats`] stops a beat that runs past it.
pub const MAX_BEAT_S: f64 = 2.0 * super::network::MAX_HEART_PERIOD_S;
/// The step of [`Simulation::settle_reflex`]'s coarse phase \[s\].
pub const REFLEX_SETTLE_DT: f64 = 1e-3;
/// The beat-to-beat tolerance of that phase.
pub const REFLEX_COARSE_TOLERANCE: f64 = 1e-5;
/// The middle phase of a reflex settle runs at this multiple of the model's
/// step (when that is still below [`REFLEX_SETTLE_DT`]).
pub const REFLEX_MIDDLE_DT_FACTOR: f64 = 3.0;
/// The beat-to-beat tolerance of the middle phase. The coarse orbit differs
/// from the model step's by the coarse step's error, which the slow effectors
/// (τ 20–30 s, a few % a beat) take most of the fine phase to remove; a
/// middle step three times the fine one removes most of it at a third of the
/// cost (a third to two fifths fewer steps in all on `ursino` and `adult`).
pub const REFLEX_MIDDLE_TOLERANCE: f64 = 2e-6;
/// The beat-to-beat tolerance of a settle under a sampled reflex (Heldt's,
/// which averages pressures in 16 Hz bins): its samples fall at a different
/// phase of each beat, so consecutive beats differ by a few 1e-4 for ever and
/// a tighter tolerance would run to the beat limit (5000 beats, 11 s native).
pub const SAMPLED_REFLEX_TOLERANCE: f64 = 1e-3;
/// Simulated time a settle under a sampled reflex runs at least \[s\]: twice
/// its 60 s impulse-response history, so a slow drift the loose tolerance
/// cannot see has died out (MAP within 0.01 mmHg of a 10-minute run).
pub const SAMPLED_REFLEX_MIN_S: f64 = 120.0;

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

/// Steps [`Simulation::run_steps_analysed`] takes at most in one call (its
/// recorded rows: 248 bytes a step).
pub const MAX_ANALYSED_CHUNK: u64 = 1024;

/// What [`Simulation::run_steps_analysed`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct AnalysedRun {
    /// Steps taken.
    pub steps: u64,
    /// The last step started a beat (the chunk stopped there).
    pub beat_started: bool,
    /// ... and the beat it ended passed the checks: its summary is
    /// [`Simulation::last_beat`] (false with an instability).
    pub beat_ended: bool,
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
    /// The last beat that passed the checks (the read-outs of `good`).
    good_beat: Option<BeatSummary>,
    instability: Option<SimError>,
    /// Scratch for [`Self::run_steps_analysed`]'s recorded steps.
    rows: Vec<StepRow>,
    /// Simulated time of the last parameter change \[s\]: a beat that began
    /// before it is not the current parameters' orbit, however steady it was.
    changed_at: f64,
}

impl Simulation {
    /// Assembles a netlist and starts it at its initial state.
    pub fn new(netlist: Netlist, scheme: Scheme, dt: f64) -> Result<Self, ModelError> {
        check_dt_range(dt)?;
        let network = Network::new(netlist)?;
        let state = network.initial_state();
        check_dt(dt, scheme, &network, &state)?;
        let analyzer = BeatAnalyzer::new(&network, &state);
        Ok(Self {
            good: Some((network.clone(), state.clone())),
            good_beat: None,
            network,
            state,
            integrator: Integrator::new(scheme),
            dt,
            analyzer,
            last_beat: None,
            steps: 0,
            instability: None,
            rows: Vec::new(),
            changed_at: f64::NEG_INFINITY,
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
            || state.controllers.len() != self.network.controller_state_count()
        {
            return Err(ModelError::new("state", "does not match the model's compartments and connections"));
        }
        self.state = state;
        self.network.refresh_algebraic(&mut self.state);
        self.analyzer = BeatAnalyzer::new(&self.network, &self.state);
        self.last_beat = None;
        self.good_beat = None;
        Ok(())
    }

    /// Replaces the state by a stored steady state's ([`super::steady_states`]):
    /// the parameters its reflexes had written come back with it (the
    /// heart rate, the carotid baroreflexes' targets from their effectors,
    /// Heldt's reflex from `reflex`), the algebraic values are recomputed,
    /// the analysis restarts and it becomes the last good state. On error
    /// nothing changes.
    pub fn restore(
        &mut self,
        mut state: State,
        heart_rate_bpm: f64,
        reflex: Option<&ReflexSnapshot>,
    ) -> Result<(), ModelError> {
        if state.volumes.len() != self.network.compartment_count()
            || state.flows.len() != self.network.connection_count()
            || state.open.len() != self.network.connection_count()
            || state.controllers.len() != self.network.controller_state_count()
        {
            return Err(ModelError::new("state", "does not match the model's compartments and connections"));
        }
        let mut network = self.network.clone();
        network.restore_controlled(&mut state, heart_rate_bpm);
        if let Some(snapshot) = reflex
            && !network.restore_reflex(snapshot, state.clock.beats, heart_rate_bpm)
        {
            return Err(ModelError::new("state", "does not match the model's reflex"));
        }
        network.refresh_algebraic(&mut state);
        if let Some(bad) = unhealthy_value(&network, &state) {
            return Err(ModelError::new("state", format!("holds an unphysical value ({bad:e})")));
        }
        self.network = network;
        self.integrator.invalidate();
        self.state = state;
        self.analyzer = BeatAnalyzer::new(&self.network, &self.state);
        self.last_beat = None;
        self.good_beat = None;
        self.instability = None;
        self.good = Some((self.network.clone(), self.state.clone()));
        Ok(())
    }

    /// The beat-to-beat tolerance a settle of this model ends at: the
    /// default, or a reflex's fine tolerance.
    pub fn settle_tolerance(&self) -> f64 {
        if self.network.has_controllers() { self.reflex_tolerances().1 } else { STEADY_STATE_TOLERANCE }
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
        check_dt(dt, self.integrator.scheme, &self.network, &self.state)?;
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
        self.network.set_param(path, value, &mut self.state)?;
        self.changed_at = self.state.time;
        Ok(())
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
        let report = self.step_unobserved();
        self.after_step(report)
    }

    /// One step without beat analysis (the benchmark's bare step).
    #[inline]
    pub fn step_unobserved(&mut self) -> StepReport {
        self.steps += 1;
        let report = self.integrator.step(&self.network, &mut self.state, self.dt);
        if self.network.has_dynamics() {
            self.network.dynamics_step(&mut self.state, report.dt);
        }
        report
    }

    /// `steps` steps without beat analysis or health checks, as one batch
    /// ([`Integrator::run`]: the same numbers as as many
    /// [`Self::step_unobserved`] calls, with the per-step overhead hoisted
    /// out of the loop). Check [`Self::check_health`] afterwards if the
    /// parameters may be unstable.
    pub fn run_steps_unobserved(&mut self, steps: u64) -> RunReport {
        if self.network.has_dynamics() {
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
        let beat = self.analyzer.record(&self.network, &self.state, report)?;
        self.close_beat(beat)
    }

    /// What [`Self::step`] does when a beat ends: the reflex's change, the
    /// plausibility and health checks (a roll-back on failure), the good state.
    fn close_beat(&mut self, mut beat: BeatSummary) -> Option<&BeatSummary> {
        if let Some(previous) = self.last_beat.as_ref().filter(|_| self.network.has_controllers()) {
            beat.periodicity_error = beat.periodicity_error.max(reflex_change(previous, &beat));
        }
        let physical = beat.check_physical_in(&self.network);
        self.last_beat = Some(beat);
        let healthy = match physical {
            Ok(()) => self.check_health(),
            Err(what) => Err(self.roll_back(format!("an implausible read-out: {what}"))),
        };
        if let Err(e) = healthy {
            self.instability = Some(e);
            return None;
        }
        self.good = Some((self.network.clone(), self.state.clone()));
        self.good_beat = self.last_beat.clone();
        self.last_beat.as_ref()
    }

    /// Up to `max_steps` steps with the same results as as many [`Self::step`]
    /// calls — state, steps, beat read-outs, health checks and roll-back,
    /// bit for bit — but run in chunks through the batch kernel where it
    /// takes the model ([`Integrator::run_recorded`], the analysis fed from
    /// the steps it recorded), else one step at a time. Stops after the
    /// step that ends a beat (its summary is [`Self::last_beat`]; an
    /// instability is [`Self::instability`], as after `step`) and after the
    /// step that makes [`Self::steps`] a multiple of `stop_every` (0: never),
    /// so a caller can record traces there (the app's live stepping), and
    /// after at most [`MAX_ANALYSED_CHUNK`] steps: call it until the steps
    /// wanted are taken.
    pub fn run_steps_analysed(&mut self, max_steps: u64, stop_every: u64) -> AnalysedRun {
        let mut steps = max_steps.min(MAX_ANALYSED_CHUNK);
        if stop_every > 0 {
            steps = steps.min(stop_every - self.steps % stop_every);
        }
        let mut run = AnalysedRun::default();
        if steps == 0 {
            return run;
        }
        if !self.network.has_dynamics() {
            let mut rows = std::mem::take(&mut self.rows);
            let recorded = self.integrator.run_recorded(&self.network, &mut self.state, self.dt, steps, &mut rows);
            if let Some(last) = recorded {
                run.steps = rows.len() as u64;
                self.steps += run.steps;
                run.beat_started = last.beat_started;
                let beat = self.analyzer.record_rows(&self.network, &rows, last);
                self.rows = rows;
                if let Some(beat) = beat {
                    run.beat_ended = self.close_beat(beat).is_some();
                }
                return run;
            }
            self.rows = rows;
        }
        // Models with a reflex or a posture change (their laws move every
        // step), RK4 and models the batch kernel does not take.
        while run.steps < steps {
            let report = self.step_unobserved();
            run.steps += 1;
            if report.beat_started {
                run.beat_started = true;
                run.beat_ended = self.after_step(report).is_some();
                break;
            }
            self.after_step(report);
        }
        run
    }

    /// Checks the state; if it is not finite or physical, restores the last
    /// good state and parameters and returns why.
    pub fn check_health(&mut self) -> Result<(), SimError> {
        let Some(bad) = unhealthy_value(&self.network, &self.state) else { return Ok(()) };
        let reason = if bad.is_finite() {
            format!("a value reached {bad:.3e}")
        } else {
            "a value became NaN or infinite".into()
        };
        Err(self.roll_back(reason))
    }

    /// Restores the last good state, its parameters and its beat's read-outs
    /// (none before the first good beat), so nothing of the failed beat is shown.
    fn roll_back(&mut self, reason: String) -> SimError {
        let time = self.state.time;
        if let Some((network, state)) = self.good.clone() {
            self.network = network;
            self.integrator.invalidate();
            self.state = state;
            self.analyzer = BeatAnalyzer::new(&self.network, &self.state);
        }
        self.last_beat = self.good_beat.clone();
        SimError::Unstable { time, reason }
    }

    /// Runs whole beats (the first beat counted from now). Stops early on instability.
    pub fn run_beats(&mut self, beats: u64) -> Result<(), SimError> {
        let target = self.state.clock.beats + beats;
        // No beat is longer than the slowest heart allows: a beat that does
        // not end (a heart period gone non-finite) is an error, not a hang.
        let max_steps_in_beat = (MAX_BEAT_S / self.dt).ceil() as u64;
        let mut steps_in_beat = 0u64;
        while self.state.clock.beats < target {
            let beat = self.state.clock.beats;
            self.step();
            if let Some(e) = self.instability.take() {
                return Err(e);
            }
            steps_in_beat = if self.state.clock.beats == beat { steps_in_beat + 1 } else { 0 };
            if steps_in_beat > max_steps_in_beat {
                self.check_health()?;
                return Err(self.roll_back(format!(
                    "a beat ran over {MAX_BEAT_S:.0} s without ending (heart period {:.3} s)",
                    self.state.clock.beat_period
                )));
            }
        }
        Ok(())
    }

    /// [`Self::run_beats`] with the same state, steps and [`Self::last_beat`],
    /// bit for bit, but only the last beat analysed: the beats before run in
    /// the batch kernel ([`Self::run_steps_unobserved`]) with the health check
    /// at every beat end. (The RK4 scheme, which steps onto beat ends, and a
    /// single beat take [`Self::run_beats`].)
    pub fn run_beats_analysing_last(&mut self, beats: u64) -> Result<(), SimError> {
        // A reflex moves the heart period within the run (so no fixed beat
        // length to batch to) and its read-outs compare consecutive beats.
        if beats < 2 || self.integrator.scheme == Scheme::Rk4 || self.network.has_controllers() {
            return self.run_beats(beats);
        }
        let hr = self.network.heart_rate_bpm();
        let target = self.state.clock.beats + beats;
        let index = self.analyzer.index();
        let first = self.state.clock.beats;
        // Bare beats up to the one whose end starts the last beat, then bare
        // steps up to (not including) that end: the analysis resumes there,
        // before the step that closes the beat, as it would have been.
        while self.state.clock.beats + 1 < target {
            let Some(n) = self.state.clock.steps_to_next_beat(self.dt, hr, u64::MAX) else { break };
            let last_chunk = self.state.clock.beats + 2 == target;
            self.run_steps_unobserved(if last_chunk { n - 1 } else { n });
            self.check_health()?;
            if last_chunk {
                break;
            }
            self.good = Some((self.network.clone(), self.state.clone()));
        }
        self.analyzer = BeatAnalyzer::resume(&self.network, &self.state, index + (self.state.clock.beats - first));
        self.run_beats(target - self.state.clock.beats)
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
        self.run_to_steady_state_after(max_beats, tolerance, f64::NEG_INFINITY)
    }

    /// [`Self::run_to_steady_state`], steadiness counting only from the
    /// simulated time `not_before` on.
    fn run_to_steady_state_after(&mut self, max_beats: u64, tolerance: f64, not_before: f64) -> Result<bool, SimError> {
        for _ in 0..max_beats {
            self.run_beats(1)?;
            if self.state.time >= not_before && self.is_steady(tolerance) {
                return Ok(true);
            }
        }
        Ok(self.state.time >= not_before && self.is_steady(tolerance))
    }

    /// Simulated time a reflex settle runs at least \[s\] ([`SAMPLED_REFLEX_MIN_S`] or 0).
    fn reflex_min_time(&self) -> f64 {
        if self.network.has_sampled_reflex() { SAMPLED_REFLEX_MIN_S } else { 0.0 }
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
    /// stable state instead — or, if that state is older than the last
    /// parameter change (and so has the old parameters), from where the
    /// settle began; an instability of the fine run is returned.
    pub fn settle_reflex(&mut self) -> Result<bool, SimError> {
        if self.already_steady() {
            return Ok(true);
        }
        let dt = self.dt;
        let explicit = matches!(self.scheme(), Scheme::GaussSeidel | Scheme::Jacobi);
        let (coarse_tolerance, fine_tolerance) = self.reflex_tolerances();
        let not_before = self.state.time + self.reflex_min_time();
        if self.network.has_controllers() && explicit && dt < REFLEX_SETTLE_DT {
            let start = (self.network.clone(), self.state.clone());
            self.dt = REFLEX_SETTLE_DT;
            let mut outcome = self.run_to_steady_state_after(MAX_REFLEX_SETTLE_BEATS, coarse_tolerance, not_before);
            if outcome.is_ok()
                && let Some((middle_dt, middle_tolerance)) = self.reflex_middle_phase(dt)
            {
                self.dt = middle_dt;
                outcome = self.run_to_steady_state_after(MAX_REFLEX_SETTLE_BEATS, middle_tolerance, not_before);
            }
            self.dt = dt;
            match outcome {
                Ok(_) => {}
                Err(SimError::Unstable { .. }) => self.resume_after_coarse_instability(start),
                Err(e) => return Err(e),
            }
        }
        self.run_to_steady_state_after(MAX_REFLEX_SETTLE_BEATS, fine_tolerance, not_before)
    }

    /// After the coarse phase proved unstable, the roll-back has restored the
    /// last good state. If that state is older than the last parameter
    /// change it carries the old parameters, and settling it would report
    /// the old model's steady state as the new one's: then the fine run
    /// starts again from `start` (the model and state the settle began
    /// with), and an instability of its own is the settle's error.
    fn resume_after_coarse_instability(&mut self, start: (Network, State)) {
        if self.last_beat.as_ref().is_some_and(|b| b.start_time >= self.changed_at) {
            return;
        }
        let (network, state) = start;
        self.network = network;
        self.integrator.invalidate();
        self.state = state;
        self.analyzer = BeatAnalyzer::new(&self.network, &self.state);
        self.last_beat = None;
    }

    /// A carotid-baroreflex model whose last beat already met the fine
    /// tolerance (the Steady-state command on the steady state the app
    /// opened on): a reflex settle has nothing to do, and its coarse phase
    /// would only lead it away and back (a full settle's time). Not under a
    /// sampled reflex, whose loose tolerance a slow drift can meet: its
    /// settle always runs its minimum time.
    fn already_steady(&self) -> bool {
        self.network.has_controllers()
            && !self.network.has_sampled_reflex()
            && self.last_beat.as_ref().is_some_and(|b| b.start_time >= self.changed_at)
            && self.is_steady(self.reflex_tolerances().1)
    }

    /// The middle phase of a reflex settle at the model's step `dt`: its
    /// step and tolerance, or `None` where it would not pay (a step already
    /// near the coarse one; a sampled reflex, whose tolerance is loose
    /// throughout).
    fn reflex_middle_phase(&self, dt: f64) -> Option<(f64, f64)> {
        let middle_dt = dt * REFLEX_MIDDLE_DT_FACTOR;
        (middle_dt < REFLEX_SETTLE_DT && !self.network.has_sampled_reflex())
            .then_some((middle_dt, REFLEX_MIDDLE_TOLERANCE))
    }

    /// How a reflex settle works, for its report.
    fn reflex_note(&self) -> &'static str {
        if self.network.has_sampled_reflex() {
            "a reflex keeps delay lines the beat map cannot see: coarse step for the slow effectors, then the model's step; beat-to-beat tolerance 1e-3 (the reflex's 16 Hz samples fall differently in each beat)"
        } else {
            "a reflex keeps delay lines the beat map cannot see: coarse step for the slow effectors, then a middle step (three times the model's), then the model's step"
        }
    }

    /// The coarse and fine beat-to-beat tolerances of a reflex settle:
    /// [`REFLEX_COARSE_TOLERANCE`] then the default, or
    /// [`SAMPLED_REFLEX_TOLERANCE`] for both under a sampled reflex.
    fn reflex_tolerances(&self) -> (f64, f64) {
        if self.network.has_sampled_reflex() {
            (SAMPLED_REFLEX_TOLERANCE, SAMPLED_REFLEX_TOLERANCE)
        } else {
            (REFLEX_COARSE_TOLERANCE, STEADY_STATE_TOLERANCE)
        }
    }

    /// [`Self::run_to_steady_state`] with the default tolerance; on a model
    /// with a reflex, [`Self::settle_reflex`] (its own beat limit per phase).
    pub fn settle(&mut self, max_beats: u64) -> Result<bool, SimError> {
        if self.network.has_controllers() {
            return self.settle_reflex();
        }
        self.run_to_steady_state(max_beats, STEADY_STATE_TOLERANCE)
    }

    /// Jumps to the periodic steady state and ends after one analysed beat
    /// of it ([`Self::last_beat`] holds its read-outs), integrating at most
    /// `max_beats` beats. [`SettleMethod::Shooting`] finds the orbit by
    /// shooting ([`super::shooting`]), then checks the analysed beat against
    /// `tolerance` (relative beat-to-beat volume change) and goes on beat by
    /// beat if it is not met (a heart rate whose period is not a whole number
    /// of steps, or no orbit found). [`SettleMethod::Beats`], and every model
    /// that is not [`Network::is_shootable`], runs [`Self::run_to_steady_state`].
    pub fn reach_steady_state(
        &mut self,
        method: SettleMethod,
        max_beats: u64,
        tolerance: f64,
    ) -> Result<SettleReport, SimError> {
        let (steps, beats) = (self.steps, self.state.clock.beats);
        if self.network.has_controllers() {
            let converged = self.settle_reflex()?;
            return Ok(SettleReport {
                method: SettleMethod::Reflex,
                converged,
                residual: self.last_beat.as_ref().map_or(f64::NAN, |b| b.periodicity_error),
                steps: self.steps - steps,
                beats: self.state.clock.beats - beats,
                note: Some(self.reflex_note().into()),
                ..SettleReport::default()
            });
        }
        let shootable = self.network.is_shootable();
        let mut report = if method == SettleMethod::Shooting && shootable {
            self.shoot(max_beats.saturating_sub(1))?
        } else {
            let note = (!shootable).then(|| "the model has state the beat map cannot see: settled beat by beat".into());
            SettleReport { method: SettleMethod::Beats, note, ..SettleReport::default() }
        };
        let analysed = report.method == SettleMethod::Shooting;
        if analysed {
            self.run_beats(1)?;
        }
        if !(analysed && self.is_steady(tolerance)) {
            let left = max_beats.saturating_sub(self.state.clock.beats - beats);
            let converged = self.run_to_steady_state(left, tolerance)?;
            if analysed {
                report.note.get_or_insert_with(|| "the shot orbit repeats only approximately (a beat that is not a whole number of steps): finished beat by beat".into());
            }
            report.method = SettleMethod::Beats;
            report.converged = converged;
            report.residual = self.last_beat.as_ref().map_or(f64::NAN, |b| b.periodicity_error);
        }
        report.steps = self.steps - steps;
        report.beats = self.state.clock.beats - beats;
        Ok(report)
    }

    /// Replaces the state by Φ(x*) of a shooting run (a beat start).
    fn shoot(&mut self, max_beats: u64) -> Result<SettleReport, SimError> {
        let mut job = self.shooting_job(max_beats);
        while !job.is_done() {
            if let Some(result) = job.advance(u64::MAX) {
                return self.take_shot(&job, result);
            }
        }
        Err(self.roll_back("the shooting run ended without a result".into()))
    }

    /// A shooting run from the current state ([`ShootingJob`]), integrating
    /// at most `max_beats` beats; nothing runs yet.
    fn shooting_job(&self, max_beats: u64) -> ShootingJob {
        let options = ShootingOptions { max_beats, ..ShootingOptions::default() };
        ShootingJob::new(&self.network, self.integrator.scheme, self.dt, &self.state, options)
    }

    /// Takes the result of a shooting run: the state becomes Φ(x*).
    fn take_shot(&mut self, job: &ShootingJob, result: Result<Shot, String>) -> Result<SettleReport, SimError> {
        // The run's warm start, as if it had been integrated on this network.
        self.network.copy_warm_start_from(job.network());
        let shot = match result {
            Ok(shot) => shot,
            Err(reason) => return Err(self.roll_back(reason)),
        };
        self.steps += shot.report.steps;
        self.state = shot.state;
        self.analyzer = BeatAnalyzer::new(&self.network, &self.state);
        self.last_beat = None;
        self.good = Some((self.network.clone(), self.state.clone()));
        Ok(shot.report)
    }
}

/// Where a [`SettleJob`] stands.
#[derive(Clone, Debug)]
enum SettlePhase {
    /// Nothing run yet.
    Start,
    /// The shooting run, advanced a step budget at a time.
    Shooting(Box<ShootingJob>),
    /// The reflex's phases before the model's step: the coarse one
    /// ([`REFLEX_SETTLE_DT`]), then (`middle`) the middle one
    /// ([`REFLEX_MIDDLE_DT_FACTOR`]); beats run so far, and the model and
    /// state the settle started from.
    ReflexStaged { middle: bool, beats: u64, start: Box<(Network, State)> },
    /// The reflex's run at the configured step: beats run so far.
    ReflexFine { beats: u64 },
    /// Beat by beat after (or instead of) shooting: beats run so far of `limit`.
    Beats { beats: u64, limit: u64, analysed: bool },
    /// Finished (the report was handed out).
    Done,
}

/// A resumable [`Simulation::reach_steady_state`]: made by
/// [`Simulation::start_settle`], advanced by [`Simulation::continue_settle`]
/// a bounded number of steps at a time, so a caller with a frame budget
/// can settle without blocking. It ends on the same state, bit for bit, as
/// the blocking call: it runs the same beats in the same order and only
/// pauses between beats (the shooting run's too: [`ShootingJob`]).
///
/// The simulation's parameters must not change while it runs (the app
/// cancels it on a parameter change).
#[derive(Clone, Debug)]
pub struct SettleJob {
    method: SettleMethod,
    max_beats: u64,
    tolerance: f64,
    phase: SettlePhase,
    start_steps: u64,
    start_beats: u64,
    /// Simulated time at the start \[s\].
    start_time: f64,
    report: SettleReport,
}

impl SettleJob {
    /// Whether the job has handed out its report.
    pub fn is_done(&self) -> bool {
        matches!(self.phase, SettlePhase::Done)
    }

    /// Beats integrated so far (a shooting run's difference beats included).
    pub fn beats_run(&self, sim: &Simulation) -> u64 {
        sim.state.clock.beats.saturating_sub(self.start_beats) + self.shooting().map_or(0, ShootingJob::beats)
    }

    /// Steps integrated so far (a shooting run's included).
    pub fn steps_run(&self, sim: &Simulation) -> u64 {
        sim.steps.saturating_sub(self.start_steps) + self.shooting().map_or(0, ShootingJob::steps_taken)
    }

    /// Simulated time at the job's start \[s\].
    pub fn start_time(&self) -> f64 {
        self.start_time
    }

    /// The shooting run in progress, if the job is in it.
    pub fn shooting(&self) -> Option<&ShootingJob> {
        match &self.phase {
            SettlePhase::Shooting(job) => Some(job),
            _ => None,
        }
    }
}

impl Simulation {
    /// Starts a resumable [`Self::reach_steady_state`] (nothing runs yet).
    pub fn start_settle(&self, method: SettleMethod, max_beats: u64, tolerance: f64) -> SettleJob {
        SettleJob {
            method,
            max_beats,
            tolerance,
            phase: SettlePhase::Start,
            start_steps: self.steps,
            start_beats: self.state.clock.beats,
            start_time: self.state.time,
            report: SettleReport::default(),
        }
    }

    /// Advances `job` by whole beats until about `max_steps` steps have run
    /// (at least one beat; the shooting run pauses between its beats too, and
    /// the call that ends it also runs the analysed beat of the orbit).
    /// Returns the report of [`Self::reach_steady_state`] when the job ends,
    /// `None` while it goes on. After an error or the report the job is done
    /// (a further call returns `Ok(None)`).
    pub fn continue_settle(&mut self, job: &mut SettleJob, max_steps: u64) -> Result<Option<SettleReport>, SimError> {
        let result = self.advance_settle(job, max_steps);
        if !matches!(result, Ok(None)) {
            job.phase = SettlePhase::Done;
        }
        result
    }

    fn advance_settle(&mut self, job: &mut SettleJob, max_steps: u64) -> Result<Option<SettleReport>, SimError> {
        let chunk_start = self.steps;
        let spent = |sim: &Simulation| sim.steps - chunk_start >= max_steps;
        loop {
            match std::mem::replace(&mut job.phase, SettlePhase::Done) {
                SettlePhase::Done => return Ok(None),
                SettlePhase::Start => {
                    if self.already_steady() {
                        job.report = SettleReport {
                            method: SettleMethod::Reflex,
                            converged: true,
                            residual: self.last_beat.as_ref().map_or(f64::NAN, |b| b.periodicity_error),
                            note: Some(self.reflex_note().into()),
                            ..SettleReport::default()
                        };
                        return Ok(Some(self.finish_settle(job)));
                    }
                    if self.network.has_controllers() {
                        let explicit = matches!(self.scheme(), Scheme::GaussSeidel | Scheme::Jacobi);
                        job.report = SettleReport {
                            method: SettleMethod::Reflex,
                            note: Some(self.reflex_note().into()),
                            ..SettleReport::default()
                        };
                        job.phase = if explicit && self.dt < REFLEX_SETTLE_DT {
                            SettlePhase::ReflexStaged {
                                middle: false,
                                beats: 0,
                                start: Box::new((self.network.clone(), self.state.clone())),
                            }
                        } else {
                            SettlePhase::ReflexFine { beats: 0 }
                        };
                        continue;
                    }
                    let shootable = self.network.is_shootable();
                    if job.method == SettleMethod::Shooting && shootable {
                        job.phase = SettlePhase::Shooting(Box::new(self.shooting_job(job.max_beats.saturating_sub(1))));
                        continue;
                    }
                    let note = (!shootable)
                        .then(|| "the model has state the beat map cannot see: settled beat by beat".into());
                    job.report = SettleReport { method: SettleMethod::Beats, note, ..SettleReport::default() };
                    let limit = job.max_beats.saturating_sub(self.state.clock.beats - job.start_beats);
                    job.phase = SettlePhase::Beats { beats: 0, limit, analysed: false };
                }
                SettlePhase::Shooting(mut shooting) => {
                    let left = max_steps.saturating_sub(self.steps - chunk_start).max(1);
                    let Some(result) = shooting.advance(left) else {
                        if shooting.is_done() {
                            return Err(self.roll_back("the shooting run ended without a result".into()));
                        }
                        job.phase = SettlePhase::Shooting(shooting);
                        return Ok(None);
                    };
                    job.report = self.take_shot(&shooting, result)?;
                    let analysed = job.report.method == SettleMethod::Shooting;
                    if analysed {
                        self.run_beats(1)?;
                    }
                    if analysed && self.is_steady(job.tolerance) {
                        return Ok(Some(self.finish_settle(job)));
                    }
                    let limit = job.max_beats.saturating_sub(self.state.clock.beats - job.start_beats);
                    job.phase = SettlePhase::Beats { beats: 0, limit, analysed };
                }
                SettlePhase::ReflexStaged { middle, beats, start } => {
                    // As settle_reflex: the stage's step only while running.
                    let dt = self.dt;
                    let stage = if middle {
                        self.reflex_middle_phase(dt)
                    } else {
                        Some((REFLEX_SETTLE_DT, self.reflex_tolerances().0))
                    };
                    let Some((step, tolerance)) = stage else {
                        job.phase = SettlePhase::ReflexFine { beats: 0 };
                        continue;
                    };
                    self.dt = step;
                    let outcome = self.settle_beats(
                        beats,
                        MAX_REFLEX_SETTLE_BEATS,
                        tolerance,
                        job.start_time + self.reflex_min_time(),
                        &spent,
                    );
                    self.dt = dt;
                    match outcome {
                        Ok((_, None)) if !middle && self.reflex_middle_phase(dt).is_some() => {
                            job.phase = SettlePhase::ReflexStaged { middle: true, beats: 0, start };
                        }
                        Ok((_, None)) => job.phase = SettlePhase::ReflexFine { beats: 0 },
                        Err(SimError::Unstable { .. }) => {
                            self.resume_after_coarse_instability(*start);
                            job.phase = SettlePhase::ReflexFine { beats: 0 }
                        }
                        Ok((run, Some(_))) => {
                            job.phase = SettlePhase::ReflexStaged { middle, beats: run, start };
                            return Ok(None);
                        }
                        Err(e) => return Err(e),
                    }
                }
                SettlePhase::ReflexFine { beats } => {
                    let tolerance = self.reflex_tolerances().1;
                    match self.settle_beats(
                        beats,
                        MAX_REFLEX_SETTLE_BEATS,
                        tolerance,
                        job.start_time + self.reflex_min_time(),
                        &spent,
                    )? {
                        (run, Some(_)) => {
                            job.phase = SettlePhase::ReflexFine { beats: run };
                            return Ok(None);
                        }
                        (_, None) => {
                            job.report.converged = self.is_steady(tolerance);
                            job.report.residual = self.last_beat.as_ref().map_or(f64::NAN, |b| b.periodicity_error);
                            return Ok(Some(self.finish_settle(job)));
                        }
                    }
                }
                SettlePhase::Beats { beats, limit, analysed } => {
                    match self.settle_beats(beats, limit, job.tolerance, f64::NEG_INFINITY, &spent)? {
                        (run, Some(_)) => {
                            job.phase = SettlePhase::Beats { beats: run, limit, analysed };
                            return Ok(None);
                        }
                        (_, None) => {
                            if analysed {
                                job.report.note.get_or_insert_with(|| "the shot orbit repeats only approximately (a beat that is not a whole number of steps): finished beat by beat".into());
                            }
                            job.report.method = SettleMethod::Beats;
                            job.report.converged = self.is_steady(job.tolerance);
                            job.report.residual = self.last_beat.as_ref().map_or(f64::NAN, |b| b.periodicity_error);
                            return Ok(Some(self.finish_settle(job)));
                        }
                    }
                }
            }
        }
    }

    /// [`Self::run_to_steady_state`]'s loop from beat `beats` of `max_beats`,
    /// paused when `spent`: returns the beats run and `Some(())` if paused,
    /// `None` if the loop ended (converged or out of beats).
    fn settle_beats(
        &mut self,
        mut beats: u64,
        max_beats: u64,
        tolerance: f64,
        not_before: f64,
        spent: &dyn Fn(&Simulation) -> bool,
    ) -> Result<(u64, Option<()>), SimError> {
        while beats < max_beats {
            self.run_beats(1)?;
            beats += 1;
            if self.state.time >= not_before && self.is_steady(tolerance) {
                return Ok((beats, None));
            }
            if spent(self) && beats < max_beats {
                return Ok((beats, Some(())));
            }
        }
        Ok((beats, None))
    }

    fn finish_settle(&self, job: &SettleJob) -> SettleReport {
        let mut report = job.report.clone();
        report.steps = self.steps - job.start_steps;
        report.beats = self.state.clock.beats - job.start_beats;
        report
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
