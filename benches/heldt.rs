//! Heldt benchmark: ns per analysed step of `heldt`
//! (12 compartments, arctan veins, caval junction, posture, reflex) against
//! the `six` analysed step, both Gauss–Seidel at dt 1e-4 s (goal: heldt ≤
//! 3 × six), at 75° tilt with the reflex working.
//!
//! ```text
//! cargo bench --no-default-features --bench heldt          # criterion, then the table
//! cargo bench --no-default-features --bench heldt -- NONE  # the table only
//! ```
//! Each criterion iteration runs 7500 analysed steps. The table: best of 5
//! runs of 150 000 steps each; written to
//! `$CARGO_TARGET_DIR/heldt-bench-report.md` (else `target/`).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use std::fmt::Write as _;

use criterion::{Criterion, criterion_group};
use haemolab::sim::{Scheme, SettleMethod, Simulation, presets};

const DT: f64 = 1e-4;

/// `six` at its steady state; `heldt` settled with the reflex frozen, then
/// tilted to 75° with the reflex on and run 30 s (ramps over, reflex busy).
fn ready(model: &str) -> Simulation {
    let netlist = presets::model(model).unwrap_or_else(|e| panic!("{e}"));
    let mut sim = Simulation::new(netlist, Scheme::GaussSeidel, DT).unwrap_or_else(|e| panic!("{e}"));
    if model == "heldt" {
        sim.set_param("reflex.enabled", 0.0).unwrap();
    }
    sim.reach_steady_state(SettleMethod::Shooting, 2000, 1e-6).unwrap();
    if model == "heldt" {
        sim.set_param("reflex.enabled", 1.0).unwrap();
        sim.set_param("tilt.angle", 75.0).unwrap();
        sim.run_for(30.0).unwrap();
    }
    sim
}

fn bench_heldt(c: &mut Criterion) {
    common::bench_analysed_models(c, "heldt", &["six", "heldt"], ready);
}

criterion_group!(benches, bench_heldt);

fn summary() {
    let n = 150_000;
    let ns = common::best_analysed_ns(&["six", "heldt"], ready, n);
    let mut text = String::from("# Heldt benchmark (`cargo bench --no-default-features --bench heldt`)\n\n");
    let _ = writeln!(
        text,
        "Gauss–Seidel, dt 1e-4 s, analysed steps (`Simulation::step`), best of 5 × {n} steps; load {}.\n",
        common::load_average()
    );
    let _ = writeln!(text, "| case | ns/step |\n|---|---:|");
    let _ = writeln!(text, "| six with analysis | {:.1} |", ns[0]);
    let _ = writeln!(text, "| heldt with analysis (75°, reflex on) | {:.1} |", ns[1]);
    let _ = writeln!(text, "| heldt / six | **{:.2}** (goal ≤ 3) |", ns[1] / ns[0]);
    print!("{text}");
    common::write_report("heldt-bench-report.md", &text);
}

fn main() {
    common::bench_main(|| false, benches, summary);
}
