"""Bad input is rejected at the boundary with one line that names the setting.

Three tables of cases, then a property-based fuzz of the scenario loader:

* scenario mappings through :func:`genfuzzy.scenarios.scenario_from_mapping` (fast, most cases):
  wrong types, unknown keys in every table, missing and inconsistent values, and every numeric
  setting set to NaN, +-inf, a negative number, zero (where it must be positive) and an absurdly
  large number; each must raise ``ValueError`` whose message names the setting;
* the command line (one case per command as a real ``python -m genfuzzy.cli`` process, the rest
  through :func:`genfuzzy.cli.main`): bad files, bad output folders, bad options; each must exit
  with code 2 and print exactly one line to stderr, naming the setting, and create no output;
* corrupted rule tables for :meth:`genfuzzy.fuzzy.FuzzySystem.load`.

Cases carrying a ``found_bug`` mark were bugs in ``src/`` when this suite was written (the reason
says what happened then: a traceback, a hang, a wrong message, a file outside ``--out``); all of
them are fixed and the cases now pass like the others. The marks stay as the record of what the
suite found.
"""

from __future__ import annotations

import copy
import datetime
import json
import math
import os
import re
import subprocess
import sys
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from _shared import TINY, TINY_TOML  # a scenario that loads: every case changes one thing in it
from genfuzzy.fuzzy import FuzzySystem
from genfuzzy.genetic import GAConfig
from genfuzzy.identification import ExcitationConfig
from genfuzzy.plant import ArmParams
from genfuzzy.reference import ReferenceConfig
from genfuzzy.scenarios import (
    IDENTIFIER_KEYS,
    PID_KEYS,
    TOP_LEVEL_KEYS,
    Scenario,
    load_scenario,
    scenario_from_mapping,
)

HUGE_INT = 10**400  # valid TOML (tomllib reads any integer), beyond float range


def _xfail(reason: str):
    """Record a bug this case found (fixed since); the case must pass."""
    return pytest.mark.found_bug(reason=reason)


def _set(mapping: dict, path: str, value) -> dict:
    """A copy of ``mapping`` with ``path`` ("key", "table.key" or "disturbance.key") set."""
    out = copy.deepcopy(mapping)
    table, _, key = path.rpartition(".")
    if not table:
        out[key] = value
    elif table == "disturbance":
        out["disturbance"] = [{"time": 2.0, "mass": 3.0, key: value}]
    else:
        out.setdefault(table, {})[key] = value
    return out


def _tiny(**tables) -> dict:
    """TINY with whole settings replaced or tables merged: _tiny(ga={"elite": 50})."""
    out = copy.deepcopy(TINY)
    for key, value in tables.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = {**out[key], **value}
        else:
            out[key] = value
    return out


def test_tiny_scenario_loads():
    scenario = scenario_from_mapping(TINY)
    assert scenario.loop.n_samples == 80 and scenario.loop.window == 30


# ------------------------------------------------------------------- scenario mappings, by hand
def _case(id_, mapping, match, reason=None):
    marks = () if reason is None else (_xfail(reason),)
    return pytest.param(mapping, match, id=id_, marks=marks)


WRONG_TYPES = [
    _case("seed-string", _tiny(seed="1"), r"\bseed\b"),
    _case("seed-bool", _tiny(seed=True), r"\bseed\b"),
    _case("seed-float", _tiny(seed=1.0), r"\bseed\b"),
    _case("duration-string", _tiny(duration="10"), r"\bduration\b"),
    _case("dt-list", _tiny(dt=[0.05]), r"\bdt\b"),
    _case("noise_std-table", _tiny(noise_std={"std": 0.1}), r"\bnoise_std\b"),
    _case("voltage_limit-string", _tiny(voltage_limit="20 V"), r"\bvoltage_limit\b"),
    _case("controller-list", _tiny(controller=["pid"]), r"\bcontroller\b"),
    _case("controller-misspelled", _tiny(controller="pdi"), r"\bcontroller\b"),
    _case("name-int", _tiny(name=3), r"\bname\b"),
    _case("log_every-float", _tiny(log_every=2.5), r"\blog_every\b"),
    _case("log_every-float-integral", _tiny(log_every=10.0), r"\blog_every\b"),
    _case("log_every-string", _tiny(log_every="auto"), r"\blog_every\b"),
    _case("name-empty", _tiny(name=" "), r"\bname\b"),
    _case("plant-list", _tiny(plant=[1.0]), r"\bplant\b"),
    _case("plant-number", _tiny(plant=2.0), r"\bplant\b"),
    _case("plant.mass-string", _tiny(plant={"mass": "2"}), r"plant\.mass"),
    _case("plant.mass-bool", _tiny(plant={"mass": True}), r"plant\.mass"),
    _case("plant.friction-date", _tiny(plant={"friction": datetime.date(2005, 1, 1)}), r"plant\.friction"),
    _case("reference-list", _tiny(reference=[2.0]), r"\breference\b"),
    _case("reference.period-string", _tiny(reference={"period": "2"}), r"reference\.period"),
    _case("reference.order-float", _tiny(reference={"order": 3.0}), r"reference\.order"),
    _case("reference.shape-list", _tiny(reference={"shape": ["square"]}), r"reference\.shape"),
    _case("reference.seed-bool", _tiny(reference={"shape": "steps", "seed": True}), r"reference\.seed"),
    _case(
        "reference.csv_path-int",
        _tiny(reference={"shape": "csv", "csv_path": 3}),
        r"reference\.csv_path",
        reason="the message is numpy's two-line TypeError text ('reference: fname must be a string, a "
        "filehandle, ...\\nor an iterator of strings...'), which does not name reference.csv_path",
    ),
    _case("identifier-list", _tiny(identifier=[10]), r"\bidentifier\b"),
    _case("identifier.rules-bool", _tiny(identifier={"rules": True}), r"identifier\.rules"),
    _case("identifier.rules-float", _tiny(identifier={"rules": 10.0}), r"identifier\.rules"),
    _case("identifier.y_lags-string", _tiny(identifier={"y_lags": "0,1,2"}), r"identifier\.y_lags"),
    _case("identifier.y_lags-strings", _tiny(identifier={"y_lags": ["0", "1"]}), r"identifier\.y_lags"),
    _case("identifier.u_lags-table", _tiny(identifier={"u_lags": {"a": 2}}), r"identifier\.u_lags"),
    _case("identifier.wrap-int", _tiny(identifier={"wrap": 1}), r"identifier\.wrap"),
    _case("identifier.mode-int", _tiny(identifier={"mode": 1}), r"identifier\.mode"),
    _case("identifier.preset-list", _tiny(identifier={"preset": ["paper"]}), r"identifier\.preset"),
    _case("identifier.window-float", _tiny(identifier={"window": 30.0}), r"identifier\.window"),
    _case("ga-list", _tiny(ga=[50]), r"\bga\b"),
    _case("ga.population-string", _tiny(ga={"population": "10"}), r"\bga\b.*\bpopulation\b"),
    _case("ga.population-float", _tiny(ga={"population": 10.0}), r"\bga\b.*\bpopulation\b"),
    _case("ga.selection-list", _tiny(ga={"selection": ["roulette"]}), r"\bga\b.*\bselection\b"),
    _case("ga.preset-misspelled", _tiny(ga={"preset": "papr"}), r"\bga\b.*\bpreset\b"),
    _case("excitation-list", _tiny(excitation=[18.0]), r"\bexcitation\b"),
    _case("excitation.level-string", _tiny(excitation={"level": "18"}), r"excitation\.level"),
    _case("pid-number", _tiny(pid=60.0), r"\bpid\b"),
    _case("pid.kp-list", _tiny(pid={"kp": [60.0]}), r"pid\.kp"),
    _case("disturbance-string", _tiny(disturbance="mass=3"), r"\bdisturbance\b"),
    _case("disturbance-of-numbers", _tiny(disturbance=[3.0]), r"disturbance\[0\]"),
    _case("disturbance.time-string", _set(TINY, "disturbance.time", "2"), r"disturbance\[0\]\.time"),
    _case("disturbance.mass-bool", _set(TINY, "disturbance.mass", True), r"disturbance\[0\]\.mass"),
]

