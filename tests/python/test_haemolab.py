"""The `haemolab` Python package against the command line it wraps.

Run by `.ci/python` (after building and installing the wheel) with HAEMOLAB_BIN set to
the CLI binary: `HAEMOLAB_BIN=target/release/haemolab python -m pytest tests/python`.
"""

import io
import json
import math
import os
import shutil
import subprocess

import numpy as np
import pandas as pd
import pytest

import haemolab

BIN = os.environ.get("HAEMOLAB_BIN") or shutil.which("haemolab")


def cli(*args):
    if not BIN:
        pytest.skip("set HAEMOLAB_BIN to the haemolab CLI binary")
    return subprocess.run([BIN, *args], capture_output=True, text=True, check=False)


def cli_json(*args):
    out = cli(*args)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def cli_error(*args):
    out = cli(*args)
    assert out.returncode != 0 and out.stdout == ""
    prefix = "haemolab: error: "
    assert out.stderr.startswith(prefix), out.stderr
    return out.returncode, out.stderr[len(prefix):].strip()


def assert_same(py, js, path="", rel=1e-12):
    """Equal, numbers to `rel` (relative); `wall_time_s` (a clock) is skipped."""
    if isinstance(js, dict):
        assert isinstance(py, dict) and set(py) == set(js), f"{path}: keys {set(py) ^ set(js)}"
        for k in js:
            if k != "wall_time_s":
                assert_same(py[k], js[k], f"{path}.{k}", rel)
    elif isinstance(js, list):
        assert len(py) == len(js), path
        for i, (a, b) in enumerate(zip(py, js)):
            assert_same(a, b, f"{path}[{i}]", rel)
    elif isinstance(js, float) or isinstance(py, float):
        assert abs(py - js) <= rel * max(1.0, abs(js)), f"{path}: python {py!r}, cli {js!r}"
    else:
        assert py == js, f"{path}: python {py!r}, cli {js!r}"


CASES = [
    ("six", None, {}, None),
    ("six", "hypertension", {"sys.resistance": 1.4, "heart_rate": 72.5}, None),
    ("three", "aortic-stenosis", {"lv.ees": 0.9}, None),
    ("three", None, {}, 7),
    ("single-active", None, {}, None),
]


@pytest.mark.parametrize("model,scenario,params,beats", CASES)
def test_simulate_equals_the_cli_json(model, scenario, params, beats):
    args = ["simulate", "--model", model]
    if scenario:
        args += ["--scenario", scenario]
    for k, v in params.items():
        args += ["--set", f"{k}={v!r}"]
    if beats:
        args += ["--beats", str(beats)]
    js = cli_json(*args)
    py = haemolab.simulate(model, scenario=scenario, params=params, beats=beats)
    assert len(py["metrics"]) > 20
    assert py["converged"] is js["converged"]
    # Not exact: the CLI here is the debug build, the wheel the release build, and the two
    # differ in the last bits (≈ 1e-15 relative) after thousands of steps.
    assert_same(py, js)


def test_trace_is_the_cli_trace_unrounded(tmp_path):
    path = tmp_path / "trace.csv"
    cli_json("simulate", "--model", "three", "--beats", "2", "--trace", str(path))
    csv = pd.read_csv(path)
    py = haemolab.simulate("three", beats=2, trace=True)
    trace = py["trace"]
    assert list(trace) == list(csv.columns)
    for name, column in trace.items():
        assert isinstance(column, np.ndarray) and column.dtype == np.float64
        assert len(column) == len(csv) > 1000
        # The CSV has 6 decimals.
        np.testing.assert_allclose(column, csv[name].to_numpy(), rtol=0, atol=5.1e-7, err_msg=name)
    assert haemolab.simulate("three", beats=2)["metrics"] == py["metrics"]
    assert "trace" not in haemolab.simulate("three", beats=2)


@pytest.mark.parametrize(
    "kwargs,cli_args,error",
    [
        ({"model": "nope"}, ["--model", "nope"], haemolab.InputError),
        ({"model": "six", "scenario": "nope"}, ["--model", "six", "--scenario", "nope"], haemolab.InputError),
        ({"model": "six", "params": {"heart_rate": 1000}}, ["--model", "six", "--set", "heart_rate=1000"], haemolab.InputError),
        ({"model": "six", "params": {"no.such": 1}}, ["--model", "six", "--set", "no.such=1"], haemolab.InputError),
        ({"model": "six", "beats": 0}, ["--model", "six", "--beats", "0"], haemolab.InputError),
        (
            {"model": "six", "params": {"av.resistance": 0.0001, "lv.ees": 1000, "ao.compliance": 0.01}},
            ["--model", "six", "--set", "av.resistance=0.0001", "--set", "lv.ees=1000", "--set", "ao.compliance=0.01"],
            haemolab.SimulationError,
        ),
    ],
)
def test_errors_are_exceptions_with_the_cli_messages(kwargs, cli_args, error):
    code, message = cli_error("simulate", *cli_args)
    assert code == (2 if error is haemolab.InputError else 1)
    with pytest.raises(error) as info:
        haemolab.simulate(**kwargs)
    assert str(info.value) == message
    assert isinstance(info.value, ValueError if error is haemolab.InputError else RuntimeError)


