//! Speed presets beside the speed slider: one click to the speeds a lecture
//! uses (a 60 s reflex response in 6 s of wall time at ×10).

use egui::Ui;

use crate::app::commands::Command;
use crate::app::view::Pieces;

/// Simulated seconds per wall second offered as buttons.
pub const SPEED_PRESETS: [f32; 4] = [1.0, 2.0, 5.0, 10.0];

impl Pieces<'_> {
    /// One selectable button per [`SPEED_PRESETS`] entry.
    pub(super) fn speed_presets(&mut self, ui: &mut Ui) {
        for s in SPEED_PRESETS {
            let selected = (self.settings.speed - s).abs() < 1e-3;
            let r = ui
                .selectable_label(selected, format!("×{s}"))
                .on_hover_text(format!("{s} simulated seconds per second"));
            if r.clicked() {
                self.push(Command::SetSpeed(s));
            }
        }
    }
}
