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

use super::driver::{BeatClock, DriverShape};
use super::linalg;
use super::network::{Network, State};
use super::schemes::{Integrator, Scheme};
use super::simulation::unhealthy_value;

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
struct BeatMap<'a> {
    network: &'a Network,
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
}

/// A point with its image: the state loaded from x, x as loaded, Φ of it, F.
struct Point {
    state: State,
    x: Vec<f64>,
    image: State,
    f: Vec<f64>,
    norm: f64,
}

impl<'a> BeatMap<'a> {
    /// Integrates one beat from `from`; `None` if the result is not healthy.
    fn beat(&mut self, from: &State) -> Option<State> {
        let mut s = from.clone();
        self.beats += 1;
        if self.scheme == Scheme::Rk4 {
            let beats = s.clock.beats;
            let mut guard = 0;
            while s.clock.beats == beats && guard < MAX_STEPS_PER_BEAT {
                self.integrator.step(self.network, &mut s, self.dt);
                guard += 1;
            }
            self.steps_taken += guard;
        } else {
            self.integrator.run(self.network, &mut s, self.dt, self.steps);
            self.steps_taken += self.steps;
        }
        self.time_taken += s.time - from.time;
        unhealthy_value(self.network, &s).is_none().then_some(s)
    }

    /// Loads x onto `template`, integrates a beat, and measures F.
    fn point(&mut self, template: &State, x: &[f64]) -> Option<Point> {
        let state = self.layout.load(self.network, self.scheme, template, x);
        let x = self.layout.read(&state);
        let image = self.beat(&state)?;
        let f: Vec<f64> = self.layout.read(&image).iter().zip(&x).map(|(a, b)| a - b).collect();
        let norm = f.iter().fold(0.0, |m: f64, v| m.max(v.abs()));
        norm.is_finite().then_some(Point { state, x, image, f, norm })
    }

