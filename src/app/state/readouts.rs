//! The read-outs table: which metrics, in which units, with the baseline's Δ.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use super::baseline::Baseline;
use super::core::Core;
use super::settings::PressureUnit;
use super::share::traces_csv;
use super::traces::Group;
use crate::sim::units::Unit;

/// How a read-out is shown.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// A quantity in its clinical unit; pressure-bearing units (pressure,
    /// elastance, stroke work) follow the mmHg/kPa toggle.
    Unit(Unit),
    /// A fraction shown in %; its Δ is in percentage points.
    Percent,
}

/// A pressure read-out.
const PRESSURE: Kind = Kind::Unit(Unit::Pressure);
/// A volume read-out.
const VOLUME: Kind = Kind::Unit(Unit::Volume);

/// The resting, supine adult's range of a read-out, in the metric's own
/// (clinical) units, from the published sources listed in docs/scenarios.md
/// ("Clinical ranges": ASE/EACVI chamber quantification, the ESC/ESH hypertension and
/// ESC/ERS pulmonary-hypertension guidelines, standard catheterisation values).
/// A value outside it is marked on screen (H / L, as on a lab report), so a lecturer sees at a
/// glance what a disease moved — and where a teaching circuit differs from a patient.
pub const RESTING_ADULT: &[(&str, f64, f64)] = &[
    ("hr_bpm", 60.0, 80.0),
    ("sv_ml", 60.0, 100.0),
    ("ef", 0.55, 0.70),
    ("co_l_min", 4.0, 7.0),
    ("sbp_mmhg", 100.0, 130.0),
    ("dbp_mmhg", 60.0, 85.0),
    ("map_mmhg", 70.0, 100.0),
    ("edv_ml", 100.0, 160.0),
    ("esv_ml", 35.0, 65.0),
    ("edp_mmhg", 5.0, 12.0),
    ("rv_sbp_mmhg", 15.0, 30.0),
    ("rv_dbp_mmhg", 4.0, 12.0),
    ("rv_map_mmhg", 10.0, 20.0),
    ("cvp_mmhg", 2.0, 8.0),
    ("pawp_mmhg", 6.0, 12.0),
    // A normal aortic valve: peak velocity under 2.5 m/s (4v² = 25 mmHg) and a
    // mean gradient under 10 mmHg (mild stenosis begins above); a normal
    // mitral valve: mean gradient under 5 mmHg (ASE/EACVI valve stenosis
    // recommendations). Shown only where a valve narrows (see `applies`), so
    // these mark a teaching model whose published valves are narrow.
    ("av_gradient_peak_mmhg", 0.0, 25.0),
    ("av_gradient_mean_mmhg", 0.0, 10.0),
    ("mv_gradient_mean_mmhg", 0.0, 5.0),
];

/// Values no living circulation reaches (metric key, highest, in clinical
/// units): a model driven there by a slider end (maximum stressed volume)
/// is marked as beyond physiology in the read-outs and the status line,
/// never shown as a patient. Systolic pressure above 300 mmHg, a stroke
/// volume above 250 ml, a cardiac output above 20 L/min (twice a trained
/// adult's maximum at rest-like rates), a ventricle over 600 ml.
pub const BEYOND_PHYSIOLOGY: &[(&str, f64)] = &[
    ("sbp_mmhg", 300.0),
    ("map_mmhg", 250.0),
    ("sv_ml", 250.0),
    ("co_l_min", 20.0),
    ("edv_ml", 600.0),
    ("esv_ml", 500.0),
    ("edp_mmhg", 60.0),
    ("rv_sbp_mmhg", 150.0),
    ("rv_sv_ml", 250.0),
];

/// The mark of a read-out beyond physiology ([`BEYOND_PHYSIOLOGY`]).
pub const BEYOND_FLAG: &str = "!!";

/// The read-outs of `metrics` beyond physiology, as text for the status line
/// (`SBP 462 mmHg (over 300)`); empty for a patient.
pub fn beyond_physiology(metrics: &BTreeMap<String, Option<f64>>) -> Vec<String> {
    let labels = READOUTS.iter().chain(RIGHT_READOUTS);
    BEYOND_PHYSIOLOGY
        .iter()
        .filter_map(|&(key, limit)| {
            let v = metrics.get(key).copied().flatten().filter(|v| *v > limit)?;
            let (label, _, kind) = labels.clone().find(|(_, k, _)| *k == key)?;
            let unit = symbol(*kind, PressureUnit::Mmhg);
            Some(format!("{label} {} {unit} (over {})", fmt_with(Some(v), 0), fmt_with(Some(limit), 0)))
        })
        .collect()
}

