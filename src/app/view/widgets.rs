//! Widgets: the parameter sliders (rows, ranges, groups), the read-out grid,
//! text sizes and shortcuts. They read the state and queue [`Command`]s; they
//! know no panel.

use egui::{RichText, Ui};

use super::pieces::Pieces;
use crate::app::commands::Command;
use crate::app::state::core::Core;
use crate::app::state::readouts::{Readout, fmt, fmt_with, shown_rows};
use crate::app::state::settings::PressureUnit;
use crate::sim::elements::ParamScale;
use crate::sim::network::ParamDesc;

/// The posture's parameter prefixes (`tilt.angle`, `lbnp.pressure`, `sequestration.enabled`, …).
pub const POSTURE_ELEMENTS: [&str; 3] = ["tilt", "lbnp", "sequestration"];

/// True if the parameter path belongs to the posture element.
pub fn is_posture_element(element: &str) -> bool {
    POSTURE_ELEMENTS.contains(&element)
}

/// Keyboard shortcuts (key, description), listed in the help panel.
pub const SHORTCUTS: &[(egui::Key, &str, &str)] = &[
    (egui::Key::Space, "Space", "play / pause"),
    (egui::Key::ArrowRight, "Right arrow", "step one beat"),
    (egui::Key::S, "S", "jump to steady state"),
    (egui::Key::Escape, "Esc", "stop settling; close help / comparison"),
    (egui::Key::B, "B", "pin / clear the baseline"),
    (egui::Key::R, "R", "reset to the scenario"),
    (egui::Key::Plus, "+", "faster"),
    (egui::Key::Equals, "=", "faster"),
    (egui::Key::Minus, "−", "slower"),
    (egui::Key::U, "U", "mmHg / kPa"),
    (egui::Key::T, "T", "light / dark theme"),
    (egui::Key::F, "F", "presenter mode (large)"),
    (egui::Key::H, "H", "this help"),
    (egui::Key::F1, "F1", "this help"),
];

/// Smallest text in presenter mode \[points\]: with its zoom of at least
/// 1.15 at 1280 pixels wide, every text is ≥ 18 pixels on a projector.
pub const PRESENTER_SMALL_PT: f32 = 16.0;

/// Text sizes readable on a projector even without presenter mode; presenter
/// mode (zoomed as well) raises the small text to [`PRESENTER_SMALL_PT`].
pub fn apply_text_sizes(style: &mut egui::Style, presenter: bool) {
    use egui::{FontFamily, FontId, TextStyle};
    let small = if presenter { PRESENTER_SMALL_PT } else { 13.0 };
    style.text_styles = [
        (TextStyle::Heading, FontId::new(24.0, FontFamily::Proportional)),
        (TextStyle::Body, FontId::new(17.0, FontFamily::Proportional)),
        (TextStyle::Monospace, FontId::new(16.0, FontFamily::Monospace)),
        (TextStyle::Button, FontId::new(17.0, FontFamily::Proportional)),
        (TextStyle::Small, FontId::new(small, FontFamily::Proportional)),
    ]
    .into();
    style.spacing.slider_width = 150.0;
}

/// Which slider group a parameter belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum ParamGroup {
    /// Heart rate, chambers, the activation driver.
    Heart,
    /// Valve resistances and backflow factors.
    Valves,
    /// Vessel resistances, compliances, boundary pressures.
    Vessels,
    /// Stressed volume.
    Blood,
    /// A controller's parameters (drawn by the Reflex panel, not in [`Self::ALL`]).
    Reflex,
    /// Tilt, LBNP, sequestration (drawn by the Posture panel, not in [`Self::ALL`]).
    Posture,
}

impl ParamGroup {
    /// All groups, in panel order.
    pub const ALL: [ParamGroup; 4] = [ParamGroup::Heart, ParamGroup::Valves, ParamGroup::Vessels, ParamGroup::Blood];

    /// Heading text.
    pub fn title(self) -> &'static str {
        match self {
            ParamGroup::Heart => "Heart",
            ParamGroup::Valves => "Valves",
            ParamGroup::Vessels => "Vessels",
            ParamGroup::Blood => "Blood",
            ParamGroup::Reflex => "Reflex",
            ParamGroup::Posture => "Posture",
        }
    }
}

