//! The Posture panel, on models with a posture element (`heldt`): the tilt
//! slider with a little body on a tilt table that tilts with the current
//! (ramped) angle, the LBNP slider, the reflex and sequestration switches,
//! and the posture's other parameters folded away. Every change goes through
//! [`Command::SetParam`], as the sliders do; the slider ranges are the
//! parameter table's (`tilt.angle` 0–90°, `lbnp.pressure` 0–100 mmHg).

use egui::{Color32, Pos2, RichText, Stroke, Ui, Vec2};

use super::reflex::ReflexSwitch;
use crate::app::commands::Command;
use crate::app::view::Pieces;
use crate::app::view::palette;

pub use crate::app::view::widgets::{POSTURE_ELEMENTS, is_posture_element};
use crate::app::view::widgets::{ParamGroup, ParamRow, param_rows};
use crate::sim::elements::ControllerLaw;

/// The tilt angle's parameter.
pub const TILT_PATH: &str = "tilt.angle";
/// The LBNP level's parameter.
pub const LBNP_PATH: &str = "lbnp.pressure";
/// The sequestration switch.
pub const SEQUESTRATION_PATH: &str = "sequestration.enabled";
/// Quick tilt buttons \[deg\]: supine, the clinical tilt-table angle, standing.
pub const TILT_PRESETS: [(f64, &str); 3] = [(0.0, "Supine 0°"), (75.0, "Tilt 75°"), (90.0, "Upright 90°")];

/// The switches' labels (distinct from the Reflex panel's, which lists the same parameters).
pub const REFLEXES_LABEL: &str = "Reflexes on";
/// Arterial baroreflex switch label.
pub const ARTERIAL_LABEL: &str = "Arterial baroreflex";
/// Cardiopulmonary reflex switch label.
pub const CARDIOPULMONARY_LABEL: &str = "Cardiopulmonary reflex";
/// Sequestration switch label.
pub const SEQUESTRATION_LABEL: &str = "Sequestration (plasma into the tissues)";

/// What the panel shows.
#[derive(Clone, Debug, PartialEq)]
pub struct PostureView {
    /// The tilt slider (range 0–90° from the parameter table); its value is the target angle.
    pub tilt: Option<ParamRow>,
    /// The LBNP slider (range from the parameter table).
    pub lbnp: Option<ParamRow>,
    /// Reflexes on, arterial, cardiopulmonary, sequestration (those the model has).
    pub switches: Vec<ReflexSwitch>,
    /// Every other posture parameter (ramp, hydrostatic heads, sequestration sizes).
    pub other: Vec<ParamRow>,
    /// The tilt angle now, on its ramp \[deg\].
    pub angle_now_deg: f64,
    /// The LBNP level now \[mmHg\].
    pub lbnp_now_mmhg: f64,
    /// Plasma sequestered so far \[ml\].
    pub sequestered_ml: f64,
}

/// The panel's content (`None` on a model without a posture).
pub fn posture_view(core: &crate::app::state::core::Core) -> Option<PostureView> {
    let network = core.sim.network();
    if !network.has_posture() {
        return None;
    }
    let rows = param_rows(core);
    let find = |path: &str| rows.iter().find(|r| r.desc.path == path);
    // The table's own range: the default-centred slider range would stop a 0° tilt at 10°.
    let full_range = |r: &ParamRow| ParamRow { min: r.desc.min, max: r.desc.max, log: false, ..r.clone() };
    let switch = |r: &ParamRow, label: &str| ReflexSwitch {
        path: r.desc.path.clone(),
        label: label.to_string(),
        on: r.desc.value != 0.0,
    };
    let mut switches = Vec::new();
    let reflex = network.netlist().controllers.iter().find(|c| matches!(c.law, ControllerLaw::HeldtReflex(_)));
    if let Some(c) = reflex {
        for (key, label) in
            [("enabled", REFLEXES_LABEL), ("arterial", ARTERIAL_LABEL), ("cardiopulmonary", CARDIOPULMONARY_LABEL)]
        {
            if let Some(r) = find(&format!("{}.{key}", c.name)) {
                switches.push(switch(r, label));
            }
        }
    }
    if let Some(r) = find(SEQUESTRATION_PATH) {
        switches.push(switch(r, SEQUESTRATION_LABEL));
    }
    let other = rows
        .iter()
        .filter(|r| r.group == ParamGroup::Posture)
        .filter(|r| ![TILT_PATH, LBNP_PATH, SEQUESTRATION_PATH].contains(&r.desc.path.as_str()))
        .cloned()
        .collect();
    Some(PostureView {
        tilt: find(TILT_PATH).map(full_range),
        lbnp: find(LBNP_PATH).map(full_range),
        switches,
        other,
        angle_now_deg: network.tilt_angle_deg(),
        lbnp_now_mmhg: network.lbnp_now_mmhg(),
        sequestered_ml: core.sim.state().sequestered_ml,
    })
}

