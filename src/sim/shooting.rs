//! The periodic steady state by shooting: find the beat-start state x* with
//! Φ(x*) = x*, where Φ integrates one beat with the model's own scheme and
//! step (so x* is the orbit the stepper then follows, not an approximation).
//!
//! ```text
//! unknowns  x = (V_i for every loop compartment but one, Q_j of every state flow)
//!           the left-out volume is V_total − Σ V_i (blood is conserved);
//!           state flows: inertial connections (Gauss–Seidel, RK4), every
//!           connection (Jacobi, whose flows lag the pressures by a step)
//! residual  F(x) = Φ(x) − x, each entry scaled: volumes by Σ|V|, flows by Σ|V|/T
//! Jacobian  J ≈ DΦ − I by forward differences along each unknown (n + 1
//!           beats), the first one (Gauss–Seidel) of the beat map at a step
//!           k·dt ≤ 1 ms (k | steps per beat: k times cheaper), then
//!           rank-one (Broyden) updates after every accepted step, whose
//!           fine beats correct it; a recomputed one is at dt
//! step      solve J s = −F; accept x + s if it reduces |F|∞, else halve it
//!           (twice), else recompute J there, else take the plain beat x ← Φ(x)
//! ```
//! Valve modes are not unknowns: every state handed to Φ gets the modes
//! consistent with its pressures and flows ([`Network::refresh_algebraic`];
//! the Jacobi scheme keeps the trajectory's modes), so at x* they are the
//! orbit's. Every Φ starts from the same beat-start clock; the beat takes
//! the same number of steps each time, so when the period is a whole number
//! of steps (every preset and scenario) the discrete orbit is exactly
//! periodic and x* is its fixed point to rounding.
//!
//! A run ends converged (|F|∞ ≤ [`SHOOTING_TOLERANCE`]), or after its beat
//! budget with the best state found, or at once with an error if the plain
//! trajectory itself stops being finite. Models whose state Φ cannot see
//! ([`Network::is_shootable`]) are settled beat by beat instead.

use std::sync::Arc;

use super::driver::{BeatClock, DriverShape};
use super::limits::unhealthy_value;
use super::linalg;
use super::network::{Network, State};
use super::schemes::{Integrator, Scheme};

/// |F|∞ (scaled, see the module doc) at which the orbit counts as found.
pub const SHOOTING_TOLERANCE: f64 = 1e-11;
/// Relative size of a difference step of the Jacobian (in the scaled unknowns).
const DIFFERENCE_STEP: f64 = 1e-7;
/// A Newton pivot below this × the largest Jacobian entry: singular (fall back).
const NEWTON_PIVOT_FLOOR: f64 = 1e-14;
/// Beats longer than this many steps are not shot (a near-zero heart rate).
const MAX_STEPS_PER_BEAT: u64 = 5_000_000;
/// Longest step \[s\] of the beat map whose differences give the first
/// Jacobian (Gauss–Seidel; see `BeatMap::coarse_jacobian`).
const COARSE_JACOBIAN_DT: f64 = 1e-3;
/// Plain beats before the first Jacobian (they damp the fast modes).
const WARM_UP_BEATS: u32 = 1;
/// Longest Newton step, in the scaled unknowns (a fraction of the loop volume).
const MAX_STEP: f64 = 0.2;
/// An accepted step must leave |F|∞ below this fraction of the old one.
const SUFFICIENT_DECREASE: f64 = 0.9;

/// How a steady state was reached.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum SettleMethod {
    /// Newton–Broyden shooting on the beat map.
    #[default]
    Shooting,
    /// Beat after beat until the beat-to-beat change is small.
    Beats,
    /// A model with a reflex (its controller keeps delay lines outside the
    /// beat map): [`crate::sim::Simulation::settle_reflex`], a coarse step
    /// for the slow effectors, then the configured step.
    Reflex,
}

