"""Type stubs of the Rust extension ``haemolab._core`` (use the documented wrappers in ``haemolab``)."""

from typing import Any, Dict, List, Optional, Tuple

__version__: str

class InputError(ValueError):
    """A bad model, scenario, parameter or option (the CLI's exit code 2); the message is the CLI's."""

class SimulationError(RuntimeError):
    """A run that failed (unstable, over a limit; the CLI's exit code 1); the message is the CLI's."""

def models() -> Dict[str, Dict[str, Any]]:
    """The models: name → {description, scenarios, parameters}."""

def simulate(
    model: str,
    scenario: Optional[str] = None,
    params: Optional[Dict[str, float]] = None,
    beats: Optional[int] = None,
    trace: bool = False,
) -> Tuple[Dict[str, Any], Optional[Dict[str, bytes]]]:
    """`haemolab simulate`: (its JSON as a dict, the trace as name → little-endian f64 bytes, or None)."""

def batch(
    model: str,
    columns: List[str],
    rows: List[List[float]],
    scenario: Optional[str] = None,
    jobs: Optional[int] = None,
    max_beats: Optional[int] = None,
) -> Tuple[Dict[str, Any], List[str]]:
    """`haemolab batch`: (output columns: status/reason/settle_beats lists, residual and metrics as f64 bytes; metric keys)."""

def _bench_simulate_in_rust(model: str, calls: int) -> List[float]:
    """Wall times [s] of `calls` runs of the same `simulate(model)` called from Rust (bench_overhead.py)."""
