//! "Pin as baseline": a copy of one beat's loop, traces and read-outs, drawn
//! in grey behind the live ones; the read-outs show Δ and % against it.

use std::collections::BTreeMap;

use egui_plot::PlotPoint;

use super::core::Core;
use super::traces::{Group, Heart};
use crate::sim::units::{kpa_to_mmhg, mmhg_to_kpa};

/// A pinned beat.
#[derive(Clone, Debug)]
pub struct Baseline {
    /// Read-outs of the pinned beat (clinical units, the CLI's keys).
    pub metrics: BTreeMap<String, Option<f64>>,
    /// PV loops (same order as the live ones).
    pub pv: Vec<Vec<PlotPoint>>,
    /// Time traces, time from the beat's start, with their plot group and diagram.
    pub traces: Vec<(Group, Option<Heart>, Vec<PlotPoint>)>,
    /// The traces shifted onto the beats on screen (rebuilt once per beat, not per frame).
    pub shifted: Vec<(Group, Option<Heart>, Vec<PlotPoint>)>,
    /// Pressures stored in kPa.
    kpa: bool,
    aligned_to: Option<f64>,
}

impl Baseline {
    /// Pins the last finished beat; `None` before the first one.
    pub fn capture(core: &Core) -> Option<Self> {
        let (a, b) = core.last_beat_range()?;
        let start = core.beats.back()?.start;
        let traces = core
            .traces
            .channels
            .iter()
            .map(|c| {
                let pts = c.ring.as_slice().get(a..b).unwrap_or(&[]);
                (c.group, c.heart, pts.iter().map(|p| PlotPoint::new(p.x - start, p.y)).collect())
            })
            .collect();
        let pv = core.traces.pv.iter().map(|c| c.ring.as_slice().get(a..b).unwrap_or(&[]).to_vec()).collect();
        let mut baseline =
            Self { metrics: core.metrics(), pv, traces, shifted: Vec::new(), kpa: core.traces.kpa, aligned_to: None };
        baseline.align(core);
        Some(baseline)
    }

    /// Re-aligns the grey traces with the latest beat start (only when a new beat began).
    pub fn align(&mut self, core: &Core) {
        let Some(start) = core.beats.back().map(|m| m.start + m.duration) else { return };
        if self.aligned_to == Some(start) {
            return;
        }
        self.aligned_to = Some(start);
        // The beat in progress and the three before it: enough for any window shown.
        let starts: Vec<f64> = std::iter::once(start).chain(core.beats.iter().rev().take(3).map(|m| m.start)).collect();
        self.shifted = self
            .traces
            .iter()
            .flat_map(|(group, heart, pts)| {
                starts.iter().map(move |offset| {
                    (*group, *heart, pts.iter().map(|p| PlotPoint::new(p.x + offset, p.y)).collect::<Vec<_>>())
                })
            })
            .collect();
    }

    /// Converts the stored pressures between mmHg and kPa.
    pub fn set_kpa(&mut self, kpa: bool) {
        if kpa == self.kpa {
            return;
        }
        let f = |y: f64| if kpa { mmhg_to_kpa(y) } else { kpa_to_mmhg(y) };
        for loop_ in &mut self.pv {
            loop_.iter_mut().for_each(|p| p.y = f(p.y));
        }
        for (group, _, pts) in self.traces.iter_mut().chain(self.shifted.iter_mut()) {
            if *group == Group::Pressure {
                pts.iter_mut().for_each(|p| p.y = f(p.y));
            }
        }
        self.kpa = kpa;
    }
}
