//! Shared by the UI test files: an app on a model, and a kittest harness that
//! runs the app's frame as eframe does (draw, then apply the queued commands).

use egui_kittest::Harness;
use haemolab::app::HaemoApp;
use haemolab::app::state::settings::Settings;

/// The app on `model` with default settings (it opens on the steady state).
pub fn app(model: &str) -> HaemoApp {
    let settings = Settings { model: model.into(), ..Settings::default() };
    HaemoApp::new(settings).unwrap()
}

/// kittest's harness builder with the app's fonts: kittest installs none and
/// panics on a character no font has, so every harness draws with what ships.
#[allow(dead_code)] // not every test file builds a harness
pub fn builder() -> egui_kittest::HarnessBuilder<HaemoApp> {
    Harness::builder().with_context_setup(haemolab::app::view::fonts::install)
}

/// A harness of `size` points whose frame draws the app and then applies the
/// commands the widgets queued.
#[allow(dead_code)] // not every test file drives widgets
pub fn frame_harness(app: HaemoApp, size: [f32; 2]) -> Harness<'static, HaemoApp> {
    builder().with_size(size).build_ui_state(
        |ui, app: &mut HaemoApp| {
            app.draw(ui);
            let ctx = ui.ctx().clone();
            app.apply_queued(Some(&ctx));
        },
        app,
    )
}
