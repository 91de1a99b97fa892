//! Read-outs of a run: waveforms at named sites, pressures and flows of the last beat,
//! arrival times and pulse-wave velocity.
//!
//! * systolic / diastolic / mean pressure = max / min / time average of P over the beat;
//!   flow max, min, mean; diameter change = max − min of 2√(A/π);
//! * path length of a site = lengths of the vessels from the root to the site's vessel
//!   plus the site's fraction of its own;
//! * threshold arrival: inside the window \[t_min, t_min + 0.3 T\] (t_min = time of the
//!   minimum of P in the first half of the beat) the first time P crosses
//!   P_dia + f·PP (f = 0.2, also 0.1), linearly interpolated;
//! * PWV between a proximal and a distal site = Δ path length / Δ arrival time;
//! * PWV from the wave speed (theory, robust) = Δ path length / Δ transit time, transit
//!   time Σ ∫ dx/c(A_dia) along the path, A_dia the smallest area of each node over the beat.

use serde::Serialize;

use super::ArteryError;
use super::tree::{ArterialTree, Probe};
use crate::sim::units;

/// Waveforms recorded at one probe, one sample after every step.
#[derive(Clone, Debug, PartialEq)]
pub struct SiteTrace {
    /// Site name.
    pub name: String,
    /// Where.
    pub probe: Probe,
    /// Times \[s\].
    pub t: Vec<f64>,
    /// Pressure \[Pa\].
    pub p: Vec<f64>,
    /// Flow \[m³/s\].
    pub q: Vec<f64>,
    /// Area \[m²\].
    pub a: Vec<f64>,
}

impl SiteTrace {
    pub(super) fn new(name: &str, probe: Probe) -> Self {
        Self { name: name.to_string(), probe, t: Vec::new(), p: Vec::new(), q: Vec::new(), a: Vec::new() }
    }

    pub(super) fn push(&mut self, tree: &ArterialTree) {
        let (p, q, a) = tree.sample(&self.probe);
        self.t.push(tree.time());
        self.p.push(p);
        self.q.push(q);
        self.a.push(a);
    }

    pub(super) fn clear(&mut self) {
        self.t.clear();
        self.p.clear();
        self.q.clear();
        self.a.clear();
    }
}

/// Runs `steps` steps and records every probe after each.
pub fn record(tree: &mut ArterialTree, probes: &[(String, Probe)], steps: u64) -> Result<Vec<SiteTrace>, ArteryError> {
    let mut traces: Vec<SiteTrace> = probes.iter().map(|(n, p)| SiteTrace::new(n, *p)).collect();
    for _ in 0..steps {
        tree.step()?;
        for tr in &mut traces {
            tr.push(tree);
        }
    }
    Ok(traces)
}

/// A run of whole beats of a periodic inflow, the last one recorded.
#[derive(Clone, Debug, PartialEq)]
pub struct PeriodicRun {
    /// Beats run.
    pub beats: u64,
    /// The last beat at each probe.
    pub traces: Vec<SiteTrace>,
    /// max |P(t) − P(t − T)| over the last beat and the probes \[mmHg\].
    pub residual_mmhg: f64,
    /// The smallest area of every node over the last beat \[m²\] (the diastolic state).
    pub min_areas: Vec<f64>,
}

/// Runs `beats` periods from the tree's current state; records the last.
pub fn run_beats(tree: &mut ArterialTree, beats: u64, probes: &[(String, Probe)]) -> Result<PeriodicRun, ArteryError> {
    let n = tree.steps_per_period().ok_or_else(|| ArteryError::new("the inflow is not periodic"))?;
    if beats == 0 {
        return Err(ArteryError::new("run at least one beat"));
    }
    let mut traces: Vec<SiteTrace> = probes.iter().map(|(name, p)| SiteTrace::new(name, *p)).collect();
    let mut previous: Vec<Vec<f64>> = vec![Vec::new(); probes.len()];
    let mut min_areas = vec![f64::INFINITY; tree.node_count()];
    for beat in 0..beats {
        for (tr, prev) in traces.iter_mut().zip(&mut previous) {
            *prev = std::mem::take(&mut tr.p);
            tr.clear();
        }
        let last_two = beat + 2 >= beats;
        let last = beat + 1 == beats;
        for _ in 0..n {
            tree.step()?;
            if last_two {
                for tr in &mut traces {
                    tr.push(tree);
                }
            }
            if last {
                for (m, a) in min_areas.iter_mut().zip(tree.node_areas()) {
                    *m = m.min(*a);
                }
            }
        }
    }
    let residual = traces
        .iter()
        .zip(&previous)
        .flat_map(|(tr, prev)| tr.p.iter().zip(prev).map(|(a, b)| (a - b).abs()))
        .fold(if beats > 1 { 0.0 } else { f64::NAN }, f64::max);
    Ok(PeriodicRun { beats, traces, residual_mmhg: units::pressure_from_si(residual), min_areas })
}

