"""Pages generated when the site builds, from the code and from the committed results.

Sphinx calls :func:`write_pages` once, before it reads any source (``builder-inited``); it writes
Markdown files into ``docs/_generated/``, which the hand-written pages include. Nothing here is
committed output: the scenario keys come from the dataclasses, every results table from a
``summary.json`` (or study file) under ``docs/results/`` and ``docs/results/results.toml``, which
says which command produced it, when, from which commit and on which machine.

Run it alone to look at the pages without building the site::

    python docs/_ext/genfuzzy_docs.py
"""

from __future__ import annotations

import ast
import json
import math
import re
import statistics
import subprocess
import tomllib
from pathlib import Path

DOCS = Path(__file__).resolve().parents[1]
ROOT = DOCS.parent
RESULTS = DOCS / "results"
OUT = DOCS / "_generated"


#: The gallery's order: from identifying the inverse to running it, then the bridges.
GALLERY_ORDER = (
    "plot_identification.py",
    "plot_load_change.py",
    "plot_custom_scenario.py",
    "plot_regressor_lead.py",
    "plot_seed_sweep.py",
    "plot_gym_episode.py",
    "plot_fuzzylite.py",
    "plot_own_plant.py",
)


class GalleryOrder:
    """Sort key of the gallery's examples (sphinx-gallery's ``within_subsection_order``)."""

    def __init__(self, src_dir: str):
        self.src_dir = src_dir

    def __call__(self, filename: str) -> tuple:
        name = Path(filename).name
        return (GALLERY_ORDER.index(name) if name in GALLERY_ORDER else len(GALLERY_ORDER), name)

    def __repr__(self) -> str:  # sphinx-gallery compares configurations by their repr
        return "GalleryOrder"


def setup(app):
    app.connect("builder-inited", lambda app: write_pages())
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}


def _sensors_pages():
    """The real-sensor, compare-over-seeds and identification-peers pages (a module of their own)."""
    import genfuzzy_docs_sensors

    return genfuzzy_docs_sensors


def write_pages(out: Path = OUT) -> list[Path]:
    """Write every generated page into ``out``; returns the files written."""
    out.mkdir(parents=True, exist_ok=True)
    pages = {
        "scenario_keys.md": scenario_keys_page,
        "results_paper.md": paper_page,
        "results_compare.md": compare_page,
        "results_compare_seeds.md": lambda: _sensors_pages().compare_seeds_page(),
        "results_sensors.md": lambda: _sensors_pages().sensors_page(),
        "results_peers.md": lambda: _sensors_pages().peers_page(),
        "results_suite.md": suite_page,
        "results_identification.md": identification_page,
        "results_choices.md": choices_page,
        "results_views.md": views_page,
        "results_memory.md": memory_page,
        "results_plants.md": plants_page,
        "speed_bench.md": bench_page,
        "speed_online.md": online_bench_page,
    }
    written = []
    for name, page in pages.items():
        path = out / name
        text = page().rstrip() + "\n"
        if not path.exists() or path.read_text() != text:  # an unchanged file keeps Sphinx's cache
            path.write_text(text)
        written.append(path)
    return written


# --------------------------------------------------------------------------------------------
# formatting


