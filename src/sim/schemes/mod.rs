//! Time-stepping schemes.
//!
//! | name | order | what it does |
//! |---|---|---|
//! | `gauss-seidel` (default) | 1 | the thesis's scheme: volumes from the old flows, pressures from the new volumes, flows from the **new** pressures [4.4, 4.13] |
//! | `jacobi` | 1 | the same with flows from the **old** pressures \[4.2\]; half the stable step |
//! | `rk4` | 4 | classical Runge–Kutta with valve switching located as events and steps ending on beat boundaries, so its order survives the valves |
//!
//! Every scheme moves each connection's flow out of one compartment and into
//! another in the same update, so total blood volume is conserved to rounding.

mod gauss_seidel;
mod jacobi;
mod rk4_events;

use serde::{Deserialize, Serialize};

use super::driver::{BeatClock, DriverShape, REFERENCE_PERIOD_S, Timing};
use super::elements::{
    CompartmentLaw, ConnectionLaw, CouplingLaw, Edpvr, ElastanceChamber, InertialResistor, InertialValve, Pericardium,
    SeptalCoupling,
};
use super::network::{CouplingReadout, Network, State};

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

    /// A step size that is accurate and stable for everyday use \[s\].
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
    /// Time actually advanced \[s\] (≤ dt: the RK4 scheme stops on beat ends).
    pub dt: f64,
    /// A new beat started during (or at the end of) this step.
    pub beat_started: bool,
    /// Fraction of the step at which the beat started (1 = at its end).
    pub beat_fraction: f64,
}

/// A scheme with the scratch memory it needs, reused across steps.
///
/// The explicit schemes keep a `Kernel` derived from the network's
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

    /// Advances the state by `steps` steps of `dt` seconds, with the same
    /// results as `steps` calls of [`Self::step`], bit for bit (a zero
    /// pressure's sign aside). For the explicit schemes on a model the batch
    /// kernel takes (and Gauss–Seidel on a coupled model of at most [`LANES`]
    /// compartments and connections), the set-up (cache checks, dφ, the
    /// state's layout) is done once per call and the steps run on fixed-size
    /// local arrays (no bounds checks, no loads and stores through the
    /// state's vectors); otherwise it loops over [`Self::step`].
    pub fn run(&mut self, network: &Network, state: &mut State, dt: f64, steps: u64) -> RunReport {
        let no_rows = &mut Vec::new();
        let batch = match self.scheme {
            Scheme::GaussSeidel => {
                let kernel = self.kernel.prepare(network);
                match run_coupled_dispatch::<false>(network, kernel, state, dt, steps, no_rows) {
                    Some(run) => Some(run),
                    None => run_fixed_dispatch::<false, false>(network, kernel, state, dt, steps, no_rows),
                }
            }
            Scheme::Jacobi => {
                run_fixed_dispatch::<true, false>(network, self.kernel.prepare(network), state, dt, steps, no_rows)
            }
            Scheme::Rk4 => None,
        };
        match batch {
            Some((report, _)) => report,
            None => {
                let mut report = RunReport::default();
                for _ in 0..steps {
                    let step = self.step(network, state, dt);
                    report.time += step.dt;
                    report.beats_started += u64::from(step.beat_started);
                }
                report
            }
        }
    }
}

impl Integrator {
    /// Up to `steps` steps as [`Self::run`] (the same numbers, bit for bit),
    /// stopping after the first step that starts a beat, with each step's
    /// numbers — what the state holds after it — appended to `rows` (cleared
    /// first), for the beat analysis to read
    /// ([`crate::sim::beat::BeatAnalyzer::record_rows`]). Returns the
    /// report of the last step taken; `None` (nothing done) where the rows
    /// cannot hold the model or its laws move between steps (RK4, more than
    /// [`LANES`] compartments or connections, Voigt chambers, controllers):
    /// step those one at a time. The coupled models (couplings, external
    /// pressures, inertial connections) have a batch form of their own for
    /// Gauss–Seidel (the coupled kernel, `run_coupled`).
    pub fn run_recorded(
        &mut self,
        network: &Network,
        state: &mut State,
        dt: f64,
        steps: u64,
        rows: &mut Vec<StepRow>,
    ) -> Option<StepReport> {
        rows.clear();
        if steps == 0 || self.scheme == Scheme::Rk4 {
            return None;
        }
        let kernel = self.kernel.prepare(network);
        if kernel.element {
            return None;
        }
        let (_, fired) = match self.scheme {
            Scheme::Jacobi => run_fixed_dispatch::<true, true>(network, kernel, state, dt, steps, rows)?,
            _ => match run_coupled_dispatch::<true>(network, kernel, state, dt, steps, rows) {
                Some(run) => run,
                None => run_fixed_dispatch::<false, true>(network, kernel, state, dt, steps, rows)?,
            },
        };
        Some(StepReport { dt, beat_started: fired.is_some(), beat_fraction: fired.unwrap_or(1.0) })
    }
}

/// One step's numbers as the batch kernel recorded them
/// ([`Integrator::run_recorded`]): the first `compartment_count` /
/// `connection_count` entries are the model's.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepRow {
    /// Compartment volumes \[ml\].
    pub volumes: [f64; LANES],
    /// Compartment pressures \[mmHg\].
    pub pressures: [f64; LANES],
    /// Connection flows \[ml/s\].
    pub flows: [f64; LANES],
    /// Connection modes.
    pub open: [bool; LANES],
    /// Simulated time after the step \[s\].
    pub time: f64,
    /// Activation after the step.
    pub activation: f64,
    /// What the couplings show after the step (the septum's volume, the
    /// pericardial pressure), for a model with couplings; default otherwise.
    pub coupling: CouplingReadout,
}

/// What [`Integrator::run`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RunReport {
    /// Time advanced \[s\] (summed step by step).
    pub time: f64,
    /// Beats that started during the run.
    pub beats_started: u64,
}

/// The explicit schemes' hot-loop form of a network, built once per
/// parameter change ([`Integrator::invalidate`]): each law reduced to the
/// numbers its update needs, divisions turned into multiplications
/// (elastance E = 1/C, conductance G = 1/R), laid out as flat homogeneous
/// lists (struct of arrays per kind, `u32` indices) so the hot loops have no
/// `match` and few bounds checks. Results are those of the element laws up to
/// rounding (and bit for bit those of the previous enum-based kernel).
///
/// Models with couplings or external pressures (Smith) get the reduced
/// form of [`CoupledPressures`]; inertial connections are updated from a
/// list of their own with 1/L precomputed ([`mixed_flows`]). Laws without a
/// reduced form (exponential vessels, a leaking inertial valve's backflow)
/// use the element code, so every model runs; none is special-cased.
#[derive(Clone, Debug, Default)]
struct Kernel {
    built: bool,
    /// Compartment count the kernel was built for.
    compartments: usize,
    /// Compartment pressure laws of an uncoupled model; `None`: see `coupled`.
    pressures: Option<Vec<PressureRow>>,
    /// The pressure path of a model with couplings or external pressures;
    /// `None` with `pressures` also `None`: use [`Network::compute_pressures`].
    coupled: Option<CoupledPressures>,
    /// One entry per connection, in connection order.
    links: Vec<Link>,
    /// With inertial connections, every connection in connection order by
    /// kind (empty without: `links` is all the flow update needs).
    mixed: Vec<MixedLink>,
    /// The Gaussian driver's terms scaled to the current beat's period.
    gaussian: Option<GaussianCache>,
    /// The beat clock's phase increment per step, for (dt, heart rate).
    phase_step: PhaseStepCache,
    /// The batch form ([`Integrator::run`]), for reducible models of at most
    /// [`LANES`] compartments and connections.
    fixed: Option<FixedKernel>,
    /// The batch form of a coupled model ([`Integrator::run`]), for at most
    /// [`LANES`] compartments and connections, one septum and one pericardium.
    coupled_fixed: Option<Box<CoupledKernel>>,
    /// Models with Voigt chambers or controllers: every law is read from the
    /// network each step ([`element_step`]), since a controller changes them.
    element: bool,
    /// Jacobi's Voigt outflows (valve, flow, open), computed before the volumes move.
    voigt_scratch: Vec<(usize, f64, bool)>,
}

/// dφ = dt·HR/60, computed once per (dt, HR) instead of every step.
#[derive(Clone, Copy, Debug)]
struct PhaseStepCache {
    dt: f64,
    heart_rate_bpm: f64,
    dphase: f64,
}

impl Default for PhaseStepCache {
    fn default() -> Self {
        Self { dt: f64::NAN, heart_rate_bpm: f64::NAN, dphase: f64::NAN }
    }
}

