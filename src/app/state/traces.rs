//! Runtime traces: fixed-capacity ring buffers of plot points, recorded every
//! [`SAMPLE_INTERVAL_S`] of simulated time and borrowed into the plots.
//!
//! [`Ring`] writes every sample twice (at `i` and `i + capacity`), so the newest
//! `n` samples are always one contiguous slice: the plots take them with
//! `PlotPoints::Borrowed` and a frame copies nothing. Samples are the exact
//! simulation states at fixed step counts, never resampled, so a periodic loop
//! draws identically frame after frame.

use egui_plot::PlotPoint;

use crate::sim::elements::CouplingLaw;
use crate::sim::network::{Network, State};
use crate::sim::units::mmhg_to_kpa;

/// Simulated time between two recorded samples \[s\].
pub const SAMPLE_INTERVAL_S: f64 = 1e-3;
/// Samples each ring holds (12 s of simulated time: three beats down to 15 bpm).
pub const RING_CAPACITY: usize = 12_000;

/// A ring buffer whose newest samples are one contiguous slice.
#[derive(Clone, Debug)]
pub struct Ring {
    buf: Vec<PlotPoint>,
    cap: usize,
    head: usize,
    len: usize,
}

impl Ring {
    /// An empty ring of `cap` samples (at least 1).
    pub fn new(cap: usize) -> Self {
        let cap = cap.max(1);
        Self { buf: vec![PlotPoint::new(0.0, 0.0); 2 * cap], cap, head: 0, len: 0 }
    }

    /// Appends a sample, dropping the oldest when full.
    #[inline]
    pub fn push(&mut self, x: f64, y: f64) {
        let p = PlotPoint::new(x, y);
        if let Some(slot) = self.buf.get_mut(self.head) {
            *slot = p;
        }
        if let Some(slot) = self.buf.get_mut(self.head + self.cap) {
            *slot = p;
        }
        self.head = (self.head + 1) % self.cap;
        self.len = (self.len + 1).min(self.cap);
    }

    /// Number of samples held.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when nothing is held.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Forgets every sample.
    pub fn clear(&mut self) {
        self.head = 0;
        self.len = 0;
    }

    /// All samples held, oldest first, as one slice.
    pub fn as_slice(&self) -> &[PlotPoint] {
        self.tail(self.len)
    }

    /// The newest `n` samples (fewer if not held), oldest first.
    pub fn tail(&self, n: usize) -> &[PlotPoint] {
        let n = n.min(self.len);
        let end = (self.head + self.cap - 1) % self.cap + self.cap + 1;
        self.buf.get(end - n..end).unwrap_or(&[])
    }

    /// The y values held, oldest first.
    pub fn ys(&self) -> impl Iterator<Item = f64> + '_ {
        self.as_slice().iter().map(|p| p.y)
    }

    /// The newest sample.
    pub fn last(&self) -> Option<PlotPoint> {
        self.tail(1).first().copied()
    }

    /// Applies `f` to every stored y value (unit changes).
    pub fn map_y(&mut self, f: impl Fn(f64) -> f64) {
        for p in &mut self.buf {
            p.y = f(p.y);
        }
    }

    /// Applies `f` to every stored x value.
    pub fn map_x(&mut self, f: impl Fn(f64) -> f64) {
        for p in &mut self.buf {
            p.x = f(p.x);
        }
    }
}

/// What a trace records.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    /// A compartment's pressure.
    Pressure(usize),
    /// A compartment's volume.
    Volume(usize),
    /// A connection's flow.
    Flow(usize),
    /// The septal volume V_spt (Smith models).
    SeptalVolume,
    /// The pericardial pressure P_peri = P_pcd + P_th (Smith models).
    PericardialPressure,
}

/// Which stacked Wiggers plot a trace belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Group {
    /// Pressures [mmHg or kPa].
    Pressure,
    /// Volumes \[ml\].
    Volume,
    /// Flows \[ml/s\].
    Flow,
    /// Septal volume \[ml\] (models with a septum).
    Septum,
}

/// Which heart's Wiggers diagram a trace belongs to.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Heart {
    /// The left heart and the aorta (the default view).
    #[default]
    Left,
    /// The right heart and the pulmonary artery.
    Right,
}

