//! Batch runs (native only): many parameter sets of one model, each to its
//! periodic steady state, in parallel on the machine's cores.
//!
//! Each row is one parameter set (`--set` values by parameter path, in the
//! units `haemolab models` lists). A row runs exactly what `haemolab simulate
//! --model M [--scenario S] --set …` runs without `--beats`/`--duration`: the
//! default scheme and step, the shooting settle of at most
//! [`MAX_SETTLE_BEATS`] beats, one analysed beat. Its read-outs are that
//! run's `metrics`, bit for bit, plus a [`Status`]:
//!
//! - `ok`: the steady state was reached;
//! - `not_converged`: the run ended at the beat limit without meeting the
//!   tolerance (the read-outs are of the last beat);
//! - `unstable`: the state diverged (the reason says when and why);
//! - `rejected`: the row never ran: a value out of its range, a missing
//!   value, a run longer than the limits (the reason is the CLI's message).
//!
//! A bad row never stops the others. Rows are independent and the output is
//! in input order, so the result is the same, bit for bit, for any number
//! of jobs. The runs read no clock: only the caller's progress callback
//! sees time pass.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::sync::atomic::{AtomicUsize, Ordering};

use rayon::prelude::*;

use crate::cli::MAX_SETTLE_BEATS;
use crate::sim::beat::STEADY_STATE_TOLERANCE;
use crate::sim::{Netlist, Scheme, SettleMethod, SimError, Simulation, limits, presets};

/// Most rows one batch takes (a grid's product included): each result keeps
/// its read-outs in memory (a few kB), so split larger cohorts (the Dask
/// example maps batches over partitions).
pub const MAX_BATCH_ROWS: usize = 1_000_000;
/// Most parallel jobs.
pub const MAX_JOBS: usize = 1024;

/// How a row ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    /// Steady state reached.
    Ok,
    /// The beat limit came before the tolerance was met.
    NotConverged,
    /// The state diverged.
    Unstable,
    /// The row's parameters were refused before it ran.
    Rejected,
}

impl Status {
    /// The name in the `status` column.
    pub fn name(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::NotConverged => "not_converged",
            Status::Unstable => "unstable",
            Status::Rejected => "rejected",
        }
    }
}

/// The outcome of one row.
#[derive(Clone, Debug, PartialEq)]
pub struct RowResult {
    /// How it ended.
    pub status: Status,
    /// Why, if not `ok` (empty when ok).
    pub reason: String,
    /// The steady-state read-outs (`simulate`'s `metrics`); empty if the row did not run to an analysed beat.
    pub metrics: BTreeMap<String, Option<f64>>,
    /// Beats the settle integrated.
    pub beats: u64,
    /// The settle's final residual.
    pub residual: f64,
}

impl RowResult {
    fn failed(status: Status, reason: String) -> Self {
        Self { status, reason, metrics: BTreeMap::new(), beats: 0, residual: f64::NAN }
    }
}

/// A model (with its scenario) checked once, from which every row starts.
#[derive(Clone, Debug)]
pub struct Batch {
    model: String,
    netlist: Netlist,
    columns: Vec<String>,
}

impl Batch {
    /// The model `model` with `scenario` (default healthy) and the parameter
    /// paths of the rows' columns. Errors (unknown model, scenario or
    /// parameter) are the CLI's messages: they concern every row.
    pub fn new(model: &str, scenario: Option<&str>, columns: &[String]) -> Result<Self, String> {
        let netlist = presets::model_with_scenario(model, scenario).map_err(|e| e.to_string())?;
        let scheme = Scheme::default();
        let sim = Simulation::new(netlist.clone(), scheme, scheme.default_dt()).map_err(|e| e.to_string())?;
        let mut seen = BTreeSet::new();
        for name in columns {
            sim.network().param(name).map_err(|e| e.to_string())?;
            if !seen.insert(name.as_str()) {
                return Err(format!("parameter \"{name}\" is given twice (two columns of the same name)"));
            }
        }
        Ok(Self { model: model.to_string(), netlist, columns: columns.to_vec() })
    }

    /// The parameter paths, one per value of a row.
    pub fn columns(&self) -> &[String] {
        &self.columns
    }

