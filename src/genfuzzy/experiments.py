"""Experiments end to end: run, summarize and write results (time series, figures, summary).

Everything here consumes the library's results; printing stays in the CLI. Files are written as
they are produced, so a run that stops midway leaves what it made, and ``summary.json`` records
whether each scenario completed.
"""

from __future__ import annotations

import csv
import json
import math
import os
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from . import metrics, plots
from .identification import (
    ExcitationConfig,
    IdentifierConfig,
    excitation_data,
    excitation_voltage,
    identify,
    regressor_rows,
    regressor_targets,
    valid_indices,
)
from .loop import for_plant, run_online
from .metrics import TRACKING_KEYS, seed_statistics
from .plant import ArmParams
from .results import SAMPLE_TIME_KEYS, RunResult
from .runlog import COLUMNS, FIELDS, RunStats, StreamLog, pose_angle, timeseries_rows
from .scenarios import Scenario
from .suites import suite_verdict

__all__ = [
    "pose_output",
    "summarize_run",
    "write_timeseries",
    "scenario_log",
    "write_json",
    "run_scenario",
    "identification_experiment",
    "settings_dict",
    "scenario_figures",
    "view_figures",
    "compare_figures",
    "suite_cases",
    "case_figures",
    "write_identification",
]


def write_json(path, data) -> None:
    """Write JSON atomically (a reader never sees half a file)."""
    path = Path(path)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, default=_json_default, allow_nan=False) + "\n")
    os.replace(tmp, path)


