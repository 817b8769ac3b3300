"""The ``genfuzzy`` command: all printing lives here.

Invalid settings are rejected before anything runs, with one line naming the setting and what is
allowed, and exit code 2. SIGINT and SIGTERM stop a run cleanly: everything produced so far is
written and ``summary.json`` says ``"complete": false``.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import os
import signal
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

__all__ = ["main"]


class UsageError(ValueError):
    """A bad setting or argument: exit code 2, one line, no traceback."""


class _Stop:
    """Signal flag polled by the loop."""

    def __init__(self):
        self.reason = ""
        self.signum = 0

    def __call__(self):
        return self.reason

    @property
    def exit_code(self) -> int:
        """128 + the signal number (130 for SIGINT, 143 for SIGTERM), the shell's convention."""
        return 128 + (self.signum or signal.SIGINT)

    def install(self):
        def handler(signum, frame):
            self.reason = f"interrupted by {signal.Signals(signum).name}"
            self.signum = signum

        signal.signal(signal.SIGINT, handler)
        signal.signal(signal.SIGTERM, handler)
        return self


def _prepare_out(path) -> Path:
    out = Path(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise UsageError(f"--out: cannot write to {str(out)!r}: {exc.strerror or exc}") from None
    return out


def _progress(total: int, desc: str):
    from tqdm import tqdm

    return tqdm(
        total=total,
        desc=desc,
        unit="step",
        file=sys.stderr,
        leave=False,
        disable=not sys.stderr.isatty(),
        mininterval=0.5,
    )


def _parse_seeds(text: str) -> list[int]:
    from .sweep import parse_seeds

    try:
        return parse_seeds(text)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


# ---------------------------------------------------------------------------------------- plant
def _cmd_plant(args) -> int:
    from .plant import PlantDivergenceError, SingleLinkArm
    from .scenarios import apply_overrides

    try:
        data = apply_overrides({}, args.set)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    unknown = set(data) - {"plant"}
    if unknown:
        raise UsageError(f"plant: only plant.<field> settings are allowed, got {sorted(unknown)}")
    from .scenarios import plant_from_mapping

    try:
        params = plant_from_mapping(data.get("plant", {}), "plant")
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if not (args.dt > 0 and np.isfinite(args.dt)):
        raise UsageError(f"--dt must be a finite number > 0, got {args.dt}")
    if args.duration is not None and not (np.isfinite(args.duration) and 0 < args.duration <= 1e7):
        raise UsageError(f"--duration must be a finite number in (0, 1e7] s, got {args.duration}")
    if args.voltage_limit is not None and not (np.isfinite(args.voltage_limit) and args.voltage_limit > 0):
        raise UsageError(f"--voltage-limit must be a finite number > 0 V, got {args.voltage_limit}")
    try:
        with open(args.input, newline="") as fh:
            rows = list(csv.DictReader(fh))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise UsageError(f"--input: cannot read {args.input!r}: {exc}") from None
    if not rows or "time" not in rows[0] or "voltage" not in rows[0]:
        raise UsageError(f"--input: {args.input!r} needs a header 'time,voltage' and at least one row")
    try:
        tv = np.array([[float(r["time"]), float(r["voltage"])] for r in rows])
    except (TypeError, ValueError):
        raise UsageError(f"--input: {args.input!r} holds a value that is not a number") from None
    if not np.all(np.isfinite(tv)) or np.any(np.diff(tv[:, 0]) <= 0) or tv[0, 0] < 0:
        raise UsageError("--input: times must be finite, >= 0 and strictly increasing; voltages finite")
    duration = args.duration if args.duration is not None else tv[-1, 0]
    n = int(round(duration / args.dt))
    if n < 1 or n > 2e7:
        raise UsageError(f"--duration / --dt must give between 1 and 2e7 samples, got {n}")
    t = np.arange(n + 1) * args.dt
    idx = np.clip(np.searchsorted(tv[:, 0], t + 1e-12, side="right") - 1, 0, len(tv) - 1)
    volts = np.where(t + 1e-12 >= tv[0, 0], tv[idx, 1], 0.0)
    arm = SingleLinkArm(params, args.dt, voltage_limit=args.voltage_limit)
    out_rows = []
    status = "complete"
    for k in range(n + 1):
        s = arm.state
        out_rows.append((t[k], volts[k], *s))
        if k == n:
            break
        try:
            arm.step(float(volts[k]))
        except PlantDivergenceError as exc:
            status = str(exc)
            break
    out = Path(args.output)
    try:
        with open(out, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["time", "voltage", "theta", "omega", "current"])
            for row in out_rows:
                w.writerow([f"{v:.12g}" for v in row])
    except OSError as exc:
        raise UsageError(f"--output: cannot write {str(out)!r}: {exc.strerror or exc}") from None
    print(f"wrote {len(out_rows)} samples to {out}" + ("" if status == "complete" else f" ({status})"))
    if arm.saturated_samples:
        print(f"voltage limit hit on {arm.saturated_samples} samples")
    return 0 if status == "complete" else 1


# ------------------------------------------------------------------------------------- identify
def _identifier_config(preset: str, mode: str | None, rules: int | None):
    from dataclasses import replace

    from .identification import IdentifierConfig

    if preset not in ("default", "paper"):
        raise UsageError(f"--preset must be 'default' or 'paper', got {preset!r}")
    cfg = IdentifierConfig.paper() if preset == "paper" else IdentifierConfig()
    if mode is not None:
        cfg = replace(cfg, mode=mode)
    if rules is not None:
        if not 1 <= rules <= 2000:
            raise UsageError(f"--rules must be in [1, 2000], got {rules}")
        cfg = replace(cfg, n_rules=rules)
    return cfg


def _cmd_identify(args) -> int:
    from .experiments import identification_experiment, write_identification, write_json

    if args.generations < 1 or args.generations > 10**6:
        raise UsageError(f"--generations must be in [1, 1000000], got {args.generations}")
    if args.seed < 0:
        raise UsageError(f"--seed must be >= 0, got {args.seed}")
    cfg = _identifier_config(args.preset, args.mode, args.rules)
    out = _prepare_out(args.out)
    bar = _progress(args.generations, "identify")

    stop = _Stop().install()

    def cb(g, cost):
        bar.update(1)
        if g % 50 == 0:
            bar.set_postfix(cost=f"{cost:.4g}")
        return bool(stop())

    exp = identification_experiment(
        cfg, seed=args.seed, generations=args.generations, snapshot_at=(5, 20), callback=cb
    )
    bar.close()
    write_identification(exp, cfg, out)
    done = len(exp["result"].best_cost) - 1
    summary = dict(
        exp["summary"], preset=args.preset, complete=done == args.generations, generations_done=done
    )
    if stop():
        summary["reason"] = stop()
    write_json(out / "summary.json", summary)
    s = summary
    print(
        f"identification ({args.preset}, {cfg.mode}, {args.generations} generations, seed {args.seed}): "
        f"train NRMSE {s['train_nrmse']:.4f}, validation NRMSE {s['validation_nrmse']:.4f} "
        f"(RMSE {s['validation_rmse']:.3f} V), {s['seconds']:.1f} s"
    )
    print(f"wrote {out}" + ("" if summary["complete"] else f" (incomplete: {stop()})"))
    return 0 if summary["complete"] else stop.exit_code


# ----------------------------------------------------------------------------------- run, paper
def _run_scenarios(
    scenarios, out, workers: int, stop, data: dict, views: bool = False, into: str = "scenarios"
) -> None:
    """Run scenarios (writing their files to ``out``) in order or on a process pool; record each
    summary in ``data[into]`` and rewrite ``summary.json`` as each finishes. On a signal,
    queued runs are cancelled and running ones interrupted (their partial results are kept).
    ``views``: also the rule and firing views of each run (see ``genfuzzy.views``)."""
    from .experiments import run_scenario, write_json

    def record(name, summary):
        data[into][name] = summary
        write_json(out / "summary.json", data)
        print(f"  {name}: rmse_final {summary['rmse_final']}", flush=True)

    if workers == 1:
        for sc in scenarios:
            _, summary = run_scenario(sc, out, stop=stop, views=views)
            record(sc.name, summary)
            if stop():
                return
        return
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(_run_one, (sc, out, views)) for sc in scenarios]
        stopped = False
        for fut in futures:
            if stop() and not stopped:
                stopped = True
                _stop_pool(pool, futures)
            if fut.cancelled():
                continue
            try:
                name, summary = fut.result()
            except Exception:  # a worker killed by the signal
                if stop():
                    continue
                raise
            record(name, summary)