impl PhaseStepCache {
    #[inline]
    fn get(&mut self, dt: f64, heart_rate_bpm: f64) -> f64 {
        if dt != self.dt || heart_rate_bpm != self.heart_rate_bpm {
            *self = Self { dt, heart_rate_bpm, dphase: BeatClock::phase_step(dt, heart_rate_bpm) };
        }
        self.dphase
    }
}

/// A Gaussian driver e = Σ A·exp(−B′(t_b − C′)²) with B′, C′ already scaled
/// to one beat period by the driver's timing rule (src/sim/driver.rs), so a
/// step costs one `exp` per term instead of also a square root and two
/// divisions. The first term (usually the only one) is kept inline, the rest
/// in `more`. Evaluated in exactly the driver's order: the same bits.
#[derive(Clone, Debug, Default)]
struct GaussianCache {
    /// The period the scaled terms are for (NaN: none yet).
    period: f64,
    timing: Timing,
    /// (A, B, C) as given; never empty (the driver validates it).
    terms: Vec<(f64, f64, f64)>,
    /// First term's (A, −B′, C′) at `period`.
    first: (f64, f64, f64),
    /// The other terms' (A, −B′, C′) at `period`.
    more: Vec<(f64, f64, f64)>,
}

impl GaussianCache {
    fn new(terms: Vec<(f64, f64, f64)>, timing: Timing) -> Self {
        Self { period: f64::NAN, timing, terms, first: (0.0, 0.0, 0.0), more: Vec::new() }
    }

    #[inline]
    fn activation(&mut self, time_in_beat: f64, period_s: f64) -> f64 {
        if period_s != self.period {
            self.rescale(period_s);
        }
        let term = |&(a, minus_b, c): &(f64, f64, f64)| {
            let d = time_in_beat - c;
            a * (minus_b * d * d).exp()
        };
        // The driver starts from 0.0; 0.0 + x = x for the x ≥ 0 a validated
        // term gives, so starting from the first term is bit-identical.
        let e = term(&self.first);
        if self.more.is_empty() { e } else { self.add_more(e, time_in_beat) }
    }

    /// `e` plus the terms after the first, in order (out of line: most
    /// drivers have one term).
    #[inline(never)]
    fn add_more(&self, mut e: f64, time_in_beat: f64) -> f64 {
        for &(a, minus_b, c) in &self.more {
            let d = time_in_beat - c;
            e += a * (minus_b * d * d).exp();
        }
        e
    }

    #[cold]
    fn rescale(&mut self, period_s: f64) {
        let s = match self.timing {
            Timing::Bazett => (period_s / REFERENCE_PERIOD_S).sqrt(),
            Timing::Fixed => 1.0,
        };
        let scaled = |&(a, b, c): &(f64, f64, f64)| (a, -(b / (s * s)), c * s);
        let mut all = self.terms.iter().map(scaled);
        self.first = all.next().unwrap_or((0.0, 0.0, 0.0));
        self.more.clear();
        self.more.extend(all);
        self.period = period_s;
    }
}

/// A one-term [`GaussianCache`] copied into locals for the batch loop: the
/// same arithmetic on the same numbers, so the same bits.
#[derive(Clone, Copy, Debug)]
struct SingleGaussian {
    period: f64,
    timing: Timing,
    term: (f64, f64, f64),
    scaled: (f64, f64, f64),
}

impl SingleGaussian {
    fn new(g: &GaussianCache) -> Self {
        let term = g.terms.first().copied().unwrap_or((0.0, 0.0, 0.0));
        Self { period: g.period, timing: g.timing, term, scaled: g.first }
    }

    #[inline(always)]
    fn activation(&mut self, time_in_beat: f64, period_s: f64) -> f64 {
        if period_s != self.period {
            self.rescale(period_s);
        }
        let (a, minus_b, c) = self.scaled;
        let d = time_in_beat - c;
        a * (minus_b * d * d).exp()
    }

    #[cold]
    fn rescale(&mut self, period_s: f64) {
        let mut g = GaussianCache::new(vec![self.term], self.timing);
        g.rescale(period_s);
        self.scaled = g.first;
        self.period = period_s;
    }

    fn write_back(self, g: &mut GaussianCache) {
        g.first = self.scaled;
        g.period = self.period;
    }
}

/// The reduced compartment laws, one entry per compartment in compartment
/// order. Every reducible law is
///
/// ```text
/// P = (e·Ees)·(V − Vd) + (1 − e·s)·(E·(V − V0)) + P_fixed
/// ```
///
/// | law | Ees | Vd | s | E | V0 | P_fixed |
/// |---|---|---|---|---|---|---|
/// | linear | 0 | 0 | 0 | 1/C | V0 | 0 |
/// | chamber, linear EDPVR | Ees | Vd | 1 | Eed | V0 | 0 |
/// | boundary | 0 | 0 | 0 | 0 | 0 | P |
///
/// The zero terms are exact (0 + x = x, 1·x = x, x + 0 = x), so each law
/// gives the same bits as its own formula for finite volumes, and one scalar
/// loop with no branches, no indices and no bounds checks does them all.
/// (Rows rather than columns: LLVM vectorises a column loop, whose 16-byte
/// loads of volumes just written by 8-byte stores can miss store-to-load
/// forwarding; it was no faster here.)
#[derive(Clone, Copy, Debug, Default)]
struct PressureRow {
    ees: f64,
    vd: f64,
    active: f64,
    elastance: f64,
    v0: f64,
    fixed: f64,
}

impl PressureRow {
    /// The reduced form of a compartment law, if it has one.
    fn of(law: &CompartmentLaw) -> Option<PressureRow> {
        let row = |ees, vd, active, elastance, v0, fixed| PressureRow { ees, vd, active, elastance, v0, fixed };
        Some(match law {
            CompartmentLaw::Linear(c) => row(0.0, 0.0, 0.0, 1.0 / c.compliance, c.unstressed_volume, 0.0),
            CompartmentLaw::Chamber(c) => match c.edpvr {
                Edpvr::Linear { eed, v0 } => row(c.ees, c.vd, 1.0, eed, v0, 0.0),
                Edpvr::Exponential { .. } => return None,
            },
            CompartmentLaw::Boundary(b) => row(0.0, 0.0, 0.0, 0.0, 0.0, b.pressure),
            CompartmentLaw::Exponential(_) | CompartmentLaw::Arctan(_) => return None,
        })
    }

    /// P(V, e) \[mmHg\].
    #[inline(always)]
    fn pressure(&self, volume: f64, e: f64) -> f64 {
        e * self.ees * (volume - self.vd) + (1.0 - e * self.active) * (self.elastance * (volume - self.v0)) + self.fixed
    }
}

/// The pressure path of a model with couplings or external pressures (the
/// Smith models), in the order of [`Network::compute_pressures`]: the
/// own-law compartments as [`PressureRow`]s, then the couplings (septa
/// first), then each external pressure added to its compartments — the
/// network's operations on laws copied out of it, so a step makes no
/// `match` on compartment laws and follows no `Vec` of members per law.
/// (Linear laws use E = 1/C, as [`Kernel::pressures`] does.) The septum's
/// warm start stays in the network, which every other path reads too.
#[derive(Clone, Debug)]
struct CoupledPressures {
    /// Own-law linear vessels: (compartment, E = 1/C, V0), P = E·(V − V0).
    vessels: Vec<(u32, f64, f64)>,
    /// The other own-law compartments.
    own: Vec<(u32, PressureRow)>,
    couplings: Vec<ReducedCoupling>,
    /// (compartment, P_ext), one entry per group member, in the network's order.
    external: Vec<(u32, f64)>,
}

/// A coupling as [`CoupledPressures`] evaluates it.
#[derive(Clone, Debug)]
enum ReducedCoupling {
    Septum {
        /// Position in [`Network::coupling_parts`] (for its warm start).
        position: usize,
        left: u32,
        right: u32,
        septum: SeptalCoupling,
        left_wall: ElastanceChamber,
        right_wall: ElastanceChamber,
    },
    Pericardium {
        members: Vec<u32>,
        sac: Pericardium,
        /// P_ext passed on (0 if none).
        external: f64,
    },
}

