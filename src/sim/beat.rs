//! Per-beat analysis: clinical read-outs and the periodic-steady-state test.
//!
//! A [`BeatAnalyzer`] is fed every accepted step and closes a
//! [`BeatSummary`] each time the beat clock fires. Definitions (docs/models/README.md, "Read-outs"):
//! ```text
//! EDV, ESV   largest and smallest ventricular volume in the beat
//! SV         EDV − ESV;   EF = SV / EDV
//! forward SV net volume through the outflow valve (forward − backflow)
//! CO         forward SV × HR                         \[L/min\]
//! EDP        pressure of the relaxed ventricle at EDV: every pressure law
//!            evaluated at the volumes of the moment of EDV with the activation
//!            at 0 (septum and pericardium included), i.e. the EDPVR at EDV,
//!            the loop's lower right corner. Not at the inflow valve's
//!            closure: without an atrium (`three`, `six`) that valve shuts
//!            only once the contracting ventricle passes the venous pressure
//!            (activation already rising), so its closure reads the veins
//!            (≈ 11 mmHg) while the loop's filling limb and the EDPVR sit near 0.
//! Pes        ventricular pressure when the outflow valve closes (else at ESV)
//! SBP/DBP/MAP max, min, time-mean pressure of the artery downstream
//! stroke work  −∮ P dV, the PV-loop area             \[mmHg·ml\]
//! Ea         Pes / SV;   coupling Ees / Ea
//! PP         SBP − DBP (pulse pressure)
//! gradients  outflow valve (`av_`, `pulv_`): peak and time-mean of P_ventricle − P_artery
//!            while it is open (ejection); inflow valve (`mv_`, `tv_`): time-mean of
//!            P_atrium − P_ventricle while it is open (filling)
//! effectors  beat means of a controller's targets (`emax_lv`, `r_sp`, `vu_sv_ml`,
//!            `heart_period_s`, …), on models with a reflex
//! CVP, PAWP  (models with a right ventricle) time-mean pressure upstream of
//!            the tricuspid and of the mitral valve (`cvp_mmhg`, `pawp_mmhg`)
//! RF         clinical regurgitant fractions (`mr_rf`, `ar_rf`, `tr_rf`, `pr_rf`):
//!            inflow valve  backflow / (forward through the outflow + backflow through the inflow)
//!            outflow valve backflow / forward through the valve
//! phases     isovolumic contraction  inflow closes → outflow opens
//!            ejection                outflow opens → outflow closes
//!            isovolumic relaxation   outflow closes → inflow opens
//!            filling                 inflow opens (first time after ejection) → inflow closes
//!                                    (across the beat end; diastasis included)
//! ```
//! Steady state: the largest change of any compartment volume between
//! consecutive beat starts, relative to the loop's volume, below a tolerance.

use std::collections::BTreeMap;

use super::elements::CompartmentLaw;
use super::network::{CouplingReadout, HeartSide, Network, State};
use super::schemes::{LANES, StepReport, StepRow};

/// Default periodic-steady-state tolerance (relative volume change per beat).
pub const STEADY_STATE_TOLERANCE: f64 = 1e-6;

/// Pressure and volume statistics of one compartment over a beat.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SiteStats {
    /// min P \[mmHg\].
    pub p_min: f64,
    /// max P \[mmHg\].
    pub p_max: f64,
    /// time-mean P \[mmHg\].
    pub p_mean: f64,
    /// min V \[ml\].
    pub v_min: f64,
    /// max V \[ml\].
    pub v_max: f64,
    /// time-mean V \[ml\].
    pub v_mean: f64,
}

/// Flow statistics of one connection over a beat.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FlowStats {
    /// Volume carried forward \[ml\].
    pub forward_ml: f64,
    /// Volume carried backward \[ml\] (≥ 0).
    pub backward_ml: f64,
    /// Peak forward flow \[ml/s\].
    pub q_max: f64,
    /// Time-mean flow \[ml/s\].
    pub q_mean: f64,
}

/// Valve timings within a beat, seconds from the beat's start.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ValveTimes {
    /// Inflow valve closes (end-diastole).
    pub inflow_close: Option<f64>,
    /// Outflow valve opens.
    pub outflow_open: Option<f64>,
    /// Outflow valve closes (end-systole).
    pub outflow_close: Option<f64>,
    /// Inflow valve opens.
    pub inflow_open: Option<f64>,
}

/// Read-outs of one ventricle over a beat.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SideMetrics {
    /// EDV \[ml\].
    pub edv: f64,
    /// ESV \[ml\].
    pub esv: f64,
    /// SV = EDV − ESV \[ml\].
    pub sv: f64,
    /// Net forward volume through the outflow valve \[ml\].
    pub forward_sv: f64,
    /// EF (fraction).
    pub ef: f64,
    /// CO \[L/min\], net of backflow.
    pub co_l_min: f64,
    /// EDP \[mmHg\]: the relaxed ventricle's pressure at EDV (on the EDPVR).
    pub edp: f64,
    /// End-systolic pressure \[mmHg\].
    pub esp: f64,
    /// Stroke work \[mmHg·ml\].
    pub stroke_work: f64,
    /// Ea = Pes/SV \[mmHg/ml\].
    pub ea: f64,
    /// Ees/Ea.
    pub ees_over_ea: f64,
    /// Artery systolic pressure \[mmHg\].
    pub systolic: f64,
    /// Artery diastolic pressure \[mmHg\].
    pub diastolic: f64,
    /// Artery mean pressure \[mmHg\].
    pub mean_arterial: f64,
    /// Peak ventricular minus peak arterial pressure \[mmHg\].
    pub peak_gradient: f64,
    /// Backflow through the outflow valve / its forward volume.
    pub outflow_regurgitant_fraction: f64,
    /// Backflow through the inflow valve / forward SV through the outflow.
    pub inflow_regurgitant_fraction: f64,
    /// Clinical inflow-valve (mitral / tricuspid) regurgitant fraction:
    /// regurgitant volume / total ventricular stroke volume, the total being
    /// the forward volume through the outflow valve plus the backflow through
    /// the inflow valve.
    pub inflow_regurgitant_fraction_clinical: f64,
    /// Valve events.
    pub times: ValveTimes,
    /// Peak P_ventricle − P_artery while the outflow valve is open \[mmHg\] (NaN if it never opens).
    pub outflow_gradient_peak: f64,
    /// Time-mean P_ventricle − P_artery while the outflow valve is open \[mmHg\].
    pub outflow_gradient_mean: f64,
    /// Time-mean P_atrium − P_ventricle while the inflow valve is open \[mmHg\].
    pub inflow_gradient_mean: f64,
}

