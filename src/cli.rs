//! The `haemolab` command-line runner (native only).
//!
//! ```text
//! haemolab simulate --model <single-passive|single-inertia|single-active|three|six|smith|smith-2004|ursino|heldt>
//!                   [--scenario NAME] [--set NAME=VALUE]... [--beats N | --duration S]
//!                   [--dt S] [--scheme gauss-seidel|jacobi|rk4] [--trace FILE.csv]
//!                   [--settle shooting|beats] [--max-wall S]
//! haemolab simulate --model heldt --protocol tilt-75|lbnp-40|stand-and-sit|FILE.json
//!                   [--beats-csv FILE.csv]
//! haemolab fit --model <M> [--scenario NAME] [--set NAME=VALUE]... --target METRIC=VALUE...
//!              [--fit PARAM,...] [--max-iterations N] [--max-evaluations N] [--priors on|off|auto]
//! haemolab batch --model <M> [--scenario NAME] (--samples FILE.csv | --grid NAME=LO:HI:N ...)
//!                [--jobs N] [--max-beats N] [--out FILE.csv|FILE.parquet]
//! haemolab steady-states [--write] [--out FILE]
//! haemolab fit-scenarios [--write]
//! haemolab models
//! haemolab arteries [NETWORK|FILE.json] [--beats N] [--dx MM] [--junction total|static]
//!                   [--stiffness X] [--trace SITE]... [--pwv SITE_A:SITE_B]...
//! haemolab arteries LOOP [--beats N] [--lumped] [same options]
//! ```
//! `steady-states` settles every built-in model × scenario as the app does
//! and writes the states the app opens on ([`crate::sim::steady_states`]).
//! `fit-scenarios` fits every shipped fitted patient again and (`--write`)
//! rewrites its scenario's changes ([`crate::sim::fit::refit_scenario`]).
//! `batch` runs every row to the steady state as `simulate` does
//! ([`crate::batch`]) and writes a CSV (or Parquet) of the parameters, status,
//! reason and metrics; a progress bar and a summary go to stderr.
//! `fit` prints the fit's JSON ([`crate::sim::fit`]): verdict, parameters,
//! targets with their errors, `set_args` reproducing the fitted model.
//! `simulate` prints one JSON object; without `--beats`/`--duration` it goes
//! to the periodic steady state (at most 2000 beats): by shooting
//! ([`crate::sim::shooting`]) and one analysed beat of the orbit, or with
//! `--settle beats` (the default with `--trace`, which records every step)
//! beat after beat until the beat-to-beat change is below 1e-6; `settle`
//! says how. Bad arguments give a one-line error on stderr and exit code 2,
//! with nothing on stdout.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::Write as _;
use std::time::Instant;

use serde::Serialize;

use crate::sim::beat::STEADY_STATE_TOLERANCE;
use crate::sim::elements::show_value;
use crate::sim::fit::{FitJob, FitSpec, Priors, Target};
use crate::sim::presets;
use crate::sim::priors::Axis;
use crate::sim::protocol::Protocol;
use crate::sim::{Network, Scheme, SettleMethod, SettleReport, Simulation, limits};

pub use crate::sim::limits::MAX_SETTLE_BEATS;
/// Default wall-time limit of one `simulate` run \[s\] (`--max-wall`).
pub const DEFAULT_MAX_WALL_S: f64 = 3600.0;
/// Largest `--max-wall` \[s\] (one day).
pub const MAX_WALL_S: f64 = 86_400.0;
/// Steps between two looks at the wall clock (a few ms of work).
const WALL_CHECK_STEPS: u64 = 1 << 16;
/// Beats the `--beats` run takes between two looks at the wall clock.
const WALL_CHECK_BEATS: u64 = 1000;
/// Trace rows are written at most this often \[s\].
pub const TRACE_INTERVAL_S: f64 = 1e-3;

/// A CLI failure: the message and the exit code.
#[derive(Debug)]
pub struct CliError {
    /// One line.
    pub message: String,
    /// 2 for bad arguments/models, 1 for a failed run or I/O.
    pub code: i32,
}

fn usage(message: impl Into<String>) -> CliError {
    CliError { message: message.into(), code: 2 }
}

/// Options of `simulate`.
#[derive(Debug, Default)]
struct SimulateArgs {
    model: Option<String>,
    scenario: Option<String>,
    sets: Vec<(String, f64)>,
    beats: Option<u64>,
    duration: Option<f64>,
    dt: Option<f64>,
    scheme: Scheme,
    trace: Option<TraceTarget>,
    settle: Option<SettleMethod>,
    protocol: Option<String>,
    beats_csv: Option<String>,
    /// Wall-time limit \[s\] (`--max-wall`, default [`DEFAULT_MAX_WALL_S`]).
    max_wall: Option<f64>,
}

/// Where `--trace` goes.
#[derive(Debug, Clone, PartialEq)]
enum TraceTarget {
    /// A CSV file (`--trace FILE.csv`).
    File(String),
    /// Columns kept in memory ([`simulate_in_memory`], the Python package).
    Memory,
}

/// Most values an in-memory trace holds (8 bytes each): 400 MB.
pub const MAX_MEMORY_TRACE_VALUES: usize = 50_000_000;

/// A trace kept in memory: one column per quantity, one row per 1 ms ([`TRACE_INTERVAL_S`]), in full precision.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TraceColumns {
    /// Column names, as in the `--trace` CSV header (`t_s`, `beat`, `activation`, `<site>_p_mmhg`, …).
    pub names: Vec<String>,
    /// The columns, each as long as the trace.
    pub columns: Vec<Vec<f64>>,
}

/// What [`simulate_in_memory`] returns: `simulate`'s JSON object and, if asked, the trace.
#[derive(Debug, Clone)]
pub struct SimulateResult {
    /// The object `haemolab simulate` prints.
    pub json: serde_json::Value,
    /// The trace (with `trace = true`).
    pub trace: Option<TraceColumns>,
}

/// Runs `simulate` with the CLI's options (`args` without the word
/// `simulate`), returning its JSON as a value and, with `trace`, the
/// trace as columns in memory (as `--trace` would write it, unrounded).
/// The same run, checks and messages as the command line.
pub fn simulate_in_memory(args: &[String], trace: bool) -> Result<SimulateResult, CliError> {
    let mut parsed = parse_simulate_flags(args)?;
    if trace {
        if parsed.trace.is_some() {
            return Err(usage("give trace in memory or --trace FILE, not both"));
        }
        parsed.trace = Some(TraceTarget::Memory);
    }
    let parsed = check_simulate(parsed)?;
    let (output, trace) = simulate_output(parsed)?;
    let json = serde_json::to_value(&output).map_err(|e| CliError { message: e.to_string(), code: 1 })?;
    Ok(SimulateResult { json, trace })
}

fn to_json(output: &Output) -> Result<String, CliError> {
    serde_json::to_string_pretty(output).map(|s| s + "\n").map_err(|e| CliError { message: e.to_string(), code: 1 })
}

/// The JSON `simulate` prints.
#[derive(Serialize)]
struct Output {
    model: String,
    scenario: String,
    scheme: &'static str,
    dt_s: f64,
    beats: u64,
    steps: u64,
    converged: bool,
    wall_time_s: f64,
    total_volume_ml: f64,
    volume_drift_rel: Option<f64>,
    metrics: BTreeMap<String, Option<f64>>,
    #[serde(rename = "final")]
    final_values: BTreeMap<String, f64>,
    /// How the steady state was reached (`null` with `--beats`/`--duration`).
    settle: Option<SettleOutput>,
}

/// The `settle` object of the JSON.
#[derive(Serialize)]
struct SettleOutput {
    method: &'static str,
    iterations: u32,
    beats: u64,
    residual: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    note: Option<String>,
}

impl From<&SettleReport> for SettleOutput {
    fn from(r: &SettleReport) -> Self {
        Self {
            method: r.method.name(),
            iterations: r.iterations,
            beats: r.beats,
            residual: r.residual,
            note: r.note.clone(),
        }
    }
}

/// Runs the CLI on `args` (without the program name); returns stdout text.
pub fn run(args: &[String]) -> Result<String, CliError> {
    match args.first().map(String::as_str) {
        Some("simulate") => to_json(&simulate_output(parse_simulate(&args[1..])?)?.0),
        Some("models") => Ok(models_text()),
        Some("fit") => fit(&args[1..]),
        Some("batch") => batch(&args[1..]),
        Some("steady-states") => steady_states(&args[1..]),
        Some("fit-scenarios") => fit_scenarios(&args[1..]),
        Some("arteries") => arteries(&args[1..]),
        Some("--help" | "-h" | "help") | None => Ok(HELP.to_string()),
        Some(other) => Err(usage(format!(
            "unknown command \"{other}\" (use simulate, batch, fit, fit-scenarios, steady-states, arteries or models)"
        ))),
    }
}

