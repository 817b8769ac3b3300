#!/usr/bin/env python3
"""Inverse identification against the peers a control engineer knows, on the same rows.

Per seed, genfuzzy's excitation data (:func:`genfuzzy.experiments.identification_experiment`:
training and fresh validation data of the nominal arm) in the default regressor's rows, and:

* ``genfuzzy-default``: the default identifier (10 first-order rules, hybrid), ``--generations``;
* ``genfuzzy-paper``: the paper's configuration on its own rows (raw lags with u(k-2), u(k-3)),
  ``--paper-generations`` (pure GA);
* ``linear-lstsq``: least squares of an affine model of the rows;
* ``physics-lstsq``: least squares on equation (1)'s basis of the rows
  (:func:`genfuzzy.control.physics_basis`: the derivatives, cos(theta) theta', sin(theta)),
  the structure known and the parameters fitted: the floor a model-free learner aims at;
* ``mlp``: scikit-learn's MLPRegressor, two hidden layers of ``--mlp-width``, standardized rows;
* ``anfis``: xanfis' AnfisRegressor with ``--anfis-rules`` Gaussian rules, Adam (learning rate
  0.01, batches of 64) for at most ``--anfis-epochs`` epochs, stopped early when 10 % of the rows
  held out stop improving for 10 epochs.

Each prints validation NRMSE (RMSE over the validation target's standard deviation) and the
fit's seconds; the table is the median and worst over the seeds. xanfis pins an older NumPy, so
``--anfis-python`` can run its fits in another environment (the rows go over an .npz file).

    pip install -e '.[peers]'
    python benchmarks/identification_peers.py --seeds 0:5 \
        --out docs/results/identification/peers.json
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent

ANFIS = r"""
import json, sys, time
import numpy as np
from xanfis import AnfisRegressor
d = np.load(sys.argv[1])
rules, epochs, seed = int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
mu, sd = d["X"].mean(0), d["X"].std(0)
tm, ts = d["t"].mean(), d["t"].std()
import torch
torch.set_num_threads(1)
model = AnfisRegressor(num_rules=rules, mf_class="Gaussian", vanishing_strategy="blend", act_output=None,
                       reg_lambda=None, epochs=epochs, batch_size=64, optim="Adam",
                       optim_params={"lr": 0.01}, early_stopping=True, n_patience=10, valid_rate=0.1,
                       seed=seed, verbose=False)