UNKNOWN_KEYS = [
    _case("top-duraton", _tiny(duraton=4.0), r"duraton"),
    _case("top-seeds", _tiny(seeds=[1, 2]), r"seeds"),
    _case("plant.mas", _tiny(plant={"mas": 3.0}), r"plant\.mas\b"),
    _case("plant.Mass", _tiny(plant={"Mass": 3.0}), r"plant\.Mass\b"),
    _case("reference.perod", _tiny(reference={"perod": 2.0}), r"reference\.perod"),
    _case("identifier.rule", _tiny(identifier={"rule": 10}), r"identifier\.rule\b"),
    _case("ga.populaton", _tiny(ga={"populaton": 50}), r"populaton"),
    _case("excitation.levl", _tiny(excitation={"levl": 18.0}), r"excitation\.levl"),
    _case("pid.kq", _tiny(pid={"kq": 1.0}), r"pid\.kq"),
    _case("disturbance.masss", _set(TINY, "disturbance.masss", 3.0), r"disturbance\[0\]\.masss"),
    _case("disturbance.tiem", _tiny(disturbance=[{"tiem": 2.0, "mass": 3.0}]), r"disturbance\[0\]"),
]

MISSING = [
    _case("disturbance-without-time", _tiny(disturbance=[{"mass": 3.0}]), r"disturbance\[0\]\.time"),
    _case("disturbance-changes-nothing", _tiny(disturbance=[{"time": 2.0}]), r"disturbance\[0\]"),
    _case("csv-reference-without-path", _tiny(reference={"shape": "csv"}), r"reference\.csv_path"),
    _case(
        "csv-reference-missing-file",
        _tiny(reference={"shape": "csv", "csv_path": "/nonexistent/r.csv"}),
        r"reference\.csv_path",
    ),
]

