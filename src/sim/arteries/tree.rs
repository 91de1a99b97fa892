//! The 1D arterial tree: every vessel's grid, the scheme, and the boundary closures.
//!
//! Per vessel, x ∈ \[0, L\], area A(x,t), flow Q(x,t), u = Q/A [thesis 2.7/2.8]:
//! ```text
//! ∂A/∂t + ∂Q/∂x = 0
//! ∂Q/∂t + ∂(α Q²/A)/∂x + (A/ρ) ∂P/∂x = −K_R Q/A,     P = P(A; x) (tube_law.rs)
//! ```
//! **Interior nodes**: two-step (Richtmyer) Lax–Wendroff on a vertex grid, with the
//! pressure gradient differenced directly (P* on each edge from the node pressures), so
//! any rest state of uniform pressure stays at rest on tapered vessels too:
//! ```text
//! edge j+½:  A* = Ā − k(Q_{j+1} − Q_j),   k = Δt/(2Δx),  Ā, Q̄ the edge averages
//!            Q* = Q̄ − k(F_{j+1} − F_j) − k(Ā/ρ)(P_{j+1} − P_j) − (Δt/2) K_R Q̄/Ā,   F = αQ²/A
//!            P* = (P_j + P_{j+1})/2 + β_{j+½}(√A* − √Ā)
//! node j:    A' = A − (Δt/Δx)(Q*₊ − Q*₋)
//!            Q' = Q − (Δt/Δx)(F*₊ − F*₋) − (Δt/Δx)(Ã/ρ)(P*₊ − P*₋) − Δt K_R Q̃/Ã
//! ```
//! **Vessel ends**: the outgoing characteristic of the system written in (P, Q),
//! `P_t + Q_x/C_A = 0`, `Q_t + 2αu Q_x + (A/ρ − αu²C_A) P_x = −K_R Q/A + αu² ∂A/∂x|_P`,
//! eigenvalues λ± = αu ± √(c² + α(α−1)u²), traced back over one step from the end node
//! (foot by linear interpolation) gives a linear relation `Q_b = a + b P_b`
//! (b = C_A λ₊ > 0 at a start, C_A λ₋ < 0 at an end). Each boundary adds one closure:
//! * prescribed inflow Q_in(tⁿ⁺¹): P_b = (Q_in − a)/b; prescribed pressure: Q_b = a + b P_b;
//! * junction: Σ σ_k Q_k = 0 and equal total pressure P + ½ρu² (or static P), Newton;
//! * three-element Windkessel (Crank–Nicolson in the capacitor pressure P_c):
//!   `P_b − P_c = R₁ Q_b`, `C dP_c/dt = Q_b − (P_c − P_out)/R₂`, solved exactly (linear);
//! * absorbing: the incoming Riemann invariant keeps its rest value, Q = 4A(c − c_rest).
//!
//! One global Δt = 0.9 · min Δx/(1.3 c) over the nodes at the initial state (1.3: head-room
//! for c rising with pressure and for u), rounded down to a whole number of steps per
//! period of a periodic inflow. Every 50 steps the actual Courant number is checked; above
//! 0.95 the step fails and the last good state is kept.

use super::ArteryError;
use super::network::{Inflow, JunctionLaw, NetworkFile, Outlet, Topology};
use super::tube_law::{self, TubeLaw};
use crate::sim::units;

/// Courant number the time step aims at.
pub const CFL: f64 = 0.9;
/// Head-room factor on the initial wave speed.
pub const WAVE_SPEED_HEADROOM: f64 = 1.3;
/// Courant number above which a step is refused.
pub const MAX_COURANT: f64 = 0.95;
/// Steps between two Courant checks.
const COURANT_CHECK_STEPS: u64 = 50;
/// Largest number of vessel ends at one junction.
pub const MAX_JUNCTION_ENDS: usize = 8;
/// Newton iterations of a junction or an absorbing outlet.
const NEWTON_ITERATIONS: usize = 8;
/// Newton stops when the pressure correction is below this \[Pa\].
const NEWTON_TOLERANCE_PA: f64 = 1e-9;

/// A closure of the root's inlet: given the root's compatibility relation `Q = a + b P`
/// (SI) at the new time level, the root's (P \[Pa\], Q \[m³/s\]).
pub type RootClosure<'a> = dyn FnMut(f64, f64) -> Result<(f64, f64), ArteryError> + 'a;

/// How to build a tree from a file.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BuildOptions {
    /// Grid spacing \[mm\] for every vessel (overrides the file).
    pub dx_mm: Option<f64>,
    /// Junction law (overrides the file).
    pub junction: Option<JunctionLaw>,
    /// Multiplies every Young's modulus.
    pub stiffness_scale: Option<f64>,
}

