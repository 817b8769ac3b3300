#!/usr/bin/env python3
"""Log-log scaling figure of a ``bench.json`` written by ``bench.py``.

python benchmarks/plot.py bench-results/bench.json bench-results/scaling.png
"""

import argparse
import json
from pathlib import Path

import numpy as np

PANELS = (
    ("W", "window length W (samples)", "ms per population evaluation"),
    ("R", "rules R", "ms per population evaluation"),
    ("P", "chromosomes evaluated P", "ms per population evaluation"),
    ("generations_per_sample", "GA generations per sample", "online loop ms per sample"),
)


def plot_scaling(scaling: dict, path) -> None:
    """Four log-log panels (W, R, P, generations per sample) with the fitted power law of each."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter, ScalarFormatter

    fig, axes = plt.subplots(2, 2, figsize=(10, 8), constrained_layout=True)
    for ax, (axis, xlabel, ylabel) in zip(axes.flat, PANELS, strict=True):
        series = scaling["series"][axis]
        x = np.array([p[axis] for p in series["points"]], float)
        y = np.array([p["ms"] for p in series["points"]], float)
        k, b = np.polyfit(np.log(x), np.log(y), 1)
        ax.loglog(x, y, "o-", label="measured")
        ax.loglog(x, np.exp(b) * x**k, "--", color="0.5", label=f"fit: ms ~ {axis} ^ {k:.2f}")
        fixed = ", ".join(f"{name} = {v}" for name, v in series["fixed"].items() if name != "what")
        ax.set_title(f"{axis} ({fixed})" if fixed else axis, fontsize=10)
        ax.set_xticks(x)
        ax.xaxis.set_major_formatter(ScalarFormatter())
        for axis_obj in (ax.xaxis, ax.yaxis):
            axis_obj.set_minor_formatter(NullFormatter())
        ax.set_xlabel(xlabel)
        ax.set_ylabel(f"{ylabel} (ms)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    fig.suptitle("genfuzzy scaling: fuzzy.population_cost (one thread) and the online loop")
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("bench_json", type=Path)
    ap.add_argument("png", type=Path)
    args = ap.parse_args(argv)
    plot_scaling(json.loads(args.bench_json.read_text())["scaling"], args.png)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
