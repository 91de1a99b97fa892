//! Step benchmark: `six` at dt 1e-4 s against a hand-written C baseline
//! (docs/performance.md has the figures).
//!
//! ```text
//! cargo bench --no-default-features --bench step
//! ```
//! Each iteration runs one whole beat (7500 steps at 80 bpm), so criterion's
//! time per iteration is the wall time per simulated beat and its throughput
//! (elements/s) is steps per second. After criterion, plain timed runs print
//! ns per step and beats per second for each case and write them to
//! `target/bench-report.md` (or `$CARGO_TARGET_DIR/bench-report.md`).
//! `cargo bench --no-default-features --bench step -- NONE` skips criterion
//! (no benchmark matches) and runs only the table.
//!
//! The C baseline is `benches/c/six_gs.c` (override the path with
//! `SIX_GS_C`): the summary builds it with `gcc -O3 -march=native` into the
//! target directory and runs it (same dt and beats) right before each of our
//! timed runs, so every row has its own back-to-back C figure and ratio.
//!
//! Instruction counts (stable on a loaded machine): `HAEMOLAB_BENCH_MEASURE=CASE:STEPS`
//! runs only case number CASE (0-based, table order) for STEPS steps inside
//! `measured_run`, after a short settle, and exits:
//! ```text
//! valgrind --tool=callgrind --collect-atstart=no --toggle-collect='*measured_run*' \
//!     target/release/deps/step-* --bench   # with HAEMOLAB_BENCH_MEASURE=0:1000000
//! ```
//! (the difference between two STEPS values, divided by their difference, is
//! the per-step count without the fixed costs).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use std::fmt::Write as _;
use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{Criterion, Throughput, criterion_group};
use haemolab::sim::{Scheme, Simulation, presets};

const DT: f64 = 1e-4;
const PERIOD_S: f64 = 0.75;

/// How a case steps.
#[derive(Clone, Copy, PartialEq)]
enum Mode {
    /// `run_steps_unobserved(n)`: the batch kernel.
    Batch,
    /// `step_unobserved()` in a loop.
    Bare,
    /// `step()` (beat analysis, health checks) in a loop.
    Analysed,
}

/// The benchmarked cases: (name, scheme, dt, mode).
const CASES: &[(&str, Scheme, f64, Mode)] = &[
    ("gauss-seidel bare, batched (run_steps_unobserved)", Scheme::GaussSeidel, DT, Mode::Batch),
    ("gauss-seidel bare step (step_unobserved)", Scheme::GaussSeidel, DT, Mode::Bare),
    ("gauss-seidel with beat analysis (step)", Scheme::GaussSeidel, DT, Mode::Analysed),
    ("jacobi bare, batched", Scheme::Jacobi, DT, Mode::Batch),
    ("rk4 with beat analysis, dt 1e-4", Scheme::Rk4, DT, Mode::Analysed),
    ("rk4 with beat analysis, dt 1e-3 (its default)", Scheme::Rk4, 1e-3, Mode::Analysed),
];

fn settled(scheme: Scheme, dt: f64, beats: u64) -> Simulation {
    let built = presets::model("six").and_then(|netlist| Simulation::new(netlist, scheme, dt));
    let mut sim = match built {
        Ok(sim) => sim,
        Err(e) => {
            eprintln!("benchmark setup failed: {e}");
            std::process::exit(1);
        }
    };
    // Start from the periodic steady state so every valve opens and closes as in a real run.
    let _ = sim.settle(beats);
    sim
}

fn steps_per_beat(dt: f64) -> u64 {
    (PERIOD_S / dt).round() as u64
}

/// Runs `steps` steps.
#[inline]
fn run(sim: &mut Simulation, steps: u64, mode: Mode) {
    match mode {
        Mode::Batch => {
            black_box(sim.run_steps_unobserved(black_box(steps)));
        }
        Mode::Bare => {
            for _ in 0..steps {
                black_box(sim.step_unobserved());
            }
        }
        Mode::Analysed => {
            for _ in 0..steps {
                black_box(sim.step());
            }
        }
    }
}

/// [`run`] under a name callgrind can toggle on.
#[inline(never)]
fn measured_run(sim: &mut Simulation, steps: u64, mode: Mode) {
    run(sim, steps, mode);
}