def num(value, digits: int = 3) -> str:
    """A number to ``digits`` significant digits; None (never, missing) as a dash."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, int):
        return f"{value:,}"
    if not math.isfinite(value):
        return str(value)
    if value != 0 and (abs(value) >= 10 ** (digits + 2) or abs(value) < 1e-4):
        return f"{value:.{digits - 1}e}"
    text = f"{value:.{digits}g}"
    return f"{float(text):,.0f}" if "e" in text else text


def seconds(value) -> str:
    return "never" if value is None else f"{value:g}"


def med_worst(values, fmt=num) -> str:
    """``median / worst`` with None counted as worse than any number (never recovered)."""
    if not values:
        return "-"
    ordered = sorted(values, key=lambda v: math.inf if v is None else v)
    n = len(ordered)
    middle = ordered[(n - 1) // 2 : n // 2 + 1]
    median = None if None in middle else statistics.mean(middle)
    return f"{fmt(median)} / {fmt(ordered[-1])}"


def table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(cell) for cell in row) + " |" for row in rows]
    return "\n".join(lines)


def image(path: str, alt: str) -> str:
    """A figure from docs/results, by its path relative to docs/results."""
    return f"```{{figure}} /results/{path}\n:alt: {alt}\n:width: 100%\n\n{alt}\n```"


# --------------------------------------------------------------------------------------------
# provenance


def sources() -> dict:
    return tomllib.loads((RESULTS / "results.toml").read_text())


def git_log(path: Path) -> tuple[str, str] | None:
    """(short commit, date) of the last commit that touched ``path`` (following renames)."""
    try:
        out = subprocess.run(
            ["git", "log", "-1", "--follow", "--format=%h %cs", "--", str(path)],
            cwd=ROOT,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.split()
    except (OSError, subprocess.CalledProcessError):
        return None
    return (out[0], out[1]) if len(out) == 2 else None


def provenance(key: str, recorded: dict | None = None) -> str:
    """Where a result comes from: command, date, commit, machine.

    ``recorded`` holds what the result file records about itself (the benchmark does); the rest
    comes from ``results.toml`` and, for commit and date, from ``git log`` of the file.
    """
    entry = sources()[key]
    recorded = recorded or {}
    lines = [f"- command: `{entry['command']}`"]
    if "commit" in recorded:
        lines.append(f"- commit and date: `{recorded['commit']}`, {recorded['date']} (recorded in the file)")
    elif "commit" in entry:
        lines.append(
            f"- commit and date: `{entry['commit']}`, {entry['date']} (the commit that added this result, "
            "from git log of the file; the summary does not record them)"
        )
    else:
        found = git_log(RESULTS / entry["file"])
        when = f"`{found[0]}`, {found[1]}" if found else "unknown (no git history here)"
        lines.append(
            f"- commit and date: {when} (from git log of the file; the summary does not record them)"
        )
    machine = recorded.get("machine") or entry.get("machine", "not recorded")
    lines.append(f"- machine: {machine}")
    lines.append(f"- file: `docs/results/{entry['file']}`")
    if "note" in entry:
        lines.append(f"- note: {entry['note']}")
    return "\n".join(lines)


def load(path: str):
    return json.loads((RESULTS / path).read_text())


# --------------------------------------------------------------------------------------------
# scenario keys


def scenario_keys_page() -> str:
    from genfuzzy.scenarios import setting_rows

    head = (
        "Every key a scenario file accepts, with its default, allowed range and unit, generated from "
        "the configuration dataclasses (`genfuzzy.scenarios.setting_rows`) when the site builds. A "
        "`[[disturbance]]` table holds `time` and any `plant` keys it changes.\n\n"
    )
    body = table(
        ["key", "default", "range", "unit", "meaning"],
        [
            [f"`{r['key']}`", f"`{_toml(r['default'])}`", r["range"], r["unit"], r["doc"]]
            for r in setting_rows()
        ],
    )
    return head + body


def _toml(value) -> str:
    if value is None:
        return "none"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, tuple):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return f"{value:g}" if isinstance(value, float) else str(value)


# --------------------------------------------------------------------------------------------
# results: the paper's experiments


def _by_name(scenarios: dict) -> dict:
    groups: dict = {}
    for key, summary in scenarios.items():
        name = key.split("@", 1)[0]
        groups.setdefault(name, []).append(summary)
    return groups


def exact_inverse_finals() -> dict:
    """Final RMSE of the exact-model inverse per mass (the bound; it reads no measurement)."""
    scenarios = load("compare/summary.json")["scenarios"]
    return {
        name.split("-")[1]: s["rmse_final"] for name, s in scenarios.items() if name.endswith("exact-inverse")
    }


def paper_page() -> str:
    summary = load("paper/summary.json")
    groups = _by_name(summary["scenarios"])
    seeds = summary["seeds"]
    rows = []
    labels = {
        "nominal": "nominal, 2 kg (Fig. 10)",
        "mass-3kg": "2 -> 3 kg (Figs. 11-12)",
        "mass-4kg": "2 -> 4 kg (Figs. 13-14)",
        "mass-1kg": "2 -> 1 kg (Figs. 15-16)",
        "mass-3kg-frozen": "2 -> 3 kg, identifier frozen",
        "mass-4kg-frozen": "2 -> 4 kg, identifier frozen",
        "mass-1kg-frozen": "2 -> 1 kg, identifier frozen",
    }
    for name, label in labels.items():
        runs = groups[name]
        nominal = "rmse_final" if name == "nominal" else "rmse_nominal"
        rows.append(
            [
                label,
                med_worst([r[nominal] for r in runs]),
                "-" if name == "nominal" else med_worst([r["rmse_after_change"] for r in runs]),
                med_worst([r["rmse_final"] for r in runs]),
                "-" if name == "nominal" else med_worst([r["recovery_time_s"] for r in runs], seconds),
                med_worst([r["max_abs_voltage"] for r in runs]),
                med_worst([r["catch_samples"] for r in runs]),
                str(sum(len(r["change_detections"]) for r in runs)),
            ]
        )
    text = [
        provenance("paper"),
        "",
        f"Median / worst over seeds {seeds[0]}-{seeds[-1]}; tracking RMSE in rad over full 20 s reference "
        "periods; the mass changes from 2 kg at t = 60 s and the run ends at 200 s. *nominal* is the "
        "period 40-60 s (for the nominal run: its last period), *after change* the first period after the "
        "change, *final* the last. *caught*: samples on which the catch braked; *detections*: change "
        "detections over all seeds.",
        "",
        table(
            [
                "scenario",
                "RMSE nominal",
                "after change",
                "final",
                "recovery (s)",
                "max abs V",
                "caught",
                "detections",
            ],
            rows,
        ),
        "",
    ]
    bound = exact_inverse_finals()
    ratio_rows = []
    for mass in ("3kg", "4kg", "1kg"):
        adaptive = [r["rmse_final"] for r in groups[f"mass-{mass}"]]
        frozen = [r["rmse_final"] for r in groups[f"mass-{mass}-frozen"]]
        ratios = [a / bound[mass] for a in adaptive]
        ratio_rows.append(
            [
                f"2 -> {mass[:-2]} kg",
                ", ".join(f"{x:.2f}" for x in ratios),
                f"{statistics.median(ratios):.2f}",
                f"{sum(x <= 2 for x in ratios)} of {len(ratios)}",
                f"{min(f / a for f, a in zip(frozen, adaptive, strict=True)):,.0f}x",
            ]
        )
    text += [
        "Final RMSE against the exact-model inverse's (the bound, from the compare run below), and "
        "how much worse the frozen identifier ends:",
        "",
        table(
            ["change", "final / bound, per seed", "median", "within 2x", "frozen / adaptive (least)"],
            ratio_rows,
        ),
        "",
        "The same scenarios over seeds 5-9:",
        "",
        provenance("paper-seeds5-9"),
        "",
        seeds_5_9_table(),
        "",
        image("paper/mass-3kg@seed0.png", "2 -> 3 kg at 60 s, seed 0: the whole run."),
        "",
    ]
    ident = summary["identification"]
    text += [
        "Offline identification in the same run (Figs. 6-9; seed 0, 1800 generations, validation on a "
        "fresh excitation):",
        "",
        table(
            ["configuration", "train NRMSE", "validation NRMSE", "ms per generation"],
            [
                [
                    name,
                    num(ident[name]["train_nrmse"]),
                    num(ident[name]["validation_nrmse"]),
                    num(ident[name]["ms_per_generation"]),
                ]
                for name in ("paper", "default")
            ],
        ),
    ]
    return "\n".join(text)


def seeds_5_9_table() -> str:
    runs: dict = {}
    pattern = re.compile(r"(\w+)=(\[[^\]]*\]|\S+)")
    for line in (RESULTS / "paper" / "seeds5-9.log").read_text().splitlines():
        if line.startswith("#"):  # the provenance line
            continue
        fields = dict(pattern.findall(line))
        if fields:
            runs.setdefault(float(fields["m"]), []).append(fields)
    rows = []
    for mass in (3.0, 4.0, 1.0):
        r = runs[mass]
        ratios = [float(f["x"]) for f in r]
        rows.append(
            [
                f"2 -> {mass:g} kg",
                med_worst([float(f["final"]) for f in r]),
                med_worst([float(f["rec"]) for f in r], seconds),
                f"{statistics.median(ratios):.2f} ({sum(x <= 2 for x in ratios)} of {len(r)} within 2x)",
                med_worst([float(f["nom"]) for f in r]),
                str(sum(int(f["turns"]) for f in r)),
            ]
        )
    return table(
        ["change", "final", "recovery (s)", "final / bound, median", "nominal (40-60 s)", "full turns"], rows
    )


#: The compare variants' names in the tables.
VARIANT_LABELS = {
    "genfuzzy": "genfuzzy (default)",
    "paper-preset": "the paper's exact configuration",
    "frozen": "identifier frozen",
    "pid": "PID tuned at 2 kg",
    "exact-inverse": "exact-model inverse",
    "adaptive-physics": "adaptive, equation (1)'s basis (RLS)",
    "adaptive-linear": "adaptive, linear in genfuzzy's rows (RLS)",
}


def compare_page() -> str:
    scenarios = load("compare/summary.json")["scenarios"]
    rows = []
    for mass in ("3kg", "4kg", "1kg"):
        for variant, label in VARIANT_LABELS.items():
            if f"mass-{mass}-{variant}" not in scenarios:  # the adaptive rows are in compare-seeds
                continue
            s = scenarios[f"mass-{mass}-{variant}"]
            final = num(s["rmse_final"]) if s["status"] == "complete" else s["status"]
            rows.append(
                [
                    f"2 -> {mass[:-2]} kg",
                    label,
                    num(s["rmse_nominal"]),
                    num(s["rmse_after_change"]),
                    final,
                    seconds(s["recovery_time_s"]),
                ]
            )
    return "\n".join(
        [
            provenance("compare"),
            "",
            "Seed 0, 200 s, the mass changes at 60 s; RMSE in rad per 20 s period. PID: gains Kp 5 V/rad, "
            "Ki 20 V/(rad s), Kd 5 V s/rad, the best of a grid of 125 at 2 kg (`scripts/tune_pid.py`). "
            "Exact-model inverse: equation (1) with the true parameters, told of every change. A recovery "
            "counted for a run whose nominal tracking already fails means nothing (the paper's "
            "configuration).",
            "",
            table(["change", "controller", "RMSE nominal", "after change", "final", "recovery (s)"], rows),
            "",
            image(
                "compare/compare-mass-4kg.png", "2 -> 4 kg at 60 s: every controller through the same loop."
            ),
        ]
    )


def _given(table: dict, prefix: str = "") -> list[str]:
    """A scenario file's settings as ``key = value`` (tables flattened, disturbances by number)."""
    out = []
    for key, value in table.items():
        if isinstance(value, dict):
            out += _given(value, f"{prefix}{key}.")
        elif isinstance(value, list) and value and isinstance(value[0], dict):
            for i, entry in enumerate(value):
                out += _given(entry, f"{prefix}{key}[{i}].")
        else:
            out.append(f"`{prefix}{key} = {_toml(value)}`")
    return out


