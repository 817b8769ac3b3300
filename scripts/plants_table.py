"""The three plants the defaults were never tuned on: fuzzy inverse over seeds, PID, exact inverse.

    python scripts/plants_table.py --out docs/results/plants [--seeds 0:5] [--only two_tank]

For each scenario file of ``examples/plants/`` (the plant and the few settings a user gives):

* PID is tuned once, on the nominal plant (the file without its disturbance, three reference
  periods, error after the first period), by a grid over Kp in ``PID_KP`` times the plant's
  scale, Ki / Kp and Kd / Kp in small sets; the best gains then run the file as it is;
* the fuzzy inverse (the library's default controller) runs the file on every seed;
* the exact-model inverse runs it once (it has no random stream: every seed gives this run).

Writes ``summary.json`` (command, commit, date, machine; per plant the file's settings, the PID
grid's best gains, every run's tracking metrics and the fuzzy runs' median and worst) and
``table.md``. Each plant is written as soon as it is done (``--only`` adds to an existing
summary), so a long run can be split.
"""

from __future__ import annotations

import argparse
import datetime
import itertools
import json
import platform
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from genfuzzy.experiments import summarize_run, write_json
from genfuzzy.loop import run_online
from genfuzzy.metrics import TRACKING_KEYS, over_seeds
from genfuzzy.scenarios import load_scenario, read_scenario_file

ROOT = Path(__file__).resolve().parents[1]
PLANTS = ("two_tank", "dc_motor", "arm_motor")
LABELS = {
    "two_tank": "coupled two tanks (valve)",
    "dc_motor": "DC motor servo (friction)",
    "arm_motor": "arm, other motor (load)",
}
#: Kp grid (the plant's input unit per output unit); Ki / Kp (1/s) and Kd / Kp (s).
PID_KP = (1.0, 3.0, 10.0, 30.0, 100.0, 300.0)
PID_KI = (0.0, 0.3, 1.0, 4.0)
PID_KD = (0.0, 0.1, 0.3, 1.0)
#: Plants whose fuzzy inverse also runs with feedback: the tuned PID's Kp and Kd (an
#: integrating plant drifts under any feedforward error; see docs/plants.md).
FEEDBACK_TOO = ("dc_motor",)
KEYS = (*TRACKING_KEYS, "max_abs_voltage", "saturated_samples", "catch_samples")


def tune_pid(scenario) -> dict:
    """The grid's best PID gains on the nominal plant (no disturbance, three periods)."""
    loop = scenario.loop
    period = loop.reference.period
    nominal = replace(loop, disturbances=(), duration=3 * period, controller="pid")
    skip = int(round(period / loop.dt))
    best = None
    tried = 0
    for kp, ki, kd in itertools.product(PID_KP, PID_KI, PID_KD):
        gains = (kp, ki * kp, kd * kp)
        result = run_online(replace(nominal, pid_gains=gains), 0)
        tried += 1
        if result.status != "complete":
            continue
        err = result.theta[skip:] - result.yr[skip:]
        rmse = float(np.sqrt(np.mean(err**2)))
        if best is None or rmse < best["rmse"]:
            best = {"kp": kp, "ki": ki * kp, "kd": kd * kp, "rmse": rmse}
    return {**best, "grid_size": tried}


def _metrics(scenario, result) -> dict:
    summary = summarize_run(scenario, result)
    return {k: summary.get(k) for k in ("status", *KEYS, "ms_per_sample")}


