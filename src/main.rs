//! `haemolab`: the command-line runner and desktop app (native), the web app (wasm32).
//!
//! Natively, `simulate`, `models` and `help` run the CLI; `gui` or no argument
//! opens the desktop window (with the `gui` feature).

#[cfg(not(target_arch = "wasm32"))]
fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    #[cfg(feature = "gui")]
    if matches!(args.first().map(String::as_str), None | Some("gui")) {
        if let Err(e) = run_gui() {
            eprintln!("haemolab: error: could not open the window: {e}");
            std::process::exit(1);
        }
        return;
    }
    match haemolab::cli::run(&args) {
        Ok(text) => print!("{text}"),
        Err(e) => {
            eprintln!("haemolab: error: {}", e.message);
            std::process::exit(e.code);
        }
    }
}

#[cfg(all(not(target_arch = "wasm32"), feature = "gui"))]
fn run_gui() -> eframe::Result {
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default().with_title("HaemoLab").with_inner_size([1400.0, 900.0]),
        ..Default::default()
    };
    eframe::run_native(
        "HaemoLab",
        options,
        Box::new(|cc| Ok(Box::new(haemolab::app::HaemoApp::from_creation_context(cc)?))),
    )
}

#[cfg(all(target_arch = "wasm32", feature = "gui"))]
fn main() {
    haemolab::web::start();
}

#[cfg(all(target_arch = "wasm32", not(feature = "gui")))]
fn main() {}