def plants_page() -> str:
    data = load("plants/summary.json")
    recorded = {k: data[k] for k in ("commit", "date", "machine")}
    rows, given = [], []
    for p in data["plants"].values():
        fuzzy = p["fuzzy"].values()
        n = len(p["fuzzy"])
        rows.append(
            [p["label"], f"fuzzy inverse ({n} seeds: median / worst)"]
            + [med_worst([r[k] for r in fuzzy]) for k in ("rmse_nominal", "rmse_after_change", "rmse_final")]
            + [med_worst([r["recovery_time_s"] for r in fuzzy], seconds)]
        )
        if "fuzzy_feedback" in p:
            fb = p["fuzzy_feedback"]
            runs = fb["runs"].values()
            rows.append(
                [
                    "",
                    f"fuzzy + feedback Kp {num(fb['gains']['kp'])}, Kd {num(fb['gains']['kd'])} (median / worst)",
                ]
                + [
                    med_worst([r[k] for r in runs])
                    for k in ("rmse_nominal", "rmse_after_change", "rmse_final")
                ]
                + [med_worst([r["recovery_time_s"] for r in runs], seconds)]
            )
        pid = p["pid_tuning"]
        for ctrl, label in (
            ("pid", f"PID tuned once (Kp {num(pid['kp'])}, Ki {num(pid['ki'])}, Kd {num(pid['kd'])})"),
            ("exact", "exact-model inverse"),
        ):
            r = p[ctrl]
            final = num(r["rmse_final"]) if r["status"] == "complete" else r["status"]
            rows.append(
                [
                    "",
                    label,
                    num(r["rmse_nominal"]),
                    num(r["rmse_after_change"]),
                    final,
                    seconds(r["recovery_time_s"]),
                ]
            )
        settings = [s for s in _given(p["given"]) if not s.startswith("`duration") and "disturbance" not in s]
        change = [s for s in _given(p["given"]) if "disturbance" in s]
        given.append(
            f"- {p['label']}, `{p['file']}`: "
            + (", ".join(settings) or "nothing")
            + "; the change: "
            + ", ".join(change)
        )
    return "\n".join(
        [
            provenance("plants", recorded),
            "",
            "RMSE in the plant's output unit (m for the tanks, rad otherwise) per 20 s reference period, "
            "over 200 s with the change at 100 s; recovery in s ('never': not back within twice the "
            "nominal error before the end). PID and the exact-model inverse have no random stream: one "
            "run each.",
            "",
            table(
                ["plant (change)", "controller", "RMSE nominal", "after change", "final", "recovery (s)"],
                rows,
            ),
            "",
            "What each scenario file gives (everything else is the library's default):",
            "",
            *given,
        ]
    )