const HELP: &str = "haemolab — lumped-parameter circulation simulator

  haemolab simulate --model NAME [--scenario NAME] [--set PARAM=VALUE]...
                    [--beats N | --duration S] [--dt S]
                    [--scheme gauss-seidel|jacobi|rk4] [--trace FILE.csv]
                    [--settle shooting|beats] [--max-wall S]
  haemolab simulate --model NAME --protocol tilt-75|lbnp-40|stand-and-sit|FILE.json
                    [--beats-csv FILE.csv] [--set PARAM=VALUE]... [--dt S] [--scheme …]
  haemolab fit --model NAME [--scenario NAME] [--set PARAM=VALUE]...
               --target METRIC=VALUE... [--fit PARAM,PARAM,...]
               [--max-iterations N] [--max-evaluations N] [--priors on|off|auto]
               [--height-cm H --weight-kg W]   (targets also lvidd_cm, ci_l_min_m2, ef_percent, e_over_e_prime)
                       fit parameters so that the steady state shows the targets
                       (sbp_mmhg, dbp_mmhg, map_mmhg, sv_ml, edv_ml, esv_ml, ef,
                       co_l_min, edp_mmhg, cvp_mmhg, pa_p_mean_mmhg, pawp_mmhg,
                       hr_bpm, or any metric key of simulate)
  haemolab batch --model NAME [--scenario NAME]
                 (--samples FILE.csv | --grid PARAM=LO:HI:N ...)
                 [--jobs N] [--max-beats N] [--out FILE.csv|FILE.parquet]
                       every row (a parameter set) to the steady state, in parallel:
                       the parameters, status (ok, not_converged, unstable, rejected),
                       reason and the metrics of simulate, as CSV (stdout without --out)
                       or Parquet; --max-beats bounds each row's settle (default 2000,
                       as simulate; a row that needs more is not_converged)
  haemolab steady-states [--write] [--out FILE]
                       settle every model × scenario as the app does and print, per
                       state, the settle's and the restore's wall time; --write saves
                       them to assets/steady-states.json (or FILE), which the app
                       opens on (run from the repository's root, then rebuild)
  haemolab fit-scenarios [--write]
                       fit every fitted patient (a scenario with a \"fit\" block) again
                       and print how far its shipped changes are from the fit's;
                       --write rewrites them in assets/scenarios/ (then steady-states --write)
  haemolab arteries [NETWORK|FILE.json] [--beats N] [--dx MM] [--junction total|static]
                    [--stiffness X] [--trace SITE]... [--pwv SITE_A:SITE_B]...
                       run a 1D arterial network (no NETWORK: list them) and print
                       pressures and flows at its sites, arrival times and PWV (JSON)
  haemolab arteries LOOP [--beats N] [--lumped] [same options]
                       run a closed loop (heart, veins, lungs around a tree; listed
                       with the networks): the heart's read-outs (CO, EF, root
                       pressure), the sites' and PWV; --lumped puts the tree's
                       Windkessel reduction in the tree's place
  haemolab models      list models, scenarios and parameters with units
  haemolab gui         open the desktop app (also: no arguments)
";

/// The `--flag value` reader of every subcommand: each flag in turn, its
/// value or a usage error naming the flag and what it needs.
struct Flags<'a> {
    it: std::slice::Iter<'a, String>,
}

impl<'a> Flags<'a> {
    fn new(args: &'a [String]) -> Self {
        Self { it: args.iter() }
    }

    /// The next flag, if any.
    fn next_flag(&mut self) -> Option<&'a str> {
        self.it.next().map(String::as_str)
    }

    /// The value after `flag` (`what` says what it should be, for the message).
    fn value(&mut self, flag: &str, what: &str) -> Result<String, CliError> {
        self.it.next().cloned().ok_or_else(|| usage(format!("{flag} needs {what}")))
    }
}

/// `text` parsed as `flag`'s value: `--beats: "x" is not a whole number`.
fn parsed<T: std::str::FromStr>(flag: &str, text: &str, what: &str) -> Result<T, CliError> {
    text.parse().map_err(|_| usage(format!("{flag}: \"{text}\" is not {what}")))
}

/// A `NAME=VALUE` argument of `flag` (`--set`, `--target`).
fn name_value(flag: &str, text: &str) -> Result<(String, f64), CliError> {
    let (name, v) = text.split_once('=').ok_or_else(|| usage(format!("{flag} expects NAME=VALUE, got \"{text}\"")))?;
    let v: f64 = v.trim().parse().map_err(|_| usage(format!("{flag} {name}: \"{v}\" is not a number")))?;
    Ok((name.trim().to_string(), v))
}

fn parse_simulate(args: &[String]) -> Result<SimulateArgs, CliError> {
    check_simulate(parse_simulate_flags(args)?)
}

/// The flags of `simulate`, each checked alone ([`check_simulate`] checks them together).
fn parse_simulate_flags(args: &[String]) -> Result<SimulateArgs, CliError> {
    let mut out = SimulateArgs::default();
    let mut scheme_given = None;
    let mut flags = Flags::new(args);
    while let Some(flag) = flags.next_flag() {
        let mut value = |what: &str| flags.value(flag, what);
        match flag {
            "--model" => out.model = Some(value("a model name")?),
            "--scenario" => out.scenario = Some(value("a scenario name")?),
            "--set" => out.sets.push(name_value(flag, &value("NAME=VALUE")?)?),
            "--beats" => {
                let n: u64 = parsed(flag, &value("a number of beats")?, "a whole number")?;
                if n == 0 || n > limits::MAX_BEATS {
                    return Err(usage(format!("--beats must be within [1, {}], got {n}", limits::MAX_BEATS)));
                }
                out.beats = Some(n);
            }
            "--duration" => {
                let s: f64 = parsed(flag, &value("seconds")?, "a number")?;
                if !(s > 0.0 && s <= limits::MAX_DURATION_S) {
                    return Err(usage(format!(
                        "--duration must be a positive number of seconds up to {} (one week), got {s}",
                        limits::MAX_DURATION_S
                    )));
                }
                out.duration = Some(s);
            }
            "--dt" => {
                out.dt = Some(parsed(flag, &value("seconds")?, "a number")?);
            }
            "--scheme" => {
                let text = value("a scheme name")?;
                let scheme = Scheme::from_name(&text).ok_or_else(|| {
                    let names: Vec<&str> = Scheme::ALL.iter().map(|s| s.name()).collect();
                    usage(format!("unknown scheme \"{text}\"; choose one of {}", names.join(", ")))
                })?;
                scheme_given = Some(scheme);
            }
            "--trace" => out.trace = Some(TraceTarget::File(value("a file name")?)),
            "--protocol" => out.protocol = Some(value("a protocol name or file")?),
            "--beats-csv" => out.beats_csv = Some(value("a file name")?),
            "--max-wall" => {
                let s: f64 = parsed(flag, &value("seconds")?, "a number")?;
                if !(s > 0.0 && s <= MAX_WALL_S) {
                    return Err(usage(format!(
                        "--max-wall must be a positive number of seconds up to {MAX_WALL_S} (one day), got {s}"
                    )));
                }
                out.max_wall = Some(s);
            }
            "--settle" => {
                let text = value("shooting or beats")?;
                let method = SettleMethod::from_name(&text)
                    .ok_or_else(|| usage(format!("unknown settle method \"{text}\"; choose shooting or beats")))?;
                out.settle = Some(method);
            }
            other => return Err(usage(format!("unknown option \"{other}\" for simulate"))),
        }
    }
    out.scheme = scheme_given.unwrap_or_default();
    Ok(out)
}

/// The checks of `simulate`'s options together.
fn check_simulate(out: SimulateArgs) -> Result<SimulateArgs, CliError> {
    if out.model.is_none() {
        return Err(usage(format!("simulate needs --model ({})", presets::model_names().join("|"))));
    }
    if out.beats.is_some() && out.duration.is_some() {
        return Err(usage("give --beats or --duration, not both"));
    }
    let settling = out.beats.is_none() && out.duration.is_none();
    if out.trace.is_some() && settling && out.settle == Some(SettleMethod::Shooting) {
        return Err(usage("--trace records every step: use it with --beats, --duration or --settle beats"));
    }
    if out.protocol.is_some() && (!settling || out.settle.is_some() || out.trace.is_some()) {
        return Err(usage(
            "--protocol sets its own length and start: not with --beats, --duration, --settle or --trace",
        ));
    }
    if out.beats_csv.is_some() && out.protocol.is_none() {
        return Err(usage("--beats-csv writes a protocol's beats: use it with --protocol"));
    }
    if out.settle.is_some() && !settling {
        return Err(usage("--settle applies only without --beats or --duration"));
    }
    Ok(out)
}

/// A protocol by built-in name or file path.
fn load_protocol(name: &str) -> Result<Protocol, CliError> {
    if let Some(p) = Protocol::builtin(name) {
        return p.map_err(|e| usage(e.to_string()));
    }
    let text = std::fs::read_to_string(name).map_err(|e| {
        let names: Vec<&str> = crate::sim::protocol::PROTOCOL_FILES.iter().map(|(n, _)| *n).collect();
        usage(format!("protocol \"{name}\" is neither built in ({}) nor a readable file: {e}", names.join(", ")))
    })?;
    Protocol::from_json(&text).map_err(|e| usage(format!("protocol file \"{name}\": {e}")))
}