def _stop_pool(pool, futures) -> None:
    """On a signal: cancel the queued runs and interrupt the running ones (they return partial
    results, marked interrupted, which are kept)."""
    for fut in futures:
        fut.cancel()
    for proc in list(getattr(pool, "_processes", {}).values()):
        try:
            os.kill(proc.pid, signal.SIGINT)
        except (OSError, AttributeError):
            pass


def _run_one(payload):
    """Worker: run one scenario and write its files (top-level for process pools)."""
    scenario, out_dir, views = payload
    from .experiments import run_scenario

    stop = _Stop().install() if os.getpid() != _MAIN_PID else None
    _, summary = run_scenario(scenario, out_dir, stop=stop, views=views)
    return scenario.name, summary


_MAIN_PID = os.getpid()


def _print_summary_table(summaries: dict) -> None:
    cols = (
        "rmse_nominal",
        "rmse_after_change",
        "rmse_final",
        "recovery_time_s",
        "max_abs_voltage",
        "ms_per_sample",
    )
    print(f"{'scenario':<22}" + "".join(f"{c:>19}" for c in cols) + "   status")
    for name, s in summaries.items():
        cells = []
        for c in cols:
            v = s.get(c)
            cells.append(f"{'-' if v is None else format(v, '.4g'):>19}")
        print(f"{name:<22}" + "".join(cells) + f"   {s.get('status')}")