impl SettleMethod {
    /// The CLI name.
    pub fn name(self) -> &'static str {
        match self {
            SettleMethod::Shooting => "shooting",
            SettleMethod::Beats => "beats",
            SettleMethod::Reflex => "reflex",
        }
    }

    /// Parses a CLI name.
    pub fn from_name(name: &str) -> Option<Self> {
        [SettleMethod::Shooting, SettleMethod::Beats].into_iter().find(|m| m.name() == name)
    }
}

/// What settling did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SettleReport {
    /// The method that produced the final state.
    pub method: SettleMethod,
    /// The orbit was found (shooting: |F|∞ ≤ tolerance; beats: the
    /// beat-to-beat change met the tolerance).
    pub converged: bool,
    /// Final residual: shooting |F|∞ (scaled), beats the last periodicity error.
    pub residual: f64,
    /// Newton/Broyden iterations (0 for beats).
    pub iterations: u32,
    /// Beats integrated, difference beats and the analysed ones included.
    pub beats: u64,
    /// Steps integrated.
    pub steps: u64,
    /// Why no orbit was found or shooting was not used, if so.
    pub note: Option<String>,
}

/// Limits of a shooting run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShootingOptions {
    /// |F|∞ at which to stop.
    pub tolerance: f64,
    /// Beats to integrate at most (difference beats included).
    pub max_beats: u64,
}

impl Default for ShootingOptions {
    fn default() -> Self {
        Self { tolerance: SHOOTING_TOLERANCE, max_beats: 500 }
    }
}

/// A finished shooting run: the state one beat after x* (a state of the
/// trajectory, at a beat start) and the report.
#[derive(Clone, Debug)]
pub struct Shot {
    /// Φ(x*), with its clock; time and beat count are those of the start
    /// plus everything integrated.
    pub state: State,
    /// What the run did.
    pub report: SettleReport,
}

/// Which numbers of the state are the unknowns.
#[derive(Clone, Debug)]
struct Layout {
    /// Compartments whose volume is an unknown.
    volumes: Vec<usize>,
    /// The compartment whose volume closes the conserved total (closed loops).
    dependent: Option<usize>,
    /// Connections whose flow is an unknown.
    flows: Vec<usize>,
    /// Σ V over the loop's compartments at the start (conserved by Φ).
    total: f64,
    /// Scale of the volume unknowns \[ml\] and of the flow unknowns \[ml/s\].
    volume_scale: f64,
    flow_scale: f64,
}

impl Layout {
    fn new(network: &Network, scheme: Scheme, state: &State) -> Self {
        let laws = network.compartment_laws();
        let mut volumes: Vec<usize> = (0..laws.len()).filter(|&i| !laws[i].is_boundary()).collect();
        let closed = volumes.len() == laws.len();
        let total: f64 = volumes.iter().map(|&i| state.volumes[i]).sum();
        let volume_scale = volumes.iter().map(|&i| state.volumes[i].abs()).sum::<f64>().max(1e-12);
        // The largest compartment (a vein) takes the conservation constraint.
        let dependent = if closed && volumes.len() > 1 {
            let at =
                (0..volumes.len()).max_by(|&a, &b| state.volumes[volumes[a]].total_cmp(&state.volumes[volumes[b]]));
            at.map(|k| volumes.remove(k))
        } else {
            None
        };
        let flows = (0..network.connection_count())
            .filter(|&j| scheme == Scheme::Jacobi || network.connection_laws()[j].is_inertial())
            .collect();
        let period = state.clock.beat_period.max(1e-9);
        Self { volumes, dependent, flows, total, volume_scale, flow_scale: volume_scale / period }
    }

    /// The unknowns of a state, scaled.
    fn read(&self, state: &State) -> Vec<f64> {
        let v = self.volumes.iter().map(|&i| state.volumes[i] / self.volume_scale);
        v.chain(self.flows.iter().map(|&j| state.flows[j] / self.flow_scale)).collect()
    }

