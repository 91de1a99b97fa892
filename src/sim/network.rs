//! The assembled model: index-based elements, the state vector, named parameters.
//!
//! [`Network::new`] validates a [`Netlist`] and lays its elements out for the
//! schemes' hot loops. The state ([`State`]) holds every compartment's volume
//! and pressure and every connection's flow and valve mode, all named by the
//! netlist so outputs explain themselves (`lv_p_mmhg`, `av_q_ml_s`).

use serde::{Deserialize, Serialize};

use super::driver::BeatClock;
use super::elements::{
    CES_FLOOR_LV, CES_FLOOR_RV, CONTROL_INTERVAL_S, CarotidBaroreflex, CompartmentLaw, ConnectionLaw, ControllerLaw,
    ControllerState, CouplingLaw, DelayLine, HeldtReflex, HeldtReflexState, ParamInfo, ParamScale, Posture,
    REFLEX_INTERVAL_S, Ramp, Rates, SeptumCache, junction_pressure, lag_step,
};
use super::netlist::{ControlTarget, ModelError, Netlist};
pub use super::netlist::{HEART_RATE, STRESSED_VOLUME};
use super::units::Unit;

/// The chambers and valves of one side of the heart, found from the netlist.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct HeartSide {
    /// The ventricle (time-varying elastance chamber).
    pub ventricle: usize,
    /// Connection filling it (mitral / tricuspid).
    pub inflow: Option<usize>,
    /// Connection it ejects through (aortic / pulmonary valve).
    pub outflow: Option<usize>,
    /// Compartment downstream of the outflow (aorta / pulmonary artery).
    pub artery: Option<usize>,
    /// Compartment upstream of the inflow (atrial side: `bc`, `pu`, `vc`).
    pub atrium: Option<usize>,
}

/// Where the read-outs look: the left side (named `lv`, else the first
/// chamber) and the right side (named `rv`) when the model has them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Roles {
    /// Left (systemic) ventricle and its valves.
    pub left: Option<HeartSide>,
    /// Right ventricle and its valves.
    pub right: Option<HeartSide>,
}

/// Everything that changes during a run.
#[derive(Clone, Debug, PartialEq)]
pub struct State {
    /// Simulated time \[s\].
    pub time: f64,
    /// Beat phase.
    pub clock: BeatClock,
    /// Activation e(t) at `time`.
    pub activation: f64,
    /// Compartment volumes \[ml\].
    pub volumes: Vec<f64>,
    /// Compartment pressures \[mmHg\] (external pressures included).
    pub pressures: Vec<f64>,
    /// Connection flows \[ml/s\], positive from `from` to `to`.
    pub flows: Vec<f64>,
    /// Valve modes: true = open (forward). Always true for non-valves.
    pub open: Vec<bool>,
    /// Each controller's state (filter, effectors, delay history), in the
    /// netlist's order; empty without controllers.
    pub controllers: Vec<ControllerState>,
    /// Plasma sequestered into the interstitium \[ml\] (posture models;
    /// Σ volumes + this is the total blood volume).
    pub sequestered_ml: f64,
}

/// One settable parameter of a model, with its current value.
#[derive(Clone, Debug, PartialEq)]
pub struct ParamDesc {
    /// Path used by `--set` and the app: `lv.ees`, `av.resistance`, `heart_rate`.
    pub path: String,
    /// The element's label (or name).
    pub element: String,
    /// The parameter's label.
    pub label: &'static str,
    /// Clinical unit.
    pub unit: Unit,
    /// Admissible values.
    pub scale: ParamScale,
    /// Smallest allowed value (the parameter table's range).
    pub min: f64,
    /// Largest allowed value.
    pub max: f64,
    /// Current value.
    pub value: f64,
}

impl ParamDesc {
    /// The parameter-table entry this description comes from (key = path).
    pub fn info(&self) -> ParamInfo {
        ParamInfo { key: "", label: self.label, unit: self.unit, scale: self.scale, min: self.min, max: self.max }
    }
}

/// Total blood volume (model-wide `blood.total_volume`, models with unstressed volumes) \[ml\].
pub const TOTAL_VOLUME: ParamInfo =
    ParamInfo::new("blood.total_volume", "Total blood volume", Unit::Volume, ParamScale::Positive)
        .range(500.0, 12000.0);

/// The assembled model.
#[derive(Clone, Debug)]
pub struct Network {
    netlist: Netlist,
    laws: Vec<CompartmentLaw>,
    conns: Vec<ConnectionLaw>,
    from: Vec<usize>,
    to: Vec<usize>,
    external: Vec<(f64, Vec<usize>)>,
    roles: Roles,
    couplings: Vec<Coupling>,
    /// With couplings: the compartments whose own law sets their pressure
    /// (all but a septum's chambers), so the hot loop visits only those.
    own_law: Vec<usize>,
    /// Voigt viscoelastic chambers and their outflow valves.
    voigt: Vec<Voigt>,
    /// Per connection: the index into `voigt` if it is a Voigt chamber's outflow.
    voigt_of: Vec<Option<usize>>,
    /// Controllers, with their targets resolved to slots.
    controllers: Vec<Controller>,
    /// Caval junctions: each the `junction` branches into one compartment.
    junctions: Vec<Junction>,
    /// Per connection: the index into `junctions` if it is a junction branch.
    junction_of: Vec<Option<usize>>,
    /// Posture (tilt, LBNP, sequestration) laid out, if the model has one.
    posture: Option<PostureRuntime>,
    /// Bias pressures added to compartments (posture), refreshed every step.
    bias: Vec<(usize, f64)>,
    /// Heldt's reflex, if the model has one.
    reflex: Option<ReflexRuntime>,
}

/// A caval junction laid out for the hot loop: (connection, from, 1/R) per
/// branch and the downstream compartment.
#[derive(Clone, Debug, PartialEq)]
struct Junction {
    to: usize,
    branches: Vec<(usize, usize, f64)>,
}

/// The posture's compartments resolved, and its ramps.
#[derive(Clone, Debug, PartialEq)]
struct PostureRuntime {
    /// (compartment, P_max at 90°, in the LBNP group).
    sites: Vec<(usize, f64, bool)>,
    /// Sequestration (compartment, share of the leak, weights summing to 1).
    leak: Vec<(usize, f64)>,
    angle: Ramp,
    lbnp: Ramp,
    drive: Ramp,
    /// Time the bias pressures were last evaluated at \[s\].
    now: f64,
    /// sin α at `now`.
    sin_angle: f64,
    /// Index into `external` of the pressure that falls with the tilt.
    thorax: Option<usize>,
}

/// A Voigt chamber's outflow, laid out for the hot loop.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Voigt {
    chamber: usize,
    valve: usize,
    down: usize,
    /// True if a pericardium, an external pressure or a posture bias adds to
    /// the chamber's pressure: its P_max is then P_tm (its own law, the
    /// transmural pressure the wall's viscosity scales with) plus what
    /// surrounds it.
    surrounded: bool,
}

/// A controller laid out for the hot loop.
#[derive(Clone, Debug)]
struct Controller {
    law: CarotidBaroreflex,
    rates: Rates,
    sensed: usize,
    /// The cardiopulmonary afferent's sensed compartment, if it has one.
    cp_sensed: Option<usize>,
    /// Distinct targets, each with the effectors (indices) that write it.
    targets: Vec<(ControlTarget, Vec<usize>)>,
    /// Per effector: its target's position in `targets`.
    target_of: Vec<usize>,
}

impl Network {
    /// Validates and assembles a netlist.
    pub fn new(netlist: Netlist) -> Result<Self, ModelError> {
        netlist.validate()?;
        let index = |name: &str| netlist.compartment_index(name).unwrap_or(0);
        let laws = netlist.compartments.iter().map(|c| c.law.clone()).collect();
        let conns = netlist.connections.iter().map(|c| c.law.clone()).collect();
        let from = netlist.connections.iter().map(|c| index(&c.from)).collect();
        let to = netlist.connections.iter().map(|c| index(&c.to)).collect();
        let external = netlist
            .external_pressures
            .iter()
            .map(|x| (x.law.pressure, x.law.compartments.iter().map(|n| index(n)).collect()))
            .collect();
        let couplings = Coupling::assemble(&netlist);
        let septum_member = Coupling::septum_members(&couplings, netlist.compartments.len());
        let own_law = (0..septum_member.len()).filter(|&i| !septum_member[i]).collect();
        let mut network = Self {
            netlist,
            laws,
            conns,
            from,
            to,
            external,
            roles: Roles::default(),
            couplings,
            own_law,
            voigt: Vec::new(),
            voigt_of: Vec::new(),
            controllers: Vec::new(),
            junctions: Vec::new(),
            junction_of: Vec::new(),
            posture: None,
            bias: Vec::new(),
            reflex: None,
        };
        network.assemble_reflex();
        network.assemble_junctions();
        network.assemble_posture();
        network.roles = network.find_roles();
        network.assemble_voigt();
        network.assemble_controllers()?;
        Ok(network)
    }

    fn assemble_junctions(&mut self) {
        self.junctions.clear();
        self.junction_of = vec![None; self.conns.len()];
        for j in 0..self.conns.len() {
            let ConnectionLaw::Junction(b) = &self.conns[j] else { continue };
            let g = 1.0 / b.resistance;
            let at = match self.junctions.iter().position(|x| x.to == self.to[j]) {
                Some(at) => at,
                None => {
                    self.junctions.push(Junction { to: self.to[j], branches: Vec::new() });
                    self.junctions.len() - 1
                }
            };
            self.junctions[at].branches.push((j, self.from[j], g));
            self.junction_of[j] = Some(at);
        }
    }

    fn assemble_posture(&mut self) {
        let Some(p) = &self.netlist.posture else {
            self.posture = None;
            self.bias.clear();
            return;
        };
        let index = |name: &str| self.netlist.compartment_index(name).unwrap_or(0);
        let mut sites: Vec<(usize, f64, bool)> = Vec::new();
        for h in &p.hydrostatic {
            sites.push((index(&h.compartment), h.pmax, false));
        }
        for name in &p.lbnp {
            let i = index(name);
            match sites.iter_mut().find(|s| s.0 == i) {
                Some(s) => s.2 = true,
                None => sites.push((i, 0.0, true)),
            }
        }
        let total: f64 = p.sequestration_sites.iter().map(|s| s.weight).sum();
        let leak = p.sequestration_sites.iter().map(|s| (index(&s.compartment), s.weight / total)).collect();
        let (angle, lbnp, drive) = match &self.posture {
            // Re-assembled after a parameter change: keep the ramps.
            Some(old) => (old.angle, old.lbnp, old.drive),
            None => (
                Ramp::at_rest(p.angle_deg),
                Ramp::at_rest(p.lbnp_mmhg),
                Ramp::at_rest(p.drive_for(p.angle_deg, p.lbnp_mmhg)),
            ),
        };
        let now = self.posture.as_ref().map_or(0.0, |x| x.now);
        let thorax =
            p.thoracic.as_ref().and_then(|t| self.netlist.external_pressures.iter().position(|x| &x.name == t));
        self.posture = Some(PostureRuntime { sites, leak, angle, lbnp, drive, now, sin_angle: 0.0, thorax });
        self.refresh_bias();
    }

