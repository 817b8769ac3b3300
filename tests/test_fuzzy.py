"""Tests of the fuzzy system (paper Section IV): kernels against the plain reference, closed forms,
properties, the gene layout and the JSON rule table."""

import json
import os
import subprocess
import sys
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from genfuzzy import fuzzy
from genfuzzy._jit import fuzzy as _kernels
from genfuzzy.fuzzy import (
    FuzzySystem,
    decode,
    encode,
    evaluate_population,
    evaluate_population_reference,
    n_genes,
    population_cost,
    triangular_membership,
)

EXACT = {"rtol": 1e-12, "atol": 1e-12}


def random_population(rng, P, R, n, N, *, narrow=0.3, extreme=True):
    """Centers near the samples, widths mixing wide, narrow (some samples fire no rule) and, with
    ``extreme``, a few of 1e-6 and 1e6."""
    x = rng.uniform(-1.0, 1.0, (N, n))
    c = x[rng.integers(0, N, (P, R))] + rng.normal(0.0, 0.2, (P, R, n))
    w = np.where(
        rng.random((P, R, n)) < 0.5, rng.uniform(0.5, 2.0, (P, R, n)), rng.uniform(0.01, narrow, (P, R, n))
    )
    if extreme:
        pick = rng.random((P, R, n))
        w = np.where(pick < 0.05, 1e-6, np.where(pick > 0.95, 1e6, w))
    y = rng.normal(0.0, 5.0, (P, R))
    return c, w, y, x


def fallback_paths():
    """(name, evaluate, cost) of every implementation: compiled (if any) and NumPy."""
    paths = [("numpy", _kernels.evaluate_numpy, _kernels.cost_numpy)]
    if _kernels.HAVE_NUMBA:
        paths += [
            ("jit", _kernels.evaluate_jit, _kernels.cost_jit),
            ("jit-parallel", None, _kernels.cost_jit_parallel),
            ("jit-cached-layout", None, _kernels.cost_jit_cached),
        ]
    return paths


SHAPES = [  # P, R, n, N
    (1, 1, 1, 1),
    (1, 60, 6, 400),
    (3, 5, 1, 20),
    (2, 7, 4, 33),
    (4, 3, 6, 1),
    (2, 60, 6, 50),
    (2, 4, 7, 41),
    (2, 3, 9, 17),
    (3, 2, 5, 8),
    (1, 1, 6, 45),
    (2, 12, 2, 90),
]


# ----------------------------------------------------------------------------------------------
# Every implementation against the plain loops
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("P, R, n, N", SHAPES)
def test_population_matches_the_plain_reference(P, R, n, N):
    rng = np.random.default_rng([P, R, n, N])
    c, w, y, x = random_population(rng, P, R, n, N)
    ref, ref_unfired = evaluate_population_reference(c, w, y, x, return_unfired=True)
    assert np.all(np.isfinite(ref))
    out, unfired = evaluate_population(c, w, y, x, return_unfired=True)
    np.testing.assert_allclose(out, ref, **EXACT)
    np.testing.assert_array_equal(unfired, ref_unfired)
    if _kernels.HAVE_NUMBA:  # documented: the same operations in the same order, bit for bit
        np.testing.assert_array_equal(out, ref)
    numpy_out, numpy_unfired = _kernels.evaluate_numpy(c, w, y, x)
    np.testing.assert_allclose(numpy_out, ref, **EXACT)
    np.testing.assert_array_equal(numpy_unfired, ref_unfired)


def test_random_cases_include_unfired_and_fired_samples():
    rng = np.random.default_rng(7)
    c, w, y, x = random_population(rng, 2, 60, 6, 50)
    _, unfired = evaluate_population(c, w, y, x, return_unfired=True)
    assert 0 < unfired.sum() < unfired.size


