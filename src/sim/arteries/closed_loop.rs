//! The 1D arterial tree in a closed loop with a beating heart: the thesis's six-compartment
//! circulation with its aortic compartment (and systemic resistance) replaced by a tree.
//!
//! ```text
//!  [vc] ─▷|─ tv ─▶ [rv: E(t)] ─▷|─ pv ─▶ [pa] ── R_pul ──▶ [pu] ─▷|─ mv ─▶ [lv: E(t)]
//!    ▲                                                                        │ av (diode + R)
//!    └──── Σ over the outlets: (P_c − P_vc)/R₂ ◀── Windkessels ◀── 1D tree ◀──┘ root
//! ```
//! **0D part** (clinical units, ml, mmHg, ml/s): the ventricles are the elastance chamber
//! of `elements/elastance_chamber.rs`, `P = e(t)·Ees·(V − Vd) + (1 − e(t))·Ped(V)`, with one
//! activation e(t) (the driver's shape at a fixed heart rate); vc, pa, pu are linear,
//! `P = V/C`; tricuspid, pulmonary and mitral valves are diodes with resistance,
//! `Q = max(0, ΔP/R)`; the pulmonary resistance `Q = ΔP/R`. All stepped at the tree's Δt
//! by forward Euler from the level-n pressures (their time constants R·C are ≥ 50 Δt; the
//! step is refused when one is not ≥ 2 Δt), except the aortic valve.
//!
//! **Aortic valve – ventricle – root, implicit.** After the tree's interior update the
//! root's outgoing characteristic gives `Q = a + b·P_root` (b > 0) at the new level. With
//! V* = V_lvⁿ + Δt·Q_mv and the valve a diode with resistance R_av:
//! ```text
//! open:  R_av·Q = P_lv(V* − Δt·Q, eⁿ⁺¹) − (Q − a)/b      (Newton; exact in one step
//!                                                         for a linear chamber)
//! shut:  Q = 0,  P_root = −a/b                           when P_lv(V*, eⁿ⁺¹) ≤ −a/b
//! ```
//! The open branch's residual is increasing in Q, and negative at Q = 0 exactly when
//! P_lv(V*) > −a/b: the sign test and the branch agree, so the valve never passes a
//! negative flow. V_lvⁿ⁺¹ = V* − Δt·Q.
//!
//! **Outlets → veins.** Every Windkessel's P_out is the vena cava's pressure at level n;
//! the vena cava receives Δt·Σ((P_cⁿ + P_cⁿ⁺¹)/2 − P_vc)/R₂, exactly the volume the
//! Crank–Nicolson capacitor update lets through R₂.
//!
//! **Volume.** V_total = V_lv + V_rv + V_vc + V_pa + V_pu + Σ_vessels ∫A dx + Σ C·P_c. Every
//! 0D flow leaves one compartment and enters another with the same value, the valve flow
//! leaves the ventricle as the root's boundary flow, the R₂ flows enter the vena cava as the
//! capacitors lose them, and the Lax–Wendroff interior is conservative; what is left is the
//! vessels' end half-cells, whose area comes from the characteristic closure rather than
//! from a flux balance (a truncation error, not round-off: it is what the volume check
//! measures).
//!
//! **Lumped reduction** ([`ArterialModel::Lumped`]): the tree replaced by one linear
//! compartment, compliance = the tree's Σ∫C_A dx + ΣC_wk at the initial state, volume =
//! the tree's initial volume at the initial pressure, emptying into the vena cava through
//! the parallel sum of the outlets' R₁ + R₂ — a two-element Windkessel, the tree's
//! long-wave limit. The same valve solve applies with b = C/Δt, a = −b·P(Vⁿ − Δt·Q_sys).

use serde::{Deserialize, Serialize};