def _json_default(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    if isinstance(obj, tuple):
        return list(obj)
    raise TypeError(f"not JSON serializable: {type(obj).__name__}")


def _clean(value):
    """Replace non-finite floats by None so the summary stays valid JSON."""
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value


def pose_output(result: RunResult) -> np.ndarray:
    """The plant angle of a run as a pose relative to the reference (:func:`~genfuzzy.runlog.pose_angle`)."""
    return pose_angle(result.theta, result.yr)


def _plant_settings(plant) -> dict:
    """The arm's parameters, or a plant object's model name and nominal parameters."""
    if isinstance(plant, ArmParams):
        return asdict(plant)
    from .plants import plant_params

    params = plant_params(getattr(plant, "nominal", plant.params))
    return {"model": getattr(plant, "model", "") or type(plant).__name__, **params}


def settings_dict(scenario: Scenario) -> dict:
    loop = for_plant(scenario.loop)
    ident = loop.identifier
    return _clean(
        {
            "dt": loop.dt,
            "duration": loop.duration,
            "plant": _plant_settings(loop.plant),
            "disturbances": [{"time": d.time, **d.changes} for d in loop.disturbances],
            "reference": {k: v for k, v in asdict(loop.reference).items() if not k.startswith("_")},
            "identifier": {
                "rules": ident.n_rules,
                "y_lags": list(ident.regressor.y_lags),
                "u_lags": list(ident.regressor.u_lags),
                "coordinates": ident.regressor.coordinates,
                "wrap": ident.regressor.wrap,
                "lead": ident.regressor.lead,
                "mode": ident.mode,
                "consequent": ident.consequent,
                "ridge": ident.ridge,
                "slope_ridge": ident.slope_ridge,
                "init": ident.init,
                "window": loop.window,
                "generations_per_sample": loop.generations_per_sample,
                "online_full_fits": loop.online_full_fits,
                "warm_generations": loop.warm_generations,
                "online_mutation_scale": loop.online_mutation_scale,
                "ridge_target": loop.ridge_target,
                "prior_time_constant": loop.prior_time_constant,
                "forgetting": loop.forgetting,
            },
            "ga": asdict(ident.ga),
            "noise_std": loop.noise_std,
            "encoder_counts": loop.encoder_counts,
            "measurement_delay": loop.measurement_delay,
            "measurement_filter": loop.measurement_filter,
            "measurement_filter_order": loop.measurement_filter_order,
            "voltage_limit": loop.voltage_limit,
            "controller": loop.controller,
            "feedback": dict(zip(("kp", "kd"), loop.feedback_gains, strict=True)),
            **(
                {"pid": dict(zip(("kp", "ki", "kd"), loop.pid_gains, strict=True))}
                if loop.controller == "pid"
                else {}
            ),
            **({"faults": asdict(loop.faults)} if loop.faults.active else {}),
            "catch": asdict(loop.catch),
            "detect": asdict(loop.detect),
        }
    )


#: The summary's keys that are wall-clock measurements: they differ between runs of the same seed
#: (everything else is bit-for-bit reproducible).
TIMING_KEYS = ("ms_per_sample", "real_time_ratio", "seconds", *SAMPLE_TIME_KEYS)


def _sample_time_summary(result: RunResult) -> dict:
    """Per-sample wall time of the loop (:class:`genfuzzy.results.SampleTimes`): median, p99, max
    (ms) and the samples that took longer than dt."""
    times = result.sample_times
    return dict.fromkeys(SAMPLE_TIME_KEYS) if times is None else times.summary()


def summarize_run(scenario: Scenario, result: RunResult) -> dict:
    """The summary metrics of one run (see the README for the definitions).

    They come from the run's accumulators (:class:`genfuzzy.runlog.RunStats`): a streamed run
    carries them in ``result.stats``; for an in-memory run they are computed from its arrays by
    the same code, so both give the same numbers.
    """
    loop = scenario.loop
    stats = result.stats if result.stats is not None else RunStats.from_result(loop, result)
    times = [d.time for d in loop.disturbances]
    summary = {"status": result.status, "status_sample": result.status_sample, "reason": result.reason}
    try:
        track = metrics.tracking_from_sums(stats.periods, times)
    except ValueError as exc:  # shorter than one period (an interrupted run)
        track = {**dict.fromkeys(TRACKING_KEYS), "period_rmse": [], "note": str(exc)}
    if stats.voltage is None:  # no sample
        raise ValueError("u must hold at least one sample")
    volt = stats.voltage
    summary.update(
        {
            **{key: track[key] for key in TRACKING_KEYS},
            "max_abs_voltage": volt["max_abs_voltage"],
            "saturated_samples": volt["saturated_samples"],
            "unfired_samples": stats.unfired,
            "dropped_samples": stats.sensor[1],
            "rejected_samples": stats.sensor[2],
            "stuck_samples": stats.sensor[3],
            "catch_samples": result.catch_samples,
            "change_detections": list(result.detections),
            "ms_per_sample": result.ms_per_sample,
            "real_time_ratio": (loop.dt * 1e3) / result.ms_per_sample if result.ms_per_sample > 0 else None,
            **_sample_time_summary(result),
            "samples": result.n,
            "seconds": result.seconds,
            "period_rmse": track.get("period_rmse"),
            "full_turns": int(np.round(stats.max_deviation / (2 * np.pi))) if result.n else 0,
            "warm_start": result.warm_start,
            "seed": scenario.seed,
            "log_every": result.log_every,
            "settings": settings_dict(scenario),
        }
    )
    return _clean(summary)


def write_timeseries(path, result: RunResult) -> None:
    """CSV: time, reference input, reference output, measured and true angle, voltage, cost...

    The columns are :data:`genfuzzy.runlog.COLUMNS`; a streamed run writes the same file as it
    goes (:class:`genfuzzy.runlog.StreamLog`).
    """
    path = Path(path)
    tmp = path.with_suffix(".tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(COLUMNS)
        w.writerows(timeseries_rows({f: getattr(result, f) for f in FIELDS}))
    os.replace(tmp, path)


def scenario_log(scenario: Scenario, out_dir=None) -> StreamLog:
    """The streaming sink of a scenario: ``<out_dir>/<name>.csv`` (no file without ``out_dir``)."""
    path = None if out_dir is None else Path(out_dir) / f"{scenario.name}.csv"
    return StreamLog(path, log_every=scenario.log_every)


def run_scenario(
    scenario: Scenario,
    out_dir=None,
    *,
    plant=None,
    callback=None,
    stop=None,
    figures=True,
    stream=True,
    views=False,
):
    """Run one scenario; write ``<name>.csv`` and figures to ``out_dir`` if given.

    ``stream`` (the default): the time series is appended to ``<name>.csv`` in chunks as the run
    goes (:class:`genfuzzy.runlog.StreamLog`), so the run's memory does not grow with its length
    and a run that stops or fails midway leaves every sample up to the last; the returned result
    then holds every ``scenario.log_every``-th sample (all of them for runs of up to
    :data:`genfuzzy.runlog.FIGURE_SAMPLES` samples when ``log_every`` is unset), which the
    figures use, and the summary's accumulators over all samples. ``stream=False``: the whole run
    in memory, the CSV written at the end.

    ``views`` (fuzzy controller only) also records the rules and their firing
    (:class:`~genfuzzy.views.RuleRecorder`) and writes :func:`view_figures`.

    ``plant`` (a :class:`~genfuzzy.plant.Plant`) replaces the scenario's plant, checked as in
    :class:`~genfuzzy.loop.LoopConfig`.

    Returns ``(result, summary)``.
    """
    if plant is not None:
        scenario = replace(scenario, loop=replace(scenario.loop, plant=plant))
    recorder = None
    if views and scenario.loop.controller == "fuzzy":
        from .views import RuleRecorder

        recorder = RuleRecorder(scenario.loop)
    if stream:
        log = scenario_log(scenario, out_dir)
        try:
            result = run_online(
                scenario.loop, scenario.seed, callback=callback, stop=stop, log=log, observer=recorder
            )
        except BaseException:
            log.abort()
            raise
    else:
        result = run_online(scenario.loop, scenario.seed, callback=callback, stop=stop, observer=recorder)
    summary = summarize_run(scenario, result)
    if out_dir is not None:
        out_dir = Path(out_dir)
        if not stream:
            write_timeseries(out_dir / f"{scenario.name}.csv", result)
        if figures and result.t.size > 1:
            scenario_figures(scenario, result, out_dir)
        if recorder is not None and result.n > 1:
            view_figures(scenario, result, recorder, out_dir)
    return result, summary


#: File suffixes of :func:`view_figures` (``<name><suffix>.png``), in the order reports list them.
VIEW_SUFFIXES = ("-rules", "-firing", "-identifier-cost")


def view_figures(scenario: Scenario, result: RunResult, recorder, out_dir) -> list:
    """The researcher's views of one run: membership functions at the recorder's snapshots,
    rule firing over the run, the identifier's cost per sample; and ``<name>-rules.json`` with
    the snapshots (physical units) and how far the rules moved."""
    out_dir = Path(out_dir)
    name = scenario.name
    dist = scenario.loop.disturbances
    phi, t, unfired = recorder.firing_matrix()
    files = [
        plots.plot_membership_snapshots(
            recorder.snapshots, out_dir / f"{name}-rules.png", title=f"{name}: membership functions"
        ),
        plots.plot_rule_firing(
            phi,
            t,
            out_dir / f"{name}-firing.png",
            title=f"{name}: normalized rule firing for the controller's query",
            disturbances=dist,
            result=result,
            unfired=unfired,
        ),
        plots.plot_identifier_cost(
            result,
            out_dir / f"{name}-identifier-cost.png",
            title=f"{name}: identifier's best cost per sample",
            disturbances=dist,
        ),
    ]
    write_json(out_dir / f"{name}-rules.json", _clean(recorder.to_dict()))
    return files


#: File suffixes of :func:`scenario_figures` (``<name><suffix>.png``), in the order reports list them.
TRACKING_SUFFIXES = ("", "-after-change", "-converged")


def scenario_figures(scenario: Scenario, result: RunResult, out_dir) -> list:
    """The whole run, and for a disturbance the period right after it and the last period."""
    out_dir = Path(out_dir)
    loop = scenario.loop
    period = loop.reference.period
    # (suffix, title, t0, t1, disturbances marked), one figure each
    windows = [("", "whole run", None, None, loop.disturbances)]
    if loop.disturbances and result.n:
        d = loop.disturbances[0]
        t_end = result.t[-1]
        windows += [
            (
                "-after-change",
                f"immediately after the change at t = {d.time:g} s",
                d.time - period / 4,
                d.time + period * 1.25,
                loop.disturbances,
            ),
            ("-converged", "after re-convergence (last period)", t_end - period, t_end, ()),
        ]
    pose = pose_output(result)
    return [
        plots.plot_tracking(
            result,
            out_dir / f"{scenario.name}{suffix}.png",
            angle=pose,
            title=f"{scenario.name}: {what}",
            t0=t0,
            t1=t1,
            disturbances=marked,
        )
        for suffix, what, t0, t1, marked in windows
    ]


def compare_figures(out_dir, scenarios: dict, results: dict) -> list:
    """``compare-mass-<mass>kg.png``: every controller's run for one load change, overlaid.

    ``scenarios`` and ``results``: (mass in kg, variant) -> Scenario and RunResult; a mass
    without results gets no figure.
    """
    out_dir = Path(out_dir)
    files = []
    for mass in sorted({m for m, _ in scenarios}):
        runs = {v: results[(m, v)] for (m, v) in scenarios if m == mass and (m, v) in results}
        if runs:
            sc = scenarios[(mass, "genfuzzy")]
            files.append(
                plots.plot_overlay(
                    runs,
                    out_dir / f"compare-mass-{mass:g}kg.png",
                    title=f"2 kg -> {mass:g} kg at t = {sc.loop.disturbances[0].time:g} s",
                    disturbances=sc.loop.disturbances,
                )
            )
    return files


def suite_cases(data: dict, scenarios: dict) -> tuple[dict, dict]:
    """The suite's verdict per case (:func:`genfuzzy.suites.suite_verdict`) over its seeds.

    ``data``: the suite's summary (``seeds``, ``scenarios`` by ``<case>@seed<N>``,
    ``exact_inverse`` by ``<case>@exact-inverse``); ``scenarios``: case -> Scenario. Returns
    (case -> passing, runs, reasons, final RMSE and recovery statistics over seeds, the
    exact-model inverse's; case -> [(seed, passed, reason)]).
    """
    final = seed_statistics(data["scenarios"], "rmse_final")
    rec = seed_statistics(data["scenarios"], "recovery_time_s")
    cases, verdicts = {}, {}
    for name, sc in scenarios.items():
        bound = data["exact_inverse"].get(f"{name}@exact-inverse")
        runs = {
            s: data["scenarios"][f"{name}@seed{s}"]
            for s in data["seeds"]
            if f"{name}@seed{s}" in data["scenarios"]
        }
        verdicts[name] = [(s, *suite_verdict(name, summary, sc, bound=bound)) for s, summary in runs.items()]
        cases[name] = {
            "passing": sum(v[1] for v in verdicts[name]),
            "runs": len(verdicts[name]),
            "reasons": "; ".join(f"seed {s}: {reason}" for s, ok, reason in verdicts[name] if not ok),
            "rmse_final": final.get(name),
            "recovery_time_s": rec.get(name),
        }
        if bound is not None:
            cases[name]["exact_inverse"] = {
                "rmse_final": bound.get("rmse_final"),
                "recovery_time_s": bound.get("recovery_time_s"),
                "status": bound.get("status"),
            }
    return cases, verdicts


def case_figures(out_dir, data: dict, scenarios: dict, verdicts: dict) -> list:
    """``<case>.png`` per suite case with runs: every seed's RMSE per reference period beside
    its threshold and the exact-model inverse's (:func:`genfuzzy.plots.plot_case_periods`).

    ``verdicts``: case -> [(seed, passed, reason)], as :func:`suite_cases` returns.
    """
    out_dir = Path(out_dir)
    files = []
    for name, sc in scenarios.items():
        if not verdicts[name]:
            continue
        passing = sum(v[1] for v in verdicts[name])
        files.append(
            plots.plot_case_periods(
                {
                    f"seed {s}" + ("" if ok else ", fails"): data["scenarios"][f"{name}@seed{s}"]
                    for s, ok, _ in verdicts[name]
                },
                out_dir / f"{name}.png",
                title=f"{name}: {passing} of {len(verdicts[name])} seeds pass",
                period=sc.loop.reference.period,
                disturbances=sc.loop.disturbances,
                bound=data["exact_inverse"].get(f"{name}@exact-inverse"),
            )
        )
    return files


def identification_experiment(
    config: IdentifierConfig,
    *,
    seed: int,
    generations: int,
    dt: float = 0.05,
    plant: ArmParams | None = None,
    excitation: ExcitationConfig | None = None,
    snapshot_at=(5, 20),
    callback=None,
):
    """Offline inverse identification on excitation data, validated on fresh data (Figs. 6-9).

    Returns a dict with the training/validation data, the result and the summary metrics.
    """
    plant = plant or ArmParams()
    excitation = excitation or ExcitationConfig()
    rng = np.random.default_rng(seed)
    train_rng, val_rng, ga_rng = rng.spawn(3)
    spec = config.regressor

    def data(r):
        u = excitation_voltage(excitation, dt, r)
        y = excitation_data(plant, dt, u)
        k = valid_indices(y.size, spec)
        return regressor_rows(y, u, k, spec, dt), regressor_targets(u, k, spec), k * dt

    X, t, time_train = data(train_rng)
    Xv, tv, time_val = data(val_rng)
    started = time.perf_counter()
    result = identify(X, t, config, ga_rng, generations, snapshot_at=snapshot_at, callback=callback)
    seconds = time.perf_counter() - started
    generations = len(result.best_cost) - 1  # fewer if stopped early
    fit = result.system(X)
    fit_val = result.system(Xv)
    train_rmse = float(np.sqrt(np.mean((fit - t) ** 2)))
    val_rmse = float(np.sqrt(np.mean((fit_val - tv) ** 2)))
    summary = {
        "train_rmse": train_rmse,
        "train_nrmse": train_rmse / float(np.std(t)),
        "validation_rmse": val_rmse,
        "validation_nrmse": val_rmse / float(np.std(tv)),
        "generations": generations,
        "seconds": seconds,
        "ms_per_generation": 1e3 * seconds / max(generations, 1),
        "seed": seed,
        "train_samples": int(t.size),
        "validation_samples": int(tv.size),
        "train_unfired": result.unfired,
        "mode": config.mode,
        "rules": config.n_rules,
        "regressor": {
            "y_lags": list(spec.y_lags),
            "u_lags": list(spec.u_lags),
            "coordinates": spec.coordinates,
        },
        "target_std_V": float(np.std(t)),
    }
    return {
        "X": X,
        "t": t,
        "time": time_train,
        "Xv": Xv,
        "tv": tv,
        "time_val": time_val,
        "result": result,
        "summary": _clean(summary),
    }


def write_identification(exp: dict, config: IdentifierConfig, out_dir, *, prefix: str = "identification"):
    """Figures 6-9, the saved best model and the summary of an identification experiment."""
    out_dir = Path(out_dir)
    result = exp["result"]
    X, t, tt = exp["X"], exp["t"], exp["time"]
    files = []
    gens = sorted(g for g in result.snapshots if g > 0)
    for g in gens:
        sys_g = config.system(result.snapshots[g], result.scaling)
        files.append(
            plots.plot_identification_snapshot(
                tt,
                t,
                sys_g(X),
                g,
                out_dir / f"{prefix}-gen{g}.png",
                title_extra=f" (training data, MSE {np.mean((sys_g(X) - t) ** 2):.3g} V$^2$)",
            )
        )
    files.append(
        plots.plot_identification_snapshot(
            exp["time_val"],
            exp["tv"],
            result.system(exp["Xv"]),
            gens[-1] if gens else 0,
            out_dir / f"{prefix}-validation.png",
            title_extra=" (fresh validation data)",
        )
    )
    files.append(plots.plot_cost_history({"best cost": result.best_cost}, out_dir / f"{prefix}-cost.png"))
    result.system.save(out_dir / f"{prefix}-model.json")
    return files
