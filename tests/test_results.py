"""RunResult saves and loads as itself (NPZ + JSON) or is refused; the plant protocol."""

import json

import numpy as np
import pytest

from genfuzzy import ArmParams, LoopConfig, RunResult, SingleLinkArm, run_online
from genfuzzy.plant import Plant
from genfuzzy.reference import ReferenceConfig


@pytest.fixture(scope="module")
def short_run():
    cfg = LoopConfig(duration=8.0, reference=ReferenceConfig(period=4.0), warm_generations=3, window=60)
    return run_online(cfg, 1)


def test_run_result_round_trips(short_run, tmp_path):
    path = short_run.save(tmp_path / "run")
    back = RunResult.load(path)
    for name in ("t", "y", "theta", "yr", "r", "u", "u_command", "best_cost", "unfired", "mass", "sensor"):
        a, b = getattr(short_run, name), getattr(back, name)
        assert a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True), name
    for name in ("status", "status_sample", "reason", "warm_start", "detections", "catch_samples", "n"):
        assert getattr(back, name) == getattr(short_run, name), name
    assert back.sample_times.summary() == short_run.sample_times.summary()


def test_run_result_load_refuses_other_files(short_run, tmp_path):
    path = short_run.save(tmp_path / "run")
    meta = json.loads(path.with_suffix(".json").read_text())
    path.with_suffix(".json").write_text(json.dumps({**meta, "format": "something/else"}))
    with pytest.raises(ValueError, match="is not a saved RunResult"):
        RunResult.load(path)
    path.with_suffix(".json").write_text(json.dumps(meta))
    np.savez(path, t=short_run.t)
    with pytest.raises(ValueError, match="holds arrays"):
        RunResult.load(path)


def test_run_result_plots_itself(short_run, tmp_path):
    out = short_run.plot(tmp_path / "run.png")
    assert out.exists() and out.stat().st_size > 1000


def test_single_link_arm_is_a_plant():
    """The loop's plant boundary: output, one sampled step, a scheduled change (oracle: the
    arm's own state and parameters)."""
    arm = SingleLinkArm(ArmParams(), 0.05)
    assert isinstance(arm, Plant)
    y = arm.step(5.0)
    assert y == arm.output == arm.state[0] and arm.last_input == 5.0
    arm.change({"mass": 3.0})
    assert arm.params == ArmParams(mass=3.0)
