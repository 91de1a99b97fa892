//! 1D arterial tree benchmark: ns per node-update of the Lax–Wendroff step with its
//! boundary closures, on ADAN56 (77 segments, 31 Windkessels, 46 junctions) and on
//! Boileau's aortic bifurcation (3 segments), at Δx 2.5 mm, from a settled beat.
//!
//! ```text
//! cargo bench --no-default-features --bench arteries          # criterion, then the table
//! cargo bench --no-default-features --bench arteries -- NONE  # the table only
//! ```
//! A node-update is one node advanced by one step (all nodes, the vessel ends included),
//! so ns per node-update = wall time per step / nodes. Criterion: 1000 steps per
//! iteration. The table: best of 5 runs of one simulated beat each, as wall time and as
//! this thread's CPU time (`/proc/thread-self/schedstat`, which a loaded machine's waiting
//! does not inflate), also as real-time factor (simulated seconds per wall second); written to
//! `$CARGO_TARGET_DIR/arteries-bench-report.md` (else `target/`). The table's last part is the
//! closed loop `six-adan56` (the heart, veins and lungs around ADAN56): ms per simulated beat,
//! best of 3 beats after 2 settling beats, wall and CPU.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use std::fmt::Write as _;
use std::hint::black_box;
use std::time::Instant;

use criterion::{Criterion, Throughput, criterion_group};
use haemolab::sim::arteries::{self, ArterialModel, ArterialTree, BuildOptions, ClosedLoop};

const NETWORKS: &[&str] = &["adan56", "boileau-aortic-bifurcation"];

/// The network after two beats (valves of flow open and shut, Windkessels charged).
fn ready(name: &str) -> ArterialTree {
    let file = arteries::network(name).unwrap();
    let mut tree = ArterialTree::new(&file, &BuildOptions::default()).unwrap();
    tree.run(2 * tree.steps_per_period().unwrap()).unwrap();
    tree
}

/// This thread's time on a CPU so far \[ns\] (Linux; 0 elsewhere).
fn cpu_ns() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse().ok())
        .unwrap_or(0.0)
}

#[inline(never)]
fn steps(tree: &mut ArterialTree, n: u64) {
    for _ in 0..n {
        black_box(tree.step()).unwrap();
    }
}

fn bench_arteries(c: &mut Criterion) {
    const STEPS: u64 = 1000;
    let mut group = c.benchmark_group("arteries");
    group.measurement_time(std::time::Duration::from_secs(3)).sample_size(10);
    for &name in NETWORKS {
        let mut tree = ready(name);
        group.throughput(Throughput::Elements(STEPS * tree.node_count() as u64));
        group.bench_function(format!("{name} {STEPS} steps (elements = node-updates)"), |b| {
            b.iter(|| steps(&mut tree, STEPS))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_arteries);

fn summary() {
    let mut text =
        String::from("# 1D arterial tree benchmark (`cargo bench --no-default-features --bench arteries`)\n\n");
    let _ = writeln!(text, "Δx 2.5 mm, one simulated beat per run, best of 5; load {}.\n", common::load_average());
    let _ = writeln!(
        text,
        "| network | nodes | dt [µs] | steps/beat | ns/node-update (wall) | ns/node-update (CPU) | ms/beat | × real time |\n|---|---:|---:|---:|---:|---:|---:|---:|"
    );
    for &name in NETWORKS {
        let mut tree = ready(name);
        let n = tree.steps_per_period().unwrap();
        let (mut best, mut best_cpu) = (f64::INFINITY, f64::INFINITY);
        for _ in 0..5 {
            let (t0, c0) = (Instant::now(), cpu_ns());
            steps(&mut tree, n);
            best = best.min(t0.elapsed().as_secs_f64());
            best_cpu = best_cpu.min(cpu_ns() - c0);
        }
        let nodes = tree.node_count();
        let period = tree.period().unwrap();
        let _ = writeln!(
            text,
            "| {name} | {nodes} | {:.1} | {n} | {:.1} | **{:.1}** | {:.1} | {:.1} |",
            tree.dt() * 1e6,
            best * 1e9 / (n as f64 * nodes as f64),
            best_cpu / (n as f64 * nodes as f64),
            best * 1e3,
            period / best
        );
    }
    let _ = writeln!(
        text,
        "\n| closed loop | nodes | dt [µs] | steps/beat | ms/beat (wall) | ms/beat (CPU) | ns/node-update (CPU) | × real time |\n|---|---:|---:|---:|---:|---:|---:|---:|"
    );
    for name in arteries::closed_loops() {
        let file = arteries::closed_loop(name).unwrap();
        let mut lp = ClosedLoop::new(&file, &BuildOptions::default(), ArterialModel::Tree).unwrap();
        lp.run_beats(2, &[]).unwrap();
        let n = lp.steps_per_beat();
        let (mut best, mut best_cpu) = (f64::INFINITY, f64::INFINITY);
        for _ in 0..3 {
            let (t0, c0) = (Instant::now(), cpu_ns());
            for _ in 0..n {
                black_box(lp.step()).unwrap();
            }
            best = best.min(t0.elapsed().as_secs_f64());
            best_cpu = best_cpu.min(cpu_ns() - c0);
        }
        let nodes = lp.tree().unwrap().node_count();
        let _ = writeln!(
            text,
            "| {name} | {nodes} | {:.1} | {n} | {:.0} | **{:.0}** | {:.1} | {:.2} |",
            lp.dt() * 1e6,
            best * 1e3,
            best_cpu * 1e-6,
            best_cpu / (n as f64 * nodes as f64),
            file.period() / best
        );
    }
    print!("{text}");
    common::write_report("arteries-bench-report.md", &text);
}

fn main() {
    common::bench_main(|| false, benches, summary);
}
