"""Sweeps: one experiment over many seeds and a grid of settings, resumable, aggregated over seeds.

:func:`expand_tasks` makes every combination of the grid values times every seed, each a
:class:`Task`; :func:`run_sweep` runs them on a local process pool or a Dask cluster and writes
(``genfuzzy sweep experiment.toml --seeds 0:100 --set plant.mass=2.0,3.0 --out DIR`` from the
command line)

``DIR/tasks/<id>.json``
    one file per finished task (its settings, seed, scenario mapping and the run's summary), written
    atomically by the parent as the task finishes;
``DIR/sweep.json``, ``DIR/sweep.md``, ``DIR/sweep.png``
    per combination, over seeds: median, quartiles, min, worst of each metric, failures, throughput.

Determinism: a task's scenario seed is the seed itself (not a stream spawned from a root seed),
so task ``plant.mass=3.0,seed=7`` runs exactly what ``genfuzzy run experiment.toml --set
plant.mass=3.0 --set seed=7`` runs, on either backend, with any number of workers, in any order;
every combination sees the same seeds, so differences between combinations are paired. The
aggregate comes from the task files alone, read in task-id order: it is the same for any workers
and backend but for the timing entries (:func:`without_timing`). The loop pins BLAS to one
thread, so the bits do not depend on the processes' BLAS thread variables either (each task file
records them).
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import os
import platform
import re
import signal
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, CancelledError, ProcessPoolExecutor
from concurrent.futures import wait as wait_futures
from dataclasses import dataclass
from pathlib import Path

from .experiments import TIMING_KEYS as _RUN_TIMING_KEYS
from .experiments import run_scenario, write_json
from .metrics import SUMMARY_KEYS, over_seeds
from .plots import plot_sweep
from .report import sweep_markdown
from .scenarios import Scenario, apply_overrides, parse_override, read_scenario_file, scenario_from_mapping

__all__ = [
    "METRICS",
    "TIMING_KEYS",
    "Task",
    "parse_seeds",
    "parse_grid",
    "expand_tasks",
    "read_experiment",
    "prepare_sweep",
    "run_sweep",
    "aggregate",
    "write_aggregate",
    "without_timing",
]

#: The metrics aggregated per combination (:data:`genfuzzy.metrics.SUMMARY_KEYS`).
METRICS = SUMMARY_KEYS
#: Those of them that are wall-clock quantities: they differ from run to run and are left out of
#: the identity guarantee.
TIMING_KEYS = tuple(k for k in METRICS if k in _RUN_TIMING_KEYS)
TASK_FORMAT = "genfuzzy-sweep-task/1"
# Statuses that are a run's deterministic outcome; a task file with another status (an exception
# in the task, "error") is run again by --resume. Interrupted runs are never written.
FINISHED = ("complete", "diverged")
POLL_S = 0.25  # how often the parent looks at the stop flag while tasks run


@dataclass(frozen=True)
class Task:
    """One run of a sweep: a combination of grid settings and one seed.

    Attributes
    ----------
    id : str
        File-name-safe and stable: the settings and seed (``plant.mass=3.0,seed=7``) and an 8-digit
        hash of them, so two tasks never share a file even where sanitizing made labels equal.
    combination : str
        The grid settings without the seed (``plant.mass=3.0``; ``base`` for an empty grid).
    settings : dict
        Grid key -> value of this task, in grid order.
    seed : int
        The scenario seed (the ``--seeds`` value itself).
    data : dict
        The full scenario mapping: the experiment file with the settings and ``seed`` applied.
    scenario : Scenario
        ``data``, validated.
    """

    id: str
    combination: str
    settings: dict
    seed: int
    data: dict
    scenario: Scenario


# ------------------------------------------------------------------------------ tasks, validated
def parse_seeds(text: str) -> list[int]:
    """``START:STOP`` (STOP excluded) or a comma list of integers >= 0."""
    try:
        if ":" in text:
            a, b = text.split(":", 1)
            seeds = list(range(int(a), int(b)))
        else:
            seeds = [int(s) for s in text.split(",")]
    except ValueError:
        raise ValueError(f"--seeds must be START:STOP or a comma list of integers, got {text!r}") from None
    if not seeds or any(s < 0 for s in seeds):
        raise ValueError(f"--seeds must name at least one seed >= 0, got {text!r}")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"--seeds must not repeat a seed, got {text!r}")
    return seeds


def _split_top_level(raw: str) -> list[str]:
    """Split at commas outside brackets, braces and quotes (``[0, 1],[0, 2]`` is two values)."""
    parts, depth, quote, start = [], 0, "", 0
    for i, ch in enumerate(raw):
        if quote:
            if ch == quote and raw[i - 1] != "\\":
                quote = ""
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append(raw[start:i])
            start = i + 1
    parts.append(raw[start:])
    return parts


def parse_grid(texts) -> dict[str, list]:
    """``--set key=v1,v2`` strings -> {dotted key: [values]}, each value parsed as ``--set`` does.

    A value is TOML (``3.0``, ``"sine"``, ``[0, 1, 2]``), else a bare string; commas inside brackets
    or quotes do not separate values. A key may appear once; ``seed`` is set by ``--seeds``.
    """
    grid: dict[str, list] = {}
    for text in texts:
        if "=" not in text:
            raise ValueError(f"--set expects key=v1,v2,..., got {text!r}")
        key, raw = (s.strip() for s in text.split("=", 1))
        if key in grid:
            raise ValueError(f"--set {key} is given twice; list all its values in one --set {key}=v1,v2")
        if key == "seed":
            raise ValueError("--set seed=...: give the seeds with --seeds START:STOP or --seeds 1,5,9")
        values = []
        for part in _split_top_level(raw):
            if not part.strip():
                raise ValueError(f"--set {text!r}: empty value (values are separated by commas)")
            _, value = parse_override(f"{key}={part}")
            if value in values:
                raise ValueError(f"--set {key}: value {part.strip()} is given twice")
            values.append(value)
        grid[key] = values
    return grid


def _toml_value(value) -> str:
    """A value as a TOML literal, so that ``parse_override(f"k={_toml_value(v)}")`` gives ``v`` back."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # a JSON string is a TOML basic string
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_toml_value(v)}" for k, v in value.items()) + "}"
    raise ValueError(f"cannot use {value!r} ({type(value).__name__}) as a setting value")