INCONSISTENT = [
    _case("window-shorter-than-lags", _tiny(identifier={"window": 3}), r"identifier\.window"),
    _case(
        "window-shorter-than-paper-lags",
        _tiny(identifier={"preset": "paper", "window": 10}),
        r"identifier\.window",
    ),
    _case("ga.elite-equals-population", _tiny(ga={"population": 10, "elite": 10}), r"\bga\b.*\belite\b"),
    _case("ga.elite-above-population", _tiny(ga={"population": 10, "elite": 20}), r"\bga\b.*\belite\b"),
    _case("ga.elite-above-default-population", _tiny(ga={"elite": 50}), r"\bga\b.*\belite\b"),
    _case(
        "ga.alpha_low-above-alpha_high",
        _tiny(ga={"alpha_low": 1.0, "alpha_high": 0.5}),
        r"\bga\b.*\balpha_low\b",
    ),
    _case("disturbance-at-end", _tiny(disturbance=[{"time": 4.0, "mass": 3.0}]), r"disturbance\[0\]\.time"),
    _case(
        "disturbance-after-end", _tiny(disturbance=[{"time": 9.0, "mass": 3.0}]), r"disturbance\[0\]\.time"
    ),
    _case(
        "second-disturbance-after-end",
        _tiny(disturbance=[{"time": 1.0, "mass": 3.0}, {"time": 5.0, "mass": 1.0}]),
        r"disturbance\[1\]\.time",
    ),
    _case("duration-shorter-than-period", _tiny(reference={"period": 10.0}), r"reference\.period"),
    _case(
        "excitation.hold_min-above-hold_max",
        _tiny(excitation={"hold_min": 3.0, "hold_max": 1.0}),
        r"excitation\.hold_min",
    ),
    _case(
        "identifier.min_width-above-max_width",
        _tiny(identifier={"min_width": 2.0, "max_width": 1.0}),
        r"identifier\.min_width",
    ),
    _case(
        "linear-consequent-in-ga-mode",
        _tiny(identifier={"mode": "ga", "consequent": "linear"}),
        r"identifier\.consequent",
    ),
    _case("differences-need-consecutive-lags", _tiny(identifier={"y_lags": [0, 2]}), r"identifier\.y_lags"),
    _case(
        "u_lag-1-is-the-target",
        _tiny(identifier={"coordinates": "lags", "u_lags": [1]}),
        r"identifier\.u_lags",
    ),
    _case("measurement_filter-negative", _tiny(measurement_filter=-1.0), r"measurement_filter"),
    _case("measurement_filter-string", _tiny(measurement_filter="10"), r"measurement_filter"),
    _case("catch-number", _tiny(catch=2.0), r"\bcatch\b"),
    _case("catch.sped", _tiny(catch={"sped": 2.0}), r"catch\.sped"),
    _case("catch.speed-negative", _tiny(catch={"speed": -1.0}), r"catch\.speed"),
    _case("catch.speed-nan", _tiny(catch={"speed": math.nan}), r"catch\.speed"),
    _case("catch.speed-huge", _tiny(catch={"speed": 1e300}), r"catch\.speed"),
    _case("catch.gain-negative", _tiny(catch={"gain": -10.0}), r"catch\.gain"),
    _case("catch.gain-string", _tiny(catch={"gain": "10"}), r"catch\.gain"),
    _case("catch.confirm-zero", _tiny(catch={"confirm": 0}), r"catch\.confirm"),
    _case("catch.confirm-float", _tiny(catch={"confirm": 2.5}), r"catch\.confirm"),
    _case("catch.release-above-one", _tiny(catch={"release": 1.5}), r"catch\.release"),
    _case("catch.discount-above-one", _tiny(catch={"discount": 2.0}), r"catch\.discount"),
    _case("catch.discount-negative", _tiny(catch={"discount": -0.1}), r"catch\.discount"),
    _case("catch.lead-negative", _tiny(catch={"lead": -1.0}), r"catch\.lead"),
    _case("catch.lead-nan", _tiny(catch={"lead": math.nan}), r"catch\.lead"),
    _case("catch.lead-huge", _tiny(catch={"lead": 1e3}), r"catch\.lead"),
    _case("catch.lead-string", _tiny(catch={"lead": "1"}), r"catch\.lead"),
    _case("catch.learn-int", _tiny(catch={"learn": 1}), r"catch\.learn"),
    _case("catch.learn-string", _tiny(catch={"learn": "yes"}), r"catch\.learn"),
    _case("detect-number", _tiny(detect=50.0), r"\bdetect\b"),
    _case("detect.ration", _tiny(detect={"ration": 50.0}), r"detect\.ration"),
    _case("detect.ratio-negative", _tiny(detect={"ratio": -1.0}), r"detect\.ratio"),
    _case("detect.ratio-nan", _tiny(detect={"ratio": math.nan}), r"detect\.ratio"),
    _case("detect.ratio-bool", _tiny(detect={"ratio": True}), r"detect\.ratio"),
    _case("detect.time_constant-zero", _tiny(detect={"time_constant": 0.0}), r"detect\.time_constant"),
    _case("detect.confirm-zero", _tiny(detect={"confirm": 0}), r"detect\.confirm"),
    _case("detect.confirm-float", _tiny(detect={"confirm": 2.5}), r"detect\.confirm"),
    _case("detect.holdoff-negative", _tiny(detect={"holdoff": -1.0}), r"detect\.holdoff"),
    _case("detect.memory-negative", _tiny(detect={"memory": -0.1}), r"detect\.memory"),
    _case("detect.memory-huge", _tiny(detect={"memory": 1e5}), r"detect\.memory"),
    _case("detect.memory-nan", _tiny(detect={"memory": math.nan}), r"detect\.memory"),
    _case("detect.floor-zero", _tiny(detect={"floor": 0.0}), r"detect\.floor"),
    _case("detect.discount-above-one", _tiny(detect={"discount": 1.5}), r"detect\.discount"),
    _case("detect.rescale-negative", _tiny(detect={"rescale": -1.0}), r"detect\.rescale"),
    _case("detect.rescale-string", _tiny(detect={"rescale": "10"}), r"detect\.rescale"),
    _case("detect.filter_scale-zero", _tiny(detect={"filter_scale": 0.0}), r"detect\.filter_scale"),
    _case("detect.filter_scale-huge", _tiny(detect={"filter_scale": 1e4}), r"detect\.filter_scale"),
    _case("detect.filter_scale-nan", _tiny(detect={"filter_scale": math.nan}), r"detect\.filter_scale"),
    _case(
        "identifier.slope_ridge-negative", _tiny(identifier={"slope_ridge": -0.1}), r"identifier\.slope_ridge"
    ),
    _case(
        "identifier.slope_ridge-inf", _tiny(identifier={"slope_ridge": math.inf}), r"identifier\.slope_ridge"
    ),
    _case("identifier.lead-zero", _tiny(identifier={"lead": 0}), r"identifier\.lead"),
    _case("identifier.lead-float", _tiny(identifier={"lead": 1.5}), r"identifier\.lead"),
    _case("identifier.lead-string", _tiny(identifier={"lead": "2"}), r"identifier\.lead"),
    _case(
        "u_lag-not-older-than-lead",
        _tiny(identifier={"coordinates": "lags", "u_lags": [2], "lead": 2}),
        r"identifier\.u_lags",
    ),
    _case("too-many-samples", _tiny(dt=1e-4, duration=1e6), r"duration / dt"),
    _case(
        "dt-longer-than-duration",
        _tiny(dt=1.0, duration=0.5, reference={"period": 0.4}),
        r"\bdt\b",
        reason="accepted: a run of round(0.5 / 1.0) = 0 samples, which then crashes in "
        "metrics.voltage_metrics with a traceback (ValueError: u must hold at least one sample)",
    ),
    _case(
        "name-with-slash",
        _tiny(name="a/b"),
        r"\bname\b",
        reason="accepted: the run then crashes writing <out>/a/b.tmp (FileNotFoundError traceback)",
    ),
    _case(
        "name-escapes-out",
        _tiny(name="../escaped"),
        r"\bname\b",
        reason="accepted: the run writes ../escaped.csv and .png outside the --out folder",
    ),
    _case(
        "excitation-shorter-than-the-lags",
        _tiny(excitation={"duration": 0.1}),
        r"excitation\.duration",
        reason="accepted: 2 excitation samples leave no regressor row; the warm start crashes with "
        "IndexError: index 0 is out of bounds for axis 0 with size 0",
    ),
    _case(
        "excitation-holds-too-short",
        _tiny(excitation={"hold_min": 1e-9, "hold_max": 1e-9}),
        r"excitation\.hold_min",
        reason="accepted: excitation_voltage then loops 5e9 times in Python (hangs); SIGTERM is caught "
        "by the CLI but not polled during the warm start, so only SIGKILL ends it",
    ),
    _case(
        "reference.step_time-tiny",
        _tiny(reference={"shape": "steps", "step_time": 1e-300}),
        r"reference\.step_time",
        reason="accepted: reference_input then fails with IndexError: index -9223372036854775808 "
        "(t / step_time overflows int64)",
    ),
    _case(
        "plant.inductance-tiny",
        _tiny(plant={"inductance": 1e-300}),
        r"plant\.inductance",
        reason="accepted: the warm start then fails with a traceback, ValueError: genes0 must be finite",
    ),
    _case(
        "identifier.rules-at-its-maximum",
        _tiny(identifier={"rules": 2000}),
        r"identifier\.rules",
        reason="2000 is inside the allowed [1, 2000], but the hybrid/linear fit then needs 37 GiB "
        "(MemoryError, shape (50, 10000, 10000)) on the first generation",
    ),
]