impl CoupledPressures {
    /// The reduced form, if every own law has one and every septum joins two chambers.
    fn build(network: &Network) -> Option<CoupledPressures> {
        let index = |i: usize| u32::try_from(i).ok();
        let laws = network.compartment_laws();
        let (mut vessels, mut own) = (Vec::new(), Vec::new());
        for &i in network.own_law_compartments() {
            match laws.get(i)? {
                CompartmentLaw::Linear(c) => vessels.push((index(i)?, 1.0 / c.compliance, c.unstressed_volume)),
                law => own.push((index(i)?, PressureRow::of(law)?)),
            }
        }
        let couplings = network
            .coupling_parts()
            .enumerate()
            .map(|(position, (law, members, external))| {
                Some(match law {
                    CouplingLaw::Septum(septum) => {
                        let (&a, &b) = (members.first()?, members.get(1)?);
                        let (CompartmentLaw::Chamber(l), CompartmentLaw::Chamber(r)) = (laws.get(a)?, laws.get(b)?)
                        else {
                            return None;
                        };
                        ReducedCoupling::Septum {
                            position,
                            left: index(a)?,
                            right: index(b)?,
                            septum: septum.clone(),
                            left_wall: l.clone(),
                            right_wall: r.clone(),
                        }
                    }
                    CouplingLaw::Pericardium(sac) => ReducedCoupling::Pericardium {
                        members: members.iter().map(|&i| index(i)).collect::<Option<_>>()?,
                        sac: sac.clone(),
                        external,
                    },
                })
            })
            .collect::<Option<Vec<_>>>()?;
        let external = network
            .external_groups()
            .iter()
            .flat_map(|(p, group)| group.iter().map(move |&i| Some((index(i)?, *p))))
            .collect::<Option<Vec<_>>>()?;
        Some(CoupledPressures { vessels, own, couplings, external })
    }

    /// Every pressure from the volumes at activation `e`.
    #[inline]
    fn compute(&self, network: &Network, volumes: &[f64], e: f64, pressures: &mut [f64]) {
        for &(i, elastance, v0) in &self.vessels {
            if let (Some(p), Some(&v)) = (pressures.get_mut(i as usize), volumes.get(i as usize)) {
                *p = elastance * (v - v0);
            }
        }
        for &(i, row) in &self.own {
            if let (Some(p), Some(&v)) = (pressures.get_mut(i as usize), volumes.get(i as usize)) {
                *p = row.pressure(v, e);
            }
        }
        for coupling in &self.couplings {
            match coupling {
                ReducedCoupling::Septum { position, left, right, septum, left_wall, right_wall } => {
                    let (l, r) = (*left as usize, *right as usize);
                    let (Some(&vl), Some(&vr), Some(cache)) =
                        (volumes.get(l), volumes.get(r), network.septum_cache(*position))
                    else {
                        continue;
                    };
                    let solution = cache.solve(septum, left_wall, right_wall, vl, vr, e);
                    if let Some(p) = pressures.get_mut(l) {
                        *p = solution.p_left;
                    }
                    if let Some(p) = pressures.get_mut(r) {
                        *p = solution.p_right;
                    }
                }
                ReducedCoupling::Pericardium { members, sac, external } => {
                    let enclosed: f64 = members.iter().filter_map(|&i| volumes.get(i as usize)).sum();
                    let peri = sac.pressure(enclosed) + external;
                    for &i in members {
                        if let Some(p) = pressures.get_mut(i as usize) {
                            *p += peri;
                        }
                    }
                }
            }
        }
        for &(i, x) in &self.external {
            if let Some(p) = pressures.get_mut(i as usize) {
                *p += x;
            }
        }
    }
}

/// A connection in hot-loop form. Every algebraic connection is
/// Q = G(ΔP)·ΔP with G = `g_forward` while ΔP > 0, else `g_back`:
///
/// | law | `g_forward` | `g_back` | `always_open` |
/// |---|---|---|---|
/// | resistor | 1/R | 1/R | true |
/// | valve | 1/R | 0 | false |
/// | leaky valve | 1/R | 1/(k·R) | false |
/// | other (element code) | 0 | 0 | true |
///
/// so one branch-free loop updates them all; the ends also drive
/// [`move_volumes`].
#[derive(Clone, Copy, Debug)]
struct Link {
    from: u32,
    to: u32,
    g_forward: f64,
    g_back: f64,
    always_open: bool,
}

/// A connection of a model with inertial connections, for [`mixed_flows`].
#[derive(Clone, Debug)]
enum MixedLink {
    /// An algebraic law (its `from`/`to` are the ends).
    Algebraic(Link),
    /// An inertial law with its ends, copied out of the network.
    Inertial { from: u32, to: u32, law: InertialLaw },
}

/// The inertial connection laws (those [`Link`] cannot reduce), with 1/L
/// kept so a step multiplies instead of dividing.
#[derive(Clone, Debug)]
enum InertialLaw {
    /// Q + δt·(ΔP − R·Q)·(1/L) ([`InertialResistor`]).
    Resistor { resistance: f64, inverse_inertance: f64 },
    /// [`InertialValve::competent_step`].
    Valve { resistance: f64, inverse_inertance: f64 },
    /// A leaking valve: the element's own step (rare).
    LeakyValve(InertialValve),
}

impl InertialLaw {
    fn of_resistor(c: &InertialResistor) -> Self {
        InertialLaw::Resistor { resistance: c.resistance, inverse_inertance: 1.0 / c.inertance }
    }

    fn of_valve(c: &InertialValve) -> Self {
        if c.leaks() {
            InertialLaw::LeakyValve(c.clone())
        } else {
            InertialLaw::Valve { resistance: c.resistance, inverse_inertance: 1.0 / c.inertance }
        }
    }
}

impl Kernel {
    #[inline]
    fn prepare(&mut self, network: &Network) -> &mut Kernel {
        if !self.built
            || self.links.len() != network.connection_count()
            || self.compartments != network.compartment_count()
        {
            self.build(network);
        }
        self
    }

    /// e(t_b) of the network's driver.
    #[inline]
    fn activation(&mut self, network: &Network, time_in_beat: f64, period_s: f64) -> f64 {
        activation(&mut self.gaussian, network, time_in_beat, period_s)
    }

    #[cold]
    fn build(&mut self, network: &Network) {
        // Models have a handful of elements; an index past u32 (never) would
        // saturate and fail the hot loops' bounds checks rather than alias.
        let index = |i: usize| u32::try_from(i).unwrap_or(u32::MAX);
        self.compartments = network.compartment_count();
        self.element = network.needs_element_path();
        let coupled = network.has_coupled_pressures();
        self.pressures = if coupled {
            None
        } else {
            network.compartment_laws().iter().map(PressureRow::of).collect::<Option<Vec<_>>>()
        };
        self.coupled = if coupled { CoupledPressures::build(network) } else { None };
        self.gaussian = match &network.netlist().driver {
            DriverShape::Gaussian { terms, timing } if !terms.is_empty() => {
                Some(GaussianCache::new(terms.iter().map(|t| (t.a, t.b, t.c)).collect(), *timing))
            }
            _ => None,
        };
        let mut inertial = Vec::new();
        self.links = network
            .connection_laws()
            .iter()
            .zip(network.connection_from().iter().zip(network.connection_to()))
            .enumerate()
            .map(|(j, (law, (&from, &to)))| {
                let (g_forward, g_back, always_open) = match law {
                    ConnectionLaw::Resistor(c) => (1.0 / c.resistance, 1.0 / c.resistance, true),
                    // Junction branches take the element path (needs_element_path).
                    ConnectionLaw::Junction(c) => (1.0 / c.resistance, 0.0, false),
                    ConnectionLaw::Valve(c) => (1.0 / c.resistance, 0.0, false),
                    ConnectionLaw::LeakyValve(c) => {
                        (1.0 / c.resistance, 1.0 / (c.backflow_factor * c.resistance), false)
                    }
                    ConnectionLaw::InertialResistor(c) => {
                        inertial.push((j, InertialLaw::of_resistor(c)));
                        (0.0, 0.0, true)
                    }
                    ConnectionLaw::InertialValve(c) => {
                        inertial.push((j, InertialLaw::of_valve(c)));
                        (0.0, 0.0, true)
                    }
                };
                Link { from: index(from), to: index(to), g_forward, g_back, always_open }
            })
            .collect();
        self.mixed = if inertial.is_empty() {
            Vec::new()
        } else {
            let mut inertial = inertial.into_iter().peekable();
            let links = self.links.iter().enumerate();
            links
                .map(|(j, &link)| match inertial.next_if(|(at, _)| *at == j) {
                    Some((_, law)) => MixedLink::Inertial { from: link.from, to: link.to, law },
                    None => MixedLink::Algebraic(link),
                })
                .collect()
        };
        self.fixed =
            if self.mixed.is_empty() && !self.element { FixedKernel::build(network, &self.links) } else { None };
        self.coupled_fixed = match &self.coupled {
            Some(c) if !self.element => CoupledKernel::build(network, c, &self.links, &self.mixed).map(Box::new),
            _ => None,
        };
        self.built = true;
    }

