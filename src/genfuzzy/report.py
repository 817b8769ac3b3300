"""``report.md``: the page a person reads first (metrics table, figures, settings)."""

from __future__ import annotations

import json
import statistics
from pathlib import Path

__all__ = ["metrics_table", "write_run_report", "write_paper_report", "seed_statistics"]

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


#: A run's figures, ``<name><suffix>.png``, in report order; the last three only with ``--views``.
FIGURE_SUFFIXES = ("", "-after-change", "-converged", "-rules", "-firing", "-identifier-cost")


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


def seed_statistics(summaries: dict, key: str) -> dict:
    """Median and worst (max; None counts as worst) of a metric per scenario over seeds.

    Keys of ``summaries`` are ``name@seedN``.
    """
    groups: dict = {}
    for k, s in summaries.items():
        name = k.split("@", 1)[0]
        groups.setdefault(name, []).append(s.get(key))
    out = {}
    for name, vals in groups.items():
        finite = [v for v in vals if v is not None]
        out[name] = {
            "median": statistics.median(finite) if finite else None,
            "worst": None if (len(finite) < len(vals) or not finite) else max(finite),
            "n": len(vals),
            "missing": len(vals) - len(finite),
        }
    return out


def write_run_report(out_dir, data: dict, title: str) -> Path:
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
        for suffix in FIGURE_SUFFIXES:
            f = out_dir / f"{name}{suffix}.png"
            if f.exists():
                lines.append(f"![{name}{suffix}]({f.name})")
        lines += ["", "Settings:", "", "```json", json.dumps(s.get("settings"), indent=1), "```", ""]
    path = out_dir / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def write_paper_report(out_dir, data: dict, scenarios: dict, seeds) -> Path:
    out_dir = Path(out_dir)
    lines = ["# genfuzzy paper: Ali & Abd (2005) reproduced with genfuzzy's defaults", ""]
    if not data.get("complete", False):
        lines += [f"**Incomplete**: {data.get('reason', 'some scenario did not complete')}", ""]
    lines += [f"Seeds: {list(seeds)}. Total wall time: {data.get('seconds', 0):.1f} s.", ""]
    lines += ["## Identification (Figs. 6-9)", ""]
    if data.get("identification"):
        lines += [
            "| configuration | generations | train NRMSE | validation NRMSE | validation RMSE (V) | s |",
            "|---|---|---|---|---|---|",
        ]
        for name, s in data["identification"].items():
            lines.append(
                f"| {name} | {s['generations']} | {s['train_nrmse']:.4f} | {s['validation_nrmse']:.4f}"
                f" | {s['validation_rmse']:.3f} | {s['seconds']:.1f} |"
            )
        lines.append("")
        for name in data["identification"]:
            for suffix in (
                "gen5",
                "gen20",
                f"gen{data['identification'][name]['generations']}",
                "validation",
                "cost",
            ):
                f = out_dir / f"identification-{name}-{suffix}.png"
                if f.exists():
                    lines.append(f"![identification {name} {suffix}]({f.name})")
            lines.append("")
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
        lines += [
            "### Over seeds (median / worst)",
            "",
            "| scenario | RMSE nominal | RMSE after change | RMSE final | recovery (s) |",
            "|---|---|---|---|---|",
        ]
        stats = {
            k: seed_statistics(data["scenarios"], k)
            for k in ("rmse_nominal", "rmse_after_change", "rmse_final", "recovery_time_s")
        }
        for name in stats["rmse_final"]:
            changed = stats["rmse_after_change"][name]["median"] is not None
            cells = []
            for k in ("rmse_nominal", "rmse_after_change", "rmse_final", "recovery_time_s"):
                st = stats[k][name]
                if k in ("rmse_after_change", "recovery_time_s") and not changed:
                    cells.append("-")  # no change in this scenario
                    continue
                cells.append(f"{_fmt(st['median'])} / {_fmt(st['worst'])}")
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
        lines.append("")
    for name in data["scenarios"]:
        for suffix in FIGURE_SUFFIXES:
            f = out_dir / f"{name}{suffix}.png"
            if f.exists():
                lines.append(f"![{name}{suffix}]({f.name})")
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
    path = out_dir / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path