    /// Runs one row (values in the order of [`Self::columns`]) to the
    /// steady state, as `simulate` does. Never panics on bad values: they
    /// make a `rejected` row.
    pub fn run_row(&self, values: &[f64]) -> RowResult {
        if values.len() != self.columns.len() {
            return RowResult::failed(
                Status::Rejected,
                format!("the row has {} values for {} parameters", values.len(), self.columns.len()),
            );
        }
        let scheme = Scheme::default();
        let mut sim = match Simulation::new(self.netlist.clone(), scheme, scheme.default_dt()) {
            Ok(sim) => sim,
            Err(e) => return RowResult::failed(Status::Rejected, e.to_string()),
        };
        for (name, &value) in self.columns.iter().zip(values) {
            if value.is_nan() {
                return RowResult::failed(
                    Status::Rejected,
                    format!("parameter \"{name}\": no value (an empty cell or NaN)"),
                );
            }
            if let Err(e) = sim.set_param(name, value) {
                return RowResult::failed(Status::Rejected, e.to_string());
            }
        }
        // As `simulate`: restart the analysis from the state the values rebuilt.
        let start = sim.state().clone();
        if let Err(e) = sim.set_state(start) {
            return RowResult::failed(Status::Rejected, e.to_string());
        }
        let period = 60.0 / sim.network().heart_rate_bpm();
        let what = format!("the steady-state run (at most {MAX_SETTLE_BEATS} beats)");
        if let Err(e) = limits::check_run_length(&what, MAX_SETTLE_BEATS as f64 * period, sim.dt()) {
            return RowResult::failed(Status::Rejected, e);
        }
        match sim.reach_steady_state(SettleMethod::Shooting, MAX_SETTLE_BEATS, STEADY_STATE_TOLERANCE) {
            Ok(report) => {
                let metrics = sim.last_beat().map(|b| b.metrics(sim.network())).unwrap_or_default();
                let (status, reason) = if report.converged {
                    (Status::Ok, String::new())
                } else {
                    let mut reason = format!(
                        "no steady state within {MAX_SETTLE_BEATS} beats (residual {:.3e}, tolerance {STEADY_STATE_TOLERANCE:e})",
                        report.residual
                    );
                    if let Some(note) = &report.note {
                        let _ = write!(reason, "; {note}");
                    }
                    (Status::NotConverged, reason)
                };
                RowResult { status, reason, metrics, beats: report.beats, residual: report.residual }
            }
            Err(e @ SimError::Unstable { .. }) => RowResult::failed(Status::Unstable, e.to_string()),
            Err(e @ SimError::Model(_)) => RowResult::failed(Status::Rejected, e.to_string()),
        }
    }

    /// Runs every row on `jobs` threads (at least 1); the results are in
    /// input order and do not depend on `jobs`. `progress` is called once
    /// per finished row with the number finished so far (from any thread).
    pub fn run(
        &self,
        rows: &[Vec<f64>],
        jobs: usize,
        progress: &(dyn Fn(usize) + Sync),
    ) -> Result<Vec<RowResult>, String> {
        check_jobs(jobs)?;
        if rows.len() > MAX_BATCH_ROWS {
            return Err(format!("{} rows; a batch takes at most {MAX_BATCH_ROWS} (split it)", rows.len()));
        }
        let done = AtomicUsize::new(0);
        let one = |row: &Vec<f64>| {
            let result = self.run_row(row);
            progress(done.fetch_add(1, Ordering::Relaxed) + 1);
            result
        };
        if jobs == 1 {
            return Ok(rows.iter().map(one).collect());
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(jobs)
            .build()
            .map_err(|e| format!("cannot start {jobs} worker threads: {e}"))?;
        // `with_max_len(1)`: rows differ in cost (a row that does not converge runs 2000 beats), so
        // each is its own piece of work for the threads to steal.
        Ok(pool.install(|| rows.par_iter().with_max_len(1).map(one).collect()))
    }

    /// The model's name.
    pub fn model(&self) -> &str {
        &self.model
    }
}

/// Refuses a job count outside [1, [`MAX_JOBS`]].
pub fn check_jobs(jobs: usize) -> Result<(), String> {
    if (1..=MAX_JOBS).contains(&jobs) {
        Ok(())
    } else {
        Err(format!("--jobs must be within [1, {MAX_JOBS}], got {jobs}"))
    }
}

/// The machine's cores (the default job count).
pub fn default_jobs() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get()).min(MAX_JOBS)
}

/// One `--grid NAME=LO:HI:N` axis: `N` evenly spaced values from `LO` to `HI` (both included).
#[derive(Clone, Debug, PartialEq)]
pub struct GridAxis {
    /// Parameter path.
    pub name: String,
    /// The values.
    pub values: Vec<f64>,
}

impl GridAxis {
    /// Parses `NAME=LO:HI:N` (`N` ≥ 1; `N` = 1 gives `LO`).
    pub fn parse(text: &str) -> Result<Self, String> {
        let bad = || format!("--grid expects NAME=LO:HI:N (e.g. sys.resistance=0.8:1.4:4), got \"{text}\"");
        let (name, range) = text.split_once('=').ok_or_else(bad)?;
        let parts: Vec<&str> = range.split(':').map(str::trim).collect();
        let [lo, hi, n] = parts[..] else { return Err(bad()) };
        let number = |s: &str| -> Result<f64, String> {
            match s.parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                _ => Err(format!("--grid {}: \"{s}\" is not a finite number", name.trim())),
            }
        };
        let (lo, hi) = (number(lo)?, number(hi)?);
        let n: usize = match n.parse() {
            Ok(n) if (1..=MAX_BATCH_ROWS).contains(&n) => n,
            _ => {
                return Err(format!(
                    "--grid {}: N must be a whole number within [1, {MAX_BATCH_ROWS}], got \"{n}\"",
                    name.trim()
                ));
            }
        };
        let values = if n == 1 {
            vec![lo]
        } else {
            (0..n).map(|i| if i == n - 1 { hi } else { lo + (hi - lo) * i as f64 / (n - 1) as f64 }).collect()
        };
        Ok(Self { name: name.trim().to_string(), values })
    }
}