/// `response` labelled by the element's heading (if any), then by its own label.
fn labelled(response: egui::Response, heading: Option<egui::Id>, label: egui::Id) -> egui::Response {
    let response = match heading {
        Some(h) => response.labelled_by(h),
        None => response,
    };
    response.labelled_by(label)
}

/// A parameter's control: its group, slider range and scenario default.
#[derive(Clone, Debug, PartialEq)]
pub struct ParamRow {
    /// The parameter (current value included).
    pub desc: ParamDesc,
    /// Its group.
    pub group: ParamGroup,
    /// Slider minimum.
    pub min: f64,
    /// Slider maximum.
    pub max: f64,
    /// Logarithmic slider.
    pub log: bool,
    /// The scenario's value (the mark), if the scenario defines one.
    pub default: Option<f64>,
    /// A valve's backflow factor: +∞ = competent (shown as a checkbox).
    pub backflow: bool,
    /// Written by a running reflex ([`Core::controlled_params`]): greyed, its
    /// value the last beat's (the heart rate the beat's, not the reflex's
    /// instantaneous rate of this step).
    pub controlled: Option<f64>,
}

/// Backflow factor offered when a competent valve is made leaky (the thesis's k).
pub const LEAKY_BACKFLOW_FACTOR: f64 = 20.0;

/// The slider range for a parameter around its scenario default.
pub fn slider_range(path: &str, scale: ParamScale, default: f64) -> (f64, f64, bool) {
    if path == "heart_rate" {
        return (20.0, 250.0, false);
    }
    if path.ends_with(".backflow_factor") {
        return (1.0, 1000.0, true);
    }
    match scale {
        ParamScale::Positive if default > 0.0 && default.is_finite() => (default / 10.0, default * 10.0, true),
        // An ideal (0) Voigt outflow valve (ursino's av, pulv): linear from 0.
        ParamScale::Positive if default == 0.0 => (0.0, 0.1, false),
        ParamScale::Positive => (1e-3, 1e3, true),
        ParamScale::NonNegative => (0.0, (2.0 * default).max(10.0), false),
        ParamScale::Any => {
            let d = if default.is_finite() { default } else { 0.0 };
            let span = d.abs().max(10.0);
            (d - span, d + span, false)
        }
    }
}

/// Every parameter of the running model as a slider row, in group order.
pub fn param_rows(core: &Core) -> Vec<ParamRow> {
    let network = core.sim.network();
    let netlist = network.netlist();
    let controlled = core.controlled_params();
    let beat_hr = core.sim.last_beat().map(crate::sim::BeatSummary::heart_rate_bpm);
    let mut rows: Vec<ParamRow> = network
        .params()
        .into_iter()
        .map(|desc| {
            let element = desc.path.split_once('.').map_or(desc.path.as_str(), |(e, _)| e);
            let group = if desc.path == "stressed_volume" {
                ParamGroup::Blood
            } else if netlist.controllers.iter().any(|c| c.name == element) {
                ParamGroup::Reflex
            } else if network.has_posture() && is_posture_element(element) {
                ParamGroup::Posture
            } else if desc.path == "heart_rate" || element == "driver" {
                ParamGroup::Heart
            } else if let Some(i) = netlist.compartment_index(element) {
                if network.compartment_laws().get(i).is_some_and(|l| l.is_chamber()) {
                    ParamGroup::Heart
                } else {
                    ParamGroup::Vessels
                }
            } else if let Some(j) = netlist.connection_index(element) {
                if network.connection_laws().get(j).is_some_and(|l| l.is_valve()) {
                    ParamGroup::Valves
                } else {
                    ParamGroup::Vessels
                }
            } else if netlist.external_pressures.iter().any(|x| x.name == element) {
                ParamGroup::Vessels
            } else {
                // Coupling elements (septum, pericardium) belong to the heart.
                ParamGroup::Heart
            };
            let default = core.default_of(&desc.path);
            let centre = default.unwrap_or(desc.value);
            let (mut min, mut max, log) = slider_range(&desc.path, desc.scale, centre);
            // A clinical model's sliders end at states a patient could be in.
            if let Some((lo, hi)) = crate::sim::limits::physiological_span(&desc.path, desc.unit)
                && netlist.group == "Clinical models"
                && group != ParamGroup::Valves
                && centre > 0.0
            {
                (min, max) = (centre * lo, centre * hi);
            }
            // Never beyond the parameter table's allowed range.
            let (min, max) = (min.max(desc.min), max.min(desc.max));
            let backflow = desc.path.ends_with(".backflow_factor");
            let controlled = controlled.contains(&desc.path).then(|| {
                if desc.path == "heart_rate" {
                    beat_hr.filter(|h| h.is_finite()).unwrap_or(desc.value)
                } else {
                    desc.value
                }
            });
            ParamRow { desc, group, min, max, log, default, backflow, controlled }
        })
        .collect();
    rows.sort_by_key(|r| r.group);
    rows
}

