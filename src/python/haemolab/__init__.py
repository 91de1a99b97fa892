"""HaemoLab from Python: the lumped-parameter (0D) circulation simulator's core.

The same code, checks and messages as the ``haemolab`` command line, in process:

- :func:`models` — the models, their scenarios and parameters (``haemolab models``);
- :func:`simulate` — one run (``haemolab simulate``): its JSON object as a dict,
  optionally with the trace as numpy arrays;
- :func:`batch` — many parameter sets to the steady state, in parallel on the
  machine's cores (``haemolab batch``): a pandas DataFrame, one row per set, with a
  ``status`` column; a bad row never raises.

Errors are :class:`InputError` (a ``ValueError``: bad model, scenario, parameter,
value; the CLI's exit code 2) and :class:`SimulationError` (a ``RuntimeError``: a
run that failed; exit code 1), with the CLI's messages. Parameters are in the
clinical units ``haemolab models`` lists (mmHg, ml, s, bpm).

Example::

    import haemolab, pandas as pd
    r = haemolab.simulate("six", params={"sys.resistance": 1.5})
    r["metrics"]["map_mmhg"]
    df = haemolab.batch("six", pd.DataFrame({"heart_rate": [60, 80, 100]}))
    df[["heart_rate", "status", "sv_ml", "map_mmhg"]]
"""

from __future__ import annotations

from typing import Any, Dict, Mapping, Optional, Union

import numpy as np
import pandas as pd

from . import _core
from ._core import InputError, SimulationError

__all__ = ["models", "simulate", "batch", "InputError", "SimulationError", "STATUSES", "__version__"]
__version__: str = _core.__version__

#: The values of :func:`batch`'s ``status`` column.
STATUSES = ("ok", "not_converged", "unstable", "rejected")


def _array(data: bytes) -> np.ndarray:
    # Little-endian f64 bytes from the extension; a writable copy-free view.
    return np.frombuffer(bytearray(data), dtype="<f8")


def models() -> Dict[str, Dict[str, Any]]:
    """The models: ``{name: {"description", "scenarios", "parameters"}}``.

    ``scenarios`` is a list of names (``"healthy"`` first); ``parameters`` a list of
    dicts with ``name`` (the path for ``params``/``batch`` columns), ``value``,
    ``unit``, ``min``, ``max``, ``element`` and ``label``.
    """
    return _core.models()


def simulate(
    model: str,
    scenario: Optional[str] = None,
    params: Optional[Mapping[str, float]] = None,
    beats: Optional[int] = None,
    trace: bool = False,
) -> Dict[str, Any]:
    """Runs one simulation, as ``haemolab simulate`` does, and returns its JSON as a dict.

    Args:
        model: a model name (see :func:`models`), e.g. ``"six"``.
        scenario: a scenario of that model (default ``"healthy"``).
        params: parameter path → value in clinical units, applied in order
            (``--set``), e.g. ``{"sys.resistance": 1.5, "heart_rate": 90}``.
        beats: run exactly this many beats from the start; ``None`` (default)
            goes to the periodic steady state (shooting, at most 2000 beats).
        trace: also record the trace (every 1 ms: time, beat, activation, each
            compartment's pressure and volume, each connection's flow) under the
            key ``"trace"``, a dict of name → numpy array (unrounded, unlike the
            CLI's CSV). Without ``beats`` it settles beat by beat, as
            ``--trace`` does.

    Returns:
        The keys of the CLI's JSON: ``model``, ``scenario``, ``scheme``, ``dt_s``,
        ``beats``, ``steps``, ``converged``, ``wall_time_s``, ``total_volume_ml``,
        ``volume_drift_rel``, ``metrics`` (read-outs; ``None`` where undefined),
        ``final`` and ``settle``; plus ``trace`` if asked.

    Raises:
        InputError: unknown model, scenario or parameter, a value out of range.
        SimulationError: the run became unstable or hit a limit.
    """
    if params is not None and not isinstance(params, Mapping):
        raise InputError(f"params must be a mapping of parameter name to value, got {type(params).__name__}")
    result, columns = _core.simulate(model, scenario, dict(params) if params else None, beats, bool(trace))
    if columns is not None:
        result["trace"] = {name: _array(data) for name, data in columns.items()}
    return result


def batch(
    model: str,
    samples: Union[pd.DataFrame, Mapping[str, Any]],
    scenario: Optional[str] = None,
    jobs: Optional[int] = None,
    max_beats: Optional[int] = None,
) -> pd.DataFrame:
    """Runs every row of ``samples`` to the steady state, in parallel, as ``haemolab batch``.

    Args:
        model: a model name, e.g. ``"six"``.
        samples: one column per parameter path (values in clinical units), one row
            per parameter set; a DataFrame or anything ``pandas.DataFrame`` takes.
            A NaN is a missing value: that row is rejected.
        scenario: applied to every row (default ``"healthy"``).
        jobs: threads (default: every core). Results do not depend on it. Under
            Dask give 1 per single-threaded worker.
        max_beats: bound each row's settle to this many beats (``--max-beats``;
            default 2000, as :func:`simulate`): a row that needs more comes back
            ``not_converged`` with the read-outs of its last beat. Not for a
            model with a baroreflex (its settle has its own limits).

    Returns:
        A DataFrame with the index of ``samples``: its columns, then ``status``
        (``ok``, ``not_converged``, ``unstable``, ``rejected``), ``reason`` (empty
        when ok; else the CLI's message), ``settle_beats``, ``residual`` and the
        steady-state read-outs (``sv_ml``, ``ef``, ``map_mmhg``, … as in
        ``simulate``'s ``metrics``; NaN where undefined or the row did not run).
        Row ``i`` equals ``simulate(model, scenario, params=dict(samples.iloc[i]))["metrics"]``.

    Raises:
        InputError: unknown model, scenario or column name, a column that is not
            numeric, a bad ``jobs`` or ``max_beats``. A bad row never raises.
    """
    frame = samples if isinstance(samples, pd.DataFrame) else pd.DataFrame(samples)
    columns = [str(c) for c in frame.columns]
    try:
        values = frame.to_numpy(dtype=np.float64, na_value=np.nan)
    except (TypeError, ValueError) as e:
        raise InputError(f"samples: every column must hold numbers (parameter values): {e}") from None
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1):
        raise InputError(f"jobs must be a whole number within [1, 1024], got {jobs!r}")
    if max_beats is not None and (isinstance(max_beats, bool) or not isinstance(max_beats, int) or max_beats < 1):
        raise InputError(f"max_beats must be a whole number within [1, 2000], got {max_beats!r}")
    out, keys = _core.batch(model, columns, values.tolist(), scenario, jobs, max_beats)
    index = frame.index
    data: Dict[str, Any] = {c: frame[c].to_numpy(dtype=np.float64, na_value=np.nan) for c in frame.columns}
    data["status"] = pd.Series(out["status"], index=index, dtype=object)
    data["reason"] = pd.Series(out["reason"], index=index, dtype=object)
    data["settle_beats"] = pd.array(out["settle_beats"], dtype="Int64")
    data["residual"] = _array(out["residual"])
    for key in keys:
        data[key] = _array(out[key])
    return pd.DataFrame(data, index=index)
