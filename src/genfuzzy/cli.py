"""The ``genfuzzy`` command line: argument parsing and every line the package prints.

Each command checks its settings before anything runs: a bad one is one line on stderr naming the
setting and what is allowed, and exit code 2. SIGINT and SIGTERM stop a run cleanly: everything
produced so far is written and ``summary.json`` says ``"complete": false``.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import os
import signal
import sys
import textwrap
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from . import __version__
from .metrics import SUMMARY_KEYS

__all__ = ["main", "build_parser"]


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


def _scenario_set(make, args, *, extra=(), **kwargs) -> dict:
    """``make(quick=args.quick, base=<the --set overrides>, **kwargs)``: a named scenario set,
    with a bad setting as a UsageError; ``--workers`` checked too."""
    from .scenarios import apply_overrides

    try:
        scenarios = make(quick=args.quick, base=apply_overrides({}, [*args.set, *extra]), **kwargs)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if args.workers < 1 or args.workers > 64:
        raise UsageError(f"--workers must be in [1, 64], got {args.workers}")
    return scenarios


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
            while True:  # waits in short steps, so a signal reaches the running runs at once
                if stop() and not stopped:
                    stopped = True
                    _stop_pool(pool, futures)
                if fut.cancelled():
                    break
                try:
                    name, summary = fut.result(timeout=0.2)
                except TimeoutError:  # concurrent.futures' own since Python 3.11
                    continue
                except Exception:  # a worker killed by the signal
                    if stop():
                        break
                    raise
                record(name, summary)
                break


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


#: The console table's columns: the summary metrics but the p99 (it is in summary.json and report.md).
_TABLE_KEYS = tuple(k for k in SUMMARY_KEYS if k != "sample_ms_p99")


def _print_summary_table(summaries: dict) -> None:
    print(f"{'scenario':<22}" + "".join(f"{c:>19}" for c in _TABLE_KEYS) + "   status")
    for name, s in summaries.items():
        cells = []
        for c in _TABLE_KEYS:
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
    from .suites import paper_scenarios

    seeds = _parse_seeds(args.seeds) if args.seeds else [args.seed]
    scenarios = _scenario_set(paper_scenarios, args)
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
    write_paper_report(out, data, seeds)
    _print_summary_table(data["scenarios"])
    print(f"total {data['seconds']:.1f} s; wrote {out}/report.md")
    return 0 if data["complete"] else (stop.exit_code if stop() else 1)


def _cmd_compare(args) -> int:
    from .experiments import compare_figures, run_scenario, write_json
    from .report import write_compare_report
    from .suites import compare_scenarios

    scenarios = _scenario_set(compare_scenarios, args)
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
    compare_figures(out, scenarios, results)
    data["seconds"] = time.perf_counter() - started
    data["complete"] = len(data["scenarios"]) == len(items) and not stop()
    write_json(out / "summary.json", data)
    write_compare_report(out, data, sorted({m for m, _ in scenarios}))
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


def _cmd_suite(args) -> int:
    from .report import write_suite_report
    from .suites import SUITE_CASES, suite_scenarios

    seeds = _parse_seeds(args.seeds)
    cases = None if not args.cases else args.cases.split(",")
    if cases is not None and not set(cases) <= set(SUITE_CASES):
        raise UsageError(f"--cases must name cases from {', '.join(SUITE_CASES)}, got {args.cases!r}")
    scenarios = _scenario_set(suite_scenarios, args, cases=cases)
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
        exact = _scenario_set(suite_scenarios, args, extra=["controller=exact"], cases=cases)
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


# ---------------------------------------------------------------------------------------- sweep
def _sweep_tasks(args):
    """The sweep's tasks, its seeds and the tasks still to run, every setting checked."""
    from . import sweep

    try:
        base = sweep.read_experiment(args.experiment)
        seeds = _parse_seeds(args.seeds) if args.seeds else [base.get("seed", 0)]
        grid = sweep.parse_grid(args.set)
        tasks = sweep.expand_tasks(base, seeds, grid, name=Path(args.experiment).stem)
        if not 1 <= args.workers <= 64:
            raise ValueError(f"--workers must be in [1, 64], got {args.workers}")
        todo = sweep.prepare_sweep(
            tasks, args.out, workers=args.workers, scheduler=args.scheduler, resume=args.resume
        )
    except (ValueError, ImportError) as exc:
        raise UsageError(str(exc)) from None
    return tasks, seeds, todo


def _sweep_cell(v) -> str:
    return "-" if v is None else f"{v:.4g}"


