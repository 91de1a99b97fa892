//! The running simulation and everything recorded from it: one handle shared
//! by the app and (on the web) the `window.haemolab` scripting hook, so a
//! script acts on exactly what is on screen.

use std::cell::RefCell;
use std::collections::{BTreeMap, VecDeque};
use std::rc::Rc;

use crate::sim::beat::{STEADY_STATE_TOLERANCE, ValveTimes};
use crate::sim::manoeuvre::{Occlusion, ParamStep};
use crate::sim::network::ParamDesc;
use crate::sim::presets;
use crate::sim::steady_states;
use crate::sim::{Netlist, Scheme, SettleJob, SettleMethod, SettleReport, SimError, Simulation};

use super::clock::now_ms;
use super::settings::ParamOverride;
use super::traces::{SAMPLE_INTERVAL_S, Traces};
use super::trend::Trend;

/// The status line while a settle job runs.
pub const SETTLING_TEXT: &str = "settling…";

/// What the Steady-state command says when a settle ends.
pub fn settle_message(converged: bool) -> String {
    if converged {
        "steady state reached".into()
    } else {
        format!("not yet periodic after {SETTLE_MAX_BEATS} beats; showing the latest beat")
    }
}

/// A settle job in progress and what to restore after it.
#[derive(Debug)]
struct Settling {
    job: SettleJob,
    /// Simulated time when it started \[s\].
    start_time: f64,
    /// The status line before it.
    status: Option<Status>,
    /// Say how it ended (the Steady-state command).
    announce: bool,
}

/// Step size of the live simulation \[s\] (the shipped steady states' step).
pub const DT: f64 = steady_states::DT;
/// Scenario name of a netlist loaded from a file or link.
pub const CUSTOM: &str = "custom";
/// Beats run at most by "jump to steady state".
pub const SETTLE_MAX_BEATS: u64 = steady_states::MAX_BEATS;
/// Beats run at most by "step one beat" before giving up (a stopped heart never ends a beat).
const STEP_BEAT_MAX_S: f64 = 20.0;
/// Beat-to-beat change below which the read-outs show "steady".
pub const STEADY_DISPLAY_TOLERANCE: f64 = 1e-4;
/// Beats whose valve events are kept for shading.
const BEAT_HISTORY: usize = 8;

/// The shared handle.
pub type SharedCore = Rc<RefCell<Core>>;

/// Valve timing of one finished beat (left side), for the phase shading.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BeatMark {
    /// Simulated time at the beat's start \[s\].
    pub start: f64,
    /// Its duration \[s\].
    pub duration: f64,
    /// The left heart's valve events, seconds from the start.
    pub times: Option<ValveTimes>,
    /// The right heart's.
    pub right_times: Option<ValveTimes>,
}

/// A status-line message.
#[derive(Clone, Debug, PartialEq)]
pub struct Status {
    /// The text.
    pub text: String,
    /// An error (red) rather than information.
    pub error: bool,
}

/// Timing of the last frame, for the read-out and `frameStats()`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FrameStats {
    /// CPU time eframe reports for the previous frame \[ms\].
    pub frame_cpu_ms: f64,
    /// Time spent stepping the simulation in the last frame \[ms\].
    pub sim_ms: f64,
    /// Steps taken in the last frame.
    pub steps: u64,
    /// Frames run.
    pub frames: u64,
    /// Frames per second (smoothed).
    pub fps: f64,
    /// Wall time of the previous frame \[ms\].
    pub last_frame_at_ms: f64,
    /// Speed of the last frame (simulated seconds per wall second).
    pub speed: f32,
    /// Wall time the last open (model, scenario, link, reset) took to reach the steady state \[ms\].
    pub open_ms: f64,
    /// Clock time of the first frame \[ms\] (web: since the page's navigation started).
    pub first_frame_at_ms: f64,
    /// What the first frame drew: a whole beat of traces (the PV loop and
    /// the Wiggers diagram) ...
    pub first_frame_beat: bool,
    /// ... the trend's samples ...
    pub first_frame_trend: usize,
    /// ... and whether a settle job was still running.
    pub first_frame_settling: bool,
}