use super::network::Outlet;
use super::readout::{PeriodicRun, SiteReadout, SiteTrace};
use super::tree::{ArterialTree, BuildOptions, Probe};
use super::{ArteryError, NetworkFile};
use crate::sim::driver::DriverShape;
use crate::sim::elements::{Edpvr, ElastanceChamber};
use crate::sim::units;

/// Newton iterations of the valve solve (a linear chamber needs one).
const VALVE_ITERATIONS: usize = 30;
/// The valve solve stops when the flow correction is below this \[ml/s\].
const VALVE_TOLERANCE_ML_S: f64 = 1e-11;
/// The loop's Δt as a fraction of the tree's initial stable step: the ejecting heart
/// drives the root's pressure and velocity above the open-loop inflows'.
pub const DT_FRACTION: f64 = 0.8;
/// The smallest R·C of an explicitly stepped 0D connection, in time steps.
const MIN_EXPLICIT_STEPS: f64 = 2.0;

/// A closed-loop file (`assets/arteries/loops/*.json`): a built-in 1D network and the 0D
/// rest of the circulation around it, clinical units.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClosedLoopFile {
    /// Short name (`six-adan56`).
    pub name: String,
    /// One paragraph: what the loop is.
    #[serde(default)]
    pub description: String,
    /// Where the inputs come from.
    #[serde(default)]
    pub source: String,
    /// The built-in network replacing the systemic arteries (its inflow is not used; its
    /// outlets' P_out become the vena cava's pressure).
    pub network: String,
    /// Heart rate \[bpm\] (fixed).
    pub heart_rate_bpm: f64,
    /// Activation shape (the 0D models' `driver`).
    pub driver: DriverShape,
    /// Left ventricle.
    pub lv: ElastanceChamber,
    /// Right ventricle.
    pub rv: ElastanceChamber,
    /// Compliances of the linear compartments \[ml/mmHg\].
    #[serde(rename = "compliances_ml_mmHg")]
    pub compliances: Compliances,
    /// Resistances \[mmHg·s/ml\].
    #[serde(rename = "resistances_mmHg_s_ml")]
    pub resistances: Resistances,
    /// Initial volumes \[ml\].
    #[serde(rename = "initial_volumes_ml")]
    pub initial_volumes: Volumes,
    /// Initial uniform pressure of the tree \[mmHg\].
    #[serde(rename = "p_init_mmHg")]
    pub p_init_mmhg: f64,
    /// Proximal and distal site of the pulse-wave velocity the read-outs report.
    #[serde(default)]
    pub pwv_sites: Option<(String, String)>,
}

/// Compliances of the 0D linear compartments \[ml/mmHg\].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Compliances {
    /// Systemic veins (vena cava).
    pub vc: f64,
    /// Pulmonary artery.
    pub pa: f64,
    /// Pulmonary veins.
    pub pu: f64,
}

/// Resistances of the 0D connections \[mmHg·s/ml\].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Resistances {
    /// Tricuspid valve.
    pub tv: f64,
    /// Pulmonary valve.
    pub pv: f64,
    /// Pulmonary circulation.
    pub pul: f64,
    /// Mitral valve.
    pub mv: f64,
    /// Aortic valve.
    pub av: f64,
}

/// Volumes of the 0D compartments \[ml\].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Volumes {
    /// Left ventricle.
    pub lv: f64,
    /// Right ventricle.
    pub rv: f64,
    /// Vena cava.
    pub vc: f64,
    /// Pulmonary artery.
    pub pa: f64,
    /// Pulmonary veins.
    pub pu: f64,
}

impl Volumes {
    fn total(&self) -> f64 {
        self.lv + self.rv + self.vc + self.pa + self.pu
    }
}

impl ClosedLoopFile {
    /// Parses and validates a closed-loop file from JSON text.
    pub fn from_json(text: &str) -> Result<Self, ArteryError> {
        let de = &mut serde_json::Deserializer::from_str(text);
        let file: Self = serde_path_to_error::deserialize(de)
            .map_err(|e| ArteryError::new(format!("closed-loop JSON: {} (at {})", e.inner(), e.path())))?;
        file.validate()?;
        Ok(file)
    }