/// The header of `--beats-csv`.
pub const BEATS_CSV_HEADER: &str =
    "t_s,hr_bpm,sbp_mmhg,dbp_mmhg,map_mmhg,sv_ml,co_l_min,rap_mmhg,tilt_angle_deg,sequestered_ml";

/// One `--beats-csv` row: the beat's end time (from the protocol's start)
/// and read-outs; RAP is the caval-junction mean (else the right atrium's
/// side of the tricuspid), empty if the model has neither.
pub fn beats_csv_row(t: f64, beat: &crate::sim::BeatSummary, sim: &Simulation) -> String {
    let m = beat.metrics(sim.network());
    let get = |k: &str| m.get(k).copied().flatten();
    let rap = get("junction_p_mean_mmhg").or_else(|| {
        let atrium = sim.network().roles().right.and_then(|r| r.atrium)?;
        get(&format!("{}_p_mean_mmhg", sim.network().compartment_name(atrium)))
    });
    let cell = |v: Option<f64>| v.filter(|x| x.is_finite()).map_or(String::new(), |x| format!("{x:.4}"));
    format!(
        "{t:.4},{},{},{},{},{},{},{},{:.3},{:.3}",
        cell(get("hr_bpm")),
        cell(get("a_p_max_mmhg").or(get("sbp_mmhg"))),
        cell(get("a_p_min_mmhg").or(get("dbp_mmhg"))),
        cell(get("a_p_mean_mmhg").or(get("map_mmhg"))),
        cell(get("sv_ml")),
        cell(get("co_l_min")),
        cell(rap),
        sim.network().tilt_angle_deg(),
        sim.state().sequestered_ml
    )
}

fn simulate_protocol(args: &SimulateArgs, name: &str, mut sim: Simulation) -> Result<Output, CliError> {
    let protocol = load_protocol(name)?;
    if args.dt.is_none()
        && let Some(dt) = protocol.dt_s
    {
        sim.set_dt(dt).map_err(|e| usage(e.to_string()))?;
    }
    protocol.check_against(&sim).map_err(|e| usage(e.to_string()))?;
    let mut csv = match &args.beats_csv {
        Some(path) => {
            let file = std::fs::File::create(path)
                .map_err(|e| CliError { message: format!("cannot write \"{path}\": {e}"), code: 2 })?;
            let mut out = std::io::BufWriter::new(file);
            writeln!(out, "{BEATS_CSV_HEADER}").map_err(|e| CliError { message: e.to_string(), code: 1 })?;
            Some(out)
        }
        None => None,
    };
    let initial_volume = sim.network().total_volume(sim.state()) + sim.state().sequestered_ml;
    let began = Instant::now();
    let mut io_error = None;
    let mut beats = 0u64;
    let result = protocol.run(&mut sim, |t, beat, sim| {
        beats += 1;
        if let Some(out) = csv.as_mut()
            && let Err(e) = writeln!(out, "{}", beats_csv_row(t, beat, sim))
        {
            io_error.get_or_insert(e);
        }
    });
    let wall_time_s = began.elapsed().as_secs_f64();
    result.map_err(|e| CliError { message: e.to_string(), code: 1 })?;
    if let Some(out) = csv.as_mut() {
        out.flush().map_err(|e| CliError { message: e.to_string(), code: 1 })?;
    }
    if let Some(e) = io_error {
        return Err(CliError { message: format!("cannot write the beats CSV: {e}"), code: 1 });
    }
    let network = sim.network();
    let state = sim.state();
    let total = network.total_volume(state) + state.sequestered_ml;
    let output = Output {
        model: args.model.clone().unwrap_or_default(),
        scenario: format!("protocol {}", protocol.name),
        scheme: sim.scheme().name(),
        dt_s: sim.dt(),
        beats,
        steps: sim.steps(),
        converged: false,
        wall_time_s,
        total_volume_ml: total,
        volume_drift_rel: Some((total - initial_volume) / initial_volume),
        metrics: sim.last_beat().map(|b| b.metrics(network)).unwrap_or_default(),
        final_values: final_values(network, state),
        settle: None,
    };
    Ok(output)
}

/// Runs `simulate`: its JSON output and the in-memory trace, if one was asked for.
fn simulate_output(args: SimulateArgs) -> Result<(Output, Option<TraceColumns>), CliError> {
    let model = args.model.clone().unwrap_or_default();
    let scenario = args.scenario.clone().unwrap_or_else(|| presets::HEALTHY.to_string());
    let netlist = presets::model_with_scenario(&model, Some(&scenario)).map_err(|e| usage(e.to_string()))?;
    let dt = args.dt.unwrap_or_else(|| args.scheme.default_dt());
    let mut sim = Simulation::new(netlist, args.scheme, dt).map_err(|e| usage(e.to_string()))?;
    for (name, value) in &args.sets {
        sim.set_param(name, *value).map_err(|e| usage(e.to_string()))?;
    }
    // The stressed-volume change above rebuilt the initial state: restart the analysis from it.
    let start = sim.state().clone();
    sim.set_state(start).map_err(|e| usage(e.to_string()))?;
    if let Some(name) = &args.protocol {
        return Ok((simulate_protocol(&args, name, sim)?, None));
    }
    check_run_length(&args, &sim).map_err(usage)?;
    let initial_volume = sim.network().total_volume(sim.state());
    let closed_loop = !sim.network().compartment_laws().iter().any(|l| l.is_boundary());

    let mut trace = match &args.trace {
        Some(target) => Some(Trace::new(target, sim.network(), dt)?),
        None => None,
    };
    let mut settle: Option<SettleReport> = None;
    let began = Instant::now();
    let failed = |e: crate::sim::SimError| CliError { message: e.to_string(), code: 1 };
    let max_wall = args.max_wall.unwrap_or(DEFAULT_MAX_WALL_S);
    // The core reads no clock: the CLI looks at it between chunks of steps or beats.
    let over_wall = |sim: &Simulation| -> Result<(), CliError> {
        if began.elapsed().as_secs_f64() > max_wall {
            return Err(CliError {
                message: format!(
                    "stopped at the wall-time limit of {max_wall} s (--max-wall) after {:.1} s simulated, {} beats",
                    sim.state().time,
                    sim.state().clock.beats
                ),
                code: 1,
            });
        }
        Ok(())
    };
    let mut step = |sim: &mut Simulation| -> Result<(), CliError> {
        sim.step();
        if sim.steps().is_multiple_of(WALL_CHECK_STEPS) {
            over_wall(sim)?;
        }
        if let Some(e) = sim.instability().cloned() {
            return Err(failed(e));
        }
        if let Some(t) = trace.as_mut() {
            // A row is written only from a healthy state (finite, |P| ≤ 10⁵ mmHg): a
            // diverging run stops at the first bad row instead of at the beat's end.
            if t.due(sim) {
                sim.check_health().map_err(failed)?;
            }
            t.record(sim)?;
        }
        Ok(())
    };
    if let Some(beats) = args.beats {
        if args.trace.is_none() {
            // Only the last beat is reported: the beats before run in the batch kernel,
            // in chunks (the same steps, bit for bit) with a look at the wall clock between.
            let target = sim.state().clock.beats + beats;
            while target - sim.state().clock.beats > WALL_CHECK_BEATS {
                sim.run_beats_analysing_last(WALL_CHECK_BEATS).map_err(failed)?;
                over_wall(&sim)?;
            }
            sim.run_beats_analysing_last(target - sim.state().clock.beats).map_err(failed)?;
        }
        while sim.state().clock.beats < beats {
            step(&mut sim)?;
        }
    } else if let Some(duration) = args.duration {
        while sim.state().time < duration - 1e-12 {
            step(&mut sim)?;
        }
    } else if args.settle == Some(SettleMethod::Beats) || args.trace.is_some() {
        while sim.state().clock.beats < MAX_SETTLE_BEATS {
            step(&mut sim)?;
            if sim.state().clock.beats >= 2 && sim.is_steady(STEADY_STATE_TOLERANCE) {
                break;
            }
        }
        let residual = sim.last_beat().map_or(f64::NAN, |b| b.periodicity_error);
        let beats = sim.state().clock.beats;
        let converged = sim.is_steady(STEADY_STATE_TOLERANCE);
        settle = Some(SettleReport { method: SettleMethod::Beats, converged, residual, beats, ..Default::default() });
    } else {
        let report =
            sim.reach_steady_state(SettleMethod::Shooting, MAX_SETTLE_BEATS, STEADY_STATE_TOLERANCE).map_err(failed)?;
        settle = Some(report);
    }
    let wall_time_s = began.elapsed().as_secs_f64();
    let columns = match trace {
        Some(t) => t.finish()?,
        None => None,
    };

    let network = sim.network();
    let state = sim.state();
    let total = network.total_volume(state);
    let metrics = sim.last_beat().map(|b| b.metrics(network)).unwrap_or_default();
    let output = Output {
        model,
        scenario,
        scheme: sim.scheme().name(),
        dt_s: dt,
        beats: state.clock.beats,
        steps: sim.steps(),
        converged: settle.as_ref().map_or(sim.is_steady(STEADY_STATE_TOLERANCE), |r| r.converged),
        wall_time_s,
        total_volume_ml: total,
        volume_drift_rel: if closed_loop && initial_volume > 0.0 {
            Some((total - initial_volume) / initial_volume)
        } else {
            None
        },
        metrics,
        final_values: final_values(network, state),
        settle: settle.as_ref().map(SettleOutput::from),
    };
    Ok((output, columns))
}

