//! The periodic steady state of every built-in model × scenario, shipped as
//! data so the app opens on it at once: `assets/steady-states.json`, written
//! by `haemolab steady-states --write` and compiled in.
//!
//! A reflex model needs about two minutes of simulated time to settle
//! (hundreds of milliseconds of computing in a browser tab), and shooting a
//! model without one still takes tens of beats; restoring a stored state and
//! running the beats the plots show takes a few milliseconds.
//!
//! Each entry is the state the app's own settle reaches ([`compute`]: the
//! app's scheme and step, [`Simulation::reach_steady_state`]) at the start of
//! a beat, keyed by a fingerprint of the netlist it belongs to, so a changed
//! model or scenario never gets a stale state: it falls back to settling.
//! The test `tests/steady_states.rs` checks that every preset has its entry
//! and that each entry is a steady state of today's code to the settle
//! tolerance; when it fails it names the command that rewrites the file
//! ([`REGENERATE`]).
//!
//! What is stored: volumes, inertial and lagged flows, valve modes, the beat
//! clock and activation, and the reflexes' state. Two parts of a reflex's
//! memory are stored as their means, because storing them whole would make
//! the file some 30 times larger: a carotid baroreflex's delay line (5 s of
//! f_es and f_ev at 1 ms) and Heldt's 60-s error histories. [`restore`]
//! rebuilds the delay line from the orbit itself (`rebuild_histories`),
//! then runs beats at the model's step until the beat-to-beat change meets
//! the settle tolerance again (a few beats; at most [`MAX_FINISH_BEATS`],
//! which the test holds every entry to); Heldt's loose tolerance (1e-3)
//! allows the means.

use std::sync::OnceLock;

use serde::{Deserialize, Serialize};

use super::beat::STEADY_STATE_TOLERANCE;
use super::driver::BeatClock;
use super::elements::ControllerState;
use super::netlist::Netlist;
use super::network::{ReflexSnapshot, State};
use super::presets;
use super::schemes::Scheme;
use super::shooting::{SettleMethod, SettleReport};
use super::simulation::{SimError, Simulation};

/// The app's step \[s\]: the stored states are its orbits.
pub const DT: f64 = 1e-4;
/// The app's scheme.
pub const SCHEME: Scheme = Scheme::GaussSeidel;
/// Beats a settle integrates at most (the app's "jump to steady state").
pub const MAX_BEATS: u64 = 500;
/// Beats [`restore`] runs at most to finish a reflex model's state.
pub const MAX_FINISH_BEATS: u64 = 40;
/// Version of the file's layout.
pub const VERSION: u32 = 1;
/// Where the file lives in the repository.
pub const PATH: &str = "assets/steady-states.json";
/// The command that rewrites the file (run it from the repository's root;
/// about 20 s in the debug build, which computes the same numbers as a
/// release build: no step reorders floating-point arithmetic).
pub const REGENERATE: &str = "cargo run --no-default-features -- steady-states --write";
/// Significant digits of the stored numbers: far below the settle tolerance
/// (1e-6), and half the size of full round-trip precision.
const DIGITS: usize = 13;

/// The shipped file, as compiled in.
pub const SHIPPED_JSON: &str = include_str!("../../assets/steady-states.json");

/// The file: every stored state.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SteadyStates {
    /// [`VERSION`] of the layout.
    pub version: u32,
    /// The step the states were computed at \[s\] ([`DT`]).
    pub dt: f64,
    /// One per model × scenario, in menu order.
    pub states: Vec<SteadyState>,
}

/// One model × scenario's periodic steady state, at the start of a beat.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SteadyState {
    /// Model name.
    pub model: String,
    /// Scenario name ([`presets::HEALTHY`] for the plain model).
    pub scenario: String,
    /// [`fingerprint`] of the netlist it is the steady state of.
    pub fingerprint: String,
    /// The settle met its tolerance (else: where it stopped, as the app shows it).
    pub converged: bool,
    /// Simulated time \[s\] and beats the settle ran.
    pub time: f64,
    /// (see `time`)
    pub beats: u64,
    /// The beat clock: phase, time in the beat \[s\], the beat's period \[s\].
    pub phase: f64,
    /// (see `phase`)
    pub time_in_beat: f64,
    /// (see `phase`)
    pub beat_period: f64,
    /// Activation e(t).
    pub activation: f64,
    /// The heart rate the model runs at \[bpm\] (a reflex sets it).
    pub heart_rate_bpm: f64,
    /// Compartment volumes \[ml\].
    pub volumes: Vec<f64>,
    /// Connection flows \[ml/s\] (the algebraic ones are recomputed on restore).
    pub flows: Vec<f64>,
    /// Valve modes, one character each: `1` open, `0` shut.
    pub open: String,
    /// Each carotid baroreflex's state.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub controllers: Vec<ControllerSnapshot>,
    /// Plasma sequestered \[ml\] (posture models).
    #[serde(default)]
    pub sequestered_ml: f64,
    /// Heldt's reflex memory.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reflex: Option<ReflexSnapshot>,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