/// [`RESTING_ADULT`]'s range of `key`, if it has one.
pub fn resting_range(key: &str) -> Option<(f64, f64)> {
    RESTING_ADULT.iter().find(|(k, _, _)| *k == key).map(|&(_, lo, hi)| (lo, hi))
}

/// The left heart's read-outs: (label, metric key, kind).
pub const READOUTS: &[(&str, &str, Kind)] = &[
    ("HR", "hr_bpm", Kind::Unit(Unit::HeartRate)),
    ("SV", "sv_ml", VOLUME),
    ("EF", "ef", Kind::Percent),
    ("CO", "co_l_min", Kind::Unit(Unit::CardiacOutput)),
    ("SBP", "sbp_mmhg", PRESSURE),
    ("DBP", "dbp_mmhg", PRESSURE),
    ("MAP", "map_mmhg", PRESSURE),
    ("EDV", "edv_ml", VOLUME),
    ("ESV", "esv_ml", VOLUME),
    ("EDP", "edp_mmhg", PRESSURE),
    ("ESP", "esp_mmhg", PRESSURE),
    ("Stroke work", "stroke_work_mmhg_ml", Kind::Unit(Unit::StrokeWork)),
    ("Ea", "ea_mmhg_per_ml", Kind::Unit(Unit::Elastance)),
    ("Ees/Ea", "ees_ea", Kind::Unit(Unit::Ratio)),
];

/// The right heart and pulmonary circulation (models with a right ventricle).
/// The pressures a catheter reads first (PA, CVP, wedge), then the ventricle's.
pub const RIGHT_READOUTS: &[(&str, &str, Kind)] = &[
    ("PA systolic", "rv_sbp_mmhg", PRESSURE),
    ("PA diastolic", "rv_dbp_mmhg", PRESSURE),
    ("PA mean", "rv_map_mmhg", PRESSURE),
    ("CVP", "cvp_mmhg", PRESSURE),
    ("Wedge / LA", "pawp_mmhg", PRESSURE),
    ("RV EF", "rv_ef", Kind::Percent),
    ("RV systolic", "rv_p_max_mmhg", PRESSURE),
    ("RV EDP", "rv_edp_mmhg", PRESSURE),
    ("RV SV", "rv_sv_ml", VOLUME),
];

/// Read-outs the side panel folds under "more" in each block (the derived
/// indices and the septum's and ventricle's details), so that at 1280 × 720
/// the right heart's PA, CVP and wedge are on screen without scrolling.
pub const FOLDED_READOUTS: &[&str] = &[
    "esp_mmhg",
    "stroke_work_mmhg_ml",
    "ea_mmhg_per_ml",
    "ees_ea",
    "spt_v_min_ml",
    "spt_v_max_ml",
    "rv_p_max_mmhg",
    "rv_edp_mmhg",
    "rv_sv_ml",
];

/// Read-outs shown only for models that have them (Smith's septum and pericardium).
pub const OPTIONAL_READOUTS: &[(&str, &str, Kind)] = &[
    ("Pericardial P", "peri_p_mean_mmhg", PRESSURE),
    ("V_spt min", "spt_v_min_ml", VOLUME),
    ("V_spt max", "spt_v_max_ml", VOLUME),
    // Regurgitant fractions (clinical definitions, src/sim/beat.rs): shown only
    // while a valve leaks, in this beat or the baseline.
    ("Aortic RF", "ar_rf", Kind::Percent),
    ("Mitral RF", "mr_rf", Kind::Percent),
    ("Tricuspid RF", "tr_rf", Kind::Percent),
    ("Pulmonary RF", "pr_rf", Kind::Percent),
    // Beside the total SV while a left-heart valve leaks: CO is HR × forward SV.
    ("Forward SV (CO = HR × fwd)", "forward_sv_ml", VOLUME),
    // Transvalvular gradients (src/sim/beat.rs): shown only where a valve
    // narrows the flow by a clinically visible pressure drop.
    ("AV peak grad.", "av_gradient_peak_mmhg", PRESSURE),
    ("AV mean grad.", "av_gradient_mean_mmhg", PRESSURE),
    ("MV mean grad.", "mv_gradient_mean_mmhg", PRESSURE),
];

