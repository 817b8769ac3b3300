"""A seed fixes a run; the measurement noise has its own stream, untouched by the GA's settings.

Gymnasium's ``tests/envs/test_envs.py`` pattern: run two seeded copies and demand equality, then
change one thing and check exactly what moves.
"""

from __future__ import annotations

import copy
import json
from dataclasses import fields

import numpy as np
import pytest

from genfuzzy.experiments import TIMING_KEYS, run_scenario, write_json
from genfuzzy.loop import run_online
from genfuzzy.results import RunResult
from genfuzzy.scenarios import scenario_from_mapping

TINY = {
    "duration": 4.0,
    "reference": {"period": 2.0},
    "identifier": {"window": 30, "warm_generations": 2},
    "excitation": {"duration": 5.0},
}
ARRAYS = [f.name for f in fields(RunResult) if f.type == "np.ndarray"]


def _scenario(seed=0, **tables):
    data = copy.deepcopy(TINY)
    for key, value in tables.items():
        data[key] = {**data[key], **value} if isinstance(value, dict) and key in data else value
    return scenario_from_mapping(data).with_seed(seed)


def _summary_bytes(summary: dict, path) -> bytes:
    """summary.json as the CLI writes it, without the wall-clock keys."""
    write_json(path, {k: v for k, v in summary.items() if k not in TIMING_KEYS})
    return path.read_bytes()


@pytest.mark.parametrize("noise_std", [0.0, 0.01])
def test_same_seed_same_summary_and_series(tmp_path, noise_std):
    scenario = _scenario(seed=7, noise_std=noise_std, disturbance=[{"time": 2.0, "mass": 3.0}])
    first, summary_1 = run_scenario(scenario, figures=False)
    second, summary_2 = run_scenario(scenario, figures=False)
    assert first.status == "complete" and first.n == scenario.loop.n_samples
    assert _summary_bytes(summary_1, tmp_path / "a.json") == _summary_bytes(summary_2, tmp_path / "b.json")
    for name in ARRAYS:
        assert np.array_equal(getattr(first, name), getattr(second, name), equal_nan=True), name
    assert first.warm_start == second.warm_start


def test_seed_as_generator_matches_seed_as_int():
    scenario = _scenario()
    a = run_online(scenario.loop, 5)
    b = run_online(scenario.loop, np.random.default_rng(5))
    assert np.array_equal(a.u, b.u) and np.array_equal(a.theta, b.theta)


def test_different_seeds_differ(tmp_path):
    result_1, summary_1 = run_scenario(_scenario(seed=1, noise_std=0.01), figures=False)
    result_2, summary_2 = run_scenario(_scenario(seed=2, noise_std=0.01), figures=False)
    assert _summary_bytes(summary_1, tmp_path / "a.json") != _summary_bytes(summary_2, tmp_path / "b.json")
    assert summary_1["rmse_final"] != summary_2["rmse_final"]
    assert summary_1["warm_start"]["best_cost"] != summary_2["warm_start"]["best_cost"]
    assert not np.array_equal(result_1.y - result_1.theta, result_2.y - result_2.theta)


def _noise_stream(seed: int, std: float, n: int) -> np.ndarray:
    """The oracle: run_online's third spawned stream (warm start, GA, noise), one draw per sample."""
    noise_rng = np.random.default_rng(seed).spawn(3)[2]
    return noise_rng.normal(0.0, std, n)


@pytest.mark.parametrize(
    "change",
    [
        pytest.param({"ga": {"mutation_rate": 0.9}}, id="ga.mutation_rate"),
        pytest.param({"ga": {"population": 20, "elite": 4}}, id="ga.population"),
        pytest.param({"ga": {"selection": "tournament"}}, id="ga.selection"),
        pytest.param({"identifier": {"warm_generations": 4}}, id="identifier.warm_generations"),
        pytest.param({"identifier": {"generations_per_sample": 3}}, id="identifier.generations_per_sample"),
    ],
)
def test_noise_stream_independent_of_ga_settings(change):
    std, seed = 0.01, 11
    base = run_online(_scenario(seed, noise_std=std).loop, seed)
    other = run_online(_scenario(seed, noise_std=std, **change).loop, seed)
    assert base.n == other.n == 80
    assert not np.array_equal(base.theta, other.theta), "the change should move the arm"
    expected = _noise_stream(seed, std, base.n)
    # Exactly the noise stream, sample for sample, in both runs: y(k) = theta(k) + e(k).
    assert np.array_equal(base.y, base.theta + expected)
    assert np.array_equal(other.y, other.theta + expected)
    # The realized noise y - theta agrees to rounding only: (theta + e) - theta is not e bit for bit
    # when theta differs between the runs (up to half an ulp of theta, ~1e-16 rad here).
    np.testing.assert_allclose(base.y - base.theta, other.y - other.theta, rtol=0, atol=1e-15)
    np.testing.assert_allclose(base.y - base.theta, expected, rtol=0, atol=1e-15)


def test_summary_json_is_valid_json_without_nan(tmp_path):
    _, summary = run_scenario(_scenario(noise_std=0.01), figures=False)
    write_json(tmp_path / "s.json", summary)
    json.loads((tmp_path / "s.json").read_text(), parse_constant=pytest.fail)