/// A carotid baroreflex's state; its delay line as the mean drive it held.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ControllerSnapshot {
    /// The afferent filter's state \[mmHg\].
    pub filter: f64,
    /// The cardiopulmonary afferent's filter state \[mmHg\] (0 without one).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub cp_filter: f64,
    /// Δθ per effector.
    pub delta: Vec<f64>,
    /// Time since the controller's last update \[s\].
    pub since_update: f64,
    /// The mean (f_es, f_ev) of the delay line \[spikes/s\].
    pub drive: [f64; 2],
}

/// A netlist's fingerprint: FNV-1a (64 bits, hex) of its JSON. Any change
/// to the model or scenario (a parameter, an element) changes it. (Every
/// build reads the presets' decimals to the same bits: serde_json's
/// correctly rounded parser, `float_roundtrip`, is on in all of them.)
pub fn fingerprint(netlist: &Netlist) -> String {
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    for byte in netlist.to_json().bytes() {
        hash ^= u64::from(byte);
        hash = hash.wrapping_mul(0x0100_0000_01b3);
    }
    format!("{hash:016x}")
}

/// Every (model, scenario) the menus offer: each built-in model healthy and
/// with each of its scenarios, in menu order.
pub fn preset_pairs() -> Vec<(&'static str, String)> {
    let mut out = Vec::new();
    for model in presets::model_names() {
        out.push((model, presets::HEALTHY.to_string()));
        out.extend(presets::scenarios_for(model).into_iter().map(|s| (model, s.name)));
    }
    out
}

/// The shipped states, parsed once (empty if the file does not parse or was
/// written for another step: everything then settles as before).
pub fn shipped() -> &'static [SteadyState] {
    static SHIPPED: OnceLock<Vec<SteadyState>> = OnceLock::new();
    SHIPPED.get_or_init(|| parse(SHIPPED_JSON).map(|f| f.states).unwrap_or_default())
}

/// Parses a steady-states file; `Err` says why it cannot be used.
pub fn parse(text: &str) -> Result<SteadyStates, String> {
    let file: SteadyStates = serde_json::from_str(text).map_err(|e| format!("steady states: {e}"))?;
    if file.version != VERSION {
        return Err(format!("steady states: version {} (this build reads {VERSION})", file.version));
    }
    if file.dt != DT {
        return Err(format!("steady states: computed at dt = {} s (the app steps at {DT} s)", file.dt));
    }
    Ok(file)
}

/// The shipped steady state of `netlist` (a fresh simulation's
/// [`Simulation::network`]'s, nothing run yet), if one was stored for it.
pub fn find(netlist: &Netlist) -> Option<&'static SteadyState> {
    let key = fingerprint(netlist);
    shipped().iter().find(|s| s.fingerprint == key)
}

/// A number kept to [`DIGITS`] significant digits.
fn round(x: f64) -> f64 {
    if !x.is_finite() || x == 0.0 {
        return x;
    }
    format!("{x:.prec$e}", prec = DIGITS - 1).parse().unwrap_or(x)
}

fn rounded(v: &[f64]) -> Vec<f64> {
    v.iter().map(|&x| round(x)).collect()
}

/// The steady state of `model` with `scenario` as the app reaches it: a
/// fresh simulation at [`SCHEME`] and [`DT`], [`Simulation::reach_steady_state`]
/// by shooting with [`MAX_BEATS`] and [`STEADY_STATE_TOLERANCE`] (a reflex
/// model: its own settle). Returns the entry and the settle's report.
pub fn compute(model: &str, scenario: &str) -> Result<(SteadyState, SettleReport), String> {
    let netlist = presets::model_with_scenario(model, Some(scenario)).map_err(|e| e.to_string())?;
    let mut sim = Simulation::new(netlist, SCHEME, DT).map_err(|e| e.to_string())?;
    // The netlist as the app holds it (assembled), before anything runs.
    let key = fingerprint(sim.network().netlist());
    let report =
        sim.reach_steady_state(SettleMethod::Shooting, MAX_BEATS, STEADY_STATE_TOLERANCE).map_err(|e| e.to_string())?;
    Ok((capture(&sim, model, scenario, key, report.converged), report))
}