def _cmd_run(args) -> int:
    from .experiments import run_scenario, write_json
    from .report import write_run_report
    from .scenarios import load_scenario

    try:
        scenario = load_scenario(args.scenario, args.set)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    out = _prepare_out(args.out)
    stop = _Stop().install()
    bar = _progress(scenario.loop.n_samples, scenario.name)
    started = time.perf_counter()
    result, summary = run_scenario(
        scenario, out, callback=lambda k, n: bar.update(1), stop=stop, views=args.views
    )
    bar.close()
    complete = result.status == "complete"
    data = {
        "complete": complete,
        "seconds": time.perf_counter() - started,
        "scenarios": {scenario.name: summary},
    }
    write_json(out / "summary.json", data)
    write_run_report(out, data, title=f"genfuzzy run: {scenario.name}")
    _print_summary_table(data["scenarios"])
    print(f"wrote {out}" + ("" if complete else f" (incomplete: {result.reason})"))
    return 0 if complete else (stop.exit_code if result.status == "interrupted" else 1)


def _cmd_paper(args) -> int:
    from .experiments import identification_experiment, write_identification, write_json
    from .identification import IdentifierConfig
    from .report import write_paper_report
    from .scenarios import apply_overrides
    from .suites import paper_scenarios

    seeds = _parse_seeds(args.seeds) if args.seeds else [args.seed]
    try:
        base = apply_overrides({}, args.set)
        scenarios = paper_scenarios(quick=args.quick, base=base)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if args.workers < 1 or args.workers > 64:
        raise UsageError(f"--workers must be in [1, 64], got {args.workers}")
    gens = args.generations if args.generations is not None else (60 if args.quick else 1800)
    if gens < 1:
        raise UsageError(f"--generations must be >= 1, got {gens}")
    out = _prepare_out(args.out)
    stop = _Stop().install()
    started = time.perf_counter()
    data = {"complete": False, "seeds": seeds, "identification": {}, "scenarios": {}}

    # Identification (Figs. 6-9): the default and the paper's configuration.
    ident_cfgs = {"default": IdentifierConfig(), "paper": IdentifierConfig.paper()}
    for name, cfg in ident_cfgs.items():
        print(f"identification ({name}, {gens} generations) ...", flush=True)
        exp = identification_experiment(
            cfg, seed=seeds[0], generations=gens, callback=lambda g, cost: bool(stop())
        )
        write_identification(exp, cfg, out, prefix=f"identification-{name}")
        data["identification"][name] = exp["summary"]
        write_json(out / "summary.json", data)
        if stop():
            break

    tasks = []
    for seed in seeds:
        for name, sc in scenarios.items():
            key = name if len(seeds) == 1 else f"{name}@seed{seed}"
            sc = sc.with_seed(seed)
            tasks.append((key, dataclasses.replace(sc, name=key)))
    print(f"{len(tasks)} control runs on {args.workers} worker(s) ...", flush=True)
    if not stop():
        _run_scenarios([sc for _, sc in tasks], out, args.workers, stop, data, views=args.views)
    data["seconds"] = time.perf_counter() - started
    data["complete"] = (
        (not stop())
        and len(data["scenarios"]) == len(tasks)
        and all(s["status"] == "complete" for s in data["scenarios"].values())
    )
    if stop():
        data["reason"] = stop()
    write_json(out / "summary.json", data)
    write_paper_report(out, data, scenarios, seeds)
    _print_summary_table(data["scenarios"])
    print(f"total {data['seconds']:.1f} s; wrote {out}/report.md")
    return 0 if data["complete"] else (stop.exit_code if stop() else 1)