impl SideMetrics {
    /// The four phase durations \[s\]: (isovolumic contraction, ejection,
    /// isovolumic relaxation, filling), where the valve events exist.
    pub fn phases(&self, beat_duration: f64) -> [Option<f64>; 4] {
        let ValveTimes { inflow_close, outflow_open, outflow_close, inflow_open } = self.times;
        let diff = |a: Option<f64>, b: Option<f64>| match (a, b) {
            (Some(a), Some(b)) => Some((b - a).rem_euclid(beat_duration)),
            _ => None,
        };
        [
            diff(inflow_close, outflow_open),
            diff(outflow_open, outflow_close),
            diff(outflow_close, inflow_open),
            diff(inflow_open, inflow_close),
        ]
    }
}

/// Everything measured over one beat.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BeatSummary {
    /// Beat number (0 = the first).
    pub index: u64,
    /// Simulated time at its start \[s\].
    pub start_time: f64,
    /// Duration \[s\].
    pub duration: f64,
    /// Per compartment.
    pub sites: Vec<SiteStats>,
    /// Per connection.
    pub flows: Vec<FlowStats>,
    /// Left ventricle read-outs.
    pub left: Option<SideMetrics>,
    /// Right ventricle read-outs.
    pub right: Option<SideMetrics>,
    /// Compartment volumes at the beat's start \[ml\].
    pub start_volumes: Vec<f64>,
    /// Compartment volumes at its end \[ml\].
    pub end_volumes: Vec<f64>,
    /// Largest |V_end − V_start| relative to the loop volume.
    pub periodicity_error: f64,
    /// Septum and pericardium statistics (models with couplings).
    pub coupling: Option<CouplingStats>,
    /// Beat means of the controllers' targets, by read-out name (models with a reflex).
    pub controls: Vec<(String, f64)>,
}

impl BeatSummary {
    /// Heart rate of this beat \[bpm\].
    pub fn heart_rate_bpm(&self) -> f64 {
        if self.duration > 0.0 { 60.0 / self.duration } else { 0.0 }
    }

    /// The CLI's `metrics` object: clinical read-outs and per-site statistics.
    /// Missing values (no valve event, no ventricle) are `None`.
    pub fn metrics(&self, network: &Network) -> BTreeMap<String, Option<f64>> {
        let mut m = BTreeMap::new();
        let finite = |v: f64| if v.is_finite() { Some(v) } else { None };
        m.insert("hr_bpm".to_string(), finite(self.heart_rate_bpm()));
        let mut side = |prefix: &str, s: &Option<SideMetrics>| {
            let keys: [(&str, Option<f64>); 18] = match s {
                Some(s) => [
                    ("sv_ml", Some(s.sv)),
                    ("forward_sv_ml", Some(s.forward_sv)),
                    ("ef", finite(s.ef)),
                    ("co_l_min", Some(s.co_l_min)),
                    ("edv_ml", Some(s.edv)),
                    ("esv_ml", Some(s.esv)),
                    ("edp_mmhg", Some(s.edp)),
                    ("esp_mmhg", Some(s.esp)),
                    ("stroke_work_mmhg_ml", Some(s.stroke_work)),
                    ("ea_mmhg_per_ml", finite(s.ea)),
                    ("ees_ea", finite(s.ees_over_ea)),
                    ("sbp_mmhg", Some(s.systolic)),
                    ("dbp_mmhg", Some(s.diastolic)),
                    ("map_mmhg", Some(s.mean_arterial)),
                    ("pp_mmhg", Some(s.systolic - s.diastolic)),
                    ("peak_gradient_mmhg", Some(s.peak_gradient)),
                    ("outflow_regurgitant_fraction", finite(s.outflow_regurgitant_fraction)),
                    ("inflow_regurgitant_fraction", finite(s.inflow_regurgitant_fraction)),
                ],
                None => return,
            };
            for (k, v) in keys {
                m.insert(format!("{prefix}{k}"), v);
            }
            let t = s.as_ref().map(|s| s.times).unwrap_or_default();
            for (k, v) in [
                ("inflow_close_s", t.inflow_close),
                ("outflow_open_s", t.outflow_open),
                ("outflow_close_s", t.outflow_close),
                ("inflow_open_s", t.inflow_open),
            ] {
                m.insert(format!("{prefix}{k}"), v);
            }
            let phases = s.as_ref().map(|s| s.phases(self.duration)).unwrap_or([None; 4]);
            for (k, v) in ["ivc_s", "ejection_s", "ivr_s", "filling_s"].into_iter().zip(phases) {
                m.insert(format!("{prefix}{k}"), v);
            }
        };
        side("", &self.left);
        side("rv_", &self.right);
        // With a right heart: the mean pressures upstream of the two inflow
        // valves, what a right-heart catheter reads as CVP and as wedge (LA).
        let roles = network.roles();
        if let Some(right) = roles.right {
            let mean = |a: Option<usize>| a.and_then(|a| self.sites.get(a)).and_then(|s| finite(s.p_mean));
            m.insert("cvp_mmhg".to_string(), mean(right.atrium));
            m.insert("pawp_mmhg".to_string(), mean(roles.left.and_then(|l| l.atrium)));
        }
        self.insert_regurgitant_fractions(network, &mut m);
        for (i, s) in self.sites.iter().enumerate() {
            if network.compartment_laws()[i].is_boundary() {
                continue;
            }
            let name = network.compartment_name(i);
            for (k, v) in [
                ("p_max_mmhg", s.p_max),
                ("p_min_mmhg", s.p_min),
                ("p_mean_mmhg", s.p_mean),
                ("v_max_ml", s.v_max),
                ("v_min_ml", s.v_min),
                ("v_mean_ml", s.v_mean),
                ("p_amp_mmhg", s.p_max - s.p_min),
                ("v_amp_ml", s.v_max - s.v_min),
            ] {
                m.insert(format!("{name}_{k}"), finite(v));
            }
        }
        if let Some(c) = &self.coupling {
            c.insert_metrics(&mut m);
        }
        for (name, value) in &self.controls {
            m.insert(name.clone(), finite(*value));
        }
        m
    }
}

