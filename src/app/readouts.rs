//! The read-outs table: which metrics, in which units, with the baseline's Δ.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use super::compare::Baseline;
use super::core::Core;
use super::settings::PressureUnit;
use super::share::traces_csv;
use super::traces::Group;
use crate::sim::units::{Unit, mmhg_to_kpa};

/// How a read-out is shown.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// A pressure: follows the mmHg/kPa toggle.
    Pressure,
    /// A fraction shown in %.
    Percent,
    /// A fixed clinical unit.
    Fixed(Unit),
}

/// The read-outs shown: (label, metric key, kind).
pub const READOUTS: &[(&str, &str, Kind)] = &[
    ("HR", "hr_bpm", Kind::Fixed(Unit::HeartRate)),
    ("SV", "sv_ml", Kind::Fixed(Unit::Volume)),
    ("EF", "ef", Kind::Percent),
    ("CO", "co_l_min", Kind::Fixed(Unit::CardiacOutput)),
    ("SBP", "sbp_mmhg", Kind::Pressure),
    ("DBP", "dbp_mmhg", Kind::Pressure),
    ("MAP", "map_mmhg", Kind::Pressure),
    ("EDV", "edv_ml", Kind::Fixed(Unit::Volume)),
    ("ESV", "esv_ml", Kind::Fixed(Unit::Volume)),
    ("EDP", "edp_mmhg", Kind::Pressure),
    ("ESP", "esp_mmhg", Kind::Pressure),
    ("Stroke work", "stroke_work_mmhg_ml", Kind::Fixed(Unit::StrokeWork)),
    ("Ea", "ea_mmhg_per_ml", Kind::Fixed(Unit::Elastance)),
    ("Ees/Ea", "ees_ea", Kind::Fixed(Unit::Ratio)),
];

/// Read-outs shown only for models that have them (Smith's septum and pericardium).
pub const OPTIONAL_READOUTS: &[(&str, &str, Kind)] = &[
    ("Pericardial pressure (mean)", "peri_p_mean_mmhg", Kind::Pressure),
    ("V_spt min", "spt_v_min_ml", Kind::Fixed(Unit::Volume)),
    ("V_spt max", "spt_v_max_ml", Kind::Fixed(Unit::Volume)),
    // Regurgitant fractions (clinical definitions, src/sim/beat.rs): shown only
    // while a valve leaks, in this beat or the baseline.
    ("Aortic RF", "ar_rf", Kind::Percent),
    ("Mitral RF", "mr_rf", Kind::Percent),
    ("Tricuspid RF", "tr_rf", Kind::Percent),
    ("Pulmonary RF", "pr_rf", Kind::Percent),
];

/// Whether an optional read-out applies: the model has it and, for a
/// regurgitant fraction, a valve actually leaks (here or in the baseline).
fn applies(key: &str, metrics: &BTreeMap<String, Option<f64>>, base: Option<&BTreeMap<String, Option<f64>>>) -> bool {
    let leaks = |m: &BTreeMap<String, Option<f64>>| m.get(key).copied().flatten().is_some_and(|v| v > 1e-4);
    if key.ends_with("_rf") { leaks(metrics) || base.is_some_and(leaks) } else { metrics.contains_key(key) }
}

/// One row of the table, in display units.
#[derive(Clone, Debug, PartialEq)]
pub struct Readout {
    /// Label (`SV`).
    pub label: &'static str,
    /// Metric key (`sv_ml`).
    pub key: &'static str,
    /// Current value (None: not available, or not finite).
    pub value: Option<f64>,
    /// Unit symbol.
    pub unit: &'static str,
    /// Baseline value, when pinned.
    pub baseline: Option<f64>,
    /// value − baseline.
    pub delta: Option<f64>,
    /// Δ in % of the baseline.
    pub percent: Option<f64>,
}

impl Readout {
    /// The value as text (`—` when missing).
    pub fn value_text(&self) -> String {
        fmt(self.value)
    }