    /// The bias pressures at the posture's current time.
    fn refresh_bias(&mut self) {
        let (Some(p), Some(spec)) = (&mut self.posture, &self.netlist.posture) else { return };
        let sin = p.angle.raised_cosine(p.now, spec.ramp_s).to_radians().sin();
        p.sin_angle = sin;
        let lbnp = p.lbnp.raised_cosine(p.now, spec.ramp_s);
        self.bias.clear();
        for &(i, pmax, in_lbnp) in &p.sites {
            self.bias.push((i, -pmax * sin - if in_lbnp { lbnp } else { 0.0 }));
        }
        if let Some(k) = p.thorax
            && let (Some(x), Some(slot)) = (self.netlist.external_pressures.get(k), self.external.get_mut(k))
        {
            slot.0 = x.law.pressure - spec.thoracic_drop_mmhg * sin;
        }
    }

    fn assemble_voigt(&mut self) {
        self.voigt.clear();
        self.voigt_of = vec![None; self.conns.len()];
        for (i, law) in self.laws.iter().enumerate() {
            let CompartmentLaw::Chamber(c) = law else { continue };
            if !c.is_voigt() {
                continue;
            }
            let valve = (0..self.conns.len()).find(|&j| {
                self.from[j] == i && matches!(self.conns[j], ConnectionLaw::Valve(_) | ConnectionLaw::LeakyValve(_))
            });
            if let Some(j) = valve {
                let surrounded = self.external.iter().any(|(_, group)| group.contains(&i))
                    || self.couplings.iter().any(|c| c.members.contains(&i))
                    || self.posture.as_ref().is_some_and(|p| p.sites.iter().any(|s| s.0 == i));
                self.voigt_of[j] = Some(self.voigt.len());
                self.voigt.push(Voigt { chamber: i, valve: j, down: self.to[j], surrounded });
            }
        }
    }

    fn assemble_controllers(&mut self) -> Result<(), ModelError> {
        let mut out = Vec::new();
        for spec in &self.netlist.controllers {
            let ControllerLaw::CarotidBaroreflex(law) = &spec.law else { continue };
            let element = format!("controller \"{}\"", spec.name);
            let sensed = self
                .netlist
                .compartment_index(&law.sensed)
                .ok_or_else(|| ModelError::new(&element, "unknown sensed compartment"))?;
            let cp_sensed = match &law.cardiopulmonary {
                Some(cp) => Some(
                    self.netlist
                        .compartment_index(&cp.sensed)
                        .ok_or_else(|| ModelError::new(&element, "unknown cardiopulmonary sensed compartment"))?,
                ),
                None => None,
            };
            let mut targets: Vec<(ControlTarget, Vec<usize>)> = Vec::new();
            let mut target_of = Vec::new();
            for (k, e) in law.effectors.iter().enumerate() {
                let t = self.netlist.controller_target(&e.target).map_err(|m| ModelError::new(&element, m))?;
                let at = match targets.iter().position(|(x, _)| *x == t) {
                    Some(at) => at,
                    None => {
                        targets.push((t, Vec::new()));
                        targets.len() - 1
                    }
                };
                targets[at].1.push(k);
                target_of.push(at);
            }
            out.push(Controller { rates: law.rates(), law: law.clone(), sensed, cp_sensed, targets, target_of });
        }
        self.controllers = out;
        Ok(())
    }

    fn find_roles(&self) -> Roles {
        let chamber = |name: &str| self.netlist.compartment_index(name).filter(|&i| self.laws[i].is_chamber());
        let left = chamber("lv").or_else(|| self.laws.iter().position(|l| l.is_chamber()));
        let right = chamber("rv").filter(|&r| Some(r) != left);
        let side = |ventricle: usize| {
            let pick = |incoming: bool| {
                let candidates: Vec<usize> = (0..self.conns.len())
                    .filter(|&j| if incoming { self.to[j] == ventricle } else { self.from[j] == ventricle })
                    .collect();
                candidates.iter().copied().find(|&j| self.conns[j].is_valve()).or(candidates.first().copied())
            };
            let inflow = pick(true);
            let outflow = pick(false);
            HeartSide {
                ventricle,
                inflow,
                outflow,
                artery: outflow.map(|j| self.to[j]),
                atrium: inflow.map(|j| self.from[j]),
            }
        };
        Roles { left: left.map(side), right: right.map(side) }
    }

    /// The netlist as it stands now (parameters included).
    pub fn netlist(&self) -> &Netlist {
        &self.netlist
    }

    /// The heart sides the read-outs use.
    pub fn roles(&self) -> Roles {
        self.roles
    }

    /// Number of compartments.
    pub fn compartment_count(&self) -> usize {
        self.laws.len()
    }

    /// Number of connections.
    pub fn connection_count(&self) -> usize {
        self.conns.len()
    }

    /// Compartment laws, by index.
    pub fn compartment_laws(&self) -> &[CompartmentLaw] {
        &self.laws
    }

    /// Connection laws, by index.
    pub fn connection_laws(&self) -> &[ConnectionLaw] {
        &self.conns
    }

    /// Upstream compartment of each connection.
    pub fn connection_from(&self) -> &[usize] {
        &self.from
    }

    /// Downstream compartment of each connection.
    pub fn connection_to(&self) -> &[usize] {
        &self.to
    }

    /// Compartment name by index.
    pub fn compartment_name(&self, i: usize) -> &str {
        self.netlist.compartments.get(i).map(|c| c.name.as_str()).unwrap_or("?")
    }

    /// Connection name by index.
    pub fn connection_name(&self, j: usize) -> &str {
        self.netlist.connections.get(j).map(|c| c.name.as_str()).unwrap_or("?")
    }

    /// Heart rate \[bpm\].
    pub fn heart_rate_bpm(&self) -> f64 {
        self.netlist.heart_rate_bpm
    }

    /// Activation at a time in a beat of period `period_s`.
    #[inline]
    pub fn activation(&self, time_in_beat: f64, period_s: f64) -> f64 {
        self.netlist.driver.activation(time_in_beat, period_s)
    }

    /// Evaluates every pressure from the volumes at activation `e`.
    #[inline]
    pub fn compute_pressures(&self, volumes: &[f64], activation: f64, pressures: &mut [f64]) {
        // ---- Couplings (septum, pericardium): their own path, see `coupled_pressures` ----
        if !self.couplings.is_empty() {
            self.coupled_pressures(volumes, activation, pressures);
            if !self.voigt.is_empty() {
                self.voigt_pressures(volumes, activation, pressures, |_, _, _| {});
            }
            return;
        }
        // ---- end couplings ----
        for ((p, law), &v) in pressures.iter_mut().zip(&self.laws).zip(volumes) {
            *p = law.pressure(v, activation);
        }
        for (pressure, group) in &self.external {
            for &i in group {
                if let Some(p) = pressures.get_mut(i) {
                    *p += *pressure;
                }
            }
        }
        self.add_bias(pressures);
        if !self.voigt.is_empty() {
            self.voigt_pressures(volumes, activation, pressures, |_, _, _| {});
        }
    }

    /// Adds the posture's bias pressures (none without a posture).
    #[inline]
    fn add_bias(&self, pressures: &mut [f64]) {
        for &(i, b) in &self.bias {
            if let Some(p) = pressures.get_mut(i) {
                *p += b;
            }
        }
    }

    /// The flow of junction branch `j` (of junction `k`) from the pressures,
    /// and whether the junction's valve is open.
    #[inline]
    fn junction_flow(&self, k: usize, j: usize, pressures: &[f64]) -> (f64, bool) {
        let x = &self.junctions[k];
        let (pj, open) = junction_pressure(x.branches.iter().map(|&(_, i, g)| (g, pressures[i])), pressures[x.to]);
        let g = x.branches.iter().find(|b| b.0 == j).map_or(0.0, |b| b.2);
        (g * (pressures[self.from[j]] - pj), open)
    }

    /// The caval-junction node pressure P_J \[mmHg\] of the first junction
    /// (the right-atrial node of Heldt's model), if the model has one.
    pub fn junction_node_pressure(&self, pressures: &[f64]) -> Option<f64> {
        let x = self.junctions.first()?;
        Some(junction_pressure(x.branches.iter().map(|&(_, i, g)| (g, pressures[i])), pressures[x.to]).0)
    }

    /// Replaces each Voigt chamber's P_max (in `pressures`) by its pressure
    /// P_max − k_R·P_tm·Q_o, calling `outflow(valve, Q_o, open)` (shut: a
    /// leaky valve's backflow, an ideal valve's 0). P_tm is the chamber's
    /// own (transmural) law, P_max itself unless something surrounds it.
    #[inline]
    fn voigt_pressures(
        &self,
        volumes: &[f64],
        activation: f64,
        pressures: &mut [f64],
        mut outflow: impl FnMut(usize, f64, bool),
    ) {
        for v in &self.voigt {
            let (p_max, p_down) = (pressures[v.chamber], pressures[v.down]);
            let p_tm = if v.surrounded { self.laws[v.chamber].pressure(volumes[v.chamber], activation) } else { p_max };
            let k_r = self.chamber_k_r(v.chamber);
            let open = p_max > p_down;
            let q = self.voigt_flow(v, p_max, p_tm, p_down, k_r, open);
            pressures[v.chamber] = p_max - k_r * p_tm * q;
            outflow(v.valve, q, open);
        }
    }

    #[inline]
    fn chamber_k_r(&self, i: usize) -> f64 {
        match &self.laws[i] {
            CompartmentLaw::Chamber(c) => c.k_r,
            _ => 0.0,
        }
    }

    /// Q_o through a Voigt outflow valve in a given mode: forward through
    /// k_R·P_tm + R_v while open; shut, 0 — or for a leaky valve backflow
    /// through k_R·P_tm + k·R_v (P_tm: the transmural P_max, see
    /// [`Self::voigt_pressures`]).
    #[inline]
    fn voigt_flow(&self, v: &Voigt, p_max: f64, p_tm: f64, p_down: f64, k_r: f64, open: bool) -> f64 {
        match &self.conns[v.valve] {
            ConnectionLaw::Valve(c) if open => (p_max - p_down) / (k_r * p_tm + c.resistance),
            ConnectionLaw::LeakyValve(c) if open => (p_max - p_down) / (k_r * p_tm + c.resistance),
            ConnectionLaw::LeakyValve(c) => (p_max - p_down) / (k_r * p_tm + c.backflow_factor * c.resistance),
            _ => 0.0,
        }
    }

    /// (P_max, P_tm) of a Voigt chamber from the volumes: its own law P_tm,
    /// plus the pericardial, external and posture pressures around it.
    #[inline]
    fn voigt_p_max(&self, v: &Voigt, volumes: &[f64], activation: f64) -> (f64, f64) {
        let p_tm = self.laws[v.chamber].pressure(volumes[v.chamber], activation);
        if !v.surrounded {
            return (p_tm, p_tm);
        }
        let i = v.chamber;
        let mut around: f64 = self.external.iter().filter(|(_, g)| g.contains(&i)).map(|(p, _)| *p).sum();
        for c in self.couplings.iter().filter(|c| c.members.contains(&i)) {
            if let CouplingLaw::Pericardium(p) = &c.law {
                around += self.pericardial_pressure(c, p, volumes);
            }
        }
        around += self.bias.iter().filter(|(k, _)| *k == i).map(|(_, b)| *b).sum::<f64>();
        (p_tm + around, p_tm)
    }