    /// Checks the numbers (the network is checked when the loop is built).
    pub fn validate(&self) -> Result<(), ArteryError> {
        let err = |m: String| Err(ArteryError::new(format!("{}: {m}", self.name)));
        let positive = |x: f64| x.is_finite() && x > 0.0;
        if !(positive(self.heart_rate_bpm) && (20.0..=250.0).contains(&self.heart_rate_bpm)) {
            return err("heart_rate_bpm must be within 20…250".into());
        }
        if let Err(m) = self.driver.validate() {
            return err(m);
        }
        for (name, c) in [("lv", &self.lv), ("rv", &self.rv)] {
            if c.is_voigt() {
                return err(format!("{name}: a Voigt (k_r > 0) chamber is not supported in the closed loop"));
            }
            let edpvr_ok = match c.edpvr {
                Edpvr::Linear { eed, v0 } => positive(eed) && v0.is_finite(),
                Edpvr::Exponential { p0, lambda, v0 } => positive(p0) && positive(lambda) && v0.is_finite(),
            };
            if !(positive(c.ees) && c.vd.is_finite() && edpvr_ok) {
                return err(format!("{name}: Ees and the EDPVR's parameters must be positive and finite"));
            }
        }
        let c = &self.compliances;
        if ![c.vc, c.pa, c.pu].into_iter().all(positive) {
            return err("every compliance must be positive".into());
        }
        let r = &self.resistances;
        if ![r.tv, r.pv, r.pul, r.mv, r.av].into_iter().all(positive) {
            return err("every resistance must be positive".into());
        }
        let v = &self.initial_volumes;
        if ![v.lv, v.rv, v.vc, v.pa, v.pu].into_iter().all(|x| x.is_finite() && x >= 0.0) {
            return err("initial volumes must be zero or positive".into());
        }
        if !self.p_init_mmhg.is_finite() {
            return err("p_init_mmHg must be finite".into());
        }
        Ok(())
    }

    /// The period of a beat \[s\].
    pub fn period(&self) -> f64 {
        units::period_from_bpm(self.heart_rate_bpm)
    }
}

/// How the systemic arteries are modelled.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ArterialModel {
    /// The 1D tree.
    #[default]
    Tree,
    /// Its lumped (two-element Windkessel) reduction about the initial state.
    Lumped,
}

/// The tree's lumped reduction: one linear compartment into the vena cava.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LumpedArteries {
    /// Compliance \[ml/mmHg\].
    pub compliance_ml_mmhg: f64,
    /// Resistance to the vena cava \[mmHg·s/ml\].
    pub resistance_mmhg_s_ml: f64,
    /// Volume at the reference pressure \[ml\].
    pub reference_volume_ml: f64,
    /// Reference pressure \[mmHg\].
    pub reference_pressure_mmhg: f64,
    /// Volume \[ml\].
    pub volume_ml: f64,
}

impl LumpedArteries {
    /// Pressure \[mmHg\] at volume `v` \[ml\].
    pub fn pressure(&self, v: f64) -> f64 {
        self.reference_pressure_mmhg + (v - self.reference_volume_ml) / self.compliance_ml_mmhg
    }
}

#[derive(Clone, Debug)]
enum Arteries {
    Tree(Box<ArterialTree>),
    Lumped(LumpedArteries),
}

/// The flows of the last step \[ml/s\].
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct LoopFlows {
    /// Tricuspid valve.
    pub tv: f64,
    /// Pulmonary valve.
    pub pv: f64,
    /// Pulmonary circulation.
    pub pul: f64,
    /// Mitral valve.
    pub mv: f64,
    /// Aortic valve (into the root).
    pub av: f64,
    /// Out of the arteries into the vena cava.
    pub venous_return: f64,
}

