"""The Dask cohort and SALib Sobol examples run, at small size (the figures in docs/guide/python.md are full size)."""

import pathlib
import subprocess
import sys

EXAMPLES = pathlib.Path(__file__).parent / "examples"


def run(script, *args, timeout=600):
    out = subprocess.run(
        [sys.executable, str(EXAMPLES / script), *args], capture_output=True, text=True, timeout=timeout, check=False
    )
    assert out.returncode == 0, f"{script}: {out.stdout}\n{out.stderr}"
    return out.stdout


def test_dask_cohort_runs_every_patient_in_order(tmp_path):
    import pandas as pd

    path = tmp_path / "cohort.csv"
    text = run("cohort_dask.py", "--patients", "120", "--workers", "2", "--partitions", "6", "--out", str(path))
    assert "120 patients of six on 2 Dask workers" in text and "patients/s" in text
    cohort = pd.read_csv(path, index_col="patient")
    assert list(cohort.index) == list(range(120))
    assert (cohort["status"] == "ok").mean() >= 0.95
    # The partitions were batches like any other: a patient equals its own batch of one.
    import haemolab

    row = cohort.iloc[[37]][["heart_rate", "stressed_volume", "lv.ees", "sys.resistance", "ao.compliance"]]
    again = haemolab.batch("six", row, jobs=1)
    assert abs(again["map_mmhg"].iloc[0] - cohort["map_mmhg"].iloc[37]) <= 1e-12 * cohort["map_mmhg"].iloc[37]


def test_sobol_indices_of_sv_map_ef(tmp_path):
    png = tmp_path / "sobol.png"
    text = run("sobol_salib.py", "--n", "16", "--png", str(png))
    assert "224 runs of six" in text and "not ok: 0" in text
    for label in ["SV (sv_ml)", "MAP (map_mmhg)", "EF (ef)"]:
        assert label in text
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # EF does not depend on the stressed volume (six is linear in volume): both indices 0.
    ef = text[text.index("EF (ef)"):]
    line = next(l for l in ef.splitlines() if l.strip().startswith("stressed_volume"))
    s1, st = float(line.split()[2]), float(line.split()[6])
    assert abs(s1) < 0.01 and abs(st) < 0.01, line