def _cmd_sweep(args) -> int:
    """Exit code 0 when every task finished (failed runs are results, listed in ``sweep.md``), 1
    when a task raised an exception, 2 for a bad argument (nothing has run), 130 when stopped by
    SIGINT or SIGTERM (``--resume`` continues)."""
    from .sweep import run_sweep

    tasks, seeds, todo = _sweep_tasks(args)
    reason = []

    def handler(signum, frame):
        if not reason:
            reason.append(f"interrupted by {signal.Signals(signum).name}")
            print("stopping: no new tasks; finished ones are kept (--resume continues)", file=sys.stderr)

    in_main = threading.current_thread() is threading.main_thread()
    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)} if in_main else {}

    def progress(record, done, total):
        s = record["summary"]
        print(
            f"[{done}/{total}] {record['id']}: {s['status']}, rmse_final {_sweep_cell(s.get('rmse_final'))}",
            flush=True,
        )

    where = f"the Dask scheduler {args.scheduler}" if args.scheduler else f"{args.workers} local worker(s)"
    done = len(tasks) - len(todo)
    print(
        f"{len(tasks)} tasks ({len(tasks) // len(seeds)} combination(s) x {len(seeds)} seed(s)"
        + (f", {done} already done" if done else "")
        + f") on {where}",
        flush=True,
    )
    try:
        agg = run_sweep(
            tasks,
            args.out,
            workers=args.workers,
            scheduler=args.scheduler,
            resume=args.resume,
            stop=lambda: reason[0] if reason else "",
            progress=progress,
        )
    except (ValueError, ImportError) as exc:
        raise UsageError(str(exc)) from None
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    run = agg["run"]
    tpm = run["tasks_per_minute"]
    print(
        f"{agg['finished']}/{agg['tasks']} tasks finished, {agg['failures']} failed; "
        f"{run['wall_seconds']:.1f} s"
        + (f", {tpm:.1f} tasks/min" if tpm else "")
        + f"; wrote {Path(args.out) / 'sweep.md'}"
        + ("" if agg["complete"] else f" (incomplete: {agg.get('reason')})")
    )
    if reason:
        return 130
    if any(f["status"] == "error" for c in agg["combinations"] for f in c["failed"]):
        return 1
    return 0 if agg["complete"] else 1


# ------------------------------------------------------------------------------------- the parser
_DESCRIPTION = """\
genfuzzy: genetic-fuzzy inverse identification and online inverse control of
a single-link robot arm, after A. A. Ali and E. A. Abd (2005), reproduced and
extended.

A genetic algorithm tunes a fuzzy model of the arm's inverse (the voltage from
the angles); online, the model keeps learning every sample, drives the arm
along a reference model's output and recovers when the load changes. Each
command writes its results (time series, figures, summary.json, report.md) to
the directory given with --out; `genfuzzy COMMAND --help` describes one."""

_EPILOG = """\
examples:
  genfuzzy paper --out results            the paper's experiments, report.md
  genfuzzy run experiment.toml --out run  one scenario file (TOML)
  genfuzzy identify --out ident           the offline identification alone

exit codes: 0 done; 1 a run did not complete (diverged, or a task failed);
2 a bad setting or argument (nothing ran); 130 or 143 stopped by SIGINT
(Ctrl-C) or SIGTERM, with what was made so far written."""

_VIEWS_HELP = (
    "also write, per run, the membership functions after the warm start, before each load change "
    "and at the end (<name>-rules.png, .json), the rules' firing over the run (<name>-firing.png) "
    "and the identifier's cost per sample (<name>-identifier-cost.png)"
)
_SET_HELP = (
    "override a scenario setting (repeatable), in TOML syntax: plant.mass=3.0, "
    'reference.shape="sine", disturbance.0.time=40'
)
_WORKERS_HELP = "runs at a time, each in its own process (1 to 64; 1: in this process)"
_DEFAULT_WORKERS = min(2, os.cpu_count() or 1)


def _command(sub, name: str, summary: str, description: str, epilog: str, func):
    """A subcommand's parser: its one-line summary, a description (wrapped here: the formatter
    keeps the epilog's examples as written) and an epilog of examples."""
    sp = sub.add_parser(
        name,
        help=summary,
        description=textwrap.fill(description, width=79, break_on_hyphens=False),
        epilog=epilog,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sp.set_defaults(func=func)
    return sp


def _add_out_quick(sp, quick_help: str) -> None:
    """--out and --quick, the first options of the experiment-set commands."""
    sp.add_argument("--out", required=True, help="output directory (created if missing)")
    sp.add_argument("--quick", action="store_true", help=quick_help)


def _add_workers_set(sp) -> None:
    """--workers and --set, the last options of the experiment-set commands."""
    sp.add_argument("--workers", type=int, default=_DEFAULT_WORKERS, help=_WORKERS_HELP)
    sp.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help=_SET_HELP)