/// The read-outs of one beat at one site (clinical units).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SiteReadout {
    /// Site name.
    pub site: String,
    /// Path length from the root's inlet \[mm\].
    pub path_mm: f64,
    /// Systolic pressure \[mmHg\].
    pub sys_mmhg: f64,
    /// Diastolic pressure \[mmHg\].
    pub dia_mmhg: f64,
    /// Mean pressure \[mmHg\].
    pub mean_mmhg: f64,
    /// Pulse pressure \[mmHg\].
    pub pp_mmhg: f64,
    /// Largest flow \[ml/s\].
    pub q_max_ml_s: f64,
    /// Smallest flow \[ml/s\].
    pub q_min_ml_s: f64,
    /// Mean flow \[ml/s\].
    pub q_mean_ml_s: f64,
    /// Diameter change over the beat \[mm\].
    pub diameter_change_mm: f64,
    /// Time of the systolic peak from the beat's start \[s\].
    pub t_peak_s: f64,
    /// Arrival at P_dia + 0.2 PP from the beat's start \[s\].
    pub arrival_20_s: Option<f64>,
    /// Arrival at P_dia + 0.1 PP \[s\].
    pub arrival_10_s: Option<f64>,
}

impl SiteReadout {
    /// Read-outs of a trace covering one period `period` \[s\] (samples at equal steps).
    pub fn of_beat(trace: &SiteTrace, period: f64) -> Option<Self> {
        let n = trace.p.len();
        if n < 4 {
            return None;
        }
        let t0 = trace.t[0] - period / n as f64;
        let (imax, &pmax) = trace.p.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1))?;
        let pmin = trace.p.iter().copied().fold(f64::INFINITY, f64::min);
        let mean = |x: &[f64]| x.iter().sum::<f64>() / x.len() as f64;
        let diam = |a: f64| 2.0 * (a / std::f64::consts::PI).sqrt();
        let dmax = trace.a.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let dmin = trace.a.iter().copied().fold(f64::INFINITY, f64::min);
        let qmax = trace.q.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let qmin = trace.q.iter().copied().fold(f64::INFINITY, f64::min);
        let arrival = |f: f64| arrival_time(&trace.t, &trace.p, period, f).map(|t| t - t0);
        Some(Self {
            site: trace.name.clone(),
            path_mm: units::length_from_si(trace.probe.path_length),
            sys_mmhg: units::pressure_from_si(pmax),
            dia_mmhg: units::pressure_from_si(pmin),
            mean_mmhg: units::pressure_from_si(mean(&trace.p)),
            pp_mmhg: units::pressure_from_si(pmax - pmin),
            q_max_ml_s: units::flow_from_si(qmax),
            q_min_ml_s: units::flow_from_si(qmin),
            q_mean_ml_s: units::flow_from_si(mean(&trace.q)),
            diameter_change_mm: units::length_from_si(diam(dmax) - diam(dmin)),
            t_peak_s: trace.t[imax] - t0,
            arrival_20_s: arrival(0.2),
            arrival_10_s: arrival(0.1),
        })
    }
}

/// First time \[s\] within \[t_min, t_min + 0.3 T\] that `p` crosses P_dia + `fraction`·PP.
pub fn arrival_time(t: &[f64], p: &[f64], period: f64, fraction: f64) -> Option<f64> {
    let n = p.len();
    if n < 4 || t.len() != n {
        return None;
    }
    let pmin = p.iter().copied().fold(f64::INFINITY, f64::min);
    let pmax = p.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let level = pmin + fraction * (pmax - pmin);
    let half = n / 2;
    let (imin, _) = p[..half].iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1))?;
    let window_end = t[imin] + 0.3 * period;
    (imin..n - 1).take_while(|&i| t[i] <= window_end).find_map(|i| {
        (p[i] < level && p[i + 1] >= level).then(|| t[i] + (t[i + 1] - t[i]) * (level - p[i]) / (p[i + 1] - p[i]))
    })
}

/// Pulse-wave velocity \[m/s\] from a proximal to a distal site (20 % threshold arrival).
pub fn pulse_wave_velocity(proximal: &SiteReadout, distal: &SiteReadout) -> Option<f64> {
    let dt = distal.arrival_20_s? - proximal.arrival_20_s?;
    let dx = units::length_to_si(distal.path_mm - proximal.path_mm);
    (dt > 0.0).then(|| dx / dt)
}

/// Pulse-wave velocity \[m/s\] from the wave speed at the beat's diastolic state: Δ path
/// length / Δ transit time Σ ∫ dx/c(A_dia) (`run` from [`run_beats`] on `tree`).
pub fn wave_speed_pwv(tree: &ArterialTree, run: &PeriodicRun, proximal: &Probe, distal: &Probe) -> Option<f64> {
    if run.min_areas.len() != tree.node_count() {
        return None;
    }
    let dt = tree.transit_time(distal, &run.min_areas) - tree.transit_time(proximal, &run.min_areas);
    let dx = distal.path_length - proximal.path_length;
    (dt > 0.0 && dt.is_finite()).then(|| dx / dt)
}