def _cmd_compare(args) -> int:
    from .experiments import run_scenario, write_json
    from .plots import plot_overlay
    from .report import metrics_table
    from .scenarios import apply_overrides
    from .suites import compare_scenarios

    try:
        scenarios = compare_scenarios(quick=args.quick, base=apply_overrides({}, args.set))
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if args.workers < 1 or args.workers > 64:
        raise UsageError(f"--workers must be in [1, 64], got {args.workers}")
    out = _prepare_out(args.out)
    stop = _Stop().install()
    started = time.perf_counter()
    data = {"complete": False, "scenarios": {}}
    results = {}
    items = list(scenarios.items())
    print(f"{len(items)} runs on {args.workers} worker(s) ...", flush=True)
    if args.workers == 1:
        for key, sc in items:
            res, summary = run_scenario(sc, out, stop=stop, figures=False)
            results[key] = res
            data["scenarios"][sc.name] = summary
            write_json(out / "summary.json", data)
            if stop():
                break
    else:
        with ProcessPoolExecutor(max_workers=args.workers) as pool:
            futures = {key: pool.submit(_run_one_result, sc) for key, sc in items}
            for key, fut in futures.items():
                res, summary = fut.result()
                results[key] = res
                data["scenarios"][scenarios[key].name] = summary
                write_json(out / "summary.json", data)
    for mass in sorted({m for m, _ in scenarios}):
        runs = {v: results[(m, v)] for (m, v) in scenarios if m == mass and (m, v) in results}
        if runs:
            sc = scenarios[(mass, "genfuzzy")]
            plot_overlay(
                runs,
                out / f"compare-mass-{mass:g}kg.png",
                title=f"2 kg -> {mass:g} kg at t = {sc.loop.disturbances[0].time:g} s",
                disturbances=sc.loop.disturbances,
            )
    data["seconds"] = time.perf_counter() - started
    data["complete"] = len(data["scenarios"]) == len(items) and not stop()
    write_json(out / "summary.json", data)
    lines = [
        "# genfuzzy compare: baselines through the same loop and metrics",
        "",
        metrics_table(data["scenarios"]),
        "",
    ]
    for mass in sorted({m for m, _ in scenarios}):
        lines.append(f"![mass {mass:g} kg](compare-mass-{mass:g}kg.png)")
    (out / "report.md").write_text("\n".join(lines) + "\n")
    _print_summary_table(data["scenarios"])
    print(f"total {data['seconds']:.1f} s; wrote {out}/report.md")
    return 0 if data["complete"] else 1