/// A mean transvalvular gradient below this is not shown \[mmHg\]: a healthy
/// valve's few mmHg would only crowd the table.
pub const MIN_SHOWN_GRADIENT_MMHG: f64 = 5.0;

/// The thesis's numerical test beds (one compartment `c` between fixed
/// pressures): what the thesis checks, no clinical read-outs.
pub const TEST_READOUTS: &[(&str, &str, Kind)] = &[
    ("P mean", "c_p_mean_mmhg", PRESSURE),
    ("P min", "c_p_min_mmhg", PRESSURE),
    ("P max", "c_p_max_mmhg", PRESSURE),
    ("V mean", "c_v_mean_ml", VOLUME),
    ("V min", "c_v_min_ml", VOLUME),
    ("V max", "c_v_max_ml", VOLUME),
    ("Cycle", "hr_bpm", Kind::Unit(Unit::HeartRate)),
];

/// A ventricle that moves less than this between EDV and ESV \[ml\] has not
/// ejected (heart block): its EF, Ea and ESP are not defined.
pub const MIN_EJECTION_ML: f64 = 0.5;

/// The text of a read-out that is not defined because the ventricle did not eject.
pub const NO_EJECTION: &str = "no ejection";

/// Whether an optional read-out applies: the model has it and, for a
/// regurgitant fraction, a valve actually leaks (for a gradient, narrows),
/// here or in the baseline.
fn applies(key: &str, metrics: &BTreeMap<String, Option<f64>>, base: Option<&BTreeMap<String, Option<f64>>>) -> bool {
    let above =
        |limit: f64| move |m: &BTreeMap<String, Option<f64>>| m.get(key).copied().flatten().is_some_and(|v| v > limit);
    if key.ends_with("_rf") {
        above(1e-4)(metrics) || base.is_some_and(above(1e-4))
    } else if key == "forward_sv_ml" {
        // Differs from the total SV only while the aortic or mitral valve leaks.
        let leaks = |m: &BTreeMap<String, Option<f64>>| {
            ["ar_rf", "mr_rf"].iter().any(|k| m.get(*k).copied().flatten().is_some_and(|v| v > 0.01))
        };
        leaks(metrics) || base.is_some_and(leaks)
    } else if key.contains("_gradient_") {
        // The valve's mean gradient decides for its peak too.
        let mean = key.replace("_peak_", "_mean_");
        let narrows = |m: &BTreeMap<String, Option<f64>>| {
            m.get(&mean).copied().flatten().is_some_and(|v| v > MIN_SHOWN_GRADIENT_MMHG)
        };
        narrows(metrics) || base.is_some_and(narrows)
    } else {
        metrics.contains_key(key)
    }
}

/// Whether the ventricle whose metrics carry `prefix` (`""` left, `"rv_"`
/// right) ejected in the beat: its outflow valve opened and it moved at
/// least [`MIN_EJECTION_ML`].
pub fn ejects(metrics: &BTreeMap<String, Option<f64>>, prefix: &str) -> bool {
    let get = |k: &str| metrics.get(&format!("{prefix}{k}")).copied().flatten();
    let opened = metrics.get(&format!("{prefix}outflow_open_s")).is_none_or(|t| t.is_some());
    opened && get("sv_ml").is_some_and(|sv| sv >= MIN_EJECTION_ML)
}

/// Read-outs that mean nothing without ejection (shown as [`NO_EJECTION`]),
/// and those that are then exactly zero.
const UNDEFINED_WITHOUT_EJECTION: &[&str] = &["ef", "esp_mmhg", "ea_mmhg_per_ml", "ees_ea"];
const ZERO_WITHOUT_EJECTION: &[&str] = &["sv_ml", "co_l_min", "stroke_work_mmhg_ml"];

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
    /// Δ in % of the baseline (None for a percentage, whose Δ is in points).
    pub percent: Option<f64>,
    /// Most decimals the quantity is shown with ([`max_decimals`]).
    pub decimals: usize,
    /// Shown instead of a missing value, or after the value (`no ejection`, `set`).
    pub note: Option<&'static str>,
    /// A percentage: Δ in percentage points.
    pub points: bool,
    /// The resting adult's range in the displayed unit ([`RESTING_ADULT`]), if it has one.
    pub resting: Option<(f64, f64)>,
    /// Displayed value per clinical (mmHg-based) value: 1, or kPa per mmHg for
    /// a pressure shown in kPa. The H/L mark is decided in clinical units, so
    /// a value is marked alike in mmHg and kPa.
    pub per_clinical: f64,
    /// Decimals of the value in clinical units ([`max_decimals`] in mmHg).
    pub clinical_decimals: usize,
    /// The limit of [`BEYOND_PHYSIOLOGY`] the value passes (displayed unit), if any.
    pub beyond: Option<f64>,
}