/// Largest |pressure| \[mmHg\] a plausible beat's read-outs may show.
pub const PLAUSIBLE_PRESSURE_MMHG: f64 = 1000.0;
/// Volumes may dip this far below zero \[ml\] (rounding) and still count as ≥ 0.
pub const VOLUME_ROUNDING_ML: f64 = 1e-6;

impl BeatSummary {
    /// The single plausibility check of a beat's read-outs, before anything
    /// shows them: every volume, pressure and flow finite, volumes ≥ 0,
    /// pressures within ±[`PLAUSIBLE_PRESSURE_MMHG`], EDV ≥ ESV ≥ 0 so that EF ∈ [0, 1].
    /// Ratios whose denominator may legitimately vanish (Ea, Ees/Ea, the
    /// regurgitant fractions) are not checked: the read-outs show them as missing.
    /// The error says which read-out is implausible and its value.
    pub fn check_physical(&self) -> Result<(), String> {
        self.check_physical_named(&|i| format!("compartment {i}"), &|j| format!("connection {j}"))
    }

    /// [`Self::check_physical`], naming compartments and connections as the model does.
    pub fn check_physical_in(&self, network: &Network) -> Result<(), String> {
        self.check_physical_named(&|i| format!("\"{}\"", network.compartment_name(i)), &|j| {
            format!("\"{}\"", network.connection_name(j))
        })
    }

    fn check_physical_named(
        &self,
        site: &dyn Fn(usize) -> String,
        conn: &dyn Fn(usize) -> String,
    ) -> Result<(), String> {
        let finite = |what: &str, v: f64| if v.is_finite() { Ok(()) } else { Err(format!("{what} = {v}")) };
        let pressure = |what: &str, v: f64| {
            finite(what, v)?;
            if v.abs() <= PLAUSIBLE_PRESSURE_MMHG {
                Ok(())
            } else {
                Err(format!("{what} = {v:.3e} mmHg, beyond ±{PLAUSIBLE_PRESSURE_MMHG} mmHg"))
            }
        };
        let volume = |what: &str, v: f64| {
            finite(what, v)?;
            if v >= -VOLUME_ROUNDING_ML { Ok(()) } else { Err(format!("{what} = {v:.3e} ml, a negative volume")) }
        };
        finite("beat duration", self.duration)?;
        finite("periodicity error", self.periodicity_error)?;
        for (i, s) in self.sites.iter().enumerate() {
            for (what, v) in [("p_min", s.p_min), ("p_max", s.p_max), ("p_mean", s.p_mean)] {
                pressure(&format!("{} {what}", site(i)), v)?;
            }
            for (what, v) in [("v_min", s.v_min), ("v_max", s.v_max), ("v_mean", s.v_mean)] {
                finite(&format!("{} {what}", site(i)), v)?;
            }
        }
        for (j, f) in self.flows.iter().enumerate() {
            for (what, v) in
                [("forward", f.forward_ml), ("backward", f.backward_ml), ("q_max", f.q_max), ("q_mean", f.q_mean)]
            {
                finite(&format!("{} {what}", conn(j)), v)?;
            }
        }
        for (side, m) in [("LV", &self.left), ("RV", &self.right)] {
            let Some(m) = m else { continue };
            volume(&format!("{side} EDV"), m.edv)?;
            volume(&format!("{side} ESV"), m.esv)?;
            if m.esv > m.edv {
                return Err(format!("{side} ESV {:.3e} ml above EDV {:.3e} ml", m.esv, m.edv));
            }
            if m.edv > 0.0 && !(0.0..=1.0).contains(&m.ef) {
                return Err(format!("{side} EF = {:.4e}, outside [0, 1]", m.ef));
            }
            for (what, v) in
                [("EDP", m.edp), ("ESP", m.esp), ("SBP", m.systolic), ("DBP", m.diastolic), ("MAP", m.mean_arterial)]
            {
                pressure(&format!("{side} {what}"), v)?;
            }
            for (what, v) in
                [("SV", m.sv), ("forward SV", m.forward_sv), ("CO", m.co_l_min), ("stroke work", m.stroke_work)]
            {
                finite(&format!("{side} {what}"), v)?;
            }
        }
        Ok(())
    }
}

impl BeatSummary {
    /// The clinical regurgitant fractions by valve, where the side's inflow
    /// and outflow connections are valves: `mr_rf`, `ar_rf` (left),
    /// `tr_rf`, `pr_rf` (right). Inflow (mitral, tricuspid): regurgitant
    /// volume / total stroke volume (forward through the outflow valve +
    /// backflow through the inflow valve). Outflow (aortic, pulmonary):
    /// backflow / forward volume through the valve.
    fn insert_regurgitant_fractions(&self, network: &Network, m: &mut BTreeMap<String, Option<f64>>) {
        let roles = network.roles();
        let is_valve = |j: Option<usize>| j.is_some_and(|j| network.connection_laws()[j].is_valve());
        let finite = |v: f64| if v.is_finite() { Some(v) } else { None };
        for (side, metrics, (inflow_key, outflow_key), (inflow_valve, outflow_valve)) in [
            (roles.left, &self.left, ("mr_rf", "ar_rf"), ("mv", "av")),
            (roles.right, &self.right, ("tr_rf", "pr_rf"), ("tv", "pulv")),
        ] {
            let (Some(side), Some(s)) = (side, metrics) else { continue };
            if is_valve(side.inflow) {
                m.insert(inflow_key.to_string(), finite(s.inflow_regurgitant_fraction_clinical));
                m.insert(format!("{inflow_valve}_gradient_mean_mmhg"), finite(s.inflow_gradient_mean));
            }
            if is_valve(side.outflow) {
                m.insert(outflow_key.to_string(), finite(s.outflow_regurgitant_fraction));
                m.insert(format!("{outflow_valve}_gradient_peak_mmhg"), finite(s.outflow_gradient_peak));
                m.insert(format!("{outflow_valve}_gradient_mean_mmhg"), finite(s.outflow_gradient_mean));
            }
        }
    }
}