    /// Every pressure from the volumes at activation `e`.
    #[inline(always)]
    fn compute_pressures(&self, network: &Network, volumes: &[f64], e: f64, pressures: &mut [f64]) {
        let Some(c) = &self.pressures else {
            match &self.coupled {
                Some(coupled) => coupled.compute(network, volumes, e, pressures),
                None => element_pressures(network, volumes, e, pressures),
            }
            return;
        };
        for ((p, &v), c) in pressures.iter_mut().zip(volumes).zip(c) {
            *p = c.pressure(v, e);
        }
    }
}

/// e(t_b) of the network's driver, through the Gaussian cache if it has one.
#[inline]
fn activation(gaussian: &mut Option<GaussianCache>, network: &Network, time_in_beat: f64, period_s: f64) -> f64 {
    let e = match gaussian {
        Some(g) => g.activation(time_in_beat, period_s),
        None => network.activation(time_in_beat, period_s),
    };
    debug_assert!(e.to_bits() == network.activation(time_in_beat, period_s).to_bits() || e.is_nan());
    e
}

/// [`Kernel::compute_pressures`] for models without a reduced form, kept out
/// of line so the hot path stays small.
#[inline(never)]
fn element_pressures(network: &Network, volumes: &[f64], e: f64, pressures: &mut [f64]) {
    network.compute_pressures(volumes, e, pressures);
}

/// Shared by the two explicit schemes: advance the beat clock and activation.
#[inline(always)]
fn advance_clock(network: &Network, kernel: &mut Kernel, state: &mut State, dt: f64) -> StepReport {
    let heart_rate = network.heart_rate_bpm();
    let dphase = kernel.phase_step.get(dt, heart_rate);
    let fired = state.clock.advance_with(dt, dphase, heart_rate);
    state.time += dt;
    state.activation = kernel.activation(network, state.clock.time_in_beat, state.clock.beat_period);
    StepReport { dt, beat_started: fired.is_some(), beat_fraction: fired.unwrap_or(1.0) }
}

/// One explicit step of a model with Voigt chambers or controllers, on the
/// element code (the laws read from the network, which a controller changes
/// between steps): the same scheme as [`gauss_seidel::step`] /
/// [`jacobi::step`]. A Voigt outflow's flow comes from its chamber's P_max
/// ([`Network::compute_pressures_and_outflows`]; Jacobi: from the old
/// volumes, before they move).
#[inline(never)]
fn element_step<const JACOBI: bool>(network: &Network, kernel: &mut Kernel, state: &mut State, dt: f64) -> StepReport {
    if JACOBI {
        let mut outflows = std::mem::take(&mut kernel.voigt_scratch);
        network.voigt_outflows_at(&state.volumes, state.activation, &state.pressures, &mut outflows);
        move_volumes(kernel, state, dt);
        network.element_flows(&state.pressures, &mut state.flows, &mut state.open, dt);
        for &(j, q, open) in &outflows {
            state.flows[j] = q;
            state.open[j] = open;
        }
        kernel.voigt_scratch = outflows;
        let report = advance_clock(network, kernel, state, dt);
        network.compute_pressures(&state.volumes, state.activation, &mut state.pressures);
        report
    } else {
        let report = advance_clock(network, kernel, state, dt);
        move_volumes(kernel, state, dt);
        let State { volumes, pressures, flows, open, activation, .. } = state;
        network.compute_pressures_and_outflows(volumes, *activation, pressures, flows, open);
        network.element_flows(pressures, flows, open, dt);
        report
    }
}

/// Shared by the two explicit schemes: V⁽ⁿ⁺¹⁾ = V⁽ⁿ⁾ + δt·(Q_in − Q_out),
/// connection by connection in connection order.
#[inline(always)]
fn move_volumes(kernel: &Kernel, state: &mut State, dt: f64) {
    let volumes = &mut state.volumes[..];
    for (&q, link) in state.flows.iter().zip(&kernel.links) {
        let moved = dt * q;
        volumes[link.from as usize] -= moved;
        volumes[link.to as usize] += moved;
    }
}

/// Shared by the two explicit schemes: each connection's new flow from the
/// pressures currently in `state.pressures`.
#[inline(always)]
fn update_flows(_network: &Network, kernel: &mut Kernel, state: &mut State, dt: f64) {
    if !kernel.mixed.is_empty() {
        mixed_flows(kernel, state, dt);
        return;
    }
    let n = kernel.links.len();
    assert!(state.flows.len() == n && state.open.len() == n, "state does not match the model");
    let pressures = &state.pressures[..];
    for ((q, open), link) in state.flows.iter_mut().zip(state.open.iter_mut()).zip(&kernel.links) {
        *q = algebraic_flow(link, pressures, open);
    }
}

/// The flow of an algebraic connection (and its mode) from the pressures.
#[inline(always)]
fn algebraic_flow(link: &Link, pressures: &[f64], open: &mut bool) -> f64 {
    let drop = pressures[link.from as usize] - pressures[link.to as usize];
    let forward = drop > 0.0;
    *open = forward | link.always_open;
    let g = if forward { link.g_forward } else { link.g_back };
    // + 0.0 turns the −0 of a closed valve (0·ΔP, ΔP < 0) into the +0 the
    // valve law gives; it leaves every other value unchanged.
    g * drop + 0.0
}

/// [`update_flows`] for a model with inertial connections, connection by
/// connection: the algebraic ones as there, the inertial ones each from its
/// own old flow and mode — the arithmetic of [`ConnectionLaw::explicit_step`]
/// on the laws copied into `kernel.mixed` (with 1/L precomputed).
#[inline(never)]
fn mixed_flows(kernel: &Kernel, state: &mut State, dt: f64) {
    let n = kernel.mixed.len();
    assert!(state.flows.len() == n && state.open.len() == n, "state does not match the model");
    let pressures = &state.pressures[..];
    for ((q, open), link) in state.flows.iter_mut().zip(state.open.iter_mut()).zip(&kernel.mixed) {
        *q = match link {
            MixedLink::Algebraic(link) => algebraic_flow(link, pressures, open),
            MixedLink::Inertial { from, to, law } => {
                let drop = pressures[*from as usize] - pressures[*to as usize];
                match law {
                    &InertialLaw::Valve { resistance, inverse_inertance } => {
                        InertialValve::competent_step(resistance, inverse_inertance, drop, *q, open, dt)
                    }
                    &InertialLaw::Resistor { resistance, inverse_inertance } => {
                        *q + dt * ((drop - resistance * *q) * inverse_inertance)
                    }
                    InertialLaw::LeakyValve(c) => c.step(drop, *q, open, dt),
                }
            }
        };
    }
}

/// Largest compartment and connection count the batch kernel takes.
pub const LANES: usize = 8;

/// The batch kernel's form of a reducible model of at most [`LANES`]
/// compartments and connections (no couplings, no external pressures, no
/// inertial connections, no exponential laws): each compartment kind in its
/// own list, so a step evaluates only the terms its law has,
///
/// ```text
/// chamber  P = (e·Ees)·(V − Vd) + (1 − e)·(Eed·(V − V0))
/// vessel   P = E·(V − V0)
/// boundary P = P_fixed                       (constant: set once per run)
/// ```
///
/// — the [`PressureRow`] formula with its zero terms left out, which are
/// exact, so the values are the same. Indices are `u8` masked with
/// `LANES − 1` into fixed-size arrays, so the hot loop has no bounds checks.
#[derive(Clone, Copy, Debug, Default)]
struct FixedKernel {
    compartments: usize,
    connections: usize,
    chambers: usize,
    chamber_at: [u8; LANES],
    chamber_ees: [f64; LANES],
    chamber_vd: [f64; LANES],
    chamber_eed: [f64; LANES],
    chamber_v0: [f64; LANES],
    vessels: usize,
    vessel_at: [u8; LANES],
    vessel_elastance: [f64; LANES],
    vessel_v0: [f64; LANES],
    boundaries: usize,
    boundary_at: [u8; LANES],
    boundary_pressure: [f64; LANES],
    from: [u8; LANES],
    to: [u8; LANES],
    g_forward: [f64; LANES],
    g_back: [f64; LANES],
    always_open: [bool; LANES],
    /// No backflow (`g_back` = 0): an ideal valve.
    ideal_valve: [bool; LANES],
}