    /// True if the model has Voigt chambers or controllers: the explicit
    /// schemes then use the element code ([`Self::element_flows`]).
    pub fn needs_element_path(&self) -> bool {
        !self.voigt.is_empty() || self.has_controllers() || !self.junctions.is_empty() || self.posture.is_some()
    }

    /// True if connection `j` is a Voigt chamber's outflow valve (its mode,
    /// not its pressure drop, says whether it is open).
    #[inline]
    pub fn is_voigt_outflow(&self, j: usize) -> bool {
        matches!(self.voigt_of.get(j), Some(Some(_)))
    }

    /// The flow of non-inertial connection `j` in mode `open` at the
    /// pressures of `volumes` (as [`ConnectionLaw::algebraic_flow`], Voigt
    /// outflows included).
    #[inline]
    pub fn algebraic_flow_at(&self, j: usize, volumes: &[f64], activation: f64, pressures: &[f64], open: bool) -> f64 {
        if let Some(Some(k)) = self.voigt_of.get(j) {
            let v = &self.voigt[*k];
            let (p_max, p_tm) = self.voigt_p_max(v, volumes, activation);
            return self.voigt_flow(v, p_max, p_tm, pressures[v.down], self.chamber_k_r(v.chamber), open);
        }
        if let Some(Some(k)) = self.junction_of.get(j) {
            return self.junction_flow(*k, j, pressures).0;
        }
        let dp = pressures[self.from[j]] - pressures[self.to[j]];
        self.conns[j].algebraic_flow(dp, open)
    }

    /// The pressure drop that opens and shuts connection `j`: P_max − P_down
    /// for a Voigt outflow, P_from − P_to otherwise.
    #[inline]
    pub fn switching_drop(&self, j: usize, volumes: &[f64], activation: f64, pressures: &[f64]) -> f64 {
        if let Some(Some(k)) = self.voigt_of.get(j) {
            let v = &self.voigt[*k];
            return self.voigt_p_max(v, volumes, activation).0 - pressures[v.down];
        }
        pressures[self.from[j]] - pressures[self.to[j]]
    }

    /// The explicit schemes' element path for flows: every connection's new
    /// flow from `pressures` (Gauss–Seidel: the new ones, with the Voigt
    /// outflows already set by [`Self::compute_pressures_and_outflows`];
    /// Jacobi: the old ones, Voigt outflows set by the caller).
    #[inline]
    pub fn element_flows(&self, pressures: &[f64], flows: &mut [f64], open: &mut [bool], dt: f64) {
        // Each junction's node pressure once (Heldt: one junction).
        let node = self
            .junctions
            .first()
            .map(|x| junction_pressure(x.branches.iter().map(|&(_, i, g)| (g, pressures[i])), pressures[x.to]));
        for (j, law) in self.conns.iter().enumerate() {
            if self.voigt_of[j].is_some() {
                continue;
            }
            if let Some(Some(k)) = self.junction_of.get(j) {
                (flows[j], open[j]) = match node {
                    Some((pj, is_open)) if *k == 0 => {
                        let g = self.junctions[0].branches.iter().find(|b| b.0 == j).map_or(0.0, |b| b.2);
                        (g * (pressures[self.from[j]] - pj), is_open)
                    }
                    _ => self.junction_flow(*k, j, pressures),
                };
                continue;
            }
            let drop = pressures[self.from[j]] - pressures[self.to[j]];
            flows[j] = law.explicit_step(drop, flows[j], &mut open[j], dt);
        }
    }

    /// [`Self::compute_pressures`] that also sets each Voigt outflow valve's
    /// flow and mode from the same P_max.
    #[inline]
    pub fn compute_pressures_and_outflows(
        &self,
        volumes: &[f64],
        activation: f64,
        pressures: &mut [f64],
        flows: &mut [f64],
        open: &mut [bool],
    ) {
        if self.voigt.is_empty() {
            self.compute_pressures(volumes, activation, pressures);
            return;
        }
        if self.couplings.is_empty() {
            for ((p, law), &v) in pressures.iter_mut().zip(&self.laws).zip(volumes) {
                *p = law.pressure(v, activation);
            }
            for (pressure, group) in &self.external {
                for &i in group {
                    pressures[i] += *pressure;
                }
            }
            self.add_bias(pressures);
        } else {
            self.coupled_pressures(volumes, activation, pressures);
        }
        self.voigt_pressures(volumes, activation, pressures, |j, q, is_open| {
            flows[j] = q;
            open[j] = is_open;
        });
    }

    /// Jacobi's Voigt outflows: each valve's flow and mode from the state's
    /// (old) volumes and pressures, written into `flows`/`open`.
    pub fn voigt_outflows_at(
        &self,
        volumes: &[f64],
        activation: f64,
        pressures: &[f64],
        out: &mut Vec<(usize, f64, bool)>,
    ) {
        out.clear();
        for v in &self.voigt {
            let (p_max, p_tm) = self.voigt_p_max(v, volumes, activation);
            let open = p_max > pressures[v.down];
            let q = self.voigt_flow(v, p_max, p_tm, pressures[v.down], self.chamber_k_r(v.chamber), open);
            out.push((v.valve, q, open));
        }
    }

    /// Volume in the loop \[ml\] (boundaries excluded).
    pub fn total_volume(&self, state: &State) -> f64 {
        self.laws.iter().zip(&state.volumes).filter(|(l, _)| !l.is_boundary()).map(|(_, v)| v).sum()
    }

    /// Stressed volume \[ml\]: total minus the vessels' unstressed volumes.
    pub fn stressed_volume(&self, state: &State) -> f64 {
        self.total_volume(state) - self.laws.iter().map(|l| l.unstressed_volume()).sum::<f64>()
    }

    /// The state at t = 0: given initial volumes, the rest filled at one
    /// common relaxed pressure so the stressed volume is met; flows and valve
    /// modes consistent with the pressures, inertial flows zero.
    pub fn initial_state(&self) -> State {
        let n = self.laws.len();
        let mut volumes = vec![0.0; n];
        let mut free = Vec::new();
        let mut given = 0.0;
        for (i, spec) in self.netlist.compartments.iter().enumerate() {
            match (spec.initial_volume_ml, &spec.law) {
                (_, CompartmentLaw::Boundary(_)) => {}
                (Some(v), _) => {
                    volumes[i] = v;
                    given += v;
                }
                (None, _) => free.push(i),
            }
        }
        let common_pressure = match (self.netlist.total_volume_ml, self.netlist.stressed_volume_ml) {
            (Some(total), _) if !free.is_empty() => self.resting_pressure(&free, total - given),
            (None, Some(stressed)) if !free.is_empty() => {
                let unstressed: f64 = self.laws.iter().map(|l| l.unstressed_volume()).sum();
                let target = stressed + unstressed - given;
                self.resting_pressure(&free, target)
            }
            _ => 0.0,
        };
        for &i in &free {
            volumes[i] = self.laws[i].relaxed_volume_at(common_pressure).unwrap_or(0.0);
        }
        let squeezed = self.fill_sacs_with_atria(&free, common_pressure, &mut volumes);
        let clock = BeatClock::new(self.netlist.heart_rate_bpm);
        let activation = self.activation(0.0, clock.beat_period);
        let mut state = State {
            time: 0.0,
            clock,
            activation,
            volumes,
            pressures: vec![0.0; n],
            flows: vec![0.0; self.conns.len()],
            open: vec![true; self.conns.len()],
            controllers: Vec::new(),
            sequestered_ml: 0.0,
        };
        if let Some(total) = self.netlist.total_volume_ml
            && free.is_empty()
        {
            // Every volume given: the difference to the total is venous blood.
            let delta = total - self.total_volume(&state);
            self.add_venous_volume(&mut state, delta);
        }
        if squeezed > 0.0 {
            self.add_venous_volume(&mut state, squeezed);
        }
        self.refresh_algebraic(&mut state);
        state.controllers = self.controllers.iter().map(|c| c.initial_state(&state)).collect();
        self.resync_controllers(&mut state);
        state
    }

    /// A sac that encloses its atria (switched on) holds most of the heart's
    /// relaxed volume: filled naively at the common pressure it would start
    /// far above its slack, at pressures the explicit step cannot take. Its
    /// free members start instead at the common pressure *with* the sac's
    /// pressure (transmural P_c − P_pcd, P_pcd solved by bisection), and
    /// the blood this keeps out of the sac starts in the veins. Returns that
    /// volume \[ml\]. Every other sac (Smith's) starts as before.
    fn fill_sacs_with_atria(&self, free: &[usize], common: f64, volumes: &mut [f64]) -> f64 {
        let mut squeezed = 0.0;
        for c in &self.couplings {
            let CouplingLaw::Pericardium(p) = &c.law else { continue };
            if p.atria.is_empty() || p.atria_on < 0.5 {
                continue;
            }
            let inside: Vec<usize> = c.members.iter().copied().filter(|i| free.contains(i)).collect();
            let held = |sac: f64| -> f64 {
                inside.iter().map(|&i| self.laws[i].relaxed_volume_at(common - sac).unwrap_or(0.0).max(0.0)).sum()
            };
            let fixed: f64 = c.members.iter().filter(|i| !free.contains(i)).map(|&i| volumes[i]).sum();
            let excess = |sac: f64| p.pressure(fixed + held(sac)) - sac;
            if excess(0.0) <= 0.0 {
                continue;
            }
            let (mut lo, mut hi) = (0.0, common.max(0.0) + 100.0);
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if excess(mid) > 0.0 {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            for &i in &inside {
                let v = self.laws[i].relaxed_volume_at(common - lo).unwrap_or(0.0).max(0.0);
                squeezed += volumes[i] - v;
                volumes[i] = v;
            }
        }
        squeezed
    }

    /// The common relaxed pressure at which the `free` compartments hold `target` ml.
    fn resting_pressure(&self, free: &[usize], target: f64) -> f64 {
        let held = |p: f64| -> f64 { free.iter().filter_map(|&i| self.laws[i].relaxed_volume_at(p)).sum() };
        let mut lo = -50.0_f64;
        for &i in free {
            if let CompartmentLaw::Exponential(c) = &self.laws[i] {
                lo = lo.max(-c.p0 * (1.0 - 1e-9));
            }
            if let CompartmentLaw::Chamber(c) = &self.laws[i]
                && let super::elements::Edpvr::Exponential { p0, .. } = c.edpvr
            {
                lo = lo.max(-p0 * (1.0 - 1e-9));
            }
        }
        let mut hi = 10.0_f64;
        while held(hi) < target && hi < 1e6 {
            hi *= 2.0;
        }
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if held(mid) < target { lo = mid } else { hi = mid }
        }
        0.5 * (lo + hi)
    }