/// One vessel's grid.
#[derive(Clone, Debug, PartialEq)]
pub struct VesselGrid {
    /// Index of node x = 0 in the flat node arrays.
    pub start: usize,
    /// Number of cells N (nodes start..=start+N).
    pub cells: usize,
    /// Δx \[m\].
    pub dx: f64,
    /// Length \[m\].
    pub length: f64,
    /// K_R \[m²/s\].
    pub k_r: f64,
    /// α.
    pub alpha: f64,
}

impl VesselGrid {
    /// Index of node x = L.
    pub fn end(&self) -> usize {
        self.start + self.cells
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum OutletLaw {
    /// R1 in series, C parallel to R2 (C = 0: a resistance R1 + R2), to P_out; SI.
    Windkessel { r1: f64, c: f64, r2: f64, p_out: f64 },
    /// Non-reflecting, about the rest state (P, A, c).
    Absorbing { p_rest: f64, a_rest: f64, c_rest: f64 },
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct OutletState {
    vessel: usize,
    law: OutletLaw,
    /// Capacitor pressure P_c \[Pa\].
    p_c: f64,
    /// Boundary flow of the last step \[m³/s\].
    q_prev: f64,
}

/// A prescribed flow or pressure at the root.
#[derive(Clone, Debug, PartialEq)]
struct InletState {
    vessel: usize,
    inflow: Inflow,
    /// Pressure the half-sine inlet adds to \[Pa\].
    p_base: f64,
}

/// A named probe: a point of a vessel, between two nodes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Probe {
    /// Vessel index.
    pub vessel: usize,
    /// Left node (flat index).
    pub node: usize,
    /// Weight of the right node (0…1).
    pub weight: f64,
    /// Distance from the root's inlet along the tree \[m\].
    pub path_length: f64,
}

/// The whole tree and its state.
#[derive(Clone, Debug)]
pub struct ArterialTree {
    file: NetworkFile,
    topology: Topology,
    rho: f64,
    vessels: Vec<VesselGrid>,
    laws: Vec<TubeLaw>,
    a: Vec<f64>,
    q: Vec<f64>,
    p: Vec<f64>,
    a_new: Vec<f64>,
    q_new: Vec<f64>,
    p_new: Vec<f64>,
    /// Edge scratch: A*, Q*, P*, F*.
    edge: Vec<[f64; 4]>,
    /// Compatibility coefficients (a, b) at each vessel's start and end.
    coef: Vec<[(f64, f64); 2]>,
    inlet: InletState,
    outlets: Vec<OutletState>,
    pc_new: Vec<f64>,
    junction_law: JunctionLaw,
    t: f64,
    dt: f64,
    dt_stable: f64,
    steps: u64,
    p_init: f64,
    /// Flow out of the outlets to their P_out over the last step \[m³/s\] (the
    /// Crank–Nicolson mean of (P_c − P_out)/R₂; a resistance's boundary flow).
    outflow: f64,
}

fn lerp_law(a: &TubeLaw, b: &TubeLaw, w: f64) -> TubeLaw {
    TubeLaw {
        beta: a.beta + w * (b.beta - a.beta),
        sqrt_a_ref: a.sqrt_a_ref + w * (b.sqrt_a_ref - a.sqrt_a_ref),
        p_ref: a.p_ref + w * (b.p_ref - a.p_ref),
    }
}

impl ArterialTree {
    /// Builds the grid and the initial state (uniform pressure, no flow) of a network.
    pub fn new(file: &NetworkFile, options: &BuildOptions) -> Result<Self, ArteryError> {
        let topology = file.topology()?;
        let rho = file.blood.rho_kg_m3;
        let mu = units::viscosity_to_si(file.blood.mu_mpa_s);
        let d = &file.defaults;
        let scale = options.stiffness_scale.unwrap_or(1.0);
        if !(scale.is_finite() && scale > 0.0) {
            return Err(ArteryError::new("the stiffness scale must be positive"));
        }
        if let Some(dx) = options.dx_mm
            && !(dx.is_finite() && dx > 0.0)
        {
            return Err(ArteryError::new("dx must be positive"));
        }
        for j in &topology.junctions {
            if j.len() > MAX_JUNCTION_ENDS {
                return Err(ArteryError::new(format!("a junction joins more than {MAX_JUNCTION_ENDS} vessels")));
            }
        }
        let mut vessels = Vec::with_capacity(file.vessels.len());
        let mut laws = Vec::new();
        for v in &file.vessels {
            let length = units::length_to_si(v.length_mm);
            let dx_target = units::length_to_si(options.dx_mm.or(v.dx_mm).unwrap_or(d.dx_mm));
            let cells = ((length / dx_target).round() as usize).max(2);
            let dx = length / cells as f64;
            let zeta = v.zeta.unwrap_or(d.zeta);
            let alpha = v.alpha.unwrap_or(d.alpha);
            let p_ref = units::pressure_to_si(v.p_ref_mmhg.unwrap_or(d.p_ref_mmhg));
            let e = units::kpa_to_pa(v.e_kpa) * scale;
            let (rp, rd) = (units::length_to_si(v.r_prox_mm), units::length_to_si(v.r_dist_mm));
            let start = laws.len();
            for i in 0..=cells {
                let r = rp + (rd - rp) * i as f64 / cells as f64;
                let h = v.h_mm.map_or_else(|| tube_law::wall_thickness(r), units::length_to_si);
                laws.push(TubeLaw::elastic(e, h, r, p_ref));
            }
            vessels.push(VesselGrid {
                start,
                cells,
                dx,
                length,
                k_r: tube_law::friction_coefficient(zeta, mu, rho),
                alpha,
            });
        }
        let p_init = units::pressure_to_si(match (d.p_init_mmhg, file.inflow.mean_ml_s(), file.total_resistance()) {
            (Some(p), _, _) => p,
            (None, Some(q), Some(r)) => {
                let p_out =
                    file.vessels.iter().filter_map(|v| v.outlet.as_ref()?.p_out()).fold(f64::INFINITY, f64::min);
                q * r + if p_out.is_finite() { p_out } else { 0.0 }
            }
            _ => d.p_ref_mmhg,
        });
        let mut a = Vec::with_capacity(laws.len());
        for (i, law) in laws.iter().enumerate() {
            let area = law.area(p_init).ok_or_else(|| {
                ArteryError::new(format!("the initial pressure closes the lumen (node {i}): check p_ref and the radii"))
            })?;
            a.push(area);
        }
        let n = laws.len();
        let mut dt_stable = f64::INFINITY;
        for v in &vessels {
            for j in v.start..=v.end() {
                let c = laws[j].wave_speed(a[j], rho);
                dt_stable = dt_stable.min(CFL * v.dx / (WAVE_SPEED_HEADROOM * c));
            }
        }
        if !(dt_stable.is_finite() && dt_stable > 0.0) {
            return Err(ArteryError::new("no finite time step (check E, h and the radii)"));
        }
        let dt = match file.inflow.period() {
            Some(period) => period / (period / dt_stable).ceil(),
            None => dt_stable,
        };
        let p_in = units::pressure_to_si(0.0) + p_init;
        let mut outlets = Vec::new();
        for &v in &topology.outlets {
            let node = vessels[v].end();
            let law = match file.vessels[v].outlet.as_ref() {
                Some(Outlet::Wk3 { r1, c, r2, p_out }) => OutletLaw::Windkessel {
                    r1: units::resistance_to_si(*r1),
                    c: units::compliance_to_si(*c),
                    r2: units::resistance_to_si(*r2),
                    p_out: units::pressure_to_si(*p_out),
                },
                Some(Outlet::Resistance { r, p_out }) => OutletLaw::Windkessel {
                    r1: units::resistance_to_si(*r),
                    c: 0.0,
                    r2: 0.0,
                    p_out: units::pressure_to_si(*p_out),
                },
                Some(Outlet::Absorbing) | None => {
                    OutletLaw::Absorbing { p_rest: p_in, a_rest: a[node], c_rest: laws[node].wave_speed(a[node], rho) }
                }
            };
            let p_c = match law {
                OutletLaw::Windkessel { r1, r2, p_out, c } if c > 0.0 => p_out + (p_init - p_out) * r2 / (r1 + r2),
                OutletLaw::Windkessel { p_out, .. } => p_out,
                OutletLaw::Absorbing { .. } => 0.0,
            };
            outlets.push(OutletState { vessel: v, law, p_c, q_prev: 0.0 });
        }
        let max_cells = vessels.iter().map(|v| v.cells).max().unwrap_or(2);
        let p: Vec<f64> = vec![p_init; n];
        Ok(Self {
            inlet: InletState { vessel: topology.root, inflow: file.inflow.clone(), p_base: p_init },
            junction_law: options.junction.unwrap_or(d.junction),
            file: file.clone(),
            topology,
            rho,
            coef: vec![[(0.0, 0.0); 2]; vessels.len()],
            pc_new: outlets.iter().map(|o| o.p_c).collect(),
            outlets,
            vessels,
            laws,
            q: vec![0.0; n],
            a_new: a.clone(),
            a,
            q_new: vec![0.0; n],
            p_new: p.clone(),
            p,
            edge: vec![[0.0; 4]; max_cells],
            t: 0.0,
            dt,
            dt_stable,
            steps: 0,
            p_init,
            outflow: 0.0,
        })
    }

    /// The network file the tree was built from.
    pub fn file(&self) -> &NetworkFile {
        &self.file
    }

    /// Connectivity.
    pub fn topology(&self) -> &Topology {
        &self.topology
    }

    /// The vessels' grids, in file order.
    pub fn vessels(&self) -> &[VesselGrid] {
        &self.vessels
    }

    /// Total number of nodes.
    pub fn node_count(&self) -> usize {
        self.laws.len()
    }

    /// Number of interior nodes (those the Lax–Wendroff step updates).
    pub fn interior_node_count(&self) -> usize {
        self.vessels.iter().map(|v| v.cells - 1).sum()
    }

    /// Time step \[s\].
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The largest time step the CFL rule allows at the initial state \[s\].
    pub fn dt_stable(&self) -> f64 {
        self.dt_stable
    }

    /// Sets the time step \[s\] (at most [`Self::dt_stable`]).
    pub fn set_dt(&mut self, dt: f64) -> Result<(), ArteryError> {
        if !(dt.is_finite() && dt > 0.0 && dt <= self.dt_stable * (1.0 + 1e-12)) {
            return Err(ArteryError::new(format!("dt {dt} s is outside (0, {} s]", self.dt_stable)));
        }
        self.dt = dt;
        Ok(())
    }

    /// Simulated time \[s\].
    pub fn time(&self) -> f64 {
        self.t
    }

    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Period of the inflow \[s\], if periodic.
    pub fn period(&self) -> Option<f64> {
        self.inlet.inflow.period()
    }

    /// Steps per period (periodic inflows).
    pub fn steps_per_period(&self) -> Option<u64> {
        self.period().map(|p| (p / self.dt).round() as u64)
    }

    /// Initial uniform pressure \[Pa\].
    pub fn initial_pressure(&self) -> f64 {
        self.p_init
    }

    /// Blood density \[kg/m³\].
    pub fn rho(&self) -> f64 {
        self.rho
    }

    /// The tube law at every node of vessel `v`.
    pub fn laws(&self, v: usize) -> &[TubeLaw] {
        let g = &self.vessels[v];
        &self.laws[g.start..=g.end()]
    }

    /// Areas \[m²\] at the nodes of vessel `v`.
    pub fn areas(&self, v: usize) -> &[f64] {
        let g = &self.vessels[v];
        &self.a[g.start..=g.end()]
    }

    /// Flows \[m³/s\] at the nodes of vessel `v`.
    pub fn flows(&self, v: usize) -> &[f64] {
        let g = &self.vessels[v];
        &self.q[g.start..=g.end()]
    }

    /// Pressures \[Pa\] at the nodes of vessel `v`.
    pub fn pressures(&self, v: usize) -> &[f64] {
        let g = &self.vessels[v];
        &self.p[g.start..=g.end()]
    }

    /// Blood volume in the vessels plus the Windkessel capacitors' stored volume C·P_c \[m³\].
    pub fn volume(&self) -> f64 {
        let vessels: f64 = self
            .vessels
            .iter()
            .map(|g| {
                let a = &self.a[g.start..=g.end()];
                g.dx * (a.iter().sum::<f64>() - 0.5 * (a[0] + a[g.cells]))
            })
            .sum();
        let capacitors: f64 = self
            .outlets
            .iter()
            .map(|o| match o.law {
                OutletLaw::Windkessel { c, .. } => c * o.p_c,
                OutletLaw::Absorbing { .. } => 0.0,
            })
            .sum();
        vessels + capacitors
    }

    /// Sets P_out of every Windkessel and resistance outlet \[Pa\] (a closed loop's venous
    /// pressure); it acts from the next step on.
    pub fn set_outlet_pressure(&mut self, pressure: f64) {
        for o in &mut self.outlets {
            if let OutletLaw::Windkessel { p_out, .. } = &mut o.law {
                *p_out = pressure;
            }
        }
    }

    /// Total flow out of the outlets to their P_out over the last step \[m³/s\]: through
    /// each Windkessel's R₂ the Crank–Nicolson mean ((P_cⁿ + P_cⁿ⁺¹)/2 − P_out)/R₂, the
    /// one its capacitor's update used; a resistance's boundary flow. Times Δt, it is the
    /// volume a closed loop's venous compartment receives in that step.
    pub fn outflow(&self) -> f64 {
        self.outflow
    }

    /// Volume compliance of the tree at its current state \[m³/Pa\]: Σ ∫ 2√A/β dx over the
    /// vessels (trapezoid rule) plus the Windkessels' C — the compliance of its lumped
    /// (Windkessel) reduction about this state.
    pub fn compliance(&self) -> f64 {
        let vessels: f64 = self
            .vessels
            .iter()
            .map(|g| {
                let c = |j: usize| self.laws[j].area_compliance(self.a[j]);
                let sum: f64 = (g.start..=g.end()).map(c).sum();
                g.dx * (sum - 0.5 * (c(g.start) + c(g.end())))
            })
            .sum();
        let capacitors: f64 = self
            .outlets
            .iter()
            .map(|o| match o.law {
                OutletLaw::Windkessel { c, .. } => c,
                OutletLaw::Absorbing { .. } => 0.0,
            })
            .sum();
        vessels + capacitors
    }

    /// Flow into the root at the current time \[m³/s\].
    pub fn inlet_flow(&self) -> f64 {
        self.q[self.vessels[self.inlet.vessel].start]
    }

    /// Per outlet: (vessel index, flow through the boundary node \[m³/s\], flow out of the
    /// Windkessel through R₂ \[m³/s\], boundary pressure \[Pa\], capacitor pressure \[Pa\]).
    pub fn outlet_states(&self) -> Vec<(usize, f64, f64, f64, f64)> {
        self.outlets
            .iter()
            .map(|o| {
                let node = self.vessels[o.vessel].end();
                let out = match o.law {
                    OutletLaw::Windkessel { c, r2, p_out, .. } if c > 0.0 => (o.p_c - p_out) / r2,
                    _ => self.q[node],
                };
                (o.vessel, self.q[node], out, self.p[node], o.p_c)
            })
            .collect()
    }

    /// The probe at `fraction` (0…1) of vessel `v`'s length.
    pub fn probe(&self, v: usize, fraction: f64) -> Probe {
        let g = &self.vessels[v];
        let x = fraction.clamp(0.0, 1.0) * g.cells as f64;
        let i = (x.floor() as usize).min(g.cells - 1);
        let mut path = fraction.clamp(0.0, 1.0) * g.length;
        let mut up = self.topology.parent[v];
        while let Some(p) = up {
            path += self.vessels[p].length;
            up = self.topology.parent[p];
        }
        Probe { vessel: v, node: g.start + i, weight: x - i as f64, path_length: path }
    }

    /// The probe of a named site of the file.
    pub fn site(&self, name: &str) -> Option<Probe> {
        let (vessel, fraction) = self.file.sites.get(name)?;
        Some(self.probe(self.file.vessel_index(vessel)?, *fraction))
    }

    /// Areas \[m²\] at every node (flat, all vessels).
    pub fn node_areas(&self) -> &[f64] {
        &self.a
    }

    /// Wave-speed transit time \[s\] from the root's inlet to a probe, Σ ∫ dx/c(A) along the
    /// path, c from `areas` (one per node, e.g. a beat's minimum areas: the diastolic state).
    pub fn transit_time(&self, probe: &Probe, areas: &[f64]) -> f64 {
        let slowness = |j: usize| 1.0 / self.laws[j].wave_speed(areas[j], self.rho);
        let mut total = 0.0;
        let mut up = self.topology.parent[probe.vessel];
        while let Some(v) = up {
            let g = &self.vessels[v];
            let f: f64 = (g.start..=g.end()).map(slowness).sum();
            total += g.dx * (f - 0.5 * (slowness(g.start) + slowness(g.end())));
            up = self.topology.parent[v];
        }
        let g = &self.vessels[probe.vessel];
        for j in g.start..probe.node {
            total += 0.5 * g.dx * (slowness(j) + slowness(j + 1));
        }
        let (f0, f1, w) = (slowness(probe.node), slowness(probe.node + 1), probe.weight);
        total + g.dx * (w * f0 + 0.5 * w * w * (f1 - f0))
    }

    /// (P \[Pa\], Q \[m³/s\], A \[m²\]) at a probe.
    pub fn sample(&self, probe: &Probe) -> (f64, f64, f64) {
        let (i, w) = (probe.node, probe.weight);
        let lerp = |x: &[f64]| x[i] + w * (x[i + 1] - x[i]);
        (lerp(&self.p), lerp(&self.q), lerp(&self.a))
    }

    /// Advances `n` steps.
    pub fn run(&mut self, n: u64) -> Result<(), ArteryError> {
        for _ in 0..n {
            self.step()?;
        }
        Ok(())
    }

    /// One time step. On failure (a closed lumen, a non-finite value, a Courant number
    /// above [`MAX_COURANT`]) the state is left as it was before the step.
    pub fn step(&mut self) -> Result<(), ArteryError> {
        self.advance(None)
    }

    /// One time step with the root's inlet closed by `root` instead of the file's inflow:
    /// given the root's compatibility relation `Q = a + b P` (SI, b > 0) for the new time
    /// level, it returns the root's (P \[Pa\], Q \[m³/s\]) — the coupling to a 0D heart.
    /// On failure (of `root` or of the step) the state is left as it was before the step.
    pub fn step_with_root(&mut self, root: &mut RootClosure<'_>) -> Result<(), ArteryError> {
        self.advance(Some(root))
    }

    fn advance(&mut self, root: Option<&mut RootClosure<'_>>) -> Result<(), ArteryError> {
        let t1 = self.t + self.dt;
        for v in 0..self.vessels.len() {
            self.coef[v] = [self.compatibility(v, false), self.compatibility(v, true)];
        }
        for v in 0..self.vessels.len() {
            self.interior(v);
        }
        match root {
            None => self.close_inlet(t1)?,
            Some(solve) => {
                let v = self.inlet.vessel;
                let (a, b) = self.coef[v][0];
                let (p, q) = solve(a, b)?;
                self.set_boundary(self.vessels[v].start, p, q)?;
            }
        }
        for k in 0..self.outlets.len() {
            self.close_outlet(k)?;
        }
        for j in 0..self.topology.junctions.len() {
            self.close_junction(j)?;
        }
        // Interior pressures; validity.
        for g in &self.vessels {
            for j in g.start + 1..g.end() {
                let a = self.a_new[j];
                if !(a > 0.0 && a.is_finite() && self.q_new[j].is_finite()) {
                    return Err(ArteryError::new(format!(
                        "the solution broke down at t = {t1:.5} s (node {j}): the time step is too large or the input too steep"
                    )));
                }
                self.p_new[j] = self.laws[j].pressure(a);
            }
        }
        if (self.steps + 1).is_multiple_of(COURANT_CHECK_STEPS) {
            let courant = self.courant(&self.a_new, &self.q_new);
            if courant > MAX_COURANT {
                return Err(ArteryError::new(format!(
                    "Courant number {courant:.3} above {MAX_COURANT} at t = {t1:.5} s: use a smaller dt"
                )));
            }
        }
        std::mem::swap(&mut self.a, &mut self.a_new);
        std::mem::swap(&mut self.q, &mut self.q_new);
        std::mem::swap(&mut self.p, &mut self.p_new);
        let mut outflow = 0.0;
        for (o, &pc) in self.outlets.iter_mut().zip(&self.pc_new) {
            let q_end = self.q[self.vessels[o.vessel].end()];
            outflow += match o.law {
                OutletLaw::Windkessel { c, r2, p_out, .. } if c > 0.0 => (0.5 * (o.p_c + pc) - p_out) / r2,
                _ => q_end,
            };
            o.p_c = pc;
            o.q_prev = q_end;
        }
        self.outflow = outflow;
        self.t = t1;
        self.steps += 1;
        Ok(())
    }

    /// max (|u| + c) Δt/Δx over the nodes of a state.
    pub fn courant_number(&self) -> f64 {
        self.courant(&self.a, &self.q)
    }

    fn courant(&self, a: &[f64], q: &[f64]) -> f64 {
        let mut worst: f64 = 0.0;
        for g in &self.vessels {
            for j in g.start..=g.end() {
                let c = self.laws[j].wave_speed(a[j], self.rho);
                worst = worst.max(((q[j] / a[j]).abs() + c) * self.dt / g.dx);
            }
        }
        worst
    }

    /// Lax–Wendroff update of vessel `v`'s interior nodes (into the new arrays).
    fn interior(&mut self, v: usize) {
        let g = &self.vessels[v];
        let (s, n, dt, rho, alpha, k_r) = (g.start, g.cells, self.dt, self.rho, g.alpha, g.k_r);
        let k = dt / (2.0 * g.dx);
        let r = dt / g.dx;
        let (a, q, p, laws) = (&self.a[s..=s + n], &self.q[s..=s + n], &self.p[s..=s + n], &self.laws[s..=s + n]);
        let edge = &mut self.edge[..n];
        let mut f0 = alpha * q[0] * q[0] / a[0];
        for e in 0..n {
            let (a0, a1, q0, q1) = (a[e], a[e + 1], q[e], q[e + 1]);
            let f1 = alpha * q1 * q1 / a1;
            let abar = 0.5 * (a0 + a1);
            let qbar = 0.5 * (q0 + q1);
            let ah = abar - k * (q1 - q0);
            let qh = qbar - k * (f1 - f0) - k * (abar / rho) * (p[e + 1] - p[e]) - 0.5 * dt * k_r * qbar / abar;
            let beta = 0.5 * (laws[e].beta + laws[e + 1].beta);
            let ph = 0.5 * (p[e] + p[e + 1]) + beta * (ah.sqrt() - abar.sqrt());
            edge[e] = [ah, qh, ph, alpha * qh * qh / ah];
            f0 = f1;
        }
        let (a_new, q_new) = (&mut self.a_new[s..=s + n], &mut self.q_new[s..=s + n]);
        for i in 1..n {
            let [al, ql, pl, fl] = edge[i - 1];
            let [ar, qr, pr, fr] = edge[i];
            let at = 0.5 * (al + ar);
            let qt = 0.5 * (ql + qr);
            a_new[i] = a[i] - r * (qr - ql);
            q_new[i] = q[i] - r * (fr - fl) - r * (at / rho) * (pr - pl) - dt * k_r * qt / at;
        }
    }

    /// (a, b) of `Q_b = a + b P_b` at vessel `v`'s start or end, from the current state.
    fn compatibility(&self, v: usize, at_end: bool) -> (f64, f64) {
        let g = &self.vessels[v];
        let (b, nb) = if at_end { (g.end(), g.end() - 1) } else { (g.start, g.start + 1) };
        let (a, q, law) = (self.a[b], self.q[b], &self.laws[b]);
        let (rho, alpha, dt) = (self.rho, g.alpha, self.dt);
        let u = q / a;
        let ca = law.area_compliance(a);
        let c2 = a / (rho * ca);
        let root = (c2 + alpha * (alpha - 1.0) * u * u).sqrt();
        let (lp, lm) = (alpha * u + root, alpha * u - root);
        // Speed of the outgoing characteristic's foot into the vessel, and the slope b.
        let (into, slope) = if at_end { (lp, ca * lm) } else { (-lm, ca * lp) };
        let theta = (into * dt / g.dx).clamp(0.0, 1.0);
        let pf = self.p[b] + theta * (self.p[nb] - self.p[b]);
        let qf = q + theta * (self.q[nb] - q);
        let law_f = lerp_law(law, &self.laws[nb], theta);
        let af = law_f.area(pf).unwrap_or_else(|| a + theta * (self.a[nb] - a));
        // ∂A/∂x at fixed P from the taper (zero on uniform vessels).
        let (lo, hi) = if at_end { (&self.laws[nb], law) } else { (law, &self.laws[nb]) };
        let dsqrt = (hi.sqrt_a_ref - lo.sqrt_a_ref) / g.dx;
        let dbeta = (hi.beta - lo.beta) / g.dx;
        let da_dx = 2.0 * af.sqrt() * (dsqrt - (pf - law_f.p_ref) * dbeta / (law_f.beta * law_f.beta));
        let uf = qf / af;
        let source = -g.k_r * qf / af + alpha * uf * uf * da_dx;
        (qf - slope * pf + dt * source, slope)
    }

    /// Writes a boundary node's new state from its pressure and flow.
    fn set_boundary(&mut self, node: usize, p: f64, q: f64) -> Result<(), ArteryError> {
        let a = self.laws[node].area(p).ok_or_else(|| {
            ArteryError::new(format!(
                "the lumen closes at a vessel end at t = {:.5} s (node {node}, P = {:.1} mmHg)",
                self.t + self.dt,
                units::pressure_from_si(p)
            ))
        })?;
        if !q.is_finite() {
            return Err(ArteryError::new(format!("non-finite flow at a vessel end (node {node})")));
        }
        self.a_new[node] = a;
        self.q_new[node] = q;
        self.p_new[node] = p;
        Ok(())
    }

    fn close_inlet(&mut self, t1: f64) -> Result<(), ArteryError> {
        let v = self.inlet.vessel;
        let node = self.vessels[v].start;
        let (a, b) = self.coef[v][0];
        let value = self.inlet.inflow.value(t1);
        if self.inlet.inflow.is_pressure() {
            let p = self.inlet.p_base + units::pressure_to_si(value);
            self.set_boundary(node, p, a + b * p)
        } else {
            let q = units::flow_to_si(value);
            self.set_boundary(node, (q - a) / b, q)
        }
    }

    fn close_outlet(&mut self, k: usize) -> Result<(), ArteryError> {
        let o = self.outlets[k];
        let node = self.vessels[o.vessel].end();
        let (a, b) = self.coef[o.vessel][1];
        let dt = self.dt;
        match o.law {
            OutletLaw::Windkessel { r1, c, r2, p_out } => {
                let (g0, g1, series) = if c > 0.0 {
                    let tau = dt / (2.0 * c * r2);
                    let g0 = (o.p_c * (1.0 - tau) + dt / c * (0.5 * o.q_prev + p_out / r2)) / (1.0 + tau);
                    (g0, dt / (2.0 * c) / (1.0 + tau), r1)
                } else {
                    (p_out, 0.0, r1 + r2)
                };
                let q = (a + b * g0) / (1.0 - b * (g1 + series));
                let p = g0 + (g1 + series) * q;
                self.pc_new[k] = if c > 0.0 { g0 + g1 * q } else { p_out };
                self.set_boundary(node, p, q)
            }
            OutletLaw::Absorbing { p_rest, a_rest, c_rest } => {
                let law = self.laws[node];
                let rho = self.rho;
                let y = a_rest / (rho * c_rest);
                let mut p = (a + y * p_rest) / (y - b);
                for _ in 0..NEWTON_ITERATIONS {
                    let Some(area) = law.area(p) else { break };
                    let c = law.wave_speed(area, rho);
                    let ca = law.area_compliance(area);
                    let f = a + b * p - 4.0 * area * (c - c_rest);
                    let df = b - (4.0 * ca * (c - c_rest) + c * ca);
                    let step = f / df;
                    p -= step;
                    if step.abs() < NEWTON_TOLERANCE_PA {
                        break;
                    }
                }
                self.set_boundary(node, p, a + b * p)
            }
        }
    }

    fn close_junction(&mut self, j: usize) -> Result<(), ArteryError> {
        let m = self.topology.junctions[j].len();
        let mut node = [0usize; MAX_JUNCTION_ENDS];
        let mut ca = [0.0; MAX_JUNCTION_ENDS];
        let mut cb = [0.0; MAX_JUNCTION_ENDS];
        let mut sigma = [0.0; MAX_JUNCTION_ENDS];
        for (k, &(v, at_end)) in self.topology.junctions[j].iter().enumerate() {
            let g = &self.vessels[v];
            node[k] = if at_end { g.end() } else { g.start };
            (ca[k], cb[k]) = self.coef[v][usize::from(at_end)];
            sigma[k] = if at_end { 1.0 } else { -1.0 };
        }
        let (num, den) = (0..m).fold((0.0, 0.0), |(n, d), k| (n + sigma[k] * ca[k], d + sigma[k] * cb[k]));
        let p_static = -num / den;
        let mut p = [p_static; MAX_JUNCTION_ENDS];
        if self.junction_law == JunctionLaw::Total {
            let rho = self.rho;
            let broke = || ArteryError::new("a junction's pressure closes a lumen: the time step is too large");
            for _ in 0..NEWTON_ITERATIONS {
                let mut total = [0.0; MAX_JUNCTION_ENDS];
                let mut slope = [0.0; MAX_JUNCTION_ENDS];
                let mut mass = 0.0;
                for k in 0..m {
                    let law = &self.laws[node[k]];
                    let area = law.area(p[k]).ok_or_else(broke)?;
                    let q = ca[k] + cb[k] * p[k];
                    let u = q / area;
                    total[k] = p[k] + 0.5 * rho * u * u;
                    slope[k] = 1.0 + rho * u * (cb[k] / area - u * law.area_compliance(area) / area);
                    mass += sigma[k] * q;
                }
                // Arrow-shaped Jacobian: eliminate δ_k = (F_k + d_0 δ_0)/d_k, k ≥ 1.
                let mut rhs = mass;
                let mut lhs = sigma[0] * cb[0];
                for k in 1..m {
                    let f = total[0] - total[k];
                    rhs += sigma[k] * cb[k] * f / slope[k];
                    lhs += sigma[k] * cb[k] * slope[0] / slope[k];
                }
                let d0 = -rhs / lhs;
                let mut largest = d0.abs();
                p[0] += d0;
                for k in 1..m {
                    let dk = (total[0] - total[k] + slope[0] * d0) / slope[k];
                    p[k] += dk;
                    largest = largest.max(dk.abs());
                }
                if !largest.is_finite() {
                    return Err(broke());
                }
                if largest < NEWTON_TOLERANCE_PA {
                    break;
                }
            }
        }
        for k in 0..m {
            self.set_boundary(node[k], p[k], ca[k] + cb[k] * p[k])?;
        }
        Ok(())
    }

    /// Volume compliance ∫ 2√A/β dx of vessel `v` at its reference areas \[m³/Pa\]
    /// (trapezoid rule over the nodes).
    pub fn vessel_compliance(&self, v: usize) -> f64 {
        let g = &self.vessels[v];
        let laws = &self.laws[g.start..=g.end()];
        let c: Vec<f64> = laws.iter().map(|l| l.area_compliance(l.a_ref())).collect();
        g.dx * (c.iter().sum::<f64>() - 0.5 * (c[0] + c[g.cells]))
    }
}