/// Refuses, before it starts, a run longer than the caps of [`limits`] in
/// simulated time or steps (a message, never a run of days).
fn check_run_length(args: &SimulateArgs, sim: &Simulation) -> Result<(), String> {
    let period = 60.0 / sim.network().heart_rate_bpm();
    let (what, seconds) = match (args.beats, args.duration) {
        (Some(beats), _) => (format!("--beats {beats}"), beats as f64 * period),
        (None, Some(duration)) => ("--duration".to_string(), duration),
        (None, None) => {
            (format!("the steady-state run (at most {MAX_SETTLE_BEATS} beats)"), MAX_SETTLE_BEATS as f64 * period)
        }
    };
    limits::check_run_length(&what, seconds, sim.dt())
}

/// Every compartment's pressure and volume and every connection's flow, by name.
pub fn final_values(network: &Network, state: &crate::sim::State) -> BTreeMap<String, f64> {
    let mut out = BTreeMap::new();
    for i in 0..network.compartment_count() {
        let name = network.compartment_name(i);
        out.insert(format!("{name}_p_mmhg"), state.pressures[i]);
        if !network.compartment_laws()[i].is_boundary() {
            out.insert(format!("{name}_v_ml"), state.volumes[i]);
        }
    }
    for j in 0..network.connection_count() {
        out.insert(format!("{}_q_ml_s", network.connection_name(j)), state.flows[j]);
    }
    // A reflex's effectors (`emax_lv`, `r_sp`, `vu_sv_ml`, `heart_period_s`, …;
    // Heldt's: `heart_period_s`, `ces_lv`, `ces_rv`, `r_sp1_resistance`, `sp_v0_ml`, …).
    out.extend(network.controller_values());
    out.extend(network.heldt_reflex_values());
    if network.has_posture() {
        out.insert("tilt_angle_deg".to_string(), network.tilt_angle_deg());
        out.insert("sequestered_ml".to_string(), state.sequestered_ml);
    }
    out
}

/// Where the trace rows go.
enum TraceSink {
    File(std::io::BufWriter<std::fs::File>),
    Memory(TraceColumns),
}

/// A trace recorded while the run goes: a CSV file, or columns in memory.
struct Trace {
    path: String,
    out: TraceSink,
    stride: u64,
}

impl Trace {
    fn new(target: &TraceTarget, network: &Network, dt: f64) -> Result<Self, CliError> {
        let mut names: Vec<String> = ["t_s", "beat", "activation"].map(String::from).to_vec();
        for i in 0..network.compartment_count() {
            let name = network.compartment_name(i);
            names.push(format!("{name}_p_mmhg"));
            names.push(format!("{name}_v_ml"));
        }
        for j in 0..network.connection_count() {
            names.push(format!("{}_q_ml_s", network.connection_name(j)));
        }
        let stride = ((TRACE_INTERVAL_S / dt).round() as u64).max(1);
        match target {
            TraceTarget::File(path) => {
                let file = std::fs::File::create(path)
                    .map_err(|e| CliError { message: format!("cannot write trace \"{path}\": {e}"), code: 2 })?;
                let mut trace =
                    Self { path: path.clone(), out: TraceSink::File(std::io::BufWriter::new(file)), stride };
                trace.line(&names.join(","))?;
                Ok(trace)
            }
            TraceTarget::Memory => {
                let columns = vec![Vec::new(); names.len()];
                Ok(Self { path: String::new(), out: TraceSink::Memory(TraceColumns { names, columns }), stride })
            }
        }
    }

    fn line(&mut self, text: &str) -> Result<(), CliError> {
        let TraceSink::File(out) = &mut self.out else { return Ok(()) };
        writeln!(out, "{text}")
            .map_err(|e| CliError { message: format!("cannot write trace \"{}\": {e}", self.path), code: 1 })
    }

    /// True on the steps a row is written.
    fn due(&self, sim: &Simulation) -> bool {
        sim.steps().is_multiple_of(self.stride)
    }

    fn record(&mut self, sim: &Simulation) -> Result<(), CliError> {
        if !self.due(sim) {
            return Ok(());
        }
        let s = sim.state();
        if let TraceSink::Memory(t) = &mut self.out {
            let rows = t.columns.first().map_or(0, Vec::len);
            if (rows + 1) * t.columns.len() > MAX_MEMORY_TRACE_VALUES {
                return Err(CliError {
                    message: format!(
                        "the trace would hold more than {MAX_MEMORY_TRACE_VALUES} values ({rows} rows of {}): run fewer beats",
                        t.columns.len()
                    ),
                    code: 1,
                });
            }
            let values = [s.time, s.clock.beats as f64, s.activation]
                .into_iter()
                .chain(s.pressures.iter().zip(&s.volumes).flat_map(|(&p, &v)| [p, v]))
                .chain(s.flows.iter().copied());
            for (column, v) in t.columns.iter_mut().zip(values) {
                column.push(v);
            }
            return Ok(());
        }
        let mut row = format!("{:.6},{},{:.6}", s.time, s.clock.beats, s.activation);
        for (p, v) in s.pressures.iter().zip(&s.volumes) {
            let _ = write!(row, ",{p:.6},{v:.6}");
        }
        for q in &s.flows {
            let _ = write!(row, ",{q:.6}");
        }
        self.line(&row)
    }

    /// Flushes the file; hands out the columns of a memory trace.
    fn finish(self) -> Result<Option<TraceColumns>, CliError> {
        match self.out {
            TraceSink::File(mut out) => {
                out.flush()
                    .map_err(|e| CliError { message: format!("cannot write trace \"{}\": {e}", self.path), code: 1 })?;
                Ok(None)
            }
            TraceSink::Memory(columns) => Ok(Some(columns)),
        }
    }
}

/// The text of `haemolab models`.
pub fn models_text() -> String {
    let mut out = String::new();
    let _ = writeln!(out, "Models (haemolab simulate --model NAME):");
    for name in presets::model_names() {
        let Ok(netlist) = presets::model(name) else { continue };
        let _ = writeln!(out, "\n{name} — {}", netlist.description);
        let scenarios: Vec<String> = presets::scenarios_for(name).into_iter().map(|s| s.name).collect();
        let _ = writeln!(
            out,
            "  scenarios: {}{}{}",
            presets::HEALTHY,
            if scenarios.is_empty() { "" } else { ", " },
            scenarios.join(", ")
        );
        let Ok(network) = Network::new(netlist) else { continue };
        let _ = writeln!(out, "  parameters (--set NAME=VALUE; value, unit, allowed range):");
        for p in network.params() {
            let unit = p.unit.symbol();
            let _ = writeln!(
                out,
                "    {:<28} {:>12.6} {:<11} {:<20} {} — {}",
                p.path,
                p.value,
                if unit.is_empty() { "-" } else { unit },
                format!("[{}, {}]", show_value(p.min), show_value(p.max)),
                p.element,
                p.label
            );
        }
    }
    let _ = writeln!(
        out,
        "\nRead-outs (the `metrics` of simulate; `rv_` + key for the right ventricle, except the regurgitant fractions):"
    );
    for (key, what) in METRIC_KEYS {
        let _ = writeln!(out, "    {key:<28} {what}");
    }
    let _ = writeln!(out, "\nSchemes (--scheme): gauss-seidel (default), jacobi, rk4");
    out
}

/// The clinical read-outs `haemolab models` explains (per-site and timing keys are listed in docs/guide/cli.md).
const METRIC_KEYS: &[(&str, &str)] = &[
    ("sv_ml", "stroke volume EDV − ESV [ml]"),
    ("forward_sv_ml", "net volume through the outflow valve [ml]"),
    ("ef", "ejection fraction"),
    ("co_l_min", "cardiac output, net of regurgitation [L/min]"),
    ("edv_ml, esv_ml", "end-diastolic, end-systolic volume [ml]"),
    ("edp_mmhg", "end-diastolic pressure: at the start of contraction (the beat's activation onset) [mmHg]"),
    ("esp_mmhg", "end-systolic pressure, at outflow-valve closure [mmHg]"),
    ("cvp_mmhg, pawp_mmhg", "with a right heart: mean pressure before the tricuspid / mitral valve [mmHg]"),
    ("sbp_mmhg, dbp_mmhg, map_mmhg", "systolic, diastolic, mean arterial pressure [mmHg]"),
    ("pp_mmhg", "pulse pressure SBP − DBP [mmHg]"),
    ("stroke_work_mmhg_ml", "PV-loop area [mmHg·ml]"),
    ("ea_mmhg_per_ml, ees_ea", "arterial elastance Pes/SV [mmHg/ml], coupling Ees/Ea"),
    ("mr_rf, tr_rf", "mitral / tricuspid regurgitant fraction: backflow / total ventricular SV"),
    ("ar_rf, pr_rf", "aortic / pulmonary regurgitant fraction: backflow / forward flow through the valve"),
    ("av_gradient_peak_mmhg, _mean_mmhg", "aortic valve: peak / mean LV − arterial pressure while open [mmHg]"),
    ("mv_gradient_mean_mmhg", "mitral valve: mean atrial − LV pressure while open [mmHg]"),
    ("pulv_gradient_*, tv_gradient_mean_mmhg", "the same for the pulmonary and tricuspid valves [mmHg]"),
    (
        "emax_lv, emax_rv, r_sp, r_ep",
        "reflex models: beat means of the controlled Emax [mmHg/ml] and resistances [mmHg·s/ml]",
    ),
    (
        "vu_sv_ml, vu_ev_ml, heart_period_s",
        "reflex models: beat means of the controlled unstressed volumes [ml], heart period [s]",
    ),
];