/// The rows of the Cartesian product of `axes` (the first axis varies slowest).
pub fn grid_rows(axes: &[GridAxis]) -> Result<Vec<Vec<f64>>, String> {
    let mut total: usize = 1;
    for axis in axes {
        total = total.saturating_mul(axis.values.len());
    }
    if total > MAX_BATCH_ROWS {
        return Err(format!("the grid has {total} rows; a batch takes at most {MAX_BATCH_ROWS}"));
    }
    let mut rows = vec![Vec::with_capacity(axes.len())];
    for axis in axes {
        rows = rows.into_iter().flat_map(|row| axis.values.iter().map(move |&v| with(&row, v))).collect();
    }
    Ok(rows)
}

fn with(row: &[f64], v: f64) -> Vec<f64> {
    let mut out = row.to_vec();
    out.push(v);
    out
}

/// Reads a samples CSV: a header of parameter paths, then one row of
/// numbers per parameter set. An empty cell is a missing value (that row is
/// rejected); a cell that is not a number is an error for the whole file.
pub fn read_samples(text: &str, source: &str) -> Result<(Vec<String>, Vec<Vec<f64>>), String> {
    let mut reader = csv::ReaderBuilder::new().trim(csv::Trim::All).comment(Some(b'#')).from_reader(text.as_bytes());
    let header: Vec<String> = reader
        .headers()
        .map_err(|e| format!("{source}: {e}"))?
        .iter()
        .map(|h| h.trim_start_matches('\u{feff}').to_string())
        .collect();
    if header.is_empty() || header.iter().any(String::is_empty) {
        return Err(format!("{source}: the first line must name the parameters (e.g. sys.resistance,heart_rate)"));
    }
    let mut rows = Vec::new();
    for (i, record) in reader.records().enumerate() {
        let record = record.map_err(|e| format!("{source}: {e}"))?;
        let line = record.position().map_or(i as u64 + 2, csv::Position::line);
        let mut row = Vec::with_capacity(header.len());
        for (cell, name) in record.iter().zip(&header) {
            if cell.is_empty() {
                row.push(f64::NAN);
                continue;
            }
            let v: f64 =
                cell.parse().map_err(|_| format!("{source} line {line}: {name} = \"{cell}\" is not a number"))?;
            row.push(v);
        }
        rows.push(row);
        if rows.len() > MAX_BATCH_ROWS {
            return Err(format!("{source}: more than {MAX_BATCH_ROWS} rows (split the file)"));
        }
    }
    Ok((header, rows))
}

/// The metric keys of `results`, sorted (every row of one model has the same; rows that did not run have none).
pub fn metric_keys(results: &[RowResult]) -> Vec<String> {
    let mut keys = BTreeSet::new();
    for r in results {
        keys.extend(r.metrics.keys().map(String::as_str));
    }
    keys.into_iter().map(String::from).collect()
}

/// The output CSV: `row`, the parameters, `status`, `reason`, `settle_beats`,
/// `residual`, then the read-outs. Numbers are written in full (shortest text
/// that reads back to the same `f64`); a missing read-out is an empty cell.
pub fn results_csv(columns: &[String], rows: &[Vec<f64>], results: &[RowResult]) -> Result<String, String> {
    let keys = metric_keys(results);
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut header: Vec<&str> = vec!["row"];
    header.extend(columns.iter().map(String::as_str));
    header.extend(["status", "reason", "settle_beats", "residual"]);
    header.extend(keys.iter().map(String::as_str));
    w.write_record(&header).map_err(|e| e.to_string())?;
    let number = |v: f64| if v.is_finite() { full(v) } else { String::new() };
    for (i, (row, r)) in rows.iter().zip(results).enumerate() {
        let mut record: Vec<String> = vec![i.to_string()];
        record.extend(row.iter().map(|&v| if v.is_nan() { String::new() } else { full(v) }));
        record.push(r.status.name().to_string());
        record.push(r.reason.clone());
        record.push(if r.status == Status::Rejected || r.status == Status::Unstable {
            String::new()
        } else {
            r.beats.to_string()
        });
        record.push(number(r.residual));
        record.extend(keys.iter().map(|k| r.metrics.get(k).copied().flatten().map_or(String::new(), number)));
        w.write_record(&record).map_err(|e| e.to_string())?;
    }
    let bytes = w.into_inner().map_err(|e| e.to_string())?;
    String::from_utf8(bytes).map_err(|e| e.to_string())
}

/// The shortest text that reads back to `v` exactly: plain, or with an
/// exponent for very small or large magnitudes (`4.29e-14`, not 14 zeros).
pub fn full(v: f64) -> String {
    let a = v.abs();
    if a != 0.0 && a.is_finite() && !(1e-4..1e15).contains(&a) { format!("{v:e}") } else { format!("{v}") }
}
