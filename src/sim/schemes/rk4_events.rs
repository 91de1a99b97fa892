//! Classical RK4 with valve switching located as events.
//!
//! Between events every valve keeps its mode (open/shut, forward/backflow),
//! so the right-hand side is smooth and RK4 keeps its fourth order:
//! ```text
//! dV_i/dt = Σ_in Q − Σ_out Q
//! Q_j     = law_j(ΔP_j; mode_j)                  (resistors, valves)
//! dQ_j/dt = (ΔP_j − R_j Q_j)/L_j  or 0 when shut   (inertial connections;
//!           a leaking inertial valve's backflow: (ΔP_j − k_j R_j Q_j)/L_j)
//! ```
//! After each trial step the valves' switching functions are checked
//! (ΔP for valves, Q for an open inertial valve and for a leaking one's
//! backflow). If one changed sign, the
//! crossing is found by the Illinois method on the step length — each trial
//! is a full RK4 step from the step's start, so the located time is accurate
//! to the scheme's order — the step is cut there, the mode flipped, and the
//! step ends there (so every valve event is a step end the beat analysis
//! sees, and its read-outs are exact). Steps also end exactly on beat
//! boundaries, where the activation restarts, and are no longer than
//! [`STIFF_STEP_FACTOR`] × the fastest inertial time constant L/R (a leaking
//! inertial valve's backflow relaxes in L/(k·R)). Every stage moves each flow out
//! of one compartment and into another, so volume is conserved to rounding.

use super::StepReport;
use crate::sim::elements::ConnectionLaw;
use crate::sim::network::{Network, State};

/// Longest step as a multiple of the fastest inertial time constant L/R_eff
/// (R_eff = k·R in a leaking valve's backflow): RK4 is stable for
/// h·R/L < 2.78 on the relaxation term, and a large backflow factor makes
/// L/(k·R) shorter than the default step. No preset's competent valves are
/// limited at the default step (their L/R ≥ 3.4 ms).
pub const STIFF_STEP_FACTOR: f64 = 2.0;

/// Most events handled inside one step before the rest is accepted as is.
const MAX_EVENTS_PER_STEP: usize = 16;
/// A switching function this close to zero counts as on the boundary.
const SWITCH_TOLERANCE: f64 = 1e-12;

/// Scratch memory for the RK4 scheme.
#[derive(Clone, Debug, Default)]
pub struct Rk4Workspace {
    v0: Vec<f64>,
    q0: Vec<f64>,
    v_trial: Vec<f64>,
    q_trial: Vec<f64>,
    v_stage: Vec<f64>,
    q_stage: Vec<f64>,
    dv: [Vec<f64>; 4],
    dq: [Vec<f64>; 4],
    pressures: Vec<f64>,
    switch0: Vec<f64>,
    switch1: Vec<f64>,
    /// Valve events located so far: (connection, simulated time).
    pub events: Vec<(usize, f64)>,
}

impl Rk4Workspace {
    fn resize(&mut self, n: usize, m: usize) {
        for (buf, len) in [
            (&mut self.v0, n),
            (&mut self.v_trial, n),
            (&mut self.v_stage, n),
            (&mut self.pressures, n),
            (&mut self.q0, m),
            (&mut self.q_trial, m),
            (&mut self.q_stage, m),
            (&mut self.switch0, m),
            (&mut self.switch1, m),
        ] {
            buf.resize(len, 0.0);
        }
        for k in 0..4 {
            self.dv[k].resize(n, 0.0);
            self.dq[k].resize(m, 0.0);
        }
    }