impl Readout {
    /// The value as text (`—` or the note when missing), without the unit.
    pub fn value_text(&self) -> String {
        match (self.value, self.note) {
            (None, Some(note)) => note.to_string(),
            (v, _) => fmt_with(v, self.decimals),
        }
    }

    /// Value, unit and note as shown: `72.4 ml`, `no ejection`, `80 bpm (set)`.
    pub fn text(&self) -> String {
        match (self.value, self.note) {
            (None, Some(note)) => note.to_string(),
            (None, None) => "—".into(),
            (Some(_), note) => {
                let mut t = self.value_text();
                if !self.unit.is_empty() {
                    t = format!("{t} {}", self.unit);
                }
                note.map_or(t.clone(), |n| format!("{t} ({n})"))
            }
        }
    }

    /// `H` above the resting adult's range, `L` below it (as a lab report marks them), or empty (within it,
    /// no range, no value). Compared as shown (rounded), so 80.0 bpm shown as
    /// "80" is never marked above 60–80.
    pub fn flag(&self) -> &'static str {
        if self.beyond.is_some() {
            return BEYOND_FLAG;
        }
        let (Some(v), Some((lo, hi))) = (self.value, self.resting) else { return "" };
        // Compared in clinical units as shown there (MAP 100.4 mmHg reads
        // "100", within 70–100, and is not marked in kPa either).
        let k = if self.per_clinical > 0.0 { self.per_clinical } else { 1.0 };
        let clinical = fmt_with(Some(v / k), self.clinical_decimals);
        let shown: f64 = clinical.parse().unwrap_or(v / k);
        let (lo, hi) = (lo / k, hi / k);
        // A range's ends as shown too (12 mmHg, not 12.0002 back from kPa).
        let end = |x: f64| fmt_with(Some(x), self.clinical_decimals).parse().unwrap_or(x);
        let (lo, hi) = (end(lo), end(hi));
        if shown > hi {
            "H"
        } else if shown < lo {
            "L"
        } else {
            ""
        }
    }

    /// [`Self::text`] with its [`Self::flag`]: `121 ml`, `0.2 mmHg L`.
    pub fn display_text(&self) -> String {
        match self.flag() {
            "" => self.text(),
            flag => format!("{} {flag}", self.text()),
        }
    }

    /// Why [`Self::flag`] marks the value, in words (`above the resting adult
    /// range 5–12 mmHg`), or None.
    pub fn range_note(&self) -> Option<String> {
        if let Some(limit) = self.beyond {
            let unit = if self.unit.is_empty() { String::new() } else { format!(" {}", self.unit) };
            return Some(format!(
                "beyond physiology (over {}{unit}): a state no patient survives, not a patient's read-out",
                fmt_with(Some(limit), self.decimals)
            ));
        }
        let (lo, hi) = self.resting?;
        let side = match self.flag() {
            "H" => "above",
            "L" => "below",
            _ => return None,
        };
        let unit = if self.unit.is_empty() { String::new() } else { format!(" {}", self.unit) };
        // "5–12", not "5.0–12.0": a range's ends are round numbers.
        let end = |v: f64| {
            let t = fmt_with(Some(v), self.decimals);
            if t.contains('.') { t.trim_end_matches('0').trim_end_matches('.').to_string() } else { t }
        };
        Some(format!("{side} the resting adult range {}–{}{unit}", end(lo), end(hi)))
    }

    /// [`Self::delta_text`] for the table's Δ column, whose heading says Δ
    /// and whose unit is the value's: `+1.2`, `+3 pts` (the percentage is
    /// the cell's hover text, [`Self::delta_text`]).
    pub fn delta_compact(&self) -> String {
        let Some(d) = self.delta else { return String::new() };
        let decimals = if self.points { self.decimals + 1 } else { self.decimals };
        let signed = signed_text(d, decimals);
        if self.points { format!("{signed} pts") } else { signed }
    }

    /// `Δ +1.2 (+3.4 %)`, `Δ +3 pts` for a percentage, or empty without a baseline.
    pub fn delta_text(&self) -> String {
        let Some(d) = self.delta else { return String::new() };
        // A change in a percentage is in points, with one more decimal than its value.
        let decimals = if self.points { self.decimals + 1 } else { self.decimals };
        let signed = signed_text(d, decimals);
        if self.points {
            return format!("Δ {signed} pts");
        }
        match self.percent {
            Some(p) => format!("Δ {signed} ({} %)", signed_text(p, 1)),
            None => format!("Δ {signed}"),
        }
    }
}

