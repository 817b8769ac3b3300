"""Identification study (issue: the learner): validation NRMSE over seeds for each configuration.

    python scripts/identification_study.py --seeds 0:5 --generations 1800 --out docs/results/identification/study-1800.json

Configurations, all on the same excitation data per seed and the same GA budget per generation:
``paper`` (the printed configuration: 60 rules, raw lags with u(k-2), u(k-3), pure GA, the paper's
GA preset), ``paper-hybrid`` (the same system with output centers by least squares), ``default``
(genfuzzy's default: outputs-only difference regressor, 10 first-order rules, hybrid). For the
hybrid runs it also reports the first generation at which the training cost reached the paper
preset's final training cost on the same seed.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from dataclasses import replace

import numpy as np

from genfuzzy.experiments import identification_experiment
from genfuzzy.identification import IdentifierConfig


def configs():
    paper = IdentifierConfig.paper()
    return {
        "paper": paper,
        "paper-hybrid": replace(paper, mode="hybrid"),
        "default": IdentifierConfig(),
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0:5")
    ap.add_argument("--generations", type=int, default=1800)
    ap.add_argument(
        "--hybrid-generations",
        type=int,
        default=200,
        help="generations for the (slower per generation) hybrid runs",
    )
    ap.add_argument("--only", default=None, help="comma list of configurations")
    ap.add_argument("--out", default="study-ident.json")
    args = ap.parse_args(argv)
    a, b = args.seeds.split(":")
    seeds = list(range(int(a), int(b)))
    wanted = args.only.split(",") if args.only else list(configs())
    rows = {}
    for name in wanted:
        cfg = configs()[name]
        gens = args.generations if cfg.mode == "ga" else min(args.generations, args.hybrid_generations)
        rows[name] = []
        for seed in seeds:
            t0 = time.perf_counter()
            exp = identification_experiment(cfg, seed=seed, generations=gens)
            s = exp["summary"]
            s["best_cost_history"] = exp["result"].best_cost.tolist()
            rows[name].append(s)
            print(
                f"{name} seed {seed}: {gens} generations, validation NRMSE {s['validation_nrmse']:.4f}, "
                f"train NRMSE {s['train_nrmse']:.4f}, {time.perf_counter() - t0:.1f} s",
                flush=True,
            )
    out = {"seeds": seeds, "generations": args.generations, "results": {}, "table": {}}
    for name, runs in rows.items():
        v = [r["validation_nrmse"] for r in runs]
        tr = [r["train_nrmse"] for r in runs]
        out["table"][name] = {
            "generations": runs[0]["generations"],
            "validation_nrmse_median": statistics.median(v),
            "validation_nrmse_worst": max(v),
            "train_nrmse_median": statistics.median(tr),
            "ms_per_generation_median": statistics.median(r["ms_per_generation"] for r in runs),
        }
    if "paper" in rows:
        for name, runs in rows.items():
            if name == "paper":
                continue
            reach = []
            for r, p in zip(runs, rows["paper"], strict=True):
                target = p["best_cost_history"][-1]
                hist = np.asarray(r["best_cost_history"])
                hit = np.flatnonzero(hist <= target)
                reach.append(int(hit[0]) if hit.size else None)
            out["table"][name]["generations_to_paper_final_cost"] = reach
    out["results"] = {
        k: [{kk: vv for kk, vv in r.items() if kk != "best_cost_history"} for r in v] for k, v in rows.items()
    }
    with open(args.out, "w") as fh:
        json.dump(out, fh, indent=2)
    print(json.dumps(out["table"], indent=2))


if __name__ == "__main__":
    main()