    /// The next plain beat: the point at Φ(p).
    fn plain_beat(&mut self, p: &Point) -> Option<Point> {
        let x = self.layout.read(&p.image);
        self.point(&p.image, &x)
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

    /// J = DΦ − I at `p`, but of the beat map at the step k·dt
    /// ([`Self::coarse_factor`]): k times cheaper, and close enough to
    /// start Newton (Broyden's updates, from the fine beats, correct it).
    /// `None` if there is no coarser step or it is not healthy there.
    fn coarse_jacobian(&mut self, p: &Point) -> Option<Vec<Vec<f64>>> {
        let k = self.coarse_factor();
        if k <= 1 {
            return None;
        }
        let fine = (self.dt, self.steps, std::mem::replace(&mut self.integrator, Integrator::new(self.scheme)));
        self.dt *= k as f64;
        self.steps /= k;
        let jac = self.point(&p.state, &p.x).and_then(|base| self.jacobian(&base));
        (self.dt, self.steps, self.integrator) = fine;
        jac
    }

    /// J = DΦ − I at `p` by forward differences, column by column.
    fn jacobian(&mut self, p: &Point) -> Option<Vec<Vec<f64>>> {
        let n = p.x.len();
        let mut jac = vec![vec![0.0; n]; n];
        for k in 0..n {
            let mut x = p.x.clone();
            let h = DIFFERENCE_STEP * x[k].abs().max(1.0);
            x[k] += h;
            let q = self.point(&p.state, &x)?;
            // The loaded unknown may differ from the one asked for (a shut
            // valve's flow is held at zero): divide by the step actually taken.
            let taken = q.x[k] - p.x[k];
            for (i, row) in jac.iter_mut().enumerate() {
                row[k] = if taken != 0.0 {
                    (q.f[i] - p.f[i]) / taken
                } else if i == k {
                    -1.0
                } else {
                    0.0
                };
            }
        }
        Some(jac)
    }
}

/// Finds the periodic orbit from `start` (any state; the partial beat to the
/// next beat start is integrated first). `Err` says why the plain trajectory
/// could not be integrated (it stopped being finite or physical).
pub fn shoot(
    network: &Network,
    scheme: Scheme,
    dt: f64,
    start: &State,
    options: ShootingOptions,
) -> Result<Shot, String> {
    let hr = network.heart_rate_bpm();
    let mut map = BeatMap {
        network,
        scheme,
        integrator: Integrator::new(scheme),
        dt,
        steps: 0,
        layout: Layout::new(network, scheme, start),
        beats: 0,
        steps_taken: 0,
        time_taken: 0.0,
    };
    let unstable = |t: f64| format!("the trajectory stopped being finite or physical near t = {t:.3} s");
    let no_orbit = |note: String, state: State, map: &BeatMap| Shot {
        state,
        report: SettleReport {
            method: SettleMethod::Shooting,
            converged: false,
            residual: f64::NAN,
            iterations: 0,
            beats: map.beats,
            steps: map.steps_taken,
            note: Some(note),
        },
    };
    let Some(first) = start.clock.steps_to_next_beat(dt, hr, MAX_STEPS_PER_BEAT) else {
        return Ok(no_orbit("no periodic orbit: the beat is too long to integrate".into(), start.clone(), &map));
    };
    // Start on a beat start: integrate the partial beat if the run is inside one.
    let beat_start = if start.clock.phase < 0.5 * BeatClock::phase_step(dt, hr) {
        start.clone()
    } else {
        map.steps = first;
        map.beat(start).ok_or_else(|| unstable(start.time))?
    };
    map.steps = beat_start.clock.steps_to_next_beat(dt, hr, MAX_STEPS_PER_BEAT).unwrap_or(first);
    map.layout = Layout::new(network, scheme, &beat_start);
    let mut x0 = map.layout.read(&beat_start);
    if matches!(network.netlist().driver, DriverShape::Off) && map.layout.dependent.is_some() {
        // No activation: the orbit is the rest state, where every valve sits
        // at zero pressure drop — exactly where the beat map has its kinks,
        // so Newton on it creeps. Solve for the rest state directly instead.
        x0 = rest_state(network, scheme, &map.layout, &beat_start).unwrap_or(x0);
    }
    let mut p = map.point(&beat_start, &x0).ok_or_else(|| unstable(beat_start.time))?;
    // A plain beat first: they damp the fast modes cheaply, so Newton
    // starts where the beat map is nearly linear.
    let warm_up = if x0 == map.layout.read(&beat_start) { WARM_UP_BEATS } else { 0 };
    for _ in 0..warm_up {
        if p.norm <= options.tolerance || map.beats >= options.max_beats {
            break;
        }
        p = map.plain_beat(&p).ok_or_else(|| unstable(p.image.time))?;
    }
    // The last state reached by plain beats alone: what is returned if Newton gives up.
    let safe = p.image.clone();
    let mut iterations = 0;
    let mut jac: Option<Vec<Vec<f64>>> = None;
    let mut fresh = false;
    let mut coarse_tried = false;
    while p.norm > options.tolerance && map.beats < options.max_beats {
        if jac.is_none() {
            // The first Jacobian at the coarse step, any later one (Newton
            // did not contract with the updated one) at the model's own.
            jac = if coarse_tried { None } else { map.coarse_jacobian(&p) };
            coarse_tried = true;
            if jac.is_none() {
                jac = map.jacobian(&p);
            }
            fresh = true;
        }
        iterations += 1;
        let step = jac
            .as_ref()
            .and_then(|j| linalg::solve(j, &p.f.iter().map(|v| -v).collect::<Vec<_>>(), NEWTON_PIVOT_FLOOR));
        let mut accepted = None;
        if let Some(s) = &step {
            // A trust region: no unknown moves by more than MAX_STEP of its scale.
            let longest = s.iter().fold(0.0, |m: f64, v| m.max(v.abs()));
            let mut lambda = if longest > MAX_STEP { MAX_STEP / longest } else { 1.0 };
            for _ in 0..if fresh { 3 } else { 1 } {
                let x: Vec<f64> = p.x.iter().zip(s).map(|(a, b)| a + lambda * b).collect();
                if let Some(q) = map.point(&p.state, &x)
                    && q.norm < SUFFICIENT_DECREASE * p.norm
                {
                    accepted = Some(q);
                    break;
                }
                lambda *= 0.5;
            }
        }
        match accepted {
            Some(q) => {
                if let Some(j) = jac.as_mut() {
                    broyden_update(j, &p, &q);
                }
                fresh = false;
                p = q;
            }
            None if !fresh => jac = None, // a stale Jacobian: recompute it here
            None => {
                // Newton does not contract here: one plain beat, then a new Jacobian.
                jac = None;
                match map.plain_beat(&p) {
                    Some(q) => p = q,
                    None => break,
                }
            }
        }
    }
    let converged = p.norm <= options.tolerance;
    if !converged {
        p.image = safe;
    }
    let report = SettleReport {
        method: SettleMethod::Shooting,
        converged,
        residual: p.norm,
        iterations,
        beats: map.beats,
        steps: map.steps_taken,
        note: (!converged).then(|| format!("no periodic orbit found within {} beats", options.max_beats)),
    };
    // Φ(x*) is a state of the trajectory; its time and beat count say how
    // much was integrated to find it.
    let mut state = p.image;
    // (Every Φ crosses one beat start.)
    state.time = start.time + map.time_taken;
    state.clock.beats = start.clock.beats + map.beats;
    Ok(Shot { state, report })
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
