//! `haemolab._core`: the Rust half of the `haemolab` Python package.
//!
//! Thin bindings over the CLI's own functions, so a Python call runs the same
//! code, with the same checks and messages, as the command line:
//! [`haemolab::cli::simulate_in_memory`] (`haemolab simulate`) and
//! [`haemolab::batch::Batch`] (`haemolab batch`). The runs release the GIL.
//! Arrays cross as little-endian `f64` bytes (the Python side wraps them
//! in numpy arrays without a copy per element). The typed, documented API
//! is `haemolab/__init__.py`.

use haemolab::batch::{Batch, RowResult, Status, default_jobs, metric_keys};
use haemolab::cli::{CliError, simulate_in_memory};
use haemolab::sim::{Network, presets};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyList};
use serde_json::Value;

pyo3::create_exception!(
    haemolab,
    InputError,
    PyValueError,
    "A bad model, scenario, parameter or option (the CLI's exit code 2); the message is the CLI's."
);
pyo3::create_exception!(
    haemolab,
    SimulationError,
    PyRuntimeError,
    "A run that failed (unstable, over a limit; the CLI's exit code 1); the message is the CLI's."
);

fn cli_error(e: CliError) -> PyErr {
    if e.code == 2 { InputError::new_err(e.message) } else { SimulationError::new_err(e.message) }
}

/// A JSON value as Python objects (`null` → `None`, objects → dicts).
fn to_py<'py>(py: Python<'py>, value: &Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match value {
        Value::Null => py.None().into_bound(py),
        Value::Bool(b) => b.into_pyobject(py)?.to_owned().into_any(),
        Value::Number(n) => match (n.as_i64(), n.as_u64()) {
            (Some(i), _) => i.into_pyobject(py)?.into_any(),
            (None, Some(u)) => u.into_pyobject(py)?.into_any(),
            _ => n.as_f64().unwrap_or(f64::NAN).into_pyobject(py)?.into_any(),
        },
        Value::String(s) => s.into_pyobject(py)?.into_any(),
        Value::Array(items) => {
            let list = PyList::empty(py);
            for item in items {
                list.append(to_py(py, item)?)?;
            }
            list.into_any()
        }
        Value::Object(map) => {
            let dict = PyDict::new(py);
            for (k, v) in map {
                dict.set_item(k, to_py(py, v)?)?;
            }
            dict.into_any()
        }
    })
}

/// `f64`s as little-endian bytes (numpy: `frombuffer(b, "<f8")`).
fn f64_bytes<'py>(py: Python<'py>, values: impl IntoIterator<Item = f64>) -> Bound<'py, PyBytes> {
    let bytes: Vec<u8> = values.into_iter().flat_map(f64::to_le_bytes).collect();
    PyBytes::new(py, &bytes)
}

/// The models: name → {description, scenarios, parameters}. Built as Python objects
/// directly: a JSON value would lose the `inf` of a competent valve's backflow factor.
#[pyfunction]
fn models(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let out = PyDict::new(py);
    for name in presets::model_names() {
        let netlist = presets::model(name).map_err(|e| InputError::new_err(e.to_string()))?;
        let description = netlist.description.clone();
        let network = Network::new(netlist).map_err(|e| InputError::new_err(e.to_string()))?;
        let mut scenarios = vec![presets::HEALTHY.to_string()];
        scenarios.extend(presets::scenarios_for(name).into_iter().map(|s| s.name));
        let params = PyList::empty(py);
        for p in network.params() {
            let d = PyDict::new(py);
            d.set_item("name", &p.path)?;
            d.set_item("value", p.value)?;
            d.set_item("unit", p.unit.symbol())?;
            d.set_item("min", p.min)?;
            d.set_item("max", p.max)?;
            d.set_item("element", &p.element)?;
            d.set_item("label", p.label)?;
            params.append(d)?;
        }
        let model = PyDict::new(py);
        model.set_item("description", description)?;
        model.set_item("scenarios", scenarios)?;
        model.set_item("parameters", params)?;
        out.set_item(name, model)?;
    }
    Ok(out)
}