    /// Advances by `dt`, or less if a beat ends first.
    pub fn step(&mut self, network: &Network, state: &mut State, dt: f64) -> StepReport {
        let n = network.compartment_count();
        let m = network.connection_count();
        self.resize(n, m);
        self.events.clear();
        let hr = network.heart_rate_bpm();
        let to_beat_end = state.clock.time_to_next_beat(hr);
        let dt = dt.min(STIFF_STEP_FACTOR * fastest_inertial_time_constant(network));
        let ends_beat = to_beat_end <= dt * (1.0 + 1e-9);
        let step = if ends_beat { to_beat_end } else { dt };
        let period = state.clock.beat_period;
        let mut tb = state.clock.time_in_beat;
        let mut remaining = step;
        // How far this step gets: all of `step`, unless a valve event ends it.
        let mut taken = step;

        self.fix_inconsistent_modes(network, state, tb, period);
        let mut events = 0;
        while remaining > 0.0 {
            self.v0.copy_from_slice(&state.volumes);
            self.q0.copy_from_slice(&state.flows);
            self.switching(network, state, tb, period, true);
            self.trial(network, state, tb, period, remaining);
            self.switching(network, state, tb + remaining, period, false);
            let crossing = self.earliest_crossing(remaining);
            match crossing {
                Some(j) if events < MAX_EVENTS_PER_STEP => {
                    events += 1;
                    let s = self.locate(network, state, tb, period, remaining, j);
                    // The trial at `s` is in v_trial/q_trial: accept it.
                    state.volumes.copy_from_slice(&self.v_trial);
                    state.flows.copy_from_slice(&self.q_trial);
                    state.open[j] = !state.open[j];
                    // An inertial valve switches where its flow is zero (a
                    // competent one opening has zero flow already).
                    if network.connection_laws()[j].is_inertial() {
                        state.flows[j] = 0.0;
                    }
                    tb += s;
                    remaining -= s;
                    self.events.push((j, state.time + (step - remaining)));
                    if remaining <= step * 1e-14 {
                        remaining = 0.0;
                    } else if s > step * 1e-9 {
                        // End the step at the event, so the state there (EDV,
                        // EDP, end-systolic pressure, the valve's time) is a
                        // step end the beat analysis sees. Events at the very
                        // start of a step (a mode set right) go on in the same step.
                        taken = step - remaining;
                        remaining = 0.0;
                    }
                }
                _ => {
                    state.volumes.copy_from_slice(&self.v_trial);
                    state.flows.copy_from_slice(&self.q_trial);
                    remaining = 0.0;
                }
            }
        }

        let ends_beat = ends_beat && taken == step;
        state.time += taken;
        if ends_beat {
            state.clock.fire(hr);
        } else {
            state.clock.advance(taken, hr);
        }
        state.activation = network.activation(state.clock.time_in_beat, state.clock.beat_period);
        // Pressures jump at a beat start (the activation restarts): re-derive
        // modes there; elsewhere keep the located ones and refresh flows.
        if ends_beat {
            network.refresh_algebraic(state);
        } else {
            self.refresh_keeping_modes(network, state);
        }
        StepReport { dt: taken, beat_started: ends_beat, beat_fraction: 1.0 }
    }

    /// Flips modes that contradict the state at the start of a step.
    fn fix_inconsistent_modes(&mut self, network: &Network, state: &mut State, tb: f64, period: f64) {
        let e = network.activation(tb, period);
        network.compute_pressures(&state.volumes, e, &mut self.pressures);
        for (j, law) in network.connection_laws().iter().enumerate() {
            let dp = network.switching_drop(j, &state.volumes, e, &self.pressures);
            if law.switching_function(dp, state.flows[j], state.open[j]) < -SWITCH_TOLERANCE {
                state.open[j] = !state.open[j];
                if !state.open[j] && law.seals_when_shut() {
                    state.flows[j] = 0.0;
                }
            }
        }
    }

    fn refresh_keeping_modes(&mut self, network: &Network, state: &mut State) {
        network.compute_pressures(&state.volumes, state.activation, &mut state.pressures);
        for (j, law) in network.connection_laws().iter().enumerate() {
            if !law.is_inertial() {
                state.flows[j] =
                    network.algebraic_flow_at(j, &state.volumes, state.activation, &state.pressures, state.open[j]);
            }
        }
    }

    /// Switching functions at the trial's end (`at_start == false`) or the step start.
    fn switching(&mut self, network: &Network, state: &State, tb: f64, period: f64, at_start: bool) {
        let (v, q) = if at_start { (&self.v0, &self.q0) } else { (&self.v_trial, &self.q_trial) };
        let e = network.activation(tb, period);
        network.compute_pressures(v, e, &mut self.pressures);
        let out = if at_start { &mut self.switch0 } else { &mut self.switch1 };
        let laws = network.connection_laws();
        for j in 0..laws.len() {
            let dp = network.switching_drop(j, v, e, &self.pressures);
            out[j] = laws[j].switching_function(dp, q[j], state.open[j]);
        }
    }

    /// The connection whose switching function crossed zero first (by linear estimate).
    fn earliest_crossing(&self, h: f64) -> Option<usize> {
        let mut best: Option<(usize, f64)> = None;
        for j in 0..self.switch1.len() {
            let (g0, g1) = (self.switch0[j].max(0.0), self.switch1[j]);
            if g1 < -SWITCH_TOLERANCE {
                let s = h * g0 / (g0 - g1);
                if best.is_none_or(|(_, b)| s < b) {
                    best = Some((j, s));
                }
            }
        }
        best.map(|(j, _)| j)
    }

