//! Ursino benchmark: ns per analysed step of `ursino`
//! (Voigt ventricles, carotid baroreflex) against the `six` analysed step,
//! both Gauss–Seidel at dt 1e-4 s (goal: ursino ≤ 2.5 × six), and the wall
//! time of `Simulation::settle_reflex` from the model's start.
//!
//! ```text
//! cargo bench --no-default-features --bench ursino          # criterion, then the table
//! cargo bench --no-default-features --bench ursino -- NONE  # the table only
//! ```
//! Each criterion iteration runs 7500 analysed steps. The table: best of 5
//! runs of 150 000 steps each, from the periodic steady state; written to
//! `$CARGO_TARGET_DIR/ursino-bench-report.md` (else `target/`).
//!
//! Instruction counts (stable on a loaded machine): `HAEMOLAB_BENCH_MEASURE=CASE:STEPS`
//! (CASE 0 = six, 1 = ursino) runs only that case's analysed steps inside
//! `analysed`, after a settle, and exits; under
//! `valgrind --tool=callgrind --toggle-collect='*analysed*'` the difference
//! of two STEPS gives instructions per step.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use std::fmt::Write as _;
use std::time::Instant;

use criterion::{Criterion, criterion_group};
use haemolab::sim::{Scheme, Simulation, presets};

const DT: f64 = 1e-4;

fn settled(model: &str) -> Simulation {
    let netlist = presets::model(model).unwrap_or_else(|e| panic!("{e}"));
    let mut sim = Simulation::new(netlist, Scheme::GaussSeidel, DT).unwrap_or_else(|e| panic!("{e}"));
    let _ = sim.settle_reflex();
    sim
}

fn bench_ursino(c: &mut Criterion) {
    common::bench_analysed_models(c, "ursino", &["six", "ursino"], settled);
}

criterion_group!(benches, bench_ursino);

fn summary() {
    let n = 150_000;
    let ns = common::best_analysed_ns(&["six", "ursino"], settled, n);
    let mut settle = f64::INFINITY;
    let mut simulated = 0.0;
    for _ in 0..3 {
        let mut sim = Simulation::new(presets::model("ursino").unwrap(), Scheme::GaussSeidel, DT).unwrap();
        let start = Instant::now();
        let converged = sim.settle_reflex().unwrap();
        settle = settle.min(start.elapsed().as_secs_f64());
        simulated = sim.state().time;
        assert!(converged);
    }
    let mut text = String::from("# Ursino benchmark (`cargo bench --no-default-features --bench ursino`)\n\n");
    let _ = writeln!(
        text,
        "Gauss–Seidel, dt 1e-4 s, analysed steps (`Simulation::step`), best of 5 × {n} steps; load {}.\n",
        common::load_average()
    );
    let _ = writeln!(text, "| case | ns/step |\n|---|---:|");
    let _ = writeln!(text, "| six with analysis | {:.1} |", ns[0]);
    let _ = writeln!(text, "| ursino with analysis | {:.1} |", ns[1]);
    let _ = writeln!(text, "| ursino / six | **{:.2}** (goal ≤ 2.5) |", ns[1] / ns[0]);
    let _ = writeln!(
        text,
        "\n`settle_reflex` from the model's start: {settle:.3} s wall (best of 3), {simulated:.1} s simulated."
    );
    print!("{text}");
    common::write_report("ursino-bench-report.md", &text);
}

/// `HAEMOLAB_BENCH_MEASURE=CASE:STEPS`: runs one case for callgrind and exits.
fn measure_only() -> bool {
    let Some((case, steps)) = common::measure_request() else { return false };
    let model = ["six", "ursino"][case.min(1)];
    let mut sim = settled(model);
    let start = Instant::now();
    common::analysed(&mut sim, steps);
    println!("{model}: {:.1} ns/step over {steps} analysed steps", start.elapsed().as_secs_f64() * 1e9 / steps as f64);
    true
}

fn main() {
    common::bench_main(measure_only, benches, summary);
}