/// A fresh simulation of `netlist` (its initial state, the app's scheme and
/// [`DT`]) after `beats` beats run as the CLI runs them: the batch kernel,
/// only the last beat analysed ([`Simulation::run_beats_analysing_last`]:
/// the same state and last beat, bit for bit, as `beats` analysed beats).
/// Returns it and the wall time of the run \[ms\] (`window.haemolab.benchmark`).
pub fn benchmark_beats(netlist: Netlist, beats: u64) -> Result<(Simulation, f64), String> {
    let mut sim = Simulation::new(netlist, Scheme::GaussSeidel, DT).map_err(|e| e.to_string())?;
    let start = now_ms();
    sim.run_beats_analysing_last(beats).map_err(|e| e.to_string())?;
    Ok((sim, now_ms() - start))
}

/// A fresh simulation of `netlist` (its initial state, the app's scheme and
/// [`DT`]) settled by `method` as the app settles ([`SETTLE_MAX_BEATS`],
/// [`STEADY_STATE_TOLERANCE`]); returns it, the report and the wall time
/// \[ms\] (`window.haemolab.settleTime`: the tab's figure beside the CLI's).
pub fn timed_settle(netlist: Netlist, method: SettleMethod) -> Result<(Simulation, SettleReport, f64), String> {
    let mut sim = Simulation::new(netlist, Scheme::GaussSeidel, DT).map_err(|e| e.to_string())?;
    let start = now_ms();
    let report = sim.reach_steady_state(method, SETTLE_MAX_BEATS, STEADY_STATE_TOLERANCE).map_err(|e| e.to_string())?;
    Ok((sim, report, now_ms() - start))
}

/// The manoeuvre state of a running core (gone with the core on a model or scenario change).
#[derive(Clone, Debug, Default)]
pub struct ManoeuvreState {
    /// The vena cava occlusion in progress.
    pub occlusion: Option<Occlusion>,
    /// Afterload/inotrope steps, newest last; "back" undoes the newest.
    pub steps: Vec<Vec<ParamStep>>,
}

/// The simulation, its scenario defaults and its traces.
#[derive(Debug)]
pub struct Core {
    /// The simulation.
    pub sim: Simulation,
    /// Model name.
    pub model: String,
    /// Scenario name (`healthy`, a scenario name, or [`CUSTOM`]).
    pub scenario: String,
    /// The parameters as the scenario defines them (slider ranges, default marks, reset).
    pub defaults: Vec<ParamDesc>,
    /// Recorded traces.
    pub traces: Traces,
    /// One sample per beat of HR, MAP and the reflex effectors (the trend strip).
    pub trend: Trend,
    /// Recent beats (newest last).
    pub beats: VecDeque<BeatMark>,
    /// Status line.
    pub status: Option<Status>,
    /// Frame timing.
    pub frame: FrameStats,
    /// The vena cava occlusion in progress and the afterload/inotrope steps taken.
    pub manoeuvre: ManoeuvreState,
    /// How the last jump to the steady state went.
    pub last_settle: Option<SettleReport>,
    /// The settle in progress, advanced frame by frame ([`Self::advance_settling`]).
    settling: Option<Settling>,
    steps_per_sample: u64,
    sim_time_debt: f64,
}

/// A finished beat into the trend and the beat marks (the last [`BEAT_HISTORY`]).
fn push_beat(trend: &mut Trend, beats: &mut VecDeque<BeatMark>, b: &crate::sim::BeatSummary) {
    trend.push_beat(b);
    beats.push_back(BeatMark {
        start: b.start_time,
        duration: b.duration,
        times: b.left.as_ref().map(|s| s.times),
        right_times: b.right.as_ref().map(|s| s.times),
    });
    while beats.len() > BEAT_HISTORY {
        beats.pop_front();
    }
}

impl Core {
    /// A core running a model with a scenario (`healthy` for the plain model).
    pub fn new(model: &str, scenario: &str, kpa: bool) -> Result<Self, String> {
        let netlist = presets::model_with_scenario(model, Some(scenario)).map_err(|e| e.to_string())?;
        Self::from_netlist(netlist, model, scenario, kpa)
    }