def suite_page() -> str:
    first = load("suite/summary.json")
    second = load("suite-seeds5-9/summary.json")
    rows = []
    for case, c in first["cases"].items():
        c2 = second["cases"].get(case)  # the sensor cases have no run over seeds 5-9
        bound = c["exact_inverse"]
        rows.append(
            [
                case,
                f"{c['passing']} of {c['runs']}",
                "-" if c2 is None else f"{c2['passing']} of {c2['runs']}",
                f"{num(c['rmse_final']['median'])} / {num(c['rmse_final']['worst'])}",
                f"{seconds(c['recovery_time_s']['median'])} / {seconds(c['recovery_time_s']['worst'])}",
                f"{num(bound['rmse_final'])} / {seconds(bound['recovery_time_s'])}",
            ]
        )
    passing = sum(c["passing"] for c in first["cases"].values())
    runs = sum(c["runs"] for c in first["cases"].values())
    passing2 = sum(c["passing"] for c in second["cases"].values())
    runs2 = sum(c["runs"] for c in second["cases"].values())
    reasons = [
        f"- **{case}** (seeds 0-4): {c['reasons']}" for case, c in first["cases"].items() if c["reasons"]
    ]
    reasons += [
        f"- **{case}** (seeds 5-9): {c['reasons']}" for case, c in second["cases"].items() if c["reasons"]
    ]
    figures = [image(f"suite/{case}.png", f"{case}, seeds 0-4: RMSE per period.") for case in first["cases"]]
    return "\n".join(
        [
            provenance("suite"),
            "",
            provenance("suite-seeds5-9"),
            "",
            f"A run passes when it recovers within 3 periods (60 s) to a final RMSE of at most 0.03 rad "
            f"(0.05 rad on a real sensor, from a nominal RMSE of at most 0.03 rad). **{passing} of {runs}** "
            f"runs pass over seeds 0-4, **{passing2} of {runs2}** over seeds 5-9 (the cases it holds). Final RMSE (rad) and recovery (s): median / worst; "
            "the bound is the exact-model inverse through the same case (one run serves every seed: it reads "
            "no measurement).",
            "",
            table(
                [
                    "case",
                    "passing, seeds 0-4",
                    "seeds 5-9",
                    "final RMSE",
                    "recovery (s)",
                    "bound: final / recovery",
                ],
                rows,
            ),
            "",
            "Why the late runs are late (each late period's RMSE beside the bound's there):",
            "",
            *reasons,
            "",
            "Every run's RMSE per reference period against its threshold and the bound's:",
            "",
            *figures,
        ]
    )