/// One line of the read-outs table as drawn: a read-out, or a pressure's
/// systolic, diastolic and mean on one line as a monitor shows them
/// (`BP 131/88 (102) mmHg`, `PA 25/10 (15) mmHg`).
#[derive(Clone, Debug, PartialEq)]
pub struct ShownRow {
    /// Label (`BP`, `SV`).
    pub label: String,
    /// Value with unit and marks (`131/88 (102) mmHg`, `0.2 mmHg L`).
    pub value: String,
    /// The Δ column (`+5/+3`, `+1.2`, `+3 pts`), or empty without a baseline.
    pub delta: String,
    /// The one-line Δ with its sign (`Δ +1.2 (+3.4 %)`) for a Δ below the value.
    pub delta_long: String,
    /// Why a value is marked (hover text), if one is.
    pub note: Option<String>,
}

/// The (systolic, diastolic, mean) keys shown on one line, with the line's label.
pub const PRESSURE_LINES: [(&str, [&str; 3]); 2] =
    [("BP", ["sbp_mmhg", "dbp_mmhg", "map_mmhg"]), ("PA", ["rv_sbp_mmhg", "rv_dbp_mmhg", "rv_map_mmhg"])];

/// `rows` as drawn: each of [`PRESSURE_LINES`] on one line where all three
/// read-outs are present (at the systolic's place), every other row as it is.
pub fn shown_rows(rows: &[Readout]) -> Vec<ShownRow> {
    let find = |key: &str| rows.iter().find(|r| r.key == key);
    let mut out = Vec::new();
    for r in rows {
        let line = PRESSURE_LINES.iter().find(|(_, keys)| keys.contains(&r.key));
        let parts = line.and_then(|(label, keys)| {
            let [s, d, m] = keys.map(find);
            Some((*label, [s?, d?, m?]))
        });
        match parts {
            Some((label, [s, d, m])) => {
                if r.key != s.key {
                    continue; // drawn on the systolic's line
                }
                // Whole mmHg (tenths of a kPa), as a monitor reads them.
                let decimals = s.decimals.saturating_sub(1);
                // One mark after the unit when the three agree (`159/107 (133) mmHg H`).
                let flags = [s.flag(), d.flag(), m.flag()];
                let same = flags.iter().all(|f| *f == flags[0]);
                let mark = |x: &Readout| {
                    let text = fmt_with(x.value, decimals);
                    match x.flag() {
                        flag if same || flag.is_empty() => text,
                        flag => format!("{text} {flag}"),
                    }
                };
                let mut value = format!("{}/{} ({}) {}", mark(s), mark(d), mark(m), s.unit);
                if same && !flags[0].is_empty() {
                    value = format!("{value} {}", flags[0]);
                }
                let delta = |x: &Readout| x.delta.map(|v| signed_text(v, decimals));
                // The column shows systolic/diastolic; the hover adds the mean.
                let (delta, delta_long) = match (delta(s), delta(d), delta(m)) {
                    (Some(a), Some(b), Some(c)) => (format!("{a}/{b}"), format!("Δ {a}/{b} ({c}) {}", s.unit)),
                    _ => (String::new(), String::new()),
                };
                let notes: Vec<String> =
                    [s, d, m].iter().filter_map(|x| x.range_note().map(|n| format!("{}: {n}", x.label))).collect();
                let note = (!notes.is_empty()).then(|| notes.join("\n"));
                out.push(ShownRow { label: label.to_string(), value, delta, delta_long, note });
            }
            None => out.push(ShownRow {
                label: r.label.to_string(),
                value: r.display_text(),
                delta: r.delta_compact(),
                delta_long: r.delta_text(),
                note: r.range_note(),
            }),
        }
    }
    out
}