    /// Recomputes pressures from volumes, then valve modes and algebraic flows
    /// consistent with them (inertial flows are kept).
    pub fn refresh_algebraic(&self, state: &mut State) {
        self.compute_pressures(&state.volumes, state.activation, &mut state.pressures);
        for j in 0..self.conns.len() {
            let dp = if self.voigt.is_empty() {
                state.pressures[self.from[j]] - state.pressures[self.to[j]]
            } else {
                self.switching_drop(j, &state.volumes, state.activation, &state.pressures)
            };
            let law = &self.conns[j];
            if let Some(Some(k)) = self.junction_of.get(j) {
                (state.flows[j], state.open[j]) = self.junction_flow(*k, j, &state.pressures);
                continue;
            }
            state.open[j] = law.consistent_mode(dp, state.flows[j], state.open[j]);
            if self.is_voigt_outflow(j) {
                state.flows[j] =
                    self.algebraic_flow_at(j, &state.volumes, state.activation, &state.pressures, state.open[j]);
            } else if !law.is_inertial() {
                state.flows[j] = law.algebraic_flow(dp, state.open[j]);
            } else if !state.open[j] && law.seals_when_shut() {
                state.flows[j] = 0.0;
            }
        }
    }

    /// Every settable parameter with its current value, model-wide ones first.
    pub fn params(&self) -> Vec<ParamDesc> {
        let describe = |path: String, element: String, info: &ParamInfo, value: f64| ParamDesc {
            path,
            element,
            label: info.label,
            unit: info.unit,
            scale: info.scale,
            min: info.min,
            max: info.max,
            value,
        };
        let mut out = vec![describe("heart_rate".into(), "Heart".into(), &HEART_RATE, self.netlist.heart_rate_bpm)];
        if let Some(v) = self.netlist.total_volume_ml {
            out.push(describe("blood.total_volume".into(), "Blood".into(), &TOTAL_VOLUME, v));
        }
        if let Some(v) = self.netlist.stressed_volume_ml {
            out.push(describe("stressed_volume".into(), "Blood".into(), &STRESSED_VOLUME, v));
        }
        for (info, value) in self.netlist.driver.params() {
            out.push(describe(format!("driver.{}", info.key), "Activation".into(), &info, value));
        }
        let element = |name: &str, label: &str, info: &ParamInfo, value: f64| {
            let element = if label.is_empty() { name.to_string() } else { label.to_string() };
            describe(format!("{name}.{}", info.key), element, info, value)
        };
        // The live laws: a controller moves some of their values every step.
        for (c, law) in self.netlist.compartments.iter().zip(&self.laws) {
            for (info, value) in law.values() {
                out.push(element(&c.name, &c.label, &info, value));
            }
        }
        for (j, (c, law)) in self.netlist.connections.iter().zip(&self.conns).enumerate() {
            for info in law.params() {
                if let Some(value) = law.param(info.key) {
                    let mut desc = element(&c.name, &c.label, info, value);
                    // A Voigt chamber's outflow valve may be ideal (R = 0).
                    if info.key == "resistance" && self.is_voigt_outflow(j) {
                        desc.scale = ParamScale::NonNegative;
                        desc.min = 0.0;
                    }
                    out.push(desc);
                }
            }
        }
        for x in &self.netlist.external_pressures {
            for info in super::elements::ExternalPressure::PARAMS {
                out.push(element(&x.name, &x.label, info, x.law.pressure));
            }
        }
        for x in &self.netlist.couplings {
            for (info, value) in x.law.values() {
                out.push(element(&x.name, &x.label, &info, value));
            }
        }
        if let Some(spec) = &self.netlist.posture {
            for (path, info, value) in self.posture_params(spec) {
                let group = if path.starts_with("tilt") {
                    "Tilt"
                } else if path.starts_with("lbnp") {
                    "LBNP"
                } else {
                    "Sequestration"
                };
                out.push(describe(path, group.into(), &info, value));
            }
        }
        for x in &self.netlist.controllers {
            let ControllerLaw::HeldtReflex(law) = &x.law else { continue };
            for (key, info, value) in law.params() {
                let element = if x.label.is_empty() { x.name.clone() } else { x.label.clone() };
                out.push(describe(format!("{}.{key}", x.name), element, &info, value));
            }
        }
        let carotid = self.netlist.controllers.iter().filter(|x| matches!(x.law, ControllerLaw::CarotidBaroreflex(_)));
        for (x, c) in carotid.zip(&self.controllers) {
            let unit = |e: &super::elements::Effector| {
                let k = c.law.effectors.iter().position(|f| f.name == e.name).unwrap_or(0);
                c.targets.get(c.target_of.get(k).copied().unwrap_or(0)).map_or(Unit::Ratio, |t| self.target_unit(t.0))
            };
            for p in c.law.params(unit) {
                out.push(ParamDesc {
                    path: format!("{}.{}", x.name, p.key),
                    element: if x.label.is_empty() { x.name.clone() } else { x.label.clone() },
                    label: p.label,
                    unit: p.unit,
                    scale: p.scale,
                    min: p.min,
                    max: p.max,
                    value: p.value,
                });
            }
        }
        out
    }

    /// A parameter's current value by path.
    pub fn param(&self, path: &str) -> Result<f64, ModelError> {
        self.params().into_iter().find(|p| p.path == path).map(|p| p.value).ok_or_else(|| self.unknown_param(path))
    }

    fn unknown_param(&self, path: &str) -> ModelError {
        ModelError::new(
            format!("parameter \"{path}\""),
            format!("model \"{}\" has no such parameter (`haemolab models` lists them)", self.netlist.name),
        )
    }

    /// Sets a parameter by path, in clinical units. The state is adjusted
    /// where the parameter is part of it (stressed volume, boundary pressures)
    /// and the pressures/flows refreshed. On error nothing changes.
    pub fn set_param(&mut self, path: &str, value: f64, state: &mut State) -> Result<(), ModelError> {
        let desc = self.params().into_iter().find(|p| p.path == path).ok_or_else(|| self.unknown_param(path))?;
        let element = format!("parameter \"{path}\"");
        // The range check of the parameter table, named by its path.
        let info = desc.info();
        let allows_infinity = path.ends_with(".backflow_factor");
        if !(allows_infinity && value == f64::INFINITY) {
            info.check(value).map_err(|m| ModelError::new(&element, format!("{}{m}", desc.label)))?;
        }
        match path {
            "blood.total_volume" => {
                let delta = value - self.total_volume(state);
                self.add_venous_volume(state, delta);
                self.netlist.total_volume_ml = Some(value);
                if self.netlist.stressed_volume_ml.is_some() {
                    self.netlist.stressed_volume_ml = Some(self.stressed_volume(state));
                }
            }
            "heart_rate" => {
                self.netlist.heart_rate_bpm = value;
                // A controlled heart period moves now and relaxes from there.
                self.resync_controllers(state);
            }
            "stressed_volume" => {
                let delta = value - self.stressed_volume(state);
                self.add_volume(state, delta);
                self.netlist.stressed_volume_ml = Some(value);
                if self.netlist.total_volume_ml.is_some() {
                    self.netlist.total_volume_ml = Some(self.total_volume(state));
                }
            }
            _ if self.set_posture_param(path, value, state).map_err(|m| ModelError::new(&element, m))? => {}
            _ => {
                let (name, key) = path.split_once('.').ok_or_else(|| self.unknown_param(path))?;
                if name == "driver" {
                    let mut driver = self.netlist.driver.clone();
                    if let Some(slot) = driver.param_mut(key) {
                        *slot = value;
                    }
                    driver.validate().map_err(|m| ModelError::new(&element, m))?;
                    self.netlist.driver = driver;
                } else if let Some(i) = self.netlist.compartment_index(name) {
                    let mut law = self.laws[i].clone();
                    if let Some(slot) = law.param_mut(key) {
                        *slot = value;
                    }
                    self.netlist.compartments[i].law = law.clone();
                    self.laws[i] = law;
                    self.resync_controllers(state);
                    self.rebase_reflex();
                } else if let Some(j) = self.netlist.connection_index(name) {
                    let mut law = self.conns[j].clone();
                    law.set_param(key, value).map_err(|m| ModelError::new(&element, m))?;
                    self.netlist.connections[j].law = law.clone();
                    self.conns[j] = law;
                    self.assemble_voigt();
                    self.assemble_junctions();
                    self.resync_controllers(state);
                    self.rebase_reflex();
                } else if let Some(k) = self.netlist.controllers.iter().position(|x| x.name == name) {
                    self.set_controller_param(k, key, value, state).map_err(|m| ModelError::new(&element, m))?;
                } else if let Some(k) = self.netlist.external_pressures.iter().position(|x| x.name == name) {
                    self.netlist.external_pressures[k].law.pressure = value;
                    self.external[k].0 = value;
                    // A thoracic pressure that falls with the tilt keeps its fall.
                    self.refresh_bias();
                } else if let Some(k) = self.netlist.couplings.iter().position(|x| x.name == name) {
                    let mut law = self.netlist.couplings[k].law.clone();
                    *law.param_mut(key).ok_or_else(|| self.unknown_param(path))? = value;
                    self.netlist.couplings[k].law = law.clone();
                    let index = |name: &str| self.netlist.compartment_index(name).unwrap_or(0);
                    let members: Vec<usize> = law.members().into_iter().map(index).collect();
                    if let Some(c) = self.couplings.iter_mut().find(|c| c.spec == k) {
                        c.law = law;
                        c.members = members;
                    }
                } else {
                    return Err(self.unknown_param(path));
                }
            }
        }
        self.refresh_algebraic(state);
        Ok(())
    }

    /// Adds (or removes) `delta` ml of blood in the venous compartments
    /// (`venous_compartments`, in proportion to compliance; without them as
    /// [`Self::add_volume`]).
    pub fn add_venous_volume(&self, state: &mut State, delta: f64) {
        let venous: Vec<usize> =
            self.netlist.venous_compartments.iter().filter_map(|n| self.netlist.compartment_index(n)).collect();
        let weights: Vec<(usize, f64)> = venous
            .iter()
            .filter_map(|&i| self.laws[i].vessel_compliance_at(state.volumes[i]).map(|c| (i, c)))
            .collect();
        let sum: f64 = weights.iter().map(|(_, w)| w).sum();
        if weights.is_empty() || sum.is_nan() || sum <= 0.0 {
            self.add_volume(state, delta);
            return;
        }
        for (i, w) in weights {
            state.volumes[i] += delta * w / sum;
        }
    }

    /// Adds (or, negative, removes) blood, spread over the vessel compartments
    /// in proportion to their compliance — as a transfusion or haemorrhage
    /// spreads through the vasculature. The total changes by exactly `delta`.
    pub fn add_volume(&self, state: &mut State, delta: f64) {
        let weights: Vec<(usize, f64)> = self
            .laws
            .iter()
            .enumerate()
            .filter_map(|(i, law)| law.vessel_compliance_at(state.volumes[i]).map(|c| (i, c)))
            .collect();
        let sum: f64 = weights.iter().map(|(_, w)| w).sum();
        if weights.is_empty() || sum.is_nan() || sum <= 0.0 {
            if let Some(i) = self.laws.iter().position(|l| !l.is_boundary()) {
                state.volumes[i] += delta;
            }
            return;
        }
        for (i, w) in weights {
            state.volumes[i] += delta * w / sum;
        }
    }
}

// ---- Couplings between compartments (Smith 2004: septum, pericardium) ----