impl FixedKernel {
    /// The batch form, if the model has one (see the type's doc).
    fn build(network: &Network, links: &[Link]) -> Option<FixedKernel> {
        let n = network.compartment_count();
        if n > LANES || links.len() > LANES || network.has_coupled_pressures() {
            return None;
        }
        let mut k = FixedKernel { compartments: n, connections: links.len(), ..FixedKernel::default() };
        for (i, law) in network.compartment_laws().iter().enumerate() {
            let at = u8::try_from(i).ok()?;
            match law {
                CompartmentLaw::Linear(c) => {
                    let s = k.vessels;
                    k.vessel_at[s] = at;
                    k.vessel_elastance[s] = 1.0 / c.compliance;
                    k.vessel_v0[s] = c.unstressed_volume;
                    k.vessels += 1;
                }
                CompartmentLaw::Chamber(c) => {
                    let Edpvr::Linear { eed, v0 } = c.edpvr else { return None };
                    let s = k.chambers;
                    k.chamber_at[s] = at;
                    k.chamber_ees[s] = c.ees;
                    k.chamber_vd[s] = c.vd;
                    k.chamber_eed[s] = eed;
                    k.chamber_v0[s] = v0;
                    k.chambers += 1;
                }
                CompartmentLaw::Boundary(b) => {
                    let s = k.boundaries;
                    k.boundary_at[s] = at;
                    k.boundary_pressure[s] = b.pressure;
                    k.boundaries += 1;
                }
                CompartmentLaw::Exponential(_) | CompartmentLaw::Arctan(_) => return None,
            }
        }
        for (j, link) in links.iter().enumerate() {
            k.from[j] = u8::try_from(link.from).ok()?;
            k.to[j] = u8::try_from(link.to).ok()?;
            k.g_forward[j] = link.g_forward;
            k.g_back[j] = link.g_back;
            k.always_open[j] = link.always_open;
            k.ideal_valve[j] = link.g_back == 0.0;
        }
        Some(k)
    }
}

/// Masks an index into the batch kernel's arrays (a no-op for valid indices).
#[inline(always)]
fn lane(i: u8) -> usize {
    usize::from(i) & (LANES - 1)
}

/// `steps` Gauss–Seidel (`JACOBI = false`) or Jacobi steps of a model with
/// `L` connections, `NC` chambers and `NV` vessels (0: any number, counted
/// at run time; otherwise the loops are unrolled without exit tests) on local copies
/// of the state: the same operations in the same order as
/// [`gauss_seidel::step`] / [`jacobi::step`], so the same numbers. Two
/// things are done once at the end instead of every step, with the same
/// result: the Gauss–Seidel valve modes (a function of the last pressures
/// only) and the `+ 0.0` that turns a closed valve's −0 flow into +0 (a −0
/// flow moves no volume either way). Returns the report and, if a beat
/// started in the last step, the fraction of that step at which it did.
///
/// With `RECORD`, each step's numbers (what the state would hold after it)
/// are appended to `rows`, and the run stops after the first step that
/// starts a beat (the report's `time` is then that of the steps taken).
#[inline(never)]
fn run_fixed<const JACOBI: bool, const RECORD: bool, const L: usize, const NC: usize, const NV: usize>(
    network: &Network,
    f: &FixedKernel,
    caches: (&mut PhaseStepCache, &mut Option<GaussianCache>),
    state: &mut State,
    dt: f64,
    steps: u64,
    rows: &mut Vec<StepRow>,
) -> (RunReport, Option<f64>) {
    // The dispatcher checked that the state's lengths are the model's.
    let n = if NC == 0 { f.compartments.min(LANES) } else { (NC + NV).min(LANES) };
    let m = if L == 0 { f.connections.min(LANES) } else { L.min(LANES) };
    let mut report = RunReport::default();
    if steps == 0 {
        return (report, None);
    }
    let mut v = [0.0; LANES];
    let mut p = [0.0; LANES];
    let mut q = [0.0; LANES];
    let mut open = [true; LANES];
    v[..n].copy_from_slice(&state.volumes[..n]);
    if JACOBI {
        // Gauss–Seidel recomputes every pressure before using one.
        p[..n].copy_from_slice(&state.pressures[..n]);
    }
    q[..m].copy_from_slice(&state.flows[..m]);
    for b in 0..f.boundaries.min(LANES) {
        p[lane(f.boundary_at[b])] = f.boundary_pressure[b];
    }
    let chambers = if NC == 0 { f.chambers.min(LANES) } else { NC.min(LANES) };
    let vessels = if NV == 0 { f.vessels.min(LANES) } else { NV.min(LANES) };
    let heart_rate = network.heart_rate_bpm();
    let (phase_step, gaussian) = caches;
    let dphase = phase_step.get(dt, heart_rate);
    let mut clock = state.clock;
    let mut time = state.time;
    let mut e = state.activation;
    let mut fired = None;
    // A one-term Gaussian (the usual driver) evaluated from local copies of
    // its scaled terms, written back after the loop.
    let mut single = gaussian.as_ref().filter(|g| g.more.is_empty()).map(SingleGaussian::new);
    if !JACOBI {
        // Gauss–Seidel: the volume update of step k + 1 (from the flows of
        // step k, connection by connection) is fused into step k's flow loop
        // below; the first one uses the state's flows. The beat clock moves
        // no volume, so the order of operations on every number is kept.
        move_fixed(f, m, dt, &q, &mut v);
    }
    // `fuse`: Gauss–Seidel with the next step's volume update fused into
    // the flow loop (every step but the last).
    let mut taken = 0;
    for step in 0..steps {
        fired = clock.advance_with(dt, dphase, heart_rate);
        // Recording stops after a beat's first step: no next step to fuse.
        let fuse = !JACOBI && step + 1 < steps && !(RECORD && fired.is_some());
        time += dt;
        e = match single.as_mut() {
            Some(g) => g.activation(clock.time_in_beat, clock.beat_period),
            None => activation(gaussian, network, clock.time_in_beat, clock.beat_period),
        };
        if JACOBI {
            move_fixed(f, m, dt, &q, &mut v);
            // Flows from the old pressures, then the new pressures.
            flows_fixed::<true>(f, m, &p, &mut q, &mut open);
        }
        let relaxed = 1.0 - e;
        for c in 0..chambers {
            let at = lane(f.chamber_at[c]);
            let vol = v[at];
            p[at] =
                e * f.chamber_ees[c] * (vol - f.chamber_vd[c]) + relaxed * (f.chamber_eed[c] * (vol - f.chamber_v0[c]));
        }
        for c in 0..vessels {
            let at = lane(f.vessel_at[c]);
            p[at] = f.vessel_elastance[c] * (v[at] - f.vessel_v0[c]);
        }
        let mut row = StepRow::default();
        if RECORD && !JACOBI {
            // Gauss–Seidel: the fused flow loop moves the next step's volumes.
            row.volumes = v;
        }
        if !JACOBI {
            if fuse {
                flows_and_move_fixed(f, m, dt, &p, &mut q, &mut v);
            } else {
                flows_fixed::<false>(f, m, &p, &mut q, &mut open);
            }
        }
        taken += 1;
        if RECORD {
            if JACOBI {
                row.volumes = v;
                row.open = open;
            } else {
                for j in 0..m {
                    row.open[j] = p[lane(f.from[j])] - p[lane(f.to[j])] > 0.0 || f.always_open[j];
                }
            }
            row.pressures = p;
            for (x, &y) in row.flows.iter_mut().zip(&q) {
                *x = y + 0.0;
            }
            row.time = time;
            row.activation = e;
            rows.push(row);
            if fired.is_some() {
                break;
            }
        }
    }
    if let (Some(local), Some(g)) = (single, gaussian.as_mut()) {
        local.write_back(g);
    }
    report.beats_started = clock.beats.wrapping_sub(state.clock.beats);
    if !JACOBI {
        for j in 0..m {
            open[j] = p[lane(f.from[j])] - p[lane(f.to[j])] > 0.0 || f.always_open[j];
        }
    }
    state.clock = clock;
    state.time = time;
    state.activation = e;
    state.volumes[..n].copy_from_slice(&v[..n]);
    state.pressures[..n].copy_from_slice(&p[..n]);
    for (x, &y) in state.flows[..m].iter_mut().zip(&q[..m]) {
        *x = y + 0.0;
    }
    state.open[..m].copy_from_slice(&open[..m]);
    report.time = taken as f64 * dt;
    (report, fired)
}

/// The batch kernel's [`move_volumes`].
#[inline(always)]
fn move_fixed(f: &FixedKernel, m: usize, dt: f64, q: &[f64; LANES], v: &mut [f64; LANES]) {
    for j in 0..m.min(LANES) {
        let moved = dt * q[j];
        v[lane(f.from[j])] -= moved;
        v[lane(f.to[j])] += moved;
    }
}