    /// `template` with the unknowns set to `x` and the rest made consistent.
    fn load(&self, network: &Network, scheme: Scheme, template: &State, x: &[f64]) -> State {
        let mut s = template.clone();
        let (xv, xq) = x.split_at(self.volumes.len());
        for (&i, &v) in self.volumes.iter().zip(xv) {
            s.volumes[i] = v * self.volume_scale;
        }
        if let Some(d) = self.dependent {
            s.volumes[d] = self.total - self.volumes.iter().map(|&i| s.volumes[i]).sum::<f64>();
        }
        for (&j, &q) in self.flows.iter().zip(xq) {
            s.flows[j] = q * self.flow_scale;
        }
        if scheme == Scheme::Jacobi {
            // Its flows are unknowns in their own right: only the pressures
            // and the inertial valves' modes follow.
            network.compute_pressures(&s.volumes, s.activation, &mut s.pressures);
            for &j in &self.flows {
                let law = &network.connection_laws()[j];
                if law.is_inertial() {
                    let (from, to) = (network.connection_from()[j], network.connection_to()[j]);
                    s.open[j] = law.consistent_mode(s.pressures[from] - s.pressures[to], s.flows[j], s.open[j]);
                    if !s.open[j] && law.seals_when_shut() {
                        s.flows[j] = 0.0;
                    }
                }
            }
        } else {
            network.refresh_algebraic(&mut s);
        }
        s
    }
}

/// The beat map Φ from one beat-start clock.
#[derive(Clone, Debug)]
struct BeatMap {
    scheme: Scheme,
    integrator: Integrator,
    dt: f64,
    /// Steps per beat (explicit schemes).
    steps: u64,
    layout: Layout,
    beats: u64,
    steps_taken: u64,
    /// Simulated time integrated \[s\].
    time_taken: f64,
    /// The model's own step, steps per beat and integrator while the map
    /// runs at the coarse step of the first Jacobian (`BeatMap::go_coarse`).
    fine: Option<(f64, u64, Integrator)>,
}

/// A point with its image: the state loaded from x, x as loaded, Φ of it, F.
#[derive(Clone, Debug)]
struct Point {
    state: State,
    x: Vec<f64>,
    image: State,
    f: Vec<f64>,
    norm: f64,
}

impl BeatMap {
    /// Integrates one beat from `from`; `None` if the result is not healthy.
    fn beat(&mut self, network: &Network, from: &State) -> Option<State> {
        let mut s = from.clone();
        self.beats += 1;
        if self.scheme == Scheme::Rk4 {
            let beats = s.clock.beats;
            let mut guard = 0;
            while s.clock.beats == beats && guard < MAX_STEPS_PER_BEAT {
                self.integrator.step(network, &mut s, self.dt);
                guard += 1;
            }
            self.steps_taken += guard;
        } else {
            self.integrator.run(network, &mut s, self.dt, self.steps);
            self.steps_taken += self.steps;
        }
        self.time_taken += s.time - from.time;
        unhealthy_value(network, &s).is_none().then_some(s)
    }

    /// Loads x onto `template`, integrates a beat, and measures F.
    fn point(&mut self, network: &Network, template: &State, x: &[f64]) -> Option<Point> {
        let state = self.layout.load(network, self.scheme, template, x);
        let x = self.layout.read(&state);
        let image = self.beat(network, &state)?;
        let f: Vec<f64> = self.layout.read(&image).iter().zip(&x).map(|(a, b)| a - b).collect();
        let norm = f.iter().fold(0.0, |m: f64, v| m.max(v.abs()));
        norm.is_finite().then_some(Point { state, x, image, f, norm })
    }

    /// The next plain beat: the point at Φ(p).
    fn plain_beat(&mut self, network: &Network, p: &Point) -> Option<Point> {
        let x = self.layout.read(&p.image);
        self.point(network, &p.image, &x)
    }

