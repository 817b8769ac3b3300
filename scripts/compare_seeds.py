"""`genfuzzy compare`'s baselines over several seeds, in one summary.

    python scripts/compare_seeds.py --seeds 0:5 --workers 2 \
        --reuse docs/results/paper/summary.json --out docs/results/compare-seeds/summary.json

Runs the scenarios of :func:`genfuzzy.suites.compare_scenarios` (2 -> 3, 4 and 1 kg at 60 s,
200 s) for each seed. ``--reuse`` takes genfuzzy's default and the frozen identifier from a
``genfuzzy paper`` summary of the same seeds instead (its ``mass-3kg@seed0`` and
``mass-3kg-frozen@seed0`` are the same scenarios as compare's ``genfuzzy`` and ``frozen``); the
file records which runs were reused. Per (mass, controller): the nominal, first period after the
change and final RMSE (rad) and the recovery time (s), their median and worst over the seeds (a
recovery that never came is the worst), and how many runs recovered within 3 periods (60 s) to a
final RMSE of at most 0.03 rad.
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
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from genfuzzy.experiments import run_scenario
from genfuzzy.suites import compare_scenarios

METRICS = ("rmse_nominal", "rmse_after_change", "rmse_final", "recovery_time_s")
REUSABLE = {"genfuzzy": "", "frozen": "-frozen"}


def _commit() -> str | None:
    try:
        proc = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=10
        )
    except (OSError, subprocess.TimeoutExpired):
        return None
    return proc.stdout.strip() or None


def _passes(s: dict) -> bool:
    rec, final = s.get("recovery_time_s"), s.get("rmse_final")
    return (
        s.get("status") == "complete"
        and rec is not None
        and rec <= 60.0
        and final is not None
        and final <= 0.03
    )


def _run(scenario) -> dict:
    return run_scenario(scenario, None, figures=False)[1]


def _table(runs: dict) -> dict:
    table = {}
    for name, rows in runs.items():
        entry = {"seeds": [r["seed"] for r in rows], "passing": sum(_passes(r) for r in rows)}
        for key in METRICS:
            values = [r.get(key) for r in rows]
            known = [v for v in values if v is not None]
            entry[key] = {
                "values": values,
                "median": statistics.median(known) if len(known) == len(values) else None,
                "worst": max(known) if len(known) == len(values) else None,
            }
        table[name] = entry
    return table


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0:5", help="a:b, seeds a..b-1")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--reuse", type=Path, default=None, help="a genfuzzy paper summary of the same seeds")
    ap.add_argument("--variants", default=None, help="comma list of compare's variants (default: all)")
    ap.add_argument("--out", required=True, type=Path)
    args = ap.parse_args(argv)
    a, b = args.seeds.split(":")
    seeds = list(range(int(a), int(b)))
    started = time.perf_counter()
    reused = json.loads(args.reuse.read_text())["scenarios"] if args.reuse else {}
    todo, runs, reused_names = [], {}, []
    for seed in seeds:
        for (mass, variant), sc in compare_scenarios().items():
            if args.variants and variant not in args.variants.split(","):
                continue
            key = f"mass-{mass:g}kg{REUSABLE.get(variant, '')}@seed{seed}"
            runs.setdefault(sc.name, [])
            if variant in REUSABLE and key in reused:
                runs[sc.name].append(reused[key])
                reused_names.append(key)
            else:
                todo.append(sc.with_seed(seed))
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        for sc, summary in zip(todo, pool.map(_run, todo), strict=True):
            runs[sc.name].append(summary)
    for rows in runs.values():
        rows.sort(key=lambda r: r["seed"])
    out = {
        "command": "python scripts/compare_seeds.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "commit": _commit(),
        "date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, shared",
        "seconds": time.perf_counter() - started,
        "seeds": seeds,
        "reused": {"file": str(args.reuse) if args.reuse else None, "runs": reused_names},
        "table": _table(runs),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