/// A number for the screen with 3 significant digits and at most `max_decimals`
/// decimals (`—` if missing or not finite); zero is "0", never "-0.000".
pub fn fmt_with(value: Option<f64>, max_decimals: usize) -> String {
    let Some(v) = value.filter(|v| v.is_finite()) else { return "—".into() };
    let magnitude = if v == 0.0 { 0.0 } else { v.abs().log10().floor() };
    let decimals = (2.0 - magnitude).clamp(0.0, max_decimals as f64) as usize;
    let text = format!("{v:.decimals$}");
    // Zero is "0", whatever its sign or its decimals.
    if text.chars().all(|c| matches!(c, '0' | '.' | '-')) { "0".into() } else { text }
}

/// A number for the screen: 3 significant digits, at most 3 decimals (see [`fmt_with`]).
pub fn fmt(value: Option<f64>) -> String {
    fmt_with(value, 3)
}

/// `+1.2`, `-0.4`, or `0` when it rounds to zero at `decimals`.
pub fn signed_text(value: f64, decimals: usize) -> String {
    let text = fmt_with(Some(value.abs()), decimals);
    if text == "0" {
        text
    } else if value > 0.0 {
        format!("+{text}")
    } else {
        format!("-{text}")
    }
}

/// The most decimals a quantity is shown with: what a clinician reads
/// (EF 58 %, SBP 118 mmHg, EDP 7.4 mmHg, CO 5.12 L/min, Ea 1.52 mmHg/ml).
pub fn max_decimals(kind: Kind, unit: PressureUnit) -> usize {
    let kpa = unit == PressureUnit::Kpa;
    match kind {
        Kind::Percent => 0,
        Kind::Unit(Unit::HeartRate | Unit::StrokeWork) => 0,
        Kind::Unit(Unit::Volume | Unit::Flow) => 1,
        Kind::Unit(Unit::Pressure) => 1 + usize::from(kpa),
        Kind::Unit(Unit::CardiacOutput | Unit::Ratio) => 2,
        Kind::Unit(Unit::Elastance) => 2 + usize::from(kpa),
        Kind::Unit(_) => 3,
    }
}

/// A metric in display units (kPa-based when the toggle says so, % for a fraction).
pub fn convert(kind: Kind, unit: PressureUnit, value: Option<f64>) -> Option<f64> {
    let v = value.filter(|v| v.is_finite())?;
    Some(match kind {
        Kind::Unit(u) if unit == PressureUnit::Kpa => u.to_kpa_based(v),
        Kind::Percent => v * 100.0,
        Kind::Unit(_) => v,
    })
}

/// The unit symbol a read-out is shown with.
pub fn symbol(kind: Kind, unit: PressureUnit) -> &'static str {
    match kind {
        Kind::Unit(u) if unit == PressureUnit::Kpa => u.kpa_symbol(),
        Kind::Unit(u) => u.symbol(),
        Kind::Percent => "%",
    }
}

/// The table's rows for the current beat (and baseline): every block of
/// [`readout_blocks`], in order.
pub fn readouts(core: &Core, baseline: Option<&Baseline>, unit: PressureUnit) -> Vec<Readout> {
    readout_blocks(core, baseline, unit).into_iter().flat_map(|(_, rows)| rows).collect()
}

/// The read-outs in titled blocks: the left heart's, then (on a model with a
/// right ventricle) the right heart's and the lungs'; a numerical test bed
/// gets its compartment's statistics only.
pub fn readout_blocks(
    core: &Core,
    baseline: Option<&Baseline>,
    unit: PressureUnit,
) -> Vec<(&'static str, Vec<Readout>)> {
    let metrics = core.metrics();
    let base = baseline.map(|b| &b.metrics);
    if core.sim.network().netlist().is_numerical_test() {
        return vec![("Test compartment", rows_of(TEST_READOUTS, &metrics, base, unit))];
    }
    let mut blocks = vec![("Left heart", readouts_of(&metrics, base, unit))];
    let right = right_readouts(&metrics, base, unit);
    if !right.is_empty() {
        blocks.push(("Right heart and lungs", right));
    }
    blocks
}