    /// The factor k of the coarse step k·dt for the first Jacobian: the
    /// largest with k·dt ≤ [`COARSE_JACOBIAN_DT`] that divides the beat's
    /// steps; 1 (none) for RK4 and Jacobi, whose flow unknowns act for one
    /// step (so their columns scale with the step).
    fn coarse_factor(&self) -> u64 {
        if self.scheme != Scheme::GaussSeidel {
            return 1;
        }
        let most = (COARSE_JACOBIAN_DT / self.dt).floor().max(1.0) as u64;
        (1..=most.min(self.steps.max(1))).rev().find(|k| self.steps.is_multiple_of(*k)).unwrap_or(1)
    }

    /// Switches to the step k·dt ([`Self::coarse_factor`]) of the first
    /// Jacobian: k times cheaper, and close enough to start Newton
    /// (Broyden's updates, from the fine beats, correct it). False (nothing
    /// changes) if there is no coarser step.
    fn go_coarse(&mut self) -> bool {
        let k = self.coarse_factor();
        if k <= 1 || self.fine.is_some() {
            return false;
        }
        self.fine = Some((self.dt, self.steps, std::mem::replace(&mut self.integrator, Integrator::new(self.scheme))));
        self.dt *= k as f64;
        self.steps /= k;
        true
    }

    /// Back to the model's own step after [`Self::go_coarse`].
    fn go_fine(&mut self) {
        if let Some(fine) = self.fine.take() {
            (self.dt, self.steps, self.integrator) = fine;
        }
    }
}

/// Where a [`ShootingJob`] stands. Every phase integrates at most one beat
/// per call of `ShootingJob::unit`.
#[derive(Clone, Debug)]
enum Phase {
    /// Nothing run yet: the partial beat to the next beat start.
    Start,
    /// On a beat start: the first point.
    FirstPoint { beat_start: State, x0: Vec<f64> },
    /// Plain beats before the first Jacobian, `left` to go.
    WarmUp { left: u32 },
    /// The head of the Newton loop: go on or stop, and what to do next.
    Top,
    /// The base point of the coarse Jacobian (the map at the coarse step).
    CoarseBase,
    /// Difference column `col` of the Jacobian at `base`.
    Jacobian { base: Box<Point>, col: usize, jac: Vec<Vec<f64>> },
    /// A Newton step `s` tried at `lambda`, `tries` tries left.
    LineSearch { s: Vec<f64>, lambda: f64, tries: u32 },
    /// Newton did not contract: one plain beat, then a new Jacobian.
    PlainBeat,
    /// The result was handed out.
    Done,
}

/// A resumable [`shoot`]: [`ShootingJob::advance`] runs it a bounded number
/// of steps at a time (whole beats), so a caller with a frame budget can
/// shoot without blocking. Whatever the budgets, it integrates the same
/// beats in the same order as the one-shot [`shoot`] (which is this job run
/// with an unbounded budget), so its result is the same, bit for bit.
#[derive(Clone, Debug)]
pub struct ShootingJob {
    /// A copy of the model: the couplings' warm starts (Smith's septum) live
    /// in the network, so the job integrates on its own copy, which nothing
    /// else evaluates between two calls ([`Network::copy_warm_start_from`]
    /// hands its warm start back at the end).
    network: Arc<Network>,
    options: ShootingOptions,
    hr: f64,
    /// The start state (the partial beat is integrated from it).
    start: State,
    map: BeatMap,
    phase: Phase,
    /// The current point (after the first one).
    p: Option<Point>,
    /// The last state reached by plain beats alone: what is returned if Newton gives up.
    safe: Option<State>,
    iterations: u32,
    jac: Option<Vec<Vec<f64>>>,
    fresh: bool,
    coarse_tried: bool,
}