def identification_page() -> str:
    paper = load("identification/paper-configurations.json")["table"]
    short = load("identification/study-200.json")["table"]["default-online"]
    long = load("identification/study-1800.json")["table"]["default"]
    rows = [
        ["the paper's: its regressor, 60 constant rules, pure GA, its GA preset", paper["paper"]],
        ["the paper's system, output centers by least squares (hybrid)", paper["paper-hybrid"]],
        ["default: six lags, lead 3, 10 first-order rules, hybrid", short],
        ["default", long],
    ]
    body = [
        [
            label,
            str(t["generations"]),
            f"{num(t['validation_nrmse_median'])} / {num(t['validation_nrmse_worst'])}",
            num(t["train_nrmse_median"]),
            num(t["ms_per_generation_median"]),
        ]
        for label, t in rows
    ]
    reach = paper["paper-hybrid"].get("generations_to_paper_final_cost")
    floor = load("identification/inverse-floor.json")
    frows = []
    for mass in sorted({r["mass"] for r in floor["rows"]}):
        rs = {(r["lags"], r["lead"]): r for r in floor["rows"] if r["mass"] == mass}
        frows.append(
            [f"{mass:g} kg"]
            + [num(rs[k]["tracking_rmse_last_period"], 2) for k in ((4, 1), (4, 2), (6, 3), (8, 4))]
            + [num(next(iter(rs.values()))["exact_inverse_rmse_last_period"], 2)]
        )
    return "\n".join(
        [
            provenance("identification-paper"),
            "",
            provenance("identification-200"),
            "",
            provenance("identification-1800"),
            "",
            "120 s of excitation for training, a fresh 120 s realization for validation, seeds 0-4; "
            "NRMSE = RMSE / standard deviation of the target voltage (about 9.5 V).",
            "",
            table(
                [
                    "configuration",
                    "generations",
                    "validation NRMSE (median / worst)",
                    "train NRMSE",
                    "ms/gen",
                ],
                body,
            ),
            "",
            f"The hybrid mode reaches the pure GA's training cost after 1800 generations within "
            f"{', '.join(map(str, reach))} generations (per seed)."
            if reach
            else "",
            "",
            "A structured least-squares inverse beside it: equation (1)'s own terms on rows of sampled "
            "angles, fitted to the exact-model inverse's closed-loop data and used as the feedforward "
            "(tracking RMSE over the last period, rad):",
            "",
            provenance("inverse-floor"),
            "",
            table(
                [
                    "mass",
                    "y(k..k-3) -> u(k-1)",
                    "y(k..k-3) -> u(k-2)",
                    "y(k..k-5) -> u(k-3)",
                    "y(k..k-7) -> u(k-4)",
                    "exact inverse",
                ],
                frows,
            ),
        ]
    )


