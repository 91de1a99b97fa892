"""A virtual cohort through Dask: `haemolab.batch` mapped over partitions of patients.

Each patient is one parameter set of the `six` model (heart rate, stressed volume,
contractility, systemic resistance, aortic compliance drawn around the healthy values);
the cohort is cut into partitions, and every partition is one `haemolab.batch` call on a
Dask worker. Here the cluster is a `LocalCluster` (one single-threaded worker process
per core); on a multi-node cluster pass its scheduler address (`--scheduler
tcp://host:8786`) and nothing else changes. The workers need the `haemolab` wheel
installed (`pip install haemolab-*.whl`).

    python tests/python/examples/cohort_dask.py --patients 10000 --workers 2
    python tests/python/examples/cohort_dask.py --patients 200 --workers 2 --partitions 4   # CI

Prints the throughput (patients/s) and the cohort's read-outs; `--out FILE.csv` keeps them.
"""

import argparse
import time

import numpy as np
import pandas as pd

import haemolab

MODEL = "six"


def virtual_cohort(n: int, seed: int = 17) -> pd.DataFrame:
    """`n` patients: log-normal spread around the healthy `six` values (clinical units)."""
    rng = np.random.default_rng(seed)
    base = {p["name"]: p["value"] for p in haemolab.models()[MODEL]["parameters"]}
    spread = {"heart_rate": 0.15, "stressed_volume": 0.12, "lv.ees": 0.25, "sys.resistance": 0.2, "ao.compliance": 0.2}
    cohort = {name: base[name] * rng.lognormal(0.0, sigma, n) for name, sigma in spread.items()}
    frame = pd.DataFrame(cohort, index=pd.RangeIndex(n, name="patient"))
    frame["heart_rate"] = frame["heart_rate"].clip(40, 160)
    return frame


def run_partition(part: pd.DataFrame) -> pd.DataFrame:
    # One thread per worker: the cluster supplies the parallelism.
    return haemolab.batch(MODEL, part, jobs=1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--patients", type=int, default=10_000)
    ap.add_argument("--workers", type=int, default=2, help="LocalCluster worker processes (ignored with --scheduler)")
    ap.add_argument("--partitions", type=int, default=None, help="default: 20 per worker")
    ap.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler")
    ap.add_argument("--out", default=None, help="write the cohort's results as CSV")
    args = ap.parse_args()

    from dask.distributed import Client, LocalCluster

    cohort = virtual_cohort(args.patients)
    if args.scheduler:
        client, cluster = Client(args.scheduler), None
    else:
        cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True, dashboard_address=None)
        client = Client(cluster)
    try:
        workers = len(client.scheduler_info()["workers"])
        n_parts = args.partitions or 20 * workers
        parts = np.array_split(np.arange(len(cohort)), n_parts)
        # A warm-up call per worker (imports, first run) outside the timing.
        client.run(lambda: haemolab.batch(MODEL, {"heart_rate": [75.0]}, jobs=1) is not None)
        began = time.perf_counter()
        futures = client.map(run_partition, [cohort.iloc[p] for p in parts if len(p)], pure=False)
        results = pd.concat(client.gather(futures))
        wall = time.perf_counter() - began
    finally:
        client.close()
        if cluster is not None:
            cluster.close()

    assert list(results.index) == list(cohort.index), "partitions came back out of order"
    counts = results["status"].value_counts().to_dict()
    ok = results[results["status"] == "ok"]
    print(f"cohort: {len(results)} patients of {MODEL} on {workers} Dask workers, {n_parts} partitions")
    print(f"wall {wall:.2f} s, {len(results) / wall:.1f} patients/s; status {counts}")
    summary = ok[["sv_ml", "map_mmhg", "ef", "co_l_min"]].describe(percentiles=[0.05, 0.5, 0.95]).T
    print(summary[["mean", "5%", "50%", "95%"]].round(3).to_string())
    if args.out:
        results.to_csv(args.out)
    if counts.get("ok", 0) < 0.95 * len(results):
        raise SystemExit("fewer than 95 % of the patients reached a steady state")


if __name__ == "__main__":
    main()