# Integers beyond float range: math.isfinite() raises OverflowError, not ValueError.
HUGE_INTEGERS = [
    _case(
        f"{path}-10**400",
        _set(TINY, path, HUGE_INT),
        re.escape(path).replace("disturbance", r"disturbance\[0\]"),
        reason=f"OverflowError (int too large to convert to float) escapes instead of a ValueError "
        f"naming {path}; the CLI prints a traceback",
    )
    for path in (
        "seed",
        "duration",
        "plant.mass",
        "reference.period",
        "identifier.ridge",
        "excitation.level",
        "disturbance.time",
    )
] + [
    _case(
        "ga.mutation_rate-10**400",
        _tiny(ga={"mutation_rate": HUGE_INT}),
        r"\bga\b.*\bmutation_rate\b",
        reason="the message is numpy's \"ga: ufunc 'isfinite' not supported for the input types...\", "
        "which does not name ga.mutation_rate",
    ),
]


@pytest.mark.parametrize(
    ("mapping", "match"), WRONG_TYPES + UNKNOWN_KEYS + MISSING + INCONSISTENT + HUGE_INTEGERS
)
def test_scenario_mapping_rejected(mapping, match):
    with pytest.raises(ValueError, match=match) as info:
        scenario_from_mapping(mapping)
    assert "\n" not in str(info.value)


# ------------------------------------------------------------ every numeric setting, generated
def _numeric_settings() -> dict:
    """Every numeric setting a scenario file can hold -> its default (int or float)."""
    out = {
        k: TOP_LEVEL_KEYS[k]
        for k in ("seed", "duration", "dt", "noise_std", "measurement_filter", "angle_bound")
    }
    out["voltage_limit"] = 20.0  # default None (no limit)
    out.update({f"plant.{f.name}": getattr(ArmParams(), f.name) for f in fields(ArmParams)})
    ref = ReferenceConfig()
    out.update(
        {f"reference.{k}": getattr(ref, k) for k in ("amplitude", "period", "bandwidth", "order", "seed")}
    )
    out["reference.period"] = TINY["reference"]["period"]  # the default 20 s exceeds TINY's duration
    out["reference.step_time"] = 1.0  # default None (half a period)
    out.update(
        {
            f"identifier.{k}": v
            for k, v in IDENTIFIER_KEYS.items()
            if isinstance(v, (int, float)) and not isinstance(v, bool)
        }
    )
    out.update(
        {
            f"ga.{k}": v
            for k, v in asdict(GAConfig()).items()
            if isinstance(v, (int, float)) and not isinstance(v, bool)
        }
    )
    out.update({f"excitation.{k}": v for k, v in asdict(ExcitationConfig()).items()})
    out.update({f"pid.{k}": v for k, v in PID_KEYS.items()})
    out["disturbance.time"] = 2.0
    out["disturbance.mass"] = 3.0
    out["log_every"] = 10  # default None (automatic)
    return out


NUMERIC = _numeric_settings()
# Settings that must be > 0 (zero is as wrong as a negative number).
STRICTLY_POSITIVE = {
    "log_every",
    "duration",
    "dt",
    "voltage_limit",
    "angle_bound",
    "plant.mass",
    "plant.length",
    "plant.inertia",
    "plant.resistance",
    "plant.inductance",
    "plant.torque_constant",
    "reference.amplitude",
    "reference.period",
    "reference.bandwidth",
    "reference.order",
    "measurement_filter_order",
    "identifier.lead",
    "reference.step_time",
    "identifier.rules",
    "identifier.init_width",
    "identifier.min_width",
    "identifier.max_width",
    "identifier.window",
    "ga.population",
    "ga.elite",
    "ga.tournament_size",
    "excitation.level",
    "excitation.hold_min",
    "excitation.hold_max",
    "excitation.smoothing",
    "excitation.duration",
    "disturbance.time",
    "disturbance.mass",
}
MAY_BE_NEGATIVE = {"ga.alpha_low", "ga.alpha_high", "reference.offset", "excitation.center"}
NO_UPPER_BOUND = (
    "accepted: the setting has no upper bound (STYLE rule 9 asks for the allowed range); the run then "
)
GENES0 = "fails in the warm start: ValueError: genes0 must be finite (traceback)"
# What an absurdly large value (1e300, or 10**12 for an integer) does today, where it is accepted.
ACCEPTED_HUGE = {
    "plant.mass": NO_UPPER_BOUND + "goes on with a 1e300 kg load",
    "plant.length": NO_UPPER_BOUND + "fails: OverflowError (34, 'Numerical result out of range') traceback",
    "plant.inertia": NO_UPPER_BOUND + "goes on with a 1e300 kg m^2 link",
    "plant.friction": NO_UPPER_BOUND + GENES0,
    "plant.resistance": NO_UPPER_BOUND + GENES0,
    "plant.inductance": NO_UPPER_BOUND + "goes on with a 1e300 H armature",
    "plant.back_emf": NO_UPPER_BOUND + GENES0,
    "plant.torque_constant": NO_UPPER_BOUND + GENES0,
    "plant.gravity": NO_UPPER_BOUND + "diverges at sample 0",
    "disturbance.mass": NO_UPPER_BOUND + "goes on with a 1e300 kg load after the change",
    "reference.bandwidth": NO_UPPER_BOUND + "fails: OverflowError in the reference model (bandwidth**order)",
    "reference.step_time": NO_UPPER_BOUND + "holds one level for the whole run",
    "ga.population": NO_UPPER_BOUND + "fails with MemoryError allocating the population (traceback)",
    "ga.tournament_size": NO_UPPER_BOUND + "fails with MemoryError drawing the contestants (traceback)",
    "ga.alpha_high": NO_UPPER_BOUND + "completes with crossover steps of 1e300",
    "ga.mutation_scale": NO_UPPER_BOUND + "overflows (RuntimeWarning) and the arm diverges",
}


def _setting_pattern(path: str) -> str:
    table, _, key = path.rpartition(".")
    if table == "ga":  # the GA's own checks, named as the file does: "ga.elite must ..."
        return rf"(?<![\w.])ga\.{key}\b"
    if table == "disturbance":
        return rf"disturbance\[0\]\.{key}\b"
    return rf"(?<![\w.]){re.escape(path)}\b"