/// The JSON `fit` prints.
#[derive(Serialize)]
struct FitOutput {
    model: String,
    scenario: String,
    verdict: &'static str,
    message: String,
    params: Vec<FitParamOutput>,
    targets: Vec<FitTargetOutput>,
    iterations: u32,
    evaluations: u32,
    steps: u64,
    wall_time_s: f64,
    /// The time step the fit ran at (with `hr_bpm`: a beat of whole steps); give it to simulate as `--dt`.
    dt_s: f64,
    singular_values: Vec<f64>,
    flat_directions: Vec<Vec<String>>,
    /// Whether the fit used the physiological priors (maximum a posteriori).
    priors: bool,
    /// Parameters whose range or absence kept a target from being met.
    limits: Vec<FitLimitOutput>,
    /// `--set` arguments reproducing the fitted model (with the same `--model`/`--scenario`).
    set_args: Vec<String>,
}

#[derive(Serialize)]
struct FitLimitOutput {
    param: String,
    kind: &'static str,
    targets: Vec<String>,
    direction: &'static str,
    advice: String,
}

#[derive(Serialize)]
struct FitPriorOutput {
    centre: f64,
    /// Spread: of ln p (`log`), or in the parameter's unit (`linear`).
    sd: f64,
    axis: &'static str,
    basis: &'static str,
}

#[derive(Serialize)]
struct FitParamOutput {
    path: String,
    unit: &'static str,
    initial: f64,
    fitted: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    at_bound: Option<&'static str>,
    /// The range it was kept in: plausible (with priors) or allowed.
    range: [f64; 2],
    #[serde(skip_serializing_if = "Option::is_none")]
    prior: Option<FitPriorOutput>,
    /// One SD of uncertainty (first order, from the Jacobian at the optimum).
    #[serde(skip_serializing_if = "Option::is_none")]
    sd: Option<f64>,
    /// Share of its variance each target accounts for (the rest: `prior_share`).
    drivers: Vec<(String, f64)>,
    prior_share: f64,
}

#[derive(Serialize)]
struct FitTargetOutput {
    metric: String,
    target: f64,
    achieved: Option<f64>,
    rel_error: Option<f64>,
    met: bool,
}

fn fit(args: &[String]) -> Result<String, CliError> {
    let (mut model, mut scenario) = (None, None);
    let mut sets: Vec<(String, f64)> = Vec::new();
    let mut targets: Vec<Target> = Vec::new();
    let mut params: Vec<String> = Vec::new();
    let (mut max_iterations, mut max_evaluations) = (None, None);
    let mut priors = Priors::Auto;
    let (mut height_cm, mut weight_kg) = (None, None);
    let pair = |flag: &str, text: &str| -> Result<(String, f64), CliError> {
        let (name, v) = name_value(flag, text)?;
        if !v.is_finite() {
            return Err(usage(format!("{flag} {name}: the value must be finite")));
        }
        Ok((name, v))
    };
    let count = |flag: &str, text: &str| -> Result<u32, CliError> {
        match text.parse::<u32>() {
            Ok(n) if (1..=100_000).contains(&n) => Ok(n),
            _ => Err(usage(format!("{flag} must be a whole number within [1, 100000], got \"{text}\""))),
        }
    };
    let mut flags = Flags::new(args);
    while let Some(flag) = flags.next_flag() {
        let mut value = |what: &str| flags.value(flag, what);
        match flag {
            "--model" => model = Some(value("a model name")?),
            "--scenario" => scenario = Some(value("a scenario name")?),
            "--set" => sets.push(pair("--set", &value("NAME=VALUE")?)?),
            "--target" => {
                let (k, v) = pair("--target", &value("METRIC=VALUE")?)?;
                targets.push(Target::new(k, v));
            }
            "--height-cm" => height_cm = Some(pair("--height-cm", &format!("h={}", value("a height in cm")?))?.1),
            "--weight-kg" => weight_kg = Some(pair("--weight-kg", &format!("w={}", value("a weight in kg")?))?.1),
            "--fit" => params.extend(
                value("a comma-separated parameter list")?
                    .split(',')
                    .map(|p| p.trim().to_string())
                    .filter(|p| !p.is_empty()),
            ),
            "--max-iterations" => max_iterations = Some(count(flag, &value("a number")?)?),
            "--max-evaluations" => max_evaluations = Some(count(flag, &value("a number")?)?),
            "--priors" => {
                priors = match value("on, off or auto")?.as_str() {
                    "on" => Priors::On,
                    "off" => Priors::Off,
                    "auto" => Priors::Auto,
                    other => return Err(usage(format!("--priors must be on, off or auto, got \"{other}\""))),
                }
            }
            other => return Err(usage(format!("unknown option \"{other}\" for fit"))),
        }
    }
    let model = model.ok_or_else(|| usage(format!("fit needs --model ({})", presets::model_names().join("|"))))?;
    let targets = crate::sim::fit::clinical_targets(targets, height_cm, weight_kg).map_err(usage)?;
    if targets.is_empty() {
        return Err(usage("fit needs at least one --target METRIC=VALUE (e.g. --target sbp_mmhg=150)"));
    }
    let scenario = scenario.unwrap_or_else(|| presets::HEALTHY.to_string());
    let netlist = presets::model_with_scenario(&model, Some(&scenario)).map_err(|e| usage(e.to_string()))?;
    let scheme = Scheme::default();
    let mut sim = Simulation::new(netlist, scheme, scheme.default_dt()).map_err(|e| usage(e.to_string()))?;
    for (name, value) in &sets {
        sim.set_param(name, *value).map_err(|e| usage(e.to_string()))?;
    }
    let start = sim.state().clone();
    sim.set_state(start).map_err(|e| usage(e.to_string()))?;
    let mut spec = FitSpec::new(targets);
    spec.params = params;
    spec.priors = priors;
    if let Some(n) = max_iterations {
        spec.max_iterations = n;
    }
    if let Some(n) = max_evaluations {
        spec.max_evaluations = n;
    }
    let began = Instant::now();
    let job = FitJob::new(&sim, spec).map_err(usage)?;
    let result = job.run();
    let wall_time_s = began.elapsed().as_secs_f64();
    let finite = |v: f64| v.is_finite().then_some(v);
    // The --set arguments given (not fitted) come first: together they rebuild the fitted model.
    let fitted: Vec<&str> = result.params.iter().map(|p| p.path.as_str()).collect();
    let mut set_args: Vec<String> =
        sets.iter().filter(|(n, _)| !fitted.contains(&n.as_str())).map(|(n, v)| format!("{n}={v}")).collect();
    set_args.extend(result.set_args());
    let output = FitOutput {
        model,
        scenario,
        verdict: result.verdict.name(),
        message: result.message.clone(),
        params: result
            .params
            .iter()
            .map(|p| FitParamOutput {
                path: p.path.clone(),
                unit: p.unit.symbol(),
                initial: p.initial,
                fitted: p.value,
                at_bound: p.at_bound,
                range: [p.range.0, p.range.1],
                prior: p.prior.as_ref().map(|q| FitPriorOutput {
                    centre: q.centre,
                    sd: q.sd,
                    axis: if q.axis == Axis::Log { "log" } else { "linear" },
                    basis: q.basis,
                }),
                sd: p.sd.filter(|v| v.is_finite()),
                drivers: p.drivers.clone(),
                prior_share: p.prior_share,
            })
            .collect(),
        targets: result
            .targets
            .iter()
            .map(|t| FitTargetOutput {
                metric: t.key.clone(),
                target: t.target,
                achieved: finite(t.achieved),
                rel_error: finite(t.rel_error),
                met: t.met,
            })
            .collect(),
        iterations: result.iterations,
        evaluations: result.evaluations,
        steps: result.steps,
        wall_time_s,
        dt_s: result.dt,
        singular_values: result.singular_values.clone(),
        flat_directions: result.flat_directions.clone(),
        priors: result.priors,
        limits: result
            .limits
            .iter()
            .map(|l| FitLimitOutput {
                param: l.path.clone(),
                kind: l.kind,
                targets: l.targets.clone(),
                direction: if l.direction > 0.0 { "higher" } else { "lower" },
                advice: l.advice.clone(),
            })
            .collect(),
        set_args,
    };
    serde_json::to_string_pretty(&output).map(|s| s + "\n").map_err(|e| CliError { message: e.to_string(), code: 1 })
}