/// The entry for `sim`'s current state.
pub fn capture(sim: &Simulation, model: &str, scenario: &str, fingerprint: String, converged: bool) -> SteadyState {
    let s = sim.state();
    let network = sim.network();
    SteadyState {
        model: model.to_string(),
        scenario: scenario.to_string(),
        fingerprint,
        converged,
        time: round(s.time),
        beats: s.clock.beats,
        phase: round(s.clock.phase),
        time_in_beat: round(s.clock.time_in_beat),
        beat_period: round(s.clock.beat_period),
        activation: round(s.activation),
        heart_rate_bpm: round(network.heart_rate_bpm()),
        volumes: rounded(&s.volumes),
        flows: rounded(&s.flows),
        open: s.open.iter().map(|&o| if o { '1' } else { '0' }).collect(),
        controllers: s
            .controllers
            .iter()
            .map(|c| ControllerSnapshot {
                filter: round(c.filter),
                cp_filter: round(c.cp_filter),
                delta: rounded(&c.delta),
                since_update: round(c.since_update),
                drive: c.history.mean().map(round),
            })
            .collect(),
        sequestered_ml: round(s.sequestered_ml),
        reflex: network.reflex_snapshot().map(|mut r| {
            for v in [&mut r.offset_r, &mut r.offset_v0, &mut r.from_r, &mut r.from_v0, &mut r.to_r, &mut r.to_v0] {
                *v = rounded(v);
            }
            r.offset_ces = r.offset_ces.map(round);
            r.since_sample = r.since_sample.map(round);
            r.bin_time = round(r.bin_time);
            r.bin_sum = r.bin_sum.map(round);
            r.bins = r.bins.map(|b| b.map(round));
            r.error_means = r.error_means.map(round);
            r.x = r.x.map(round);
            r
        }),
    }
}

/// What [`restore`] did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Restored {
    /// Beats run to finish a reflex model's state (0 without a reflex).
    pub finish_beats: u64,
    /// Beats run to rebuild its delay lines from the orbit (0 without a carotid baroreflex).
    pub history_passes: u32,
    /// The entry's settle converged and (a reflex) the finishing beats met the tolerance.
    pub converged: bool,
}

/// Puts `entry` into `sim` (a fresh simulation of the entry's netlist at
/// [`DT`]) and, on a reflex model, runs beats until the beat-to-beat change
/// meets the settle tolerance ([`Simulation::settle_tolerance`]), at most
/// [`MAX_FINISH_BEATS`]. `Err` (the simulation then as it was, or at its
/// last good state) if the entry does not fit the model.
pub fn restore(sim: &mut Simulation, entry: &SteadyState) -> Result<Restored, String> {
    let network = sim.network();
    let misfit = |what: &str| Err(format!("the stored steady state does not fit the model ({what})"));
    if entry.volumes.len() != network.compartment_count()
        || entry.flows.len() != network.connection_count()
        || entry.open.chars().count() != network.connection_count()
    {
        return misfit("compartments or connections");
    }
    if entry.controllers.len() != network.controller_state_count()
        || entry.reflex.is_some() != network.has_sampled_reflex()
    {
        return misfit("reflexes");
    }
    let mut controllers = Vec::with_capacity(entry.controllers.len());
    for (k, c) in entry.controllers.iter().enumerate() {
        let Some(history) = network.controller_history(k, entry.time - c.since_update, c.drive, |_| c.drive) else {
            return misfit("reflexes");
        };
        controllers.push(ControllerState {
            filter: c.filter,
            cp_filter: c.cp_filter,
            delta: c.delta.clone(),
            history,
            since_update: c.since_update,
        });
    }
    let state = State {
        time: entry.time,
        clock: BeatClock {
            phase: entry.phase,
            time_in_beat: entry.time_in_beat,
            beat_period: entry.beat_period,
            beats: entry.beats,
        },
        activation: entry.activation,
        volumes: entry.volumes.clone(),
        pressures: vec![0.0; entry.volumes.len()],
        flows: entry.flows.clone(),
        open: entry.open.chars().map(|c| c == '1').collect(),
        controllers,
        sequestered_ml: entry.sequestered_ml,
    };
    sim.restore(state, entry.heart_rate_bpm, entry.reflex.as_ref()).map_err(|e| e.to_string())?;
    if !sim.network().has_controllers() {
        return Ok(Restored { finish_beats: 0, history_passes: 0, converged: entry.converged });
    }
    let history_passes = rebuild_histories(sim, entry).map_err(|e| e.to_string())?;
    let beats = sim.state().clock.beats;
    let tolerance = sim.settle_tolerance();
    // Two beats at least: the reflex's change is measured beat against beat.
    let finish = |sim: &mut Simulation| -> Result<bool, SimError> {
        sim.run_beats(1)?;
        sim.run_to_steady_state(MAX_FINISH_BEATS - 1, tolerance)
    };
    let steady = finish(sim).map_err(|e| e.to_string())?;
    Ok(Restored { finish_beats: sim.state().clock.beats - beats, history_passes, converged: entry.converged && steady })
}