def _numeric_cases():
    for path, default in NUMERIC.items():
        integer = isinstance(default, int)
        bad = {
            "nan": math.nan,
            "inf": math.inf,
            "minus-inf": -math.inf,
            "string": "1",
            "bool": True,
            "list": [1],
        }
        if path not in MAY_BE_NEGATIVE:
            bad["negative"] = -1 if integer else -1.0
        if path in STRICTLY_POSITIVE:
            bad["zero"] = 0 if integer else 0.0
        if path == "seed":
            bad["huge"] = 2**64
        elif path != "reference.seed":  # any integer is a fine seed for the reference's own stream
            bad["huge"] = 10**12 if integer else 1e300
        for name, value in bad.items():
            marks = ()
            if name == "huge" and path in ACCEPTED_HUGE:
                marks = (_xfail(ACCEPTED_HUGE[path]),)
            yield pytest.param(path, value, id=f"{path}-{name}", marks=marks)


@pytest.mark.parametrize(("path", "value"), list(_numeric_cases()))
def test_numeric_setting_rejected(path, value):
    with pytest.raises(ValueError, match=_setting_pattern(path)) as info:
        scenario_from_mapping(_set(TINY, path, value))
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("path", sorted(NUMERIC))
def test_numeric_setting_default_accepted(path):
    """The bad-value cases change one thing in a scenario that loads (so they test that thing)."""
    assert isinstance(scenario_from_mapping(_set(TINY, path, NUMERIC[path])), Scenario)


# ------------------------------------------------------------------------------ scenario files
def test_empty_scenario_file_is_the_defaults(tmp_path):
    """A scenario file holds only what differs from the defaults, so an empty one is valid."""
    path = tmp_path / "empty.toml"
    path.write_text("")
    assert load_scenario(path).loop == scenario_from_mapping({}).loop


@pytest.mark.parametrize(
    ("content", "match"),
    [
        pytest.param("[plant\nmass = 2.0\n", r"truncated\.toml.*TOML", id="truncated-table"),
        pytest.param("duration = \n", r"truncated\.toml.*TOML", id="truncated-value"),
        pytest.param('name = "unterminated\n', r"truncated\.toml.*TOML", id="truncated-string"),
        pytest.param(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe", r"truncated\.toml.*UTF-8", id="binary"),
        pytest.param(b"\x00\x01\x02", r"truncated\.toml.*TOML", id="control-bytes"),
        pytest.param("duration = 4.0\nduration = 5.0\n", r"truncated\.toml.*TOML", id="duplicate-key"),
    ],
)
def test_broken_scenario_file_rejected(tmp_path, content, match):
    path = tmp_path / "truncated.toml"
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    with pytest.raises(ValueError, match=match):
        load_scenario(path)


def test_missing_scenario_file_rejected(tmp_path):
    with pytest.raises(ValueError, match=r"cannot read scenario file .*nope\.toml"):
        load_scenario(tmp_path / "nope.toml")


@pytest.mark.parametrize(
    ("override", "match"),
    [
        ("plant.mass", r"--set"),
        ("=3", r"--set"),
        ("plant..mass=3", r"--set"),
        ("disturbance.0.mass=3", r"disturbance number 0"),
        ("disturbance.mass=3", r"disturbance number"),
        ("duration.x=3", r"duration is not a table"),
    ],
)
def test_bad_override_rejected(tmp_path, override, match):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY_TOML)
    with pytest.raises(ValueError, match=match):
        load_scenario(path, [override])


# --------------------------------------------------------------------------- the command line
@dataclass
class CliCase:
    """One command line: arguments ({dir} is the case's own folder), files to create, expectations."""

    id: str
    args: list
    match: str
    files: dict = field(default_factory=dict)  # name -> str or bytes, in the case folder
    out: str | None = "out"  # the output (folder or file) that must not appear
    out_exists: bool = False  # create the output folder first: then no summary.json may appear
    reason: str | None = None  # xfail: a bug in src/


