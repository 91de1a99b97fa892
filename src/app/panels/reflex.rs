//! The Reflex panel, on models with a controller: the reflex on/off, open
//! loop with the clamped sinus pressure, one switch per effector, and every
//! other controller parameter folded away. Generic over the controller's
//! parameters (read from `Network::params` by the controller's name and the
//! effectors of its law), every change through [`Command::SetParam`], as the
//! sliders do.

use egui::{RichText, Ui};

use crate::app::commands::Command;
use crate::app::state::trend::effectors;
use crate::app::view::Pieces;
use crate::app::view::widgets::{ParamGroup, ParamRow, param_rows};
use crate::sim::units::Unit;

/// A controller's on/off switch key (0 freezes every effector).
pub const ENABLED_KEY: &str = "enabled";
/// Its open-loop switch key (1: the sensed pressure is clamped).
pub const OPEN_LOOP_KEY: &str = "open_loop";
/// The clamped sensed pressure's key, used while open.
pub const CLAMP_KEY: &str = "carotid_pressure";
/// The clamp slider's range \[mmHg\]: the classic open-loop sigmoid's span.
pub const CLAMP_RANGE_MMHG: (f64, f64) = (40.0, 200.0);

/// One switch of the panel: its parameter path, label and state.
#[derive(Clone, Debug, PartialEq)]
pub struct ReflexSwitch {
    /// Parameter path (`baroreflex.r_sp_on`).
    pub path: String,
    /// Checkbox text.
    pub label: String,
    /// On (value ≠ 0).
    pub on: bool,
}

/// What the panel shows for one controller.
#[derive(Clone, Debug, PartialEq)]
pub struct ReflexView {
    /// The controller's label ("Carotid baroreflex").
    pub title: String,
    /// Reflex on/off.
    pub enabled: Option<ReflexSwitch>,
    /// Open loop.
    pub open_loop: Option<ReflexSwitch>,
    /// The clamped pressure's slider (range [`CLAMP_RANGE_MMHG`]).
    pub clamp: Option<ParamRow>,
    /// One per effector, then any other switch of the controller.
    pub effector_switches: Vec<ReflexSwitch>,
    /// Every other parameter (gains, time constants, delays, basal values, afferent).
    pub other: Vec<ParamRow>,
}

/// The panel's content for every controller of the running model (empty
/// without one).
pub fn reflex_views(core: &crate::app::state::core::Core) -> Vec<ReflexView> {
    let network = core.sim.network();
    let rows: Vec<ParamRow> = param_rows(core).into_iter().filter(|r| r.group == ParamGroup::Reflex).collect();
    let info = effectors(network);
    network
        .netlist()
        .controllers
        .iter()
        .map(|c| {
            let prefix = format!("{}.", c.name);
            let mine: Vec<&ParamRow> = rows.iter().filter(|r| r.desc.path.starts_with(&prefix)).collect();
            let key = |r: &ParamRow| r.desc.path[prefix.len()..].to_string();
            let switch = |r: &ParamRow, label: String| ReflexSwitch {
                path: r.desc.path.clone(),
                label,
                on: r.desc.value != 0.0,
            };
            let find = |k: &str| mine.iter().find(|r| key(r) == k).copied();
            let enabled = find(ENABLED_KEY).map(|r| switch(r, "Reflex on".into()));
            let open_loop = find(OPEN_LOOP_KEY).map(|r| switch(r, "Open loop: clamp the sinus pressure".into()));
            let clamp = find(CLAMP_KEY).map(|r| ParamRow {
                min: CLAMP_RANGE_MMHG.0,
                max: CLAMP_RANGE_MMHG.1,
                log: false,
                ..r.clone()
            });
            let mut effector_switches: Vec<ReflexSwitch> = info
                .iter()
                .filter(|e| e.controller == c.name)
                .filter_map(|e| find(&format!("{}_on", e.name)).map(|r| switch(r, e.label.clone())))
                .collect();
            let placed = |r: &ParamRow| {
                let k = key(r);
                [ENABLED_KEY, OPEN_LOOP_KEY, CLAMP_KEY].contains(&k.as_str())
                    || effector_switches.iter().any(|s| s.path == r.desc.path)
            };
            let (switches, other): (Vec<&ParamRow>, Vec<&ParamRow>) =
                mine.iter().copied().filter(|r| !placed(r)).partition(|r| r.desc.unit == Unit::Switch);
            // Any further switch (the heart period's as a whole): its label without "on (1) / frozen (0)".
            effector_switches.extend(switches.into_iter().map(|r| {
                let label = r.desc.label.split(" on (1)").next().unwrap_or(r.desc.label).to_string();
                switch(r, label)
            }));
            ReflexView {
                title: if c.label.is_empty() { c.name.clone() } else { c.label.clone() },
                enabled,
                open_loop,
                clamp,
                effector_switches,
                other: other.into_iter().cloned().collect(),
            }
        })
        .collect()
}

impl Pieces<'_> {
    /// The Reflex panel (nothing on a model without a controller).
    pub(super) fn reflex_panel(&mut self, ui: &mut Ui) {
        let (views, posture) = match self.core.try_borrow() {
            Ok(c) if c.sim.network().has_controllers() => (reflex_views(&c), c.sim.network().has_posture()),
            _ => return,
        };
        for view in views {
            // With a Posture panel (heldt), whose switches already turn the
            // reflexes on and off, this one starts closed: one set of switches on screen.
            egui::CollapsingHeader::new(RichText::new(format!("Reflex · {}", view.title)).strong())
                .id_salt(("reflex", &view.title))
                .default_open(!posture)
                .show(ui, |ui| self.reflex_view(ui, &view));
        }
        ui.separator();
    }

    fn reflex_view(&mut self, ui: &mut Ui, view: &ReflexView) {
        if let Some(s) = &view.enabled {
            self.switch(ui, s, "off: every effector and the heart period stay where they are");
        }
        let enabled = view.enabled.as_ref().is_none_or(|s| s.on);
        ui.add_enabled_ui(enabled, |ui| {
            if let Some(s) = &view.open_loop {
                self.switch(ui, s, "the sinus senses the pressure set below, not the arterial pressure");
                if s.on
                    && let Some(row) = &view.clamp
                {
                    self.param_row(ui, row);
                }
            }
            ui.label(RichText::new("Effectors").strong());
            for s in &view.effector_switches {
                self.switch(ui, s, "off: this effector stays at its current value");
            }
        });
        egui::CollapsingHeader::new("Gains, time constants, basal values")
            .id_salt(("reflex_more", &view.title))
            .default_open(false)
            .show(ui, |ui| {
                self.param_list(ui, view.other.iter(), None);
            });
    }

    fn switch(&mut self, ui: &mut Ui, s: &ReflexSwitch, hover: &str) {
        let mut on = s.on;
        if ui.checkbox(&mut on, &s.label).on_hover_text(format!("{} — {hover}", s.path)).changed() {
            self.push(Command::SetParam { path: s.path.clone(), value: if on { 1.0 } else { 0.0 } });
        }
    }
}
