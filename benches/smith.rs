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
//!
//! Then `smith` against the hand-written C of the same step
//! (`benches/c/smith_gs.c`, built with `gcc -O3 -march=native`; override the
//! path with `SMITH_GS_C`), back to back: best of 9 runs of 100 beats of each
//! case, every run right after a run of the C (`smith_gs 1e-4 100`), for the
//! batched bare steps (`run_steps_unobserved`), the single bare step, the live
//! path (`run_steps_analysed(n, 10)`: beat analysis, a stop at every trace
//! sample) and the analysed step; the ratio is to the C's best of the same
//! runs. The C's last-beat numbers are printed beside ours (they agree to
//! the digits it prints).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use std::fmt::Write as _;
use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{Criterion, Throughput, criterion_group};
use haemolab::sim::{Scheme, Simulation, presets};

const DT: f64 = 1e-4;
const STEPS_PER_BEAT: u64 = 7500;

/// How a case steps.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Mode {
    /// `step_unobserved`, one at a time.
    Bare,
    /// `step` (beat analysis), one at a time.
    Analysed,
    /// `run_steps_unobserved(n)`: the batch kernel.
    Batched,
    /// `run_steps_analysed(·, 10)` as the app's live stepping takes it.
    Live,
}

/// (model, scheme, mode). New cases go at the end (`.ci/bench` names them by index).
const CASES: &[(&str, Scheme, Mode)] = &[
    ("six", Scheme::GaussSeidel, Mode::Bare),
    ("smith", Scheme::GaussSeidel, Mode::Bare),
    ("smith-2004", Scheme::GaussSeidel, Mode::Bare),
    ("six", Scheme::GaussSeidel, Mode::Analysed),
    ("smith", Scheme::GaussSeidel, Mode::Analysed),
    ("smith-2004", Scheme::GaussSeidel, Mode::Analysed),
    ("six", Scheme::Rk4, Mode::Bare),
    ("smith", Scheme::Rk4, Mode::Bare),
    ("smith", Scheme::GaussSeidel, Mode::Batched),
    ("smith", Scheme::GaussSeidel, Mode::Live),
    ("smith-2004", Scheme::GaussSeidel, Mode::Batched),
    ("smith-2004", Scheme::GaussSeidel, Mode::Live),
];

fn settled(model: &str, scheme: Scheme, beats: u64) -> Simulation {
    let netlist = presets::model(model).unwrap_or_else(|e| panic!("{e}"));
    let mut sim = Simulation::new(netlist, scheme, DT).unwrap_or_else(|e| panic!("{e}"));
    let _ = sim.settle(beats);
    sim
}

#[inline]
fn run(sim: &mut Simulation, steps: u64, mode: Mode) {
    match mode {
        Mode::Analysed => {
            for _ in 0..steps {
                black_box(sim.step());
            }
        }
        Mode::Bare => {
            for _ in 0..steps {
                black_box(sim.step_unobserved());
            }
        }
        Mode::Batched => {
            black_box(sim.run_steps_unobserved(steps));
        }
        Mode::Live => {
            common::live_chunks(sim, steps);
        }
    }
}

/// [`run`] under a name callgrind can toggle on.
#[inline(never)]
fn measured_run(sim: &mut Simulation, steps: u64, mode: Mode) {
    run(sim, steps, mode);
}

fn label(model: &str, scheme: Scheme, mode: Mode) -> String {
    let how = match mode {
        Mode::Bare => "bare step",
        Mode::Analysed => "with analysis",
        Mode::Batched => "batched bare steps",
        Mode::Live => "live chunks",
    };
    format!("{model} {} {how}", scheme.name())
}