@pytest.mark.parametrize("P, R, n, N", SHAPES)
def test_population_cost_is_the_mse_of_the_outputs(P, R, n, N):
    rng = np.random.default_rng([N, n, R, P])
    c, w, y, x = random_population(rng, P, R, n, N)
    t = rng.normal(0.0, 3.0, N)
    out, unfired = evaluate_population_reference(c, w, y, x, return_unfired=True)
    mse = np.mean((out - t) ** 2, axis=1)
    for name, _, cost_fn in fallback_paths():
        cost, count = cost_fn(c, w, y, x, t)
        np.testing.assert_allclose(cost, mse, rtol=1e-12, atol=0, err_msg=name)
        np.testing.assert_array_equal(count, unfired.sum(axis=1), err_msg=name)
    cost, count = population_cost(c, w, y, x, t)
    np.testing.assert_allclose(cost, mse, rtol=1e-12, atol=0)
    assert count.dtype.kind == "i" and cost.shape == count.shape == (P,)
    serial = population_cost(c, w, y, x, t)
    parallel = population_cost(c, w, y, x, t, parallel=True)
    np.testing.assert_array_equal(serial[0], parallel[0])
    np.testing.assert_array_equal(serial[1], parallel[1])


def test_numpy_fallback_through_the_public_functions(monkeypatch):
    rng = np.random.default_rng(3)
    c, w, y, x = random_population(rng, 3, 9, 3, 40)
    t = rng.normal(size=40)
    ref, ref_unfired = evaluate_population_reference(c, w, y, x, return_unfired=True)
    monkeypatch.setattr(_kernels, "HAVE_NUMBA", False)
    out, unfired = evaluate_population(c, w, y, x, return_unfired=True)
    np.testing.assert_allclose(out, ref, **EXACT)
    np.testing.assert_array_equal(unfired, ref_unfired)
    cost, count = population_cost(c, w, y, x, t)
    np.testing.assert_allclose(cost, np.mean((ref - t) ** 2, axis=1), rtol=1e-12)
    np.testing.assert_array_equal(count, ref_unfired.sum(axis=1))


def test_disable_jit_environment_variable():
    env = dict(os.environ, GENFUZZY_DISABLE_JIT="1")
    code = "import genfuzzy._jit as k; print(k.HAVE_NUMBA)"
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "False"


def test_samples_on_the_support_boundary():
    # mu = 1 - |x - c| * (2 / w) is exactly 0 at c +/- w/2 here (binary fractions), and the block
    # pruning must agree with the reference on both sides of every boundary
    c = np.array([[[0.5, 0.5], [0.25, 0.75]]])
    w = np.array([[[0.5, 0.5], [0.5, 1.0]]])
    y = np.array([[2.0, -4.0]])
    edges = np.array([0.0, 0.25, 0.5, 0.75, 1.0, 1.25])
    near = np.concatenate([edges, np.nextafter(edges, -1.0), np.nextafter(edges, 2.0)])
    x = np.stack(np.meshgrid(near, near), -1).reshape(-1, 2)
    ref, ref_unfired = evaluate_population_reference(c, w, y, x, return_unfired=True)
    out, unfired = evaluate_population(c, w, y, x, return_unfired=True)
    np.testing.assert_array_equal(unfired, ref_unfired)
    np.testing.assert_allclose(out, ref, **EXACT)
    assert ref_unfired[0, np.all(x == [0.75, 0.5], axis=1)].all()  # on rule 0's edge, off rule 1's


# ----------------------------------------------------------------------------------------------
# No rule fires
# ----------------------------------------------------------------------------------------------


def test_nearest_rule_when_no_rule_fires():
    # rule 0 at (0, 0), rule 1 at (3, 0), both w = 1; rule 2 at (0, 5), w = 4
    c = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 5.0]])
    w = np.array([[1.0, 1.0], [1.0, 1.0], [4.0, 4.0]])
    y = np.array([10.0, 20.0, 30.0])
    x = np.array(
        [
            [1.5, 1.0],  # distances max(3, 2) = 3, max(3, 2) = 3, max(0.75, 2) = 2 -> rule 2
            [1.5, -5.0],  # 10, 10, max(0.75, 5) = 5 -> rule 2
            [1.5, 0.0],  # 3, 3 (a tie), max(0.75, 2.5) = 2.5 -> rule 2
            [1.5, -3.0],  # 6, 6, 4 -> rule 2
            [1.5, -0.6],  # 3, 3 (a tie), max(0.75, 2.8) = 2.8 -> rule 2
            [0.1, 0.0],  # rule 0 fires: 0.8 * 1
        ]
    )
    c_tie = c.copy()
    c_tie[2] = [0.0, 10.0]  # rule 2 far away: at (1.5, 0) rules 0 and 1 tie at 3 -> rule 0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for name, evaluate, _ in fallback_paths():
            if evaluate is None:
                continue
            out, unfired = evaluate(c[None], w[None], y[None], x)
            np.testing.assert_array_equal(out[0], [30.0, 30.0, 30.0, 30.0, 30.0, 10.0], err_msg=name)
            np.testing.assert_array_equal(unfired[0], [True] * 5 + [False], err_msg=name)
            out, unfired = evaluate(c_tie[None], w[None], y[None], x[2:3])
            assert out[0, 0] == 10.0 and unfired[0, 0], name
        cost, count = population_cost(c[None], w[None], y[None], x, np.zeros(6))
        assert count.tolist() == [5] and np.isfinite(cost).all()
        out, unfired = evaluate_population(c, w, y, x, return_unfired=True)  # a single system
        assert out.shape == unfired.shape == (6,) and unfired.sum() == 5


