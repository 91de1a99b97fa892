//! The trend strip: heart rate, mean arterial pressure, stroke volume and
//! every reflex effector over the last [`TREND_WINDOW_S`] of simulated time
//! ([`POSTURE_TREND_WINDOW_S`] on a model with a posture: a tilt's response
//! and return take minutes), one sample per finished beat. The reflex acts over tens of seconds while the Wiggers
//! window shows two beats, so this is where its response is seen.
//!
//! The samples live in [`Ring`]s (the traces' ring buffer), drawn with
//! `PlotPoints::Borrowed`: a frame copies nothing. Effectors are stored as a
//! percentage of their basal value, so seven quantities in four units share
//! one axis. Basal is the controlled parameter's value in the model as loaded
//! (Ursino's Tables 2.9–2.10 resting values: Emax,lv 2.95 mmHg/ml, …, the
//! heart period 60/HR), where the closed loop settles; not the effector's θ0,
//! which the resting sympathetic drive is added to.

use super::traces::Ring;
use crate::sim::beat::BeatSummary;
use crate::sim::elements::{ControllerLaw, Drive};
use crate::sim::network::Network;
use crate::sim::units::mmhg_to_kpa;

/// Simulated time the strip shows \[s\].
pub const TREND_WINDOW_S: f64 = 120.0;
/// Simulated time the strip shows on a model with a posture (`heldt`) \[s\]:
/// the tilt, the reflexes' response over tens of seconds, the sequestration's
/// minutes.
pub const POSTURE_TREND_WINDOW_S: f64 = 300.0;
/// Beats each trend ring holds: [`POSTURE_TREND_WINDOW_S`] at up to 300 bpm.
pub const TREND_CAPACITY: usize = 1500;
/// One effector of a controller, as the app names it.
#[derive(Clone, Debug, PartialEq)]
pub struct EffectorInfo {
    /// The controller's name (its parameters' prefix: `baroreflex`).
    pub controller: String,
    /// The effector's name (`emax_lv`; its switch is `{controller}.{name}_on`).
    pub name: String,
    /// The parameter it writes (`lv.ees`, `heart_period`).
    pub target: String,
    /// What a student reads: "Emax, left ventricle", "Heart period (vagal)".
    pub label: String,
}

/// Every effector of every controller of `network`, in netlist order.
pub fn effectors(network: &Network) -> Vec<EffectorInfo> {
    let netlist = network.netlist();
    let mut out = Vec::new();
    for c in &netlist.controllers {
        let ControllerLaw::CarotidBaroreflex(law) = &c.law else { continue };
        for e in &law.effectors {
            let shared = law.effectors.iter().filter(|f| f.target == e.target).count() > 1;
            let mut label = target_label(network, &e.target);
            if shared {
                label.push_str(match e.drive {
                    Drive::Sympathetic => " (sympathetic)",
                    Drive::Vagal => " (vagal)",
                });
            }
            out.push(EffectorInfo {
                controller: c.name.clone(),
                name: e.name.clone(),
                target: e.target.clone(),
                label,
            });
        }
    }
    out
}

/// A controlled parameter's short name for the trend's key: the quantity and
/// a chamber's name ("Emax LV") or the element label's first word
/// ("R splanchnic", "Vu extrasplanchnic").
pub fn short_target_label(network: &Network, target: &str) -> String {
    if target == "heart_period" {
        return "Heart period".into();
    }
    let netlist = network.netlist();
    let (element, key) = target.split_once('.').unwrap_or((target, ""));
    let quantity = match key {
        "ees" => "Emax",
        "resistance" => "R",
        "unstressed_volume" => "Vu",
        other => other,
    };
    let chamber = netlist
        .compartment_index(element)
        .is_some_and(|i| network.compartment_laws().get(i).is_some_and(|l| l.is_chamber()));
    let word = if chamber {
        element.to_uppercase()
    } else {
        let label = netlist
            .compartments
            .iter()
            .find(|c| c.name == element)
            .map(|c| c.label.as_str())
            .or_else(|| netlist.connections.iter().find(|c| c.name == element).map(|c| c.label.as_str()))
            .unwrap_or(element);
        label.split_whitespace().next().unwrap_or(element).to_lowercase()
    };
    format!("{quantity} {word}")
}

/// A controlled parameter's name for the screen: the quantity, then the
/// element's label ("Emax, left ventricle", "Vu, splanchnic veins"); a
/// resistance's connection label already says what it is.
pub fn target_label(network: &Network, target: &str) -> String {
    if target == "heart_period" {
        return "Heart period".into();
    }
    let netlist = network.netlist();
    let (element, key) = target.split_once('.').unwrap_or((target, ""));
    let label = netlist
        .compartments
        .iter()
        .find(|c| c.name == element)
        .map(|c| c.label.clone())
        .or_else(|| netlist.connections.iter().find(|c| c.name == element).map(|c| c.label.clone()))
        .filter(|l| !l.is_empty())
        .unwrap_or_else(|| element.to_string());
    match key {
        "resistance" if label.to_lowercase().contains("resistance") => label,
        "resistance" => format!("R, {}", lower_first(&label)),
        "ees" => format!("Emax, {}", lower_first(&label)),
        "unstressed_volume" => format!("Vu, {}", lower_first(&label)),
        _ => format!("{key}, {}", lower_first(&label)),
    }
}

/// A controlled parameter's value in the model now (the heart period from the heart rate).
fn basal_value(network: &Network, target: &str) -> f64 {
    if target == "heart_period" {
        let hr = network.netlist().heart_rate_bpm;
        return if hr > 0.0 { 60.0 / hr } else { f64::NAN };
    }
    network.param(target).unwrap_or(f64::NAN)
}