impl ShootingJob {
    /// A job finding the periodic orbit from `start` (see [`shoot`]); nothing runs yet.
    pub fn new(network: &Network, scheme: Scheme, dt: f64, start: &State, options: ShootingOptions) -> Self {
        Self {
            network: Arc::new(network.clone()),
            options,
            hr: network.heart_rate_bpm(),
            start: start.clone(),
            map: BeatMap {
                scheme,
                integrator: Integrator::new(scheme),
                dt,
                steps: 0,
                layout: Layout::new(network, scheme, start),
                beats: 0,
                steps_taken: 0,
                time_taken: 0.0,
                fine: None,
            },
            phase: Phase::Start,
            p: None,
            safe: None,
            iterations: 0,
            jac: None,
            fresh: false,
            coarse_tried: false,
        }
    }

    /// The job's copy of the model (its couplings' warm starts are where
    /// the run left them).
    pub fn network(&self) -> &Network {
        &self.network
    }

    /// Beats integrated so far (difference beats included).
    pub fn beats(&self) -> u64 {
        self.map.beats
    }

    /// Steps integrated so far.
    pub fn steps_taken(&self) -> u64 {
        self.map.steps_taken
    }

    /// Newton/Broyden iterations so far.
    pub fn iterations(&self) -> u32 {
        self.iterations
    }

    /// The current residual |F|∞ (NaN before the first point).
    pub fn residual(&self) -> f64 {
        self.p.as_ref().map_or(f64::NAN, |p| p.norm)
    }

    /// Whether the result has been handed out.
    pub fn is_done(&self) -> bool {
        matches!(self.phase, Phase::Done)
    }

    /// Runs whole beats of the solve until about `max_steps` steps have been
    /// integrated in this call (at least one beat, unless it ends first).
    /// `None` while it goes on; the result of [`shoot`] when it ends (once:
    /// a further call returns `None`). `network` must be the one the job was
    /// made for, unchanged.
    pub fn advance(&mut self, max_steps: u64) -> Option<Result<Shot, String>> {
        let start = self.map.steps_taken;
        loop {
            if self.is_done() {
                return None;
            }
            if let Some(result) = self.unit() {
                self.phase = Phase::Done;
                return Some(result);
            }
            if self.map.steps_taken - start >= max_steps {
                return None;
            }
        }
    }

    fn unstable(t: f64) -> String {
        format!("the trajectory stopped being finite or physical near t = {t:.3} s")
    }