/// `haemolab batch`: parses its options, runs the rows ([`crate::batch`]), writes the CSV.
fn batch(args: &[String]) -> Result<String, CliError> {
    use crate::batch::{
        Batch, GridAxis, Status, default_jobs, grid_rows, read_samples, results_csv, results_table, write_parquet,
    };
    let (mut model, mut scenario, mut samples, mut out, mut jobs) = (None, None, None, None, None);
    let mut max_beats = None;
    let mut axes: Vec<GridAxis> = Vec::new();
    let mut flags = Flags::new(args);
    while let Some(flag) = flags.next_flag() {
        let mut value = |what: &str| flags.value(flag, what);
        match flag {
            "--model" => model = Some(value("a model name")?),
            "--scenario" => scenario = Some(value("a scenario name")?),
            "--samples" => samples = Some(value("a CSV file")?),
            "--grid" => axes.push(GridAxis::parse(&value("NAME=LO:HI:N")?).map_err(usage)?),
            "--out" => out = Some(value("a file name")?),
            "--jobs" => {
                let n: usize = parsed(flag, &value("a number of jobs")?, "a whole number")?;
                crate::batch::check_jobs(n).map_err(usage)?;
                jobs = Some(n);
            }
            "--help" | "-h" => return Ok(HELP.to_string()),
            "--max-beats" => {
                max_beats = Some(parsed(flag, &value("a number of beats")?, "a whole number")?);
            }
            other => return Err(usage(format!("unknown option \"{other}\" for batch"))),
        }
    }
    let model = model.ok_or_else(|| usage(format!("batch needs --model ({})", presets::model_names().join("|"))))?;
    let parquet = match &out {
        None => false,
        Some(path) => {
            let lower = path.to_ascii_lowercase();
            if !lower.ends_with(".csv") && !lower.ends_with(".parquet") {
                return Err(usage(format!("--out \"{path}\": batch writes FILE.csv or FILE.parquet")));
            }
            lower.ends_with(".parquet")
        }
    };
    let (columns, rows) = match (&samples, axes.is_empty()) {
        (Some(_), false) => return Err(usage("give --samples or --grid, not both")),
        (None, true) => return Err(usage("batch needs --samples FILE.csv or at least one --grid NAME=LO:HI:N")),
        (Some(path), true) => {
            let text = std::fs::read_to_string(path).map_err(|e| usage(format!("cannot read \"{path}\": {e}")))?;
            read_samples(&text, path).map_err(usage)?
        }
        (None, false) => (axes.iter().map(|a| a.name.clone()).collect(), grid_rows(&axes).map_err(usage)?),
    };
    let mut batch = Batch::new(&model, scenario.as_deref(), &columns).map_err(usage)?;
    if let Some(n) = max_beats {
        batch = batch.with_max_beats(n).map_err(usage)?;
    }
    // The file is made before the rows run: a path that cannot be written fails now, not after them.
    let cannot_write =
        |path: &str, e: &dyn std::fmt::Display| CliError { message: format!("cannot write \"{path}\": {e}"), code: 1 };
    let file = match &out {
        Some(path) => Some(std::fs::File::create(path).map_err(|e| cannot_write(path, &e))?),
        None => None,
    };
    let jobs = jobs.unwrap_or_else(default_jobs);
    // Drawn only when stderr is a terminal; a few redraws a second.
    let bar = indicatif::ProgressBar::with_draw_target(
        Some(rows.len() as u64),
        indicatif::ProgressDrawTarget::stderr_with_hz(4),
    );
    if let Ok(style) = indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} rows  {per_sec}  eta {eta}") {
        bar.set_style(style);
    }
    let began = Instant::now();
    let results = batch.run(&rows, jobs, &|_| bar.inc(1)).map_err(usage)?;
    let wall = began.elapsed().as_secs_f64();
    bar.finish_and_clear();
    let count = |s: Status| results.iter().filter(|r| r.status == s).count();
    eprintln!(
        "haemolab batch: {} rows in {wall:.2} s ({:.1} rows/s, {jobs} jobs): {} ok, {} not_converged, {} unstable, {} rejected",
        rows.len(),
        rows.len() as f64 / wall.max(1e-9),
        count(Status::Ok),
        count(Status::NotConverged),
        count(Status::Unstable),
        count(Status::Rejected)
    );
    let csv = || results_csv(&columns, &rows, &results).map_err(|e| CliError { message: e, code: 1 });
    match (out, file) {
        (Some(path), Some(file)) => {
            let mut file = std::io::BufWriter::new(file);
            if parquet {
                write_parquet(&results_table(&columns, &rows, &results), &mut file)
                    .map_err(|e| cannot_write(&path, &e))?;
            } else {
                file.write_all(csv()?.as_bytes()).map_err(|e| cannot_write(&path, &e))?;
            }
            file.flush().map_err(|e| cannot_write(&path, &e))?;
            Ok(String::new())
        }
        _ => csv(),
    }
}

/// `steady-states`: every model × scenario settled as the app settles it
/// ([`steady_states::compute`]); a table of the settle's wall time and of
/// restoring the state ([`steady_states::restore`] and the two beats the
/// app then shows) on stdout; `--write` saves the file the app compiles in.
fn steady_states(args: &[String]) -> Result<String, CliError> {
    use crate::sim::steady_states;
    let mut flags = Flags::new(args);
    let mut out: Option<String> = None;
    let mut write = false;
    while let Some(flag) = flags.next_flag() {
        match flag {
            "--write" => write = true,
            "--out" => {
                out = Some(flags.value(flag, "a file name")?);
                write = true;
            }
            other => return Err(usage(format!("steady-states: unknown flag \"{other}\" (use --write or --out FILE)"))),
        }
    }
    let mut table = String::from(
        "model\tscenario\tconverged\tmethod\tbeats\tsettle_ms\trestore_ms\thistory_passes\tfinish_beats\tchange\n",
    );
    let mut failed = Vec::new();
    let mut total = (0.0, 0.0);
    let mut timed = Instant::now();
    let file = steady_states::compute_all(|entry, report| {
        let settle_ms = timed.elapsed().as_secs_f64() * 1e3;
        let started = Instant::now();
        let restored = presets::model_with_scenario(&entry.model, Some(&entry.scenario))
            .map_err(|e| e.to_string())
            .and_then(|n| Simulation::new(n, steady_states::SCHEME, steady_states::DT).map_err(|e| e.to_string()))
            .and_then(|mut sim| {
                let r = steady_states::restore(&mut sim, entry)?;
                sim.run_beats(2).map_err(|e| e.to_string())?;
                Ok((r, sim.last_beat().map_or(f64::NAN, |b| b.periodicity_error)))
            });
        let restore_ms = started.elapsed().as_secs_f64() * 1e3;
        let finish = match &restored {
            Ok((r, change)) => format!("{}\t{}\t{change:.1e}", r.history_passes, r.finish_beats),
            Err(e) => {
                failed.push(format!("{} / {}: {e}", entry.model, entry.scenario));
                "failed".into()
            }
        };
        total = (total.0 + settle_ms, total.1 + restore_ms);
        let _ = writeln!(
            table,
            "{}\t{}\t{}\t{}\t{}\t{settle_ms:.1}\t{restore_ms:.2}\t{finish}",
            entry.model,
            entry.scenario,
            entry.converged,
            report.method.name(),
            report.beats,
        );
        eprint!(".");
        timed = Instant::now();
    })
    .map_err(|e| CliError { message: e, code: 1 })?;
    eprintln!();
    let _ = writeln!(
        table,
        "# {} states: settling all {:.0} ms, restoring all {:.1} ms",
        file.states.len(),
        total.0,
        total.1
    );
    if !failed.is_empty() {
        return Err(CliError { message: format!("a stored state does not restore: {}", failed.join("; ")), code: 1 });
    }
    if write {
        let path = out.unwrap_or_else(|| steady_states::PATH.to_string());
        std::fs::write(&path, steady_states::to_json(&file)).map_err(|e| CliError {
            message: format!("could not write {path}: {e} (run from the repository's root, or give --out)"),
            code: 1,
        })?;
        let _ = writeln!(table, "# written to {path}: rebuild for the app to use them");
    }
    Ok(table)
}