/// A coupling laid out for the hot loop.
#[derive(Clone, Debug)]
struct Coupling {
    /// Index into the netlist's `couplings`.
    spec: usize,
    law: CouplingLaw,
    /// Coupled compartments (septum: [left, right]).
    members: Vec<usize>,
    /// External pressure passed on (pericardium), index into `external`.
    external: Option<usize>,
    /// Septum warm start and iteration counters.
    cache: SeptumCache,
}

/// What the couplings show at one state, for the read-outs.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CouplingReadout {
    /// Septal volume V_spt \[ml\] (first septum), if the model has one.
    pub septum_volume: Option<f64>,
    /// Pericardial pressure P_peri = P_pcd + P_ext \[mmHg\] (first pericardium), if any.
    pub pericardial_pressure: Option<f64>,
}

impl Coupling {
    /// Septa first (they replace the free-wall pressures), then pericardia (they add).
    fn assemble(netlist: &Netlist) -> Vec<Coupling> {
        let index = |name: &str| netlist.compartment_index(name).unwrap_or(0);
        let mut out: Vec<Coupling> = netlist
            .couplings
            .iter()
            .enumerate()
            .map(|(spec, x)| {
                let (external, guess) = match &x.law {
                    CouplingLaw::Pericardium(p) => (
                        p.external.as_ref().and_then(|e| netlist.external_pressures.iter().position(|x| &x.name == e)),
                        0.0,
                    ),
                    CouplingLaw::Septum(s) => (None, s.vd),
                };
                Coupling {
                    spec,
                    law: x.law.clone(),
                    members: x.law.members().into_iter().map(index).collect(),
                    external,
                    cache: SeptumCache::new(guess),
                }
            })
            .collect();
        out.sort_by_key(|c| !matches!(c.law, CouplingLaw::Septum(_)));
        out
    }

    /// Which compartments' pressures a septum sets (their own law is evaluated by the septum).
    fn septum_members(couplings: &[Coupling], n: usize) -> Vec<bool> {
        let mut member = vec![false; n];
        for c in couplings.iter().filter(|c| matches!(c.law, CouplingLaw::Septum(_))) {
            for &i in &c.members {
                member[i] = true;
            }
        }
        member
    }
}

impl Network {
    /// [`Self::compute_pressures`] for a model with couplings: own laws (except
    /// the septum's chambers, whose free walls the septum evaluates at the
    /// solved V_spt), then the couplings, then the external pressures.
    #[inline(always)]
    fn coupled_pressures(&self, volumes: &[f64], activation: f64, pressures: &mut [f64]) {
        for &i in &self.own_law {
            if let (Some(p), Some(law), Some(&v)) = (pressures.get_mut(i), self.laws.get(i), volumes.get(i)) {
                *p = law.pressure(v, activation);
            }
        }
        self.apply_couplings(volumes, activation, pressures);
        for (pressure, group) in &self.external {
            for &i in group {
                if let Some(p) = pressures.get_mut(i) {
                    *p += *pressure;
                }
            }
        }
        self.add_bias(pressures);
    }

    /// The couplings' pressures: a septum replaces its chambers' pressures by
    /// the free-wall pressures at the solved septal volume; a pericardium adds
    /// P_pcd + P_ext to its compartments.
    #[inline(always)]
    fn apply_couplings(&self, volumes: &[f64], activation: f64, pressures: &mut [f64]) {
        for c in &self.couplings {
            match &c.law {
                CouplingLaw::Septum(s) => {
                    let (a, b) = (c.members[0], c.members[1]);
                    let (CompartmentLaw::Chamber(left), CompartmentLaw::Chamber(right)) =
                        (&self.laws[a], &self.laws[b])
                    else {
                        continue;
                    };
                    let (vl, vr) = (volumes[a], volumes[b]);
                    let sol = c.cache.solve(s, left, right, vl, vr, activation);
                    pressures[a] = sol.p_left;
                    pressures[b] = sol.p_right;
                }
                CouplingLaw::Pericardium(p) => {
                    let peri = self.pericardial_pressure(c, p, volumes);
                    for &i in &c.members {
                        pressures[i] += peri;
                    }
                }
            }
        }
    }

    fn pericardial_pressure(&self, c: &Coupling, p: &super::elements::Pericardium, volumes: &[f64]) -> f64 {
        let enclosed: f64 = c.members.iter().map(|&i| volumes[i]).sum();
        p.pressure(enclosed) + self.passed_on(c)
    }

    /// The external pressure a coupling passes on to its compartments (0 if none).
    fn passed_on(&self, c: &Coupling) -> f64 {
        c.external.and_then(|k| self.external.get(k)).map_or(0.0, |x| x.0)
    }

    /// The couplings in evaluation order (septa first) as the explicit
    /// schemes' kernel reads them: (law, members, P_ext passed on — 0 if none).
    pub(crate) fn coupling_parts(&self) -> impl Iterator<Item = (&CouplingLaw, &[usize], f64)> {
        self.couplings.iter().map(|c| (&c.law, &c.members[..], self.passed_on(c)))
    }

    /// The warm start of the coupling at position `k` of [`Self::coupling_parts`].
    #[inline]
    pub(crate) fn septum_cache(&self, k: usize) -> Option<&SeptumCache> {
        self.couplings.get(k).map(|c| &c.cache)
    }

    /// Takes the couplings' warm starts (and counters) of `other`, a copy of
    /// this model: the next pressure evaluation starts where `other`'s last
    /// one left off, as if its evaluations had been made on this network.
    pub fn copy_warm_start_from(&self, other: &Network) {
        for (to, from) in self.couplings.iter().zip(&other.couplings) {
            to.cache.copy_from(&from.cache);
        }
    }

    /// With couplings, the compartments whose own law sets their pressure.
    pub(crate) fn own_law_compartments(&self) -> &[usize] {
        &self.own_law
    }

    /// The external pressures: (P \[mmHg\], the compartments it adds to).
    pub(crate) fn external_groups(&self) -> &[(f64, Vec<usize>)] {
        &self.external
    }

    /// True if [`State`] (volumes, flows, valve modes, the beat clock) is all
    /// the model remembers, so one beat of the scheme is a map of the
    /// beat-start state and its periodic orbit can be found by shooting
    /// ([`super::shooting`]). A model with memory outside it (a controller's
    /// delay lines) must answer false: it is then settled beat by beat.
    pub fn is_shootable(&self) -> bool {
        !self.has_controllers() && self.posture_is_static()
    }

    /// True if the model has couplings (septum or pericardium).
    pub fn has_couplings(&self) -> bool {
        !self.couplings.is_empty()
    }

    /// True if some compartment's pressure is not its own law's alone
    /// (couplings or external pressures).
    pub fn has_coupled_pressures(&self) -> bool {
        self.has_couplings() || !self.external.is_empty()
    }

    /// Septal volume and pericardial pressure at a state (warm-started solve).
    pub fn coupling_readout(&self, volumes: &[f64], activation: f64) -> CouplingReadout {
        let mut out = CouplingReadout::default();
        for c in &self.couplings {
            match &c.law {
                CouplingLaw::Septum(s) if out.septum_volume.is_none() => {
                    let (a, b) = (c.members[0], c.members[1]);
                    if let (CompartmentLaw::Chamber(left), CompartmentLaw::Chamber(right)) =
                        (&self.laws[a], &self.laws[b])
                    {
                        let (vl, vr) = (volumes[a], volumes[b]);
                        out.septum_volume = c
                            .cache
                            .lookup(vl, vr, activation)
                            .or_else(|| Some(c.cache.solve(s, left, right, vl, vr, activation).volume));
                    }
                }
                CouplingLaw::Pericardium(p) if out.pericardial_pressure.is_none() => {
                    out.pericardial_pressure = Some(self.pericardial_pressure(c, p, volumes));
                }
                _ => {}
            }
        }
        out
    }

    /// Septum solves and residual evaluations (Newton/bisection iterations)
    /// since assembly or the last [`Self::reset_septum_counts`], summed over septa.
    pub fn septum_counts(&self) -> (u64, u64) {
        self.couplings.iter().map(|c| c.cache.counts()).fold((0, 0), |(a, b), (c, d)| (a + c, b + d))
    }

    /// Zeroes the septum counters.
    pub fn reset_septum_counts(&self) {
        for c in &self.couplings {
            c.cache.reset_counts();
        }
    }
}

// ---- Controllers (Ursino 1998: carotid baroreflex) ----

// A controller never sets a value its parameter's allowed range refuses (the
// ranges of `set_param`, the sliders and the links): a reflex driven by extreme
// gains pins its effector at the range's end. (The long command fuzz run found a
// reflex holding Emax,rv at 1e-6 mmHg/ml, below the range's 1e-5.)
/// Smallest heart period a controller may set \[s\] (300 bpm, [`HEART_RATE`]'s limit).
pub const MIN_HEART_PERIOD_S: f64 = 60.0 / HEART_RATE.max;
/// Largest heart period a controller may set \[s\] (10 bpm).
pub const MAX_HEART_PERIOD_S: f64 = 60.0 / HEART_RATE.min;
/// The range of a controlled elastance (Emax) \[mmHg/ml\].
const CONTROLLED_ELASTANCE: (f64, f64) = super::elements::default_range(Unit::Elastance, ParamScale::Positive);
/// The range of a controlled resistance \[mmHg·s/ml\].
const CONTROLLED_RESISTANCE: (f64, f64) = super::elements::default_range(Unit::Resistance, ParamScale::Positive);
/// The range of a controlled unstressed volume \[ml\].
const CONTROLLED_VOLUME: (f64, f64) = super::elements::default_range(Unit::Volume, ParamScale::NonNegative);

/// A controller's update writing its targets (every effector not frozen):
/// Σ basal + Δθ of each target's effectors, within the target's range.
fn write_targets(
    c: &Controller,
    st: &ControllerState,
    laws: &mut [CompartmentLaw],
    conns: &mut [ConnectionLaw],
    netlist: &mut Netlist,
    clock: &mut BeatClock,
) {
    for (target, effectors) in &c.targets {
        if effectors.iter().all(|&k| c.frozen(k)) {
            continue;
        }
        let value: f64 = effectors
            .iter()
            .map(|&k| c.law.effectors[k].basal.unwrap_or(0.0) + st.delta.get(k).copied().unwrap_or(0.0))
            .sum();
        match *target {
            ControlTarget::ChamberEes(i) => {
                let v = value.clamp(CONTROLLED_ELASTANCE.0, CONTROLLED_ELASTANCE.1);
                if let CompartmentLaw::Chamber(x) = &mut laws[i] {
                    x.ees = v;
                }
                if let CompartmentLaw::Chamber(x) = &mut netlist.compartments[i].law {
                    x.ees = v;
                }
            }
            ControlTarget::Resistance(j) => {
                let v = value.clamp(CONTROLLED_RESISTANCE.0, CONTROLLED_RESISTANCE.1);
                for law in [&mut conns[j], &mut netlist.connections[j].law] {
                    if let Some(r) = law.resistance_mut() {
                        *r = v;
                    }
                }
            }
            ControlTarget::UnstressedVolume(i) => {
                let v = value.clamp(CONTROLLED_VOLUME.0, CONTROLLED_VOLUME.1);
                for law in [&mut laws[i], &mut netlist.compartments[i].law] {
                    if let Some(u) = law.unstressed_volume_mut() {
                        *u = v;
                    }
                }
            }
            // A non-finite effector value (extreme gains) is not
            // applied: f64::clamp would pass a NaN through, and a NaN
            // heart period never ends its beat. The health check at the
            // beat's end then finds the controller's NaN and rolls back.
            _ if !value.is_finite() => {}
            ControlTarget::HeartPeriod => {
                let period = value.clamp(MIN_HEART_PERIOD_S, MAX_HEART_PERIOD_S);
                netlist.heart_rate_bpm = 60.0 / period;
                // Ursino's activation is a function of the phase u and
                // the current period: t_b = u·T(t).
                clock.beat_period = period;
                clock.time_in_beat = clock.phase * period;
            }
        }
    }
}

