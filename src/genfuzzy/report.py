"""Every Markdown page genfuzzy writes: the page a person reads first.

``report.md`` of ``genfuzzy run``, ``paper``, ``compare`` and ``suite`` (metrics tables, figures,
settings) and a sweep's ``sweep.md``. The pages consume results (summaries, aggregates, figures
already written); the numbers are computed elsewhere.
"""

from __future__ import annotations

import json
from pathlib import Path

from .experiments import TRACKING_SUFFIXES, VIEW_SUFFIXES, case_figures, suite_cases, write_json
from .metrics import SUMMARY_KEYS, TRACKING_KEYS, seed_statistics

__all__ = [
    "metrics_table",
    "write_run_report",
    "write_paper_report",
    "write_compare_report",
    "write_suite_report",
    "sweep_markdown",
]

COLUMNS = (
    ("rmse_nominal", "RMSE nominal (rad)"),
    ("rmse_after_change", "RMSE after change (rad)"),
    ("rmse_final", "RMSE final (rad)"),
    ("recovery_time_s", "recovery (s)"),
    ("max_abs_voltage", "max abs V"),
    ("unfired_samples", "unfired"),
    ("catch_samples", "caught"),
    ("change_detections", "detected at (s)"),
    ("ms_per_sample", "ms/sample"),
    ("sample_ms_p99", "p99 ms/sample"),
    ("overrun_samples", "samples over dt"),
    ("status", "status"),
)


#: A run's figures, ``<name><suffix>.png``, in report order; the views only with ``--views``.
FIGURE_SUFFIXES = (*TRACKING_SUFFIXES, *VIEW_SUFFIXES)


def _fmt(v) -> str:
    if v is None:
        return "never" if v is None else ""
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        return ", ".join(f"{x:.4g}" for x in v) if v else "-"
    return str(v)


def metrics_table(summaries: dict, columns=COLUMNS) -> str:
    """A markdown table, one row per scenario."""
    head = "| scenario | " + " | ".join(label for _, label in columns) + " |"
    sep = "|---" * (len(columns) + 1) + "|"
    rows = [head, sep]
    for name, s in summaries.items():
        cells = []
        for key, _ in columns:
            v = s.get(key)
            cells.append("-" if v is None and key != "recovery_time_s" else _fmt(v))
        if s.get("rmse_after_change") is None:
            cells[3] = "-"
        rows.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(rows)


def _figure_links(out_dir: Path, name: str) -> list[str]:
    """Markdown image links of the run ``name``'s figures that exist in ``out_dir``, in order."""
    links = []
    for suffix in FIGURE_SUFFIXES:
        f = out_dir / f"{name}{suffix}.png"
        if f.exists():
            links.append(f"![{name}{suffix}]({f.name})")
    return links


def _write(out_dir: Path, lines: list[str], name: str = "report.md") -> Path:
    path = out_dir / name
    path.write_text("\n".join(lines) + "\n")
    return path


def write_run_report(out_dir, data: dict, title: str) -> Path:
    """``report.md`` of ``genfuzzy run``: the metrics table, each run's figures and settings.

    ``data``: the command's summary (``complete``, ``scenarios``: name -> run summary).
    """
    out_dir = Path(out_dir)
    lines = [f"# {title}", ""]
    if not data.get("complete", False):
        lines += [
            "**Incomplete run**: "
            + "; ".join(f"{n}: {s.get('status')} ({s.get('reason')})" for n, s in data["scenarios"].items()),
            "",
        ]
    lines += [metrics_table(data["scenarios"]), ""]
    for name, s in data["scenarios"].items():
        lines += _figure_links(out_dir, name)
        lines += ["", "Settings:", "", "```json", json.dumps(s.get("settings"), indent=1), "```", ""]
    return _write(out_dir, lines)


def _identification_section(out_dir: Path, identification: dict) -> list[str]:
    """The paper report's table and figures of the offline identification (Figs. 6-9)."""
    lines = [
        "| configuration | generations | train NRMSE | validation NRMSE | validation RMSE (V) | s |",
        "|---|---|---|---|---|---|",
    ]
    for name, s in identification.items():
        lines.append(
            f"| {name} | {s['generations']} | {s['train_nrmse']:.4f} | {s['validation_nrmse']:.4f}"
            f" | {s['validation_rmse']:.3f} | {s['seconds']:.1f} |"
        )
    lines.append("")
    for name, s in identification.items():
        for suffix in ("gen5", "gen20", f"gen{s['generations']}", "validation", "cost"):
            f = out_dir / f"identification-{name}-{suffix}.png"
            if f.exists():
                lines.append(f"![identification {name} {suffix}]({f.name})")
        lines.append("")
    return lines