impl Pieces<'_> {
    /// The Posture panel (nothing on a model without a posture).
    pub(super) fn posture_panel(&mut self, ui: &mut Ui) {
        let view = match self.core.try_borrow() {
            Ok(c) => posture_view(&c),
            Err(_) => return,
        };
        let Some(view) = view else { return };
        egui::CollapsingHeader::new(RichText::new("Posture").strong())
            .id_salt("posture")
            .default_open(true)
            .show(ui, |ui| self.posture_view(ui, &view));
        ui.separator();
    }

    fn posture_view(&mut self, ui: &mut Ui, view: &PostureView) {
        tilt_figure(ui, view.angle_now_deg, view.lbnp_now_mmhg);
        if let Some(row) = &view.tilt {
            self.param_row(ui, row);
            ui.horizontal_wrapped(|ui| {
                for (angle, label) in TILT_PRESETS {
                    let current = row.desc.value == angle;
                    if ui.selectable_label(current, label).clicked() && !current {
                        self.push(Command::SetParam { path: row.desc.path.clone(), value: angle });
                    }
                }
            });
        }
        if let Some(row) = &view.lbnp {
            self.param_row(ui, row);
        }
        ui.label(format!(
            "now: {:.0}° · LBNP {:.0} mmHg · sequestered {:.0} ml",
            view.angle_now_deg, view.lbnp_now_mmhg, view.sequestered_ml
        ));
        let enabled = view.switches.first().filter(|s| s.label == REFLEXES_LABEL).is_none_or(|s| s.on);
        for s in &view.switches {
            let active = enabled || s.label == REFLEXES_LABEL || s.path == SEQUESTRATION_PATH;
            ui.add_enabled_ui(active, |ui| self.posture_switch(ui, s));
        }
        egui::CollapsingHeader::new("Ramp, hydrostatic heads, sequestration")
            .id_salt("posture_more")
            .default_open(false)
            .show(ui, |ui| {
                self.param_list(ui, view.other.iter(), None);
            });
    }

    fn posture_switch(&mut self, ui: &mut Ui, s: &ReflexSwitch) {
        let mut on = s.on;
        if ui.checkbox(&mut on, &s.label).on_hover_text(s.path.as_str()).changed() {
            self.push(Command::SetParam { path: s.path.clone(), value: if on { 1.0 } else { 0.0 } });
        }
    }
}

/// The body on a tilt table at `angle_deg` (0 lying, 90 upright), feet on
/// the footboard at the pivot, head up; an arc with the angle; the legs in a
/// box when LBNP is applied.
fn tilt_figure(ui: &mut Ui, angle_deg: f64, lbnp_mmhg: f64) {
    let width = ui.available_width().clamp(120.0, 260.0);
    let size = Vec2::new(width, 0.55 * width);
    let (response, painter) = ui.allocate_painter(size, egui::Sense::hover());
    let rect = response.rect;
    let dark = ui.visuals().dark_mode;
    let ink = if dark { Color32::from_gray(220) } else { Color32::from_gray(40) };
    let table = if dark { Color32::from_gray(110) } else { Color32::from_gray(150) };
    let body = Color32::from_rgb(0x1f, 0x4e, 0xb4);
    let a = (angle_deg.clamp(0.0, 90.0) as f32).to_radians();
    // Feet at the pivot, lower right; the body runs up-left at the angle.
    let length = (rect.width() * 0.62).min(rect.height() * 1.25);
    let pivot = Pos2::new(rect.right() - 0.22 * rect.width(), rect.bottom() - 0.18 * rect.height());
    let dir = Vec2::new(-a.cos(), -a.sin());
    let normal = Vec2::new(-dir.y, dir.x); // perpendicular, "up" from the table when lying
    let up = if normal.y < 0.0 { normal } else { -normal };
    let along = |d: f32, off: f32| pivot + dir * d + up * off;
    // Stand and floor.
    let floor = rect.bottom() - 2.0;
    painter.line_segment(
        [Pos2::new(rect.left() + 4.0, floor), Pos2::new(rect.right() - 4.0, floor)],
        Stroke::new(2.0, table),
    );
    painter.line_segment([pivot, Pos2::new(pivot.x, floor)], Stroke::new(4.0, table));
    // The table board and the footboard.
    painter.line_segment([along(-0.04 * length, 0.0), along(1.05 * length, 0.0)], Stroke::new(6.0, table));
    painter.line_segment([along(-0.04 * length, 0.0), along(-0.04 * length, 0.22 * length)], Stroke::new(5.0, table));
    // The body: legs, trunk, head (a stick figure lying on the board).
    let s = 0.07 * length; // body thickness offset from the board
    let hip = along(0.48 * length, s);
    let shoulder = along(0.84 * length, s);
    let head = along(0.95 * length, s);
    let stroke = Stroke::new((0.06 * length).clamp(4.0, 9.0), body);
    painter.line_segment([along(0.0, s), hip], stroke);
    painter.line_segment([hip, shoulder], Stroke::new((0.1 * length).clamp(6.0, 14.0), body));
    painter.circle_filled(head, (0.07 * length).clamp(5.0, 12.0), body);
    if lbnp_mmhg > 0.5 {
        // The LBNP box around the legs.
        let corners = [along(-0.02 * length, -0.05 * length), along(0.5 * length, -0.05 * length)];
        let far = [along(0.5 * length, 0.2 * length), along(-0.02 * length, 0.2 * length)];
        let outline = vec![corners[0], corners[1], far[0], far[1]];
        painter.add(egui::Shape::closed_line(outline, Stroke::new(2.0, palette::VERMILLION)));
    }
    // The angle: an arc from the horizontal at the pivot, and its value.
    let r = 0.3 * length;
    let n = 16;
    let arc: Vec<Pos2> = (0..=n)
        .map(|k| {
            let t = a * k as f32 / n as f32;
            pivot + Vec2::new(-t.cos(), -t.sin()) * r
        })
        .collect();
    if a > 0.01 {
        painter.add(egui::Shape::line(arc, Stroke::new(1.5, ink)));
    }
    let text_pos = Pos2::new(rect.left() + 6.0, rect.top() + 4.0);
    painter.text(text_pos, egui::Align2::LEFT_TOP, format!("{angle_deg:.0}°"), egui::FontId::proportional(22.0), ink);
    response.on_hover_text(format!("head-up tilt now {angle_deg:.0}° (0° lying, 90° upright)"));
}
