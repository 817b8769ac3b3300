"""Which choices matter (issue: beyond the paper): one setting changed at a time from the defaults.

    python scripts/choices_study.py --seeds 0:2 --workers 2 --out docs/results/choices

The base scenario is the hardest of the paper's load changes, 2 -> 4 kg at t = 60 s, run for 140 s
(four full reference periods after the change: a recovery within 3 periods is visible, and
``rmse_final`` is the fourth period after the change, 120-140 s). Every variant runs
on the same seeds (paired), through `genfuzzy sweep`'s machinery (resumable: run again to finish
an interrupted study), and the table gives median / worst over seeds. Noise variants add 0.005 rad of
measurement noise to the same scenario.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
from pathlib import Path

from genfuzzy.sweep import aggregate, expand_tasks, parse_seeds, run_sweep, write_aggregate

BASE = {"duration": 140.0, "disturbance": [{"time": 60.0, "mass": 4.0}]}

#: label -> (what it tests, settings changed from the defaults)
VARIANTS = {
    "default": ("genfuzzy's defaults", {}),
    "slope-ridge-1": (
        "ridge on the first-order slopes: 1 (the same ridge as the output centers)",
        {"identifier.slope_ridge": 1.0},
    ),
    "damping-1": ("feedback: kd 1 V s/rad (damping of the speed error)", {"feedback.kd": 1.0}),
    "damping-3": ("feedback: kd 3 V s/rad", {"feedback.kd": 3.0}),
    "no-detector": ("change detector off", {"detect.ratio": 0.0}),
    "detect-no-rescale": ("change detector without the rescaled prior", {"detect.rescale": 0.0}),
    "lead-1": ("regressor: outputs only with the paper's lead 1", {"identifier.lead": 1}),
    "lead-2": ("regressor: six output lags with lead 2", {"identifier.lead": 2}),
    "lags-4-lead-2": (
        "regressor: four output lags, lead 2",
        {"identifier.y_lags": [0, 1, 2, 3], "identifier.lead": 2},
    ),
    "past-voltages": ("regressor: past voltages u(k-4), u(k-5) added", {"identifier.u_lags": [4, 5]}),
    "paper-preset": ("the paper's whole configuration", {"identifier.preset": "paper"}),
    "ga-paper": ("GA preset: the paper's (default identifier otherwise)", {"ga.preset": "paper"}),
    "rules-5": ("rules: 5 first-order", {"identifier.rules": 5}),
    "rules-20": ("rules: 20 first-order", {"identifier.rules": 20}),
    "const-10": ("rules: 10 constant (hybrid)", {"identifier.consequent": "constant"}),
    "const-20": (
        "rules: 20 constant (hybrid)",
        {"identifier.consequent": "constant", "identifier.rules": 20},
    ),
    "const-60": (
        "rules: 60 constant (hybrid), the paper's count",
        {"identifier.consequent": "constant", "identifier.rules": 60},
    ),
    "const-120": (
        "rules: 120 constant (hybrid)",
        {"identifier.consequent": "constant", "identifier.rules": 120},
    ),
    "pure-ga-10": (
        "pure GA online (10 constant rules, no least squares)",
        {"identifier.mode": "ga", "identifier.consequent": "constant"},
    ),
    "pure-ga-60": (
        "pure GA online (60 constant rules, no least squares)",
        {"identifier.mode": "ga", "identifier.consequent": "constant", "identifier.rules": 60},
    ),
    "rules-15": ("rules: 15 first-order", {"identifier.rules": 15}),
    "forgetting-20": ("window rows weighed exp(-age / 20 s)", {"identifier.forgetting": 20.0}),
    "window-200": ("window: 200 rows (10 s)", {"identifier.window": 200}),
    "window-800": ("window: 800 rows (40 s)", {"identifier.window": 800}),
    "frozen": ("generations per sample: 0 (no online learning)", {"identifier.generations_per_sample": 0}),
    "gps-1": ("generations per sample: 1 (the paper's)", {"identifier.generations_per_sample": 1}),
    "gps-4": ("generations per sample: 4", {"identifier.generations_per_sample": 4}),
    "prior-60": (
        "ridge prior: 60 s average (the previous default)",
        {"identifier.prior_time_constant": 60.0},
    ),
    "prior-previous": (
        "ridge prior: each chromosome's previous values",
        {"identifier.ridge_target": "previous"},
    ),
    "warm-50": ("warm start: 50 generations", {"identifier.warm_generations": 50}),
    "noise": ("noise 0.005 rad, no filter", {"noise_std": 0.005}),
    "noise-filter-10-o5": (
        "noise 0.005 rad, measurement filter 10 rad/s, order 5",
        {"noise_std": 0.005, "measurement_filter": 10.0, "measurement_filter_order": 5},
    ),
    "noise-filter-5-o4": (
        "noise 0.005 rad, measurement filter 5 rad/s, order 4",
        {"noise_std": 0.005, "measurement_filter": 5.0, "measurement_filter_order": 4},
    ),
    "filter-10-o5": (
        "no noise, measurement filter 10 rad/s, order 5",
        {"measurement_filter": 10.0, "measurement_filter_order": 5},
    ),
}

#: Run order (cheap and most telling first; a stopped study resumes where it was).
ORDER = [
    "default",
    "slope-ridge-1",
    "damping-1",
    "gps-1",
    "lead-1",
    "lead-2",
    "lags-4-lead-2",
    "past-voltages",
    "paper-preset",
    "ga-paper",
    "rules-20",
    "const-20",
    "const-60",
    "pure-ga-10",
    "pure-ga-60",
    "window-200",
    "window-800",
    "frozen",
    "no-detector",
    "detect-no-rescale",
    "rules-5",
    "const-10",
    "prior-60",
    "noise",
    "noise-filter-10-o5",
    "filter-10-o5",
    "gps-4",
    "prior-previous",
    "warm-50",
    "noise-filter-5-o4",
    "rules-15",
    "forgetting-20",
    "damping-3",
]

METRICS = ("rmse_nominal", "rmse_after_change", "rmse_final", "recovery_time_s", "ms_per_sample")


def tasks_for(seeds, only=None):
    tasks = []
    for label in ORDER:
        settings = VARIANTS[label][1]
        if only and label not in only:
            continue
        grid = {key: [value] for key, value in settings.items()}
        tasks += expand_tasks(dict(BASE), seeds, grid, name=label)
    return tasks


def _fmt(v, digits=3):
    if v is None:
        return "never"
    if isinstance(v, float) and v >= 10:
        return f"{v:.1f}" if digits < 3 else f"{v:g}"
    return f"{v:.{digits}f}" if isinstance(v, float) else f"{v:g}"


def table(agg: dict) -> str:
    by_combination = {c["combination"]: c for c in agg["combinations"]}
    lines = [
        "| variant | what it tests | seeds | nominal | after change | final | recovery (s) | ms/sample |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for label, (what, settings) in VARIANTS.items():
        key = ",".join(f"{k}={_label(v)}" for k, v in settings.items()) or "base"
        comb = by_combination.get(key)
        if comb is None or not comb["finished"]:
            continue
        cells = []
        for metric in METRICS:
            st = comb["metrics"][metric]
            digits = 2 if metric == "ms_per_sample" else 3
            cells.append(f"{_fmt(st['median'], digits)} / {_fmt(st['worst'], digits)}")
        lines.append(f"| {label} | {what} | {comb['finished']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _label(value):
    from genfuzzy.sweep import _label_value

    return _label_value(value)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0:2")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="docs/results/choices")
    ap.add_argument("--only", nargs="*", default=None, help="variant labels to run (default: all)")
    args = ap.parse_args(argv)
    seeds = parse_seeds(args.seeds)
    tasks = tasks_for(seeds, args.only)
    out = Path(args.out)
    stopped = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda s, f: stopped.append(s))

    def progress(record, done, total):
        print(f"[{done}/{total}] {record.get('id', '?')}", flush=True)

    agg = run_sweep(
        tasks,
        out,
        workers=args.workers,
        resume=True,
        stop=lambda: "interrupted" if stopped else "",
        progress=progress,
    )
    # the whole study, whatever this call ran (with --only, run_sweep wrote the aggregate of
    # the variants it was given: rewrite sweep.json / .md / .png for every variant)
    agg = aggregate(out, tasks_for(seeds))
    if args.only:
        write_aggregate(out, agg)
    text = table(agg)
    (out / "choices.md").write_text(
        f"Seeds {args.seeds}; scenario {json.dumps(BASE)}; median / worst over seeds.\n\n{text}\n"
    )
    print(text)
    return 130 if stopped else 0


if __name__ == "__main__":
    sys.exit(main())