/// Running statistics of the beat in progress.
#[derive(Clone, Debug, Default)]
pub struct BeatAnalyzer {
    index: u64,
    start_time: f64,
    elapsed: f64,
    sites: Vec<SiteStats>,
    p_integral: Vec<f64>,
    v_integral: Vec<f64>,
    flows: Vec<FlowStats>,
    q_integral: Vec<f64>,
    start_volumes: Vec<f64>,
    prev_volumes: Vec<f64>,
    prev_open: Vec<bool>,
    left: SideTracker,
    right: SideTracker,
    /// Every compartment's volume at each ventricle's EDV so far (left, right).
    edv_volumes: [Vec<f64>; 2],
    samples: u64,
    coupling: CouplingTracker,
    /// Time integrals of the controllers' targets.
    control_integral: Vec<f64>,
    /// While the step that crosses a beat boundary is being split: the
    /// step's length, the boundary's fraction of it, and whether the part
    /// being sampled is the closing beat's (before the boundary) or the new
    /// beat's. A valve event in that step belongs to the beat on its side
    /// of the boundary.
    split: Option<StepSplit>,
}

/// The step across a beat boundary, as [`BeatAnalyzer::split`] gives it.
#[derive(Clone, Copy, Debug)]
struct StepSplit {
    dt: f64,
    boundary: f64,
    closing: bool,
}

/// Running values for one ventricle.
#[derive(Clone, Copy, Debug, Default)]
struct SideTracker {
    stroke_integral: f64,
    prev_p: f64,
    /// Pressure drops across the inflow and outflow valves at the previous sample.
    prev_drops: [f64; 2],
    prev_v: f64,
    min_v_pressure: f64,
    /// The ventricular volume at which the EDV volumes were last captured.
    edv_captured: f64,
    esp: Option<f64>,
    times: ValveTimes,
    /// The last inflow closure after ejection began (time, pressure): the
    /// end-diastole of a beat whose inflow valve shut before the beat began.
    late_inflow_close: Option<(f64, f64)>,
    /// The inflow valve was shut when the beat began: if the beat ejects
    /// with no closure inside it, the valve shut on the boundary itself
    /// (within a step).
    inflow_shut_at_start: bool,
    /// Outflow valve open: peak gradient, ∫ gradient dt, time open.
    outflow_gradient: (f64, f64, f64),
    /// Inflow valve open: ∫ gradient dt, time open.
    inflow_gradient: (f64, f64),
    /// The inflow and outflow connections.
    valves: [Option<ValveWatch>; 2],
}

/// One step's numbers as the analyser reads them: a [`State`]'s or a row
/// the batch kernel recorded.
#[derive(Clone, Copy, Debug)]
struct Sample<'a> {
    pressures: &'a [f64],
    volumes: &'a [f64],
    flows: &'a [f64],
    open: &'a [bool],
    time: f64,
    activation: f64,
    /// The couplings' read-out, if recorded with the step (else read from the network).
    coupling: Option<CouplingReadout>,
}

impl<'a> Sample<'a> {
    fn of(state: &'a State) -> Self {
        Self {
            pressures: &state.pressures,
            volumes: &state.volumes,
            flows: &state.flows,
            open: &state.open,
            time: state.time,
            activation: state.activation,
            coupling: None,
        }
    }

    /// A recorded row of a model with `n` compartments and `m` connections (≤ [`LANES`]).
    fn of_row(row: &'a StepRow, n: usize, m: usize) -> Self {
        Self {
            pressures: &row.pressures[..n.min(LANES)],
            volumes: &row.volumes[..n.min(LANES)],
            flows: &row.flows[..m.min(LANES)],
            open: &row.open[..m.min(LANES)],
            time: row.time,
            activation: row.activation,
            coupling: Some(row.coupling),
        }
    }
}

/// [`BeatAnalyzer`]'s per-compartment and per-connection running
/// statistics as fixed-size lanes, for [`BeatAnalyzer::record_rows`]: the
/// operations of `BeatAnalyzer::sample` on each number, in the same order
/// (so the same results, bit for bit), on whole rows, which the compiler
/// vectorises. Lanes past the model's counts hold what the rows' padding
/// gives and are never stored.
#[derive(Clone, Copy, Debug, Default)]
struct Lanes {
    p_min: [f64; LANES],
    p_max: [f64; LANES],
    v_min: [f64; LANES],
    v_max: [f64; LANES],
    p_integral: [f64; LANES],
    v_integral: [f64; LANES],
    q_max: [f64; LANES],
    q_integral: [f64; LANES],
    forward: [f64; LANES],
    backward: [f64; LANES],
}

impl Lanes {
    fn load(a: &BeatAnalyzer) -> Self {
        let mut l = Lanes::default();
        for (i, s) in a.sites.iter().enumerate().take(LANES) {
            (l.p_min[i], l.p_max[i], l.v_min[i], l.v_max[i]) = (s.p_min, s.p_max, s.v_min, s.v_max);
            (l.p_integral[i], l.v_integral[i]) = (a.p_integral[i], a.v_integral[i]);
        }
        for (j, f) in a.flows.iter().enumerate().take(LANES) {
            (l.q_max[j], l.q_integral[j], l.forward[j], l.backward[j]) =
                (f.q_max, a.q_integral[j], f.forward_ml, f.backward_ml);
        }
        l
    }

    fn store(&self, a: &mut BeatAnalyzer) {
        for (i, s) in a.sites.iter_mut().enumerate().take(LANES) {
            (s.p_min, s.p_max, s.v_min, s.v_max) = (self.p_min[i], self.p_max[i], self.v_min[i], self.v_max[i]);
            (a.p_integral[i], a.v_integral[i]) = (self.p_integral[i], self.v_integral[i]);
        }
        for (j, f) in a.flows.iter_mut().enumerate().take(LANES) {
            (f.q_max, a.q_integral[j], f.forward_ml, f.backward_ml) =
                (self.q_max[j], self.q_integral[j], self.forward[j], self.backward[j]);
        }
    }