def choices_variants() -> dict:
    """``VARIANTS`` of scripts/choices_study.py, read without importing the script."""
    tree = ast.parse((ROOT / "scripts" / "choices_study.py").read_text())
    for node in tree.body:
        target = getattr(node, "target", None) or (node.targets[0] if isinstance(node, ast.Assign) else None)
        if isinstance(target, ast.Name) and target.id == "VARIANTS":
            return ast.literal_eval(node.value)
    raise LookupError("scripts/choices_study.py defines no VARIANTS")


def choices_page() -> str:
    study = load("choices/choices.json")
    variants = choices_variants()
    by_settings = {json.dumps(c["settings"], sort_keys=True): c for c in study["combinations"]}
    metrics = ("rmse_nominal", "rmse_after_change", "rmse_final", "recovery_time_s", "ms_per_sample")
    rows = []
    for label, (what, settings) in variants.items():
        comb = by_settings.get(json.dumps(settings, sort_keys=True))
        if comb is None or not comb["finished"]:
            continue
        cells = []
        for metric in metrics:
            st = comb["metrics"][metric]
            fmt = seconds if metric == "recovery_time_s" else (lambda v: num(v, 2))
            median = st["median"]
            worst = st["worst"]
            cells.append(f"{fmt(median)} / {fmt(worst)}")
        rows.append([f"`{label}`", what, *cells])
    return "\n".join(
        [
            provenance("choices"),
            "",
            "One setting changed at a time from the defaults, on the hardest of the paper's changes for the "
            "recovery, 2 -> 4 kg at 60 s, run for 140 s (so *final* is the fourth period after the change, "
            f"120-140 s); seeds {study['seeds'][0]} and {study['seeds'][-1]} for every variant, median / worst. "
            "RMSE in rad.",
            "",
            table(
                ["variant", "what it tests", "nominal", "after change", "final", "recovery (s)", "ms/sample"],
                rows,
            ),
            "",
            image("choices/choices.png", "Final RMSE per variant (both seeds)."),
            "",
            "Generations per sample over the paper's full 200 s runs (seeds 0-4):",
            "",
            provenance("choices-gps-1"),
            "",
            "With the screen and the sliding sums: 4 children fully fitted throughout (seeds 0-9), and "
            "one generation per sample (the first four 3 kg runs); the design notes' "
            "[search](design.md#the-search-4-children-fully-fitted-8-for-10-s-after-a-detected-change) "
            "compares them with the default:",
            "",
            provenance("choices-full-fits-4"),
            "",
            provenance("choices-gps-1-sums"),
        ]
    )


def views_page() -> str:
    s = load("views/summary.json")["scenarios"]["mass-3kg"]
    return "\n".join(
        [
            provenance("views"),
            "",
            f"200 s, the mass changes from 2 to 3 kg at 60 s, seed 0: nominal {num(s['rmse_nominal'])} rad, "
            f"first period after the change {num(s['rmse_after_change'])}, final {num(s['rmse_final'])}, "
            f"recovery {seconds(s['recovery_time_s'])} s, change detected at "
            f"{', '.join(f'{t:.2f}' for t in s.get('change_detections', [])) or 'no time'} s.",
            "",
            image(
                "views/mass-3kg-identifier-cost.png", "The identifier's best cost on its window, per sample."
            ),
            "",
            image(
                "views/mass-3kg-rules.png",
                "Membership functions after the warm start, before the change and at the end.",
            ),
            "",
            image("views/mass-3kg-firing.png", "Normalized firing of every rule for the controller's query."),
        ]
    )


def memory_page() -> str:
    rows = []
    for path in ("memory/frozen.json", "memory/learning.json"):
        data = load(path)
        for run in data["runs"]:
            rows.append(
                [
                    "frozen" if data["generations_per_sample"] == 0 else "learning",
                    f"{run['hours']:g} h ({run['samples']:,} samples)",
                    num(run["peak_rss_mb"], 4),
                    num(run["peak_rss_loop_mb"], 4),
                    num(run["ms_per_sample"], 3),
                ]
            )
    return "\n".join(
        [
            provenance("memory-frozen"),
            "",
            provenance("memory-learning"),
            "",
            table(["identifier", "run", "peak RSS (MB)", "peak RSS in the loop (MB)", "ms/sample"], rows),
        ]
    )


# --------------------------------------------------------------------------------------------
# speed


def under_load() -> str:
    """The suite's per-sample times: what the default does when it shares its cores."""
    runs = [
        s
        for s in load("suite/summary.json")["scenarios"].values()
        if s.get("sample_ms_p99") is not None and s["settings"]["dt"] == 0.05
    ]
    p99 = [s["sample_ms_p99"] for s in runs]
    late = [s["overrun_samples"] for s in runs]
    return (
        f"**Under load**: in the committed suite run (`{sources()['suite']['command']}`, two runs at a "
        f"time on two cores beside other work) the 99th percentile of a sample's time was "
        f"{min(p99):.0f}-{max(p99):.0f} ms over the {len(runs)} runs at dt = 50 ms, and up to "
        f"{max(late):,} of a run's samples took longer than dt."
    )


