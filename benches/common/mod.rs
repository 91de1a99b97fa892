//! Shared by the benchmarks: where their plain-text reports go.

/// `$CARGO_TARGET_DIR` (else `target/`).
#[allow(dead_code)] // not every benchmark uses every helper
pub fn target_dir() -> std::path::PathBuf {
    std::env::var("CARGO_TARGET_DIR")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|_| std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("target"))
}

/// Writes a benchmark report to `$CARGO_TARGET_DIR/NAME` (else `target/NAME`).
pub fn write_report(name: &str, text: &str) {
    let dir = target_dir();
    let _ = std::fs::create_dir_all(&dir);
    let _ = std::fs::write(dir.join(name), text);
}

/// `HAEMOLAB_BENCH_MEASURE=CASE:STEPS` (one case run alone, for callgrind):
/// the case index and step count, or `None` when the variable is unset.
#[allow(dead_code)]
pub fn measure_request() -> Option<(usize, u64)> {
    let spec = std::env::var("HAEMOLAB_BENCH_MEASURE").ok()?;
    let (case, steps) = spec.split_once(':').expect("HAEMOLAB_BENCH_MEASURE=CASE:STEPS");
    Some((case.parse().expect("case number"), steps.parse().expect("step count")))
}

/// The 1-, 5- and 15-minute load averages (`/proc/loadavg`), "?" if unknown.
#[allow(dead_code)]
pub fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "?".into())
}

/// A benchmark binary's `main`: only the single case `measure_only` runs when
/// it was asked for one (callgrind), else the criterion groups, then `summary`.
#[allow(dead_code)]
pub fn bench_main(measure_only: fn() -> bool, benches: fn(), summary: fn()) {
    if measure_only() {
        return;
    }
    benches();
    criterion::Criterion::default().configure_from_args().final_summary();
    summary();
}

/// The app's trace-sample interval in steps.
#[allow(dead_code)]
pub const SAMPLE_EVERY: u64 = 10;

/// `steps` live steps as the app's frame loop takes them: chunks of
/// `run_steps_analysed` (at most 256 steps, stopping at every trace sample),
/// touching the state at each sample as the trace recording does.
#[allow(dead_code)]
#[inline(never)]
pub fn live_chunks(sim: &mut haemolab::sim::Simulation, steps: u64) {
    let mut left = steps;
    while left > 0 {
        let chunk = sim.run_steps_analysed(left.min(256), SAMPLE_EVERY);
        left -= chunk.steps.max(1);
        std::hint::black_box(sim.last_beat());
        if sim.steps().is_multiple_of(SAMPLE_EVERY) {
            std::hint::black_box(sim.state().pressures[0]);
        }
    }
}

/// `steps` steps with the beat analysis (`Simulation::step`), as the app runs them.
#[allow(dead_code)]
#[inline(never)]
pub fn analysed(sim: &mut haemolab::sim::Simulation, steps: u64) {
    for _ in 0..steps {
        std::hint::black_box(sim.step());
    }
}

/// Criterion group `group`: 7500 analysed steps (one 0.75 s beat at dt 1e-4 s)
/// of each model, from the state `ready` leaves it in.
#[allow(dead_code)]
pub fn bench_analysed_models(
    c: &mut criterion::Criterion,
    group: &str,
    models: &[&str],
    ready: fn(&str) -> haemolab::sim::Simulation,
) {
    const STEPS: u64 = 7500;
    let mut group = c.benchmark_group(group);
    group.measurement_time(std::time::Duration::from_secs(3)).sample_size(15);
    for &model in models {
        let mut sim = ready(model);
        group.throughput(criterion::Throughput::Elements(STEPS));
        group.bench_function(format!("{model} gauss-seidel with analysis, {STEPS} steps"), |b| {
            b.iter(|| analysed(&mut sim, STEPS))
        });
    }
    group.finish();
}

/// Best of 5 runs of `n` analysed steps of each model \[ns/step\].
#[allow(dead_code)]
pub fn best_analysed_ns(models: &[&str], ready: fn(&str) -> haemolab::sim::Simulation, n: u64) -> Vec<f64> {
    models
        .iter()
        .map(|&model| {
            let mut sim = ready(model);
            let mut best = f64::INFINITY;
            for _ in 0..5 {
                let start = std::time::Instant::now();
                analysed(&mut sim, n);
                best = best.min(start.elapsed().as_secs_f64() / n as f64);
            }
            best * 1e9
        })
        .collect()
}

/// A hand-written C baseline (`benches/c/STEM.c`, or the path in the
/// environment variable `env`), built with `gcc -O3 -march=native` into the
/// target directory; `None` (with a note on stderr) if it cannot be built.
#[allow(dead_code)]
pub fn c_baseline(stem: &str, env: &str) -> Option<std::path::PathBuf> {
    let source = std::env::var(env).unwrap_or_else(|_| format!("{}/benches/c/{stem}.c", env!("CARGO_MANIFEST_DIR")));
    let out = target_dir().join(stem);
    let built = std::process::Command::new("gcc")
        .args(["-O3", "-march=native", "-o"])
        .arg(&out)
        .arg(&source)
        .arg("-lm")
        .status();
    match built {
        Ok(status) if status.success() => Some(out),
        other => {
            eprintln!("C baseline {source} not built ({other:?}); the table has no C row");
            None
        }
    }
}

/// One run of a C baseline (`BINARY DT BEATS`, one JSON line out): its JSON.
#[allow(dead_code)]
pub fn c_run(binary: &std::path::Path, dt: f64, beats: u64) -> Option<serde_json::Value> {
    let out = std::process::Command::new(binary).args([format!("{dt:e}"), beats.to_string()]).output().ok()?;
    serde_json::from_str(String::from_utf8_lossy(&out.stdout).trim()).ok()
}