    /// `BeatAnalyzer::sample`'s site and flow loops for one row.
    #[inline(always)]
    fn add(&mut self, row: &StepRow, weight: f64) {
        for i in 0..LANES {
            let (p, v) = (row.pressures[i], row.volumes[i]);
            self.p_min[i] = if p < self.p_min[i] { p } else { self.p_min[i] };
            self.p_max[i] = if p > self.p_max[i] { p } else { self.p_max[i] };
            self.v_min[i] = if v < self.v_min[i] { v } else { self.v_min[i] };
            self.v_max[i] = if v > self.v_max[i] { v } else { self.v_max[i] };
            self.p_integral[i] += p * weight;
            self.v_integral[i] += v * weight;
        }
        for j in 0..LANES {
            let q = row.flows[j];
            self.q_max[j] = if q > self.q_max[j] { q } else { self.q_max[j] };
            let moved = q * weight;
            self.q_integral[j] += moved;
            self.forward[j] += moved.max(0.0);
            self.backward[j] -= moved.min(0.0);
        }
    }
}

/// Pressure drop across connection `j` \[mmHg\].
#[inline]
fn drop(network: &Network, state: &Sample<'_>, j: usize) -> f64 {
    state.pressures[network.connection_from()[j]] - state.pressures[network.connection_to()[j]]
}

/// Did a valve open or close between the previous sample and this one?
/// Returns (open now, fraction of the step at which it switched).
///
/// A valve without inertia (ideal or leaky) is open exactly while its pressure
/// drop is positive, so its event is where the drop crosses zero, found by
/// linear interpolation between the samples: the read-outs taken there (EDP,
/// end-systolic pressure, valve times) are second-order accurate in dt for
/// every scheme, instead of lagging by up to a step. A valve with inertia
/// closes when its flow reaches zero, which the scheme itself decides: its
/// event is the step where its mode flipped.
///
/// [`ValveWatch::event`] does it, with what it needs of connection `j`
/// looked up once per beat ([`ValveWatch::of`]).
#[derive(Clone, Copy, Debug)]
struct ValveWatch {
    j: usize,
    from: usize,
    to: usize,
    /// Not a valve: no events.
    valve: bool,
    /// Inertial or a Voigt outflow: its event is its mode's flip.
    by_mode: bool,
}

impl ValveWatch {
    fn of(network: &Network, j: usize) -> Self {
        let law = &network.connection_laws()[j];
        Self {
            j,
            from: network.connection_from()[j],
            to: network.connection_to()[j],
            valve: law.is_valve(),
            by_mode: law.is_inertial() || network.is_voigt_outflow(j),
        }
    }

    #[inline]
    fn event(&self, before: f64, now: f64, was_open: bool, is_open: bool) -> Option<(bool, f64)> {
        if !self.valve {
            return None;
        }
        if self.by_mode {
            return (was_open != is_open).then_some((is_open, 1.0));
        }
        let (was, is) = (before > 0.0, now > 0.0);
        if was == is {
            return None;
        }
        let f = if before != now { (before / (before - now)).clamp(0.0, 1.0) } else { 1.0 };
        Some((is, f))
    }
}

impl BeatAnalyzer {
    /// Starts analysing at the given state (the first beat may be partial).
    pub fn new(network: &Network, state: &State) -> Self {
        let mut a = Self::default();
        a.begin(network, &Sample::of(state), state.time, &state.volumes.clone());
        a
    }

    fn begin(&mut self, network: &Network, state: &Sample<'_>, start_time: f64, start_volumes: &[f64]) {
        let n = network.compartment_count();
        let m = network.connection_count();
        self.coupling = CouplingTracker::default();
        self.start_time = start_time;
        self.elapsed = 0.0;
        let blank = SiteStats {
            p_min: f64::INFINITY,
            p_max: f64::NEG_INFINITY,
            p_mean: 0.0,
            v_min: f64::INFINITY,
            v_max: f64::NEG_INFINITY,
            v_mean: 0.0,
        };
        self.sites.clear();
        self.sites.resize(n, blank);
        self.p_integral.clear();
        self.p_integral.resize(n, 0.0);
        self.v_integral.clear();
        self.v_integral.resize(n, 0.0);
        self.flows.clear();
        self.flows.resize(m, FlowStats { q_max: f64::NEG_INFINITY, ..Default::default() });
        self.q_integral.clear();
        self.q_integral.resize(m, 0.0);
        self.start_volumes.clear();
        self.start_volumes.extend_from_slice(start_volumes);
        self.prev_volumes.clear();
        self.prev_volumes.extend_from_slice(state.volumes);
        self.prev_open.clear();
        self.prev_open.extend_from_slice(state.open);
        self.samples = 0;
        self.control_integral.clear();
        network.for_each_controller_value(|_, _| self.control_integral.push(0.0));
        let roles = network.roles();
        for (tracker, side) in [(&mut self.left, roles.left), (&mut self.right, roles.right)] {
            *tracker = SideTracker {
                outflow_gradient: (f64::NEG_INFINITY, 0.0, 0.0),
                edv_captured: f64::NEG_INFINITY,
                ..SideTracker::default()
            };
            if let Some(side) = side {
                tracker.valves = [side.inflow, side.outflow].map(|j| j.map(|j| ValveWatch::of(network, j)));
                tracker.prev_p = state.pressures[side.ventricle];
                tracker.prev_drops = [side.inflow, side.outflow].map(|j| j.map_or(0.0, |j| drop(network, state, j)));
                tracker.prev_v = state.volumes[side.ventricle];
                tracker.inflow_shut_at_start = side.inflow.is_some_and(|j| !state.open[j]);
            }
        }
        self.sample(network, state, 0.0);
    }

    /// [`Self::new`] with the beat count of an analyser that had run
    /// `index` beats (the next beat it closes gets that index).
    pub fn resume(network: &Network, state: &State, index: u64) -> Self {
        let mut a = Self::new(network, state);
        a.index = index;
        a
    }

    /// Beats closed so far (the index the next one gets).
    pub fn index(&self) -> u64 {
        self.index
    }