def _over_seeds_section(summaries: dict) -> list[str]:
    """Median / worst of the tracking metrics per scenario over its seeds (``name@seedN`` runs)."""
    lines = [
        "### Over seeds (median / worst)",
        "",
        "| scenario | RMSE nominal | RMSE after change | RMSE final | recovery (s) |",
        "|---|---|---|---|---|",
    ]
    stats = {k: seed_statistics(summaries, k) for k in TRACKING_KEYS}
    for name in stats["rmse_final"]:
        changed = stats["rmse_after_change"][name]["median"] is not None
        cells = []
        for k in TRACKING_KEYS:
            st = stats[k][name]
            if k in ("rmse_after_change", "recovery_time_s") and not changed:
                cells.append("-")  # no change in this scenario
                continue
            cells.append(f"{_fmt(st['median'])} / {_fmt(st['worst'])}")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines.append("")
    return lines


def write_paper_report(out_dir, data: dict, seeds) -> Path:
    """``report.md`` of ``genfuzzy paper``: identification (Figs. 6-9), control (Figs. 10-16).

    ``data``: the command's summary (``identification``, ``scenarios``, ``seconds``,
    ``complete``); ``seeds``: the seeds run (more than one adds the median / worst table).
    """
    out_dir = Path(out_dir)
    lines = ["# genfuzzy paper: Ali & Abd (2005) reproduced with genfuzzy's defaults", ""]
    if not data.get("complete", False):
        lines += [f"**Incomplete**: {data.get('reason', 'some scenario did not complete')}", ""]
    lines += [f"Seeds: {list(seeds)}. Total wall time: {data.get('seconds', 0):.1f} s.", ""]
    lines += ["## Identification (Figs. 6-9)", ""]
    if data.get("identification"):
        lines += _identification_section(out_dir, data["identification"])
    lines += [
        "## Control (Figs. 10-16)",
        "",
        "`caught`: samples on which the catch (a velocity brake for a runaway arm, beyond the paper;"
        " README) acted; 0 means the run is the paper's pure inverse control throughout."
        " `detected at`: the times at which the change detector (beyond the paper; README) forgot"
        " the identifier's window and rescaled its prior.",
        "",
        metrics_table(data["scenarios"]),
        "",
    ]
    if len(seeds) > 1:
        lines += _over_seeds_section(data["scenarios"])
    for name in data["scenarios"]:
        lines += _figure_links(out_dir, name)
        lines.append("")
    any_summary = next(iter(data["scenarios"].values()), None)
    if any_summary:
        lines += [
            "## Settings (nominal scenario)",
            "",
            "```json",
            json.dumps(any_summary.get("settings"), indent=1),
            "```",
            "",
        ]
    return _write(out_dir, lines)


def write_compare_report(out_dir, data: dict, masses) -> Path:
    """``report.md`` of ``genfuzzy compare``: the metrics table and one overlay figure per mass
    (``compare-mass-<mass>kg.png``, kg)."""
    out_dir = Path(out_dir)
    lines = [
        "# genfuzzy compare: baselines through the same loop and metrics",
        "",
        metrics_table(data["scenarios"]),
        "",
    ]
    lines += [f"![mass {mass:g} kg](compare-mass-{mass:g}kg.png)" for mass in masses]
    return _write(out_dir, lines)


def _suite_cell(v) -> str:
    return "never" if v is None else f"{v:.3g}"


def _suite_row(name: str, case: dict) -> str:
    """One case's row: final RMSE (rad) and recovery (s), median / worst, the seeds passing,
    the exact-model inverse's final RMSE and recovery, and why runs failed."""
    f, r = case["rmse_final"] or {}, case["recovery_time_s"] or {}
    bound = case.get("exact_inverse")
    exact = (
        "-"
        if bound is None
        else f"{_suite_cell(bound['rmse_final'])}, {_suite_cell(bound['recovery_time_s'])}"
    )
    return (
        f"| {name} | {_suite_cell(f.get('median'))} / {_suite_cell(f.get('worst'))} | "
        f"{_suite_cell(r.get('median'))} / {_suite_cell(r.get('worst'))} | {case['passing']} of "
        f"{case['runs']} | {exact} | {case['reasons'] or '-'} |"
    )