/// One time trace (x = simulated time).
#[derive(Clone, Debug)]
pub struct Channel {
    /// Legend label (`Aorta`).
    pub label: String,
    /// Short name for CSV headers (`ao_p_mmhg`).
    pub key: String,
    /// What is recorded.
    pub source: Source,
    /// Its plot.
    pub group: Group,
    /// Its diagram (`None`: both, as the septum and the pericardium).
    pub heart: Option<Heart>,
    /// The samples.
    pub ring: Ring,
}

impl Channel {
    /// Whether the trace is drawn in `heart`'s Wiggers diagram.
    pub fn shown_in(&self, heart: Heart) -> bool {
        self.heart.is_none_or(|h| h == heart)
    }
}

/// One pressure–volume loop (x = volume, y = pressure).
#[derive(Clone, Debug)]
pub struct PvChannel {
    /// `LV` / `RV`.
    pub label: String,
    /// The chamber's compartment index.
    pub chamber: usize,
    /// The samples.
    pub ring: Ring,
}

/// Every trace of the running model.
#[derive(Clone, Debug)]
pub struct Traces {
    /// Time traces, in plot order.
    pub channels: Vec<Channel>,
    /// PV loops (LV first).
    pub pv: Vec<PvChannel>,
    /// True when pressures are stored in kPa (else mmHg).
    pub kpa: bool,
    /// The loops of the last vena cava occlusion (kept until cleared, not by [`Self::clear`]).
    pub family: LoopFamily,
    /// True when a channel needs the couplings' read-out (septum, pericardium).
    needs_couplings: bool,
}

/// The family of loops of a vena cava occlusion, in display units, with the
/// end-systolic points and, when the run is done, the fitted ESPVR.
#[derive(Clone, Debug, Default)]
pub struct LoopFamily {
    /// One left-ventricular loop per beat of the ramp (x = volume \[ml\], y = pressure), oldest first.
    pub loops: Vec<Vec<PlotPoint>>,
    /// Each beat's end-systolic point (from the fit through the beats so far).
    pub es_points: Vec<PlotPoint>,
    /// The fitted ESPVR, once the occlusion is done.
    pub fit: Option<FamilyFit>,
    /// Beats the ramp runs (for the colour ramp and "beat k of n").
    pub planned: usize,
    kpa: bool,
}

/// The fitted ESPVR of a finished occlusion.
#[derive(Clone, Debug, PartialEq)]
pub struct FamilyFit {
    /// Slope \[mmHg/ml\].
    pub slope_mmhg_per_ml: f64,
    /// Volume-axis intercept \[ml\].
    pub intercept_ml: f64,
    /// Coefficient of determination.
    pub r_squared: f64,
    /// The model's Ees \[mmHg/ml\], if its left ventricle is an elastance chamber.
    pub model_ees_mmhg_per_ml: Option<f64>,
    /// The line to draw, two points in display units.
    pub line: Vec<PlotPoint>,
}

impl LoopFamily {
    /// True when no loop is kept.
    pub fn is_empty(&self) -> bool {
        self.loops.is_empty()
    }

    /// Forgets the loops, points and fit.
    pub fn clear(&mut self) {
        let kpa = self.kpa;
        *self = Self { kpa, ..Self::default() };
    }

    /// Starts a new family of `planned` beats.
    pub fn begin(&mut self, planned: usize) {
        self.clear();
        self.planned = planned;
    }

    /// Adds one beat's loop, (volume \[ml\], pressure \[mmHg\]) samples.
    pub fn push_loop(&mut self, samples: &[(f64, f64)]) {
        let conv = self.pressure_conversion();
        self.loops.push(samples.iter().map(|&(v, p)| PlotPoint::new(v, conv(p))).collect());
    }

    /// Replaces the end-systolic points, (volume \[ml\], pressure \[mmHg\]).
    pub fn set_es_points(&mut self, points: impl IntoIterator<Item = (f64, f64)>) {
        let conv = self.pressure_conversion();
        self.es_points = points.into_iter().map(|(v, p)| PlotPoint::new(v, conv(p))).collect();
    }