fn bench_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("six");
    group.measurement_time(Duration::from_secs(4)).sample_size(20);
    for &(name, scheme, dt, mode) in CASES {
        let n = steps_per_beat(dt);
        let mut sim = settled(scheme, dt, 200);
        group.throughput(Throughput::Elements(n));
        group.bench_function(format!("one beat: {name}"), |b| b.iter(|| run(&mut sim, n, mode)));
    }
    group.finish();
}

criterion_group!(benches, bench_step);

/// One run of the C baseline over `beats` beats: its ns/step.
fn c_ns_per_step(binary: &std::path::Path, beats: u64) -> Option<f64> {
    common::c_run(binary, DT, beats)?.get("ns_per_step")?.as_f64()
}

/// Timed runs per case (best of).
const RUNS: usize = 9;
/// Simulated beats per timed run.
const RUN_BEATS: u64 = 100;

/// A plain timed run: best of [`RUNS`] runs of [`RUN_BEATS`] beats, in ns
/// per step, each run right after a run of the C baseline, so every case has
/// its own back-to-back C figure (the ratio uses that one: on a shared machine
/// the load changes between cases).
fn summary() {
    let c = common::c_baseline("six_gs", "SIX_GS_C");
    let mut c_best_overall = f64::INFINITY;
    let mut text = format!(
        "# Step benchmark (`cargo bench --no-default-features --bench step`)\n\n\
         `six` model, 80 bpm; best of {RUNS} runs of {RUN_BEATS} simulated beats each, every run right\n\
         after a run of the C baseline (`six_gs.c`, gcc -O3 -march=native, same dt and beats);\n\
         × C = our best / the C best of the same interleaved runs.\n\n\
         | case | dt [s] | ns/step | simulated beats/s | C ns/step (same runs) | × C |\n|---|---|---|---|---|---|\n",
    );
    for &(name, scheme, dt, mode) in CASES {
        let mut sim = settled(scheme, dt, 200);
        let n = steps_per_beat(dt) * RUN_BEATS;
        let (mut best, mut c_best) = (f64::INFINITY, f64::INFINITY);
        for _ in 0..RUNS {
            if let Some(ns) = c.as_deref().and_then(|b| c_ns_per_step(b, RUN_BEATS)) {
                c_best = c_best.min(ns);
            }
            let start = Instant::now();
            let before = sim.steps();
            run(&mut sim, n, mode);
            let taken = (sim.steps() - before) as f64;
            best = best.min(start.elapsed().as_secs_f64() / taken);
        }
        c_best_overall = c_best_overall.min(c_best);
        let ns = best * 1e9;
        let beats_per_s = 1e9 / (ns * steps_per_beat(dt) as f64);
        let ratio = ns / c_best;
        println!(
            "{name:50} dt {dt:e}: {ns:8.2} ns/step, {beats_per_s:10.1} simulated beats/s; C {c_best:6.2} ns/step: ×{ratio:5.2}"
        );
        let _ = writeln!(text, "| {name} | {dt:e} | {ns:.2} | {beats_per_s:.1} | {c_best:.2} | {ratio:.2} |");
    }
    if c_best_overall.is_finite() {
        let beats_per_s = 1e9 / (c_best_overall * steps_per_beat(DT) as f64);
        println!("C six_gs.c best of all runs: {c_best_overall:.2} ns/step, {beats_per_s:.1} simulated beats/s");
        let _ = writeln!(
            text,
            "\nC `six_gs.c`, best of all its runs: {c_best_overall:.2} ns/step ({beats_per_s:.1} simulated beats/s)."
        );
    }
    let _ = writeln!(text, "\nLoad while measuring (`uptime`): {}", common::load_average());
    println!("load average: {}", common::load_average());
    common::write_report("bench-report.md", &text);
}

/// `HAEMOLAB_BENCH_MEASURE=CASE:STEPS`: runs one case for callgrind and exits.
fn measure_only() -> bool {
    let Some((case, steps)) = common::measure_request() else { return false };
    let &(name, scheme, dt, mode) = &CASES[case];
    let mut sim = settled(scheme, dt, 20);
    let start = Instant::now();
    measured_run(&mut sim, steps, mode);
    let ns = start.elapsed().as_secs_f64() * 1e9 / steps as f64;
    println!("{name}: {ns:.2} ns/step over {steps} steps (t = {:.6} s)", sim.state().time);
    true
}

fn main() {
    common::bench_main(measure_only, benches, summary);
}