/// `haemolab simulate` with these options: (its JSON object as a dict,
/// the trace as name → f64 bytes or None).
#[pyfunction]
#[pyo3(signature = (model, scenario=None, params=None, beats=None, trace=false))]
fn simulate<'py>(
    py: Python<'py>,
    model: &str,
    scenario: Option<&str>,
    params: Option<&Bound<'py, PyDict>>,
    beats: Option<i64>,
    trace: bool,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    let mut args: Vec<String> = vec!["--model".into(), model.into()];
    if let Some(s) = scenario {
        args.extend(["--scenario".into(), s.into()]);
    }
    for (name, value) in params.into_iter().flat_map(|d| d.iter()) {
        let name: String =
            name.extract().map_err(|_| InputError::new_err(format!("parameter names must be strings, got {name}")))?;
        let value: f64 =
            value.extract().map_err(|_| InputError::new_err(format!("--set {name}: \"{value}\" is not a number")))?;
        // Display of an f64 reads back to the same f64 (and `inf`, `NaN` as such).
        args.extend(["--set".into(), format!("{name}={value}")]);
    }
    if let Some(n) = beats {
        args.extend(["--beats".into(), n.to_string()]);
    }
    let result = py.detach(move || simulate_in_memory(&args, trace)).map_err(cli_error)?;
    let json = to_py(py, &result.json)?;
    let columns = match result.trace {
        Some(t) => {
            let dict = PyDict::new(py);
            for (name, column) in t.names.iter().zip(t.columns) {
                dict.set_item(name, f64_bytes(py, column))?;
            }
            dict.into_any()
        }
        None => py.None().into_bound(py),
    };
    Ok((json, columns))
}

/// `haemolab batch` on `rows` (one list of values per row, in the order of
/// `columns`): a dict of output columns (`status`, `reason` as lists;
/// `settle_beats` as a list of int or None; `residual` and every metric as f64 bytes, NaN
/// where missing) and the list of metric keys in order. `max_beats` bounds each
/// row's settle (`--max-beats`).
#[pyfunction]
#[pyo3(signature = (model, columns, rows, scenario=None, jobs=None, max_beats=None))]
fn batch<'py>(
    py: Python<'py>,
    model: &str,
    columns: Vec<String>,
    rows: Vec<Vec<f64>>,
    scenario: Option<&str>,
    jobs: Option<usize>,
    max_beats: Option<u64>,
) -> PyResult<(Bound<'py, PyDict>, Vec<String>)> {
    let mut batch = Batch::new(model, scenario, &columns).map_err(InputError::new_err)?;
    if let Some(n) = max_beats {
        batch = batch.with_max_beats(n).map_err(|e| InputError::new_err(e.replace("--max-beats", "max_beats")))?;
    }
    let jobs = jobs.unwrap_or_else(default_jobs);
    let results: Vec<RowResult> =
        py.detach(|| batch.run(&rows, jobs, &|_| {})).map_err(|e| InputError::new_err(e.replace("--jobs", "jobs")))?;
    let keys = metric_keys(&results);
    let out = PyDict::new(py);
    out.set_item("status", results.iter().map(|r| r.status.name()).collect::<Vec<_>>())?;
    out.set_item("reason", results.iter().map(|r| r.reason.as_str()).collect::<Vec<_>>())?;
    let beats: Vec<Option<u64>> =
        results.iter().map(|r| matches!(r.status, Status::Ok | Status::NotConverged).then_some(r.beats)).collect();
    out.set_item("settle_beats", beats)?;
    out.set_item("residual", f64_bytes(py, results.iter().map(|r| r.residual)))?;
    for key in &keys {
        let column = results.iter().map(|r| r.metrics.get(key).copied().flatten().unwrap_or(f64::NAN));
        out.set_item(key, f64_bytes(py, column))?;
    }
    Ok((out, keys))
}

/// For `tests/python/bench_overhead.py`: the wall times \[s\] of `calls` runs of
/// `simulate_in_memory` for `model` (healthy, to the steady state) called from Rust,
/// the same work as `simulate(model)` without Python around it.
#[pyfunction]
fn _bench_simulate_in_rust(py: Python<'_>, model: &str, calls: usize) -> PyResult<Vec<f64>> {
    let args: Vec<String> = vec!["--model".into(), model.into()];
    py.detach(|| {
        (0..calls)
            .map(|_| {
                let began = std::time::Instant::now();
                let result = simulate_in_memory(&args, false);
                let elapsed = began.elapsed().as_secs_f64();
                result.map(|r| std::hint::black_box(r).json.is_object()).map(|_| elapsed)
            })
            .collect::<Result<Vec<f64>, CliError>>()
    })
    .map_err(cli_error)
}

/// The extension module.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(models, m)?)?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(batch, m)?)?;
    m.add_function(wrap_pyfunction!(_bench_simulate_in_rust, m)?)?;
    m.add("InputError", m.py().get_type::<InputError>())?;
    m.add("SimulationError", m.py().get_type::<SimulationError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