fn bench_smith(c: &mut Criterion) {
    let mut group = c.benchmark_group("smith");
    group.measurement_time(Duration::from_secs(3)).sample_size(15);
    for &(model, scheme, mode) in CASES {
        let mut sim = settled(model, scheme, 300);
        group.throughput(Throughput::Elements(STEPS_PER_BEAT));
        group.bench_function(format!("one beat: {}", label(model, scheme, mode)), |b| {
            b.iter(|| run(&mut sim, STEPS_PER_BEAT, mode))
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
    for &(model, scheme, mode) in CASES {
        let mut sim = settled(model, scheme, 300);
        let n = STEPS_PER_BEAT * 200;
        let mut best = f64::INFINITY;
        let mut per_step = (0.0, 0.0);
        for _ in 0..5 {
            sim.network().reset_septum_counts();
            let start = Instant::now();
            measured_run(&mut sim, n, mode);
            best = best.min(start.elapsed().as_secs_f64() / n as f64);
            let (solves, iterations) = sim.network().septum_counts();
            per_step = (solves as f64 / n as f64, iterations as f64 / n as f64);
        }
        let ns = best * 1e9;
        let key = (scheme.name(), format!("{mode:?}"));
        if model == "six" {
            six_ns.insert(key.clone(), ns);
        }
        let ratio = six_ns.get(&key).map(|s| ns / s).unwrap_or(f64::NAN);
        let per_solve = if per_step.0 > 0.0 { per_step.1 / per_step.0 } else { 0.0 };
        let name = label(model, scheme, mode);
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
    against_c(&mut text);
    let _ = writeln!(text, "\nLoad while measuring (`uptime`): {}", common::load_average());
    println!("load average: {}", common::load_average());
    common::write_report("smith-bench-report.md", &text);
}

/// `smith` against `benches/c/smith_gs.c`, back to back (see the module doc).
fn against_c(text: &mut String) {
    const RUNS: usize = 9;
    const BEATS: u64 = 100;
    let Some(c) = common::c_baseline("smith_gs", "SMITH_GS_C") else { return };
    let _ = write!(
        text,
        "\n`smith` against the hand-written C of the same step (`smith_gs.c`, gcc -O3 -march=native), \
         best of {RUNS} runs of {BEATS} beats each, every run right after a run of the C:\n\n\
         | case | ns/step | C ns/step (same runs) | × C |\n|---|---:|---:|---:|\n"
    );
    let mut c_json = None;
    for mode in [Mode::Batched, Mode::Bare, Mode::Live, Mode::Analysed] {
        let mut sim = settled("smith", Scheme::GaussSeidel, 300);
        let n = STEPS_PER_BEAT * BEATS;
        let (mut best, mut c_best) = (f64::INFINITY, f64::INFINITY);
        for _ in 0..RUNS {
            if let Some(json) = common::c_run(&c, DT, BEATS) {
                c_best = c_best.min(json.get("ns_per_step").and_then(|x| x.as_f64()).unwrap_or(f64::NAN));
                c_json = Some(json);
            }
            let start = Instant::now();
            measured_run(&mut sim, n, mode);
            best = best.min(start.elapsed().as_secs_f64() / n as f64);
        }
        let (ns, name) = (best * 1e9, label("smith", Scheme::GaussSeidel, mode));
        println!("{name:40} {ns:8.2} ns/step; C smith_gs.c {c_best:7.2} ns/step: ×{:5.2}", ns / c_best);
        let _ = writeln!(text, "| {name} | {ns:.1} | {c_best:.1} | {:.2} |", ns / c_best);
    }
    // The same computation: the C's last beat beside ours, both after the
    // same number of beats from the model's start (as `haemolab simulate`).
    let netlist = presets::model("smith").unwrap_or_else(|e| panic!("{e}"));
    let mut sim = Simulation::new(netlist, Scheme::GaussSeidel, DT).unwrap_or_else(|e| panic!("{e}"));
    sim.run_beats_analysing_last(BEATS).unwrap_or_else(|e| panic!("{e}"));
    if let (Some(json), Some(beat)) = (c_json, sim.last_beat()) {
        let ours = beat.metrics(sim.network());
        let get = |k: &str| ours.get(k).copied().flatten().unwrap_or(f64::NAN);
        let line = format!(
            "C: {json}\nours: sv_ml {:.4}, edv_ml {:.4}, esv_ml {:.4}, ao_p_max_mmhg {:.4}, ao_p_min_mmhg {:.4}, ao_p_mean_mmhg {:.4}",
            get("lv_v_amp_ml"),
            get("edv_ml"),
            get("esv_ml"),
            get("ao_p_max_mmhg"),
            get("ao_p_min_mmhg"),
            get("ao_p_mean_mmhg")
        );
        println!("{line}");
        let _ = writeln!(text, "\n```text\n{line}\n```");
    }
}

/// `HAEMOLAB_BENCH_MEASURE=CASE:STEPS`: runs one case for callgrind and exits.
fn measure_only() -> bool {
    let Some((case, steps)) = common::measure_request() else { return false };
    let &(model, scheme, mode) = &CASES[case];
    let mut sim = settled(model, scheme, 20);
    sim.network().reset_septum_counts();
    let start = Instant::now();
    measured_run(&mut sim, steps, mode);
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
        label(model, scheme, mode),
        iterations as f64 / steps as f64
    );
    true
}

fn main() {
    common::bench_main(measure_only, benches, summary);
}
