//! The native integration tests, in one test binary: each file of `tests/` is a module
//! here, so the suite is compiled and linked once instead of once per file, and the
//! binary `cargo test` builds (with the test build's features) is the one the desktop and
//! Python checks reuse. Run one file's tests with `cargo test --test all FILE::`, e.g.
//! `cargo test --test all parity::`. `tests/web.rs` is its own target: it runs in the
//! browser (`cargo test --release --target wasm32-unknown-unknown --test web`).
//!
//! A new test file must be listed below: `every_test_file_is_a_module_of_the_suite` fails,
//! naming it, until it is.
// Each file keeps its own `mod common;` (as when it was a binary of its own), so the shared
// helpers are compiled once per file that uses them.
#![allow(clippy::duplicate_mod)]

#[path = "adult_clinical.rs"]
mod adult_clinical;
#[path = "architecture.rs"]
mod architecture;
#[path = "arteries.rs"]
mod arteries;
#[path = "arteries_loop.rs"]
mod arteries_loop;
#[path = "batch.rs"]
mod batch;
#[path = "budgets.rs"]
mod budgets;
#[path = "cli.rs"]
mod cli;
#[path = "docs.rs"]
mod docs;
#[path = "fit.rs"]
mod fit;
#[path = "fonts.rs"]
mod fonts;
#[path = "fuzz_app.rs"]
mod fuzz_app;
#[path = "fuzz_json.rs"]
mod fuzz_json;
#[path = "fuzz_params.rs"]
mod fuzz_params;
#[path = "hardening.rs"]
mod hardening;
#[path = "heldt.rs"]
mod heldt;
#[path = "heldt_reference.rs"]
mod heldt_reference;
#[path = "heldt_scenarios.rs"]
mod heldt_scenarios;
#[path = "live_stepping.rs"]
mod live_stepping;
#[path = "parity.rs"]
mod parity;
#[path = "presets.rs"]
mod presets;
#[path = "scenarios.rs"]
mod scenarios;
#[path = "settle_job.rs"]
mod settle_job;
#[path = "shooting.rs"]
mod shooting;
#[path = "shooting_job.rs"]
mod shooting_job;
#[path = "smith.rs"]
mod smith;
#[path = "steady_states.rs"]
mod steady_states;
#[path = "ui.rs"]
mod ui;
#[path = "ui_a11y.rs"]
mod ui_a11y;
#[path = "ui_compare.rs"]
mod ui_compare;
#[path = "ui_first_frame.rs"]
mod ui_first_frame;
#[path = "ui_fit.rs"]
mod ui_fit;
#[path = "ui_lecture.rs"]
mod ui_lecture;
#[path = "ui_manoeuvres.rs"]
mod ui_manoeuvres;
#[path = "ui_posture.rs"]
mod ui_posture;
#[path = "ui_reflex.rs"]
mod ui_reflex;
#[path = "ui_settle.rs"]
mod ui_settle;
#[path = "ursino.rs"]
mod ursino;
#[path = "ursino_reference.rs"]
mod ursino_reference;
#[path = "ursino_scenarios.rs"]
mod ursino_scenarios;
#[path = "verification.rs"]
mod verification;

/// Every `tests/*.rs` file except this one and the browser suite is a module above, so no
/// test file is silently left out of `cargo test`.
#[test]
fn every_test_file_is_a_module_of_the_suite() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/tests");
    let this = include_str!("all.rs");
    let mut missing = Vec::new();
    for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.ends_with(".rs")
            && name != "all.rs"
            && name != "web.rs"
            && !this.contains(&format!("#[path = \"{name}\"]"))
        {
            missing.push(name);
        }
    }
    missing.sort();
    assert!(
        missing.is_empty(),
        "tests/all.rs does not list these test files, so cargo test would skip them: {missing:?}"
    );
}