    /// Finds the step length at which connection `j`'s switching function
    /// reaches zero; leaves that trial in v_trial/q_trial. If another
    /// connection turns out to cross earlier, locates that one instead.
    fn locate(&mut self, network: &Network, state: &State, tb: f64, period: f64, h: f64, mut j: usize) -> f64 {
        let mut lo = 0.0;
        let mut g_lo = self.switch0[j].max(0.0);
        let mut hi = h;
        let mut g_hi = self.switch1[j];
        let mut side = 0i8;
        for _ in 0..60 {
            let mut s = if g_lo - g_hi > 0.0 { lo + (hi - lo) * g_lo / (g_lo - g_hi) } else { 0.5 * (lo + hi) };
            if !(s > lo && s < hi) {
                s = 0.5 * (lo + hi);
            }
            self.trial(network, state, tb, period, s);
            self.switching(network, state, tb + s, period, false);
            // Another valve crossing before `s` takes precedence.
            if let Some(k) = (0..self.switch1.len()).find(|&k| k != j && self.switch1[k] < -SWITCH_TOLERANCE) {
                j = k;
                hi = s;
                g_hi = self.switch1[k];
                lo = 0.0;
                g_lo = self.switch0[k].max(0.0);
                side = 0;
                continue;
            }
            let g = self.switch1[j];
            if g.abs() <= SWITCH_TOLERANCE || (hi - lo) <= 1e-13 * h.max(1e-3) {
                return s;
            }
            if g < 0.0 {
                hi = s;
                g_hi = g;
                if side == -1 {
                    g_lo *= 0.5; // Illinois: halve the stale end's weight.
                }
                side = -1;
            } else {
                lo = s;
                g_lo = g;
                if side == 1 {
                    g_hi *= 0.5;
                }
                side = 1;
            }
        }
        let s = hi;
        self.trial(network, state, tb, period, s);
        s
    }

    /// One RK4 step of length `h` from (v0, q0) at beat time `tb`, modes fixed;
    /// result in v_trial/q_trial (algebraic flows evaluated at the end).
    fn trial(&mut self, network: &Network, state: &State, tb: f64, period: f64, h: f64) {
        let open = &state.open;
        rhs(network, &self.v0, &self.q0, open, tb, period, &mut self.pressures, &mut self.dv[0], &mut self.dq[0]);
        for (k, (c_prev, c_t)) in [(0.5, 0.5), (0.5, 0.5), (1.0, 1.0)].into_iter().enumerate() {
            for i in 0..self.v0.len() {
                self.v_stage[i] = self.v0[i] + c_prev * h * self.dv[k][i];
            }
            for j in 0..self.q0.len() {
                self.q_stage[j] = self.q0[j] + c_prev * h * self.dq[k][j];
            }
            let (dv, dq) = (&mut self.dv[k + 1], &mut self.dq[k + 1]);
            rhs(network, &self.v_stage, &self.q_stage, open, tb + c_t * h, period, &mut self.pressures, dv, dq);
        }
        for i in 0..self.v0.len() {
            self.v_trial[i] =
                self.v0[i] + h / 6.0 * (self.dv[0][i] + 2.0 * self.dv[1][i] + 2.0 * self.dv[2][i] + self.dv[3][i]);
        }
        for j in 0..self.q0.len() {
            self.q_trial[j] =
                self.q0[j] + h / 6.0 * (self.dq[0][j] + 2.0 * self.dq[1][j] + 2.0 * self.dq[2][j] + self.dq[3][j]);
        }
        // Algebraic flows at the trial's end, for the switching functions and the state.
        let e = network.activation(tb + h, period);
        network.compute_pressures(&self.v_trial, e, &mut self.pressures);
        let laws = network.connection_laws();
        for j in 0..laws.len() {
            if !laws[j].is_inertial() {
                self.q_trial[j] = network.algebraic_flow_at(j, &self.v_trial, e, &self.pressures, open[j]);
            }
        }
    }
}

/// min L/R_eff \[s\] over the inertial connections (+∞ without any): R_eff
/// is R, or k·R for a leaking inertial valve with k > 1 (its backflow branch).
fn fastest_inertial_time_constant(network: &Network) -> f64 {
    network
        .connection_laws()
        .iter()
        .map(|law| match law {
            ConnectionLaw::InertialResistor(c) => c.inertance / c.resistance,
            ConnectionLaw::InertialValve(v) => {
                let k = if v.leaks() { v.backflow_factor_or_infinity().max(1.0) } else { 1.0 };
                v.inertance / (v.resistance * k)
            }
            _ => f64::INFINITY,
        })
        .fold(f64::INFINITY, f64::min)
}

/// The right-hand side with valve modes fixed: dV/dt and dQ/dt (inertial only).
#[allow(clippy::too_many_arguments)]
#[inline]
fn rhs(
    network: &Network,
    volumes: &[f64],
    flows: &[f64],
    open: &[bool],
    tb: f64,
    period: f64,
    pressures: &mut [f64],
    dv: &mut [f64],
    dq: &mut [f64],
) {
    let e = network.activation(tb, period);
    network.compute_pressures(volumes, e, pressures);
    dv.fill(0.0);
    let laws = network.connection_laws();
    let from = network.connection_from();
    let to = network.connection_to();
    for j in 0..laws.len() {
        let q = if laws[j].is_inertial() {
            let dp = pressures[from[j]] - pressures[to[j]];
            dq[j] = laws[j].flow_rate_of_change(dp, flows[j], open[j]);
            flows[j]
        } else {
            dq[j] = 0.0;
            network.algebraic_flow_at(j, volumes, e, pressures, open[j])
        };
        dv[from[j]] -= q;
        dv[to[j]] += q;
    }
}