def _label_value(value) -> str:
    return value if isinstance(value, str) else _toml_value(value)


def _sanitize(text: str, limit: int = 80) -> str:
    return re.sub(r"[^A-Za-z0-9._=+,-]", "_", text)[:limit]


def _json_normal(data):
    """The mapping as it reads back from a task file (tuples become lists, dates strings)."""
    return json.loads(json.dumps(data, default=str))


def expand_tasks(
    base_data: dict, seeds: list[int], grid: dict[str, list], *, name: str = "sweep"
) -> list[Task]:
    """Every combination of the grid values (in grid order, the last key fastest) times every seed.

    Parameters
    ----------
    base_data : dict
        The experiment's scenario mapping (as read from TOML).
    seeds : list of int
        Scenario seeds (>= 0), each used as it is (see the module docstring).
    grid : dict
        Dotted ``--set`` key -> list of values (:func:`parse_grid`); ``{}`` for seeds only.
    name : str
        Scenario name when the mapping has none.

    Every task's scenario is validated here, before anything runs: a bad value raises
    ``ValueError`` naming the task's settings and the offending key.
    """
    if not seeds:
        raise ValueError("a sweep needs at least one seed")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds must not repeat, got {seeds}")
    for s in seeds:
        if isinstance(s, bool) or not isinstance(s, int) or s < 0:
            raise ValueError(f"seeds must be integers >= 0, got {s!r}")
    for key, values in grid.items():
        if key == "seed":
            raise ValueError("seed is not a grid setting: give the seeds as seeds")
        if not isinstance(values, list) or not values:
            raise ValueError(f"grid setting {key} needs a non-empty list of values, got {values!r}")
    keys = list(grid)
    tasks, ids = [], set()
    for combo in itertools.product(*(grid[k] for k in keys)):
        settings = dict(zip(keys, combo, strict=True))
        label = ",".join(f"{k}={_label_value(v)}" for k, v in settings.items()) or "base"
        data_combo = apply_overrides(base_data, [f"{k}={_toml_value(v)}" for k, v in settings.items()])
        for seed in seeds:
            data = copy.deepcopy(data_combo)
            data["seed"] = seed
            text = ",".join(f"{k}={_label_value(v)}" for k, v in settings.items())
            text = f"{text},seed={seed}" if text else f"seed={seed}"
            digest = hashlib.sha256(
                json.dumps(
                    {"settings": [[k, v] for k, v in settings.items()], "seed": seed},
                    sort_keys=True,
                    default=str,
                ).encode()
            ).hexdigest()[:8]
            task_id = f"{_sanitize(text)}-{digest}"
            try:
                scenario = scenario_from_mapping(data, name=name)
            except ValueError as exc:
                raise ValueError(f"{text}: {exc}") from None
            if task_id in ids:
                raise ValueError(f"two tasks share the id {task_id}; make the --set values distinct")
            ids.add(task_id)
            tasks.append(
                Task(
                    id=task_id,
                    combination=label,
                    settings=settings,
                    seed=seed,
                    data=_json_normal(data),
                    scenario=scenario,
                )
            )
    return tasks


