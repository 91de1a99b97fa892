//! Live-stepping benchmark (the app's path): ns per
//! analysed step as the app's frame loop takes them, a stop every 10 steps
//! (its trace samples, 1 ms at dt 1e-4 s) and at every beat end, Gauss–Seidel
//! at dt 1e-4 s, for each model:
//!
//! - **per step**: `Simulation::step` one at a time (the app's path before it stepped in chunks);
//! - **chunked**: `Simulation::run_steps_analysed(n, 10)` (the app now: the
//!   batch kernel where it takes the model, the analysis fed from its rows).
//!
//! ```text
//! cargo bench --no-default-features --bench live          # criterion, then the table
//! cargo bench --no-default-features --bench live -- NONE  # the table only
//! ```
//! The table: best of 5 runs of 100 000 steps, the two modes of a model back
//! to back, from the state after 10 beats; written to
//! `$CARGO_TARGET_DIR/live-bench-report.md` (else `target/`).
//!
//! Instruction counts (stable on a loaded machine): `HAEMOLAB_BENCH_MEASURE=CASE:STEPS`
//! (CASE = 2 × model index + mode, mode 0 per step, 1 chunked, models in
//! [`MODELS`] order) runs only that case inside `measured_run` and exits:
//! ```text
//! valgrind --tool=callgrind --collect-atstart=no --toggle-collect='*measured_run*' \
//!     target/release/deps/live-* --bench   # with HAEMOLAB_BENCH_MEASURE=3:100000
//! ```
//! (the difference of two STEPS values over their difference is the per-step
//! count without fixed costs; `bash .ci/bench-live` does it for every case).
//! `HAEMOLAB_BENCH_DUMP=1` also prints the last beat's read-outs and the
//! state after the run (to compare two builds' numbers).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use std::fmt::Write as _;
use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{Criterion, Throughput, criterion_group};
use haemolab::sim::{Scheme, Simulation, presets};

const DT: f64 = 1e-4;
use common::SAMPLE_EVERY;
/// The benchmarked models.
const MODELS: &[&str] = &["three", "six", "smith", "ursino", "heldt"];
const MODES: [&str; 2] = ["per step (step)", "chunked (run_steps_analysed)"];

fn ready(model: &str) -> Simulation {
    let netlist = presets::model(model).unwrap_or_else(|e| panic!("{e}"));
    let mut sim = Simulation::new(netlist, Scheme::GaussSeidel, DT).unwrap_or_else(|e| panic!("{e}"));
    sim.run_beats(10).unwrap_or_else(|e| panic!("{model}: {e}"));
    sim
}

/// `steps` live steps in `mode` (0: per step, 1: chunked), touching the
/// state at each stop as the app's trace recording does.
fn run(sim: &mut Simulation, steps: u64, mode: usize) {
    if mode == 0 {
        for _ in 0..steps {
            black_box(sim.step());
            if sim.steps().is_multiple_of(SAMPLE_EVERY) {
                black_box(sim.state().pressures[0]);
            }
        }
        return;
    }
    common::live_chunks(sim, steps);
}

#[inline(never)]
fn measured_run(sim: &mut Simulation, steps: u64, mode: usize) {
    run(sim, steps, mode);
}

fn bench_live(c: &mut Criterion) {
    const STEPS: u64 = 7500;
    let mut group = c.benchmark_group("live");
    group.measurement_time(Duration::from_secs(3)).sample_size(15);
    for &model in MODELS {
        for (mode, name) in MODES.iter().enumerate() {
            let mut sim = ready(model);
            group.throughput(Throughput::Elements(STEPS));
            group.bench_function(format!("{model} {name}, {STEPS} steps"), |b| b.iter(|| run(&mut sim, STEPS, mode)));
        }
    }
    group.finish();
}

criterion_group!(benches, bench_live);

fn summary() {
    let n = 100_000;
    let mut text = String::from("# Live-stepping benchmark (`cargo bench --no-default-features --bench live`)\n\n");
    text.push_str(
        "| model | per step (`step`) ns/step | chunked (`run_steps_analysed`) ns/step | per step / chunked |\n",
    );
    text.push_str("|---|---:|---:|---:|\n");
    for &model in MODELS {
        let mut best = [f64::INFINITY; 2];
        let mut sims = [ready(model), ready(model)];
        for _ in 0..5 {
            for (mode, sim) in sims.iter_mut().enumerate() {
                let start = Instant::now();
                run(sim, n, mode);
                best[mode] = best[mode].min(start.elapsed().as_secs_f64() * 1e9 / n as f64);
            }
        }
        let line = format!("| {model} | {:.1} | {:.1} | {:.2} |", best[0], best[1], best[0] / best[1]);
        println!("{line}");
        let _ = writeln!(text, "{line}");
    }
    let _ = writeln!(text, "\nLoad while measuring (`uptime`): {}", common::load_average());
    println!("load average: {}", common::load_average());
    common::write_report("live-bench-report.md", &text);
}

/// `HAEMOLAB_BENCH_MEASURE=CASE:STEPS`: runs one case for callgrind and exits.
fn measure_only() -> bool {
    let Some((case, steps)) = common::measure_request() else { return false };
    let (model, mode) = (MODELS[case / 2], case % 2);
    let mut sim = ready(model);
    let start = Instant::now();
    measured_run(&mut sim, steps, mode);
    let ns = start.elapsed().as_secs_f64() * 1e9 / steps as f64;
    println!("{model} {}: {ns:.2} ns/step over {steps} steps (t = {:.6} s)", MODES[mode], sim.state().time);
    if std::env::var_os("HAEMOLAB_BENCH_DUMP").is_some() {
        // The last beat's read-outs and the state, to compare two builds.
        println!("{:?}\n{:?}", sim.last_beat(), sim.state());
    }
    true
}

fn main() {
    common::bench_main(measure_only, benches, summary);
}