    /// A core running any netlist.
    pub fn from_netlist(netlist: Netlist, model: &str, scenario: &str, kpa: bool) -> Result<Self, String> {
        let sim = Simulation::new(netlist, Scheme::GaussSeidel, DT).map_err(|e| e.to_string())?;
        let defaults = sim.network().params();
        let traces = Traces::for_network(sim.network(), kpa);
        let trend = Trend::for_network(sim.network(), kpa);
        let mut core = Self {
            sim,
            model: model.to_string(),
            scenario: scenario.to_string(),
            defaults,
            traces,
            trend,
            beats: VecDeque::new(),
            status: None,
            frame: FrameStats::default(),
            manoeuvre: ManoeuvreState::default(),
            last_settle: None,
            settling: None,
            steps_per_sample: ((SAMPLE_INTERVAL_S / DT).round() as u64).max(1),
            sim_time_debt: 0.0,
        };
        core.traces.record(core.sim.network(), core.sim.state());
        Ok(core)
    }

    /// A shared handle to a new core.
    pub fn shared(self) -> SharedCore {
        Rc::new(RefCell::new(self))
    }

    /// Replaces the running model and scenario; on error nothing changes.
    pub fn load(&mut self, model: &str, scenario: &str) -> Result<(), String> {
        let fresh = Self::new(model, scenario, self.traces.kpa)?;
        self.replace(fresh);
        Ok(())
    }

    /// Replaces the running model and scenario and sets parameters on it (a
    /// compact link); on error nothing changes and the message names the
    /// parameter in plain words.
    pub fn load_changed(&mut self, model: &str, scenario: &str, params: &[(String, f64)]) -> Result<(), String> {
        let mut fresh = Self::new(model, scenario, self.traces.kpa)?;
        for (path, value) in params {
            fresh.sim.set_param(path, *value).map_err(|e| {
                if fresh.param(path).is_none() {
                    format!("the link sets \"{path}\", which the model {model} does not have")
                } else {
                    format!("the link's value for {path} cannot be used: {e}")
                }
            })?;
        }
        self.replace(fresh);
        Ok(())
    }

    /// The parameters changed from the scenario's values, as (path, value).
    pub fn changed_params(&self) -> Vec<(String, f64)> {
        self.overrides().into_iter().map(|o| (o.path.clone(), o.number())).collect()
    }

    /// Replaces the running netlist (a file or link); on error nothing changes.
    pub fn load_netlist(&mut self, netlist: Netlist, model: &str, scenario: &str) -> Result<(), String> {
        let fresh = Self::from_netlist(netlist, model, scenario, self.traces.kpa)?;
        self.replace(fresh);
        Ok(())
    }

    fn replace(&mut self, fresh: Core) {
        let frame = self.frame;
        *self = fresh;
        self.frame = frame;
    }

    /// Back to the scenario's defaults (same model and scenario).
    pub fn reset(&mut self) -> Result<(), String> {
        if self.scenario == CUSTOM {
            let netlist = self.default_netlist()?;
            let (model, scenario) = (self.model.clone(), self.scenario.clone());
            return self.load_netlist(netlist, &model, &scenario);
        }
        let (model, scenario) = (self.model.clone(), self.scenario.clone());
        self.load(&model, &scenario)
    }

    /// The netlist with the defaults' values (a custom scenario's loaded values).
    fn default_netlist(&self) -> Result<Netlist, String> {
        let mut sim = self.sim.clone();
        for p in &self.defaults {
            sim.set_param(&p.path, p.value).map_err(|e| e.to_string())?;
        }
        Ok(sim.network().netlist().clone())
    }

    /// Sets a parameter on the running simulation (clinical units); on error nothing changes.
    pub fn set_param(&mut self, path: &str, value: f64) -> Result<(), String> {
        if value.is_nan() {
            return Err(format!("parameter \"{path}\": not a number"));
        }
        if path == "stressed_volume" && self.cancel_occlusion() {
            self.info("vena cava occlusion cancelled: the stressed volume was set by hand");
        }
        self.sim.set_param(path, value).map_err(|e| e.to_string())
    }