impl Controller {
    /// Effector `k` holds its value (reflex frozen, effector off, or its
    /// target is the heart period and that is frozen).
    #[inline]
    fn frozen(&self, k: usize) -> bool {
        let law = &self.law;
        law.enabled == 0.0
            || law.effectors.get(k).is_none_or(|e| e.on == 0.0)
            || (law.heart_period_on == 0.0
                && self.targets.get(self.target_of[k]).is_some_and(|t| t.0 == ControlTarget::HeartPeriod))
    }

    /// The state at the start of a run: the filter at rest at the current
    /// P_cs, the history holding that drive, every effector but the first
    /// of a target at its σ (the first takes the rest of the target's
    /// current value, see [`Network::resync_controllers`]).
    fn initial_state(&self, state: &State) -> ControllerState {
        let p_cs = self.sinus_pressure_at(&state.pressures);
        let filter = self.law.resting_filter_state(&self.rates, p_cs);
        let cp_filter = self.cp_sensed.map_or(0.0, |i| state.pressures[i]);
        let cp_error = self.law.cardiopulmonary.as_ref().map_or(0.0, |cp| cp.error(cp_filter));
        let drive = self.law.efferent_with(self.law.filtered_pressure(&self.rates, filter, p_cs), cp_error);
        let delta = self
            .law
            .effectors
            .iter()
            .map(|e| {
                let rate = match e.drive {
                    super::elements::Drive::Sympathetic => drive[0],
                    super::elements::Drive::Vagal => drive[1],
                };
                self.law.sigma(e, rate)
            })
            .collect();
        ControllerState {
            filter,
            cp_filter,
            delta,
            history: DelayLine::new(state.time, drive, self.law.longest_delay()),
            since_update: 0.0,
        }
    }
}

impl Network {
    /// A history of controller `k` (f_es, f_ev) whose last push was `value`
    /// at `time` and whose grid samples are `at(t)`, as long as its longest
    /// delay needs (`None`: no such controller).
    pub fn controller_history(
        &self,
        k: usize,
        time: f64,
        value: [f64; 2],
        at: impl Fn(f64) -> [f64; 2],
    ) -> Option<DelayLine> {
        let c = self.controllers.get(k)?;
        Some(DelayLine::from_fn(time, value, c.law.longest_delay(), at))
    }

    /// How many controllers keep their state in [`State::controllers`]
    /// (the carotid baroreflexes; a Heldt reflex keeps its own).
    pub fn controller_state_count(&self) -> usize {
        self.controllers.len()
    }

    /// True if the model has a reflex that samples pressures at a fixed rate
    /// (Heldt's): its orbit is periodic only to the sampling's jitter.
    pub fn has_sampled_reflex(&self) -> bool {
        self.reflex.is_some()
    }

    /// True if the model has controllers (reflexes).
    pub fn has_controllers(&self) -> bool {
        !self.controllers.is_empty() || self.reflex.is_some()
    }

    /// The unit of a controller target.
    fn target_unit(&self, target: ControlTarget) -> Unit {
        match target {
            ControlTarget::ChamberEes(_) => Unit::Elastance,
            ControlTarget::Resistance(_) => Unit::Resistance,
            ControlTarget::UnstressedVolume(_) => Unit::Volume,
            ControlTarget::HeartPeriod => Unit::Time,
        }
    }

    /// A controller target's current value.
    fn target_value(&self, target: ControlTarget) -> f64 {
        match target {
            ControlTarget::ChamberEes(i) => match &self.laws[i] {
                CompartmentLaw::Chamber(c) => c.ees,
                _ => f64::NAN,
            },
            ControlTarget::Resistance(j) => self.conns[j].resistance(),
            ControlTarget::UnstressedVolume(i) => self.laws[i].unstressed_volume(),
            ControlTarget::HeartPeriod => 60.0 / self.netlist.heart_rate_bpm,
        }
    }

    /// Sets every frozen-or-not effector's Δθ so its target's value
    /// Σ (θ0 + Δθ) is the target's current value, by moving the first
    /// effector of each target: after a target is set by hand, and when an
    /// effector is switched back on (it resumes from where the value is).
    fn resync_controllers(&self, state: &mut State) {
        for (c, st) in self.controllers.iter().zip(state.controllers.iter_mut()) {
            for (target, effectors) in &c.targets {
                let Some((&first, others)) = effectors.split_first() else { continue };
                let basal: f64 = effectors.iter().filter_map(|&k| c.law.effectors[k].basal).sum();
                let rest: f64 = others.iter().filter_map(|&k| st.delta.get(k)).sum();
                if let Some(d) = st.delta.get_mut(first) {
                    *d = self.target_value(*target) - basal - rest;
                }
            }
        }
    }

    /// Sets a controller parameter; on error nothing changes.
    fn set_controller_param(&mut self, k: usize, key: &str, value: f64, state: &mut State) -> Result<(), String> {
        let law = match &self.netlist.controllers[k].law {
            ControllerLaw::CarotidBaroreflex(law) => law,
            ControllerLaw::HeldtReflex(law) => {
                let mut law = law.clone();
                *law.param_mut(key).ok_or_else(|| format!("a Heldt reflex has no parameter {key}"))? = value;
                law.validate()?;
                self.netlist.controllers[k].law = ControllerLaw::HeldtReflex(law.clone());
                if let Some(r) = &mut self.reflex {
                    r.kernels = ReflexRuntime::kernels(&law);
                    r.law = law;
                }
                return Ok(());
            }
        };
        let mut law = law.clone();
        let slot = law.param_mut(key).ok_or_else(|| format!("a carotid baroreflex has no parameter {key}"))?;
        let was = *slot;
        *slot = value;
        law.validate()?;
        let switched_on = key.ends_with("on") || key == "enabled";
        self.netlist.controllers[k].law = ControllerLaw::CarotidBaroreflex(law.clone());
        if let Some(c) = self.controllers.get_mut(k) {
            c.rates = law.rates();
            c.law = law.clone();
        }
        if let Some(st) = state.controllers.get_mut(k) {
            st.history.ensure(law.longest_delay());
        }
        if switched_on && was == 0.0 && value != 0.0 {
            self.resync_controllers(state);
        }
        Ok(())
    }

    /// Advances every controller by `dt` (the step just taken, ending at
    /// `state.time`, with its new pressures) and writes its targets: the
    /// controllers' share of a step, run by [`crate::sim::Simulation`] after
    /// each scheme step (operator splitting; first order in dt). A
    /// controller advances once per [`CONTROL_INTERVAL_S`] (its sample
    /// rate), over the time gathered since it last did.
    pub fn control_step(&mut self, state: &mut State, dt: f64) {
        let Self { controllers, laws, conns, netlist, .. } = self;
        for (c, st) in controllers.iter().zip(state.controllers.iter_mut()) {
            st.since_update += dt;
            if st.since_update < CONTROL_INTERVAL_S - 0.5 * dt {
                continue;
            }
            let h = std::mem::take(&mut st.since_update);
            let p_cs = c.sinus_pressure_at(&state.pressures);
            let p_cp = c.cp_sensed.map_or(0.0, |i| state.pressures[i]);
            c.law.step(&c.rates, st, p_cs, p_cp, state.time, h, |k| c.frozen(k));
            write_targets(c, st, laws, conns, netlist, &mut state.clock);
        }
    }

    /// Writes every carotid baroreflex's targets from the effectors in
    /// `state` (what its last update wrote): a restored state's parameters.
    fn write_controller_targets(&mut self, state: &mut State) {
        let Self { controllers, laws, conns, netlist, .. } = self;
        for (c, st) in controllers.iter().zip(state.controllers.iter()) {
            write_targets(c, st, laws, conns, netlist, &mut state.clock);
        }
    }

    /// Calls `f(k, value)` for every controller target's current value, in
    /// the order of [`Self::controller_values`] (no allocation: the beat
    /// analysis calls it every step).
    #[inline]
    pub fn for_each_controller_value(&self, mut f: impl FnMut(usize, f64)) {
        let mut k = 0;
        for c in &self.controllers {
            for (target, _) in &c.targets {
                f(k, self.target_value(*target));
                k += 1;
            }
        }
    }

    /// Each controller's effector values by read-out name (`emax_lv`,
    /// `r_sp`, `vu_sv_ml`, `heart_period_s`, …): the targets' current values.
    pub fn controller_values(&self) -> Vec<(String, f64)> {
        let mut out = Vec::new();
        for c in &self.controllers {
            for (target, effectors) in &c.targets {
                let name = match target {
                    ControlTarget::HeartPeriod => "heart_period_s".to_string(),
                    ControlTarget::UnstressedVolume(_) => format!("{}_ml", c.law.effectors[effectors[0]].name),
                    _ => c.law.effectors[effectors[0]].name.clone(),
                };
                out.push((name, self.target_value(*target)));
            }
        }
        out
    }
}

impl Controller {
    #[inline]
    fn sinus_pressure_at(&self, pressures: &[f64]) -> f64 {
        if self.law.open_loop != 0.0 { self.law.carotid_pressure } else { pressures[self.sensed] }
    }
}

// ---- Posture (Heldt 2002: tilt, LBNP, sequestration) ----

impl Network {
    /// True if the model has a posture element (tilt, LBNP, sequestration).
    pub fn has_posture(&self) -> bool {
        self.posture.is_some()
    }

    /// True if something besides the scheme changes the model during a run
    /// (controllers, a posture): [`Self::dynamics_step`] must follow each step.
    pub fn has_dynamics(&self) -> bool {
        self.has_controllers() || self.posture.is_some()
    }

    /// The controllers' and the posture's share of a step of `dt` just
    /// taken (ending at `state.time`): see [`Self::control_step`] and
    /// [`Self::posture_step`].
    pub fn dynamics_step(&mut self, state: &mut State, dt: f64) {
        if self.has_controllers() {
            self.control_step(state, dt);
        }
        if self.posture.is_some() {
            self.posture_step(state, dt);
        }
        if self.reflex.is_some() {
            self.reflex_step(state, dt);
        }
    }

    /// True without a posture, or once its ramps have ended and no plasma
    /// moves (sequestration off, or nothing ever to sequester).
    fn posture_is_static(&self) -> bool {
        let (Some(p), Some(spec)) = (&self.posture, &self.netlist.posture) else { return true };
        let ramps_done = p.angle.done(p.now, spec.ramp_s) && p.lbnp.done(p.now, spec.ramp_s);
        let no_leak = spec.sequestration == 0.0 || (p.drive.from == 0.0 && p.drive.to == 0.0);
        ramps_done && p.drive.done(p.now, spec.ramp_s) && no_leak
    }