CLI_CASES = [
    CliCase(
        "run-unknown-key-in-file",
        ["run", "{dir}/s.toml", "--out", "{dir}/out"],
        r"plant\.mas\b",
        files={"s.toml": TINY_TOML + "[plant]\nmas = 3.0\n"},
        out_exists=True,
    ),
    CliCase(
        "run-nan-in-file",
        ["run", "{dir}/s.toml", "--out", "{dir}/out"],
        r"\bduration\b",
        files={"s.toml": TINY_TOML.replace("duration = 4.0", "duration = nan")},
    ),
    CliCase(
        "run-inf-in-file",
        ["run", "{dir}/s.toml", "--out", "{dir}/out"],
        r"reference\.period",
        files={"s.toml": TINY_TOML.replace("period = 2.0", "period = inf")},
    ),
    CliCase(
        "run-bool-for-int",
        ["run", "{dir}/s.toml", "--out", "{dir}/out"],
        r"\bseed\b",
        files={"s.toml": "seed = true\n" + TINY_TOML},
        out_exists=True,
    ),
    CliCase(
        "run-disturbance-without-time",
        ["run", "{dir}/s.toml", "--out", "{dir}/out"],
        r"disturbance\[0\]\.time",
        files={"s.toml": TINY_TOML + "[[disturbance]]\nmass = 3.0\n"},
    ),
    CliCase(
        "run-disturbance-at-end",
        ["run", "{dir}/s.toml", "--out", "{dir}/out"],
        r"disturbance\[0\]\.time",
        files={"s.toml": TINY_TOML + "[[disturbance]]\ntime = 4.0\nmass = 3.0\n"},
    ),
    CliCase(
        "run-set-elite-equals-population",
        ["run", "{dir}/s.toml", "--out", "{dir}/out", "--set", "ga.elite=50"],
        r"\bga\b.*\belite\b",
        files={"s.toml": TINY_TOML},
    ),
    CliCase(
        "run-set-window-below-lags",
        ["run", "{dir}/s.toml", "--out", "{dir}/out", "--set", "identifier.window=3"],
        r"identifier\.window",
        files={"s.toml": TINY_TOML},
    ),
    CliCase(
        "run-set-log_every-zero",
        ["run", "{dir}/s.toml", "--out", "{dir}/out", "--set", "log_every=0"],
        r"\blog_every must be >= 1 and <= 1000000\b",
        files={"s.toml": TINY_TOML},
    ),
    CliCase(
        "run-log_every-float-in-file",
        ["run", "{dir}/s.toml", "--out", "{dir}/out"],
        r"\blog_every must be an integer\b",
        files={"s.toml": "log_every = 2.5\n" + TINY_TOML},
    ),
    CliCase(
        "run-set-list-for-table",
        ["run", "{dir}/s.toml", "--out", "{dir}/out", "--set", "reference=[1]"],
        r"\breference\b",
        files={"s.toml": TINY_TOML},
    ),
    CliCase(
        "run-truncated-file",
        ["run", "{dir}/s.toml", "--out", "{dir}/out"],
        r"s\.toml.*TOML",
        files={"s.toml": TINY_TOML[:30]},
    ),
    CliCase(
        "run-binary-file",
        ["run", "{dir}/s.toml", "--out", "{dir}/out"],
        r"s\.toml.*UTF-8",
        files={"s.toml": bytes(range(256))},
    ),
    CliCase("run-missing-file", ["run", "{dir}/nope.toml", "--out", "{dir}/out"], r"nope\.toml"),
    CliCase(
        "run-directory-as-file",
        ["run", "{dir}", "--out", "{dir}/out"],
        r"cannot read scenario file",
    ),
    CliCase(
        "run-out-in-proc",
        ["run", "{dir}/s.toml", "--out", "/proc/genfuzzy-x"],
        r"--out",
        files={"s.toml": TINY_TOML},
        out=None,
    ),
    CliCase(
        "run-out-under-a-file",
        ["run", "{dir}/s.toml", "--out", "{dir}/s.toml/out"],
        r"--out",
        files={"s.toml": TINY_TOML},
        out=None,
    ),
    CliCase(
        "run-huge-integer",
        ["run", "{dir}/s.toml", "--out", "{dir}/out", "--set", f"duration={HUGE_INT}"],
        r"\bduration\b",
        files={"s.toml": TINY_TOML},
        reason="OverflowError: int too large to convert to float, with a traceback, exit code 1",
    ),
    CliCase(
        "run-csv-path-not-a-string",
        ["run", "{dir}/s.toml", "--out", "{dir}/out"],
        r"reference\.csv_path",
        files={"s.toml": TINY_TOML.replace("period = 2.0", 'period = 2.0\nshape = "csv"\ncsv_path = 3')},
        reason="two lines on stderr (numpy's TypeError text), and they do not name reference.csv_path",
    ),
    CliCase(
        "plant-unknown-field",
        ["plant", "{dir}/in.csv", "{dir}/out", "--set", "plant.mas=3"],
        r"\bmas\b",
        files={"in.csv": "time,voltage\n0,1\n1,2\n"},
    ),
    CliCase(
        "plant-set-without-value",
        ["plant", "{dir}/in.csv", "{dir}/out", "--set", "plant.mass"],
        r"--set",
        files={"in.csv": "time,voltage\n0,1\n1,2\n"},
        reason="_cmd_plant does not catch apply_overrides' ValueError: traceback, exit code 1",
    ),
    CliCase(
        "plant-negative-duration",
        ["plant", "{dir}/in.csv", "{dir}/out", "--duration", "-1"],
        r"--duration",
        files={"in.csv": "time,voltage\n0,1\n1,2\n"},
        reason="accepted: exit code 0 and a CSV with a header and no samples",
    ),
    CliCase(
        "plant-infinite-duration",
        ["plant", "{dir}/in.csv", "{dir}/out", "--duration", "inf"],
        r"--duration",
        files={"in.csv": "time,voltage\n0,1\n1,2\n"},
        reason="OverflowError: cannot convert float infinity to integer, with a traceback",
    ),
    CliCase(
        "plant-negative-voltage-limit",
        ["plant", "{dir}/in.csv", "{dir}/out", "--voltage-limit", "-1"],
        r"--voltage-limit",
        files={"in.csv": "time,voltage\n0,1\n1,2\n"},
        reason="SingleLinkArm's ValueError escapes: traceback, exit code 1",
    ),
    CliCase("identify-zero-rules", ["identify", "--out", "{dir}/out", "--rules", "0"], r"--rules"),
    CliCase(
        "paper-unknown-ga-key",
        ["paper", "--quick", "--out", "{dir}/out", "--set", "ga.populaton=10"],
        r"populaton",
    ),
    CliCase(
        "paper-zero-workers",
        ["paper", "--quick", "--out", "{dir}/out", "--workers", "0"],
        r"--workers",
    ),
]


#: One case per command runs as a real process (``python -m genfuzzy.cli``: the entry point, its
#: exit code and its stderr); the others call :func:`genfuzzy.cli.main` in the test's process,
#: which is the same code path after the interpreter starts, without 1.5-3 s of imports each.
PROCESS_CASES = {
    "run-unknown-key-in-file",
    "plant-unknown-field",
    "identify-zero-rules",
    "paper-unknown-ga-key",
}


class _Outcome:
    """What a command line left: its exit code and its stderr."""

    def __init__(self, returncode: int, stderr: str):
        self.returncode, self.stderr = returncode, stderr


def _case_folder(case: CliCase, root: Path) -> tuple[Path, list]:
    folder = root / case.id
    folder.mkdir()
    for name, content in case.files.items():
        (folder / name).write_bytes(content if isinstance(content, bytes) else content.encode())
    if case.out_exists:
        (folder / case.out).mkdir()
    return folder, [a.replace("{dir}", str(folder)) for a in case.args]


def _run_cli(case: CliCase, root: Path, monkeypatch, capsys) -> tuple[_Outcome, Path]:
    folder, args = _case_folder(case, root)
    if case.id in PROCESS_CASES:
        proc = subprocess.run(
            [sys.executable, "-m", "genfuzzy.cli", *args],
            capture_output=True,
            text=True,
            cwd=folder,
            env={**os.environ, "MPLBACKEND": "Agg"},
            timeout=120,
        )
        return _Outcome(proc.returncode, proc.stderr), folder
    from genfuzzy.cli import main

    monkeypatch.chdir(folder)
    capsys.readouterr()
    try:
        code = main(args)
    except SystemExit as exc:  # argparse's own exits
        code = exc.code
    return _Outcome(code, capsys.readouterr().err), folder