    /// The current value of a parameter.
    pub fn param(&self, path: &str) -> Option<f64> {
        self.sim.network().param(path).ok()
    }

    /// The scenario default of a parameter.
    pub fn default_of(&self, path: &str) -> Option<f64> {
        self.defaults.iter().find(|p| p.path == path).map(|p| p.value)
    }

    /// Parameters that differ from the scenario's defaults.
    pub fn overrides(&self) -> Vec<ParamOverride> {
        self.sim
            .network()
            .params()
            .into_iter()
            .filter(|p| self.default_of(&p.path).is_none_or(|d| d != p.value))
            .map(|p| ParamOverride { infinite: p.value.is_infinite(), value: p.value, path: p.path })
            .collect()
    }

    /// The last beat's metrics (the CLI's keys); empty before the first beat.
    pub fn metrics(&self) -> BTreeMap<String, Option<f64>> {
        self.sim.last_beat().map(|b| b.metrics(self.sim.network())).unwrap_or_default()
    }

    /// The metrics as a JSON object (missing values are `null`).
    pub fn metrics_json(&self) -> String {
        serde_json::to_string(&self.metrics()).unwrap_or_else(|_| "{}".into())
    }

    /// Whether the last beat met the display steady-state tolerance.
    pub fn is_steady(&self) -> bool {
        self.sim.is_steady(STEADY_DISPLAY_TOLERANCE)
    }

    /// One step of the simulation with recording and health checks.
    /// Returns false when the run stopped on an instability.
    fn step_once(&mut self) -> bool {
        // A running occlusion observes every step (and needs the finished beat's summary).
        let occluding = self.manoeuvre.occlusion.is_some();
        if occluding {
            self.occlusion_before_step();
        }
        let mut finished = None;
        if let Some(b) = self.sim.step() {
            push_beat(&mut self.trend, &mut self.beats, b);
            if occluding {
                finished = Some(b.clone());
            }
        }
        if self.took_instability() {
            return false;
        }
        if occluding {
            self.occlusion_after_step(finished.as_ref());
        }
        self.sample_step()
    }

    /// At a trace-sample step: a non-finite state is restored at once (not
    /// at the beat's end), else the traces record it. False on an instability.
    fn sample_step(&mut self) -> bool {
        if self.sim.steps().is_multiple_of(self.steps_per_sample) {
            let state = self.sim.state();
            let bad = state.pressures.iter().chain(&state.volumes).chain(&state.flows).any(|x| !x.is_finite());
            if bad && let Err(e) = self.sim.check_health() {
                self.on_unstable(&e);
                return false;
            }
            self.traces.record(self.sim.network(), self.sim.state());
        }
        true
    }

    /// Up to `max_steps` (≥ 1) steps with the same effect as as many
    /// [`Self::step_once`] calls, through the batch kernel
    /// ([`Simulation::run_steps_analysed`]: chunks end at every beat end and
    /// trace sample); a running occlusion, which observes every step, takes
    /// one step. Returns the steps taken, and false when the run stopped on
    /// an instability (its step not counted, as with `step_once`).
    fn step_chunk(&mut self, max_steps: u64) -> (u64, bool) {
        if self.manoeuvre.occlusion.is_some() {
            return (1, self.step_once());
        }
        let run = self.sim.run_steps_analysed(max_steps, self.steps_per_sample);
        if let Some(b) = self.sim.last_beat().filter(|_| run.beat_ended) {
            push_beat(&mut self.trend, &mut self.beats, b);
        }
        let taken = run.steps.saturating_sub(1);
        if self.took_instability() || !self.sample_step() {
            return (taken, false);
        }
        (run.steps, true)
    }

    /// If the last step ended on an instability: handles it (message, cleared
    /// buffers) and returns true.
    fn took_instability(&mut self) -> bool {
        let Some(e) = self.sim.instability().cloned() else { return false };
        self.sim.clear_instability();
        self.on_unstable(&e);
        true
    }

    fn on_unstable(&mut self, e: &SimError) {
        self.cancel_occlusion();
        self.status = Some(Status { text: e.to_string(), error: true });
        self.traces.clear();
        self.trend.clear();
        self.beats.clear();
        self.sim_time_debt = 0.0;
        self.traces.record(self.sim.network(), self.sim.state());
    }

