"""The real-sensor cases after the 4 and 1 kg changes (the suite's sensor cases change to 3 kg).

    python scripts/sensor_masses.py --seeds 0 --workers 2 --out docs/results/sensors/masses.json

Each of noise-0.005, encoder-1024 and delay-1 (the limits of the targets) at the defaults, 200 s,
the mass from 2 to 4 and to 1 kg at 60 s, judged by :func:`genfuzzy.suites.suite_verdict`.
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

from genfuzzy.experiments import summarize_run
from genfuzzy.loop import run_online
from genfuzzy.scenarios import scenario_from_mapping
from genfuzzy.suites import suite_verdict

SENSORS = {
    "noise-0.005": {"noise_std": 0.005},
    "encoder-1024": {"encoder_counts": 1024},
    "delay-1": {"measurement_delay": 1},
}
KEPT = ("status", "rmse_nominal", "rmse_after_change", "rmse_final", "recovery_time_s", "period_rmse")


def one(task) -> dict:
    name, mass, seed = task
    data = {"duration": 200.0, "disturbance": [{"time": 60.0, "mass": mass}], **SENSORS[name]}
    sc = scenario_from_mapping(data, f"{name}-mass-{mass:g}kg")
    s = summarize_run(sc, run_online(sc.loop, seed))
    ok, why = suite_verdict(sc.name, s, sc)
    return {
        "case": name,
        "mass": mass,
        "seed": seed,
        **{k: s[k] for k in KEPT},
        "change_detections": s["change_detections"],
        "sensor_noise": s["warm_start"].get("sensor_noise"),
        "passes": ok,
        "reason": why,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0", help="comma list")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", required=True, type=Path)
    args = ap.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    tasks = [(n, m, s) for n in SENSORS for m in (4.0, 1.0) for s in seeds]
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True
    ).stdout.strip()
    out = {
        "command": "python scripts/sensor_masses.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "commit": commit or None,
        "date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, shared",
        "runs": [],
    }
    with ProcessPoolExecutor(args.workers) as pool:
        out["runs"] = list(pool.map(one, tasks))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