# ------------------------------------------------------------------------------------- task files
def _task_path(out_dir: Path, task: Task) -> Path:
    return out_dir / "tasks" / f"{task.id}.json"


def _read_record(path: Path) -> dict | None:
    """A task file's content, or None if it is missing or not a finished task file."""
    try:
        record = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    if not isinstance(record, dict) or record.get("format") != TASK_FORMAT:
        return None
    summary = record.get("summary")
    if not isinstance(summary, dict) or "status" not in summary:
        return None
    return record


def _is_finished(record: dict | None) -> bool:
    return record is not None and record["summary"]["status"] in FINISHED


def _record(task: Task, summary: dict, worker: dict | None) -> dict:
    return {
        "format": TASK_FORMAT,
        "id": task.id,
        "combination": task.combination,
        "settings": _json_normal(task.settings),
        "seed": task.seed,
        "scenario": task.data,
        "summary": summary,
        "worker": worker,
    }


def _pending(out_dir: Path, tasks: list[Task], resume: bool) -> list[Task]:
    """The tasks still to run; refuses a used ``tasks/`` without ``resume`` or with other settings."""
    task_dir = out_dir / "tasks"
    existing = sorted(task_dir.iterdir()) if task_dir.is_dir() else []
    if existing and not resume:
        raise ValueError(
            f"--out {str(out_dir)!r} already holds a sweep ({len(existing)} files in tasks/): "
            "pass --resume to continue it, or choose another --out"
        )
    todo = []
    for task in tasks:
        path = _task_path(out_dir, task)
        record = _read_record(path)
        if record is not None and (record.get("id") != task.id or record.get("scenario") != task.data):
            raise ValueError(
                f"{path} was made with other settings than this task (the experiment file "
                "changed?): choose another --out, or delete that file to run it again"
            )
        if not _is_finished(record):
            todo.append(task)
    return todo


# ------------------------------------------------------------------------------------ execution
# BLAS reads these when it starts; the loop pins one thread whatever they say (see docs/sweep.md).
BLAS_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _run_task(task_id: str, data: dict, stop=None) -> dict:
    """Run one task (in this process, a pool worker or a Dask worker): its summary and where it ran."""
    scenario = scenario_from_mapping(data, name=task_id)
    _, summary = run_scenario(scenario, None, stop=stop, figures=False)
    worker = {"host": platform.node(), "pid": os.getpid(), **{k: os.environ.get(k) for k in BLAS_ENV}}
    return {"summary": summary, "worker": worker}


def _run_task_in_child(task_id: str, data: dict) -> dict:
    """Pool worker: a SIGINT/SIGTERM stops the run cleanly (its summary says "interrupted")."""
    reason = []

    def handler(signum, frame):
        reason.append(f"interrupted by {signal.Signals(signum).name}")

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        return _run_task(task_id, data, stop=lambda: reason[0] if reason else "")
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def _ignore_sigint() -> None:
    # Idle pool workers must not die of the Ctrl-C meant for the parent; a running task handles it.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _outcome(fut) -> tuple[dict | None, BaseException | None]:
    """(outcome, None), (None, exception), or (None, None) for a cancelled task."""
    try:
        return fut.result(), None
    except CancelledError:  # Dask's FutureCancelledError too
        return None, None
    except Exception as exc:
        return None, exc


def _error_outcome(exc: BaseException) -> dict:
    return {
        "summary": {
            "status": "error",
            "reason": f"{type(exc).__name__}: {exc}",
            **{key: None for key in METRICS},
        },
        "worker": None,
    }


def _drive(submit, wait_some, tasks, stop, on_done) -> None:
    """Submit every task, hand each outcome to ``on_done`` as it arrives, cancel the rest on stop."""
    pending = {submit(task): task for task in tasks}
    cancelled = False
    while pending:
        for fut in wait_some(list(pending)):
            task = pending.pop(fut)
            outcome, exc = _outcome(fut)
            if exc is not None and not stop():
                outcome = _error_outcome(exc)
            if outcome is not None:
                on_done(task, outcome)
        if stop() and not cancelled:
            cancelled = True
            for fut in pending:
                fut.cancel()
            pending = {f: t for f, t in pending.items() if not f.cancelled()}