    /// Records one step; returns the finished beat when the step started a new one.
    pub fn record(&mut self, network: &Network, state: &State, report: StepReport) -> Option<BeatSummary> {
        self.record_sample(network, &Sample::of(state), report)
    }

    /// [`Self::record`] for the steps the batch kernel recorded
    /// ([`crate::sim::schemes::Integrator::run_recorded`]: every step but the
    /// last inside a beat, `last` the report of the last): the same
    /// statistics and the same finished beat, bit for bit, as recording each
    /// step's state.
    pub fn record_rows(&mut self, network: &Network, rows: &[StepRow], last: StepReport) -> Option<BeatSummary> {
        let (n, m) = (network.compartment_count(), network.connection_count());
        let (final_row, before) = rows.split_last()?;
        if n > LANES || m > LANES || self.sites.len() != n || self.flows.len() != m {
            // Not a batch kernel's model: step by step.
            let inside = StepReport { dt: last.dt, beat_started: false, beat_fraction: 1.0 };
            for row in before {
                self.record_sample(network, &Sample::of_row(row, n, m), inside);
            }
            return self.record_sample(network, &Sample::of_row(final_row, n, m), last);
        }
        // Every row but one that starts a beat is inside the beat: `sample`
        // with the compartments' and connections' statistics in lanes.
        let (before, closing) = if last.beat_started { (before, Some(final_row)) } else { (rows, None) };
        let weight = last.dt;
        let mut lanes = Lanes::load(self);
        let roles = network.roles();
        let ventricles = [roles.left, roles.right].map(|s| s.map(|s| s.ventricle).filter(|&i| i < n));
        for row in before {
            let state = Sample::of_row(row, n, m);
            self.sample_beside_sites(network, &state, weight);
            lanes.add(row, weight);
            // What `sample_sides` reads of the sites: the ventricles' V_min so far.
            for i in ventricles.into_iter().flatten() {
                self.sites[i].v_min = lanes.v_min[i & (LANES - 1)];
            }
            self.sample_sides(network, &state, weight);
        }
        lanes.store(self);
        if let Some(row) = before.last() {
            self.prev_volumes.copy_from_slice(&row.volumes[..n]);
        }
        // The step that starts a beat reads the couplings from the network,
        // as a single step does: between its two halves the beat's end
        // solves the septum at the EDVs (the relaxed EDP), so the second
        // half's read-out solves it again, and that solve is the warm start
        // of the next step.
        let closing = Sample { coupling: None, ..Sample::of_row(closing?, n, m) };
        self.record_sample(network, &closing, last)
    }

    fn record_sample(&mut self, network: &Network, state: &Sample<'_>, report: StepReport) -> Option<BeatSummary> {
        if report.beat_started {
            // Split the step at the beat boundary: the state there is
            // interpolated linearly between the step's ends (exact for RK4,
            // which steps onto the boundary).
            let f = report.beat_fraction.clamp(0.0, 1.0);
            let boundary: Vec<f64> =
                self.prev_volumes.iter().zip(state.volumes).map(|(a, b)| a + f * (b - a)).collect();
            // The valves as they were before the step: the new beat reads a
            // valve event after the boundary from them.
            let before = (self.prev_open.clone(), [self.left, self.right].map(|t| (t.prev_drops, t.prev_p)));
            self.split = Some(StepSplit { dt: report.dt, boundary: f, closing: true });
            self.sample(network, state, f * report.dt);
            self.split = None;
            let summary = self.finish(network, &boundary);
            let start_time = state.time - (1.0 - f) * report.dt;
            self.index += 1;
            self.begin(network, state, start_time, &boundary);
            if f < 1.0 {
                self.prev_open = before.0;
                for (tracker, (drops, p)) in [&mut self.left, &mut self.right].into_iter().zip(before.1) {
                    (tracker.prev_drops, tracker.prev_p) = (drops, p);
                }
                self.split = Some(StepSplit { dt: report.dt, boundary: f, closing: false });
                self.sample(network, state, (1.0 - f) * report.dt);
                self.split = None;
            }
            self.prev_volumes.clear();
            self.prev_volumes.extend_from_slice(state.volumes);
            Some(summary)
        } else {
            self.sample(network, state, report.dt);
            self.prev_volumes.copy_from_slice(state.volumes);
            None
        }
    }

    /// What [`Self::sample`] does besides the sites' and flows' statistics
    /// and the ventricles': the coupling, the counts and the controllers'
    /// integrals (independent of the sites', so done first by both paths).
    #[inline]
    fn sample_beside_sites(&mut self, network: &Network, state: &Sample<'_>, weight: f64) {
        self.coupling.sample(network, state, weight);
        self.samples += 1;
        self.elapsed += weight;
        if !self.control_integral.is_empty() {
            let integral = &mut self.control_integral;
            network.for_each_controller_value(|k, value| {
                if let Some(x) = integral.get_mut(k) {
                    *x += value * weight;
                }
            });
        }
    }

    fn sample(&mut self, network: &Network, state: &Sample<'_>, weight: f64) {
        self.sample_beside_sites(network, state, weight);
        // Hot loop (every step): zipped slices, no bounds checks; plain
        // comparisons instead of f64::min/max (same result for the finite
        // values a healthy state holds; a NaN is caught by the health check).
        let sites = self.sites.iter_mut().zip(self.p_integral.iter_mut().zip(self.v_integral.iter_mut()));
        for ((s, (pi, vi)), (&p, &v)) in sites.zip(state.pressures.iter().zip(state.volumes)) {
            if p < s.p_min {
                s.p_min = p;
            }
            if p > s.p_max {
                s.p_max = p;
            }
            if v < s.v_min {
                s.v_min = v;
            }
            if v > s.v_max {
                s.v_max = v;
            }
            *pi += p * weight;
            *vi += v * weight;
        }
        for ((f, qi), &q) in self.flows.iter_mut().zip(self.q_integral.iter_mut()).zip(state.flows) {
            if q > f.q_max {
                f.q_max = q;
            }
            let moved = q * weight;
            *qi += moved;
            // Branch-free split into forward and backward volume (adding
            // 0.0 leaves a sum unchanged).
            f.forward_ml += moved.max(0.0);
            f.backward_ml -= moved.min(0.0);
        }
        self.sample_sides(network, state, weight);
    }