/// Passes [`rebuild_histories`] makes at most.
const HISTORY_PASSES: u32 = 12;
/// Largest change of a history sample (relative to the largest sample) at
/// which [`rebuild_histories`] stops.
const HISTORY_TOLERANCE: f64 = 1e-7;

/// Rebuilds the carotid baroreflexes' delay lines of a restored state (at a
/// beat start t0, with constant histories) from its orbit: on a periodic
/// orbit of period T the drive at t ≤ t0 is the drive at t + mT in the
/// next beat (m the whole number that puts it there). So: run the next
/// beat from the restored state, take the history from it, start again
/// with that history, until it no longer changes. Each pass is one beat;
/// returns the passes made.
fn rebuild_histories(sim: &mut Simulation, entry: &SteadyState) -> Result<u32, SimError> {
    if sim.state().controllers.is_empty() {
        return Ok(0);
    }
    let t0 = sim.state().time;
    let mut passes = 0;
    while passes < HISTORY_PASSES {
        passes += 1;
        let mut trial = sim.clone();
        trial.run_beats(1)?;
        let period = trial.state().time - t0;
        if period.is_nan() || period <= 0.0 {
            break;
        }
        let mut state = sim.state().clone();
        let mut moved: f64 = 0.0;
        for (k, c) in state.controllers.iter_mut().enumerate() {
            let Some(orbit) = trial.state().controllers.get(k).map(|o| &o.history) else { continue };
            let shifted = |t: f64| orbit.at(t + (((t0 - t) / period).floor() + 1.0) * period);
            let (last, _) = c.history.last_push();
            let Some(line) = sim.network().controller_history(k, last, shifted(last), shifted) else { continue };
            let scale = line.mean().iter().fold(1e-12, |m: f64, v| m.max(v.abs()));
            let mut t = last;
            while t > last - line.span() {
                let (a, b) = (line.at(t), c.history.at(t));
                moved = moved.max((a[0] - b[0]).abs().max((a[1] - b[1]).abs()) / scale);
                t -= 1e-3;
            }
            c.history = line;
        }
        sim.restore(state, sim.network().heart_rate_bpm(), entry.reflex.as_ref())?;
        if moved <= HISTORY_TOLERANCE {
            break;
        }
    }
    Ok(passes)
}

/// Every built-in model × scenario computed afresh ([`compute`]), in menu
/// order, with the reports; `on_each` sees each as it is done (the CLI's
/// progress).
pub fn compute_all(mut on_each: impl FnMut(&SteadyState, &SettleReport)) -> Result<SteadyStates, String> {
    let mut states = Vec::new();
    for (model, scenario) in preset_pairs() {
        let (entry, report) = compute(model, &scenario).map_err(|e| format!("{model} / {scenario}: {e}"))?;
        on_each(&entry, &report);
        states.push(entry);
    }
    Ok(SteadyStates { version: VERSION, dt: DT, states })
}

/// The file's text: one entry per line, so a diff shows which states moved.
pub fn to_json(file: &SteadyStates) -> String {
    let mut out = format!("{{\"version\":{},\"dt\":{},\"states\":[\n", file.version, file.dt);
    for (k, s) in file.states.iter().enumerate() {
        out.push_str(&serde_json::to_string(s).unwrap_or_default());
        out.push_str(if k + 1 < file.states.len() { ",\n" } else { "\n" });
    }
    out.push_str("]}\n");
    out
}