t0 = time.perf_counter()
model.fit((d["X"] - mu) / sd, (d["t"] - tm) / ts)
sec = time.perf_counter() - t0
pred = np.ravel(model.predict((d["Xv"] - mu) / sd)) * ts + tm
print(json.dumps({"prediction": pred.tolist(), "seconds": sec}))
"""


def nrmse(prediction, target) -> float:
    return float(np.sqrt(np.mean((np.ravel(prediction) - target) ** 2)) / np.std(target))


def fit_lstsq(A, t, Av):
    started = time.perf_counter()
    coef, *_ = np.linalg.lstsq(A, t, rcond=None)
    return Av @ coef, time.perf_counter() - started


def fit_mlp(X, t, Xv, width: int, seed: int):
    from sklearn.neural_network import MLPRegressor
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    started = time.perf_counter()
    model = make_pipeline(
        StandardScaler(),
        MLPRegressor(
            hidden_layer_sizes=(width, width), max_iter=2000, early_stopping=True, random_state=seed
        ),
    )
    tm, ts = t.mean(), t.std()
    model.fit(X, (t - tm) / ts)
    return model.predict(Xv) * ts + tm, time.perf_counter() - started


def fit_anfis(X, t, Xv, args, seed: int):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "rows.npz"
        np.savez(path, X=X, t=t, Xv=Xv)
        cmd = [
            args.anfis_python,
            "-c",
            ANFIS,
            str(path),
            str(args.anfis_rules),
            str(args.anfis_epochs),
            str(seed),
        ]
        proc = subprocess.run(cmd, capture_output=True, text=True, check=True)
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    return np.array(out["prediction"]), out["seconds"]


def one_seed(seed: int, args, methods) -> dict:
    from genfuzzy.control import physics_basis
    from genfuzzy.experiments import identification_experiment
    from genfuzzy.identification import IdentifierConfig

    rows = {}
    fit_default = "genfuzzy-default" in methods
    default = identification_experiment(
        IdentifierConfig(), seed=seed, generations=args.generations if fit_default else 0, snapshot_at=()
    )
    X, t, Xv, tv = default["X"], default["t"], default["Xv"], default["tv"]
    s = default["summary"]
    if fit_default:
        rows["genfuzzy-default"] = {"validation_nrmse": s["validation_nrmse"], "seconds": s["seconds"]}
    if "genfuzzy-paper" in methods:
        paper = identification_experiment(
            IdentifierConfig.paper(), seed=seed, generations=args.paper_generations, snapshot_at=()
        )
        s = paper["summary"]
        rows["genfuzzy-paper"] = {"validation_nrmse": s["validation_nrmse"], "seconds": s["seconds"]}
    fits = {
        "linear-lstsq": lambda: fit_lstsq(
            np.column_stack([X, np.ones(len(X))]), t, np.column_stack([Xv, np.ones(len(Xv))])
        ),
        "physics-lstsq": lambda: fit_lstsq(physics_basis(X[:, :4]), t, physics_basis(Xv[:, :4])),
        "mlp": lambda: fit_mlp(X, t, Xv, args.mlp_width, seed),
        "anfis": lambda: fit_anfis(X, t, Xv, args, seed),
    }
    for name, fit in fits.items():
        if name in methods:
            prediction, seconds = fit()
            rows[name] = {"validation_nrmse": nrmse(prediction, tv), "seconds": seconds}
    return rows


def machine() -> dict:
    def git(*cmd):
        try:
            proc = subprocess.run(["git", *cmd], capture_output=True, text=True, cwd=HERE.parent, timeout=10)
        except (OSError, subprocess.TimeoutExpired):
            return None
        return proc.stdout.strip() if proc.returncode == 0 else None

    cpu = platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            cpu = next((line.split(":", 1)[1].strip() for line in fh if line.startswith("model name")), cpu)
    except OSError:
        pass
    load = os.getloadavg()[0]
    return {
        "machine": f"{cpu}, {os.cpu_count()} logical CPUs, load average {load:.1f} at the start",
        "commit": git("rev-parse", "--short", "HEAD"),
        "date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        "cpu": cpu,
        "logical_cpus": os.cpu_count(),
        "python": platform.python_version(),
        "load_average_1min": load,
    }


METHODS = ("genfuzzy-default", "genfuzzy-paper", "linear-lstsq", "physics-lstsq", "mlp", "anfis")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0:5", help="a:b, seeds a..b-1")
    ap.add_argument("--generations", type=int, default=200, help="genfuzzy default's generations")
    ap.add_argument("--paper-generations", type=int, default=1800, help="the paper configuration's")
    ap.add_argument("--mlp-width", type=int, default=64)
    ap.add_argument("--anfis-rules", type=int, default=10)
    ap.add_argument("--anfis-epochs", type=int, default=100)
    ap.add_argument("--anfis-python", default=sys.executable, help="the interpreter with xanfis")
    ap.add_argument("--only", default=",".join(METHODS), help="comma list of methods")
    ap.add_argument("--out", default=None, help="summary JSON")
    args = ap.parse_args(argv)
    a, b = args.seeds.split(":")
    seeds = list(range(int(a), int(b)))
    methods = args.only.split(",")
    started = time.perf_counter()
    info = {
        "command": "python benchmarks/identification_peers.py " + " ".join(argv or sys.argv[1:]),
        **machine(),
    }
    per_seed = {}
    for seed in seeds:
        per_seed[seed] = rows = one_seed(seed, args, methods)
        text = ", ".join(f"{m} {r['validation_nrmse']:.4f} ({r['seconds']:.1f} s)" for m, r in rows.items())
        print(f"seed {seed}: {text}", flush=True)
    table = {}
    for m in [m for m in METHODS if m in per_seed[seeds[0]]]:
        v = [per_seed[s][m]["validation_nrmse"] for s in seeds]
        sec = [per_seed[s][m]["seconds"] for s in seeds]
        table[m] = {
            "validation_nrmse_median": statistics.median(v),
            "validation_nrmse_worst": max(v),
            "fit_seconds_median": statistics.median(sec),
        }
    print(f"{'method':18} {'NRMSE median':>13} {'worst':>8} {'fit s':>8}")
    for m, r in table.items():
        print(
            f"{m:18} {r['validation_nrmse_median']:13.4f} {r['validation_nrmse_worst']:8.4f} "
            f"{r['fit_seconds_median']:8.2f}"
        )
    settings = {
        k: getattr(args, k)
        for k in ("generations", "paper_generations", "mlp_width", "anfis_rules", "anfis_epochs")
    }
    out = {
        **info,
        "seconds": time.perf_counter() - started,
        "seeds": seeds,
        "settings": settings,
        "table": table,
        "results": {str(s): r for s, r in per_seed.items()},
    }
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