/// A heart and 0D loop coupled to a 1D arterial tree (or to its lumped reduction).
#[derive(Clone, Debug)]
pub struct ClosedLoop {
    file: ClosedLoopFile,
    network: NetworkFile,
    arteries: Arteries,
    volumes: Volumes,
    flows: LoopFlows,
    activation: f64,
    /// Root (or lumped arterial) pressure \[mmHg\].
    p_root: f64,
    dt: f64,
    steps_per_beat: u64,
    steps: u64,
}

/// The implicit ventricle–valve–root step (module doc): the aortic valve's flow \[ml/s\]
/// and the root's pressure \[mmHg\], given the LV volume V* \[ml\] before ejection, the
/// activation at the new level, Δt \[s\], the valve's resistance \[mmHg·s/ml\] and the
/// root's relation `Q = a + b·P` (a in ml/s, b in ml/(s·mmHg), b > 0).
pub fn eject(
    lv: &ElastanceChamber,
    v_star: f64,
    activation: f64,
    dt: f64,
    r_av: f64,
    a: f64,
    b: f64,
) -> Result<(f64, f64), ArteryError> {
    let p_shut = -a / b;
    if lv.pressure(v_star, activation) <= p_shut {
        return Ok((0.0, p_shut));
    }
    let mut q = 0.0;
    for _ in 0..VALVE_ITERATIONS {
        let v = v_star - dt * q;
        let f = r_av * q - lv.pressure(v, activation) + (q - a) / b;
        let df = r_av + dt * lv.elastance_at(v, activation) + 1.0 / b;
        let step = f / df;
        q -= step;
        if !q.is_finite() {
            return Err(ArteryError::new("the aortic valve's solve broke down (non-finite flow)"));
        }
        if step.abs() < VALVE_TOLERANCE_ML_S {
            break;
        }
    }
    Ok((q.max(0.0), (q.max(0.0) - a) / b))
}

fn diode(dp: f64, r: f64) -> f64 {
    if dp > 0.0 { dp / r } else { 0.0 }
}

impl ClosedLoop {
    /// Builds the loop from its file; the network is the file's built-in one.
    pub fn new(file: &ClosedLoopFile, options: &BuildOptions, model: ArterialModel) -> Result<Self, ArteryError> {
        let network = super::network(&file.network)?;
        Self::with_network(file, &network, options, model)
    }

    /// Builds the loop around a given network (which replaces the file's `network`).
    pub fn with_network(
        file: &ClosedLoopFile,
        network: &NetworkFile,
        options: &BuildOptions,
        model: ArterialModel,
    ) -> Result<Self, ArteryError> {
        file.validate()?;
        let mut network = network.clone();
        network.topology()?;
        let v = file.initial_volumes;
        let p_vc = v.vc / file.compliances.vc;
        network.defaults.p_init_mmhg = Some(file.p_init_mmhg);
        for vessel in &mut network.vessels {
            match &mut vessel.outlet {
                Some(Outlet::Wk3 { p_out, .. } | Outlet::Resistance { p_out, .. }) => *p_out = p_vc,
                Some(Outlet::Absorbing) => {
                    return Err(ArteryError::new(format!(
                        "vessel {}: an absorbing outlet has nowhere to send its blood in a closed loop",
                        vessel.id
                    )));
                }
                None => {}
            }
        }
        let r_total = network
            .total_resistance()
            .ok_or_else(|| ArteryError::new("the network's outlets have no total resistance"))?;
        let mut tree = ArterialTree::new(&network, options)?;
        let period = file.period();
        let steps_per_beat = (period / (DT_FRACTION * tree.dt_stable())).ceil();
        let dt = period / steps_per_beat;
        tree.set_dt(dt)?;
        tree.set_outlet_pressure(units::pressure_to_si(p_vc));
        let arteries = match model {
            ArterialModel::Tree => Arteries::Tree(Box::new(tree)),
            ArterialModel::Lumped => {
                let volume = units::volume_from_si(tree.volume());
                Arteries::Lumped(LumpedArteries {
                    compliance_ml_mmhg: units::compliance_from_si(tree.compliance()),
                    resistance_mmhg_s_ml: r_total,
                    reference_volume_ml: volume,
                    reference_pressure_mmhg: file.p_init_mmhg,
                    volume_ml: volume,
                })
            }
        };
        let mut this = Self {
            file: file.clone(),
            network,
            arteries,
            volumes: v,
            flows: LoopFlows::default(),
            activation: 0.0,
            p_root: file.p_init_mmhg,
            dt,
            steps_per_beat: steps_per_beat as u64,
            steps: 0,
        };
        this.activation = this.activation_at(0);
        this.check_explicit_steps()?;
        Ok(this)
    }

