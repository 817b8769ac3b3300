"""The mass changes of ``genfuzzy paper`` over more seeds, one log line per run.

    python scripts/paper_seeds.py --seeds 5:10 --workers 2 --out docs/results/paper/seeds5-9.log

The 2 -> 3, 4 and 1 kg scenarios at the defaults (200 s, the change at 60 s; ``--set KEY=VALUE``
overrides a setting as in ``genfuzzy paper``, for the design notes' studies), run through
:func:`genfuzzy.run_scenario`; ``x`` is the final RMSE over the exact-model inverse's of the same
change in ``docs/results/compare/summary.json`` (option ``--bound``). The first line records the
command, commit, date and machine.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import subprocess
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from genfuzzy.experiments import run_scenario
from genfuzzy.scenarios import apply_overrides
from genfuzzy.suites import paper_scenarios

MASSES = (3, 4, 1)


def one(task) -> dict:
    mass, seed, sets = task
    scenario = paper_scenarios(False, apply_overrides({"seed": seed}, sets))[f"mass-{mass}kg"]
    _, s = run_scenario(scenario, None, figures=False, stream=False)
    return {"mass": float(mass), "seed": seed, **s}


def line(s: dict, bound: float) -> str:
    periods = [round(p[1], 4) for p in s["period_rmse"]]
    return (
        f"m={s['mass']:.1f} seed={s['seed']} nom={s['rmse_nominal']:.4f} final={s['rmse_final']:.4f} "
        f"x={s['rmse_final'] / bound:.2f} rec={s['recovery_time_s']} det={s['change_detections']} "
        f"ms={s['ms_per_sample']:.1f} turns={s['full_turns']} caught={s['catch_samples']} periods={periods}"
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="5:10", help="first:last+1")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--bound", type=Path, default=Path("docs/results/compare/summary.json"))
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a setting")
    ap.add_argument("--out", required=True, type=Path)
    args = ap.parse_args(argv)
    first, last = (int(v) for v in args.seeds.split(":"))
    bounds = json.loads(args.bound.read_text())["scenarios"]
    paper_scenarios(False, apply_overrides({}, args.set))  # a bad setting fails here, before any run
    tasks = [(m, s, args.set) for m in MASSES for s in range(first, last)]
    with ProcessPoolExecutor(args.workers) as pool:
        runs = list(pool.map(one, tasks))
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout
    head = {
        "command": "python scripts/paper_seeds.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "commit": commit.strip() or None,
        "date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
    }
    lines = ["# " + json.dumps(head)]
    lines += [line(s, bounds[f"mass-{int(s['mass'])}kg-exact-inverse"]["rmse_final"]) for s in runs]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