def _bench_recorded(m: dict, versions: bool) -> dict:
    """What a benchmark file records about its run (``m``: its ``machine``), for :func:`provenance`."""
    libs = (
        (", Python " + m["python"] + ", " + ", ".join(f"{k} {v}" for k, v in m["versions"].items()))
        if versions
        else ""
    )
    return {
        "commit": m["git_commit"],
        "date": m["date"][:10],
        "machine": f"{m['cpu']}, {m['logical_cpus']} logical CPUs{libs}; load average "
        f"{m['load_average_1min']:.2f} at the start, BLAS and numba on one thread",
    }


def bench_page() -> str:
    bench = load("bench/bench.json")
    m = bench["machine"]
    recorded = _bench_recorded(m, versions=True)
    gen = bench["generation"]
    ms = gen["ms_per_generation"]
    detail = gen["detail"]
    ratios = gen["ratios"]
    floor = gen["floor"]
    gen_rows = [
        [name, num(ms[name]), num(detail[name]["min_ms"]), f"{ms[name] / ms['genfuzzy']:.1f}x"]
        for name in ("genfuzzy", "numpy", "deap", "pygad")
    ]
    gen_rows.append(
        [
            f"dense floor ({floor['gflops_single_core']:.1f} GFLOP/s, one core)",
            num(floor["floor_ms"]),
            "-",
            f"{floor['floor_ms'] / ms['genfuzzy']:.2f}x",
        ]
    )
    online = bench["online"]
    on_rows = [
        [str(r["generations_per_sample"]), num(r["ms_per_sample"]), f"{r['real_time_ratio']:.1f}x"]
        for r in online["runs"].values()
    ]
    for name, r in online.get("variants_1_generation", {}).items():
        if "ms_per_sample" in r:
            on_rows.append(
                [f"1 ({name.replace('_', ' ')})", num(r["ms_per_sample"]), f"{r['real_time_ratio']:.1f}x"]
            )
    fit = online["linear_fit_ms"]
    jit = bench["jit"]
    scaling = bench["scaling"]["series"]
    exps = ", ".join(
        f"{axis} {s['exponent']:.2f}"
        for axis, s in scaling.items()
        if "exponent" in s and axis in ("W", "R", "P")
    )
    settings = gen["settings"]
    return "\n".join(
        [
            provenance("bench", recorded),
            "",
            f"**One GA generation on the peers' task** (R = {settings['R']} rules, n = {settings['n']} inputs, "
            f"W = {settings['W']} rows, population {settings['population']}, {settings['children']} children; "
            f"median of {detail['genfuzzy']['n']} generations for genfuzzy, {detail['numpy']['n']} for each "
            "peer, all in the same process). The peers' code is `../shared/peers/bench_peers.py`: plain NumPy, "
            "DEAP and PyGAD running the same cost on the same data; genfuzzy's cost matches theirs to "
            f"{gen['check_vs_peers_mse_population']['last_children_max_rel_diff']:.1e} (relative).",
            "",
            table(["implementation", "median ms", "min ms", "time / genfuzzy's"], gen_rows),
            "",
            f"Fastest peer ({ratios['fastest_peer']}) over genfuzzy: **{ratios['fastest_peer_over_genfuzzy']:.1f}x**; "
            f"genfuzzy over the dense floor (the generation's flops at this core's matrix-multiply rate): "
            f"{ratios['genfuzzy_over_floor']:.2f} (the cost kernel alone "
            f"{ratios['population_cost_only_over_floor']:.2f}).",
            "",
            f"**The online loop** ({online['scenario']['duration']:g} s at dt = {online['dt_s'] * 1e3:g} ms with the "
            "default identifier, ms per sample, and how much faster than real time):",
            "",
            table(["generations per sample", "ms per sample", "faster than real time"], on_rows),
            "",
            f"A linear fit gives {fit['intercept']:.2f} ms + {fit['per_generation']:.2f} ms per generation: "
            f"{online['generations_per_sample_fitting_dt']} generations per sample fit in dt = 50 ms.",
            "",
            under_load(),
            "",
            f"**Compilation** (numba, first call of the cost kernel in a fresh interpreter): "
            f"{jit['cold']['first_call_s']:.1f} s with a cold cache, {jit['warm']['first_call_s']:.2f} s warm "
            "(`cache=True`: paid once per machine).",
            "",
            f"**`genfuzzy paper --quick`**: {bench['paper']['quick']['seconds']:.0f} s with one worker.",
            "",
            f"**Scaling** of one cost evaluation, exponent k of ms ~ x^k: {exps}.",
            "",
            image(
                "bench/scaling.png", "Cost of one population evaluation against window, rules and population."
            ),
        ]
    )


