//! What a panel or widget is handed for one frame: the state it reads, the
//! panel states it edits, where the panels went, and the queue its commands go
//! to. Panels and widgets are methods of [`Pieces`], so they see these pieces
//! and nothing else: they cannot apply a command, step the core or reach the
//! app's platform services (file reads, screenshots, the window's style). The
//! app ([`crate::app::HaemoApp`]) hands them out, then applies the queue.

use crate::app::commands::Command;
use crate::app::state::baseline::Baseline;
use crate::app::state::compare::Comparison;
use crate::app::state::core::SharedCore;
use crate::app::state::embed::{EmbedChoice, View, scenario_fragment};
use crate::app::state::fit::FitPanel;
use crate::app::state::settings::Settings;
use crate::app::state::traces::Group;
use crate::sim::presets;

/// The pieces of the app one frame's drawing is handed.
pub struct Pieces<'a> {
    /// The simulation (shared with the scripting hook on the web).
    pub core: &'a SharedCore,
    /// The settings (changed only by commands).
    pub settings: &'a Settings,
    /// The pinned baseline.
    pub baseline: &'a Option<Baseline>,
    /// The open two-scenario comparison (its view notes where its plots went).
    pub compare: &'a mut Option<Comparison>,
    /// The "Fit to patient" panel: form, fit in progress, last result.
    pub fit: &'a mut FitPanel,
    /// What the link asked to show (embed mode); the full app by default.
    pub view: &'a View,
    /// The Share menu's embed-code choices.
    pub embed_choice: &'a mut EmbedChoice,
    /// The text of the "load link / JSON" box.
    pub paste_text: &'a mut String,
    /// The plot below the pressures when the Wiggers diagram has room for two.
    pub wiggers_tab: &'a Option<Group>,
    /// Where this frame puts its panels.
    pub layout: &'a mut Layout,
    /// The read-outs panel's width \[points\] (what its table needs, steadied).
    pub readout_panel_width: &'a mut f32,
    /// The scenarios of the last model asked for (parsed once per model).
    pub scenario_cache: &'a mut Option<(String, Vec<presets::Scenario>)>,
    /// The commands, applied after the frame.
    pub queue: &'a mut Vec<Command>,
}

impl Pieces<'_> {
    /// Queues a command for after the frame.
    pub fn push(&mut self, command: Command) {
        self.queue.push(command);
    }

    /// The scenarios offered for a model (parsed once per model, not per frame).
    pub fn scenarios(&mut self, model: &str) -> &[presets::Scenario] {
        cached_scenarios(self.scenario_cache, model)
    }

    /// Whether a fit is running.
    pub fn is_fitting(&self) -> bool {
        self.fit.job.is_some()
    }

    /// The link of the running model and scenario, without any view keys
    /// ([`scenario_fragment`]).
    pub fn scenario_fragment(&self) -> String {
        self.core.try_borrow().map_or_else(|_| String::new(), |core| scenario_fragment(&core))
    }
}

/// The scenarios offered for `model`, parsed into `cache` once per model.
pub fn cached_scenarios<'c>(
    cache: &'c mut Option<(String, Vec<presets::Scenario>)>,
    model: &str,
) -> &'c [presets::Scenario] {
    if cache.as_ref().is_none_or(|(m, _)| m != model) {
        *cache = Some((model.to_string(), presets::scenarios_for(model)));
    }
    cache.as_ref().map_or(&[], |(_, list)| list.as_slice())
}
/// Where the last frame put its panels (the layout tests check that nothing
/// spills out of them).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Layout {
    /// (panel, rectangle in points).
    pub panels: Vec<(&'static str, egui::Rect)>,
    /// The read-outs' Δ went below the values (no room for a third column).
    pub readouts_two_line: bool,
    /// Heights of the Wiggers plots drawn \[points\].
    pub wiggers_heights: Vec<f32>,
}