    /// One unit of work (at most one beat); `Some` when the run ends.
    fn unit(&mut self) -> Option<Result<Shot, String>> {
        let network = Arc::clone(&self.network);
        let network = &*network;
        let dt = self.map.dt;
        match std::mem::replace(&mut self.phase, Phase::Top) {
            Phase::Done => {
                self.phase = Phase::Done;
                None
            }
            Phase::Start => {
                let start = &self.start;
                let Some(first) = start.clock.steps_to_next_beat(dt, self.hr, MAX_STEPS_PER_BEAT) else {
                    return Some(Ok(self.no_orbit("no periodic orbit: the beat is too long to integrate".into())));
                };
                // Start on a beat start: integrate the partial beat if the run is inside one.
                let beat_start = if start.clock.phase < 0.5 * BeatClock::phase_step(dt, self.hr) {
                    start.clone()
                } else {
                    self.map.steps = first;
                    let from = start.clone();
                    match self.map.beat(network, &from) {
                        Some(s) => s,
                        None => return Some(Err(Self::unstable(from.time))),
                    }
                };
                self.map.steps = beat_start.clock.steps_to_next_beat(dt, self.hr, MAX_STEPS_PER_BEAT).unwrap_or(first);
                self.map.layout = Layout::new(network, self.map.scheme, &beat_start);
                let mut x0 = self.map.layout.read(&beat_start);
                if matches!(network.netlist().driver, DriverShape::Off) && self.map.layout.dependent.is_some() {
                    // No activation: the orbit is the rest state, where every valve sits
                    // at zero pressure drop — exactly where the beat map has its kinks,
                    // so Newton on it creeps. Solve for the rest state directly instead.
                    x0 = rest_state(network, self.map.scheme, &self.map.layout, &beat_start).unwrap_or(x0);
                }
                self.phase = Phase::FirstPoint { beat_start, x0 };
                None
            }
            Phase::FirstPoint { beat_start, x0 } => {
                let Some(p) = self.map.point(network, &beat_start, &x0) else {
                    return Some(Err(Self::unstable(beat_start.time)));
                };
                self.p = Some(p);
                // A plain beat first: they damp the fast modes cheaply, so Newton
                // starts where the beat map is nearly linear.
                let left = if x0 == self.map.layout.read(&beat_start) { WARM_UP_BEATS } else { 0 };
                self.phase = Phase::WarmUp { left };
                None
            }
            Phase::WarmUp { left } => {
                let Some(p) = self.p.as_ref() else { return Some(Ok(self.finish())) };
                if left == 0 || p.norm <= self.options.tolerance || self.map.beats >= self.options.max_beats {
                    self.safe = Some(p.image.clone());
                    return None;
                }
                let Some(q) = self.map.plain_beat(network, p) else {
                    return Some(Err(Self::unstable(p.image.time)));
                };
                self.p = Some(q);
                self.phase = Phase::WarmUp { left: left - 1 };
                None
            }
            Phase::Top => {
                let Some(p) = self.p.as_ref() else { return Some(Ok(self.finish())) };
                if p.norm <= self.options.tolerance || self.map.beats >= self.options.max_beats {
                    return Some(Ok(self.finish()));
                }
                if self.jac.is_some() {
                    self.solve();
                    return None;
                }
                // The first Jacobian at the coarse step, any later one (Newton
                // did not contract with the updated one) at the model's own.
                let coarse = !self.coarse_tried && self.map.go_coarse();
                self.coarse_tried = true;
                self.phase = if coarse {
                    Phase::CoarseBase
                } else {
                    let n = p.x.len();
                    Phase::Jacobian { base: Box::new(p.clone()), col: 0, jac: vec![vec![0.0; n]; n] }
                };
                None
            }
            Phase::CoarseBase => {
                let Some(p) = self.p.as_ref() else { return Some(Ok(self.finish())) };
                let n = p.x.len();
                let base = match self.map.point(network, &p.state, &p.x) {
                    Some(base) => base,
                    None => {
                        // Not healthy at the coarse step: the Jacobian at the model's own.
                        self.map.go_fine();
                        p.clone()
                    }
                };
                self.phase = Phase::Jacobian { base: Box::new(base), col: 0, jac: vec![vec![0.0; n]; n] };
                None
            }
            Phase::Jacobian { base, col, mut jac } => {
                let n = base.x.len();
                if col < n {
                    // J = DΦ − I by forward differences, one column per call.
                    let mut x = base.x.clone();
                    let h = DIFFERENCE_STEP * x[col].abs().max(1.0);
                    x[col] += h;
                    let Some(q) = self.map.point(network, &base.state, &x) else {
                        let coarse = self.map.fine.is_some();
                        self.map.go_fine();
                        if coarse {
                            // The fine Jacobian instead, at the current point.
                            let Some(p) = self.p.as_ref() else { return Some(Ok(self.finish())) };
                            self.phase =
                                Phase::Jacobian { base: Box::new(p.clone()), col: 0, jac: vec![vec![0.0; n]; n] };
                        } else {
                            self.jac = None;
                            self.fresh = true;
                            self.solve();
                        }
                        return None;
                    };
                    // The loaded unknown may differ from the one asked for (a shut
                    // valve's flow is held at zero): divide by the step actually taken.
                    let taken = q.x[col] - base.x[col];
                    for (i, row) in jac.iter_mut().enumerate() {
                        row[col] = if taken != 0.0 {
                            (q.f[i] - base.f[i]) / taken
                        } else if i == col {
                            -1.0
                        } else {
                            0.0
                        };
                    }
                    if col + 1 < n {
                        self.phase = Phase::Jacobian { base, col: col + 1, jac };
                        return None;
                    }
                }
                self.map.go_fine();
                self.jac = Some(jac);
                self.fresh = true;
                self.solve();
                None
            }
            Phase::LineSearch { s, lambda, tries } => {
                let Some(p) = self.p.as_ref() else { return Some(Ok(self.finish())) };
                let x: Vec<f64> = p.x.iter().zip(&s).map(|(a, b)| a + lambda * b).collect();
                if let Some(q) = self.map.point(network, &p.state, &x)
                    && q.norm < SUFFICIENT_DECREASE * p.norm
                {
                    if let Some(j) = self.jac.as_mut() {
                        broyden_update(j, p, &q);
                    }
                    self.fresh = false;
                    self.p = Some(q);
                    return None;
                }
                if tries > 1 {
                    self.phase = Phase::LineSearch { s, lambda: lambda * 0.5, tries: tries - 1 };
                } else {
                    self.reject();
                }
                None
            }
            Phase::PlainBeat => {
                let Some(p) = self.p.as_ref() else { return Some(Ok(self.finish())) };
                match self.map.plain_beat(network, p) {
                    Some(q) => {
                        self.p = Some(q);
                        None
                    }
                    None => Some(Ok(self.finish())),
                }
            }
        }
    }

