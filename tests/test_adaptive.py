"""The adaptive baselines: recursive least squares against batch weighted least squares, the
physics basis against equation (1), and both controllers through the loop."""

import numpy as np
import pytest

from genfuzzy.control import RecursiveLeastSquares, linear_basis, physics_basis
from genfuzzy.experiments import summarize_run
from genfuzzy.loop import run_online
from genfuzzy.plant import ArmParams, inverse_coefficients
from genfuzzy.scenarios import scenario_from_mapping


@pytest.mark.parametrize("lam", [1.0, 0.98, 0.9])
def test_rls_is_the_batch_weighted_least_squares(lam):
    rng = np.random.default_rng(3)
    n, p, p0 = 150, 5, 10.0
    phi = rng.normal(size=(n, p)) * np.array([1.0, 10.0, 0.1, 3.0, 1.0])
    t = phi @ rng.normal(size=p) + rng.normal(0, 0.3, n)
    theta0 = rng.normal(size=p)
    rls = RecursiveLeastSquares(p, lam, p0=p0, theta0=theta0)
    for row, target in zip(phi, t, strict=True):
        rls.update(row, target)
    w = lam ** np.arange(n - 1, -1, -1.0)  # the newest row weighs 1
    prior = lam**n / p0 * np.eye(p)
    A = phi.T @ (w[:, None] * phi) + prior
    b = phi.T @ (w * t) + prior @ theta0
    assert np.allclose(rls.theta, np.linalg.solve(A, b), rtol=1e-8, atol=1e-10)
    assert np.allclose(rls.P, np.linalg.inv(A), rtol=1e-6, atol=1e-12)


def test_physics_basis_spans_equation_1():
    """With equation (1)'s coefficients the basis gives the voltage of inverse_coefficients."""
    params = ArmParams(mass=3.0, friction=0.7)
    c3, c2, c1_0, _ = inverse_coefficients(0.0, params)
    _, _, c1_90, c0_90 = inverse_coefficients(np.pi / 2, params)  # cos = 0, sin = 1
    coefficients = np.array([c3, c2, c1_90, c1_0 - c1_90, c0_90])
    rows = np.random.default_rng(0).normal(size=(40, 4)) * np.array([2.0, 1.0, 3.0, 10.0])
    th, d1, d2, d3 = rows.T
    c3, c2, c1, c0 = inverse_coefficients(th, params)
    assert np.allclose(physics_basis(rows) @ coefficients, c3 * d3 + c2 * d2 + c1 * d1 + c0, rtol=1e-12)


def test_linear_basis_is_the_row_and_a_constant():
    rows = np.arange(12.0).reshape(3, 4)
    assert np.array_equal(linear_basis(rows), np.column_stack([rows, np.ones(3)]))


BASE = {"duration": 60.0, "reference": {"period": 20.0}}


@pytest.mark.parametrize("controller", ["adaptive-physics", "adaptive-linear"])
def test_adaptive_controllers_run_and_are_reproducible(controller):
    sc = scenario_from_mapping({**BASE, "controller": controller}, "t")
    a, b = run_online(sc.loop, 1), run_online(sc.loop, 1)
    assert a.status == "complete"
    assert np.array_equal(a.u, b.u) and np.array_equal(a.theta, b.theta)
    summary = summarize_run(sc, a)
    assert summary["settings"]["controller"] == controller
    limit = 0.02 if controller == "adaptive-physics" else 0.2  # measured 0.008 and 0.10
    assert summary["rmse_nominal"] < limit


def test_adaptive_physics_learns_the_new_load():
    """After 2 -> 3 kg the recursion lowers the error it had in the first period after the change;
    frozen (no online learning) it does not."""
    data = {
        **BASE,
        "duration": 160.0,
        "controller": "adaptive-physics",
        "disturbance": [{"time": 40.0, "mass": 3.0}],
    }
    learn = summarize_run(sc := scenario_from_mapping(data, "t"), run_online(sc.loop, 0))
    frozen_data = {**data, "identifier": {"generations_per_sample": 0}}
    frozen = summarize_run(sc := scenario_from_mapping(frozen_data, "t"), run_online(sc.loop, 0))
    assert learn["rmse_final"] < 0.2 * learn["rmse_after_change"]
    assert learn["rmse_final"] < 0.2 * frozen["rmse_final"]


def test_unknown_controller_names_the_choices():
    with pytest.raises(ValueError, match=r"controller.*adaptive-physics"):
        scenario_from_mapping({**BASE, "controller": "adaptive"}, "t")