    /// The ventricles' share of [`Self::sample`] (after the sites').
    #[inline]
    fn sample_sides(&mut self, network: &Network, state: &Sample<'_>, weight: f64) {
        let roles = network.roles();
        let t_in_beat = state.time - self.start_time;
        for ((tracker, side), edv_volumes) in
            [(&mut self.left, roles.left), (&mut self.right, roles.right)].into_iter().zip(&mut self.edv_volumes)
        {
            let Some(side) = side else { continue };
            let (p, v) = (state.pressures[side.ventricle], state.volumes[side.ventricle]);
            // Transvalvular gradients while each valve is open.
            if let (Some(j), Some(a)) = (side.outflow, side.artery)
                && state.open[j]
            {
                let g = p - state.pressures[a];
                let (peak, integral, open_time) = &mut tracker.outflow_gradient;
                if g > *peak {
                    *peak = g;
                }
                *integral += g * weight;
                *open_time += weight;
            }
            if let (Some(j), Some(a)) = (side.inflow, side.atrium)
                && state.open[j]
            {
                let (integral, open_time) = &mut tracker.inflow_gradient;
                *integral += (state.pressures[a] - p) * weight;
                *open_time += weight;
            }
            // Valve events inside the last step, located by linear interpolation
            // (see `ValveWatch`); the pressure there is interpolated the same way.
            let mut events = [None; 2];
            for (k, valve) in tracker.valves.into_iter().enumerate() {
                let Some(valve) = valve else { continue };
                let now = state.pressures[valve.from] - state.pressures[valve.to];
                if weight > 0.0 {
                    events[k] = valve
                        .event(tracker.prev_drops[k], now, self.prev_open[valve.j], state.open[valve.j])
                        .filter(|&(_, f)| self.split.is_none_or(|s| (f <= s.boundary) == s.closing));
                }
                tracker.prev_drops[k] = now;
            }
            let prev_p = tracker.prev_p;
            if weight > 0.0 {
                tracker.stroke_integral += 0.5 * (p + tracker.prev_p) * (v - tracker.prev_v);
            }
            let rising = v > tracker.prev_v;
            tracker.prev_p = p;
            tracker.prev_v = v;
            // The moment filling ends at the largest volume (it stays there
            // through the isovolumic contraction while the other volumes move
            // on). When that plateau spans the beat boundary (Smith: the
            // mitral valve shuts late in the beat), the beat's first sample is
            // already at it; filling that rises back to it (within rounding)
            // takes the moment over, so the exact periodic orbit and a nearly
            // periodic one read the same moment.
            if v > tracker.edv_captured || (rising && v >= tracker.edv_captured - 1e-9 * v.abs()) {
                tracker.edv_captured = v;
                edv_volumes.clear();
                edv_volumes.extend_from_slice(state.volumes);
            }
            let site = &self.sites[side.ventricle];
            if v <= site.v_min {
                tracker.min_v_pressure = p;
            }
            // An event at fraction f of the step (the whole step, also when
            // a beat boundary splits it).
            let step_dt = self.split.map_or(weight, |s| s.dt);
            let at = |f: f64| (t_in_beat - (1.0 - f) * step_dt, prev_p + f * (p - prev_p));
            if let Some((now_open, f)) = events[0] {
                let (t, p) = at(f);
                // End-diastole is the last inflow closure before ejection. At
                // a slow rate the inflow can stop in diastasis and the valve
                // stay shut into the next contraction, so it closes after this
                // beat's ejection (and may shut, reopen and shut again); the
                // last such closure is then the end-diastole (`finish`). The
                // filling phase starts at the first opening after ejection.
                if !now_open {
                    if tracker.times.outflow_open.is_none() {
                        tracker.times.inflow_close = Some(t);
                    } else {
                        tracker.late_inflow_close = Some((t, p));
                    }
                } else if tracker.times.outflow_close.is_some() && tracker.times.inflow_open.is_none() {
                    tracker.times.inflow_open = Some(t);
                }
            }
            if let Some((now_open, f)) = events[1] {
                let (t, p) = at(f);
                if now_open && tracker.times.outflow_open.is_none() {
                    tracker.times.outflow_open = Some(t);
                } else if !now_open && tracker.times.outflow_open.is_some() && tracker.times.outflow_close.is_none() {
                    tracker.times.outflow_close = Some(t);
                    tracker.esp = Some(p);
                }
            }
        }
        self.prev_open.copy_from_slice(state.open);
    }