def _run_local(tasks, workers, stop, on_done) -> None:
    if workers == 1:
        for task in tasks:
            if stop():
                break
            try:
                outcome = _run_task(task.id, task.data, stop=stop)
            except Exception as exc:  # recorded as the task's outcome; the sweep goes on
                outcome = _error_outcome(exc)
            on_done(task, outcome)
        return
    with ProcessPoolExecutor(max_workers=workers, initializer=_ignore_sigint) as pool:
        _drive(
            lambda t: pool.submit(_run_task_in_child, t.id, t.data),
            lambda fs: wait_futures(fs, timeout=POLL_S, return_when=FIRST_COMPLETED).done,
            tasks,
            stop,
            on_done,
        )


def _import_dask():
    try:
        from dask import distributed
    except ImportError:
        raise ImportError(
            "--scheduler needs Dask's distributed scheduler: pip install 'genfuzzy[dask]' "
            "(or 'dask[distributed]')"
        ) from None
    return distributed


def _run_dask(tasks, scheduler: str, stop, on_done) -> int:
    """Run on a Dask cluster; returns its number of worker threads. Running tasks are abandoned on stop."""
    distributed = _import_dask()

    def wait_some(fs):
        try:
            return distributed.wait(fs, timeout=POLL_S, return_when="FIRST_COMPLETED").done
        except distributed.TimeoutError:
            return set()

    try:
        client = distributed.Client(scheduler)
    except (OSError, TimeoutError) as exc:
        raise ValueError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
    with client:
        threads = sum(client.nthreads().values())
        _drive(lambda t: client.submit(_run_task, t.id, t.data, pure=False), wait_some, tasks, stop, on_done)
        return threads


def prepare_sweep(
    tasks: list[Task], out_dir, *, workers: int = 1, scheduler: str | None = None, resume: bool = False
) -> list[Task]:
    """Every check :func:`run_sweep` makes before a task runs (same arguments); makes
    ``out_dir/tasks`` and returns the tasks still to run. ``ValueError`` or ``ImportError``
    names the problem."""
    out_dir = Path(out_dir)
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= 64:
        raise ValueError(f"workers must be an integer in [1, 64], got {workers!r}")
    if scheduler is not None:
        if not isinstance(scheduler, str) or not scheduler.strip():
            raise ValueError(f"scheduler must be an address such as tcp://127.0.0.1:8786, got {scheduler!r}")
        _import_dask()
    ids = [t.id for t in tasks]
    if len(set(ids)) != len(ids):
        raise ValueError("tasks must have distinct ids (build them with expand_tasks)")
    try:
        (out_dir / "tasks").mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"--out: cannot write to {str(out_dir)!r}: {exc.strerror or exc}") from None
    return _pending(out_dir, tasks, resume)


def run_sweep(
    tasks: list[Task],
    out_dir,
    *,
    workers: int = 1,
    scheduler: str | None = None,
    resume: bool = False,
    stop: Callable[[], str] | None = None,
    progress: Callable[[dict, int, int], None] | None = None,
) -> dict:
    """Run the tasks not yet finished in ``out_dir``, then write and return the aggregate.

    Parameters
    ----------
    tasks : list of Task
        From :func:`expand_tasks`.
    out_dir : path
        ``tasks/<id>.json`` is written as each task finishes; then ``sweep.json``, ``sweep.md`` and
        ``sweep.png`` (:func:`write_aggregate`).
    workers : int
        Local processes (1: in this process). Ignored with ``scheduler``.
    scheduler : str or None
        A Dask scheduler address (``tcp://host:port``): run there instead. Needs ``genfuzzy[dask]``
        here and genfuzzy installed on the workers.
    resume : bool
        Skip tasks whose file holds a finished run; without it, a non-empty ``tasks/`` is an error.
    stop : callable() -> str, optional
        Polled while tasks run; a non-empty reason stops submitting, cancels what has not started
        and lets the parent write the aggregate of what finished, marked ``"complete": false``.
    progress : callable(record, done, total), optional
        Called with each task file's content as it is written.

    Everything is checked before any task runs (``ValueError`` naming the problem; ``ImportError``
    if ``scheduler`` is given without Dask).
    """
    out_dir = Path(out_dir)
    todo = prepare_sweep(tasks, out_dir, workers=workers, scheduler=scheduler, resume=resume)
    stop = stop or (lambda: "")
    done_count = [len(tasks) - len(todo)]
    ran = [0]

    def on_done(task: Task, outcome: dict) -> None:
        if outcome["summary"].get("status") == "interrupted":  # not a result: run again by --resume
            return
        record = _record(task, outcome["summary"], outcome["worker"])
        write_json(_task_path(out_dir, task), record)
        ran[0] += 1
        done_count[0] += 1
        if progress is not None:
            progress(record, done_count[0], len(tasks))

    started = time.perf_counter()
    if scheduler is not None:
        backend, size = "dask", _run_dask(todo, scheduler, stop, on_done) if todo else None
    else:
        backend, size = "local", workers
        if todo:
            _run_local(todo, workers, stop, on_done)
    wall = time.perf_counter() - started
    agg = aggregate(out_dir, tasks)
    agg["run"] = {
        "backend": backend,
        "workers": size,
        "scheduler": scheduler,
        "tasks_run": ran[0],
        "tasks_skipped": len(tasks) - len(todo),
        "wall_seconds": wall,
        "tasks_per_minute": 60.0 * ran[0] / wall if ran[0] and wall > 0 else None,
    }
    if stop():
        agg["reason"] = stop()
    elif not agg["complete"]:
        agg["reason"] = "some tasks did not finish (interrupted workers?): run again with --resume"
    write_aggregate(out_dir, agg)
    return agg