    /// Sets the fitted line P = slope·(V − intercept), drawn from the intercept
    /// to 15 % beyond the largest end-systolic volume.
    pub fn set_fit(&mut self, slope: f64, intercept_ml: f64, r_squared: f64, model_ees: Option<f64>) {
        let conv = self.pressure_conversion();
        let v_end = self.es_points.iter().map(|p| p.x).fold(intercept_ml, f64::max);
        let v_end = intercept_ml + 1.15 * (v_end - intercept_ml);
        let line = [intercept_ml, v_end].iter().map(|&v| PlotPoint::new(v, conv(slope * (v - intercept_ml)))).collect();
        self.fit = Some(FamilyFit {
            slope_mmhg_per_ml: slope,
            intercept_ml,
            r_squared,
            model_ees_mmhg_per_ml: model_ees,
            line,
        });
    }

    fn pressure_conversion(&self) -> fn(f64) -> f64 {
        if self.kpa { mmhg_to_kpa } else { std::convert::identity }
    }

    fn set_kpa(&mut self, kpa: bool) {
        if kpa == self.kpa {
            return;
        }
        let f = |p: f64| if kpa { mmhg_to_kpa(p) } else { crate::sim::units::kpa_to_mmhg(p) };
        let fit_line = self.fit.iter_mut().flat_map(|fit| fit.line.iter_mut());
        for p in self.loops.iter_mut().flatten().chain(self.es_points.iter_mut()).chain(fit_line) {
            p.y = f(p.y);
        }
        self.kpa = kpa;
    }
}

impl Traces {
    /// The traces a model shows: each heart's pressures (artery, ventricle,
    /// atrial side), its ventricle's volume and valve flows (the right heart's
    /// for its own Wiggers view); every compartment and connection for a model
    /// without a ventricle.
    pub fn for_network(network: &Network, kpa: bool) -> Self {
        let roles = network.roles();
        let mut channels = Vec::new();
        let comp = |i: usize| {
            let label = network.netlist().compartments.get(i).map(|c| c.label.clone()).unwrap_or_default();
            // The trace is the compartment's, whatever its law: a note on the law
            // ("Left ventricle (free wall law)" on Smith) belongs to the sliders.
            let label = label.split(" (").next().unwrap_or_default().trim().to_string();
            if label.is_empty() { network.compartment_name(i).to_string() } else { label }
        };
        let conn = |j: usize| {
            let label = network.netlist().connections.get(j).map(|c| c.label.clone()).unwrap_or_default();
            if label.is_empty() { network.connection_name(j).to_string() } else { label }
        };
        let mut add = |source: Source, group: Group, heart: Option<Heart>| {
            let (label, key) = match source {
                Source::Pressure(i) => (comp(i), format!("{}_p", network.compartment_name(i))),
                Source::Volume(i) => (comp(i), format!("{}_v_ml", network.compartment_name(i))),
                Source::Flow(j) => (conn(j), format!("{}_q_ml_s", network.connection_name(j))),
                Source::SeptalVolume => ("Septum (V_spt)".to_string(), "spt_v_ml".to_string()),
                Source::PericardialPressure => ("Pericardium".to_string(), "peri_p".to_string()),
            };
            channels.push(Channel { label, key, source, group, heart, ring: Ring::new(RING_CAPACITY) });
        };
        match roles.left {
            Some(left) => {
                // Each heart: its artery, ventricle and atrial side, the ventricle's
                // volume and its valves' flows.
                for (side, heart) in [(Some(left), Heart::Left), (roles.right, Heart::Right)] {
                    let Some(side) = side else { continue };
                    let h = Some(heart);
                    if let Some(a) = side.artery {
                        add(Source::Pressure(a), Group::Pressure, h);
                    }
                    add(Source::Pressure(side.ventricle), Group::Pressure, h);
                    if let Some(a) = side.atrium {
                        add(Source::Pressure(a), Group::Pressure, h);
                    }
                    add(Source::Volume(side.ventricle), Group::Volume, h);
                    if let Some(j) = side.inflow {
                        add(Source::Flow(j), Group::Flow, h);
                    }
                    if let Some(j) = side.outflow {
                        add(Source::Flow(j), Group::Flow, h);
                    }
                }
                // Smith's interaction: what the septum and the pericardium do over the beat.
                let couplings = &network.netlist().couplings;
                if couplings.iter().any(|c| matches!(c.law, CouplingLaw::Pericardium(_))) {
                    add(Source::PericardialPressure, Group::Pressure, None);
                }
                if couplings.iter().any(|c| matches!(c.law, CouplingLaw::Septum(_))) {
                    add(Source::SeptalVolume, Group::Septum, None);
                }
            }
            None => {
                for i in 0..network.compartment_count() {
                    if network.compartment_laws().get(i).is_some_and(|l| !l.is_boundary()) {
                        add(Source::Pressure(i), Group::Pressure, None);
                        add(Source::Volume(i), Group::Volume, None);
                    }
                }
                for j in 0..network.connection_count() {
                    add(Source::Flow(j), Group::Flow, None);
                }
            }
        }
        let mut pv = Vec::new();
        for (label, side) in [("LV", roles.left), ("RV", roles.right)] {
            if let Some(side) = side {
                pv.push(PvChannel { label: label.into(), chamber: side.ventricle, ring: Ring::new(RING_CAPACITY) });
            }
        }
        let needs_couplings =
            channels.iter().any(|c| matches!(c.source, Source::SeptalVolume | Source::PericardialPressure));
        let family = LoopFamily { kpa, ..LoopFamily::default() };
        Self { channels, pv, kpa, family, needs_couplings }
    }