def _cmd_animate(args) -> int:
    from .animation import animate_run

    try:
        info = animate_run(args.timeseries, args.output, max_frames=args.max_frames, fps=args.fps)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    except OSError as exc:
        raise UsageError(f"cannot write {args.output!r}: {exc.strerror or exc}") from None
    print(f"wrote {info['path']} ({info['frames']} frames, {info['samples_per_frame']} samples each)")
    return 0


def write_suite_report(out: Path, data: dict, scenarios: dict) -> list[str]:
    """The suite's verdicts into ``data["cases"]``, a period-RMSE figure per case
    (``<case>.png``), ``summary.json`` and ``report.md`` in ``out``; returns the report's lines.

    ``data``: the suite's summary (``seeds``, ``scenarios`` and ``exact_inverse`` by run name),
    so a report can be rebuilt from a ``summary.json`` and the suite's scenarios alone."""
    from .experiments import write_json
    from .plots import plot_case_periods
    from .report import metrics_table, seed_statistics
    from .suites import suite_verdict

    seeds = data["seeds"]
    lines = [
        "# genfuzzy suite: how far the controller generalizes",
        "",
        f"Seeds {seeds}. Target: recovery within 3 reference periods to a final RMSE of at most "
        "0.05 rad with noise, 0.03 rad without. Every case is listed, passing or not. The "
        "exact-model inverse (equation (1) with the true parameters, a pure feedforward: the bound "
        "of the comparison) is run once per case through the same scenario, measured by the same "
        "metrics; it is not judged.",
        "",
        "| case | RMSE final median / worst | recovery (s) median / worst | seeds passing | "
        "exact-model inverse: final, recovery (s) | why not |",
        "|---|---|---|---|---|---|",
    ]
    data["cases"] = {}
    final = seed_statistics(data["scenarios"], "rmse_final")
    rec = seed_statistics(data["scenarios"], "recovery_time_s")
    figures = []
    for name, sc in scenarios.items():
        bound = data["exact_inverse"].get(f"{name}@exact-inverse")
        runs = {
            s: data["scenarios"][f"{name}@seed{s}"] for s in seeds if f"{name}@seed{s}" in data["scenarios"]
        }
        verdicts = [(s, *suite_verdict(name, summary, sc, bound=bound)) for s, summary in runs.items()]
        passing = sum(v[1] for v in verdicts)
        why = "; ".join(f"seed {s}: {reason}" for s, ok, reason in verdicts if not ok)
        data["cases"][name] = {
            "passing": passing,
            "runs": len(verdicts),
            "reasons": why,
            "rmse_final": final.get(name),
            "recovery_time_s": rec.get(name),
        }
        f, r = final.get(name, {}), rec.get(name, {})
        if bound is not None:
            data["cases"][name]["exact_inverse"] = {
                "rmse_final": bound.get("rmse_final"),
                "recovery_time_s": bound.get("recovery_time_s"),
                "status": bound.get("status"),
            }
        if runs:
            plot_case_periods(
                {f"seed {s}" + ("" if ok else ", fails"): runs[s] for s, ok, _ in verdicts},
                out / f"{name}.png",
                title=f"{name}: {passing} of {len(verdicts)} seeds pass",
                period=sc.loop.reference.period,
                disturbances=sc.loop.disturbances,
                bound=bound,
            )
            figures.append(name)

        def fmt(v):
            return "never" if v is None else f"{v:.3g}"

        exact_cell = (
            "-" if bound is None else f"{fmt(bound.get('rmse_final'))}, {fmt(bound.get('recovery_time_s'))}"
        )
        lines.append(
            f"| {name} | {fmt(f.get('median'))} / {fmt(f.get('worst'))} | {fmt(r.get('median'))} / "
            f"{fmt(r.get('worst'))} | {passing} of {len(verdicts)} | {exact_cell} | {why or '-'} |"
        )
    lines += ["", "## Every case: RMSE per reference period", ""]
    lines += [
        "Each run's tracking RMSE over every reference period beside its recovery threshold (twice "
        "its nominal RMSE, dashed) and the exact-model inverse's (black); a run recovers in time "
        "when every period ending after the grey line is below its dashed line.",
        "",
    ]
    lines += [f"![{name}]({name}.png)" for name in figures]
    lines += ["", "## Every run", "", metrics_table(data["scenarios"]), ""]
    for name in scenarios:
        for s in seeds:
            key = f"{name}@seed{s}"
            if (out / f"{key}.png").exists():
                lines.append(f"![{key}]({key}.png)")
    write_json(out / "summary.json", data)
    (out / "report.md").write_text("\n".join(lines) + "\n")
    return lines


