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

/// `steps` steps with the beat analysis (`Simulation::step`), as the app runs them.
#[allow(dead_code)]
#[inline(never)]
pub fn analysed(sim: &mut haemolab::sim::Simulation, steps: u64) {
    for _ in 0..steps {
        std::hint::black_box(sim.step());
    }
}