def test_models_lists_what_the_cli_lists():
    models = haemolab.models()
    assert {"six", "three", "smith", "ursino"} <= set(models)
    six = models["six"]
    assert six["scenarios"][0] == "healthy" and "hypertension" in six["scenarios"]
    names = [p["name"] for p in six["parameters"]]
    text = cli("models").stdout
    for p in six["parameters"]:
        assert p["min"] <= p["value"] <= p["max"] or (p["value"] == math.inf and "backflow" in p["name"]), p
        assert f"    {p['name']} " in text
    assert "sys.resistance" in names and "heart_rate" in names


def samples():
    return pd.DataFrame(
        {
            "heart_rate": [60.0, 75.0, 90.0, 110.0],
            "sys.resistance": [1.0, 1.3, 1.6, 0.9],
            "lv.ees": [0.6, 0.75, 1.0, 1.4],
        },
        index=pd.Index([10, 11, 12, 13], name="patient"),
    )


def test_batch_rows_equal_simulate_of_each_row():
    frame = samples()
    out = haemolab.batch("six", frame, jobs=2)
    assert list(out.index) == list(frame.index)
    assert list(out.columns[:5]) == ["heart_rate", "sys.resistance", "lv.ees", "status", "reason"]
    assert (out["status"] == "ok").all() and (out["reason"] == "").all()
    pd.testing.assert_frame_equal(out[frame.columns], frame)
    for patient, row in frame.iterrows():
        single = haemolab.simulate("six", params=row.to_dict())
        assert out.loc[patient, "settle_beats"] == single["settle"]["beats"]
        for key, value in single["metrics"].items():
            got = out.loc[patient, key]
            if value is None:
                assert math.isnan(got), key
            else:
                assert got == value, f"{patient} {key}: batch {got}, simulate {value}"


def test_batch_equals_the_cli_batch(tmp_path):
    path = tmp_path / "samples.csv"
    samples().to_csv(path, index=False)
    cli_out = cli("batch", "--model", "six", "--samples", str(path), "--jobs", "1")
    assert cli_out.returncode == 0, cli_out.stderr
    cli_frame = pd.read_csv(io.StringIO(cli_out.stdout))
    py = haemolab.batch("six", samples(), jobs=1).reset_index(drop=True)
    for key in ["sv_ml", "ef", "map_mmhg", "edv_ml", "pawp_mmhg"]:
        np.testing.assert_allclose(py[key].to_numpy(), cli_frame[key].to_numpy(), rtol=1e-12, err_msg=key)
    np.testing.assert_allclose(py["residual"].to_numpy(), cli_frame["residual"].to_numpy(), rtol=0, atol=1e-9)
    assert list(py["settle_beats"]) == list(cli_frame["settle_beats"])
    assert list(py["status"]) == list(cli_frame["status"])


def test_bad_rows_come_back_with_a_status_and_never_raise():
    frame = pd.DataFrame(
        {
            "heart_rate": [80.0, 1000.0, 80.0, 80.0, 70.0],
            "av.resistance": [0.02, 0.02, np.nan, 0.0001, 0.03],
            "lv.ees": [0.75, 0.75, 0.75, 1000.0, 0.9],
            "ao.compliance": [1.36, 1.36, 1.36, 0.01, 1.2],
        }
    )
    out = haemolab.batch("six", frame, jobs=2)
    assert list(out["status"]) == ["ok", "rejected", "rejected", "unstable", "ok"]
    assert out.loc[1, "reason"] == 'parameter "heart_rate": Heart rate must be within [10, 300] bpm, got 1000'
    assert "no value" in out.loc[2, "reason"]
    assert out.loc[3, "reason"].startswith("the simulation became unstable")
    assert out.loc[[1, 2, 3], "sv_ml"].isna().all() and out.loc[[1, 2, 3], "settle_beats"].isna().all()
    assert out.loc[[0, 4], "sv_ml"].between(40, 120).all()
    single = haemolab.simulate("six", params=frame.loc[4].to_dict())
    assert out.loc[4, "map_mmhg"] == single["metrics"]["map_mmhg"]
    one = haemolab.batch("six", frame, jobs=1)
    pd.testing.assert_frame_equal(one, out)