    /// A Newton iteration with the current Jacobian: the line search of its
    /// step, or (singular) the rejection.
    fn solve(&mut self) {
        self.iterations += 1;
        let step = match (&self.jac, &self.p) {
            (Some(j), Some(p)) => linalg::solve(j, &p.f.iter().map(|v| -v).collect::<Vec<_>>(), NEWTON_PIVOT_FLOOR),
            _ => None,
        };
        match step {
            Some(s) => {
                // A trust region: no unknown moves by more than MAX_STEP of its scale.
                let longest = s.iter().fold(0.0, |m: f64, v| m.max(v.abs()));
                let lambda = if longest > MAX_STEP { MAX_STEP / longest } else { 1.0 };
                let tries = if self.fresh { 3 } else { 1 };
                self.phase = Phase::LineSearch { s, lambda, tries };
            }
            None => self.reject(),
        }
    }

    /// No step was accepted: a stale Jacobian is recomputed at the current
    /// point; after a fresh one, a plain beat first.
    fn reject(&mut self) {
        let fresh = self.fresh;
        self.jac = None;
        self.phase = if fresh { Phase::PlainBeat } else { Phase::Top };
    }

    fn no_orbit(&self, note: String) -> Shot {
        Shot {
            state: self.start.clone(),
            report: SettleReport {
                method: SettleMethod::Shooting,
                converged: false,
                residual: f64::NAN,
                iterations: 0,
                beats: self.map.beats,
                steps: self.map.steps_taken,
                note: Some(note),
            },
        }
    }

    /// The result at the current point.
    fn finish(&mut self) -> Shot {
        let Some(mut p) = self.p.take() else {
            return self.no_orbit("no periodic orbit: nothing was integrated".into());
        };
        let converged = p.norm <= self.options.tolerance;
        if !converged && let Some(safe) = self.safe.take() {
            p.image = safe;
        }
        let report = SettleReport {
            method: SettleMethod::Shooting,
            converged,
            residual: p.norm,
            iterations: self.iterations,
            beats: self.map.beats,
            steps: self.map.steps_taken,
            note: (!converged).then(|| format!("no periodic orbit found within {} beats", self.options.max_beats)),
        };
        // Φ(x*) is a state of the trajectory; its time and beat count say how
        // much was integrated to find it.
        let mut state = p.image;
        // (Every Φ crosses one beat start.)
        state.time = self.start.time + self.map.time_taken;
        state.clock.beats = self.start.clock.beats + self.map.beats;
        Shot { state, report }
    }
}