def _cmd_suite(args) -> int:
    from .scenarios import apply_overrides
    from .suites import SUITE_CASES, suite_scenarios

    seeds = _parse_seeds(args.seeds)
    cases = None if not args.cases else args.cases.split(",")
    if cases is not None and not set(cases) <= set(SUITE_CASES):
        raise UsageError(f"--cases must name cases from {', '.join(SUITE_CASES)}, got {args.cases!r}")
    try:
        scenarios = suite_scenarios(quick=args.quick, base=apply_overrides({}, args.set), cases=cases)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if args.workers < 1 or args.workers > 64:
        raise UsageError(f"--workers must be in [1, 64], got {args.workers}")
    out = _prepare_out(args.out)
    stop = _Stop().install()
    started = time.perf_counter()
    tasks = [
        (f"{name}@seed{seed}", dataclasses.replace(sc, name=f"{name}@seed{seed}", seed=seed))
        for name, sc in scenarios.items()
        for seed in seeds
    ]
    # The bound of each case: the exact-model inverse (true parameters, the same feedback term)
    # through the same scenario, once per case at the first seed: with the default's zero feedback
    # it reads no measurement, so that run is the bound of every seed.
    bounds = []
    if all(sc.loop.controller == "fuzzy" for sc in scenarios.values()):
        exact = suite_scenarios(
            quick=args.quick, base=apply_overrides({}, [*args.set, "controller=exact"]), cases=cases
        )
        bounds = [
            dataclasses.replace(sc, name=f"{name}@exact-inverse", seed=seeds[0]) for name, sc in exact.items()
        ]
    data = {"complete": False, "seeds": seeds, "scenarios": {}, "cases": {}, "exact_inverse": {}}
    print(
        f"{len(tasks)} runs and {len(bounds)} exact-inverse bounds on {args.workers} worker(s) ...",
        flush=True,
    )
    _run_scenarios(bounds, out, args.workers, stop, data, into="exact_inverse")
    if not stop():
        _run_scenarios([sc for _, sc in tasks], out, args.workers, stop, data)
    data["seconds"] = time.perf_counter() - started
    data["complete"] = (
        len(data["scenarios"]) == len(tasks) and len(data["exact_inverse"]) == len(bounds) and not stop()
    )
    lines = write_suite_report(out, data, scenarios)
    print("\n".join(lines[6 : 6 + len(scenarios)]))
    print(f"total {data['seconds']:.1f} s; wrote {out}/report.md")
    return 0 if data["complete"] else (stop.exit_code if stop() else 1)


def _run_one_result(scenario):
    from .experiments import run_scenario

    return run_scenario(scenario, None, figures=False)


