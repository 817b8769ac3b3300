"""One source of settings: the dataclasses validate every field, so Python users get the
checks (and the messages) a scenario file gets; the scenario layer derives its keys from them."""

import dataclasses
import math
import re

import pytest

from genfuzzy.control import CatchConfig
from genfuzzy.detect import DetectConfig
from genfuzzy.identification import ExcitationConfig, IdentifierConfig
from genfuzzy.loop import Disturbance, LoopConfig
from genfuzzy.reference import ReferenceConfig
from genfuzzy.scenarios import IDENTIFIER_KEYS, TOP_LEVEL_KEYS, scenario_from_mapping, setting_rows
from genfuzzy.sensor import FaultConfig
from genfuzzy.settings import check_number


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"dt": -1.0}, r"^dt must be >= 0.0001"),
        ({"duration": 0.0}, r"^duration must be > 0"),
        ({"window": -5}, r"^identifier.window must be >= 1"),
        ({"window": 5}, r"^identifier.window must be at least 12 rows"),
        ({"generations_per_sample": 1.5}, r"^identifier.generations_per_sample must be an integer"),
        ({"noise_std": math.nan}, r"^noise_std must be a finite number"),
        (
            {"controller": "lqr"},
            r"^controller must be one of \('fuzzy', 'pid', 'exact', 'adaptive-physics', 'adaptive-linear'\)",
        ),
        ({"ridge_target": "cold"}, r"^identifier.ridge_target must be one of"),
        ({"voltage_limit": 0.0}, r"^voltage_limit must be > 0"),
        ({"pid_gains": (1.0, -2.0, 0.0)}, r"^pid.ki must be >= 0"),
        ({"feedback_gains": (1.0,)}, r"^feedback must be a tuple of 2 gains"),
        ({"disturbances": (Disturbance(300.0, {"mass": 3.0}),)}, r"^disturbance\[0\].time must be within"),
        ({"disturbances": (Disturbance(10.0, {"mas": 3.0}),)}, r"unknown setting 'disturbance\[0\].mas'"),
        ({"plant": 2.0}, r"^plant must be an ArmParams or a plant"),
    ],
)
def test_loop_config_rejects_bad_values_from_python(changes, match):
    with pytest.raises(ValueError, match=match):
        LoopConfig(**changes)


@pytest.mark.parametrize(
    ("cls", "changes", "match"),
    [
        (CatchConfig, {"speed": -1.0}, r"^catch.speed must be >= 0"),
        (CatchConfig, {"gain": True}, r"^catch.gain must be a number"),
        (DetectConfig, {"time_constant": 0.0}, r"^detect.time_constant must be > 0"),
        (FaultConfig, {"spike_rate": 2.0}, r"^faults.spike_rate must be <= 1"),
        (ExcitationConfig, {"hold_min": 5.0}, r"hold_min must not exceed"),
        (IdentifierConfig, {"n_rules": 0}, r"^identifier.rules must be >= 1"),
        (ReferenceConfig, {"bandwidth": 1e300}, r"^reference.bandwidth must be <= 1000.0, got 1e\+300"),
    ],
)
def test_nested_configs_reject_bad_values(cls, changes, match):
    with pytest.raises(ValueError, match=match):
        cls(**changes)


def test_python_and_file_give_the_same_message():
    """The message a Python user gets is the scenario file's, word for word."""
    with pytest.raises(ValueError) as py:
        LoopConfig(window=-5)
    with pytest.raises(ValueError) as toml:
        scenario_from_mapping({"identifier": {"window": -5}})
    assert str(py.value) == str(toml.value)


def test_float_settings_given_as_int_become_floats():
    cfg = LoopConfig(duration=100, catch=CatchConfig(speed=2))
    assert type(cfg.duration) is float and type(cfg.catch.speed) is float
    assert cfg == LoopConfig(duration=100.0, catch=CatchConfig(speed=2.0))


def test_file_defaults_are_the_dataclasses():
    """The scenario layer's defaults are read from the dataclasses, not written again."""
    loop = LoopConfig()
    for key in ("dt", "duration", "noise_std", "controller", "angle_bound", "max_invalid_samples"):
        assert TOP_LEVEL_KEYS[key] == getattr(loop, key)
    assert IDENTIFIER_KEYS["window"] == loop.window
    assert IDENTIFIER_KEYS["rules"] == loop.identifier.n_rules
    assert IDENTIFIER_KEYS["lead"] == loop.identifier.regressor.lead
    assert scenario_from_mapping({}).loop == loop


def test_paper_preset_is_loop_config_paper():
    assert scenario_from_mapping({"identifier": {"preset": "paper"}}).loop == LoopConfig.paper()


def test_setting_rows_cover_every_key_a_file_accepts():
    """Every key listed loads at its listed default (the documentation cannot drift)."""
    rows = setting_rows()
    keys = {r["key"] for r in rows}
    assert {"dt", "identifier.window", "detect.ratio", "catch.lead", "faults.stuck_at", "pid.kd"} <= keys
    assert len(keys) == len(rows)
    for row in rows:
        if (
            row["key"] in ("name", "log_every", "disturbance.time", "reference.csv_path")
            or row["default"] is None
        ):
            continue
        table, _, key = row["key"].rpartition(".")
        value = list(row["default"]) if isinstance(row["default"], tuple) else row["default"]
        data = {key: value} if not table else {table: {key: value}}
        scenario_from_mapping(data)  # accepted


def test_check_number_names_the_key_and_range():
    with pytest.raises(ValueError, match=r"^x.y must be <= 5, got 7$"):
        check_number("x.y", 7, low=1, high=5)
    with pytest.raises(ValueError, match=r"^x.y must be >= 1 and <= 5, got 0$"):
        check_number("x.y", 0, low=1, high=5)
    with pytest.raises(ValueError, match=r"^x.y must be an integer, got 2.0$"):
        check_number("x.y", 2.0, integer=True)
    assert check_number("x.y", None, allow_none=True) is None


def test_every_config_field_with_a_range_is_checked():
    """A default moved out of range is refused at construction (validate reads every field)."""
    for cls in (LoopConfig, CatchConfig, DetectConfig, FaultConfig, ExcitationConfig, IdentifierConfig):
        for f in dataclasses.fields(cls):
            rng = f.metadata.get("setting")
            if rng is None or rng.choices is not None or rng.boolean or rng.high is None:
                continue
            with pytest.raises(ValueError):
                cls(**{f.name: (rng.high * 10 + 10) if not rng.integer else int(rng.high * 10 + 10)})


@pytest.mark.parametrize(
    ("key", "neutral", "other"),
    [
        ("controller_average", 1, 10),
        ("identifier.anchor_rows", 0, 50),
        ("catch.learn", True, False),
        ("catch.discount", 1.0, 0.05),
        ("detect.burst", 0.0, 40.0),
        ("detect.burst_delay", 0, 20.0),
    ],
)
def test_removed_settings_accept_only_their_former_default(key, neutral, other):
    """A file written before the settings audit still loads where it gave a removed setting its
    former default (which changed nothing); any other value is refused, naming the setting."""
    table, _, name = key.rpartition(".")

    def data(value):
        return {name: value} if not table else {table: {name: value}}

    assert scenario_from_mapping(data(neutral)).loop == LoopConfig()
    with pytest.raises(ValueError, match=rf"^{re.escape(key)} was removed .* got {other!r}$"):
        scenario_from_mapping(data(other))
    with pytest.raises(TypeError):
        LoopConfig(controller_average=1)  # not a field any more