def run_plant(name: str, seeds, log) -> dict:
    path = ROOT / "examples" / "plants" / f"{name}.toml"
    scenario = load_scenario(path)
    out = {"file": f"examples/plants/{name}.toml", "given": read_scenario_file(path), "label": LABELS[name]}
    t0 = time.time()
    pid = tune_pid(scenario)
    out["pid_tuning"] = pid
    log(f"{name}: PID {pid} ({time.time() - t0:.0f} s)")
    gains = (pid["kp"], pid["ki"], pid["kd"])
    pid_sc = replace(scenario, loop=replace(scenario.loop, controller="pid", pid_gains=gains))
    out["pid"] = _metrics(pid_sc, run_online(pid_sc.loop, 0))
    log(f"{name}: pid {out['pid']}")
    exact_sc = replace(scenario, loop=replace(scenario.loop, controller="exact"))
    out["exact"] = _metrics(exact_sc, run_online(exact_sc.loop, 0))
    log(f"{name}: exact {out['exact']}")
    runs = {}
    for seed in seeds:
        sc = scenario.with_seed(seed)
        t0 = time.time()
        runs[str(seed)] = _metrics(sc, run_online(sc.loop, seed))
        log(f"{name}: fuzzy seed {seed} {runs[str(seed)]} ({time.time() - t0:.0f} s)")
    out["fuzzy"] = runs
    out["fuzzy_over_seeds"] = {k: over_seeds([r[k] for r in runs.values()]) for k in KEYS}
    if name in FEEDBACK_TOO:
        fb = (pid["kp"], pid["kd"])
        runs = {}
        for seed in seeds:
            sc = scenario.with_seed(seed)
            sc = replace(sc, loop=replace(sc.loop, feedback_gains=fb))
            t0 = time.time()
            runs[str(seed)] = _metrics(sc, run_online(sc.loop, seed))
            log(f"{name}: fuzzy+feedback seed {seed} {runs[str(seed)]} ({time.time() - t0:.0f} s)")
        out["fuzzy_feedback"] = {"gains": {"kp": fb[0], "kd": fb[1]}, "runs": runs}
    return out


def _fmt(v, digits=4):
    if v is None:
        return "none"
    return f"{v:.{digits}g}" if isinstance(v, float) else str(v)


def table(summary: dict) -> str:
    lines = [
        "| plant (change) | controller | nominal | after change | final | recovery (s) |",
        "|---|---|---|---|---|---|",
    ]
    for name in PLANTS:
        p = summary["plants"].get(name)
        if p is None:
            continue
        st = p["fuzzy_over_seeds"]
        n = st["rmse_nominal"]["n"]

        def cell(key, st=st):
            s = st[key]
            worst = "none" if s["worst"] is None else _fmt(s["worst"])
            return f"{_fmt(s['median'])} ({worst})"

        lines.append(
            f"| {p['label']} | fuzzy, median (worst) of {n} seeds | "
            + " | ".join(cell(k) for k in TRACKING_KEYS)
            + " |"
        )
        if "fuzzy_feedback" in p:
            fb = p["fuzzy_feedback"]
            rows = fb["runs"].values()
            lines.append(
                f"| | fuzzy + feedback Kp {fb['gains']['kp']:g}, Kd {fb['gains']['kd']:g} | "
                + " | ".join(_fmt(over_seeds([r[k] for r in rows])["median"]) for k in TRACKING_KEYS)
                + " |"
            )
        for ctrl in ("pid", "exact"):
            r = p[ctrl]
            label = "PID tuned once" if ctrl == "pid" else "exact inverse"
            lines.append(f"| | {label} | " + " | ".join(_fmt(r[k]) for k in TRACKING_KEYS) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--seeds", default="0:5", help="start:stop")
    ap.add_argument("--only", action="append", choices=PLANTS)
    args = ap.parse_args(argv)
    a, b = (int(x) for x in args.seeds.split(":"))
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "summary.json"
    summary = json.loads(path.read_text()) if path.exists() and args.only else {"plants": {}}
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=ROOT
    ).stdout.strip()
    summary.update(
        {
            "command": "python scripts/plants_table.py "
            + " ".join(argv if argv is not None else sys.argv[1:]),
            "commit": commit,
            "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC"),
            "machine": f"{platform.processor() or platform.machine()}, {platform.system()}, Python {platform.python_version()}",
            "seeds": list(range(a, b)),
        }
    )

    def log(msg):
        print(msg, flush=True)

    for name in args.only or PLANTS:
        summary["plants"][name] = run_plant(name, range(a, b), log)
        write_json(path, summary)
        (args.out / "table.md").write_text(table(summary))
    print(table(summary))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
