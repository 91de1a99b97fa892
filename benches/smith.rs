//! Smith benchmark: ns per step of `smith` and `smith-2004`
//! against `six`, all at dt 1e-4 s (goal: Smith ≤ 3 × six), and the mean
//! number of septum residual evaluations (Newton/bisection iterations) per step.
//!
//! ```text
//! cargo bench --no-default-features --bench smith
//! ```
//! Each criterion iteration runs one whole beat (7500 steps at 80 bpm). After
//! criterion, a plain timed run (best of 5 × 200 beats, from the periodic
//! steady state) prints the table and writes it to
//! `$CARGO_TARGET_DIR/smith-bench-report.md` (else `target/`).
//! `-- NONE` skips criterion and runs only the table.
//!
//! Instruction counts (`bash .ci/bench`, stable on a loaded machine):
//! `HAEMOLAB_BENCH_MEASURE=CASE:STEPS` runs only case number CASE (0-based,
//! [`CASES`] order) for STEPS steps inside `measured_run`, after a settle,
//! prints the mean septum iterations per step and exits.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use std::fmt::Write as _;
use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{Criterion, Throughput, criterion_group};
use haemolab::sim::{Scheme, Simulation, presets};

const DT: f64 = 1e-4;
const STEPS_PER_BEAT: u64 = 7500;

/// (model, scheme, with beat analysis).
const CASES: &[(&str, Scheme, bool)] = &[
    ("six", Scheme::GaussSeidel, false),
    ("smith", Scheme::GaussSeidel, false),
    ("smith-2004", Scheme::GaussSeidel, false),
    ("six", Scheme::GaussSeidel, true),
    ("smith", Scheme::GaussSeidel, true),
    ("smith-2004", Scheme::GaussSeidel, true),
    ("six", Scheme::Rk4, false),
    ("smith", Scheme::Rk4, false),
];

fn settled(model: &str, scheme: Scheme, beats: u64) -> Simulation {
    let netlist = presets::model(model).unwrap_or_else(|e| panic!("{e}"));
    let mut sim = Simulation::new(netlist, scheme, DT).unwrap_or_else(|e| panic!("{e}"));
    let _ = sim.settle(beats);
    sim
}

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

/// [`run`] under a name callgrind can toggle on.
#[inline(never)]
fn measured_run(sim: &mut Simulation, steps: u64, analysed: bool) {
    run(sim, steps, analysed);
}

fn label(model: &str, scheme: Scheme, analysed: bool) -> String {
    format!("{model} {} {}", scheme.name(), if analysed { "with analysis" } else { "bare step" })
}

fn bench_smith(c: &mut Criterion) {
    let mut group = c.benchmark_group("smith");
    group.measurement_time(Duration::from_secs(3)).sample_size(15);
    for &(model, scheme, analysed) in CASES {
        let mut sim = settled(model, scheme, 300);
        group.throughput(Throughput::Elements(STEPS_PER_BEAT));
        group.bench_function(format!("one beat: {}", label(model, scheme, analysed)), |b| {
            b.iter(|| run(&mut sim, STEPS_PER_BEAT, analysed))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_smith);

fn summary() {
    let mut text = String::from(
        "# Smith benchmark (`cargo bench --no-default-features --bench smith`)\n\n\
         dt 1e-4 s, 80 bpm, from the periodic steady state; best of 5 runs of 200 beats.\n\
         Septum iterations = residual evaluations per step (each RK4 step evaluates\n\
         the pressures ≈ 10+ times).\n\n\
         | case | ns/step | × six (same case) | septum solves/step | septum iterations/step | iterations/solve |\n\
         |---|---:|---:|---:|---:|---:|\n",
    );
    let mut six_ns = std::collections::BTreeMap::new();
    for &(model, scheme, analysed) in CASES {
        let mut sim = settled(model, scheme, 300);
        let n = STEPS_PER_BEAT * 200;
        let mut best = f64::INFINITY;
        let mut per_step = (0.0, 0.0);
        for _ in 0..5 {
            sim.network().reset_septum_counts();
            let start = Instant::now();
            measured_run(&mut sim, n, analysed);
            best = best.min(start.elapsed().as_secs_f64() / n as f64);
            let (solves, iterations) = sim.network().septum_counts();
            per_step = (solves as f64 / n as f64, iterations as f64 / n as f64);
        }
        let ns = best * 1e9;
        let key = (scheme.name(), analysed);
        if model == "six" {
            six_ns.insert(key, ns);
        }
        let ratio = six_ns.get(&key).map(|s| ns / s).unwrap_or(f64::NAN);
        let per_solve = if per_step.0 > 0.0 { per_step.1 / per_step.0 } else { 0.0 };
        let name = label(model, scheme, analysed);
        println!(
            "{name:40} {ns:8.2} ns/step  ×{ratio:5.2}  solves/step {:6.3}  iterations/step {:6.3}  iterations/solve {per_solve:5.3}",
            per_step.0, per_step.1
        );
        let _ = writeln!(
            text,
            "| {name} | {ns:.1} | {ratio:.2} | {:.3} | {:.3} | {per_solve:.3} |",
            per_step.0, per_step.1
        );
    }
    common::write_report("smith-bench-report.md", &text);
}

/// `HAEMOLAB_BENCH_MEASURE=CASE:STEPS`: runs one case for callgrind and exits.
fn measure_only() -> bool {
    let Some((case, steps)) = common::measure_request() else { return false };
    let &(model, scheme, analysed) = &CASES[case];
    let mut sim = settled(model, scheme, 20);
    sim.network().reset_septum_counts();
    let start = Instant::now();
    measured_run(&mut sim, steps, analysed);
    let ns = start.elapsed().as_secs_f64() * 1e9 / steps as f64;
    let (_, iterations) = sim.network().septum_counts();
    // A digest of the final state's bits, to check that a speed-up left the results unchanged.
    let state = sim.state();
    let digest = state
        .volumes
        .iter()
        .chain(&state.flows)
        .chain(&state.pressures)
        .fold(0_u64, |h, v| (h ^ v.to_bits()).wrapping_mul(0x0100_0000_01b3));
    println!(
        "{}: {ns:.2} ns/step over {steps} steps, state digest {digest:016x}, septum iterations/step {:.3}",
        label(model, scheme, analysed),
        iterations as f64 / steps as f64
    );
    true
}

fn main() {
    common::bench_main(measure_only, benches, summary);
}