/// [`flows_fixed`] (without the modes) fused with the next step's
/// [`move_fixed`]: each connection's new flow, then the volume it moves.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // `j` indexes six parallel arrays
fn flows_and_move_fixed(
    f: &FixedKernel,
    m: usize,
    dt: f64,
    p: &[f64; LANES],
    q: &mut [f64; LANES],
    v: &mut [f64; LANES],
) {
    for j in 0..m.min(LANES) {
        let (from, to) = (lane(f.from[j]), lane(f.to[j]));
        let drop = p[from] - p[to];
        let flow = if drop > 0.0 {
            f.g_forward[j] * drop
        } else if !f.ideal_valve[j] {
            backward_flow(f.g_back[j], drop)
        } else {
            // A shut ideal valve: its ±0 flow would move ±0 ml, which leaves
            // every volume as it is — skip it (a branch that changes only
            // when the valve does, so it is predicted).
            q[j] = 0.0;
            continue;
        };
        q[j] = flow;
        let moved = dt * flow;
        v[from] -= moved;
        v[to] += moved;
    }
}

/// g·ΔP for a connection with backflow (a leaky valve, a resistor with ΔP ≤ 0):
/// rare, and kept out of line so the forward case stays a single multiply
/// (inlined, LLVM merges the two cases into a select and a multiply).
#[cold]
#[inline(never)]
fn backward_flow(g: f64, drop: f64) -> f64 {
    g * drop
}

/// The batch kernel's [`update_flows`] (the valve modes only if `MODES`).
#[inline(always)]
fn flows_fixed<const MODES: bool>(
    f: &FixedKernel,
    m: usize,
    p: &[f64; LANES],
    q: &mut [f64; LANES],
    open: &mut [bool; LANES],
) {
    for j in 0..m.min(LANES) {
        let drop = p[lane(f.from[j])] - p[lane(f.to[j])];
        let forward = drop > 0.0;
        if MODES {
            open[j] = forward | f.always_open[j];
        }
        let g = if forward { f.g_forward[j] } else { f.g_back[j] };
        q[j] = g * drop;
    }
}

/// A connection of [`CoupledKernel`]: what its flow update is.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
enum CoupledFlow {
    /// Q = G(ΔP)·ΔP ([`algebraic_flow`]).
    #[default]
    Algebraic,
    /// [`InertialValve::competent_step`] with (R, 1/L).
    Valve,
    /// Q + δt·(ΔP − R·Q)·(1/L).
    Resistor,
    /// A leaking inertial valve: the element's own step (`Kernel::mixed`).
    Leaky,
}

/// The batch form of a coupled model (Smith's: a septum, a pericardium, a
/// thoracic pressure, inertial valves) of at most [`LANES`] compartments and
/// connections: [`CoupledPressures`] and [`mixed_flows`] on fixed-size
/// arrays with `u8` indices masked into them, so [`run_coupled`] keeps the
/// state in locals. The same laws and the same operations in the same order
/// as the step-by-step kernel ([`gauss_seidel::step`] on [`CoupledPressures`]
/// and [`mixed_flows`]), so the same numbers; the septum's warm start is kept
/// in locals ([`WarmStart`](super::elements::WarmStart)) and written back to the network after the run.
#[derive(Clone, Debug)]
struct CoupledKernel {
    compartments: usize,
    connections: usize,
    vessels: usize,
    vessel_at: [u8; LANES],
    vessel_elastance: [f64; LANES],
    vessel_v0: [f64; LANES],
    own: usize,
    own_at: [u8; LANES],
    own_row: [PressureRow; LANES],
    /// The septum: (its position in [`Network::coupling_parts`], left, right, laws).
    septum: Option<(usize, u8, u8, SeptalCoupling, ElastanceChamber, ElastanceChamber)>,
    /// The pericardium: (members, member count, sac, P_ext passed on).
    pericardium: Option<([u8; LANES], usize, Pericardium, f64)>,
    externals: usize,
    external_at: [u8; LANES],
    external_pressure: [f64; LANES],
    from: [u8; LANES],
    to: [u8; LANES],
    kind: [CoupledFlow; LANES],
    /// Algebraic connections: [`Link`]'s conductances and mode.
    g_forward: [f64; LANES],
    g_back: [f64; LANES],
    always_open: [bool; LANES],
    /// Inertial connections: R and 1/L.
    resistance: [f64; LANES],
    inverse_inertance: [f64; LANES],
    /// Leaking inertial valves, by connection (`None` elsewhere).
    leaky: Vec<Option<InertialValve>>,
}

impl CoupledKernel {
    /// The batch form, if the model fits it (see the type's doc): at most
    /// [`LANES`] compartments and connections, at most one septum, then at
    /// most one pericardium (the order [`CoupledPressures`] evaluates them in).
    fn build(network: &Network, c: &CoupledPressures, links: &[Link], mixed: &[MixedLink]) -> Option<CoupledKernel> {
        let (n, m) = (network.compartment_count(), network.connection_count());
        if n > LANES || m > LANES || links.len() != m || (!mixed.is_empty() && mixed.len() != m) {
            return None;
        }
        let at = |i: u32| u8::try_from(i).ok().filter(|&i| usize::from(i) < n);
        let mut k = CoupledKernel {
            compartments: n,
            connections: m,
            vessels: c.vessels.len(),
            vessel_at: [0; LANES],
            vessel_elastance: [0.0; LANES],
            vessel_v0: [0.0; LANES],
            own: c.own.len(),
            own_at: [0; LANES],
            own_row: [PressureRow::default(); LANES],
            septum: None,
            pericardium: None,
            externals: c.external.len(),
            external_at: [0; LANES],
            external_pressure: [0.0; LANES],
            from: [0; LANES],
            to: [0; LANES],
            kind: [CoupledFlow::Algebraic; LANES],
            g_forward: [0.0; LANES],
            g_back: [0.0; LANES],
            always_open: [false; LANES],
            resistance: [0.0; LANES],
            inverse_inertance: [0.0; LANES],
            leaky: vec![None; m],
        };
        if k.vessels > LANES || k.own > LANES || k.externals > LANES {
            return None;
        }
        for (s, &(i, elastance, v0)) in c.vessels.iter().enumerate() {
            (k.vessel_at[s], k.vessel_elastance[s], k.vessel_v0[s]) = (at(i)?, elastance, v0);
        }
        for (s, &(i, row)) in c.own.iter().enumerate() {
            (k.own_at[s], k.own_row[s]) = (at(i)?, row);
        }
        for coupling in &c.couplings {
            match coupling {
                ReducedCoupling::Septum { position, left, right, septum, left_wall, right_wall } => {
                    // One septum, evaluated before any pericardium.
                    if k.septum.is_some() || k.pericardium.is_some() {
                        return None;
                    }
                    network.septum_cache(*position)?;
                    let walls = (septum.clone(), left_wall.clone(), right_wall.clone());
                    k.septum = Some((*position, at(*left)?, at(*right)?, walls.0, walls.1, walls.2));
                }
                ReducedCoupling::Pericardium { members, sac, external } => {
                    if k.pericardium.is_some() || members.len() > LANES {
                        return None;
                    }
                    let mut at_members = [0; LANES];
                    for (slot, &i) in at_members.iter_mut().zip(members) {
                        *slot = at(i)?;
                    }
                    k.pericardium = Some((at_members, members.len(), sac.clone(), *external));
                }
            }
        }
        for (s, &(i, x)) in c.external.iter().enumerate() {
            (k.external_at[s], k.external_pressure[s]) = (at(i)?, x);
        }
        for (j, link) in links.iter().enumerate() {
            (k.from[j], k.to[j]) = (at(link.from)?, at(link.to)?);
            (k.g_forward[j], k.g_back[j], k.always_open[j]) = (link.g_forward, link.g_back, link.always_open);
            let Some(MixedLink::Inertial { law, .. }) = mixed.get(j) else { continue };
            match law {
                &InertialLaw::Valve { resistance, inverse_inertance } => {
                    k.kind[j] = CoupledFlow::Valve;
                    (k.resistance[j], k.inverse_inertance[j]) = (resistance, inverse_inertance);
                }
                &InertialLaw::Resistor { resistance, inverse_inertance } => {
                    k.kind[j] = CoupledFlow::Resistor;
                    (k.resistance[j], k.inverse_inertance[j]) = (resistance, inverse_inertance);
                }
                InertialLaw::LeakyValve(valve) => {
                    k.kind[j] = CoupledFlow::Leaky;
                    *k.leaky.get_mut(j)? = Some(valve.clone());
                }
            }
        }
        Some(k)
    }
}