def test_a_row_over_its_beat_limit_is_not_converged_and_the_others_run():
    # At 180 bpm the settle finishes beat by beat (28 beats); at 60 and 120 bpm shooting
    # converges in 15–16 (as tests/batch.rs).
    frame = pd.DataFrame({"heart_rate": [60.0, 120.0, 180.0]})
    out = haemolab.batch("six", frame, jobs=2, max_beats=20)
    assert list(out["status"]) == ["ok", "ok", "not_converged"]
    slow = out.loc[2]
    assert slow["reason"].startswith("no steady state within the limit of 20 beats (20 run, residual "), slow["reason"]
    assert slow["settle_beats"] == 20 and 1e-6 < slow["residual"] < 1e-3
    free = haemolab.batch("six", frame, jobs=2)
    assert free.loc[2, "status"] == "ok" and free.loc[2, "settle_beats"] > 20
    # The read-outs are of the last beat run: there, and near the steady state's.
    assert round(slow["hr_bpm"]) == 180
    assert abs(slow["sv_ml"] - free.loc[2, "sv_ml"]) < 1e-3 * free.loc[2, "sv_ml"]
    pd.testing.assert_frame_equal(out.loc[[0, 1]], free.loc[[0, 1]])
    with pytest.raises(haemolab.InputError, match=r"max_beats must be within \[1, 2000\], got 2001"):
        haemolab.batch("six", frame, max_beats=2001)
    with pytest.raises(haemolab.InputError, match="ursino has a baroreflex"):
        haemolab.batch("ursino", {"heart_rate": [70.0]}, max_beats=50)


def test_the_cli_parquet_reads_back_as_the_batch_frame(tmp_path):
    mixed = pd.DataFrame(
        {
            "heart_rate": [80.0, 1000.0, 80.0, 80.0, 70.0],
            "av.resistance": [0.02, 0.02, np.nan, 0.0001, 0.03],
            "lv.ees": [0.75, 0.75, 0.75, 1000.0, 0.9],
            "ao.compliance": [1.36, 1.36, 1.36, 0.01, 1.2],
        }
    )
    cases = [(mixed, None), (pd.DataFrame({"heart_rate": [60.0, 120.0, 180.0]}), 20)]
    for i, (frame, max_beats) in enumerate(cases):
        samples_csv, out = tmp_path / f"samples{i}.csv", tmp_path / f"out{i}.parquet"
        frame.to_csv(samples_csv, index=False)
        args = ["batch", "--model", "six", "--samples", str(samples_csv), "--jobs", "2", "--out", str(out)]
        done = cli(*args, *(["--max-beats", str(max_beats)] if max_beats else []))
        assert done.returncode == 0 and done.stdout == "", done.stderr
        got = pd.read_parquet(out)
        py = haemolab.batch("six", frame, jobs=1, max_beats=max_beats)
        assert list(got["row"]) == list(range(len(frame)))
        assert list(got.columns) == ["row", *py.columns]
        assert len(set(py["status"])) > 1, "a mix of statuses"
        for c in py.columns:
            if c in ("status", "reason"):
                assert list(got[c]) == list(py[c]), c
            elif c == "settle_beats":
                assert got[c].astype("Int64").equals(py[c]), c
            else:
                # NaN (missing: a null in the file) in the same places; the parameters exactly, the
                # read-outs as test_batch_equals_the_cli_batch (the CLI here is the debug build, the
                # wheel the release one; tests/batch.rs checks the file against the CSV bit for bit).
                a, b = got[c].to_numpy(np.float64), py[c].to_numpy(np.float64)
                np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg=c)
                if c in frame.columns:
                    np.testing.assert_array_equal(a, b, err_msg=c)
                elif c == "residual":
                    np.testing.assert_allclose(a, b, rtol=0, atol=1e-9, err_msg=c)
                else:
                    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12, err_msg=c)


@pytest.mark.parametrize(
    "model,frame,message",
    [
        ("nope", pd.DataFrame({"heart_rate": [70.0]}), "nope"),
        ("six", pd.DataFrame({"no.such": [1.0]}), 'parameter "no.such"'),
        ("six", pd.DataFrame({"heart_rate": ["fast"]}), "must hold numbers"),
    ],
)
def test_batch_errors_that_concern_every_row_raise(model, frame, message):
    with pytest.raises(haemolab.InputError, match=message):
        haemolab.batch(model, frame)


def test_batch_takes_a_dict_of_columns_and_a_scenario():
    out = haemolab.batch("three", {"lv.ees": [0.6, 0.9]}, scenario="hypertension")
    single = haemolab.simulate("three", "hypertension", {"lv.ees": 0.9})
    assert out.loc[1, "sbp_mmhg"] == single["metrics"]["sbp_mmhg"]


def test_ef_does_not_depend_on_the_stressed_volume_of_six():
    # A known answer: `six` is linear in volume (unstressed volumes and V0 all 0, ideal
    # valves), so scaling the blood volume scales every volume and pressure: EF stays, SV and
    # MAP scale with it.
    out = haemolab.batch("six", pd.DataFrame({"stressed_volume": [1000.0, 1500.0, 2250.0]}))
    assert (out["status"] == "ok").all()
    np.testing.assert_allclose(out["ef"], out["ef"].iloc[1], rtol=1e-6)
    np.testing.assert_allclose(out["sv_ml"] / out["stressed_volume"], out["sv_ml"].iloc[1] / 1500.0, rtol=1e-6)
    np.testing.assert_allclose(out["map_mmhg"] / out["stressed_volume"], out["map_mmhg"].iloc[1] / 1500.0, rtol=1e-6)