    /// Refuses a Δt the explicit 0D connections would not be stable at.
    fn check_explicit_steps(&self) -> Result<(), ArteryError> {
        let stiffest = |c: &ElastanceChamber| match c.edpvr {
            Edpvr::Linear { eed, .. } => c.ees.max(eed),
            Edpvr::Exponential { .. } => c.ees,
        };
        let (f, c, r) = (&self.file, &self.file.compliances, &self.file.resistances);
        let e_lv = stiffest(&f.lv);
        let e_rv = stiffest(&f.rv);
        let e_art = match &self.arteries {
            Arteries::Lumped(l) => 1.0 / l.compliance_ml_mmhg,
            Arteries::Tree(_) => 0.0,
        };
        for (name, r, e) in [
            ("tricuspid valve", r.tv, 1.0 / c.vc + e_rv),
            ("pulmonary valve", r.pv, e_rv + 1.0 / c.pa),
            ("pulmonary resistance", r.pul, 1.0 / c.pa + 1.0 / c.pu),
            ("mitral valve", r.mv, 1.0 / c.pu + e_lv),
            ("lumped arteries", self.lumped().map_or(f64::INFINITY, |l| l.resistance_mmhg_s_ml), e_art + 1.0 / c.vc),
        ] {
            if r / e < MIN_EXPLICIT_STEPS * self.dt {
                return Err(ArteryError::new(format!(
                    "{name}: its time constant R·C = {:.2e} s is below {MIN_EXPLICIT_STEPS} time steps ({:.2e} s)",
                    r / e,
                    self.dt
                )));
            }
        }
        Ok(())
    }

    fn activation_at(&self, step: u64) -> f64 {
        let k = step % self.steps_per_beat;
        self.file.driver.activation(k as f64 * self.dt, self.file.period())
    }

    /// The loop's file.
    pub fn file(&self) -> &ClosedLoopFile {
        &self.file
    }

    /// The network (with its outlets' P_out set to the vena cava).
    pub fn network(&self) -> &NetworkFile {
        &self.network
    }

    /// The tree (`None` for the lumped reduction).
    pub fn tree(&self) -> Option<&ArterialTree> {
        match &self.arteries {
            Arteries::Tree(t) => Some(t),
            Arteries::Lumped(_) => None,
        }
    }

    /// The lumped arteries (`None` for the tree).
    pub fn lumped(&self) -> Option<&LumpedArteries> {
        match &self.arteries {
            Arteries::Lumped(l) => Some(l),
            Arteries::Tree(_) => None,
        }
    }

    /// Time step \[s\].
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Steps per beat.
    pub fn steps_per_beat(&self) -> u64 {
        self.steps_per_beat
    }

    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Simulated time \[s\].
    pub fn time(&self) -> f64 {
        self.steps as f64 * self.dt
    }

    /// The 0D volumes \[ml\].
    pub fn volumes(&self) -> &Volumes {
        &self.volumes
    }

    /// The flows of the last step \[ml/s\].
    pub fn flows(&self) -> &LoopFlows {
        &self.flows
    }