# ----------------------------------------------------------------------------------------- main
_VIEWS_HELP = (
    "also write, per run, the membership functions after the warm start, before each load change "
    "and at the end (<name>-rules.png, .json), the rules' firing over the run (<name>-firing.png) "
    "and the identifier's cost per sample (<name>-identifier-cost.png)"
)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="genfuzzy", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)

    sp = sub.add_parser("plant", help="simulate the arm for a voltage profile (CSV in, CSV out)")
    sp.add_argument(
        "input", help="CSV with columns time (s), voltage (V); each voltage holds until the next row"
    )
    sp.add_argument("output", help="CSV to write: time, voltage, theta, omega, current")
    sp.add_argument("--dt", type=float, default=0.05, help="sample time (s), default 0.05")
    sp.add_argument("--duration", type=float, default=None, help="s, default: the last time in the input")
    sp.add_argument("--voltage-limit", type=float, default=None, help="saturation (V), default none")
    sp.add_argument("--set", action="append", default=[], metavar="plant.FIELD=VALUE")
    sp.set_defaults(func=_cmd_plant)

    sp = sub.add_parser("identify", help="offline inverse identification (the paper's Figs. 6-9)")
    sp.add_argument("--out", required=True)
    sp.add_argument("--generations", type=int, default=1800)
    sp.add_argument("--seed", type=int, default=0)
    sp.add_argument("--preset", default="default", help="default or paper")
    sp.add_argument("--mode", choices=("ga", "hybrid"), default=None, help="override the preset's mode")
    sp.add_argument("--rules", type=int, default=None)
    sp.set_defaults(func=_cmd_identify)

    sp = sub.add_parser(
        "run",
        help="run a scenario file (TOML); the time series streams to DIR/<name>.csv as the run goes",
    )
    sp.add_argument("scenario")
    sp.add_argument("--out", required=True)
    sp.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    sp.add_argument("--views", action="store_true", help=_VIEWS_HELP)
    sp.set_defaults(func=_cmd_run)

    sp = sub.add_parser("paper", help="reproduce the paper's experiments (Figs. 6-16) with our defaults")
    sp.add_argument("--out", required=True)
    sp.add_argument("--quick", action="store_true", help="short runs for tests")
    sp.add_argument("--seed", type=int, default=0)
    sp.add_argument("--seeds", default=None, help="START:STOP or a list: several seeds, median and worst")
    sp.add_argument("--generations", type=int, default=None, help="identification generations (1800)")
    sp.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    sp.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    sp.add_argument("--views", action="store_true", help=_VIEWS_HELP)
    sp.set_defaults(func=_cmd_paper)

    sp = sub.add_parser("compare", help="genfuzzy against PID, frozen, paper preset and exact inverse")
    sp.add_argument("--out", required=True)
    sp.add_argument("--quick", action="store_true")
    sp.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    sp.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    sp.set_defaults(func=_cmd_compare)

    sp = sub.add_parser("suite", help="generalization suite: masses, friction, noise, references, dt")
    sp.add_argument("--out", required=True)
    sp.add_argument("--quick", action="store_true")
    sp.add_argument("--seeds", default="0:3")
    sp.add_argument("--cases", default=None, help="comma list of case names (default: all)")
    sp.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    sp.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    sp.set_defaults(func=_cmd_suite)

    sp = sub.add_parser("animate", help="animate a run's time series (GIF or MP4)")
    sp.add_argument("timeseries", help="a run's <name>.csv")
    sp.add_argument("output", help=".gif (or .mp4 with ffmpeg)")
    sp.add_argument("--max-frames", type=int, default=300)
    sp.add_argument("--fps", type=int, default=15)
    sp.set_defaults(func=_cmd_animate)

    from . import sweep

    sp = sub.add_parser("sweep", help="seeds x --set grid, local pool or Dask, resumable")
    sweep.add_arguments(sp)
    sp.set_defaults(func=sweep.run_from_args)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except UsageError as exc:
        print(f"genfuzzy {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