@pytest.mark.parametrize(
    "case",
    [
        pytest.param(
            c,
            id=c.id,
            marks=(() if c.reason is None else (_xfail(c.reason),)),
        )
        for c in CLI_CASES
    ],
)
def test_cli_rejects_with_one_line(case, tmp_path, monkeypatch, capsys):
    proc, folder = _run_cli(case, tmp_path, monkeypatch, capsys)
    command = case.args[0]
    lines = proc.stderr.splitlines()
    assert "Traceback" not in proc.stderr, proc.stderr
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"genfuzzy {command}: error: "), lines[0]
    assert re.search(case.match, lines[0]), lines[0]
    assert proc.returncode == 2, proc.stderr
    if case.out is not None:
        out = folder / case.out
        if case.out_exists:
            assert out.is_dir() and not (out / "summary.json").exists()
        else:
            assert not out.exists()


def test_every_command_has_a_real_process_case():
    assert {c.args[0] for c in CLI_CASES if c.id in PROCESS_CASES} == {c.args[0] for c in CLI_CASES}


# ----------------------------------------------------------------------- corrupted rule tables
def _good_table() -> dict:
    system = FuzzySystem(
        np.array([[0.0, 0.5, -0.5], [1.0, -1.0, 0.25]]),
        np.array([[1.0, 2.0, 0.5], [1.5, 1.0, 3.0]]),
        np.array([1.0, -2.0]),
        input_offset=np.array([0.0, 0.1, 0.2]),
        input_scale=np.array([1.0, 2.0, 4.0]),
        input_names=("a", "b", "c"),
        output_name="u",
        metadata={"note": "test"},
    )
    return system.to_dict()


def _edit(change):
    def make(path: Path) -> None:
        data = _good_table()
        change(data)
        path.write_text(json.dumps(data))

    return make


def _text(edit_text):
    def make(path: Path) -> None:
        FuzzySystem.from_dict(_good_table()).save(path)
        path.write_text(edit_text(path.read_text()))

    return make


def _rule(index, key, value):
    return _edit(lambda d: d["rules"][index].__setitem__(key, value))


def _top(key, value):
    return _edit(lambda d: d.__setitem__(key, value))


def _scaling(key, value):
    return _edit(lambda d: d["input_scaling"].__setitem__(key, value))


CORRUPT_TABLES = [
    pytest.param(_text(lambda t: t[: len(t) // 2]), r"model\.json.*truncated", id="truncated"),
    pytest.param(_text(lambda t: ""), r"model\.json.*truncated", id="empty"),
    pytest.param(
        lambda p: p.write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe\x00"),
        r"model\.json",
        id="binary",
        marks=_xfail(
            "UnicodeDecodeError ('utf-8' codec can't decode byte 0x89...) escapes from "
            "open().read(): a ValueError subclass, but it does not name the file"
        ),
    ),
    pytest.param(lambda p: p.write_text("[]"), r"JSON object", id="json-array"),
    pytest.param(_edit(lambda d: d.pop("rules")), r"'rules'", id="no-rules"),
    pytest.param(_top("format", "something-else"), r"'format'", id="wrong-format"),
    pytest.param(_top("version", 99), r"version", id="future-version"),
    pytest.param(_top("n_rules", 3), r"n_rules", id="n_rules-mismatch"),
    pytest.param(_top("n_rules", "2"), r"n_rules", id="n_rules-string"),
    pytest.param(_top("n_rules", 0), r"n_rules", id="n_rules-zero"),
    pytest.param(_top("n_inputs", 3.0), r"n_inputs", id="n_inputs-float"),
    pytest.param(_top("n_inputs", 2), r"n_inputs", id="n_inputs-mismatch"),
    pytest.param(_top("rules", {"0": {}}), r"'rules'", id="rules-not-a-list"),
    pytest.param(_edit(lambda d: d["rules"].__setitem__(0, [0.0, 1.0])), r"rule 0", id="rule-not-an-object"),
    pytest.param(_rule(0, "widths", [-1.0, 1.0, 1.0]), r"widths", id="negative-width"),
    pytest.param(_rule(1, "widths", [1.0, 0.0, 1.0]), r"widths", id="zero-width"),
    pytest.param(_rule(0, "widths", [1e-310, 1.0, 1.0]), r"widths", id="subnormal-width"),
    pytest.param(
        _text(lambda t: t.replace('"widths": [1.0', '"widths": [NaN', 1)), r"widths", id="nan-width"
    ),
    pytest.param(
        _text(lambda t: t.replace('"centers": [0.0', '"centers": [Infinity', 1)), r"centers", id="inf-center"
    ),
    pytest.param(
        _text(lambda t: t.replace('"centers": [0.0', '"centers": [1e400', 1)),
        r"centers",
        id="overflowing-center",
    ),
    pytest.param(_rule(0, "centers", [0.0, 0.5]), r"n_inputs", id="short-centers"),
    pytest.param(_rule(1, "widths", [1.0, 1.0, 1.0, 1.0]), r"n_inputs", id="long-widths"),
    pytest.param(_rule(0, "centers", [[0.0], [0.5], [-0.5]]), r"centers", id="nested-centers"),
    pytest.param(_rule(0, "centers", [True, 0.5, -0.5]), r"centers", id="bool-center"),
    pytest.param(_rule(0, "output", "1.0"), r"output", id="string-output"),
    pytest.param(_rule(0, "output", [1.0]), r"output", id="list-output"),
    pytest.param(_edit(lambda d: d["rules"][0].pop("widths")), r"widths", id="rule-without-widths"),
    pytest.param(_top("input_scaling", [0.0, 1.0]), r"input_scaling", id="scaling-not-an-object"),
    pytest.param(
        _edit(lambda d: d["input_scaling"].pop("scale")), r"input_scaling", id="scaling-without-scale"
    ),
    pytest.param(_scaling("scale", [1.0, 0.0, 1.0]), r"input_scale", id="zero-scale"),
    pytest.param(_scaling("scale", [1.0, -2.0, 1.0]), r"input_scale", id="negative-scale"),
    pytest.param(_scaling("scale", [1.0, 2.0]), r"input_scale", id="short-scale"),
    pytest.param(_scaling("offset", "0"), r"offset", id="offset-string"),
    pytest.param(_top("input_names", ["a"]), r"input_names", id="input_names-short"),
    pytest.param(_top("input_names", [1, 2, 3]), r"input_names", id="input_names-numbers"),
    pytest.param(
        _top("input_names", 3),
        r"input_names",
        id="input_names-number",
        marks=_xfail("TypeError: 'int' object is not iterable (tuple(data['input_names']))"),
    ),
    pytest.param(
        _top("input_names", "abc"),
        r"input_names",
        id="input_names-string",
        marks=_xfail("accepted: the string 'abc' becomes the names ('a', 'b', 'c')"),
    ),
    pytest.param(_top("output_name", 3), r"output_name", id="output_name-number"),
    pytest.param(_top("metadata", ["x"]), r"metadata", id="metadata-list"),
]


def test_good_table_loads(tmp_path):
    path = tmp_path / "model.json"
    FuzzySystem.from_dict(_good_table()).save(path)
    assert FuzzySystem.load(path).to_dict() == _good_table()


@pytest.mark.filterwarnings("ignore:overflow encountered in divide:RuntimeWarning")  # 2 / subnormal
@pytest.mark.parametrize(("make", "match"), CORRUPT_TABLES)
def test_corrupted_table_rejected(tmp_path, make, match):
    path = tmp_path / "model.json"
    make(path)
    with pytest.raises(ValueError, match=match) as info:
        FuzzySystem.load(path)
    assert type(info.value) is ValueError  # not a subclass that slipped through (UnicodeDecodeError...)


# ------------------------------------------------------------------- the loader, fuzzed
# A valid scenario naming every setting: the fuzz starts here and breaks a few things, so most
# examples get past the first check.
VALID = {
    "seed": 3,
    "duration": 4.0,
    "dt": 0.05,
    "noise_std": 0.01,
    "voltage_limit": 30.0,
    "controller": "fuzzy",
    "angle_bound": 1e4,
    "name": "fuzz",
    "plant": asdict(ArmParams()),
    "reference": {
        "shape": "square",
        "amplitude": 1.0,
        "period": 2.0,
        "bandwidth": 2.0,
        "order": 3,
        "step_time": 1.0,
        "seed": 0,
    },
    "identifier": {**IDENTIFIER_KEYS, "window": 30, "warm_generations": 2},
    "ga": {"preset": "default", **asdict(GAConfig())},
    "excitation": {**asdict(ExcitationConfig()), "duration": 5.0},
    "pid": dict(PID_KEYS),
    "disturbance": [{"time": 2.0, "mass": 3.0}],
}
TABLE_NAMES = ("plant", "reference", "identifier", "ga", "excitation", "pid", "disturbance")
KNOWN_KEYS = {
    None: sorted(k for k in VALID if k not in TABLE_NAMES) + list(TABLE_NAMES),
    **{t: sorted(VALID[t]) for t in TABLE_NAMES if t != "disturbance"},
    "disturbance": ["time", *sorted(VALID["plant"])],
}
# Words the settings accept somewhere: a valid word in the wrong place is the likeliest mistake.
WORDS = (
    "square",
    "sine",
    "steps",
    "csv",
    "paper",
    "default",
    "ga",
    "hybrid",
    "lags",
    "differences",
    "constant",
    "linear",
    "data",
    "diagonal",
    "grid",
    "fuzzy",
    "pid",
    "exact",
    "roulette",
    "tournament",
    "rank",
    "inverse",
    "inverse_relative",
    "gene",
    "child",
    "generation",
    "gene_sqrt",
    "gaussian",
    "uniform",
    "",
)


def _leaves(value):
    if isinstance(value, dict):
        for v in value.values():
            yield from _leaves(v)
    elif isinstance(value, list) and value and isinstance(value[0], dict):
        for v in value:
            yield from _leaves(v)
    else:
        yield value


scalars = st.one_of(
    # every value of VALID (copied: the composite below mutates what it draws)
    st.sampled_from(sorted({repr(v): v for v in _leaves(VALID)}.items())).map(
        lambda kv: copy.deepcopy(kv[1])
    ),
    st.sampled_from(WORDS),
    st.booleans(),
    st.integers(-5, 3000),
    st.integers(-(2**70), 2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-300, 5e-324, 1e-9, 0.5, 1e6, 1e300, -1.0]),
    st.text(max_size=6),
    st.datetimes(),
    st.dates(),
    st.times(),
    st.none(),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=5), inner, max_size=3)
    ),
    max_leaves=6,
)
keys = st.one_of(st.text(max_size=8), st.sampled_from(["", " ", "Mass", "plant.mass", "period ", "0"]))


