//! Shared by the fuzz targets (tests/fuzz_*.rs): case counts and seeds from
//! the environment, so `cargo test` runs the short run and `.ci/fuzz-long` the long one.
//!
//! - `HAEMOLAB_FUZZ_CASES`: cases per target (default: each target's short count).
//! - `HAEMOLAB_FUZZ_SEED`: the RNG seed (default fixed, so CI is reproducible;
//!   the long run passes its own).

#![allow(dead_code)]

use proptest::test_runner::{Config, RngSeed};

/// Cases per target in the short run (`cargo test`), unless the environment says otherwise.
pub fn cases(short: u32) -> u32 {
    std::env::var("HAEMOLAB_FUZZ_CASES").ok().and_then(|s| s.trim().parse().ok()).filter(|&n| n > 0).unwrap_or(short)
}

/// The proptest configuration of a target: `short` cases by default, no
/// regression files written (found defects become tests in tests/hardening.rs).
pub fn config(short: u32) -> Config {
    let seed = std::env::var("HAEMOLAB_FUZZ_SEED").ok().and_then(|s| s.trim().parse().ok()).unwrap_or(12);
    Config {
        cases: cases(short),
        failure_persistence: None,
        rng_seed: RngSeed::Fixed(seed),
        max_shrink_iters: 2000,
        ..Config::default()
    }
}

/// The special values every numeric input is also tried with.
pub const SPECIAL: [f64; 12] = [
    0.0,
    -0.0,
    -1.0,
    -1e308,
    1e308,
    f64::INFINITY,
    f64::NEG_INFINITY,
    f64::NAN,
    1e-300,
    -1e-300,
    f64::MIN_POSITIVE,
    5e-324,
];

/// A value for a parameter of range `[min, max]` from a selector and a
/// uniform u ∈ [0, 1): mostly log-uniform across and two decades beyond the
/// range (linear for ranges reaching zero or below), sometimes its ends or a
/// special value.
pub fn value_in_and_beyond(min: f64, max: f64, selector: u8, u: f64) -> f64 {
    match selector % 16 {
        0..=8 => {
            if min > 0.0 {
                let (a, b) = (min.log10() - 2.0, max.log10() + 2.0);
                10f64.powf(a + (b - a) * u)
            } else {
                let span = max - min;
                min - span + 3.0 * span * u
            }
        }
        9 => min,
        10 => max,
        11 => min + (max - min) * u,
        s => SPECIAL[(s as usize * 7 + (u * 1000.0) as usize) % SPECIAL.len()],
    }
}

/// With `HAEMOLAB_FUZZ_PROGRESS=N` set (the long run sets it), prints every
/// N-th case of a target to stderr with the elapsed time and the process's
/// resident memory, so a long run shows its pace and memory over time.
pub fn progress(target: &str) {
    use std::sync::OnceLock;
    use std::sync::atomic::{AtomicU64, Ordering};
    use std::time::Instant;
    static START: OnceLock<Instant> = OnceLock::new();
    static DONE: AtomicU64 = AtomicU64::new(0);
    let every: u64 = match std::env::var("HAEMOLAB_FUZZ_PROGRESS").ok().and_then(|s| s.trim().parse().ok()) {
        Some(n) if n > 0 => n,
        _ => return,
    };
    let start = START.get_or_init(Instant::now);
    let n = DONE.fetch_add(1, Ordering::Relaxed) + 1;
    if n.is_multiple_of(every) {
        // VmRSS from /proc (Linux); "?" elsewhere.
        let rss = std::fs::read_to_string("/proc/self/status")
            .ok()
            .and_then(|s| s.lines().find(|l| l.starts_with("VmRSS:")).map(|l| l[6..].trim().to_string()))
            .unwrap_or_else(|| "?".into());
        eprintln!("[fuzz {target}] case {n} (with shrinking), {:.0} s, RSS {rss}", start.elapsed().as_secs_f64());
    }
}