    /// The activation e(t) now.
    pub fn activation(&self) -> f64 {
        self.activation
    }

    /// Left-ventricular pressure \[mmHg\].
    pub fn p_lv(&self) -> f64 {
        self.file.lv.pressure(self.volumes.lv, self.activation)
    }

    /// Root (aortic inlet) pressure \[mmHg\]; the lumped compartment's pressure.
    pub fn p_root(&self) -> f64 {
        self.p_root
    }

    /// The 0D pressures \[mmHg\]: (rv, pa, pu, vc).
    pub fn pressures(&self) -> (f64, f64, f64, f64) {
        let (v, c) = (&self.volumes, &self.file.compliances);
        (self.file.rv.pressure(v.rv, self.activation), v.pa / c.pa, v.pu / c.pu, v.vc / c.vc)
    }

    /// Blood volume \[ml\]: the 0D compartments plus Σ∫A dx of the vessels plus the
    /// Windkessels' C·P_c (or the lumped compartment's volume).
    pub fn total_volume(&self) -> f64 {
        self.volumes.total()
            + match &self.arteries {
                Arteries::Tree(t) => units::volume_from_si(t.volume()),
                Arteries::Lumped(l) => l.volume_ml,
            }
    }

    /// One step. On failure the state is left as it was before the step.
    pub fn step(&mut self) -> Result<(), ArteryError> {
        let dt = self.dt;
        let e1 = self.activation_at(self.steps + 1);
        let (f, r) = (&self.file, self.file.resistances);
        let (p_rv, p_pa, p_pu, p_vc) = self.pressures();
        let p_lv = self.p_lv();
        let mut flows = LoopFlows {
            tv: diode(p_vc - p_rv, r.tv),
            pv: diode(p_rv - p_pa, r.pv),
            pul: (p_pa - p_pu) / r.pul,
            mv: diode(p_pu - p_lv, r.mv),
            ..LoopFlows::default()
        };
        let v_star = self.volumes.lv + dt * flows.mv;
        let lv = &f.lv;
        let p_root;
        match &mut self.arteries {
            Arteries::Tree(tree) => {
                tree.set_outlet_pressure(units::pressure_to_si(p_vc));
                let mut solved = (0.0, 0.0);
                tree.step_with_root(&mut |a, b| {
                    let (a, b) = (units::flow_from_si(a), units::conductance_from_si(b));
                    solved = eject(lv, v_star, e1, dt, r.av, a, b)?;
                    Ok((units::pressure_to_si(solved.1), units::flow_to_si(solved.0)))
                })?;
                flows.av = solved.0;
                p_root = solved.1;
                flows.venous_return = units::flow_from_si(tree.outflow());
            }
            Arteries::Lumped(l) => {
                flows.venous_return = (l.pressure(l.volume_ml) - p_vc) / l.resistance_mmhg_s_ml;
                let b = l.compliance_ml_mmhg / dt;
                let a = -b * l.pressure(l.volume_ml - dt * flows.venous_return);
                let (q, p) = eject(lv, v_star, e1, dt, r.av, a, b)?;
                flows.av = q;
                p_root = p;
                l.volume_ml += dt * (q - flows.venous_return);
            }
        }
        let v = &mut self.volumes;
        v.lv = v_star - dt * flows.av;
        v.rv += dt * (flows.tv - flows.pv);
        v.pa += dt * (flows.pv - flows.pul);
        v.pu += dt * (flows.pul - flows.mv);
        v.vc += dt * (flows.venous_return - flows.tv);
        self.flows = flows;
        self.p_root = p_root;
        self.activation = e1;
        self.steps += 1;
        Ok(())
    }