    fn finish(&mut self, network: &Network, end_volumes: &[f64]) -> BeatSummary {
        let duration = self.elapsed;
        let mut sites = self.sites.clone();
        for (i, s) in sites.iter_mut().enumerate() {
            if duration > 0.0 {
                s.p_mean = self.p_integral[i] / duration;
                s.v_mean = self.v_integral[i] / duration;
            }
        }
        let mut flows = self.flows.clone();
        for (j, f) in flows.iter_mut().enumerate() {
            if duration > 0.0 {
                f.q_mean = self.q_integral[j] / duration;
            }
        }
        let roles = network.roles();
        // The relaxed pressures at each ventricle's EDV (activation 0).
        let mut relaxed = vec![0.0; network.compartment_count()];
        let mut edps = [f64::NAN; 2];
        for ((edp, side), volumes) in edps.iter_mut().zip([roles.left, roles.right]).zip(&self.edv_volumes) {
            if let Some(side) = side
                && volumes.len() == relaxed.len()
            {
                network.compute_pressures(volumes, 0.0, &mut relaxed);
                *edp = relaxed[side.ventricle];
            }
        }
        let side_metrics = |tracker: &SideTracker, side: Option<HeartSide>, edp: f64| -> Option<SideMetrics> {
            let side = side?;
            let site = sites[side.ventricle];
            let edv = site.v_max;
            let esv = site.v_min;
            let sv = edv - esv;
            let forward_sv = side.outflow.map(|j| flows[j].forward_ml - flows[j].backward_ml).unwrap_or(0.0);
            let esp = tracker.esp.unwrap_or(tracker.min_v_pressure);
            let ea = if sv > 1e-9 { esp / sv } else { f64::NAN };
            let ees = match &network.compartment_laws()[side.ventricle] {
                CompartmentLaw::Chamber(c) => c.ees,
                _ => f64::NAN,
            };
            let artery = side.artery.map(|a| sites[a]).unwrap_or_default();
            let outflow = side.outflow.map(|j| flows[j]).unwrap_or_default();
            let inflow = side.inflow.map(|j| flows[j]).unwrap_or_default();
            let hr = if duration > 0.0 { 60.0 / duration } else { 0.0 };
            Some(SideMetrics {
                edv,
                esv,
                sv,
                forward_sv,
                ef: if edv > 0.0 { sv / edv } else { f64::NAN },
                co_l_min: forward_sv * hr / 1000.0,
                edp,
                esp,
                stroke_work: -tracker.stroke_integral,
                ea,
                ees_over_ea: ees / ea,
                systolic: artery.p_max,
                diastolic: artery.p_min,
                mean_arterial: artery.p_mean,
                peak_gradient: site.p_max - artery.p_max,
                outflow_regurgitant_fraction: if outflow.forward_ml > 0.0 {
                    outflow.backward_ml / outflow.forward_ml
                } else {
                    f64::NAN
                },
                inflow_regurgitant_fraction: if outflow.forward_ml > 0.0 {
                    inflow.backward_ml / outflow.forward_ml
                } else {
                    f64::NAN
                },
                inflow_regurgitant_fraction_clinical: if outflow.forward_ml + inflow.backward_ml > 0.0 {
                    inflow.backward_ml / (outflow.forward_ml + inflow.backward_ml)
                } else {
                    f64::NAN
                },
                times: ValveTimes {
                    inflow_close: tracker
                        .times
                        .inflow_close
                        .or(tracker.late_inflow_close.map(|c| c.0))
                        .or((tracker.inflow_shut_at_start && tracker.times.outflow_open.is_some()).then_some(0.0)),
                    ..tracker.times
                },
                outflow_gradient_peak: if tracker.outflow_gradient.2 > 0.0 {
                    tracker.outflow_gradient.0
                } else {
                    f64::NAN
                },
                outflow_gradient_mean: tracker.outflow_gradient.1 / tracker.outflow_gradient.2,
                inflow_gradient_mean: tracker.inflow_gradient.0 / tracker.inflow_gradient.1,
            })
        };
        let total: f64 = network
            .compartment_laws()
            .iter()
            .zip(end_volumes)
            .filter(|(l, _)| !l.is_boundary())
            .map(|(_, v)| v.abs())
            .sum::<f64>()
            .max(1e-12);
        let periodicity_error = network
            .compartment_laws()
            .iter()
            .zip(end_volumes.iter().zip(&self.start_volumes))
            .filter(|(l, _)| !l.is_boundary())
            .map(|(_, (a, b))| (a - b).abs())
            .fold(0.0, f64::max)
            / total;
        BeatSummary {
            index: self.index,
            start_time: self.start_time,
            duration,
            left: side_metrics(&self.left, roles.left, edps[0]),
            right: side_metrics(&self.right, roles.right, edps[1]),
            sites,
            flows,
            start_volumes: self.start_volumes.clone(),
            end_volumes: end_volumes.to_vec(),
            periodicity_error,
            coupling: self.coupling.finish(duration),
            controls: network
                .controller_values()
                .into_iter()
                .zip(&self.control_integral)
                .map(|((name, _), integral)| (name, if duration > 0.0 { integral / duration } else { f64::NAN }))
                .collect(),
        }
    }
}

// ---- Septum and pericardium read-outs (Smith 2004 models) ----

/// Septal volume and pericardial pressure over a beat.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CouplingStats {
    /// min / max V_spt \[ml\] (None without a septum).
    pub septum_volume: Option<(f64, f64)>,
    /// time-mean P_peri = P_pcd + P_th \[mmHg\] (None without a pericardium).
    pub pericardial_pressure_mean: Option<f64>,
    /// time-mean caval-junction pressure P_J \[mmHg\] (Heldt's right-atrial
    /// node; None without a junction).
    pub junction_pressure_mean: Option<f64>,
}

impl CouplingStats {
    fn insert_metrics(&self, m: &mut BTreeMap<String, Option<f64>>) {
        if let Some((lo, hi)) = self.septum_volume {
            m.insert("spt_v_min_ml".to_string(), Some(lo));
            m.insert("spt_v_max_ml".to_string(), Some(hi));
        }
        if let Some(p) = self.pericardial_pressure_mean {
            m.insert("peri_p_mean_mmhg".to_string(), Some(p));
        }
        if let Some(p) = self.junction_pressure_mean {
            m.insert("junction_p_mean_mmhg".to_string(), Some(p));
        }
    }
}

#[derive(Clone, Copy, Debug, Default)]
struct CouplingTracker {
    septum: Option<(f64, f64)>,
    peri_integral: Option<f64>,
    junction_integral: Option<f64>,
}

impl CouplingTracker {
    fn sample(&mut self, network: &Network, state: &Sample<'_>, weight: f64) {
        if let Some(p) = network.junction_node_pressure(state.pressures) {
            *self.junction_integral.get_or_insert(0.0) += p * weight;
        }
        if !network.has_couplings() {
            return;
        }
        let r = state.coupling.unwrap_or_else(|| network.coupling_readout(state.volumes, state.activation));
        if let Some(v) = r.septum_volume {
            let (lo, hi) = self.septum.unwrap_or((v, v));
            self.septum = Some((lo.min(v), hi.max(v)));
        }
        if let Some(p) = r.pericardial_pressure {
            *self.peri_integral.get_or_insert(0.0) += p * weight;
        }
    }

    fn finish(&self, duration: f64) -> Option<CouplingStats> {
        if self.septum.is_none() && self.peri_integral.is_none() && self.junction_integral.is_none() {
            return None;
        }
        let mean = |i: f64| if duration > 0.0 { i / duration } else { f64::NAN };
        Some(CouplingStats {
            septum_volume: self.septum,
            pericardial_pressure_mean: self.peri_integral.map(mean),
            junction_pressure_mean: self.junction_integral.map(mean),
        })
    }
}