def test_far_away_samples_stay_finite_with_extreme_widths():
    c = np.zeros((1, 2, 3))
    w = np.array([[[1e-6, 1e-6, 1e-6], [1e6, 1e-6, 1e6]]])
    y = np.array([[1.0, -1.0]])
    x = np.array([[1e3, 1e3, 1e3], [0.0, 0.0, 0.0], [1e-7, 0.0, 1e5]])
    ref, ref_unfired = evaluate_population_reference(c, w, y, x, return_unfired=True)
    out, unfired = evaluate_population(c, w, y, x, return_unfired=True)
    np.testing.assert_allclose(out, ref, **EXACT)
    np.testing.assert_array_equal(unfired, ref_unfired)
    assert np.all(np.isfinite(out)) and unfired.tolist() == [[True, False, False]]


@pytest.mark.parametrize("n", [4, 6])
def test_huge_negative_memberships_do_not_leak(n):
    # Rule 0 has widths 2**-300: away from its center 1 - |x - c| * 2 / w is about -2**299, and a
    # sample at 2**-301 from the center on the last input has a membership of exactly 0 there. The
    # raw product of such terms overflows (to inf, then NaN after the 0 for n = 6); the kernels
    # must still see a firing of exactly 0, as the reference does. Rule 1 (w = 2) fires wherever
    # x_0 is within 1 of 0.
    c = np.zeros((1, 2, n))
    w = np.full((1, 2, n), 2.0**-300)
    w[0, 1] = 2.0
    y = np.array([[5.0, -3.0]])
    x = np.full((4, n), 0.25)
    x[0, -1] = 2.0**-301  # rule 0's boundary on the last input: only rule 1 fires
    x[1, 0] = 1.0  # rule 1's boundary: no rule fires (nearest: rule 1, distance 1)
    x[2] = 0.0  # rule 0's center: both fire fully
    ref, ref_unfired = evaluate_population_reference(c, w, y, x, return_unfired=True)
    out, unfired = evaluate_population(c, w, y, x, return_unfired=True)
    assert ref_unfired[0].tolist() == [False, True, False, False]
    np.testing.assert_array_equal(unfired, ref_unfired)
    np.testing.assert_array_equal(out, ref)
    assert out[0].tolist() == [-3.0, -3.0, 1.0, -3.0]


# ----------------------------------------------------------------------------------------------
# Closed forms
# ----------------------------------------------------------------------------------------------


def test_membership_is_the_triangle_of_np_interp():
    rng = np.random.default_rng(11)
    for center, width in zip(rng.uniform(-3, 3, 20), rng.uniform(0.01, 4, 20), strict=True):
        x = np.linspace(center - width, center + width, 101)
        expected = np.interp(x, [center - width / 2, center, center + width / 2], [0.0, 1.0, 0.0])
        np.testing.assert_allclose(triangular_membership(x, center, width), expected, atol=1e-12)
    assert triangular_membership(0.5, 0.5, 2.0) == 1.0
    assert triangular_membership(1.5, 0.5, 2.0) == 0.0


