"""`genfuzzy compare` over several seeds: one summary of every (mass, controller) over the seeds.

    for s in 0 1 2 3 4; do genfuzzy compare --set seed=$s --out cmp/seed$s --workers 2; done
    python scripts/compare_seeds.py cmp/seed0 cmp/seed1 cmp/seed2 cmp/seed3 cmp/seed4 \
        --out docs/results/compare-seeds/summary.json

Per run the nominal, first-period-after-change and final RMSE (rad) and the recovery time (s);
per (mass, controller) their median and worst over the seeds (a recovery that never came is
the worst), and how many runs recovered within 3 periods (60 s) to a final RMSE of at most
0.03 rad.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import statistics
import subprocess
from pathlib import Path

METRICS = ("rmse_nominal", "rmse_after_change", "rmse_final", "recovery_time_s")


def _commit() -> str | None:
    try:
        proc = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return proc.stdout.strip() or None


def _passes(s: dict) -> bool:
    rec, final = s.get("recovery_time_s"), s.get("rmse_final")
    return s.get("status") == "complete" and rec is not None and rec <= 60.0 and final is not None and final <= 0.03


def aggregate(dirs: list[Path]) -> dict:
    runs: dict[str, list[dict]] = {}
    for d in dirs:
        data = json.loads((d / "summary.json").read_text())
        if not data.get("complete"):
            raise SystemExit(f"{d}: the compare run is not complete")
        for name, s in data["scenarios"].items():
            runs.setdefault(name, []).append(s)
    table = {}
    for name, rows in runs.items():
        entry = {"seeds": [r["seed"] for r in rows], "passing": sum(_passes(r) for r in rows)}
        for key in METRICS:
            values = [r.get(key) for r in rows]
            known = [v for v in values if v is not None]
            entry[key] = {
                "values": values,
                "median": statistics.median(known) if known else None,
                "worst": None if len(known) < len(values) or not known else max(known),
            }
        table[name] = entry
    return table


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dirs", nargs="+", type=Path, help="output directories of genfuzzy compare, one per seed")
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--command", default="", help="the compare command line, for the record")
    args = ap.parse_args(argv)
    out = {
        "command": args.command,
        "commit": _commit(),
        "date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores",
        "table": aggregate(args.dirs),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