# ------------------------------------------------------------------------------------ aggregate
def aggregate(out_dir, tasks: list[Task]) -> dict:
    """The sweep's statistics per grid combination, from the task files alone, read in id order.

    Tasks without a finished file are ``pending``; a task whose run did not complete (diverged, or an
    exception in the task) is a failure, and its metrics count as they are (None: missing, worst).
    """
    out_dir = Path(out_dir)
    order = list(dict.fromkeys(t.combination for t in tasks))
    groups: dict = {c: {"settings": None, "tasks": 0, "records": []} for c in order}
    for task in sorted(tasks, key=lambda t: t.id):
        group = groups[task.combination]
        group["settings"] = _json_normal(task.settings)
        group["tasks"] += 1
        record = _read_record(_task_path(out_dir, task))
        if record is not None and record.get("id") == task.id and record.get("scenario") == task.data:
            group["records"].append(record)
    combinations = []
    for label in order:
        group = groups[label]
        records = group["records"]
        failed = [
            {"id": r["id"], "status": r["summary"]["status"], "reason": r["summary"].get("reason")}
            for r in records
            if r["summary"]["status"] != "complete"
        ]
        combinations.append(
            {
                "combination": label,
                "settings": group["settings"],
                "tasks": group["tasks"],
                "finished": len(records),
                "failures": len(failed),
                "failed": failed,
                "metrics": {key: over_seeds([r["summary"].get(key) for r in records]) for key in METRICS},
                "per_task": [
                    {
                        "id": r["id"],
                        "seed": r["seed"],
                        "status": r["summary"]["status"],
                        "rmse_final": r["summary"].get("rmse_final"),
                    }
                    for r in records
                ],
            }
        )
    finished = sum(c["finished"] for c in combinations)
    return {
        "complete": finished == len(tasks),
        "tasks": len(tasks),
        "finished": finished,
        "pending": len(tasks) - finished,
        "failures": sum(c["failures"] for c in combinations),
        "seeds": sorted({t.seed for t in tasks}),
        "grid": {k: _json_normal(v) for k, v in _grid_of(tasks).items()},
        "combinations": combinations,
    }


def _grid_of(tasks: list[Task]) -> dict:
    grid: dict = {}
    for task in tasks:
        for key, value in task.settings.items():
            values = grid.setdefault(key, [])
            if value not in values:
                values.append(value)
    return grid


def without_timing(agg: dict) -> dict:
    """The aggregate less what depends on the wall clock (``run`` and the :data:`TIMING_KEYS`).

    What remains is identical for any number of workers and either backend.
    """
    agg = copy.deepcopy(agg)
    agg.pop("run", None)
    for combo in agg.get("combinations", []):
        for key in TIMING_KEYS:
            combo["metrics"].pop(key, None)
    return agg


def write_aggregate(out_dir, agg: dict) -> list[Path]:
    """``sweep.json``, ``sweep.md`` and ``sweep.png`` from an aggregate (:func:`aggregate`)."""
    out_dir = Path(out_dir)
    write_json(out_dir / "sweep.json", agg)
    md = out_dir / "sweep.md"
    tmp = md.with_suffix(".md.tmp")
    tmp.write_text(sweep_markdown(agg) + "\n")
    os.replace(tmp, md)
    return [out_dir / "sweep.json", md, plot_sweep(agg, out_dir / "sweep.png")]


def read_experiment(path) -> dict:
    """The scenario mapping of a sweep's experiment file (TOML), not yet validated."""
    return read_scenario_file(path)