def test_a_single_rule_gives_its_output_wherever_it_fires():
    c = np.array([[0.2, -0.4, 1.0]])
    w = np.array([[0.6, 1.0, 2.0]])
    x = c + np.random.default_rng(0).uniform(-0.29, 0.29, (50, 3))
    out, unfired = evaluate_population(c, w, np.array([3.25]), x, return_unfired=True)
    assert not unfired.any()
    np.testing.assert_allclose(out, 3.25, rtol=1e-15)  # (y f) / f: within an ulp of y


def test_two_rules_give_the_hand_computed_weighted_average():
    # one input: mu_0 = 1 - |x|, mu_1 = 1 - |x - 1| (w = 2); at x = 0.25: 0.75 and 0.25
    c = np.array([[0.0], [1.0]])
    w = np.array([[2.0], [2.0]])
    y = np.array([4.0, -8.0])
    out = evaluate_population(c, w, y, np.array([[0.25], [0.5], [1.0]]))
    np.testing.assert_allclose(out, [0.75 * 4 - 0.25 * 8, -2.0, -8.0], **EXACT)
    # two inputs, products at (0.5, 0.25): rule 0 fires (1 - 0.5)(1 - 0.125) = 0.4375,
    # rule 1 (1 - 0.5)(1 - 0.375) = 0.3125; (0.4375 * 4 - 0.3125 * 8) / 0.75 = -1
    c = np.array([[0.0, 0.0], [1.0, 1.0]])
    w = np.array([[2.0, 4.0], [2.0, 4.0]])
    x = np.array([[0.5, 0.25]])
    np.testing.assert_allclose(evaluate_population(c, w, y, x), [-1.0], **EXACT)


# ----------------------------------------------------------------------------------------------
# Properties
# ----------------------------------------------------------------------------------------------


@st.composite
def systems(draw, max_P=3):
    P = draw(st.integers(1, max_P))
    R = draw(st.integers(1, 7))
    n = draw(st.integers(1, 4))
    N = draw(st.integers(1, 12))
    coordinate = st.floats(-2.0, 2.0, allow_nan=False)
    c = np.array(draw(st.lists(coordinate, min_size=P * R * n, max_size=P * R * n))).reshape(P, R, n)
    w = np.array(draw(st.lists(st.floats(0.05, 3.0), min_size=P * R * n, max_size=P * R * n))).reshape(
        P, R, n
    )
    y = np.array(draw(st.lists(st.floats(-10.0, 10.0), min_size=P * R, max_size=P * R))).reshape(P, R)
    x = np.array(draw(st.lists(coordinate, min_size=N * n, max_size=N * n))).reshape(N, n)
    return c, w, y, x


def _firing(c, w, x):
    """(P, R, N) firing strengths, plain NumPy."""
    return np.prod(triangular_membership(x[None, None], c[:, :, None], w[:, :, None]), axis=-1)


@settings(max_examples=40, deadline=None)
@given(systems())
def test_output_lies_between_the_outputs_of_the_rules_that_fire(system):
    c, w, y, x = system
    out, unfired = evaluate_population(c, w, y, x, return_unfired=True)
    fires = _firing(c, w, x) > 0  # (P, R, N)
    np.testing.assert_array_equal(unfired, ~fires.any(axis=1))
    scale = 1e-12 * (1.0 + np.abs(y).max())
    for p in range(c.shape[0]):
        for s in range(x.shape[0]):
            if unfired[p, s]:
                assert out[p, s] in y[p]
            else:
                lo, hi = y[p, fires[p, :, s]].min(), y[p, fires[p, :, s]].max()
                assert lo - scale <= out[p, s] <= hi + scale


@settings(max_examples=40, deadline=None)
@given(systems(), st.randoms(use_true_random=False))
def test_rule_order_does_not_matter(system, random):
    c, w, y, x = system
    order = list(range(c.shape[1]))
    random.shuffle(order)
    out, unfired = evaluate_population(c, w, y, x, return_unfired=True)
    out_p, unfired_p = evaluate_population(c[:, order], w[:, order], y[:, order], x, return_unfired=True)
    np.testing.assert_array_equal(unfired, unfired_p)
    scale = 1e-12 * (1.0 + np.abs(y).max())
    np.testing.assert_allclose(out_p[~unfired], out[~unfired], rtol=1e-12, atol=scale)
    # unfired: both orders pick a rule at the smallest distance (ties may resolve differently)
    dist = (np.abs(x[None, None] - c[:, :, None]) * (2.0 / w[:, :, None])).max(axis=-1)  # (P, R, N)
    for p, s in zip(*np.nonzero(unfired), strict=True):
        nearest = dist[p, :, s] == dist[p, :, s].min()
        assert out_p[p, s] in y[p, nearest] and out[p, s] in y[p, nearest]