    /// Advances the posture to `state.time` after a step of `dt`: the bias
    /// pressures follow the tilt and LBNP ramps (operator splitting, first
    /// order in dt during a ramp, exact at rest), and the sequestered volume
    /// moves by its exact lag step, withdrawn from (returned to) the
    /// sequestration sites — Σ volumes + sequestered is unchanged.
    pub fn posture_step(&mut self, state: &mut State, dt: f64) {
        // Moving until this step (a ramp's last step lands exactly on its end value).
        let was_static = self.posture_is_static();
        let (Some(p), Some(spec)) = (&mut self.posture, &self.netlist.posture) else { return };
        let t1 = state.time;
        let t0 = t1 - dt;
        p.now = t1;
        if spec.sequestration != 0.0 || state.sequestered_ml != 0.0 {
            let (d0, d1) = (p.drive.linear(t0, spec.ramp_s), p.drive.linear(t1, spec.ramp_s));
            let v1 = lag_step(state.sequestered_ml, d0, d1, dt, spec.sequestration_tau_s);
            let moved = v1 - state.sequestered_ml;
            if moved != 0.0 && !p.leak.is_empty() {
                for &(i, w) in &p.leak {
                    state.volumes[i] -= moved * w;
                }
                state.sequestered_ml += moved;
            }
        }
        if !was_static {
            self.refresh_bias();
            self.compute_pressures(&state.volumes, state.activation, &mut state.pressures);
        }
    }

    /// The tilt angle α now \[deg\] (0 without a posture).
    pub fn tilt_angle_deg(&self) -> f64 {
        match (&self.posture, &self.netlist.posture) {
            (Some(p), Some(spec)) => p.angle.raised_cosine(p.now, spec.ramp_s),
            _ => 0.0,
        }
    }

    /// The LBNP level now \[mmHg\] (0 without a posture).
    pub fn lbnp_now_mmhg(&self) -> f64 {
        match (&self.posture, &self.netlist.posture) {
            (Some(p), Some(spec)) => p.lbnp.raised_cosine(p.now, spec.ramp_s),
            _ => 0.0,
        }
    }

    /// The last change of the tilt angle: (start \[s\], from \[deg\], to
    /// \[deg\]); `None` without a posture or before the first change.
    pub fn last_tilt_change(&self) -> Option<(f64, f64, f64)> {
        let p = self.posture.as_ref()?;
        (p.angle.start.is_finite() && p.angle.from != p.angle.to).then_some((p.angle.start, p.angle.from, p.angle.to))
    }

    /// The posture's parameters (`tilt.*`, `lbnp.pressure`, `sequestration.*`).
    fn posture_params(&self, spec: &Posture) -> Vec<(String, ParamInfo, f64)> {
        use super::elements::{
            LBNP, PMAX, SEQ_ENABLED, SEQ_TAU, SEQ_V70, SEQ_V85, THORACIC_DROP, TILT_ANGLE, TILT_RAMP,
        };
        let mut out = vec![
            (TILT_ANGLE.key.to_string(), TILT_ANGLE, spec.angle_deg),
            (TILT_RAMP.key.to_string(), TILT_RAMP, spec.ramp_s),
            (LBNP.key.to_string(), LBNP, spec.lbnp_mmhg),
            (SEQ_ENABLED.key.to_string(), SEQ_ENABLED, spec.sequestration),
            (SEQ_TAU.key.to_string(), SEQ_TAU, spec.sequestration_tau_s),
            (SEQ_V85.key.to_string(), SEQ_V85, spec.sequestration_85_ml),
            (SEQ_V70.key.to_string(), SEQ_V70, spec.sequestration_lbnp_70_ml),
        ];
        if spec.thoracic.is_some() {
            out.push((THORACIC_DROP.key.to_string(), THORACIC_DROP, spec.thoracic_drop_mmhg));
        }
        for h in &spec.hydrostatic {
            out.push((format!("tilt.pmax_{}", h.compartment), PMAX, h.pmax));
        }
        out
    }

    /// Sets a posture parameter at the state's time; `Ok(false)` if `path`
    /// is not one. A new angle or LBNP level ramps from the current one.
    fn set_posture_param(&mut self, path: &str, value: f64, state: &State) -> Result<bool, String> {
        let Some(spec) = &self.netlist.posture else { return Ok(false) };
        let mut spec = spec.clone();
        let now = state.time;
        let (angle_now, lbnp_now) = (self.tilt_angle_deg(), self.lbnp_now_mmhg());
        let drive_now = self.posture.as_ref().map_or(0.0, |p| p.drive.linear(now, spec.ramp_s));
        match path {
            "tilt.angle" => spec.angle_deg = value,
            "tilt.ramp_s" => spec.ramp_s = value,
            "lbnp.pressure" => spec.lbnp_mmhg = value,
            "sequestration.enabled" => spec.sequestration = value,
            "sequestration.time_constant" => spec.sequestration_tau_s = value,
            "sequestration.volume_85" => spec.sequestration_85_ml = value,
            "sequestration.volume_lbnp_70" => spec.sequestration_lbnp_70_ml = value,
            "tilt.thoracic_drop" if spec.thoracic.is_some() => spec.thoracic_drop_mmhg = value,
            _ => match path
                .strip_prefix("tilt.pmax_")
                .and_then(|n| spec.hydrostatic.iter_mut().find(|h| h.compartment == n))
            {
                Some(h) => h.pmax = value,
                None => return Ok(false),
            },
        }
        spec.validate()?;
        let drive_to = spec.drive_for(spec.angle_deg, spec.lbnp_mmhg);
        if let Some(p) = &mut self.posture {
            p.now = now;
            if spec.angle_deg != p.angle.to {
                p.angle = Ramp { from: angle_now, to: spec.angle_deg, start: now };
            }
            if spec.lbnp_mmhg != p.lbnp.to {
                p.lbnp = Ramp { from: lbnp_now, to: spec.lbnp_mmhg, start: now };
            }
            if drive_to != p.drive.to {
                p.drive = Ramp { from: drive_now, to: drive_to, start: now };
            }
        }
        self.netlist.posture = Some(spec);
        self.assemble_posture();
        Ok(true)
    }
}

// ---- Heldt's reflex (Heldt 2004 ch. 3: arterial and cardiopulmonary) ----

/// Heldt's reflex laid out: targets resolved, kernels sampled, the basal
/// (reflex-free) values of its targets and its running memory.
#[derive(Clone, Debug, PartialEq)]
struct ReflexRuntime {
    law: HeldtReflex,
    kernels: [Vec<f64>; 4],
    sensed: usize,
    /// Index into `external` of the thoracic pressure.
    thorax: usize,
    lv: usize,
    rv: usize,
    /// Per bed: (connection, veins compartment).
    beds: Vec<(usize, usize)>,
    /// Basal bed resistances and venous unstressed volumes.
    basal_r: Vec<f64>,
    basal_v0: Vec<f64>,
    /// Basal end-systolic compliances (LV, RV) \[ml/mmHg\].
    basal_ces: [f64; 2],
    /// What the reflex adds to each bed's R and V0 now.
    offset_r: Vec<f64>,
    offset_v0: Vec<f64>,
    offset_ces: [f64; 2],
    /// The R and V0 offsets are interpolated linearly between 16-Hz samples
    /// (Heldt 2004 ch. 3; docs/models/heldt.md, "Reflexes"): from these at the last sample ...
    from_r: Vec<f64>,
    from_v0: Vec<f64>,
    /// ... to these one sample interval later.
    to_r: Vec<f64>,
    to_v0: Vec<f64>,
    /// Time since the last sample \[s\] (∞ once the interpolation has ended).
    since_sample: f64,
    memory: HeldtReflexState,
}

/// What a shipped steady state keeps of Heldt's reflex
/// ([`super::steady_states`]); the rest follows from the model. The
/// 60-s error histories are kept as their means (their 960 samples each
/// would make the shipped file 30 times larger; the settle tolerance of a
/// sampled reflex, 1e-3, allows it).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ReflexSnapshot {
    /// What the reflex adds to each bed's resistance and venous V0, and to the Ces (LV, RV).
    pub offset_r: Vec<f64>,
    /// (see `offset_r`)
    pub offset_v0: Vec<f64>,
    /// (see `offset_r`)
    pub offset_ces: [f64; 2],
    /// The interpolation of the R and V0 offsets between two samples: from ...
    pub from_r: Vec<f64>,
    /// (see `from_r`)
    pub from_v0: Vec<f64>,
    /// ... to.
    pub to_r: Vec<f64>,
    /// (see `to_r`)
    pub to_v0: Vec<f64>,
    /// Time since the last sample \[s\] (`None`: the interpolation has ended).
    pub since_sample: Option<f64>,
    /// The open bin: its time \[s\] and ∫P dt (arterial, CP).
    pub bin_time: f64,
    /// (see `bin_time`)
    pub bin_sum: [f64; 2],
    /// The last 4 bin means (arterial, CP) and how many are filled.
    pub bins: [[f64; 4]; 2],
    /// (see `bins`)
    pub filled: usize,
    /// Mean of each error history (e_A, e_CP) over its length.
    pub error_means: [f64; 2],
    /// The filtered signals.
    pub x: [f64; 6],
}

impl Network {
    /// Heldt's reflex memory as a [`ReflexSnapshot`] (`None` without one).
    pub fn reflex_snapshot(&self) -> Option<ReflexSnapshot> {
        let r = self.reflex.as_ref()?;
        let m = &r.memory;
        let mean = |e: &std::collections::VecDeque<f64>| {
            if e.is_empty() { 0.0 } else { e.iter().sum::<f64>() / e.len() as f64 }
        };
        Some(ReflexSnapshot {
            offset_r: r.offset_r.clone(),
            offset_v0: r.offset_v0.clone(),
            offset_ces: r.offset_ces,
            from_r: r.from_r.clone(),
            from_v0: r.from_v0.clone(),
            to_r: r.to_r.clone(),
            to_v0: r.to_v0.clone(),
            since_sample: r.since_sample.is_finite().then_some(r.since_sample),
            bin_time: m.bin_time,
            bin_sum: m.bin_sum,
            bins: m.bins,
            filled: m.filled,
            error_means: [mean(&m.errors[0]), mean(&m.errors[1])],
            x: m.x,
        })
    }