/// `steps` Gauss–Seidel steps of a coupled model on local copies of the
/// state ([`CoupledKernel`]): per step the beat clock and activation, the
/// volumes moved connection by connection, the pressures in the order of
/// [`CoupledPressures::compute`] (vessels, other own laws, the septum's
/// solve, the pericardium, the external pressures) and the flows in that of
/// [`mixed_flows`] — the operations of [`gauss_seidel::step`], so the same
/// numbers. With `RECORD`, each step's numbers are appended to `rows` (with
/// the septum's volume and the pericardial pressure the step computed,
/// what [`Network::coupling_readout`] reads after it) and the run stops after
/// the first step that starts a beat.
#[inline(never)]
fn run_coupled<const RECORD: bool>(
    network: &Network,
    k: &CoupledKernel,
    caches: (&mut PhaseStepCache, &mut Option<GaussianCache>),
    state: &mut State,
    dt: f64,
    steps: u64,
    rows: &mut Vec<StepRow>,
) -> (RunReport, Option<f64>) {
    let (n, m) = (k.compartments.min(LANES), k.connections.min(LANES));
    let mut report = RunReport::default();
    let cache = k.septum.as_ref().and_then(|s| network.septum_cache(s.0));
    if steps == 0 || (k.septum.is_some() && cache.is_none()) {
        return (report, None);
    }
    let mut warm = cache.map(|c| c.load());
    let mut v = [0.0; LANES];
    let mut p = [0.0; LANES];
    let mut q = [0.0; LANES];
    let mut open = [true; LANES];
    v[..n].copy_from_slice(&state.volumes[..n]);
    p[..n].copy_from_slice(&state.pressures[..n]);
    q[..m].copy_from_slice(&state.flows[..m]);
    open[..m].copy_from_slice(&state.open[..m]);
    let heart_rate = network.heart_rate_bpm();
    let (phase_step, gaussian) = caches;
    let dphase = phase_step.get(dt, heart_rate);
    let mut clock = state.clock;
    let mut time = state.time;
    let mut e = state.activation;
    let mut fired = None;
    let mut single = gaussian.as_ref().filter(|g| g.more.is_empty()).map(SingleGaussian::new);
    let mut taken = 0u64;
    for _ in 0..steps {
        fired = clock.advance_with(dt, dphase, heart_rate);
        time += dt;
        e = match single.as_mut() {
            Some(g) => g.activation(clock.time_in_beat, clock.beat_period),
            None => activation(gaussian, network, clock.time_in_beat, clock.beat_period),
        };
        for j in 0..m {
            let moved = dt * q[j];
            v[lane(k.from[j])] -= moved;
            v[lane(k.to[j])] += moved;
        }
        for c in 0..k.vessels.min(LANES) {
            let at = lane(k.vessel_at[c]);
            p[at] = k.vessel_elastance[c] * (v[at] - k.vessel_v0[c]);
        }
        for c in 0..k.own.min(LANES) {
            let at = lane(k.own_at[c]);
            p[at] = k.own_row[c].pressure(v[at], e);
        }
        let mut readout = CouplingReadout::default();
        if let (Some((_, left, right, septum, left_wall, right_wall)), Some(w)) = (&k.septum, warm.as_mut()) {
            let (l, r) = (lane(*left), lane(*right));
            let solution = w.solve(septum, left_wall, right_wall, v[l], v[r], e);
            p[l] = solution.p_left;
            p[r] = solution.p_right;
            readout.septum_volume = Some(solution.volume);
        }
        if let Some((members, count, sac, external)) = &k.pericardium {
            let members = &members[..(*count).min(LANES)];
            let enclosed: f64 = members.iter().map(|&i| v[lane(i)]).sum();
            let peri = sac.pressure(enclosed) + external;
            for &i in members {
                p[lane(i)] += peri;
            }
            readout.pericardial_pressure = Some(peri);
        }
        for c in 0..k.externals.min(LANES) {
            p[lane(k.external_at[c])] += k.external_pressure[c];
        }
        for j in 0..m {
            let drop = p[lane(k.from[j])] - p[lane(k.to[j])];
            q[j] = match k.kind[j] {
                CoupledFlow::Algebraic => {
                    let forward = drop > 0.0;
                    open[j] = forward | k.always_open[j];
                    let g = if forward { k.g_forward[j] } else { k.g_back[j] };
                    g * drop + 0.0
                }
                CoupledFlow::Valve => {
                    InertialValve::competent_step(k.resistance[j], k.inverse_inertance[j], drop, q[j], &mut open[j], dt)
                }
                CoupledFlow::Resistor => q[j] + dt * ((drop - k.resistance[j] * q[j]) * k.inverse_inertance[j]),
                CoupledFlow::Leaky => match k.leaky.get(j) {
                    Some(Some(valve)) => valve.step(drop, q[j], &mut open[j], dt),
                    _ => q[j],
                },
            };
        }
        taken += 1;
        if RECORD {
            rows.push(StepRow { volumes: v, pressures: p, flows: q, open, time, activation: e, coupling: readout });
            if fired.is_some() {
                break;
            }
        }
    }
    if let (Some(local), Some(g)) = (single, gaussian.as_mut()) {
        local.write_back(g);
    }
    if let (Some(w), Some(c)) = (warm, cache) {
        c.store(&w);
    }
    report.beats_started = clock.beats.wrapping_sub(state.clock.beats);
    state.clock = clock;
    state.time = time;
    state.activation = e;
    state.volumes[..n].copy_from_slice(&v[..n]);
    state.pressures[..n].copy_from_slice(&p[..n]);
    state.flows[..m].copy_from_slice(&q[..m]);
    state.open[..m].copy_from_slice(&open[..m]);
    report.time = taken as f64 * dt;
    (report, fired)
}

/// Runs [`run_coupled`] if the model has a [`CoupledKernel`] and the state
/// is the model's; `None` otherwise.
#[inline]
fn run_coupled_dispatch<const RECORD: bool>(
    network: &Network,
    kernel: &mut Kernel,
    state: &mut State,
    dt: f64,
    steps: u64,
    rows: &mut Vec<StepRow>,
) -> Option<(RunReport, Option<f64>)> {
    let Kernel { coupled_fixed: Some(k), phase_step, gaussian, .. } = kernel else { return None };
    let (n, m) = (k.compartments, k.connections);
    if state.volumes.len() != n || state.pressures.len() != n || state.flows.len() != m || state.open.len() != m {
        return None;
    }
    Some(run_coupled::<RECORD>(network, k, (phase_step, gaussian), state, dt, steps, rows))
}