@settings(max_examples=30, deadline=None)
@given(systems(max_P=4))
def test_population_call_equals_single_calls(system):
    c, w, y, x = system
    t = np.linspace(-1.0, 1.0, x.shape[0])
    out, unfired = evaluate_population(c, w, y, x, return_unfired=True)
    cost, count = population_cost(c, w, y, x, t)
    for p in range(c.shape[0]):
        single, single_unfired = evaluate_population(c[p], w[p], y[p], x, return_unfired=True)
        np.testing.assert_array_equal(out[p], single)
        np.testing.assert_array_equal(unfired[p], single_unfired)
        one_cost, one_count = population_cost(c[p : p + 1], w[p : p + 1], y[p : p + 1], x, t)
        assert one_cost[0] == cost[p] and one_count[0] == count[p]


# ----------------------------------------------------------------------------------------------
# Gene layout
# ----------------------------------------------------------------------------------------------


def test_gene_layout_and_round_trip():
    assert n_genes(60, 6) == 780 and n_genes(60, 4) == 540
    rng = np.random.default_rng(5)
    c, w, y = rng.random((7, 60, 6)), rng.random((7, 60, 6)), rng.random((7, 60))
    genes = encode(c, w, y)
    assert genes.shape == (7, 780)
    assert genes[3, 1] == c[3, 0, 1] and genes[3, 6] == c[3, 1, 0]  # rule-major
    assert genes[3, 360] == w[3, 0, 0] and genes[3, 720] == y[3, 0]
    c2, w2, y2 = decode(genes, 60, 6)
    for a, b in ((c, c2), (w, w2), (y, y2)):
        np.testing.assert_array_equal(a, b)
        assert b.flags.c_contiguous
    one = encode(c[0], w[0], y[0])
    assert one.shape == (780,)
    np.testing.assert_array_equal(decode(one, 60, 6)[0], c[0])


def test_gene_layout_errors():
    with pytest.raises(ValueError, match="780 genes"):
        decode(np.zeros((2, 779)), 60, 6)
    with pytest.raises(ValueError, match="n_rules must be a positive integer"):
        n_genes(0, 6)
    with pytest.raises(ValueError, match="encode needs"):
        encode(np.zeros((60, 6)), np.zeros((60, 5)), np.zeros(60))
    from genfuzzy.fuzzy import decode_linear, encode_linear

    with pytest.raises(ValueError, match="encode_linear needs"):
        encode_linear(np.zeros((2, 3, 4)), np.zeros((2, 3, 4)), np.zeros((2, 3)), np.zeros((3, 4)))
    with pytest.raises(ValueError, match="39 entries"):
        decode_linear(np.zeros((2, 38)), 3, 4)
    with pytest.raises(ValueError, match="a scalar"):
        decode_linear(np.float64(1.0), 3, 4)
    rng = np.random.default_rng(0)
    c, w, y, a = rng.random((2, 3, 4)), rng.random((2, 3, 4)), rng.random((2, 3)), rng.random((2, 3, 4))
    genes = encode_linear(c, w, y, a)  # the layout by hand: centers, widths, outputs, slopes
    np.testing.assert_array_equal(
        genes, np.concatenate([c.reshape(2, 12), w.reshape(2, 12), y, a.reshape(2, 12)], 1)
    )
    for u, v in zip(decode_linear(genes, 3, 4), (c, w, y, a), strict=True):
        np.testing.assert_array_equal(u, v)


def test_shape_errors_name_the_argument():
    c, w, y, x = np.zeros((2, 3, 4)), np.ones((2, 3, 4)), np.zeros((2, 3)), np.zeros((5, 4))
    with pytest.raises(ValueError, match="widths"):
        evaluate_population(c, w[:, :2], y, x)
    with pytest.raises(ValueError, match="outputs"):
        evaluate_population(c, w, y[:, :2], x)
    with pytest.raises(ValueError, match="inputs"):
        evaluate_population(c, w, y, x[:, :3])
    with pytest.raises(ValueError, match="targets"):
        population_cost(c, w, y, x, np.zeros(4))
    with pytest.raises(ValueError, match="centers"):
        population_cost(c[0], w[0], y[0], x, np.zeros(5))  # the cost needs the population axis
    assert evaluate_population(c, w, y, x[:0]).shape == (2, 0)