fn lower_first(text: &str) -> String {
    let mut chars = text.chars();
    chars.next().map_or_else(String::new, |c| c.to_lowercase().chain(chars).collect())
}

/// One trended target: its label, the θ0 it is a percentage of, its samples.
#[derive(Clone, Debug)]
pub struct TrendSeries {
    /// Key label ([`short_target_label`]).
    pub label: String,
    /// Its basal value (target unit, see the module doc); the samples are a percentage of it.
    pub basal: f64,
    /// (end of beat \[s\], beat mean \[% of basal\]).
    pub ring: Ring,
}

/// The trend strip's data.
#[derive(Clone, Debug)]
pub struct Trend {
    /// (end of beat \[s\], heart rate \[bpm\]).
    pub hr: Ring,
    /// (end of beat \[s\], mean arterial pressure \[mmHg or kPa\]).
    pub map: Ring,
    /// (end of beat \[s\], left stroke volume \[ml\]).
    pub sv: Ring,
    /// Simulated time shown \[s\] ([`TREND_WINDOW_S`] or [`POSTURE_TREND_WINDOW_S`]).
    pub window_s: f64,
    /// One series per controlled target, in the beat summary's order
    /// ([`BeatSummary::controls`]); empty on a model without a reflex.
    pub effectors: Vec<TrendSeries>,
    /// True when [`Self::map`] holds kPa.
    pub kpa: bool,
}

impl Trend {
    /// An empty trend for `network`'s controllers.
    pub fn for_network(network: &Network, kpa: bool) -> Self {
        // Targets in first-appearance order, as the network groups them (and so
        // as `controller_values` and the beat summaries list them).
        let mut targets: Vec<(String, String)> = Vec::new();
        for e in effectors(network) {
            if !targets.iter().any(|t| t.0 == e.controller && t.1 == e.target) {
                targets.push((e.controller, e.target));
            }
        }
        let effectors = targets
            .into_iter()
            .map(|(_, target)| TrendSeries {
                label: short_target_label(network, &target),
                basal: basal_value(network, &target),
                ring: Ring::new(TREND_CAPACITY),
            })
            .collect();
        let window_s = if network.has_posture() { POSTURE_TREND_WINDOW_S } else { TREND_WINDOW_S };
        Self {
            hr: Ring::new(TREND_CAPACITY),
            map: Ring::new(TREND_CAPACITY),
            sv: Ring::new(TREND_CAPACITY),
            window_s,
            effectors,
            kpa,
        }
    }

    /// Records one finished beat: its rate, MAP and effector means.
    pub fn push_beat(&mut self, beat: &BeatSummary) {
        let t = beat.start_time + beat.duration;
        self.hr.push(t, beat.heart_rate_bpm());
        let map = beat.left.map_or(f64::NAN, |s| s.mean_arterial);
        self.map.push(t, if self.kpa { mmhg_to_kpa(map) } else { map });
        self.sv.push(t, beat.left.map_or(f64::NAN, |s| s.sv));
        for (series, (_, mean)) in self.effectors.iter_mut().zip(&beat.controls) {
            let percent = if series.basal != 0.0 { 100.0 * mean / series.basal } else { f64::NAN };
            series.ring.push(t, percent);
        }
    }

    /// Fills the window before the first sample (or before `beat`'s end if
    /// empty) with `beat` repeated back in time, one sample a beat period,
    /// no further back than time 0: the strip of a periodic steady state,
    /// which has always looked like this (opening on one, or after a settle).
    pub fn fill_before(&mut self, beat: &BeatSummary) {
        let period = beat.duration;
        if period.is_nan() || period <= 0.0 {
            return;
        }
        let first = self.hr.as_slice().first().map_or(beat.start_time + period, |p| p.x);
        let from = (first - self.window_s).max(0.0);
        let room = TREND_CAPACITY.saturating_sub(self.len());
        let n = (((first - from) / period).floor().max(0.0) as usize).min(room);
        if n == 0 {
            return;
        }
        let kept = self.clone();
        self.clear();
        let mut past = beat.clone();
        for k in (1..=n).rev() {
            past.start_time = first - (k as f64 + 1.0) * period;
            self.push_beat(&past);
        }
        let again = |to: &mut Ring, from: &Ring| {
            for p in from.as_slice() {
                to.push(p.x, p.y);
            }
        };
        again(&mut self.hr, &kept.hr);
        again(&mut self.map, &kept.map);
        again(&mut self.sv, &kept.sv);
        for (to, from) in self.effectors.iter_mut().zip(&kept.effectors) {
            again(&mut to.ring, &from.ring);
        }
    }

    /// Beats held.
    pub fn len(&self) -> usize {
        self.hr.len()
    }

    /// True before the first beat.
    pub fn is_empty(&self) -> bool {
        self.hr.is_empty()
    }

    /// Forgets every sample.
    pub fn clear(&mut self) {
        self.hr.clear();
        self.map.clear();
        self.sv.clear();
        for s in &mut self.effectors {
            s.ring.clear();
        }
    }

    /// Switches the stored MAP between mmHg and kPa, in place.
    pub fn set_kpa(&mut self, kpa: bool) {
        if kpa != self.kpa {
            self.map.map_y(if kpa { mmhg_to_kpa } else { crate::sim::units::kpa_to_mmhg });
            self.kpa = kpa;
        }
    }
}