def suite_markdown(out_dir, data: dict, scenarios: dict) -> list[str]:
    """The lines of the suite's ``report.md`` from its summary with verdicts (``data["cases"]``).

    The case table's rows are lines 6 to 6 + len(scenarios); figures are linked when they exist
    in ``out_dir``.
    """
    out_dir = Path(out_dir)
    seeds = data["seeds"]
    lines = [
        "# genfuzzy suite: how far the controller generalizes",
        "",
        f"Seeds {seeds}. Target: recovery within 3 reference periods to a final RMSE of at most "
        "0.03 rad on an ideal sensor; on a real one (noise, an encoder, a delay) to at most 0.05 rad "
        "from a nominal RMSE of at most 0.03 rad. Every case is listed, passing or not. The "
        "exact-model inverse (equation (1) with the true parameters, a pure feedforward: the bound "
        "of the comparison) is run once per case through the same scenario, measured by the same "
        "metrics; it is not judged.",
        "",
        "| case | RMSE final median / worst | recovery (s) median / worst | seeds passing | "
        "exact-model inverse: final, recovery (s) | why not |",
        "|---|---|---|---|---|---|",
    ]
    lines += [_suite_row(name, data["cases"][name]) for name in scenarios]
    lines += ["", "## Every case: RMSE per reference period", ""]
    lines += [
        "Each run's tracking RMSE over every reference period beside its recovery threshold (twice "
        "its nominal RMSE, dashed) and the exact-model inverse's (black); a run recovers in time "
        "when every period ending after the grey line is below its dashed line.",
        "",
    ]
    lines += [f"![{name}]({name}.png)" for name in scenarios if data["cases"][name]["runs"]]
    lines += ["", "## Every run", "", metrics_table(data["scenarios"]), ""]
    for name in scenarios:
        for s in seeds:
            key = f"{name}@seed{s}"
            if (out_dir / f"{key}.png").exists():
                lines.append(f"![{key}]({key}.png)")
    return lines


def write_suite_report(out_dir, data: dict, scenarios: dict) -> list[str]:
    """The suite's verdicts into ``data["cases"]``, a period-RMSE figure per case
    (``<case>.png``), ``summary.json`` and ``report.md`` in ``out_dir``; returns the report's lines.

    ``data``: the suite's summary (``seeds``, ``scenarios`` and ``exact_inverse`` by run name),
    so a report can be rebuilt from a ``summary.json`` and the suite's scenarios alone.
    """
    out_dir = Path(out_dir)
    data["cases"], verdicts = suite_cases(data, scenarios)
    case_figures(out_dir, data, scenarios, verdicts)
    write_json(out_dir / "summary.json", data)
    lines = suite_markdown(out_dir, data, scenarios)
    _write(out_dir, lines)
    return lines


def _seed_text(seeds: list[int]) -> str:
    if len(seeds) > 2 and seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}..{seeds[-1]}"
    return ", ".join(map(str, seeds))


def _sweep_cell(v) -> str:
    return "-" if v is None else f"{v:.4g}"


def _sweep_run_line(run: dict) -> str:
    """What this invocation of the sweep did: tasks run and skipped, wall time, throughput."""
    tpm = run.get("tasks_per_minute")
    return (
        f"This run: {run['tasks_run']} task(s) run, {run['tasks_skipped']} already done, "
        f"{run['wall_seconds']:.1f} s wall, "
        + (f"{tpm:.1f} tasks/min" if tpm else "no tasks run")
        + f" on {run['backend']}"
        + (f" ({run['workers']} workers)" if run.get("workers") else "")
        + "."
    )


def sweep_markdown(agg: dict) -> str:
    """``sweep.md``: per grid combination, each metric's median, quartiles, min and worst over
    seeds, from a sweep's aggregate (:func:`genfuzzy.sweep.aggregate`)."""
    lines = ["# genfuzzy sweep", ""]
    if not agg["complete"]:
        lines += [
            f"**Incomplete**: {agg['finished']} of {agg['tasks']} tasks finished"
            + (f" ({agg['reason']})" if agg.get("reason") else "")
            + "; `--resume` continues.",
            "",
        ]
    lines += [
        f"{agg['tasks']} tasks: {len(agg['combinations'])} combination(s) x "
        f"{len(agg['seeds'])} seed(s) "
        f"(seeds {_seed_text(agg['seeds'])}); {agg['finished']} finished, {agg['failures']} failed "
        "(status other than complete).",
        "",
    ]
    if agg.get("run"):
        lines += [_sweep_run_line(agg["run"]), ""]
    lines += [
        "Over seeds, per combination: median, interquartile range [q1, q3], min, worst (max; "
        "`missing` when a task gave no value, e.g. never recovered, which counts as worst).",
        "",
        "![rmse_final per combination](sweep.png)",
        "",
    ]
    for key in SUMMARY_KEYS:
        lines += [
            f"## {key}",
            "",
            "| combination | tasks | failed | median | q1 | q3 | min | worst |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for c in agg["combinations"]:
            s = c["metrics"][key]
            worst = _sweep_cell(s["worst"]) if not s["missing"] else f"missing ({s['missing']}/{s['n']})"
            lines.append(
                f"| {c['combination']} | {c['finished']}/{c['tasks']} | {c['failures']} | "
                f"{_sweep_cell(s['median'])} | {_sweep_cell(s['q1'])} | {_sweep_cell(s['q3'])} | "
                f"{_sweep_cell(s['min'])} | {worst} |"
            )
        lines.append("")
    failed = [f for c in agg["combinations"] for f in c["failed"]]
    if failed:
        lines += ["## Failed tasks", ""] + [f"- `{f['id']}`: {f['status']} ({f['reason']})" for f in failed]
        lines.append("")
    return "\n".join(lines)
