"""Sobol sensitivity of stroke volume, mean arterial pressure and ejection fraction on `six`.

SALib draws a Saltelli/Sobol' design over six parameters (±30 % around the healthy
values, heart rate 60–100 bpm), `haemolab.batch` runs every design point to the steady
state in parallel, and SALib estimates the first-order (S1) and total (ST) indices.

    python tests/python/examples/sobol_salib.py --n 512 --png assets/sobol-six.png   # the figure in docs/guide/python.md
    python tests/python/examples/sobol_salib.py --n 16                              # CI

Design size: n × (2·6 + 2) runs (second-order terms included).
"""

import argparse
import time

import numpy as np

import haemolab

MODEL = "six"
OUTPUTS = {"sv_ml": "SV", "map_mmhg": "MAP", "ef": "EF"}
VARIED = ["heart_rate", "stressed_volume", "lv.ees", "lv.eed", "sys.resistance", "ao.compliance"]


def problem() -> dict:
    base = {p["name"]: p["value"] for p in haemolab.models()[MODEL]["parameters"]}
    bounds = [[60.0, 100.0] if n == "heart_rate" else [0.7 * base[n], 1.3 * base[n]] for n in VARIED]
    return {"num_vars": len(VARIED), "names": VARIED, "bounds": bounds}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=512, help="base samples (a power of 2)")
    ap.add_argument("--jobs", type=int, default=None)
    ap.add_argument("--png", default=None, help="write the bar chart of S1 and ST")
    args = ap.parse_args()

    import pandas as pd
    from SALib.analyze import sobol as sobol_analyze
    from SALib.sample import sobol as sobol_sample

    spec = problem()
    design = sobol_sample.sample(spec, args.n, calc_second_order=True, seed=17)
    samples = pd.DataFrame(design, columns=VARIED)
    began = time.perf_counter()
    out = haemolab.batch(MODEL, samples, jobs=args.jobs)
    wall = time.perf_counter() - began
    bad = out[out["status"] != "ok"]
    print(f"{len(out)} runs of {MODEL} in {wall:.2f} s ({len(out) / wall:.1f} runs/s); not ok: {len(bad)}")
    if len(bad):
        raise SystemExit(f"every design point must reach a steady state:\n{bad[['status', 'reason']].head()}")

    indices = {}
    for key, label in OUTPUTS.items():
        si = sobol_analyze.analyze(spec, out[key].to_numpy(), calc_second_order=True, seed=17)
        indices[label] = si
        print(f"\n{label} ({key}): mean {out[key].mean():.3f}, sd {out[key].std():.3f}")
        for i, name in enumerate(VARIED):
            print(f"  {name:<18} S1 {si['S1'][i]:6.3f} ± {si['S1_conf'][i]:.3f}   ST {si['ST'][i]:6.3f} ± {si['ST_conf'][i]:.3f}")
        # Indices are fractions of the variance: ST ≥ S1 up to the estimate's noise.
        assert np.all(si["ST"] >= si["S1"] - 3 * (si["ST_conf"] + si["S1_conf"]) - 0.05), label

    if args.png:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, len(OUTPUTS), figsize=(13, 4.2), sharey=True)
        x = np.arange(len(VARIED))
        for ax, (label, si) in zip(axes, indices.items()):
            ax.bar(x - 0.2, si["S1"], 0.4, yerr=si["S1_conf"], label="first order S1", color="#3b75af", capsize=2)
            ax.bar(x + 0.2, si["ST"], 0.4, yerr=si["ST_conf"], label="total ST", color="#ef8636", capsize=2)
            ax.set_title(label)
            ax.set_xticks(x, VARIED, rotation=40, ha="right")
            ax.axhline(0, color="black", linewidth=0.6)
            ax.grid(axis="y", alpha=0.3)
        axes[0].set_ylabel("Sobol index")
        axes[0].legend(loc="upper left")
        fig.suptitle(f"Sobol indices on `six` (±30 %, HR 60–100 bpm; N = {args.n}, {len(out)} runs)")
        fig.tight_layout()
        fig.savefig(args.png, dpi=110)
        print(f"\nwrote {args.png}")


if __name__ == "__main__":
    main()