/// `fit-scenarios`: every fitted patient ([`presets::Scenario::fit`]) fitted
/// again from its base model; a table of each fit and of how far the shipped
/// changes are from what it gives; `--write` rewrites the scenario files'
/// changes (`assets/scenarios/NAME.json`, from the repository's root).
fn fit_scenarios(args: &[String]) -> Result<String, CliError> {
    let mut flags = Flags::new(args);
    let mut write = false;
    while let Some(flag) = flags.next_flag() {
        match flag {
            "--write" => write = true,
            other => return Err(usage(format!("fit-scenarios: unknown flag \"{other}\" (use --write)"))),
        }
    }
    let mut table = String::from("scenario\tmodel\titerations\tevaluations\twall_s\tworst_target\tdrift\n");
    let mut failed = Vec::new();
    for mut scenario in presets::scenarios().into_iter().filter(|s| s.fit.is_some()) {
        let started = Instant::now();
        let (result, changes) = match crate::sim::fit::refit_scenario(&scenario) {
            Ok(r) => r,
            Err(e) => {
                failed.push(e);
                continue;
            }
        };
        let worst = result.targets.iter().map(|t| t.rel_error.abs()).fold(0.0, f64::max);
        let drift = crate::sim::fit::changes_drift(&scenario.changes, &changes);
        let model = scenario.fit.as_ref().map_or("", |f| f.model.as_str()).to_string();
        let _ = writeln!(
            table,
            "{}\t{model}\t{}\t{}\t{:.2}\t{worst:.1e}\t{}",
            scenario.name,
            result.iterations,
            result.evaluations,
            started.elapsed().as_secs_f64(),
            drift.map_or_else(|| "changed".to_string(), |d| format!("{d:.1e}")),
        );
        if write {
            scenario.changes = changes;
            let path = format!("assets/scenarios/{}.json", scenario.name);
            let text =
                serde_json::to_string_pretty(&scenario).map_err(|e| CliError { message: e.to_string(), code: 1 })?;
            std::fs::write(&path, text + "\n").map_err(|e| CliError {
                message: format!("could not write {path}: {e} (run from the repository's root)"),
                code: 1,
            })?;
            let _ = writeln!(table, "# written to {path}");
        }
    }
    if !failed.is_empty() {
        return Err(CliError { message: format!("a fitted patient does not fit: {}", failed.join("; ")), code: 1 });
    }
    if write {
        let _ = writeln!(table, "# rebuild, then `haemolab steady-states --write` for the app's opening states");
    }
    Ok(table)
}

/// `haemolab arteries`: list the 1D networks, or run one and print its read-outs as JSON.
fn arteries(args: &[String]) -> Result<String, CliError> {
    use crate::sim::arteries::{self, ArterialTree, BuildOptions, JunctionLaw, NetworkFile, readout};
    let mut flags = Flags::new(args);
    let mut network: Option<String> = None;
    let mut beats: Option<u64> = None;
    let mut options = BuildOptions::default();
    let mut traces: Vec<String> = Vec::new();
    let mut pwv: Vec<(String, String)> = Vec::new();
    let mut lumped = false;
    while let Some(flag) = flags.next_flag() {
        match flag {
            "--lumped" => lumped = true,
            "--beats" => {
                let n: u64 = parsed(flag, &flags.value(flag, "a number of beats")?, "a whole number")?;
                if n == 0 || n > 10_000 {
                    return Err(usage("--beats must be within 1…10000"));
                }
                beats = Some(n);
            }
            "--dx" => {
                let dx: f64 = parsed(flag, &flags.value(flag, "a grid spacing in mm")?, "a number")?;
                if !(dx.is_finite() && (0.1..=50.0).contains(&dx)) {
                    return Err(usage("--dx must be within 0.1…50 mm"));
                }
                options.dx_mm = Some(dx);
            }
            "--stiffness" => {
                let s: f64 = parsed(flag, &flags.value(flag, "a factor on E")?, "a number")?;
                if !(s.is_finite() && (0.1..=10.0).contains(&s)) {
                    return Err(usage("--stiffness must be within 0.1…10"));
                }
                options.stiffness_scale = Some(s);
            }
            "--junction" => {
                options.junction = Some(match flags.value(flag, "total or static")?.as_str() {
                    "total" => JunctionLaw::Total,
                    "static" => JunctionLaw::Static,
                    other => return Err(usage(format!("--junction: \"{other}\" is not total or static"))),
                });
            }
            "--trace" => traces.push(flags.value(flag, "a site name")?),
            "--pwv" => {
                let text = flags.value(flag, "SITE_A:SITE_B")?;
                let (a, b) = text
                    .split_once(':')
                    .ok_or_else(|| usage(format!("--pwv expects SITE_A:SITE_B, got \"{text}\"")))?;
                pwv.push((a.to_string(), b.to_string()));
            }
            other if other.starts_with("--") => return Err(usage(format!("arteries: unknown option {other}"))),
            name if network.is_none() => network = Some(name.to_string()),
            extra => return Err(usage(format!("arteries: unexpected argument \"{extra}\""))),
        }
    }
    let Some(network) = network else {
        let mut out = String::from("1D arterial networks (haemolab arteries NETWORK):\n");
        for name in arteries::networks() {
            let file = arteries::network(name).map_err(|e| CliError { message: e.0, code: 1 })?;
            let _ = writeln!(
                out,
                "  {name:<28} {} vessels; sites: {}",
                file.vessels.len(),
                file.sites.keys().cloned().collect::<Vec<_>>().join(", ")
            );
        }
        out.push_str("Closed loops (haemolab arteries LOOP [--lumped]):\n");
        for name in arteries::closed_loops() {
            let file = arteries::closed_loop(name).map_err(|e| CliError { message: e.0, code: 1 })?;
            let _ = writeln!(out, "  {name:<28} network {}, {} bpm", file.network, file.heart_rate_bpm);
        }
        return Ok(out);
    };
    if arteries::closed_loops().any(|n| n == network) {
        let file = arteries::closed_loop(&network).map_err(|e| usage(e.0))?;
        return closed_loop(&file, &options, beats.unwrap_or(20), lumped, &traces, &pwv);
    }
    if lumped {
        return Err(usage("--lumped needs a closed loop (haemolab arteries lists them)"));
    }
    let file = if network.ends_with(".json") {
        let text = std::fs::read_to_string(&network).map_err(|e| usage(format!("cannot read {network}: {e}")))?;
        NetworkFile::from_json(&text)
    } else {
        arteries::network(&network)
    }
    .map_err(|e| usage(e.0))?;
    let mut tree = ArterialTree::new(&file, &options).map_err(|e| usage(e.0))?;
    for site in traces.iter().chain(pwv.iter().flat_map(|(a, b)| [a, b])) {
        if !file.sites.contains_key(site) {
            return Err(usage(format!(
                "no site \"{site}\" in {} (sites: {})",
                file.name,
                file.sites.keys().cloned().collect::<Vec<_>>().join(", ")
            )));
        }
    }
    let probes: Vec<(String, arteries::Probe)> =
        file.sites.keys().filter_map(|s| Some((s.clone(), tree.site(s)?))).collect();
    let failed = |e: arteries::ArteryError| CliError { message: e.0, code: 1 };
    let started = Instant::now();
    let mut out = serde_json::Map::new();
    out.insert("network".into(), file.name.clone().into());
    out.insert("nodes".into(), tree.node_count().into());
    out.insert("dt_s".into(), tree.dt().into());
    let mut periodic_run = None;
    let (recorded, period) = match tree.period() {
        Some(period) => {
            let beats = beats.unwrap_or(12);
            let run = readout::run_beats(&mut tree, beats, &probes).map_err(failed)?;
            out.insert("beats".into(), beats.into());
            out.insert("periodic_residual_mmhg".into(), json_number(run.residual_mmhg));
            let traces = run.traces.clone();
            periodic_run = Some(run);
            (traces, period)
        }
        None => {
            if beats.is_some() {
                return Err(usage("--beats needs a periodic inflow; this network runs for its duration_s"));
            }
            let duration = file.duration_s.unwrap_or(1.0);
            let n = (duration / tree.dt()).ceil() as u64;
            (readout::record(&mut tree, &probes, n).map_err(failed)?, duration)
        }
    };
    let wall = started.elapsed().as_secs_f64();
    let updates = tree.steps() as f64 * tree.node_count() as f64;
    out.insert("steps".into(), tree.steps().into());
    out.insert("wall_s".into(), json_number(wall));
    out.insert("ns_per_node_update".into(), json_number(wall * 1e9 / updates));
    let mut sites = serde_json::Map::new();
    for tr in &recorded {
        let value = if tree.period().is_some() {
            readout::SiteReadout::of_beat(tr, period).and_then(|r| serde_json::to_value(r).ok())
        } else {
            Some(pulse_readout(tr, tree.initial_pressure()))
        };
        sites.insert(tr.name.clone(), value.unwrap_or(serde_json::Value::Null));
    }
    out.insert("sites".into(), sites.into());
    if tree.period().is_some() && !pwv.is_empty() {
        let mut list = Vec::new();
        for (a, b) in &pwv {
            let find =
                |s: &str| recorded.iter().find(|t| t.name == s).and_then(|t| readout::SiteReadout::of_beat(t, period));
            let v = find(a).zip(find(b)).and_then(|(x, y)| readout::pulse_wave_velocity(&x, &y));
            let theory = periodic_run
                .as_ref()
                .zip(tree.site(a))
                .zip(tree.site(b))
                .and_then(|((run, pa), pb)| readout::wave_speed_pwv(&tree, run, &pa, &pb));
            let number = |x: Option<f64>| x.map_or(serde_json::Value::Null, json_number);
            list.push(
                serde_json::json!({ "from": a, "to": b, "pwv_m_s": number(v), "pwv_wave_speed_m_s": number(theory) }),
            );
        }
        out.insert("pwv".into(), list.into());
    }
    let vessel_c: f64 = (0..tree.vessels().len()).map(|v| tree.vessel_compliance(v)).sum();
    let wk_c: f64 = file
        .vessels
        .iter()
        .filter_map(|v| match v.outlet {
            Some(arteries::network::Outlet::Wk3 { c, .. }) => Some(c),
            _ => None,
        })
        .sum();
    out.insert(
        "lumped".into(),
        serde_json::json!({
            "vessel_compliance_ml_mmhg": json_number(crate::sim::units::compliance_from_si(vessel_c)),
            "windkessel_compliance_ml_mmhg": json_number(wk_c),
            "total_resistance_mmhg_s_ml": file.total_resistance().map_or(serde_json::Value::Null, json_number),
            "expected_mean_pressure_mmhg": file.inflow.mean_ml_s().zip(file.total_resistance()).map_or(serde_json::Value::Null, |(q, r)| json_number(q * r)),
        }),
    );
    if !traces.is_empty() {
        let stride = ((TRACE_INTERVAL_S / tree.dt()).round() as usize).max(1);
        let mut list = Vec::new();
        for name in &traces {
            if let Some(tr) = recorded.iter().find(|t| &t.name == name) {
                let pick = |x: &[f64], f: fn(f64) -> f64| -> Vec<serde_json::Value> {
                    x.iter().step_by(stride).map(|v| json_number(f(*v))).collect()
                };
                list.push(serde_json::json!({
                    "site": name,
                    "t_s": pick(&tr.t, |t| t),
                    "p_mmhg": pick(&tr.p, crate::sim::units::pressure_from_si),
                    "q_ml_s": pick(&tr.q, crate::sim::units::flow_from_si),
                }));
            }
        }
        out.insert("traces".into(), list.into());
    }
    serde_json::to_string_pretty(&serde_json::Value::Object(out))
        .map(|s| s + "\n")
        .map_err(|e| CliError { message: e.to_string(), code: 1 })
}