    /// Advances by `sim_seconds` of simulated time, but stops after `budget_ms`
    /// of wall time so a slow frame never freezes the page (the rest is
    /// dropped, not caught up). Returns false if an instability stopped it.
    pub fn advance(&mut self, sim_seconds: f64, budget_ms: f64) -> bool {
        let start = now_ms();
        self.sim_time_debt += sim_seconds.max(0.0);
        let dt = self.sim.dt();
        let mut n = (self.sim_time_debt / dt).floor() as u64;
        self.sim_time_debt -= n as f64 * dt;
        let mut steps: u64 = 0;
        let mut ok = true;
        while n > 0 {
            // Chunks end at every 256th step, where the budget is checked.
            let (taken, stepped) = self.step_chunk(n.min(256 - steps % 256));
            if !stepped {
                steps += taken;
                ok = false;
                break;
            }
            n -= taken;
            steps += taken;
            if steps.is_multiple_of(256) && now_ms() - start > budget_ms {
                self.sim_time_debt = 0.0;
                break;
            }
        }
        self.frame.sim_ms = now_ms() - start;
        self.frame.steps = steps;
        ok
    }

    /// Runs until the current beat ends.
    pub fn step_beat(&mut self) -> Result<(), String> {
        let beats = self.sim.state().clock.beats;
        let end = self.sim.state().time + STEP_BEAT_MAX_S;
        while self.sim.state().clock.beats == beats && self.sim.state().time < end {
            if !self.step_once() {
                return Err(self.status_text());
            }
        }
        Ok(())
    }

    /// Jumps to the periodic steady state (shooting; beat by beat where that
    /// cannot finish it, at most [`SETTLE_MAX_BEATS`] beats), then runs
    /// recorded beats so the plots show it. Blocking: the frame-by-frame
    /// form is [`Self::start_settling`].
    pub fn settle(&mut self) -> Result<bool, String> {
        self.settling = None;
        // The steady state of the unoccluded circulation.
        self.cancel_occlusion();
        let settled = self.sim.reach_steady_state(SettleMethod::Shooting, SETTLE_MAX_BEATS, STEADY_STATE_TOLERANCE);
        self.settled(settled)
    }

    /// Opens on the shipped steady state of the running netlist if there is
    /// one ([`steady_states::find`]: an unchanged built-in model or
    /// scenario): restores it, shows two recorded beats of it and fills the
    /// trend strip with its values, at once. False (nothing changes) if none
    /// is stored or it cannot be restored; the caller then settles.
    pub fn open_stored(&mut self) -> bool {
        let Some(entry) = steady_states::find(self.sim.network().netlist()) else { return false };
        let start = now_ms();
        let mut sim = self.sim.clone();
        let Ok(restored) = steady_states::restore(&mut sim, entry) else { return false };
        self.settling = None;
        self.cancel_occlusion();
        self.sim = sim;
        self.last_settle = Some(SettleReport {
            method: if self.sim.network().has_controllers() { SettleMethod::Reflex } else { SettleMethod::Shooting },
            converged: restored.converged,
            beats: restored.finish_beats,
            note: Some("restored from the shipped steady state".into()),
            ..SettleReport::default()
        });
        self.restart_traces();
        if let Err(e) = self.step_beat().and_then(|()| self.step_beat()) {
            self.error(e);
            return true;
        }
        if restored.converged {
            self.fill_trend();
        }
        self.frame.open_ms = now_ms() - start;
        true
    }

    /// The trend strip over its whole window: the steady state's beat
    /// repeated back in time (a periodic orbit's past), before the beats run.
    fn fill_trend(&mut self) {
        if let Some(beat) = self.sim.last_beat().cloned() {
            self.trend.fill_before(&beat);
        }
    }