    /// Puts back a [`ReflexSnapshot`] taken at a state with `beats` beats
    /// and the heart rate `heart_rate_bpm`, and the parameters it had
    /// written (bed R and V0, Ces, the heart rate). False (nothing changes)
    /// if it does not fit the model's reflex.
    pub fn restore_reflex(&mut self, snapshot: &ReflexSnapshot, beats: u64, heart_rate_bpm: f64) -> bool {
        let Self { reflex, laws, conns, netlist, .. } = self;
        let Some(r) = reflex else { return false };
        let n = r.beds.len();
        let lens = [
            &snapshot.offset_r,
            &snapshot.offset_v0,
            &snapshot.from_r,
            &snapshot.from_v0,
            &snapshot.to_r,
            &snapshot.to_v0,
        ];
        if lens.iter().any(|v| v.len() != n) || snapshot.filled > 4 || heart_rate_bpm.is_nan() || heart_rate_bpm <= 0.0
        {
            return false;
        }
        r.offset_r.clone_from(&snapshot.offset_r);
        r.offset_v0.clone_from(&snapshot.offset_v0);
        r.offset_ces = snapshot.offset_ces;
        r.from_r.clone_from(&snapshot.from_r);
        r.from_v0.clone_from(&snapshot.from_v0);
        r.to_r.clone_from(&snapshot.to_r);
        r.to_v0.clone_from(&snapshot.to_v0);
        r.since_sample = snapshot.since_sample.unwrap_or(f64::INFINITY);
        let len = super::elements::heldt_history_len();
        r.memory = HeldtReflexState {
            bin_time: snapshot.bin_time,
            bin_sum: snapshot.bin_sum,
            bins: snapshot.bins,
            filled: snapshot.filled,
            errors: snapshot.error_means.map(|e| std::iter::repeat_n(e, len).collect()),
            x: snapshot.x,
            beats,
        };
        netlist.heart_rate_bpm = heart_rate_bpm;
        // The parameters as the reflex's last step left them.
        for (k, &(j, i)) in r.beds.iter().enumerate() {
            let rv = (r.basal_r[k] + r.offset_r[k]).clamp(1e-3, CONTROLLED_RESISTANCE.1);
            let v0 = (r.basal_v0[k] + r.offset_v0[k]).clamp(CONTROLLED_VOLUME.0, CONTROLLED_VOLUME.1);
            for law in [&mut conns[j], &mut netlist.connections[j].law] {
                if let Some(slot) = law.resistance_mut() {
                    *slot = rv;
                }
            }
            for law in [&mut laws[i], &mut netlist.compartments[i].law] {
                if let Some(slot) = law.unstressed_volume_mut() {
                    *slot = v0;
                }
            }
        }
        for (k, (i, floor)) in [(r.lv, CES_FLOOR_LV), (r.rv, CES_FLOOR_RV)].into_iter().enumerate() {
            let ces = (r.basal_ces[k] + r.offset_ces[k]).max(floor);
            for law in [&mut laws[i], &mut netlist.compartments[i].law] {
                if let CompartmentLaw::Chamber(c) = law {
                    c.ees = (1.0 / ces).clamp(CONTROLLED_ELASTANCE.0, CONTROLLED_ELASTANCE.1);
                }
            }
        }
        true
    }

    /// A restored state's parameters: what its controllers' effectors and
    /// the heart rate (`heart_rate_bpm`, written by a reflex) say.
    pub fn restore_controlled(&mut self, state: &mut State, heart_rate_bpm: f64) {
        if self.has_controllers() && heart_rate_bpm > 0.0 {
            self.netlist.heart_rate_bpm = heart_rate_bpm;
        }
        self.write_controller_targets(state);
    }
}

impl ReflexRuntime {
    fn kernels(law: &HeldtReflex) -> [Vec<f64>; 4] {
        [law.para.kernel(), law.beta.kernel(), law.alpha_r.kernel(), law.alpha_v.kernel()]
    }
}

impl Network {
    fn assemble_reflex(&mut self) {
        let found = self.netlist.controllers.iter().find_map(|c| match &c.law {
            ControllerLaw::HeldtReflex(h) => Some(h.clone()),
            _ => None,
        });
        let Some(law) = found else {
            self.reflex = None;
            return;
        };
        let index = |n: &str| self.netlist.compartment_index(n).unwrap_or(0);
        let beds: Vec<(usize, usize)> = law
            .beds
            .iter()
            .map(|b| (self.netlist.connection_index(&b.resistance).unwrap_or(0), index(&b.veins)))
            .collect();
        let ces = |i: usize| match &self.laws[i] {
            CompartmentLaw::Chamber(c) if c.ees > 0.0 => 1.0 / c.ees,
            _ => 1.0,
        };
        let (lv, rv) = (index(&law.lv), index(&law.rv));
        let thorax = self.netlist.external_pressures.iter().position(|x| x.name == law.thoracic_pressure).unwrap_or(0);
        self.reflex = Some(ReflexRuntime {
            kernels: ReflexRuntime::kernels(&law),
            sensed: index(&law.arterial_sensed),
            thorax,
            lv,
            rv,
            basal_r: beds.iter().map(|&(j, _)| self.conns[j].resistance()).collect(),
            basal_v0: beds.iter().map(|&(_, i)| self.laws[i].unstressed_volume()).collect(),
            basal_ces: [ces(lv), ces(rv)],
            offset_r: vec![0.0; beds.len()],
            offset_v0: vec![0.0; beds.len()],
            offset_ces: [0.0; 2],
            from_r: vec![0.0; beds.len()],
            from_v0: vec![0.0; beds.len()],
            to_r: vec![0.0; beds.len()],
            to_v0: vec![0.0; beds.len()],
            since_sample: f64::INFINITY,
            beds,
            law,
            memory: HeldtReflexState::default(),
        });
    }

    /// After a target was set by hand: its basal value is the new value
    /// less what the reflex currently adds.
    fn rebase_reflex(&mut self) {
        let Some(r) = &mut self.reflex else { return };
        for (k, &(j, i)) in r.beds.iter().enumerate() {
            r.basal_r[k] = self.conns[j].resistance() - r.offset_r[k];
            r.basal_v0[k] = self.laws[i].unstressed_volume() - r.offset_v0[k];
        }
        for (k, i) in [r.lv, r.rv].into_iter().enumerate() {
            if let CompartmentLaw::Chamber(c) = &self.laws[i]
                && c.ees > 0.0
            {
                r.basal_ces[k] = 1.0 / c.ees - r.offset_ces[k];
            }
        }
    }

    /// The reflex's share of a step of `dt` (ending at `state.time`):
    /// samples the sensed pressures; at each 16-Hz sample refilters and
    /// writes the heart period, and starts moving the bed resistances and
    /// venous V0 linearly to their new values over the next sample interval
    /// (Heldt 2004 ch. 3; CVSim interpolates them the same way); at each beat
    /// onset writes the end-systolic compliances. Frozen while `enabled` is 0.
    fn reflex_step(&mut self, state: &mut State, dt: f64) {
        let sin_angle = self.posture.as_ref().map_or(0.0, |p| p.sin_angle);
        let p_j = self.junction_node_pressure(&state.pressures);
        let Self { reflex, laws, conns, netlist, external, .. } = self;
        let Some(r) = reflex else { return };
        if r.law.enabled == 0.0 {
            return;
        }
        let p_a = state.pressures[r.sensed] + r.law.carotid_offset * sin_angle;
        let p_th = external.get(r.thorax).map_or(0.0, |x| x.0);
        let p_cp = p_j.unwrap_or(0.0) - p_th;
        if r.memory.sample(&r.law, p_a, p_cp, dt) {
            r.memory.filter(&r.kernels);
            let x = r.memory.x;
            let period = (r.law.period + r.law.g_period_sympathetic * x[1] + r.law.g_period_parasympathetic * x[0])
                .clamp(MIN_HEART_PERIOD_S.max(0.25), MAX_HEART_PERIOD_S.min(3.0));
            // A NaN (clamp passes it through) would stop the beat clock: keep the
            // rate; the NaN reaches the state and the beat's health check.
            if period.is_finite() {
                netlist.heart_rate_bpm = 60.0 / period;
            }
            for (k, bed) in r.law.beds.iter().enumerate() {
                r.from_r[k] = r.offset_r[k];
                r.from_v0[k] = r.offset_v0[k];
                r.to_r[k] = r.law.g_r_arterial * x[2] + r.law.g_r_cardiopulmonary * x[3];
                r.to_v0[k] = bed.g_v_arterial * x[4] + bed.g_v_cardiopulmonary * x[5];
            }
            r.since_sample = 0.0;
        } else if r.since_sample.is_finite() {
            r.since_sample += dt;
        }
        if r.since_sample.is_finite() {
            // Linear from the last sample's values to the new ones over one interval.
            let w = (r.since_sample / REFLEX_INTERVAL_S).min(1.0);
            // The netlist's copy (what a saved scenario holds) at the interval's
            // ends only: the live laws are what the step and `params` read.
            let mirror = w == 0.0 || w >= 1.0;
            if w >= 1.0 {
                r.since_sample = f64::INFINITY;
            }
            for (k, &(j, i)) in r.beds.iter().enumerate() {
                r.offset_r[k] = r.from_r[k] + (r.to_r[k] - r.from_r[k]) * w;
                r.offset_v0[k] = r.from_v0[k] + (r.to_v0[k] - r.from_v0[k]) * w;
                let rv = (r.basal_r[k] + r.offset_r[k]).clamp(1e-3, CONTROLLED_RESISTANCE.1);
                let v0 = (r.basal_v0[k] + r.offset_v0[k]).clamp(CONTROLLED_VOLUME.0, CONTROLLED_VOLUME.1);
                if let Some(slot) = conns[j].resistance_mut() {
                    *slot = rv;
                }
                if let Some(slot) = laws[i].unstressed_volume_mut() {
                    *slot = v0;
                }
                if mirror {
                    if let Some(slot) = netlist.connections[j].law.resistance_mut() {
                        *slot = rv;
                    }
                    if let Some(slot) = netlist.compartments[i].law.unstressed_volume_mut() {
                        *slot = v0;
                    }
                }
            }
        }
        if state.clock.beats != r.memory.beats {
            r.memory.beats = state.clock.beats;
            let x_beta = r.memory.x[1];
            for (k, (i, gain, floor)) in
                [(r.lv, r.law.g_ces_lv, CES_FLOOR_LV), (r.rv, r.law.g_ces_rv, CES_FLOOR_RV)].into_iter().enumerate()
            {
                r.offset_ces[k] = gain * x_beta;
                let ces = (r.basal_ces[k] + r.offset_ces[k]).max(floor);
                for law in [&mut laws[i], &mut netlist.compartments[i].law] {
                    if let CompartmentLaw::Chamber(c) = law {
                        c.ees = (1.0 / ces).clamp(CONTROLLED_ELASTANCE.0, CONTROLLED_ELASTANCE.1);
                    }
                }
            }
        }
    }

    /// Heldt reflex read-outs (heart period, LV/RV Ces, filtered signals), if any.
    pub fn heldt_reflex_values(&self) -> Vec<(String, f64)> {
        let Some(r) = &self.reflex else { return Vec::new() };
        let ces = |i: usize| match &self.laws[i] {
            CompartmentLaw::Chamber(c) => 1.0 / c.ees,
            _ => f64::NAN,
        };
        let mut out = vec![
            ("heart_period_s".to_string(), 60.0 / self.netlist.heart_rate_bpm),
            ("ces_lv".to_string(), ces(r.lv)),
            ("ces_rv".to_string(), ces(r.rv)),
        ];
        for &(j, i) in &r.beds {
            out.push((format!("{}_resistance", self.connection_name(j)), self.conns[j].resistance()));
            out.push((format!("{}_v0_ml", self.compartment_name(i)), self.laws[i].unstressed_volume()));
        }
        out
    }
}