def _add_plant(sub) -> None:
    sp = _command(
        sub,
        "plant",
        "simulate the arm for a voltage profile (CSV in, CSV out)",
        "Simulate the arm (Table I's parameters unless --set) for a piecewise-constant voltage and "
        "write its state every sample.",
        "examples:\n"
        "  genfuzzy plant volts.csv states.csv\n"
        "  genfuzzy plant volts.csv states.csv --dt 0.01 --set plant.mass=3\n\n"
        "exit codes: 0 done; 1 the arm diverged (the samples up to it are written);\n"
        "2 bad input.",
        _cmd_plant,
    )
    sp.add_argument(
        "input", help="CSV with columns time (s), voltage (V); each voltage holds until the next row"
    )
    sp.add_argument("output", help="CSV to write: time, voltage, theta, omega, current")
    sp.add_argument("--dt", type=float, default=0.05, help="sample time (s), default 0.05")
    sp.add_argument("--duration", type=float, default=None, help="s, default: the last time in the input")
    sp.add_argument("--voltage-limit", type=float, default=None, help="saturation (V), default none")
    sp.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="plant.FIELD=VALUE",
        help="an arm parameter (repeatable), e.g. plant.mass=3 (kg) or plant.friction=0.5",
    )


def _add_identify(sub) -> None:
    sp = _command(
        sub,
        "identify",
        "offline inverse identification (the paper's Figs. 6-9)",
        "Fit the fuzzy inverse model to excitation data of the arm and validate it on fresh data: "
        "figures after 5, 20 and the last generation, the cost per generation, the model "
        "(identification-model.json) and summary.json.",
        "examples:\n"
        "  genfuzzy identify --out ident\n"
        "  genfuzzy identify --out ident-paper --preset paper --generations 600 --seed 1",
        _cmd_identify,
    )
    sp.add_argument("--out", required=True, help="output directory (created if missing)")
    sp.add_argument(
        "--generations", type=int, default=1800, help="GA generations (1 to 1000000), default 1800"
    )
    sp.add_argument("--seed", type=int, default=0, help="random seed (>= 0), default 0")
    sp.add_argument(
        "--preset", default="default", help="default (genfuzzy's configuration) or paper (the paper's)"
    )
    sp.add_argument(
        "--mode",
        choices=("ga", "hybrid"),
        default=None,
        help="override the preset's mode: ga (the GA tunes every gene) or hybrid (least squares "
        "for the rule outputs)",
    )
    sp.add_argument(
        "--rules", type=int, default=None, help="number of rules (1 to 2000), default the preset's"
    )


def _add_run(sub) -> None:
    sp = _command(
        sub,
        "run",
        "run a scenario file (TOML); the time series streams to DIR/<name>.csv as the run goes",
        "Run one scenario file: the online identify-and-control loop with its load changes, "
        "noise and reference. Writes <name>.csv (every sample, as the run goes), figures, "
        "summary.json and report.md.",
        "examples:\n"
        "  genfuzzy run experiment.toml --out run\n"
        "  genfuzzy run experiment.toml --out heavy --set plant.mass=3.0 --views",
        _cmd_run,
    )
    sp.add_argument("scenario", help="scenario file (TOML); the run is named after the file")
    sp.add_argument("--out", required=True, help="output directory (created if missing)")
    sp.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help=_SET_HELP)
    sp.add_argument("--views", action="store_true", help=_VIEWS_HELP)


def _add_paper(sub) -> None:
    sp = _command(
        sub,
        "paper",
        "reproduce the paper's experiments (Figs. 6-16) with our defaults",
        "The paper's experiments with genfuzzy's defaults: identification with the default and the "
        "paper's configuration (Figs. 6-9), then the online runs: nominal, the mass changing from "
        "2 kg to 3, 4 and 1 kg, each also with the identifier frozen (Figs. 10-16). Writes "
        "report.md, figures, time series and summary.json.",
        "examples:\n"
        "  genfuzzy paper --out results\n"
        "  genfuzzy paper --out results --seeds 0:5 --workers 2\n"
        "  genfuzzy paper --quick --out quick",
        _cmd_paper,
    )
    _add_out_quick(sp, "short runs (60 s, 60 generations) for tests and a first look")
    sp.add_argument("--seed", type=int, default=0, help="the seed of a single-seed run, default 0")
    sp.add_argument("--seeds", default=None, help="START:STOP or a list: several seeds, median and worst")
    sp.add_argument("--generations", type=int, default=None, help="identification generations (1800)")
    _add_workers_set(sp)
    sp.add_argument("--views", action="store_true", help=_VIEWS_HELP)


def _add_compare(sub) -> None:
    sp = _command(
        sub,
        "compare",
        "genfuzzy against PID, frozen, paper preset, exact and adaptive inverses",
        "Baselines through the same loop and metrics, for the mass changing from 2 kg to 3, 4 and "
        "1 kg: genfuzzy's default, the paper's configuration, the frozen identifier, a PID tuned "
        "at 2 kg, the exact-model inverse and the adaptive inverses by recursive least squares "
        "(equation (1)'s basis, genfuzzy's rows). Writes an overlay figure per mass and report.md.",
        "examples:\n  genfuzzy compare --out compare\n  genfuzzy compare --quick --out compare-quick",
        _cmd_compare,
    )
    _add_out_quick(sp, "short runs (60 s) for tests and a first look")
    _add_workers_set(sp)


