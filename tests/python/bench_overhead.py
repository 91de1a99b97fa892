"""Python call overhead of `haemolab.simulate` on `six` (the figure in docs/performance.md; not a test).

    python tests/python/bench_overhead.py [--calls 400] [--model six]

A call of `haemolab.simulate(model)` against the same function (`cli::simulate_in_memory`:
model built from its JSON, settle to the steady state, analysed beat, output) called from
Rust in the same library (`_core._bench_simulate_in_rust`); the difference is what Python
adds (arguments, GIL release, turning ≈ 250 numbers into Python objects, the wrapper).
Both are timed in CPU time of the calling thread (the run happens on it), which the load
of other processes on this shared machine barely moves, unlike wall time; calls are
interleaved and the medians taken after a warm-up. Also printed: the JSON's
`wall_time_s` (settle and analysed beat only, as the CLI reports it).
"""

import argparse
import statistics
import time

import haemolab
from haemolab import _core


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--calls", type=int, default=400)
    ap.add_argument("--model", default="six")
    args = ap.parse_args()
    for _ in range(10):
        haemolab.simulate(args.model)
        _core._bench_simulate_in_rust(args.model, 1)
    py, rust, run = [], [], []
    clock = time.thread_time_ns
    for _ in range(args.calls):
        t0 = clock()
        r = haemolab.simulate(args.model)
        t1 = clock()
        _core._bench_simulate_in_rust(args.model, 1)
        t2 = clock()
        py.append((t1 - t0) * 1e-9)
        rust.append((t2 - t1) * 1e-9)
        run.append(r["wall_time_s"])
    p, q, w = statistics.median(py), statistics.median(rust), statistics.median(run)
    print(f"{args.model}: {args.calls} calls, CPU time per call: Python {p * 1e3:.3f} ms, same call from Rust {q * 1e3:.3f} ms")
    print(f"Python overhead per call: {(p - q) * 1e6:.1f} µs = {(p - q) / q * 100:.2f} % of the call in Rust")
    print(f"(the run itself, wall_time_s: median {w * 1e3:.3f} ms)")


if __name__ == "__main__":
    main()