    /// Runs `beats` whole beats from the current state and records the last one.
    pub fn run_beats(&mut self, beats: u64, probes: &[(String, Probe)]) -> Result<LoopRun, ArteryError> {
        if beats == 0 {
            return Err(ArteryError::new("run at least one beat"));
        }
        let n = self.steps_per_beat;
        let mut traces: Vec<SiteTrace> = probes.iter().map(|(name, p)| SiteTrace::new(name, *p)).collect();
        let mut previous_sites: Vec<Vec<f64>> = vec![Vec::new(); probes.len()];
        let mut beat = BeatTrace::default();
        let mut previous = BeatTrace::default();
        let mut min_areas = vec![f64::INFINITY; self.tree().map_or(0, ArterialTree::node_count)];
        let mut volume_changes = Vec::with_capacity(beats as usize);
        let mut summaries = Vec::with_capacity(beats as usize);
        for k in 0..beats {
            let v0 = self.total_volume();
            previous = std::mem::take(&mut beat);
            for (tr, prev) in traces.iter_mut().zip(&mut previous_sites) {
                *prev = std::mem::take(&mut tr.p);
                tr.clear();
            }
            let last_two = k + 2 >= beats;
            for _ in 0..n {
                self.step()?;
                beat.push(self);
                if let Some(tree) = self.tree() {
                    if last_two {
                        for tr in &mut traces {
                            tr.push(tree);
                        }
                    }
                    if k + 1 == beats {
                        for (m, a) in min_areas.iter_mut().zip(tree.node_areas()) {
                            *m = m.min(*a);
                        }
                    }
                }
            }
            let v1 = self.total_volume();
            volume_changes.push((v1 - v0) / v0);
            summaries.push(beat.summary(self.file.period()));
        }
        let site_residual = traces
            .iter()
            .zip(&previous_sites)
            .flat_map(|(tr, prev)| tr.p.iter().zip(prev).map(|(a, b)| units::pressure_from_si((a - b).abs())))
            .fold(0.0, f64::max);
        let root_residual = beat.p_root.iter().zip(&previous.p_root).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        let residual = if beats > 1 { site_residual.max(root_residual) } else { f64::NAN };
        Ok(LoopRun {
            beats,
            summaries,
            residual_mmhg: residual,
            volume_changes,
            last_beat: beat,
            sites: PeriodicRun { beats, traces, residual_mmhg: site_residual, min_areas },
        })
    }

    /// The probe of a site of the network (`None` for the lumped reduction or an unknown
    /// site).
    pub fn site(&self, name: &str) -> Option<Probe> {
        self.tree()?.site(name)
    }

    /// Probes at every site of the network.
    pub fn all_sites(&self) -> Vec<(String, Probe)> {
        self.network.sites.keys().filter_map(|s| Some((s.clone(), self.site(s)?))).collect()
    }
}

/// One beat's heart and root samples, one after every step.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BeatTrace {
    /// Time \[s\].
    pub t: Vec<f64>,
    /// LV volume \[ml\].
    pub v_lv: Vec<f64>,
    /// LV pressure \[mmHg\].
    pub p_lv: Vec<f64>,
    /// Root (aortic inlet) pressure \[mmHg\].
    pub p_root: Vec<f64>,
    /// Aortic valve flow \[ml/s\].
    pub q_av: Vec<f64>,
    /// Flow into the vena cava \[ml/s\].
    pub q_venous: Vec<f64>,
    /// Vena cava pressure \[mmHg\].
    pub p_vc: Vec<f64>,
    /// Pulmonary artery pressure \[mmHg\].
    pub p_pa: Vec<f64>,
}

impl BeatTrace {
    fn push(&mut self, lp: &ClosedLoop) {
        let (_, p_pa, _, p_vc) = lp.pressures();
        self.t.push(lp.time());
        self.v_lv.push(lp.volumes.lv);
        self.p_lv.push(lp.p_lv());
        self.p_root.push(lp.p_root);
        self.q_av.push(lp.flows.av);
        self.q_venous.push(lp.flows.venous_return);
        self.p_vc.push(p_vc);
        self.p_pa.push(p_pa);
    }