    /// Starts [`Self::settle`] as a job that [`Self::advance_settling`] runs a
    /// step budget at a time (the tab stays responsive). `announce`: on
    /// success say whether it converged (the Steady-state command); otherwise
    /// the status from before comes back.
    pub fn start_settling(&mut self, announce: bool) {
        self.cancel_occlusion();
        let job = self.sim.start_settle(SettleMethod::Shooting, SETTLE_MAX_BEATS, STEADY_STATE_TOLERANCE);
        let status = self.status.take();
        self.settling = Some(Settling { job, start_time: self.sim.state().time, status, announce });
        self.frame.open_ms = 0.0;
        self.info(SETTLING_TEXT);
    }

    /// Replaces the running simulation by `sim` (same model: a fit's point)
    /// and shows it from a fresh plot (two recorded beats).
    pub fn show_simulation(&mut self, sim: Simulation) {
        self.settling = None;
        self.cancel_occlusion();
        self.sim = sim;
        self.restart_traces();
        if let Err(e) = self.step_beat().and_then(|()| self.step_beat()) {
            self.error(e);
        }
    }

    /// Whether a settle job is running.
    pub fn is_settling(&self) -> bool {
        self.settling.is_some()
    }

    /// Stops the settle job where it is: the simulation goes on from there
    /// (the traces start afresh, the skipped time is not plotted).
    pub fn cancel_settling(&mut self) {
        if let Some(settling) = self.settling.take() {
            self.restore_status(settling.status);
            self.restart_traces();
        }
    }

    /// Puts back the status from before a settle job, unless something else
    /// said something meanwhile (an error, Compare's progress): only the
    /// "settling…" line is replaced.
    fn restore_status(&mut self, before: Option<Status>) {
        if self.is_settling_status() {
            self.status = before;
        }
    }

    fn is_settling_status(&self) -> bool {
        self.status.as_ref().is_some_and(|s| !s.error && s.text.starts_with(SETTLING_TEXT))
    }

    /// Advances the settle job by about `max_steps` steps (whole beats).
    /// `None` while it goes on (the status says how far); when it ends, what
    /// [`Self::settle`] returns, its messages set on the status line.
    pub fn advance_settling(&mut self, max_steps: u64) -> Option<Result<bool, String>> {
        let mut settling = self.settling.take()?;
        let start = now_ms();
        // Steps integrated, a shooting run's in progress (not yet in the simulation) included.
        let steps = settling.job.steps_run(&self.sim);
        let outcome = self.sim.continue_settle(&mut settling.job, max_steps);
        self.frame.sim_ms = now_ms() - start;
        self.frame.steps = settling.job.steps_run(&self.sim).saturating_sub(steps);
        self.frame.open_ms += self.frame.sim_ms;
        let done = match outcome {
            Ok(None) => {
                if self.is_settling_status() {
                    let text = match settling.job.shooting() {
                        Some(shot) => format!("{SETTLING_TEXT} (finding the orbit: {} beats)", shot.beats()),
                        None => {
                            let simulated = (self.sim.state().time - settling.start_time).max(0.0);
                            format!("{SETTLING_TEXT} ({simulated:.0} s simulated)")
                        }
                    };
                    self.info(text);
                }
                self.settling = Some(settling);
                return None;
            }
            Ok(Some(report)) => Ok(report),
            Err(e) => Err(e),
        };
        let announce = settling.announce && self.is_settling_status();
        self.restore_status(settling.status);
        let result = self.settled(done);
        // The frame's simulation time includes the recorded beats that show the steady state.
        let settled_ms = now_ms() - start - self.frame.sim_ms;
        self.frame.sim_ms += settled_ms;
        self.frame.open_ms += settled_ms;
        self.frame.steps = settling.job.steps_run(&self.sim).saturating_sub(steps);
        match &result {
            Ok(converged) if announce => {
                let text = settle_message(*converged);
                self.info(text);
            }
            Ok(_) => {}
            Err(e) => self.error(format!("could not reach a steady state: {e}")),
        }
        Some(result)
    }

    /// Runs a settle job to its end at once (the scripting hook sees a
    /// settled app); nothing if none runs.
    pub fn finish_settling(&mut self) {
        while self.is_settling() {
            self.advance_settling(u64::MAX);
        }
    }