/// The right heart's rows (empty on a model without a right ventricle).
pub fn right_readouts(
    metrics: &BTreeMap<String, Option<f64>>,
    base: Option<&BTreeMap<String, Option<f64>>>,
    unit: PressureUnit,
) -> Vec<Readout> {
    if !metrics.contains_key("rv_sv_ml") {
        return Vec::new();
    }
    rows_of(RIGHT_READOUTS, metrics, base, unit)
}

/// The table's rows for any beat's metrics, with Δ against `base` (the
/// baseline; in the compare view, side A).
pub fn readouts_of(
    metrics: &BTreeMap<String, Option<f64>>,
    base: Option<&BTreeMap<String, Option<f64>>>,
    unit: PressureUnit,
) -> Vec<Readout> {
    let present: Vec<(&str, &str, Kind)> =
        OPTIONAL_READOUTS.iter().copied().filter(|(_, key, _)| applies(key, metrics, base)).collect();
    let table: Vec<(&'static str, &'static str, Kind)> = READOUTS.iter().copied().chain(present).collect();
    rows_of(&table, metrics, base, unit)
}

/// One metric as the table shows it: SV, CO and stroke work are 0 and EF, ESP,
/// Ea and Ees/Ea undefined when the ventricle did not eject ([`ejects`]).
fn shown_value(key: &str, metrics: &BTreeMap<String, Option<f64>>) -> (Option<f64>, Option<&'static str>) {
    let value = metrics.get(key).copied().flatten();
    let (prefix, bare) = key.strip_prefix("rv_").map_or(("", key), |rest| ("rv_", rest));
    if !metrics.contains_key(&format!("{prefix}sv_ml")) || ejects(metrics, prefix) {
        return (value, None);
    }
    if UNDEFINED_WITHOUT_EJECTION.contains(&bare) {
        (None, Some(NO_EJECTION))
    } else if ZERO_WITHOUT_EJECTION.contains(&bare) {
        (value.map(|_| 0.0), None)
    } else if key == "hr_bpm" {
        // The driver's rate: the ventricles do not beat at it.
        (value, Some("set; no ejection"))
    } else {
        (value, None)
    }
}

fn rows_of(
    table: &[(&'static str, &'static str, Kind)],
    metrics: &BTreeMap<String, Option<f64>>,
    base: Option<&BTreeMap<String, Option<f64>>>,
    unit: PressureUnit,
) -> Vec<Readout> {
    table
        .iter()
        .filter(|(_, key, _)| metrics.contains_key(*key))
        .map(|&(label, key, kind)| {
            let (raw, note) = shown_value(key, metrics);
            let value = convert(kind, unit, raw);
            let base = base.and_then(|b| convert(kind, unit, shown_value(key, b).0));
            let delta = value.zip(base).map(|(v, b)| v - b);
            let points = kind == Kind::Percent;
            let percent = if points {
                None
            } else {
                delta.zip(base).and_then(|(d, b)| (b.abs() > 1e-12).then(|| 100.0 * d / b.abs()))
            };
            let decimals = max_decimals(kind, unit);
            let resting = resting_range(key)
                .and_then(|(lo, hi)| convert(kind, unit, Some(lo)).zip(convert(kind, unit, Some(hi))));
            let per_clinical = match kind {
                Kind::Unit(u) if unit == PressureUnit::Kpa => u.to_kpa_based(1.0),
                _ => 1.0,
            };
            let beyond = BEYOND_PHYSIOLOGY
                .iter()
                .find(|(k, _)| *k == key)
                .filter(|(_, limit)| raw.is_some_and(|v| v > *limit))
                .and_then(|&(_, limit)| convert(kind, unit, Some(limit)));
            Readout {
                per_clinical,
                clinical_decimals: max_decimals(kind, PressureUnit::Mmhg),
                beyond,
                label,
                key,
                value,
                unit: symbol(kind, unit),
                baseline: base,
                delta,
                percent,
                decimals,
                note,
                points,
                resting,
            }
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
        let key = if unit == PressureUnit::Kpa {
            r.key.replace("_mmhg_ml", "_mj").replace("_mmhg", "_kpa")
        } else {
            r.key.to_string()
        };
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
