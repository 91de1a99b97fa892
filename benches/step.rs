//! Step benchmark: `six` at dt 1e-4 s (issue 2, "Performance").
//!
//! ```text
//! cargo bench --no-default-features --bench step
//! ```
//! Each iteration runs one whole beat (7500 steps at 80 bpm), so criterion's
//! time per iteration is the wall time per simulated beat and its throughput
//! (elements/s) is steps per second. After criterion, a plain timed run prints
//! ns per step and beats per second for each case and writes them to
//! `target/bench-report.md` (or `$CARGO_TARGET_DIR/bench-report.md`).
//!
//! The C baseline is `../shared/bench/six_gs.c`:
//! `gcc -O3 -march=native -o /tmp/six_gs six_gs.c -lm && /tmp/six_gs 1e-4 1000`.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use std::fmt::Write as _;
use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{Criterion, Throughput, criterion_group};
use haemolab::sim::{Scheme, Simulation, presets};

const DT: f64 = 1e-4;
const PERIOD_S: f64 = 0.75;

/// The benchmarked cases: (name, scheme, dt, with analysis).
const CASES: &[(&str, Scheme, f64, bool)] = &[
    ("gauss-seidel bare step (step_unobserved)", Scheme::GaussSeidel, DT, false),
    ("gauss-seidel with beat analysis (step)", Scheme::GaussSeidel, DT, true),
    ("jacobi bare step", Scheme::Jacobi, DT, false),
    ("rk4 with beat analysis, dt 1e-4", Scheme::Rk4, DT, true),
    ("rk4 with beat analysis, dt 1e-3 (its default)", Scheme::Rk4, 1e-3, true),
];

fn settled(scheme: Scheme, dt: f64) -> Simulation {
    let built = presets::model("six").and_then(|netlist| Simulation::new(netlist, scheme, dt));
    let mut sim = match built {
        Ok(sim) => sim,
        Err(e) => {
            eprintln!("benchmark setup failed: {e}");
            std::process::exit(1);
        }
    };
    // Start from the periodic steady state so every valve opens and closes as in a real run.
    let _ = sim.settle(200);
    sim
}

fn steps_per_beat(dt: f64) -> u64 {
    (PERIOD_S / dt).round() as u64
}

/// Runs `steps` steps.
#[inline]
fn run(sim: &mut Simulation, steps: u64, analysed: bool) {
    if analysed {
        for _ in 0..steps {
            black_box(sim.step());
        }
    } else {
        for _ in 0..steps {
            black_box(sim.step_unobserved());
        }
    }
}

fn bench_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("six");
    group.measurement_time(Duration::from_secs(4)).sample_size(20);
    for &(name, scheme, dt, analysed) in CASES {
        let n = steps_per_beat(dt);
        let mut sim = settled(scheme, dt);
        group.throughput(Throughput::Elements(n));
        group.bench_function(format!("one beat: {name}"), |b| b.iter(|| run(&mut sim, n, analysed)));
    }
    group.finish();
}

criterion_group!(benches, bench_step);

/// A plain timed run: best of five runs of 200 beats, in ns per step.
fn summary() {
    let mut text = String::from(
        "# Step benchmark (`cargo bench --no-default-features --bench step`)\n\n\
         `six` model, 80 bpm; best of 5 runs of 200 simulated beats each.\n\n\
         | case | dt [s] | ns/step | simulated beats/s |\n|---|---|---|---|\n",
    );
    for &(name, scheme, dt, analysed) in CASES {
        let mut sim = settled(scheme, dt);
        let n = steps_per_beat(dt) * 200;
        let mut best = f64::INFINITY;
        for _ in 0..5 {
            let start = Instant::now();
            let before = sim.steps();
            run(&mut sim, n, analysed);
            let taken = (sim.steps() - before) as f64;
            best = best.min(start.elapsed().as_secs_f64() / taken);
        }
        let ns = best * 1e9;
        let beats_per_s = 1.0 / (best * steps_per_beat(dt) as f64);
        println!("{name:50} dt {dt:e}: {ns:8.2} ns/step, {beats_per_s:10.1} simulated beats/s");
        let _ = writeln!(text, "| {name} | {dt:e} | {ns:.2} | {beats_per_s:.1} |");
    }
    common::write_report("bench-report.md", &text);
}

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
    summary();
}