    /// Records the state of `network` as one sample.
    pub fn record(&mut self, network: &Network, state: &State) {
        let t = state.time;
        let kpa = self.kpa;
        let couplings = if self.needs_couplings {
            network.coupling_readout(&state.volumes, state.activation)
        } else {
            Default::default()
        };
        let pressure = |i: usize| {
            let p = state.pressures.get(i).copied().unwrap_or(f64::NAN);
            if kpa { mmhg_to_kpa(p) } else { p }
        };
        for c in &mut self.channels {
            let y = match c.source {
                Source::Pressure(i) => pressure(i),
                Source::Volume(i) => state.volumes.get(i).copied().unwrap_or(f64::NAN),
                Source::Flow(j) => state.flows.get(j).copied().unwrap_or(f64::NAN),
                Source::SeptalVolume => couplings.septum_volume.unwrap_or(f64::NAN),
                Source::PericardialPressure => {
                    let p = couplings.pericardial_pressure.unwrap_or(f64::NAN);
                    if kpa { mmhg_to_kpa(p) } else { p }
                }
            };
            c.ring.push(t, y);
        }
        for c in &mut self.pv {
            let v = state.volumes.get(c.chamber).copied().unwrap_or(f64::NAN);
            c.ring.push(v, pressure(c.chamber));
        }
    }

    /// Forgets every sample (after a model change or a restored state).
    pub fn clear(&mut self) {
        for c in &mut self.channels {
            c.ring.clear();
        }
        for c in &mut self.pv {
            c.ring.clear();
        }
    }

    /// Time of the newest sample.
    pub fn last_time(&self) -> Option<f64> {
        self.channels.first().and_then(|c| c.ring.last()).map(|p| p.x)
    }

    /// Switches the stored pressures between mmHg and kPa, in place.
    pub fn set_kpa(&mut self, kpa: bool) {
        if kpa == self.kpa {
            return;
        }
        let f = |p: f64| if kpa { mmhg_to_kpa(p) } else { crate::sim::units::kpa_to_mmhg(p) };
        for c in &mut self.channels {
            if c.group == Group::Pressure {
                c.ring.map_y(f);
            }
        }
        for c in &mut self.pv {
            c.ring.map_y(f);
        }
        self.family.set_kpa(kpa);
        self.kpa = kpa;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ring_tail_is_contiguous_and_newest_last() {
        let mut r = Ring::new(4);
        for i in 0..10 {
            r.push(i as f64, 0.0);
            let xs: Vec<f64> = r.as_slice().iter().map(|p| p.x).collect();
            let lo = (i as i64 - 3).max(0);
            let want: Vec<f64> = (lo..=i as i64).map(|k| k as f64).collect();
            assert_eq!(xs, want);
        }
        assert_eq!(r.tail(2).len(), 2);
        assert_eq!(r.last().map(|p| p.x), Some(9.0));
    }
}