# ----------------------------------------------------------------------------------------------
# FuzzySystem
# ----------------------------------------------------------------------------------------------


def make_system(rng=None, R=5, n=3):
    rng = np.random.default_rng(rng)
    return FuzzySystem(
        centers=rng.random((R, n)),
        widths=rng.uniform(0.3, 1.0, (R, n)),
        outputs=rng.normal(0.0, 4.0, R) / 3.0,  # long reprs: the round trip must be exact
        input_offset=rng.normal(size=n),
        input_scale=rng.uniform(0.5, 2.0, n),
        input_names=tuple(f"in{i}" for i in range(n)),
        output_name="u(k-1)",
        metadata={"generation": 12, "cost": np.float64(0.125), "note": "test"},
    )


def test_system_applies_the_input_scaling():
    system = make_system(0)
    rng = np.random.default_rng(1)
    x = system.input_offset + system.input_scale * rng.random((20, 3))
    expected = evaluate_population(
        system.centers, system.widths, system.outputs, (x - system.input_offset) / system.input_scale
    )
    np.testing.assert_array_equal(system(x), expected)
    assert isinstance(system(x[4]), float) and system(x[4]) == expected[4]
    value, unfired = system.evaluate(x[4], return_unfired=True)
    assert value == expected[4] and unfired in (True, False)
    assert system.n_rules == 5 and system.n_inputs == 3
    np.testing.assert_array_equal(system.to_genes(), encode(system.centers, system.widths, system.outputs))
    again = FuzzySystem.from_genes(
        system.to_genes(), 5, 3, input_offset=system.input_offset, input_scale=system.input_scale
    )
    np.testing.assert_array_equal(again(x), system(x))
    assert FuzzySystem(np.zeros((2, 2)), np.ones((2, 2)), np.zeros(2)).input_names == ("x0", "x1")


def test_system_is_read_only():
    system = make_system(2)
    with pytest.raises(ValueError):
        system.centers[0, 0] = 1.0
    with pytest.raises(AttributeError):
        system.output_name = "v"


@pytest.mark.parametrize(
    "change, match",
    [
        ({"widths": -np.ones((5, 3))}, "widths must be positive"),
        ({"widths": np.zeros((5, 3))}, "widths must be positive"),
        ({"centers": np.full((5, 3), np.nan)}, "centers must be finite"),
        ({"outputs": np.zeros(4)}, r"outputs must have shape \(5,\)"),
        ({"widths": np.ones((5, 2))}, r"widths must have shape \(5, 3\)"),
        ({"input_scale": np.zeros(3)}, "input_scale must be positive"),
        ({"input_offset": [0.0, np.inf, 0.0]}, "input_offset must be finite"),
        ({"input_names": ("a", "b")}, "input_names must be 3 strings"),
        ({"centers": np.zeros(3)}, r"centers must have shape \(R, n\)"),
    ],
)
def test_system_validates(change, match):
    fields = {"centers": np.zeros((5, 3)), "widths": np.ones((5, 3)), "outputs": np.zeros(5)} | change
    with pytest.raises(ValueError, match=match):
        FuzzySystem(**fields)


def test_save_load_round_trip_is_exact(tmp_path):
    system = make_system(3, R=60, n=6)
    path = tmp_path / "model.json"
    system.save(path)
    loaded = FuzzySystem.load(path)
    for name in ("centers", "widths", "outputs", "input_offset", "input_scale"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(system, name))
    assert loaded.input_names == system.input_names and loaded.output_name == "u(k-1)"
    assert loaded.metadata == {"generation": 12, "cost": 0.125, "note": "test"}
    x = np.random.default_rng(4).random((30, 6))
    np.testing.assert_array_equal(loaded(x), system(x))
    data = json.loads(path.read_text())
    assert data["format"] == "genfuzzy.FuzzySystem" and data["version"] == fuzzy.FORMAT_VERSION
    assert len(data["rules"]) == 60 and set(data["rules"][0]) == {"centers", "widths", "output"}
    assert len(path.read_text().splitlines()) < 80  # one rule per line