/// Finds the periodic orbit from `start` (any state; the partial beat to the
/// next beat start is integrated first). `Err` says why the plain trajectory
/// could not be integrated (it stopped being finite or physical). The
/// resumable form is [`ShootingJob`]. It runs on a copy of `network`
/// (whose couplings' warm starts it leaves as they were).
pub fn shoot(
    network: &Network,
    scheme: Scheme,
    dt: f64,
    start: &State,
    options: ShootingOptions,
) -> Result<Shot, String> {
    let mut job = ShootingJob::new(network, scheme, dt, start, options);
    loop {
        if let Some(result) = job.advance(u64::MAX) {
            return result;
        }
        if job.is_done() {
            return Err("the shooting run ended without a result".into());
        }
    }
}

/// The rest state of a closed loop without activation: every pressure
/// equal (so no connection carries flow), the volume conserved. Newton on
/// P_i(V) − P_dependent(V) = 0 over the free volumes, Jacobian by
/// differences of the pressure laws (no beats). `None` if it does not converge.
fn rest_state(network: &Network, scheme: Scheme, layout: &Layout, template: &State) -> Option<Vec<f64>> {
    let mut state = template.clone();
    state.flows.iter_mut().for_each(|q| *q = 0.0);
    let dependent = layout.dependent?;
    let n = layout.volumes.len();
    let drops = |state: &mut State, v: &[f64]| -> Vec<f64> {
        for (&i, &x) in layout.volumes.iter().zip(v) {
            state.volumes[i] = x;
        }
        state.volumes[dependent] = layout.total - layout.volumes.iter().map(|&i| state.volumes[i]).sum::<f64>();
        network.compute_pressures(&state.volumes, state.activation, &mut state.pressures);
        layout.volumes.iter().map(|&i| state.pressures[i] - state.pressures[dependent]).collect()
    };
    let norm = |r: &[f64]| r.iter().fold(0.0, |m: f64, x| m.max(x.abs()));
    let mut v: Vec<f64> = layout.volumes.iter().map(|&i| template.volumes[i]).collect();
    let mut r = drops(&mut state, &v);
    let h = 1e-6 * layout.volume_scale;
    for _ in 0..50 {
        if norm(&r) <= 1e-10 {
            break;
        }
        let mut jac = vec![vec![0.0; n]; n];
        for k in 0..n {
            let mut w = v.clone();
            w[k] += h;
            let rk = drops(&mut state, &w);
            for (row, (a, b)) in jac.iter_mut().zip(rk.iter().zip(&r)) {
                row[k] = (a - b) / h;
            }
        }
        let step = linalg::solve(&jac, &r.iter().map(|x| -x).collect::<Vec<_>>(), NEWTON_PIVOT_FLOOR)?;
        let mut lambda = 1.0;
        loop {
            let w: Vec<f64> = v.iter().zip(&step).map(|(a, b)| a + lambda * b).collect();
            let rw = drops(&mut state, &w);
            if norm(&rw) < norm(&r) || lambda < 1e-3 {
                (v, r) = (w, rw);
                break;
            }
            lambda *= 0.5;
        }
    }
    if norm(&r).is_nan() || norm(&r) > 1e-8 {
        return None;
    }
    drops(&mut state, &v);
    let x = layout.load(network, scheme, &state, &layout.read(&state));
    Some(layout.read(&x))
}

/// Good Broyden: J ← J + (ΔF − J s) sᵀ / (sᵀ s), s = Δx.
fn broyden_update(jac: &mut [Vec<f64>], p: &Point, q: &Point) {
    let s: Vec<f64> = q.x.iter().zip(&p.x).map(|(a, b)| a - b).collect();
    let ss: f64 = s.iter().map(|v| v * v).sum();
    if ss <= 0.0 || !ss.is_finite() {
        return;
    }
    for (i, row) in jac.iter_mut().enumerate() {
        let js: f64 = row.iter().zip(&s).map(|(a, b)| a * b).sum();
        let r = (q.f[i] - p.f[i] - js) / ss;
        for (a, b) in row.iter_mut().zip(&s) {
            *a += r * b;
        }
    }
}