@st.composite
def scenario_mappings(draw, huge_integer: bool = False):
    data = copy.deepcopy(VALID)
    for key in draw(st.sets(st.sampled_from(sorted(data)), max_size=5)):
        del data[key]
    for _ in range(draw(st.integers(0, 4))):
        table = draw(st.sampled_from([None, *TABLE_NAMES]))
        key = draw(st.one_of(st.sampled_from(KNOWN_KEYS[table]), keys))
        action = draw(st.sampled_from(["set", "set", "set", "delete", "replace-table"]))
        node = data
        if table is not None:
            if action == "replace-table":
                data[table] = draw(values)
                continue
            node = data.setdefault(table, [] if table == "disturbance" else {})
            if table == "disturbance" and isinstance(node, list):
                if not node or draw(st.booleans()):
                    node.append(draw(st.one_of(st.just({}), st.just({"time": 1.0}), values)))
                node = node[draw(st.integers(0, len(node) - 1))]
            if not isinstance(node, dict):
                continue
        if action == "delete":
            node.pop(key, None)
        else:
            node[key] = draw(values)
    if huge_integer:
        table, _, key = draw(st.sampled_from(sorted(NUMERIC))).rpartition(".")
        big = draw(st.sampled_from([HUGE_INT, -HUGE_INT]))
        if not table:
            data[key] = big
        elif table == "disturbance":
            data["disturbance"] = [{"time": 2.0, "mass": 3.0, key: big}]
        else:
            if not isinstance(data.get(table), dict):
                data[table] = {}
            data[table][key] = big
    return data


def test_fuzz_base_scenario_is_valid():
    assert isinstance(scenario_from_mapping(VALID), Scenario)


def _load_or_value_error(data) -> None:
    try:
        scenario = scenario_from_mapping(data)
    except ValueError as exc:
        assert str(exc).strip(), "an empty message names no setting"
        return
    assert isinstance(scenario, Scenario)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenario_mappings())
def test_fuzz_loader_returns_a_scenario_or_raises_value_error(data):
    _load_or_value_error(data)


@_xfail(
    "an integer beyond float range (valid TOML) raises OverflowError from math.isfinite in "
    "scenarios._number instead of a ValueError naming the setting"
)
@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenario_mappings(huge_integer=True))
def test_fuzz_loader_with_huge_integers(data):
    _load_or_value_error(data)