    /// After a settle: keeps its report, shows the steady state from a fresh
    /// plot (two recorded beats).
    fn settled(&mut self, settled: Result<SettleReport, SimError>) -> Result<bool, String> {
        let converged = match settled {
            Ok(report) => {
                let converged = report.converged;
                self.last_settle = Some(report);
                converged
            }
            Err(e) => {
                self.sim.clear_instability();
                self.on_unstable(&e);
                return Err(e.to_string());
            }
        };
        self.restart_traces();
        self.step_beat()?;
        self.step_beat()?;
        if converged {
            self.fill_trend();
        }
        Ok(converged)
    }

    fn restart_traces(&mut self) {
        self.traces.clear();
        self.trend.clear();
        self.beats.clear();
        self.traces.record(self.sim.network(), self.sim.state());
    }

    /// Indices `[a, b)` into the time traces' [`super::traces::Ring::as_slice`]
    /// (and the PV rings', recorded in step) covering the last finished beat.
    pub fn last_beat_range(&self) -> Option<(usize, usize)> {
        let mark = self.beats.back()?;
        let samples = self.traces.channels.first()?.ring.as_slice();
        let a = samples.partition_point(|p| p.x < mark.start - 1e-9);
        let b = samples.partition_point(|p| p.x <= mark.start + mark.duration + 1e-9);
        let covered = samples.first().is_some_and(|p| p.x <= mark.start + SAMPLE_INTERVAL_S);
        (covered && b > a + 1).then_some((a, b))
    }

    fn status_text(&self) -> String {
        self.status.as_ref().map(|s| s.text.clone()).unwrap_or_default()
    }

    /// Sets an information message.
    pub fn info(&mut self, text: impl Into<String>) {
        self.status = Some(Status { text: text.into(), error: false });
    }

    /// Sets an error message.
    pub fn error(&mut self, text: impl Into<String>) {
        self.status = Some(Status { text: text.into(), error: true });
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

    use super::*;
    use crate::sim::limits;

    /// What the screen shows of a core, as text (`Debug`: shortest
    /// round-trip digits, so equal text is equal numbers).
    fn shown(core: &Core) -> String {
        format!(
            "{:?}\n{:?}\n{:?}\n{:?}\n{:?}\n{:?}\n{}",
            core.traces,
            core.trend,
            core.beats,
            core.status,
            core.sim.state(),
            core.sim.last_beat(),
            core.sim.steps()
        )
    }

    /// `Core::advance` (chunks through the batch kernel) and `step_once`
    /// one step at a time show the same traces, trend, beat marks, status
    /// and state, also across a parameter change and an instability.
    #[test]
    fn chunked_frames_show_what_single_steps_show() {
        let mut unstable = 0;
        for model in presets::model_names() {
            let mut chunked = Core::new(model, presets::HEALTHY, false).unwrap();
            let mut single = Core::new(model, presets::HEALTHY, false).unwrap();
            for frame in 0..12 {
                if frame == 5 {
                    for core in [&mut chunked, &mut single] {
                        core.set_param("heart_rate", 97.0).unwrap();
                    }
                }
                if frame == 8 {
                    assert!(chunked.beats.len() >= 3, "{model}: {} beats shown", chunked.beats.len());
                    let limit =
                        limits::stability_limit(chunked.sim.network(), chunked.sim.state(), Scheme::GaussSeidel);
                    let Some((limit, _)) = limit else { break };
                    let dt = (1.9 * limit).min(limits::DT_MAX_S);
                    for core in [&mut chunked, &mut single] {
                        core.sim.set_dt(dt).unwrap();
                    }
                }
                // Uneven frames, ×10 and more (several beats in some).
                let seconds = 0.2 + 0.37 * f64::from(frame % 4);
                let ok = chunked.advance(seconds, f64::INFINITY);
                let mut single_ok = true;
                for _ in 0..chunked.frame.steps + u64::from(!ok) {
                    if !single.step_once() {
                        single_ok = false;
                        break;
                    }
                }
                assert_eq!(ok, single_ok, "{model} frame {frame}");
                unstable += usize::from(!ok);
                assert_eq!(shown(&chunked), shown(&single), "{model} frame {frame}");
            }
        }
        assert!(unstable >= 2, "{unstable} models became unstable");
    }
}