/// Dispatches [`run_fixed`] on the model's shape.
/// `None` if the kernel has no batch form.
#[inline]
fn run_fixed_dispatch<const JACOBI: bool, const RECORD: bool>(
    network: &Network,
    kernel: &mut Kernel,
    state: &mut State,
    dt: f64,
    steps: u64,
    rows: &mut Vec<StepRow>,
) -> Option<(RunReport, Option<f64>)> {
    let Kernel { fixed: Some(f), phase_step, gaussian, .. } = kernel else { return None };
    let (n, m) = (f.compartments, f.connections);
    if state.volumes.len() != n || state.pressures.len() != n || state.flows.len() != m || state.open.len() != m {
        return None; // the general path reports the mismatch
    }
    let caches = (phase_step, gaussian);
    // Constant trip counts for the shapes of the shipped reducible models
    // (six: 6 connections, 2 chambers, 4 vessels; three: 3, 1, 2), counted
    // at run time for any other shape.
    Some(match (JACOBI, f.connections, f.chambers, f.vessels, f.boundaries) {
        (false, 6, 2, 4, 0) => run_fixed::<false, RECORD, 6, 2, 4>(network, f, caches, state, dt, steps, rows),
        (false, 3, 1, 2, 0) => run_fixed::<false, RECORD, 3, 1, 2>(network, f, caches, state, dt, steps, rows),
        _ => run_fixed::<JACOBI, RECORD, 0, 0, 0>(network, f, caches, state, dt, steps, rows),
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

    use super::*;
    use crate::sim::presets;

    /// Every number of two states, as bits (so −0 and +0 differ, NaN equals NaN).
    fn bits(state: &State) -> Vec<u64> {
        let mut out = vec![state.time.to_bits(), state.activation.to_bits(), state.clock.phase.to_bits()];
        out.extend([state.clock.time_in_beat.to_bits(), state.clock.beat_period.to_bits(), state.clock.beats]);
        out.extend(state.volumes.iter().chain(&state.pressures).chain(&state.flows).map(|x| x.to_bits()));
        out.extend(state.open.iter().map(|&o| u64::from(o)));
        out
    }

    fn one_step_batches_match(model: &str) {
        let network = Network::new(presets::model(model).unwrap()).unwrap();
        let network_b = network.clone();
        let (mut a, mut b) = (network.initial_state(), network_b.initial_state());
        let (mut ia, mut ib) = (Integrator::new(Scheme::GaussSeidel), Integrator::new(Scheme::GaussSeidel));
        for _ in 0..9000 {
            let ra = ia.step(&network, &mut a, 1e-4);
            ib.run(&network_b, &mut b, 1e-4, 1);
            assert_eq!(bits(&a), bits(&b), "{model}: one-step batch");
            if ra.beat_started {
                assert!(ra.beat_fraction > 0.0 && ra.beat_fraction <= 1.0);
            }
        }
    }

    /// One Gauss–Seidel step written with the element code only
    /// ([`Network::compute_pressures`], [`ConnectionLaw::explicit_step`]).
    fn element_step(network: &Network, state: &mut State, dt: f64) {
        let heart_rate = network.heart_rate_bpm();
        state.clock.advance_with(dt, BeatClock::phase_step(dt, heart_rate), heart_rate);
        state.time += dt;
        state.activation = network.activation(state.clock.time_in_beat, state.clock.beat_period);
        for j in 0..network.connection_count() {
            let moved = dt * state.flows[j];
            state.volumes[network.connection_from()[j]] -= moved;
            state.volumes[network.connection_to()[j]] += moved;
        }
        network.compute_pressures(&state.volumes, state.activation, &mut state.pressures);
        for (j, law) in network.connection_laws().iter().enumerate() {
            let drop = state.pressures[network.connection_from()[j]] - state.pressures[network.connection_to()[j]];
            state.flows[j] = law.explicit_step(drop, state.flows[j], &mut state.open[j], dt);
        }
    }

    /// The reduced kernel (couplings, external pressures, inertial
    /// connections with 1/L, leaking inertial valves) agrees with the element
    /// code to rounding over two beats, valve switches included.
    #[test]
    fn reduced_kernel_matches_the_element_code() {
        let leaky = |model: &str, valve: &str| {
            let mut netlist = presets::model(model).unwrap();
            let connection = netlist.connections.iter_mut().find(|c| c.name == valve).unwrap();
            let ConnectionLaw::InertialValve(v) = &mut connection.law else { panic!("{valve} is not inertial") };
            v.set_backflow_factor(30.0);
            netlist
        };
        let cases = [
            ("smith", presets::model("smith").unwrap()),
            ("smith-2004", presets::model("smith-2004").unwrap()),
            ("smith, leaking aortic valve", leaky("smith", "av")),
            ("single-inertia", presets::model("single-inertia").unwrap()),
            ("six", presets::model("six").unwrap()),
        ];
        for (name, netlist) in cases {
            let network = Network::new(netlist).unwrap();
            let reference_network = network.clone();
            let (mut state, mut reference) = (network.initial_state(), reference_network.initial_state());
            let mut integrator = Integrator::new(Scheme::GaussSeidel);
            let mut switches = 0;
            for step in 0..15_000 {
                let before = state.open.clone();
                integrator.step(&network, &mut state, 1e-4);
                element_step(&reference_network, &mut reference, 1e-4);
                switches += before.iter().zip(&state.open).filter(|(a, b)| a != b).count();
                assert_eq!(state.open, reference.open, "{name}: valve modes at step {step}");
                let pairs = state
                    .volumes
                    .iter()
                    .zip(&reference.volumes)
                    .chain(state.pressures.iter().zip(&reference.pressures));
                for (a, b) in pairs.chain(state.flows.iter().zip(&reference.flows)) {
                    assert!((a - b).abs() <= 1e-9 * (1.0 + b.abs()), "{name}: {a} vs {b} at step {step}");
                }
            }
            assert!(name == "single-inertia" || switches >= 8, "{name}: the run switches valves ({switches})");
        }
    }

    #[test]
    fn batch_run_matches_single_steps_bit_for_bit() {
        for model in ["single-passive", "single-active", "three", "six", "smith", "smith-2004"] {
            // Also one-step batches against single steps.
            one_step_batches_match(model);
            for scheme in [Scheme::GaussSeidel, Scheme::Jacobi] {
                // Two networks: Smith's septum keeps its warm start in the network.
                let mut network = Network::new(presets::model(model).unwrap()).unwrap();
                let mut network_b = network.clone();
                let (mut one, mut batch) = (network.initial_state(), network_b.initial_state());
                let (mut by_step, mut by_run) = (Integrator::new(scheme), Integrator::new(scheme));
                let mut beats = 0;
                // 2.3 beats in uneven chunks (across beat starts), then a heart-rate change.
                for (chunk, steps) in [1u64, 0, 7, 5000, 12345].into_iter().enumerate() {
                    if chunk == 4 {
                        network.set_param("heart_rate", 95.0, &mut one).unwrap();
                        network_b.set_param("heart_rate", 95.0, &mut batch).unwrap();
                        by_step.invalidate();
                        by_run.invalidate();
                    }
                    for _ in 0..steps {
                        // The general kernel path.
                        let kernel = by_step.kernel.prepare(&network);
                        let report = match scheme {
                            Scheme::Jacobi => jacobi::step(&network, kernel, &mut one, 1e-4),
                            _ => gauss_seidel::step(&network, kernel, &mut one, 1e-4),
                        };
                        beats += u64::from(report.beat_started);
                    }
                    let report = by_run.run(&network_b, &mut batch, 1e-4, steps);
                    assert_eq!(bits(&one), bits(&batch), "{model} {scheme:?} after chunk {chunk}");
                    assert_eq!(report.beats_started, batch.clock.beats - (beats - report.beats_started));
                }
                assert!(beats >= 2, "{model}: the run crosses beat starts ({beats})");
                let smith = model.starts_with("smith");
                let fixed = by_run.kernel.fixed.is_some();
                assert_eq!(fixed, !smith, "{model}: batch kernel used where it applies");
                let coupled = by_run.kernel.coupled_fixed.is_some();
                assert_eq!(coupled, smith, "{model}: coupled batch kernel used where it applies");
            }
        }
    }

    /// The coupled batch kernel's recorded rows ([`Integrator::run_recorded`])
    /// hold each single step's state and the couplings' read-out after it,
    /// bit for bit, and the septum's warm start ends where single steps leave
    /// it — on Smith's models and with a leaking inertial valve.
    #[test]
    fn coupled_rows_match_single_steps_bit_for_bit() {
        let mut leaky = presets::model("smith").unwrap();
        let av = leaky.connections.iter_mut().find(|c| c.name == "av").unwrap();
        let ConnectionLaw::InertialValve(v) = &mut av.law else { panic!("av is not inertial") };
        v.set_backflow_factor(30.0);
        let cases = [presets::model("smith").unwrap(), presets::model("smith-2004").unwrap(), leaky];
        for netlist in cases {
            let (network, network_b) = (Network::new(netlist.clone()).unwrap(), Network::new(netlist).unwrap());
            let (mut one, mut batch) = (network.initial_state(), network_b.initial_state());
            let (mut by_step, mut by_run) =
                (Integrator::new(Scheme::GaussSeidel), Integrator::new(Scheme::GaussSeidel));
            let mut rows = Vec::new();
            let mut beats = 0;
            while beats < 2 {
                let last = by_run.run_recorded(&network_b, &mut batch, 1e-4, 777, &mut rows).unwrap();
                assert!(!rows.is_empty() && rows.len() <= 777);
                for (k, row) in rows.iter().enumerate() {
                    let report = by_step.step(&network, &mut one, 1e-4);
                    assert_eq!(report.beat_started, k + 1 == rows.len() && last.beat_started);
                    let (n, m) = (one.volumes.len(), one.flows.len());
                    let same = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits());
                    assert!(same(&row.volumes[..n], &one.volumes) && same(&row.pressures[..n], &one.pressures));
                    assert!(same(&row.flows[..m], &one.flows) && row.open[..m] == one.open[..]);
                    assert_eq!(
                        (row.time.to_bits(), row.activation.to_bits()),
                        (one.time.to_bits(), one.activation.to_bits())
                    );
                    let readout = network.coupling_readout(&one.volumes, one.activation);
                    assert_eq!(format!("{:?}", row.coupling), format!("{readout:?}"), "read-out at row {k}");
                }
                assert_eq!(bits(&one), bits(&batch));
                let warm = |n: &Network| n.septum_cache(0).map(|c| format!("{:?}", c.load()));
                assert_eq!(warm(&network), warm(&network_b), "septum warm start");
                beats += u64::from(last.beat_started);
            }
        }
    }
}