impl Pieces<'_> {
    /// Parameter rows under one heading per element: the element's name once
    /// (unless it repeats `heading`), then each row's own label — one line
    /// each instead of "Left ventricle (free wall law) · Ees …" wrapping over
    /// three lines in presenter mode. Each slider is still labelled by both
    /// (element and parameter) for screen readers.
    pub fn param_list<'r>(&mut self, ui: &mut Ui, rows: impl Iterator<Item = &'r ParamRow>, heading: Option<&str>) {
        let mut element: Option<(String, Option<egui::Id>)> = None;
        for row in rows {
            if element.as_ref().is_none_or(|(name, _)| *name != row.desc.element) {
                let id = if heading == Some(row.desc.element.as_str()) {
                    None
                } else {
                    ui.add_space(4.0);
                    Some(ui.label(RichText::new(&row.desc.element).strong()).id)
                };
                element = Some((row.desc.element.clone(), id));
            }
            let heading = element.as_ref().and_then(|(_, id)| *id);
            self.param_row_under(ui, row, true, heading);
        }
    }

    /// One parameter's label, slider and number, its label naming the element too.
    pub fn param_row(&mut self, ui: &mut Ui, row: &ParamRow) {
        self.param_row_under(ui, row, false, None);
    }

    /// [`Self::param_row`]; with `named_above` the element is named by a
    /// heading above, not in the label: `heading` (its id, which the slider
    /// is labelled by too), or the panel's own heading when `None`.
    fn param_row_under(&mut self, ui: &mut Ui, row: &ParamRow, named_above: bool, heading: Option<egui::Id>) {
        let d = &row.desc;
        // Pressure-bearing units (pressure, elastance, compliance, resistance)
        // follow the mmHg/kPa toggle; the core always gets clinical units.
        let kpa = d.unit.pressure_power() != 0 && self.settings.pressure_unit == PressureUnit::Kpa;
        let shown = |v: f64| if kpa { d.unit.to_kpa_based(v) } else { v };
        let stored = |v: f64| if kpa { d.unit.from_kpa_based(v) } else { v };
        let unit = if kpa { d.unit.kpa_symbol() } else { d.unit.symbol() };
        let name = if named_above { d.label.to_string() } else { format!("{} · {}", d.element, d.label) };
        let title = if unit.is_empty() { name } else { format!("{name} [{unit}]") };
        if let Some(value) = row.controlled {
            // The reflex's: greyed, the last beat's value, how to take it over.
            ui.add_enabled_ui(false, |ui| {
                ui.label(&title);
                ui.label(format!("{} (set by the reflex)", fmt(Some(shown(value)))));
            })
            .response
            .on_disabled_hover_text(
                "the reflex sets this parameter: freeze the reflex (or this effector) to set it by hand",
            );
            return;
        }
        let label = ui.label(&title);
        if row.backflow {
            let mut competent = d.value.is_infinite();
            let r = ui.checkbox(&mut competent, "competent (no backflow)");
            if r.changed() {
                let value = if competent {
                    f64::INFINITY
                } else {
                    row.default.filter(|v| v.is_finite()).unwrap_or(LEAKY_BACKFLOW_FACTOR)
                };
                self.queue.push(Command::SetParam { path: d.path.clone(), value });
            }
            if competent {
                return;
            }
        }
        // The number at the right edge first, then the slider in what is left:
        // both always fit the panel, whatever the text size (presenter mode).
        let row_size = egui::vec2(ui.available_width(), ui.spacing().interact_size.y);
        ui.allocate_ui_with_layout(row_size, egui::Layout::right_to_left(egui::Align::Center), |ui| {
            let current = shown(d.value);
            let mut typed = current;
            let speed = (current.abs() * 0.005).max(1e-6);
            // Three significant digits on screen (typing keeps what is typed).
            // Typed text that is not a finite number ("inf", "abc") leaves the value as it was.
            let number = egui::DragValue::new(&mut typed)
                .speed(speed)
                .custom_formatter(|v, _| fmt_with(Some(v), 6))
                .custom_parser(|t| t.trim().replace('−', "-").parse::<f64>().ok().filter(|v| v.is_finite()));
            let field = labelled(ui.add(number), heading, label.id).on_hover_text(format!(
                "{} — type a value; scenario default {}",
                d.path,
                fmt(row.default.map(shown))
            ));
            ui.spacing_mut().slider_width = (ui.available_width() - 8.0).clamp(40.0, 150.0);
            let mut value = current;
            let slider = ui.add(
                egui::Slider::new(&mut value, shown(row.min)..=shown(row.max))
                    .logarithmic(row.log)
                    .show_value(false)
                    .clamping(egui::SliderClamping::Never),
            );
            let slider = labelled(slider, heading, label.id);
            // Keyboard: a step of the slider's own (×10 with Shift), not egui's one point.
            let keyed = super::a11y::keyboard_value(ui, &slider, current, (shown(row.min), shown(row.max)), row.log);
            if let Some(v) = keyed {
                value = v;
            }
            if let Some(def) = row.default.filter(|v| v.is_finite()) {
                mark_default(ui, &slider, row, def);
            }
            if (slider.changed() || keyed.is_some()) && value != current {
                self.queue.push(Command::SetParam { path: d.path.clone(), value: stored(value) });
            } else if field.changed() && typed != current {
                self.queue.push(Command::SetParam { path: d.path.clone(), value: stored(typed) });
            }
        });
    }
}