def _add_suite(sub) -> None:
    sp = _command(
        sub,
        "suite",
        "generalization suite: masses, friction, noise, references, dt",
        "How far the controller generalizes: each case (masses 0.5-5 kg, friction halved and "
        "doubled, measurement noise, other references, another sample time) over several seeds, "
        "judged against recovery within 3 reference periods to a final RMSE of 0.03 rad (0.05 with "
        "noise), beside the exact-model inverse's run of the same case.",
        "examples:\n"
        "  genfuzzy suite --out suite --seeds 0:5\n"
        "  genfuzzy suite --out suite-mass --cases mass-0.5kg,mass-5kg --quick",
        _cmd_suite,
    )
    _add_out_quick(sp, "runs a sixth as long, for tests")
    sp.add_argument("--seeds", default="0:3", help="START:STOP (STOP excluded) or a comma list, default 0:3")
    sp.add_argument("--cases", default=None, help="comma list of case names (default: all)")
    _add_workers_set(sp)


def _add_animate(sub) -> None:
    sp = _command(
        sub,
        "animate",
        "animate a run's time series (GIF or MP4)",
        "Draw the arm swinging with the reference pose as a ghost and the voltage beside it.",
        "examples:\n"
        "  genfuzzy animate run/experiment.csv arm.gif\n"
        "  genfuzzy animate run/experiment.csv arm.mp4 --max-frames 600 --fps 30",
        _cmd_animate,
    )
    sp.add_argument("timeseries", help="a run's <name>.csv")
    sp.add_argument("output", help=".gif (or .mp4 with ffmpeg)")
    sp.add_argument(
        "--max-frames", type=int, default=300, help="at most this many frames (>= 2), equally spaced in time"
    )
    sp.add_argument("--fps", type=int, default=15, help="frames per second of the file (1 to 60)")


def _add_sweep(sub) -> None:
    sp = _command(
        sub,
        "sweep",
        "seeds x --set grid, local pool or Dask, resumable",
        "Run one scenario file for every seed and every combination of the --set values; each "
        "finished task is kept in DIR/tasks/, so --resume continues a stopped sweep. Writes, per "
        "combination over seeds, sweep.json, sweep.md and sweep.png.",
        "examples:\n"
        "  genfuzzy sweep experiment.toml --seeds 0:10 --set plant.mass=2.0,3.0 --out sw\n"
        "  genfuzzy sweep experiment.toml --seeds 0:100 --out big \\\n"
        "      --scheduler tcp://10.0.0.5:8786 --resume\n\n"
        "exit codes: 0 every task finished (a diverged run is a result); 1 a task\n"
        "raised an exception; 2 a bad argument (nothing ran); 130 stopped by SIGINT\n"
        "or SIGTERM (--resume continues).",
        _cmd_sweep,
    )
    sp.add_argument("experiment", help="scenario TOML file: the base of every task")
    sp.add_argument(
        "--seeds", default=None, help="START:STOP (STOP excluded) or a comma list; default: the file's seed"
    )
    sp.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=V1,V2",
        help="a grid setting: every combination of the values of every --set is run "
        "for every seed (values in TOML syntax, e.g. plant.mass=2.0,3.0)",
    )
    sp.add_argument(
        "--workers",
        type=int,
        default=_DEFAULT_WORKERS,
        help="local worker processes (1: in this process); ignored with --scheduler",
    )
    sp.add_argument(
        "--scheduler",
        default=None,
        metavar="tcp://HOST:PORT",
        help="run on this Dask scheduler (needs genfuzzy[dask]) instead of locally",
    )
    sp.add_argument(
        "--resume",
        action="store_true",
        help="continue a sweep in --out: run only the tasks without a finished file",
    )
    sp.add_argument("--out", required=True, help="output directory")


def build_parser() -> argparse.ArgumentParser:
    """The ``genfuzzy`` argument parser: one subcommand per experiment."""
    p = argparse.ArgumentParser(
        prog="genfuzzy",
        description=_DESCRIPTION,
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--version", action="version", version=f"genfuzzy {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in (
        _add_plant,
        _add_identify,
        _add_run,
        _add_paper,
        _add_compare,
        _add_suite,
        _add_animate,
        _add_sweep,
    ):
        add(sub)
    return p


def main(argv=None) -> int:
    """Run ``genfuzzy`` with ``argv`` (default: the process's arguments); returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except UsageError as exc:
        print(f"genfuzzy {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