def _corrupt(tmp_path, edit):
    path = tmp_path / "model.json"
    make_system(5).save(path)
    data = json.loads(path.read_text())
    edit(data)
    path.write_text(json.dumps(data))
    return path


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda d: d["rules"][3].update(centers=[0.1, 0.2]), "rule 3 must have n_inputs = 3"),
        (lambda d: d["rules"][1].update(widths=[0.5, -0.5, 0.5]), "widths must be positive"),
        (lambda d: d["rules"][0].update(output=float("nan")), "outputs must be finite"),
        (lambda d: d["rules"][2].update(centers=[0.1, "a", 0.3]), r"rule 2 centers\[1\] must be a number"),
        (lambda d: d["rules"].pop(), "n_rules = 5"),
        (lambda d: d.pop("input_scaling"), "missing 'input_scaling'"),
        (lambda d: d["input_scaling"].update(scale=[1.0, 0.0, 1.0]), "input_scale must be positive"),
        (lambda d: d.update(format="something else"), "'format' must be"),
        (lambda d: d.update(version=99), "unsupported fuzzy-system format version 99"),
        (lambda d: d["rules"][4].pop("output"), "rule 4 must be an object"),
    ],
)
def test_load_rejects_invalid_files(tmp_path, edit, match):
    path = _corrupt(tmp_path, edit)
    with pytest.raises(ValueError, match=match):
        FuzzySystem.load(path)


def test_load_rejects_truncated_json(tmp_path):
    path = tmp_path / "model.json"
    make_system(6).save(path)
    text = path.read_text()
    path.write_text(text[: len(text) // 2])
    with pytest.raises(ValueError, match="not a valid fuzzy-system JSON file"):
        FuzzySystem.load(path)


def test_save_rejects_metadata_that_is_not_json(tmp_path):
    system = FuzzySystem(np.zeros((1, 1)), np.ones((1, 1)), np.zeros(1), metadata={"f": object()})
    with pytest.raises(ValueError, match="metadata must be JSON-serializable"):
        system.save(tmp_path / "model.json")


@pytest.mark.skipif(not _kernels.HAVE_NUMBA, reason="numba disabled")
def test_cached_layout_is_reused_only_for_the_same_samples():
    rng = np.random.default_rng(21)
    c, w, y, x = random_population(rng, 3, 8, 4, 64)
    t = rng.normal(size=64)
    first = _kernels.block_layout(np.ascontiguousarray(x))
    assert _kernels.block_layout(x.copy()) is first  # equal samples, another array: reused
    x2 = x.copy()
    x2[5, 2] = np.nextafter(x2[5, 2], np.inf)
    assert _kernels.block_layout(x2) is not first
    for xs in (x, x2, x):  # alternating windows: always the cost of its own samples
        np.testing.assert_array_equal(
            _kernels.cost_jit_cached(c, w, y, xs, t)[0], _kernels.cost_jit(c, w, y, xs, t)[0]
        )


def test_python_lane_step_matches_the_reference_formula():
    # the pure-Python stand-in of the compiled 8-lane step (used only without numba)
    rng = np.random.default_rng(11)
    m = 6
    lanes = _kernels.LANES
    xs = tuple(rng.uniform(-1.0, 1.0, 2 * lanes) for _ in range(m))
    cs = tuple(rng.uniform(-0.5, 0.5, m))
    hs = tuple(2.0 / rng.uniform(0.5, 3.0, m))
    nv = rng.normal(size=2 * lanes)
    dv = rng.uniform(0.0, 1.0, 2 * lanes)
    nv0, dv0 = nv.copy(), dv.copy()
    _kernels._fire_lanes_python(xs, lanes, nv, dv, 2.5, cs, hs)
    for j in range(2 * lanes):
        if j < lanes:
            assert nv[j] == nv0[j] and dv[j] == dv0[j]
            continue
        fire = 1.0
        for i in range(m):
            fire *= max(1.0 - abs(xs[i][j] - cs[i]) * hs[i], 0.0)
        assert dv[j] == dv0[j] + fire and nv[j] == nv0[j] + 2.5 * fire
