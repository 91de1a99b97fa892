//! Batch runs (native only): many parameter sets of one model, each to its
//! periodic steady state, in parallel on the machine's cores.
//!
//! Each row is one parameter set (`--set` values by parameter path, in the
//! units `haemolab models` lists). A row runs exactly what `haemolab simulate
//! --model M [--scenario S] --set …` runs without `--beats`/`--duration`: the
//! default scheme and step, the shooting settle of at most
//! [`MAX_SETTLE_BEATS`] beats (fewer with [`Batch::with_max_beats`],
//! `--max-beats`), one analysed beat. Its read-outs are that run's
//! `metrics`, bit for bit, plus a [`Status`]:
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
//!
//! The results are one table ([`results_table`]), written as CSV
//! ([`results_csv`]) or Parquet ([`write_parquet`]) with the same columns,
//! rows and values.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

use rayon::prelude::*;

use crate::sim::beat::STEADY_STATE_TOLERANCE;
use crate::sim::limits::MAX_SETTLE_BEATS;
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
    max_beats: u64,
    reflex: bool,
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
        let reflex = sim.network().has_controllers();
        Ok(Self { model: model.to_string(), netlist, columns: columns.to_vec(), max_beats: MAX_SETTLE_BEATS, reflex })
    }

    /// Bounds each row's settle to `max_beats` beats (within [1,
    /// [`MAX_SETTLE_BEATS`]]; the default is the bound of `simulate`): a row
    /// that needs more ends `not_converged`. The bound is the one `simulate`
    /// gives [`Simulation::reach_steady_state`]: shooting looks at it between
    /// its Newton iterations (a Jacobian takes a beat per state variable), so
    /// a row that stops while shooting may have run a few beats more
    /// (`settle_beats` says how many); a row finished beat by beat stops at
    /// it. A model with a baroreflex settles in phases with their own beat
    /// limits and refuses it.
    pub fn with_max_beats(mut self, max_beats: u64) -> Result<Self, String> {
        if !(1..=MAX_SETTLE_BEATS).contains(&max_beats) {
            return Err(format!("--max-beats must be within [1, {MAX_SETTLE_BEATS}], got {max_beats}"));
        }
        if self.reflex && max_beats != MAX_SETTLE_BEATS {
            return Err(format!(
                "--max-beats: {} has a baroreflex, whose settle runs in phases with their own beat limits; \
                 --max-beats bounds the settle of models without one",
                self.model
            ));
        }
        self.max_beats = max_beats;
        Ok(self)
    }

    /// The settle's beat limit of each row.
    pub fn max_beats(&self) -> u64 {
        self.max_beats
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
        let max_beats = self.max_beats;
        let what = format!("the steady-state run (at most {max_beats} beats)");
        if let Err(e) = limits::check_run_length(&what, max_beats as f64 * period, sim.dt()) {
            return RowResult::failed(Status::Rejected, e);
        }
        match sim.reach_steady_state(SettleMethod::Shooting, max_beats, STEADY_STATE_TOLERANCE) {
            Ok(report) => {
                let metrics = sim.last_beat().map(|b| b.metrics(sim.network())).unwrap_or_default();
                let (status, reason) = if report.converged {
                    (Status::Ok, String::new())
                } else {
                    let mut reason = format!(
                        "no steady state within the limit of {max_beats} beats ({} run, residual {:.3e}, tolerance {STEADY_STATE_TOLERANCE:e})",
                        report.beats, report.residual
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

/// The cells of one output column.
#[derive(Clone, Debug, PartialEq)]
pub enum Cells {
    /// Whole numbers (`row`, `settle_beats`); `None` is an empty cell.
    Int(Vec<Option<i64>>),
    /// Numbers (the parameters, `residual`, the read-outs); `None` is an empty cell.
    Float(Vec<Option<f64>>),
    /// Text (`status`, `reason`; empty text when ok).
    Text(Vec<String>),
}

/// One output column: its name and cells, one per row.
#[derive(Clone, Debug, PartialEq)]
pub struct Column {
    /// The header.
    pub name: String,
    /// The cells.
    pub cells: Cells,
}

/// The output table, in input order: `row` (0, 1, …), the parameters
/// (empty where the row had no value), `status`, `reason`, `settle_beats`
/// (empty for a row that did not run), `residual`, then the read-outs
/// ([`metric_keys`]). A residual or read-out that is missing or not finite
/// is an empty cell.
pub fn results_table(columns: &[String], rows: &[Vec<f64>], results: &[RowResult]) -> Vec<Column> {
    let column = |name: &str, cells: Cells| Column { name: name.to_string(), cells };
    let finite = |v: f64| v.is_finite().then_some(v);
    let mut table = vec![column("row", Cells::Int((0..results.len()).map(|i| i64::try_from(i).ok()).collect()))];
    for (j, name) in columns.iter().enumerate() {
        let cells = rows.iter().take(results.len()).map(|row| row.get(j).copied().filter(|v| !v.is_nan()));
        table.push(column(name, Cells::Float(cells.collect())));
    }
    table.push(column("status", Cells::Text(results.iter().map(|r| r.status.name().to_string()).collect())));
    table.push(column("reason", Cells::Text(results.iter().map(|r| r.reason.clone()).collect())));
    let beats = |r: &RowResult| match r.status {
        Status::Ok | Status::NotConverged => i64::try_from(r.beats).ok(),
        Status::Rejected | Status::Unstable => None,
    };
    table.push(column("settle_beats", Cells::Int(results.iter().map(beats).collect())));
    table.push(column("residual", Cells::Float(results.iter().map(|r| finite(r.residual)).collect())));
    for key in metric_keys(results) {
        let cells = results.iter().map(|r| r.metrics.get(&key).copied().flatten().and_then(finite)).collect();
        table.push(column(&key, Cells::Float(cells)));
    }
    table
}

/// The output CSV ([`results_table`]). Numbers are written in full
/// (shortest text that reads back to the same `f64`, [`full`]).
pub fn results_csv(columns: &[String], rows: &[Vec<f64>], results: &[RowResult]) -> Result<String, String> {
    let table = results_table(columns, rows, results);
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(table.iter().map(|c| c.name.as_str())).map_err(|e| e.to_string())?;
    let mut record: Vec<String> = Vec::with_capacity(table.len());
    for i in 0..results.len() {
        record.clear();
        record.extend(table.iter().map(|c| match &c.cells {
            Cells::Int(cells) => cells[i].map_or(String::new(), |v| v.to_string()),
            Cells::Float(cells) => cells[i].map_or(String::new(), full),
            Cells::Text(cells) => cells[i].clone(),
        }));
        w.write_record(&record).map_err(|e| e.to_string())?;
    }
    let bytes = w.into_inner().map_err(|e| e.to_string())?;
    String::from_utf8(bytes).map_err(|e| e.to_string())
}

/// Writes `table` ([`results_table`]) to `out` as one Parquet file: one row
/// group, a column per table column with the same name — `row` and
/// `settle_beats` INT64, the numbers DOUBLE (the exact `f64`s), `status`
/// and `reason` UTF-8 strings; an empty cell is a null — Snappy compressed.
/// The bytes depend only on the table.
pub fn write_parquet<W: std::io::Write + Send>(table: &[Column], out: W) -> Result<(), String> {
    use parquet::basic::{Compression, LogicalType, Repetition, Type as Physical};
    use parquet::data_type::{ByteArray, ByteArrayType, DoubleType, Int64Type};
    use parquet::file::properties::WriterProperties;
    use parquet::file::writer::SerializedFileWriter;
    use parquet::schema::types::Type;

    let err = |e: parquet::errors::ParquetError| format!("Parquet: {e}");
    let mut fields = Vec::with_capacity(table.len());
    for c in table {
        let (physical, repetition, logical) = match &c.cells {
            Cells::Int(_) if c.name == "row" => (Physical::INT64, Repetition::REQUIRED, None),
            Cells::Int(_) => (Physical::INT64, Repetition::OPTIONAL, None),
            Cells::Float(_) => (Physical::DOUBLE, Repetition::OPTIONAL, None),
            Cells::Text(_) => (Physical::BYTE_ARRAY, Repetition::REQUIRED, Some(LogicalType::String)),
        };
        let field = Type::primitive_type_builder(&c.name, physical)
            .with_repetition(repetition)
            .with_logical_type(logical)
            .build()
            .map_err(err)?;
        fields.push(Arc::new(field));
    }
    let schema = Type::group_type_builder("haemolab_batch").with_fields(fields).build().map_err(err)?;
    let properties = WriterProperties::builder().set_compression(Compression::SNAPPY).build();
    let mut writer = SerializedFileWriter::new(out, Arc::new(schema), Arc::new(properties)).map_err(err)?;
    let mut group = writer.next_row_group().map_err(err)?;
    for c in table {
        let Some(mut column) = group.next_column().map_err(err)? else {
            return Err(format!("Parquet: no column for \"{}\"", c.name));
        };
        match &c.cells {
            Cells::Int(cells) if c.name == "row" => {
                let values: Vec<i64> = cells.iter().map(|v| v.unwrap_or_default()).collect();
                column.typed::<Int64Type>().write_batch(&values, None, None).map_err(err)?;
            }
            Cells::Int(cells) => {
                let (values, levels) = present(cells);
                column.typed::<Int64Type>().write_batch(&values, Some(&levels), None).map_err(err)?;
            }
            Cells::Float(cells) => {
                let (values, levels) = present(cells);
                column.typed::<DoubleType>().write_batch(&values, Some(&levels), None).map_err(err)?;
            }
            Cells::Text(cells) => {
                let values: Vec<ByteArray> = cells.iter().map(|s| ByteArray::from(s.as_str())).collect();
                column.typed::<ByteArrayType>().write_batch(&values, None, None).map_err(err)?;
            }
        }
        column.close().map_err(err)?;
    }
    group.close().map_err(err)?;
    writer.close().map_err(err)?;
    Ok(())
}

/// The values of the present cells and every cell's definition level (1 present, 0 null).
fn present<T: Copy>(cells: &[Option<T>]) -> (Vec<T>, Vec<i16>) {
    (cells.iter().flatten().copied().collect(), cells.iter().map(|v| i16::from(v.is_some())).collect())
}

/// The shortest text that reads back to `v` exactly: plain, or with an
/// exponent for very small or large magnitudes (`4.29e-14`, not 14 zeros).
pub fn full(v: f64) -> String {
    let a = v.abs();
    if a != 0.0 && a.is_finite() && !(1e-4..1e15).contains(&a) { format!("{v:e}") } else { format!("{v}") }
}