def _floor_lines(fl) -> list:
    """The default's floor (its three largest kernels alone, at this machine's library rates)."""
    if not fl:
        return []
    per, units = fl["chromosomes_per_sample"], fl["units_us"]
    rows = [
        [
            "full fits over the rows",
            num(per["least_squares"]),
            "pair product + Cholesky",
            f"{num(units['pair_product'])} + {num(units['cholesky'])}",
        ],
        ["survivors from their sums", num(per["survivors_from_sums"]), "Cholesky", num(units["cholesky"])],
        ["screens", num(per["screen"]), "the screen's firing", num(units["screen_firing"])],
    ]
    return [
        "",
        f"**The floor**: the default's sample if it were only its three largest kernels, each at "
        f"the rate of the library or kernel that does it on this machine (BLAS, LAPACK, the "
        f"screen's compiled firing), with no other arithmetic and no bookkeeping: "
        f"**{num(fl['floor_ms'])} ms**, {fl['floor_over_paper_identifier_median']:.2f}x the paper "
        f"identifier's whole median sample; {num(fl['floor_ms_float32_product'])} ms with the pair "
        f"product in single precision ({num(fl['pair_product_float32_us'])} us). Per sample:",
        "",
        table(["part", "chromosomes per sample", "kernel", "us each"], rows),
    ]


def online_bench_page() -> str:
    """Sections 6-8 of the benchmark: the online controllers side by side, the split, growth, load."""
    bench = load("bench/online.json")
    m = bench["machine"]
    recorded = _bench_recorded(m, versions=False)
    c = bench["controller"]
    labels = {
        "default": "default (2 generations per sample, 4 full fits of 40 children each, survivors from their sums)",
        "previous_default": "previous default: 8 full fits of 40 children in every generation",
        "without_sliding_sums": "default without the survivors' sliding sums (every fit over the rows)",
        "every_child_fitted": "earlier default: every child fully fitted, every fit over the rows",
        "one_generation": "default at 1 generation per sample",
        "paper_identifier": "the paper's identifier",
    }
    rows = [
        [labels.get(k, k), num(r["median_ms"]), num(r["p99_ms"]), num(r["max_ms"]), str(r["samples_over_dt"])]
        for k, r in c["runs"].items()
    ]
    parts = c["split"]["parts_ms"]
    split_rows = [[k.replace("_", " "), num(v)] for k, v in parts.items()]
    growth = bench["growth"]["series"]
    g_rows = [
        [axis, ", ".join(f"{p[axis]}: {num(p['median_ms'])}" for p in s["points"]), f"{s['exponent']:.2f}"]
        for axis, s in growth.items()
    ]
    out = [
        provenance("bench-online", recorded),
        "",
        f"**The online controllers side by side** ({c['scenario']['duration']:g} s nominal run at dt = 50 ms, "
        f"one after another in one process, in {c.get('rounds', 1)} rounds of every controller in turn; "
        "wall ms per sample, medians over the rounds, the largest max, the samples over dt of all rounds):",
        "",
        table(["controller", "median", "p99", "max", "samples over dt"], rows),
        "",
        f"The default's median is {c['default_over_paper_identifier_median']:.1f}x the paper identifier's. "
        "Where the default's sample goes (mean ms per sample):",
        "",
        table(["part", "ms"], split_rows),
        *_floor_lines(c.get("floor")),
        "",
        "**Growth** of the default's median ms per sample, one setting changed at a time from window 400, "
        "10 rules, 6 inputs (exponent k of ms ~ x^k):",
        "",
        table(["setting", "points (median ms)", "k"], g_rows),
    ]
    loads = [ld for ld in (bench.get("load"), bench.get("load_command")) if ld]
    if loads:
        rows = [
            [
                f"`{' '.join(ld['command'])}`"
                if ld.get("command")
                else f"{ld['busy_processes']} busy processes",
                f"{ld['run']['samples_over_dt']} of {ld['run']['samples']:,}",
                num(ld["run"]["median_ms"]),
                num(ld["run"]["p99_ms"]),
                num(ld["run"]["max_ms"]),
            ]
            for ld in loads
        ]
        out += [
            "",
            f"**Under load**: the default in a 200 s run with the mass changing to 1 kg at 60 s, on the "
            f"{m['logical_cpus']} cores beside other work:",
            "",
            table(["beside it", "samples over dt", "median ms", "p99 ms", "max ms"], rows),
        ]
    return "\n".join(out)


if __name__ == "__main__":
    for path in write_pages():
        print(path.relative_to(ROOT))
