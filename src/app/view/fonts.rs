//! The app's typefaces: egui's defaults (Ubuntu Light for text, Hack for
//! numbers), subset to the characters the app writes (`assets/fonts/README.md`
//! says which and how), without their hinting instructions (egui's rasteriser
//! autohints them). The full fonts were 0.67 MB of the web download, these 0.14.

use std::sync::Arc;

/// Ubuntu Light, the proportional text face.
pub const PROPORTIONAL: &[u8] = include_bytes!("../../../assets/fonts/Ubuntu-Light-subset.ttf");
/// Hack, the monospace face of values and keys.
pub const MONOSPACE: &[u8] = include_bytes!("../../../assets/fonts/Hack-Regular-subset.ttf");

/// The two faces, each the other's fallback for a character it lacks.
pub fn definitions() -> egui::FontDefinitions {
    let mut fonts = egui::FontDefinitions::empty();
    fonts.font_data.insert("Ubuntu-Light".to_owned(), Arc::new(egui::FontData::from_static(PROPORTIONAL)));
    fonts.font_data.insert("Hack".to_owned(), Arc::new(egui::FontData::from_static(MONOSPACE)));
    fonts.families.insert(egui::FontFamily::Proportional, vec!["Ubuntu-Light".to_owned(), "Hack".to_owned()]);
    fonts.families.insert(egui::FontFamily::Monospace, vec!["Hack".to_owned(), "Ubuntu-Light".to_owned()]);
    fonts
}

/// Installs the faces (before the first frame, so it never draws without them).
pub fn install(ctx: &egui::Context) {
    ctx.set_fonts(definitions());
}
