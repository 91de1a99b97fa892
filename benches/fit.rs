//! Fit benchmark: the heart-failure clinic's patient (BP 150/90 mmHg, HR 88
//! bpm, EF 35 %, EDV 190 ml) fitted with the default parameters and priors
//! on `smith` (goal ≤ 1 s native), `ursino` and the default `adult` (goal
//! ≤ 2 s native), and a shipped fitted patient (`fitted-hfref`, six targets)
//! on `ursino`: wall and CPU time, iterations, steady-state evaluations and
//! the worst target's error.
//!
//! ```text
//! cargo bench --no-default-features --bench fit          # criterion (smith), then the table
//! cargo bench --no-default-features --bench fit -- NONE  # the table only
//! ```
//! The table: best of 3 fits per case (CPU: the thread's own time on a CPU,
//! `/proc/thread-self/schedstat`, which the wall time exceeds on a shared
//! machine); written to `$CARGO_TARGET_DIR/fit-bench-report.md`.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use std::fmt::Write as _;
use std::time::Instant;

use criterion::{Criterion, criterion_group};
use haemolab::sim::fit::{FitResult, FitSpec, Target, fit};
use haemolab::sim::{Scheme, Simulation, presets};

fn clinic_patient() -> Vec<Target> {
    [("sbp_mmhg", 150.0), ("dbp_mmhg", 90.0), ("hr_bpm", 88.0), ("ef", 0.35), ("edv_ml", 190.0)]
        .iter()
        .map(|(k, v)| Target::new(*k, *v))
        .collect()
}

fn fitted_hfref() -> Vec<Target> {
    let scenario = presets::scenarios().into_iter().find(|s| s.name == "fitted-hfref").unwrap();
    scenario.fit.unwrap().targets.iter().map(|t| Target::new(t.metric.clone(), t.value)).collect()
}

fn start(model: &str) -> Simulation {
    let scheme = Scheme::default();
    Simulation::new(presets::model(model).unwrap(), scheme, scheme.default_dt()).unwrap()
}

/// The calling thread's CPU time so far [s].
fn thread_cpu_s() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse::<f64>().ok()))
        .map_or(f64::NAN, |ns| ns * 1e-9)
}

fn bench_fit(c: &mut Criterion) {
    let sim = start("smith");
    let mut group = c.benchmark_group("fit");
    group.sample_size(10);
    group.bench_function("smith clinic patient", |b| b.iter(|| fit(&sim, FitSpec::new(clinic_patient())).unwrap()));
    group.finish();
}

criterion_group!(benches, bench_fit);

/// A benchmark case: model, patient's name, its targets.
type Case = (&'static str, &'static str, fn() -> Vec<Target>);

fn summary() {
    let cases: [Case; 4] = [
        ("smith", "clinic patient", clinic_patient),
        ("ursino", "clinic patient", clinic_patient),
        ("adult", "clinic patient", clinic_patient),
        ("ursino", "fitted-hfref (6 targets)", fitted_hfref),
    ];
    let mut text = String::from("# Fit benchmark (`cargo bench --no-default-features --bench fit`)\n\n");
    let _ = writeln!(text, "Default parameters with priors, best of 3 fits; load {}.\n", common::load_average());
    let _ = writeln!(
        text,
        "| model | patient | verdict | iterations | evaluations | wall [s] | CPU [s] | worst target |\n|---|---|---|---:|---:|---:|---:|---:|"
    );
    for (model, name, targets) in cases {
        let sim = start(model);
        let mut best: Option<(f64, f64, FitResult)> = None;
        for _ in 0..3 {
            let (t0, c0) = (Instant::now(), thread_cpu_s());
            let result = fit(&sim, FitSpec::new(targets())).unwrap();
            let (wall, cpu) = (t0.elapsed().as_secs_f64(), thread_cpu_s() - c0);
            if best.as_ref().is_none_or(|(w, _, _)| wall < *w) {
                best = Some((wall, cpu, result));
            }
        }
        let (wall, cpu, r) = best.unwrap();
        let worst = r.targets.iter().map(|t| t.rel_error.abs()).fold(0.0, f64::max);
        let _ = writeln!(
            text,
            "| {model} | {name} | {} | {} | {} | {wall:.2} | {cpu:.2} | {worst:.1e} |",
            r.verdict.name(),
            r.iterations,
            r.evaluations
        );
    }
    print!("{text}");
    common::write_report("fit-bench-report.md", &text);
}

fn main() {
    common::bench_main(|| false, benches, summary);
}