    /// `Δ +1.2 (+3.4 %)`, or empty without a baseline.
    pub fn delta_text(&self) -> String {
        let signed = |d: f64| if d >= 0.0 { format!("+{}", fmt(Some(d))) } else { format!("-{}", fmt(Some(-d))) };
        match (self.delta, self.percent) {
            (Some(d), Some(p)) => format!("Δ {} ({p:+.1} %)", signed(d)),
            (Some(d), None) => format!("Δ {}", signed(d)),
            _ => String::new(),
        }
    }
}

/// A number for the screen: finite values with 3–4 significant digits, else `—`.
pub fn fmt(value: Option<f64>) -> String {
    match value.filter(|v| v.is_finite()) {
        Some(v) if v.abs() >= 1000.0 => format!("{v:.0}"),
        Some(v) if v.abs() >= 10.0 => format!("{v:.1}"),
        Some(v) if v.abs() >= 1.0 => format!("{v:.2}"),
        Some(v) => format!("{v:.3}"),
        None => "—".into(),
    }
}

fn convert(kind: Kind, unit: PressureUnit, value: Option<f64>) -> Option<f64> {
    let v = value.filter(|v| v.is_finite())?;
    Some(match kind {
        Kind::Pressure if unit == PressureUnit::Kpa => mmhg_to_kpa(v),
        Kind::Percent => v * 100.0,
        _ => v,
    })
}

fn symbol(kind: Kind, unit: PressureUnit) -> &'static str {
    match kind {
        Kind::Pressure => unit.symbol(),
        Kind::Percent => "%",
        Kind::Fixed(u) => u.symbol(),
    }
}

/// The table's rows for the current beat (and baseline).
pub fn readouts(core: &Core, baseline: Option<&Baseline>, unit: PressureUnit) -> Vec<Readout> {
    readouts_of(&core.metrics(), baseline.map(|b| &b.metrics), unit)
}

/// The table's rows for any beat's metrics, with Δ against `base` (the
/// baseline; in the compare view, side A).
pub fn readouts_of(
    metrics: &BTreeMap<String, Option<f64>>,
    base: Option<&BTreeMap<String, Option<f64>>>,
    unit: PressureUnit,
) -> Vec<Readout> {
    let present = OPTIONAL_READOUTS.iter().filter(|(_, key, _)| applies(key, metrics, base));
    READOUTS
        .iter()
        .chain(present)
        .map(|&(label, key, kind)| {
            let value = convert(kind, unit, metrics.get(key).copied().flatten());
            let base = base.and_then(|b| convert(kind, unit, b.get(key).copied().flatten()));
            let delta = value.zip(base).map(|(v, b)| v - b);
            let percent = delta.zip(base).and_then(|(d, b)| (b.abs() > 1e-12).then(|| 100.0 * d / b.abs()));
            Readout { label, key, value, unit: symbol(kind, unit), baseline: base, delta, percent }
        })
        .collect()
}

/// The last beat's traces and the read-outs as CSV text: a `key,value,unit`
/// table, a blank line, then one row per sample of every trace.
pub fn csv_export(core: &Core, unit: PressureUnit) -> Result<String, String> {
    let (a, b) = core.last_beat_range().ok_or("no complete beat recorded yet")?;
    let mut out = String::from("readout,value,unit\n");
    for r in readouts(core, None, unit) {
        // Keys name their unit: a kPa export says so (`sbp_kpa`).
        let key = if r.unit == PressureUnit::Kpa.symbol() { r.key.replace("_mmhg", "_kpa") } else { r.key.to_string() };
        let _ = writeln!(out, "{key},{},{}", r.value.map_or(String::new(), |v| v.to_string()), r.unit);
    }
    out.push('\n');
    let header: Vec<String> = core
        .traces
        .channels
        .iter()
        .map(|c| {
            if c.group == Group::Pressure {
                format!("{}_{}", c.key, unit.symbol().to_lowercase())
            } else {
                c.key.clone()
            }
        })
        .collect();
    let columns: Vec<&[egui_plot::PlotPoint]> =
        core.traces.channels.iter().map(|c| c.ring.as_slice().get(a..b).unwrap_or(&[])).collect();
    out.push_str(&traces_csv(&header, &columns));
    Ok(out)
}