/// `haemolab arteries LOOP`: run a closed loop `beats` beats and print the last one's
/// read-outs as JSON.
fn closed_loop(
    file: &crate::sim::arteries::ClosedLoopFile,
    options: &crate::sim::arteries::BuildOptions,
    beats: u64,
    lumped: bool,
    traces: &[String],
    pwv: &[(String, String)],
) -> Result<String, CliError> {
    use crate::sim::arteries::{ArterialModel, ClosedLoop, readout};
    use crate::sim::units::{flow_from_si, pressure_from_si};
    let model = if lumped { ArterialModel::Lumped } else { ArterialModel::Tree };
    let mut lp = ClosedLoop::new(file, options, model).map_err(|e| usage(e.0))?;
    let mut pairs: Vec<(String, String)> = pwv.to_vec();
    if pairs.is_empty()
        && let Some(pair) = &file.pwv_sites
    {
        pairs.push(pair.clone());
    }
    let sites = &lp.network().sites;
    for site in traces.iter().chain(pairs.iter().flat_map(|(a, b)| [a, b])) {
        if !sites.contains_key(site) {
            return Err(usage(format!(
                "no site \"{site}\" in {} (sites: {})",
                lp.network().name,
                sites.keys().cloned().collect::<Vec<_>>().join(", ")
            )));
        }
    }
    if lumped && !traces.is_empty() {
        return Err(usage("--trace needs the tree (the lumped reduction has no sites)"));
    }
    let probes = lp.all_sites();
    let started = Instant::now();
    let run = lp.run_beats(beats, &probes).map_err(|e| CliError { message: e.0, code: 1 })?;
    let wall = started.elapsed().as_secs_f64();
    let period = file.period();
    let mut out = serde_json::Map::new();
    out.insert("loop".into(), file.name.clone().into());
    out.insert("network".into(), lp.network().name.clone().into());
    out.insert("arteries".into(), (if lumped { "lumped" } else { "tree" }).into());
    out.insert("nodes".into(), lp.tree().map_or(0, |t| t.node_count()).into());
    out.insert("dt_s".into(), json_number(lp.dt()));
    out.insert("beats".into(), beats.into());
    out.insert("steps".into(), lp.steps().into());
    out.insert("wall_s".into(), json_number(wall));
    out.insert("ms_per_beat".into(), json_number(wall * 1e3 / beats as f64));
    out.insert("periodic_residual_mmhg".into(), json_number(run.residual_mmhg));
    out.insert("max_volume_change_per_beat".into(), json_number(run.max_volume_change()));
    out.insert(
        "last_beat_volume_change".into(),
        run.volume_changes.last().map_or(serde_json::Value::Null, |v| json_number(*v)),
    );
    out.insert("total_volume_ml".into(), json_number(lp.total_volume()));
    let v = lp.volumes();
    out.insert(
        "volumes_ml".into(),
        serde_json::json!({ "lv": json_number(v.lv), "rv": json_number(v.rv), "vc": json_number(v.vc),
            "pa": json_number(v.pa), "pu": json_number(v.pu) }),
    );
    let last = run.last().and_then(|s| serde_json::to_value(s).ok()).unwrap_or(serde_json::Value::Null);
    out.insert("heart".into(), last);
    if let [.., before, last] = run.summaries.as_slice() {
        out.insert(
            "beat_to_beat_change".into(),
            serde_json::json!({
                "cardiac_output_l_min": json_number(last.cardiac_output_l_min - before.cardiac_output_l_min),
                "root_mean_mmhg": json_number(last.root_mean_mmhg - before.root_mean_mmhg),
                "edv_ml": json_number(last.edv_ml - before.edv_ml),
            }),
        );
    }
    if let Some(l) = lp.lumped() {
        out.insert(
            "lumped".into(),
            serde_json::json!({
                "compliance_ml_mmhg": json_number(l.compliance_ml_mmhg),
                "resistance_mmhg_s_ml": json_number(l.resistance_mmhg_s_ml),
            }),
        );
    }
    let mut site_readouts = serde_json::Map::new();
    for (name, _) in &probes {
        let value = run.site(name, period).and_then(|r| serde_json::to_value(r).ok());
        site_readouts.insert(name.clone(), value.unwrap_or(serde_json::Value::Null));
    }
    if !lumped {
        out.insert("sites".into(), site_readouts.into());
        let mut list = Vec::new();
        for (a, b) in &pairs {
            let v =
                run.site(a, period).zip(run.site(b, period)).and_then(|(x, y)| readout::pulse_wave_velocity(&x, &y));
            let theory = lp
                .tree()
                .zip(lp.site(a))
                .zip(lp.site(b))
                .and_then(|((tree, pa), pb)| readout::wave_speed_pwv(tree, &run.sites, &pa, &pb));
            let number = |x: Option<f64>| x.map_or(serde_json::Value::Null, json_number);
            list.push(
                serde_json::json!({ "from": a, "to": b, "pwv_m_s": number(v), "pwv_wave_speed_m_s": number(theory) }),
            );
        }
        out.insert("pwv".into(), list.into());
    }
    let stride = ((TRACE_INTERVAL_S / lp.dt()).round() as usize).max(1);
    let mut list = Vec::new();
    for name in traces {
        if let Some(tr) = run.sites.traces.iter().find(|t| &t.name == name) {
            let pick = |x: &[f64], f: fn(f64) -> f64| -> Vec<serde_json::Value> {
                x.iter().step_by(stride).map(|v| json_number(f(*v))).collect()
            };
            list.push(serde_json::json!({
                "site": name,
                "t_s": pick(&tr.t, |t| t),
                "p_mmhg": pick(&tr.p, pressure_from_si),
                "q_ml_s": pick(&tr.q, flow_from_si),
            }));
        }
    }
    if !list.is_empty() {
        out.insert("traces".into(), list.into());
    }
    serde_json::to_string_pretty(&serde_json::Value::Object(out))
        .map(|s| s + "\n")
        .map_err(|e| CliError { message: e.to_string(), code: 1 })
}

/// A finite number as JSON (non-finite → null).
fn json_number(x: f64) -> serde_json::Value {
    serde_json::Number::from_f64(x).map_or(serde_json::Value::Null, serde_json::Value::Number)
}

/// Read-outs of a single pulse: the peak above the initial pressure, its time, the times
/// the pressure first crosses 5 % and 50 % of that peak, and the peak flow.
fn pulse_readout(tr: &crate::sim::arteries::readout::SiteTrace, p0: f64) -> serde_json::Value {
    use crate::sim::units::{flow_from_si, pressure_from_si};
    let Some((i, &peak)) = tr.p.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)) else {
        return serde_json::Value::Null;
    };
    let crossing = |f: f64| {
        let level = p0 + f * (peak - p0);
        (1..tr.p.len())
            .find(|&k| tr.p[k - 1] < level && tr.p[k] >= level)
            .map(|k| tr.t[k - 1] + (tr.t[k] - tr.t[k - 1]) * (level - tr.p[k - 1]) / (tr.p[k] - tr.p[k - 1]))
    };
    let q_peak = tr.q.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let opt = |x: Option<f64>| x.map_or(serde_json::Value::Null, json_number);
    serde_json::json!({
        "path_mm": json_number(crate::sim::units::length_from_si(tr.probe.path_length)),
        "peak_mmhg": json_number(pressure_from_si(peak)),
        "t_peak_s": json_number(tr.t[i]),
        "t_5_percent_s": opt(crossing(0.05)),
        "t_50_percent_s": opt(crossing(0.5)),
        "q_peak_ml_s": json_number(flow_from_si(q_peak)),
    })
}