    /// The beat's read-outs (`period` \[s\]).
    pub fn summary(&self, period: f64) -> BeatSummary {
        let n = self.t.len().max(1) as f64;
        let mean = |x: &[f64]| x.iter().sum::<f64>() / n;
        let max = |x: &[f64]| x.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let min = |x: &[f64]| x.iter().copied().fold(f64::INFINITY, f64::min);
        let sv = mean(&self.q_av) * period;
        let edv = max(&self.v_lv);
        BeatSummary {
            cardiac_output_l_min: units::ml_per_s_to_l_per_min(mean(&self.q_av)),
            stroke_volume_ml: sv,
            edv_ml: edv,
            esv_ml: min(&self.v_lv),
            ejection_fraction_percent: units::fraction_to_percent(sv / edv),
            p_lv_max_mmhg: max(&self.p_lv),
            root_sys_mmhg: max(&self.p_root),
            root_dia_mmhg: min(&self.p_root),
            root_mean_mmhg: mean(&self.p_root),
            venous_return_l_min: units::ml_per_s_to_l_per_min(mean(&self.q_venous)),
            p_vc_mean_mmhg: mean(&self.p_vc),
            p_pa_mean_mmhg: mean(&self.p_pa),
        }
    }
}

/// The read-outs of one beat of the loop (clinical units).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct BeatSummary {
    /// Cardiac output (mean aortic valve flow) \[L/min\].
    pub cardiac_output_l_min: f64,
    /// Stroke volume \[ml\].
    pub stroke_volume_ml: f64,
    /// End-diastolic (largest) LV volume \[ml\].
    pub edv_ml: f64,
    /// End-systolic (smallest) LV volume \[ml\].
    pub esv_ml: f64,
    /// Ejection fraction SV/EDV \[%\].
    pub ejection_fraction_percent: f64,
    /// Peak LV pressure \[mmHg\].
    pub p_lv_max_mmhg: f64,
    /// Systolic root pressure \[mmHg\].
    pub root_sys_mmhg: f64,
    /// Diastolic root pressure \[mmHg\].
    pub root_dia_mmhg: f64,
    /// Mean root pressure \[mmHg\].
    pub root_mean_mmhg: f64,
    /// Mean flow into the vena cava \[L/min\].
    pub venous_return_l_min: f64,
    /// Mean vena cava pressure \[mmHg\].
    pub p_vc_mean_mmhg: f64,
    /// Mean pulmonary artery pressure \[mmHg\].
    pub p_pa_mean_mmhg: f64,
}

/// A run of whole beats of the loop.
#[derive(Clone, Debug, PartialEq)]
pub struct LoopRun {
    /// Beats run.
    pub beats: u64,
    /// Every beat's read-outs.
    pub summaries: Vec<BeatSummary>,
    /// max |P(t) − P(t − T)| over the last beat, the root and the sites \[mmHg\].
    pub residual_mmhg: f64,
    /// Every beat's relative change of the blood volume, ΔV_total/V_total.
    pub volume_changes: Vec<f64>,
    /// The last beat's heart and root samples.
    pub last_beat: BeatTrace,
    /// The last beat at the sites (tree only), as an open-loop periodic run.
    pub sites: PeriodicRun,
}

impl LoopRun {
    /// The largest |ΔV_total|/V_total of a beat of the run.
    pub fn max_volume_change(&self) -> f64 {
        self.volume_changes.iter().fold(0.0, |m, v| m.max(v.abs()))
    }

    /// The last beat's read-outs.
    pub fn last(&self) -> Option<&BeatSummary> {
        self.summaries.last()
    }

    /// The read-outs of a site on the last beat.
    pub fn site(&self, name: &str, period: f64) -> Option<SiteReadout> {
        let trace = self.sites.traces.iter().find(|t| t.name == name)?;
        SiteReadout::of_beat(trace, period)
    }
}