/// The heading of the read-outs' Δ column: one symbol, no wider than its
/// numbers ("Δ from baseline" widened the panel past its room in presenter
/// mode); the status line and the hover say what it is.
pub const DELTA_HEADING: &str = "Δ";

/// Read-out rows as a grid: label, value (its range on hover), and the Δ from
/// the baseline beside the value, or under it with `two_line`.
pub fn readout_grid(ui: &mut Ui, id: impl egui::AsIdSalt, rows: &[Readout], with_baseline: bool, two_line: bool) {
    let columns = if with_baseline && !two_line { 3 } else { 2 };
    // Grey that keeps its contrast on both themes.
    let grey = ui.visuals().weak_text_color();
    egui::Grid::new(id).striped(true).num_columns(columns).show(ui, |ui| {
        if with_baseline && !two_line {
            // The Δ column's heading (its cells are bare numbers).
            ui.label("");
            ui.label("");
            ui.label(RichText::new(DELTA_HEADING).small().color(grey)).on_hover_text("change from the pinned baseline");
            ui.end_row();
        }
        for r in shown_rows(rows) {
            ui.label(RichText::new(&r.label).strong());
            let value = |ui: &mut Ui| {
                let shown = ui.label(RichText::new(&r.value).monospace());
                if let Some(note) = &r.note {
                    shown.on_hover_text(note);
                }
            };
            if with_baseline && two_line {
                ui.vertical(|ui| {
                    value(ui);
                    ui.label(RichText::new(&r.delta_long).small().color(grey));
                });
            } else {
                value(ui);
                if with_baseline {
                    ui.label(RichText::new(&r.delta).small().color(grey)).on_hover_text(&r.delta_long);
                }
            }
            ui.end_row();
        }
    });
}

/// A tick under the slider at the scenario's default.
fn mark_default(ui: &Ui, slider: &egui::Response, row: &ParamRow, default: f64) {
    let t = if row.log {
        let (lo, hi) = (row.min.max(1e-300), row.max.max(1e-300));
        (default.max(1e-300) / lo).ln() / (hi / lo).ln()
    } else if row.max > row.min {
        (default - row.min) / (row.max - row.min)
    } else {
        0.5
    };
    if !(0.0..=1.0).contains(&t) {
        return;
    }
    let rect = slider.rect;
    let inset = rect.height() / 2.0;
    let x = rect.left() + inset + (rect.width() - 2.0 * inset) * t as f32;
    let color = ui.visuals().strong_text_color();
    ui.painter().line_segment([egui::pos2(x, rect.bottom() - 3.0), egui::pos2(x, rect.bottom() + 2.0)], (2.0, color));
}
