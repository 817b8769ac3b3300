import numpy as np
import pytest

from genfuzzy._jit import HAVE_NUMBA
from genfuzzy.consequents import (
    SlidingStats,
    fit_linear,
    fit_linear_keep,
    fit_linear_reference,
    fit_outputs,
    fit_outputs_given_slopes,
    fit_outputs_given_slopes_reference,
    fit_outputs_reference,
    linear_stats_reference,
    normalized_firing,
)


def _random_case(rng, P=4, R=12, n=3, N=80, width=(0.2, 0.8)):
    C = rng.uniform(0, 1, (P, R, n))
    W = rng.uniform(*width, (P, R, n))
    Y0 = rng.normal(0, 3, (P, R))
    X = rng.uniform(-0.2, 1.2, (N, n))
    t = np.sin(3 * X[:, 0]) + X[:, -1] ** 2 - X[:, -1]
    return C, W, Y0, X, t


def _loop_firing(c, w, x):
    """Per-rule, per-input loop: the plain definition of the normalized firing."""
    R, n = c.shape
    fire = np.array(
        [np.prod([max(0.0, 1 - 2 * abs(x[i] - c[r, i]) / w[r, i]) for i in range(n)]) for r in range(R)]
    )
    if fire.sum() > 0:
        return fire / fire.sum(), False
    dist = [max(2 * abs(x[i] - c[r, i]) / w[r, i] for i in range(n)) for r in range(R)]
    out = np.zeros(R)
    out[int(np.argmin(dist))] = 1.0
    return out, True


def test_normalized_firing_matches_loop_definition():
    rng = np.random.default_rng(0)
    C, W, _, X, _ = _random_case(rng, P=2, R=5, n=2, N=40, width=(0.05, 0.5))
    phi, unfired = normalized_firing(C, W, X)
    for p in range(2):
        for s in range(40):
            ref, unf = _loop_firing(C[p], W[p], X[s])
            np.testing.assert_allclose(phi[p, s], ref, atol=1e-14)
            assert unfired[p, s] == unf
    assert unfired.any(), "the case should include unfired samples"


@pytest.mark.parametrize("width", [(0.05, 0.3), (0.3, 1.5), (1e-6, 1e-5), (1e5, 1e6)])
def test_kernel_equals_dense_reference(width):
    rng = np.random.default_rng(1)
    C, W, Y0, X, t = _random_case(rng, width=width)
    y1, c1, u1 = fit_outputs(C, W, Y0, X, t, 1e-3)
    y2, c2, u2 = fit_outputs_reference(C, W, Y0, X, t, 1e-3)
    np.testing.assert_allclose(y1, y2, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(c1, c2, rtol=1e-9, atol=1e-12)
    assert np.array_equal(u1, u2)


def test_least_squares_is_optimal_against_scipy():
    """Without ridge and with full-rank data the fit equals scipy's lstsq on the firing matrix."""
    from scipy.linalg import lstsq

    rng = np.random.default_rng(2)
    C, W, Y0, X, t = _random_case(rng, P=1, R=6, n=2, N=300, width=(0.8, 1.5))
    phi, _ = normalized_firing(C, W, X)
    y_ref = lstsq(phi[0], t)[0]
    y, cost, _ = fit_outputs(C, W, Y0, X, t, 0.0)
    np.testing.assert_allclose(y[0], y_ref, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(cost[0], np.mean((phi[0] @ y_ref - t) ** 2), rtol=1e-9)


def test_ridge_keeps_unreached_rules_at_prior():
    rng = np.random.default_rng(3)
    C, W, Y0, X, t = _random_case(rng, P=1, R=4, n=1, N=50)
    C[0, 3, 0] = 50.0  # a rule no sample reaches
    W[0, 3, 0] = 0.1
    y, _, _ = fit_outputs(C, W, Y0, X, t, 1e-2)
    assert y[0, 3] == pytest.approx(Y0[0, 3], abs=1e-12)


def test_numba_available_in_ci():
    assert HAVE_NUMBA


# ------------------------------------------------------------------------------------------------
# First-order consequents: the compiled fit against the dense reference (the oracle)
# ------------------------------------------------------------------------------------------------


def _linear_case(rng, P=5, R=6, n=3, N=120, width=(0.3, 1.5)):
    C, W, Y0, X, t = _random_case(rng, P=P, R=R, n=n, N=N, width=width)
    A0 = rng.normal(0, 1, (P, R, n))
    return C, W, Y0, A0, X, t


def _assert_linear_close(got, ref, rtol=1e-9):
    (y1, a1, c1, u1), (y2, a2, c2, u2) = got, ref
    scale = max(np.abs(y2).max(), np.abs(a2).max(), 1.0)
    np.testing.assert_allclose(y1, y2, rtol=rtol, atol=rtol * scale)
    np.testing.assert_allclose(a1, a2, rtol=rtol, atol=rtol * scale)
    np.testing.assert_allclose(c1, c2, rtol=rtol, atol=1e-15)
    assert np.array_equal(u1, u2)


@pytest.mark.parametrize(
    "shape", [dict(P=1, R=1, n=1), dict(P=5, R=6, n=3), dict(P=37, R=10, n=4, N=400), dict(P=3, R=4, n=6)]
)
@pytest.mark.parametrize("width", [(0.05, 0.3), (0.3, 1.5), (1e-6, 1e-5), (1e5, 1e6)])
def test_linear_kernel_equals_dense_reference(shape, width):
    """Random systems, including samples no rule fires (narrow) and all rules firing alike (wide)."""
    rng = np.random.default_rng(11)
    C, W, Y0, A0, X, t = _linear_case(rng, width=width, **shape)
    got = fit_linear(C, W, Y0, A0, X, t, 1e-2)
    ref = fit_linear_reference(C, W, Y0, A0, X, t, 1e-2)
    _assert_linear_close(got, ref)
    if width[1] < 1e-3:
        assert got[3].min() > 0, "the narrow case should have unfired samples"


@pytest.mark.parametrize("ridge", [0.0, 1e-6, 0.1, 10.0])
def test_linear_kernel_weights_and_ridge(ridge):
    """Row weights (online anchor rows) and ridge strengths, against the weighted dense reference."""
    rng = np.random.default_rng(12)
    C, W, Y0, A0, X, t = _linear_case(rng, P=20, R=8, n=4, N=200, width=(0.6, 1.6))
    weights = np.ones(200)
    weights[-30:] = 7.5
    got = fit_linear(C, W, Y0, A0, X, t, ridge, weights=weights)
    ref = fit_linear_reference(C, W, Y0, A0, X, t, ridge, weights=weights)
    _assert_linear_close(got, ref, rtol=1e-9 if ridge > 0 else 1e-7)
    # weights of one are no weights
    _assert_linear_close(
        fit_linear(C, W, Y0, A0, X, t, ridge, weights=np.ones(200)), fit_linear(C, W, Y0, A0, X, t, ridge)
    )


@pytest.mark.parametrize("slope_ridge", [0.0, 0.1, 1.0, 30.0])
def test_linear_slope_ridge(slope_ridge):
    """A separate ridge on the slopes: kernel against the dense reference, and the reference
    against the minimizer of the penalized cost written out directly (an independent oracle)."""
    rng = np.random.default_rng(15)
    C, W, Y0, A0, X, t = _linear_case(rng, P=9, R=5, n=3, N=120, width=(0.6, 1.6))
    weights = rng.uniform(0.2, 2.0, 120)
    ridge = 0.2
    got = fit_linear(C, W, Y0, A0, X, t, ridge, weights=weights, slope_ridge=slope_ridge)
    ref = fit_linear_reference(C, W, Y0, A0, X, t, ridge, weights=weights, slope_ridge=slope_ridge)
    _assert_linear_close(got, ref)
    # the oracle: minimize sum_s w_s (f(x_s) - t_s)^2 + sum_L lam |y_L - y0|^2 + lam sr |a_L - a0|^2
    P, R, n = C.shape
    lam = ridge * weights.sum() / (R * (n + 1))
    phi, _ = normalized_firing(C, W, X)
    for p in range(P):
        cols, pen, target = [], [], []
        for L in range(R):
            cols.append(phi[p, :, L])
            pen.append(lam)
            target.append(Y0[p, L])
            for i in range(n):
                cols.append(phi[p, :, L] * (X[:, i] - C[p, L, i]))
                pen.append(lam * slope_ridge)
                target.append(A0[p, L, i])
        F = np.stack(cols, axis=1) * np.sqrt(weights)[:, None]
        D = np.sqrt(np.asarray(pen))
        A = np.vstack([F, np.diag(D)])
        b = np.concatenate([t * np.sqrt(weights), D * np.asarray(target)])
        theta = np.linalg.lstsq(A, b, rcond=None)[0].reshape(R, n + 1)
        np.testing.assert_allclose(ref[0][p], theta[:, 0], rtol=1e-8, atol=1e-8)
        np.testing.assert_allclose(ref[1][p], theta[:, 1:], rtol=1e-8, atol=1e-8)
    if slope_ridge == 1.0:  # the default is the single ridge, bit for bit
        same = fit_linear(C, W, Y0, A0, X, t, ridge, weights=weights)
        assert all(np.array_equal(a, b) for a, b in zip(got, same, strict=True))


def test_linear_weighted_reference_is_row_repetition():
    """Integer weights weigh a row like repeating it (the reference's definition of weights)."""
    rng = np.random.default_rng(13)
    C, W, Y0, A0, X, t = _linear_case(rng, P=3, R=4, n=2, N=40)
    weights = rng.integers(1, 4, 40).astype(float)
    rep = np.repeat(np.arange(40), weights.astype(int))
    y1, a1, c1, _ = fit_linear_reference(C, W, Y0, A0, X, t, 0.05, weights=weights)
    y2, a2, c2, _ = fit_linear_reference(C, W, Y0, A0, X[rep], t[rep], 0.05)
    np.testing.assert_allclose(y1, y2, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(a1, a2, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(c1, c2, rtol=1e-10)


def test_linear_rank_deficient_without_ridge():
    """ridge 0, a rule no sample reaches and collinear inputs: slopes not identifiable, cost is."""
    rng = np.random.default_rng(14)
    C, W, Y0, A0, X, t = _linear_case(rng, P=4, R=5, n=2, N=60)
    C[:, 4] = 50.0
    W[:, 4] = 0.1
    X[:, 1] = X[:, 0]
    y, a, cost, _ = fit_linear(C, W, Y0, A0, X, t, 0.0)
    assert np.all(np.isfinite(y)) and np.all(np.isfinite(a))
    _, _, cost_ref, _ = fit_linear_reference(C, W, Y0, A0, X, t, 0.0)
    np.testing.assert_allclose(cost, cost_ref, rtol=1e-9)


def _dense_normal_equations(C, W, Y0, A0, X, t, ridge, weights):
    """The weighted normal equations built from dense features, for any sign of the weights."""
    phi, _ = normalized_firing(C, W, X)
    P, N, R = phi.shape
    n = X.shape[1]
    dx = X[None, :, None, :] - C[:, None, :, :]
    F = np.concatenate([phi[..., None], phi[..., None] * dx], axis=-1).reshape(P, N, -1)
    K = F.shape[-1]
    lam = ridge * weights.sum() / K + 1e-12
    G = np.einsum("pnk,n,pnj->pkj", F, weights, F) + lam * np.eye(K)
    prior = np.concatenate([Y0[..., None], A0], axis=-1).reshape(P, K)
    rhs = np.einsum("pnk,n->pk", F, weights * t) + lam * prior
    theta = np.linalg.solve(G, rhs[..., None])[..., 0].reshape(P, R, n + 1)
    return theta[..., 0], theta[..., 1:], G


@pytest.mark.skipif(not HAVE_NUMBA, reason="the fallback of the compiled Cholesky path")
def test_linear_indefinite_gram_takes_the_lu_fallback():
    """Negative row weights (no use case) make some Gram matrices indefinite: the Cholesky path
    flags those chromosomes and solves them by LU; the others stay on Cholesky."""
    rng = np.random.default_rng(16)
    C, W, Y0, A0, X, t = _linear_case(rng, P=6, R=3, n=2, N=50, width=(0.8, 1.6))
    weights = np.ones(50)
    weights[:2] = -8.0
    y_ref, a_ref, G = _dense_normal_equations(C, W, Y0, A0, X, t, 0.1, weights)
    indefinite = np.linalg.eigvalsh(G).min(axis=1) < 0
    assert indefinite.any() and not indefinite.all(), "the case should mix both kinds"
    y, a, _, _ = fit_linear(C, W, Y0, A0, X, t, 0.1, weights=weights)
    np.testing.assert_allclose(y, y_ref, rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(a, a_ref, rtol=1e-8, atol=1e-8)


def test_linear_non_finite_inputs_give_nan_not_an_error():
    rng = np.random.default_rng(17)
    C, W, Y0, A0, X, t = _linear_case(rng, P=3, R=4, n=2, N=30)
    X[5, 0] = np.nan
    y, a, cost, _ = fit_linear(C, W, Y0, A0, X, t, 0.1)
    assert np.isnan(cost).all()


def test_linear_kernel_on_the_online_identifier():
    """The default identifier's shapes (R 10, n 6, window 400) from its own initial population."""
    from genfuzzy.identification import IdentifierConfig, initial_population

    cfg = IdentifierConfig()
    rng = np.random.default_rng(15)
    X = rng.uniform(0, 1, (400, cfg.n_inputs))
    t = np.sin(4 * X[:, 0]) + X[:, 1] * X[:, 2] - X[:, 3] + 0.5 * X[:, -1]
    genes = initial_population(cfg, X, t, rng)
    c, w, y, a = cfg.decode(genes)
    _assert_linear_close(
        fit_linear(c, w, y, a, X, t, cfg.ridge), fit_linear_reference(c, w, y, a, X, t, cfg.ridge)
    )


@pytest.mark.parametrize("width", [(0.05, 0.3), (0.3, 1.5), (1e-6, 1e-5), (1e5, 1e6)])
@pytest.mark.parametrize(
    "shape", [dict(P=1, R=1, n=1, N=1), dict(P=3, R=7, n=4, N=90), dict(P=2, R=5, n=6, N=3)]
)
def test_compiled_linear_evaluation_equals_dense_reference(width, shape):
    from genfuzzy.fuzzy import evaluate_linear, evaluate_linear_reference

    rng = np.random.default_rng(18)
    C, W, Y0, A0, X, _ = _linear_case(rng, width=width, **shape)
    out, unfired = evaluate_linear(C, W, Y0, A0, X, return_unfired=True)
    ref, ref_unfired = evaluate_linear_reference(C, W, Y0, A0, X, return_unfired=True)
    np.testing.assert_allclose(out, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
    assert np.array_equal(unfired, ref_unfired)
    if width[1] < 1e-3:
        assert unfired.any()


def test_linear_lane_blocking_does_not_change_results():
    """The chromosomes are solved in blocks of lanes (LANES): the online population of 50 (two
    blocks of 28) gives bit for bit what one call per chromosome gives."""
    from genfuzzy.identification import IdentifierConfig, initial_population

    cfg = IdentifierConfig()
    rng = np.random.default_rng(18)
    X = rng.uniform(0, 1, (400, cfg.n_inputs))
    t = np.sin(4 * X[:, 0]) + X[:, 1] * X[:, 2] - X[:, 3] + 0.5 * X[:, -1]
    genes = np.concatenate([initial_population(cfg, X, t, rng) for _ in range(2)])[:50]
    c, w, y, a = cfg.decode(genes)
    full = fit_linear(c, w, y, a, X, t, cfg.ridge)
    one = [
        fit_linear(c[p : p + 1], w[p : p + 1], y[p : p + 1], a[p : p + 1], X, t, cfg.ridge) for p in range(50)
    ]
    for j in range(4):
        assert np.array_equal(full[j], np.concatenate([o[j] for o in one]))


@pytest.mark.parametrize("case", ["disjoint", "dead_rules", "all_fire"])
def test_linear_kernel_structured_firing(case):
    """Firing patterns the random cases rarely reach: narrow rules on a grid (most rule pairs
    never fire together), rules no sample reaches (only the ridge sets them) and wide rules
    (every rule fires on every sample)."""
    rng = np.random.default_rng(19)
    P, R, n, N = 6, 10, 4, 400
    X = rng.uniform(0, 1, (N, n))
    t = np.sin(4 * X[:, 0]) + X[:, 1] * X[:, 2] - X[:, 3]
    C = rng.uniform(0, 1, (P, R, n))
    W = rng.uniform(0.6, 1.6, (P, R, n))
    if case == "disjoint":
        C[:, :, 0] = (np.arange(R) + 0.5) / R
        W[:, :, 0] = 1.0 / R  # support of width 1 / R: neighbours never overlap
        W[:, :, 1:] = 4.0
    elif case == "dead_rules":
        C[:, 3:7] = 50.0
        W[:, 3:7] = 0.1
    else:
        W[:] = rng.uniform(8.0, 20.0, W.shape)
    Y0 = rng.normal(0, 1, (P, R))
    A0 = rng.normal(0, 1, (P, R, n))
    got = fit_linear(C, W, Y0, A0, X, t, 1e-3)
    ref = fit_linear_reference(C, W, Y0, A0, X, t, 1e-3)
    _assert_linear_close(got, ref, rtol=1e-12)
    if case == "dead_rules":
        np.testing.assert_allclose(got[0][:, 3:7], Y0[:, 3:7], rtol=1e-12)  # ridge only: the prior
        np.testing.assert_allclose(got[1][:, 3:7], A0[:, 3:7], rtol=1e-12)


@pytest.mark.parametrize(
    "shape", [dict(P=1, R=1, n=1), dict(P=5, R=6, n=3), dict(P=40, R=10, n=6, N=400), dict(P=3, R=4, n=6)]
)
@pytest.mark.parametrize("width", [(0.05, 0.3), (0.3, 1.5), (1e-6, 1e-5)])
@pytest.mark.parametrize("weighted", [False, True])
@pytest.mark.parametrize("single", [False, True])
def test_outputs_given_slopes_kernel_equals_dense_reference(shape, width, weighted, single):
    """The screen's kernels (float64, and float32 to 1e-4) against the dense float64 reference,
    unfired samples (narrow) and row weights included."""
    if single and not HAVE_NUMBA:
        pytest.skip("single precision is the compiled path's")
    rng = np.random.default_rng(21)
    C, W, Y0, A0, X, t = _linear_case(rng, width=width, **shape)
    weights = rng.uniform(0.2, 2.0, X.shape[0]) if weighted else None
    y1, c1, u1 = fit_outputs_given_slopes(C, W, Y0, A0, X, t, 0.1, weights, single=single)
    y2, c2, u2 = fit_outputs_given_slopes_reference(C, W, Y0, A0, X, t, 0.1, weights)
    tol = 1e-4 if single else 1e-10
    np.testing.assert_allclose(y1, y2, rtol=tol, atol=tol * max(np.abs(y2).max(), 1.0))
    np.testing.assert_allclose(c1, c2, rtol=tol)
    assert np.array_equal(u1, u2)
    if width[1] < 1e-3:
        assert u1.min() > 0, "the narrow case should have unfired samples"


def test_outputs_given_slopes_reference_against_lstsq():
    """The reference against the minimizer of sum_s w_s (f(x_s) - t_s)^2 + lam |y - y0|^2 over
    the outputs alone, written out as one stacked least squares (an independent oracle)."""
    rng = np.random.default_rng(22)
    C, W, Y0, A0, X, t = _linear_case(rng, P=4, R=5, n=3, N=90, width=(0.6, 1.6))
    weights = rng.uniform(0.2, 2.0, 90)
    ridge = 0.3
    y, cost, _ = fit_outputs_given_slopes_reference(C, W, Y0, A0, X, t, ridge, weights)
    P, R, n = C.shape
    lam = ridge * weights.sum() / (R * (n + 1))
    phi, _ = normalized_firing(C, W, X)
    root = np.sqrt(weights)
    for p in range(P):
        lin = sum(phi[p, :, L] * ((X - C[p, L]) @ A0[p, L]) for L in range(R))
        A = np.vstack([phi[p] * root[:, None], np.sqrt(lam) * np.eye(R)])
        b = np.concatenate([(t - lin) * root, np.sqrt(lam) * Y0[p]])
        yo = np.linalg.lstsq(A, b, rcond=None)[0]
        np.testing.assert_allclose(y[p], yo, rtol=1e-9, atol=1e-9)
        e = t - lin - phi[p] @ yo
        np.testing.assert_allclose(cost[p], (weights * e * e).sum() / weights.sum(), rtol=1e-9)


def test_outputs_given_slopes_at_the_full_fits_slopes_is_the_full_fit():
    """Held at the slopes of the full least squares, the outputs' fit returns the full fit's
    outputs and cost (the joint minimum is a minimum over the outputs alone)."""
    rng = np.random.default_rng(23)
    C, W, Y0, A0, X, t = _linear_case(rng, P=12, R=10, n=6, N=400, width=(0.8, 1.6))
    weights = rng.uniform(0.5, 1.5, 400)
    y, a, cost, unfired = fit_linear(C, W, Y0, A0, X, t, 0.1, weights, slope_ridge=0.3)
    ys, cs, us = fit_outputs_given_slopes(C, W, Y0, a, X, t, 0.1, weights)
    np.testing.assert_allclose(ys, y, rtol=1e-8, atol=1e-8 * np.abs(y).max())
    np.testing.assert_allclose(cs, cost, rtol=1e-8)
    assert np.array_equal(us, unfired)
    # held at the prior's slopes (no slope penalty), the penalized objective is no lower
    yo, co, _ = fit_outputs_given_slopes(C, W, Y0, A0, X, t, 0.1, weights)
    lam = 0.1 * weights.sum() / (10 * 7)
    full = cost * weights.sum() + lam * ((y - Y0) ** 2).sum(1) + 0.3 * lam * ((a - A0) ** 2).sum((1, 2))
    held = co * weights.sum() + lam * ((yo - Y0) ** 2).sum(1)
    assert np.all(held >= full * (1 - 1e-12))


# ------------------------------------------------------------------------------------------------
# The sliding sums of the online first-order fits
# ------------------------------------------------------------------------------------------------


def _ante(C, W):
    return np.concatenate([C.reshape(C.shape[0], -1), W.reshape(W.shape[0], -1)], axis=1)


@pytest.mark.skipif(not HAVE_NUMBA, reason="the sliding sums are the compiled path's")
@pytest.mark.parametrize("weighted", [False, True])
def test_fit_keep_sums_are_their_definition_and_its_fit_the_reference(weighted):
    """The sums a full fit leaves equal their dense definition, and centering on any fixed point
    instead of the rows' mean gives the reference's fit to rounding."""
    rng = np.random.default_rng(30)
    C, W, Y0, A0, X, t = _linear_case(rng, P=7, R=5, n=4, N=150)
    weights = rng.uniform(0.2, 1.0, 150) if weighted else None
    center = np.array([0.5, 0.1, 0.9, 0.4])
    y, a, cost, unf, S, Rr = fit_linear_keep(C, W, Y0, A0, X, t, 0.1, weights, 0.3, center)
    S_ref, R_ref = linear_stats_reference(C, W, X, t, np.ones(150) if weights is None else weights, center)
    np.testing.assert_allclose(S, S_ref, rtol=1e-12, atol=1e-12 * np.abs(S_ref).max())
    np.testing.assert_allclose(Rr, R_ref, rtol=1e-12, atol=1e-12 * np.abs(R_ref).max())
    _assert_linear_close((y, a, cost, unf), fit_linear_reference(C, W, Y0, A0, X, t, 0.1, weights, 0.3), 1e-8)


def _slid(rng, P, R, n, N, steps, discount_at=(), forget=1.0, start=None):
    """Stats of a window of N rows moved ``steps`` rows (a discount of 0.3 at ``discount_at``,
    every row's weight times ``forget`` per step); returns (stats, C, W, rows, targets, weights)."""
    C, W, Y0, A0, X, t = _linear_case(rng, P=P, R=R, n=n, N=N + steps, width=(0.4, 1.6))
    start = N if start is None else start  # rows held at first (fewer: the window fills up)
    center = X[:start].mean(axis=0)
    wts = np.ones(start)
    stats = SlidingStats(P, R, n, center, max_age=10**6)
    _, _, _, _, S, Rr = fit_linear_keep(C, W, Y0, A0, X[:start], t[:start], 0.1, None, 1.0, center)
    stats.store(np.arange(P), _ante(C, W), S, Rr)
    lo, hi = 0, start
    for k in range(steps):
        scale = forget * (0.3 if k in discount_at else 1.0)
        if hi - lo == N:
            stats.slide(X[hi], t[hi], 1.0, X[lo], t[lo], wts[0], scale)
            wts, lo = wts[1:], lo + 1
        else:
            stats.slide(X[hi], t[hi], 1.0, np.zeros(n), 0.0, 0.0, scale)
        wts = np.r_[wts * scale, 1.0]
        hi += 1
    return stats, C, W, Y0, A0, X[lo:hi], t[lo:hi], wts


@pytest.mark.skipif(not HAVE_NUMBA, reason="the sliding sums are the compiled path's")
@pytest.mark.parametrize(
    "case",
    [
        dict(),
        dict(discount_at=(3, 40)),
        dict(forget=0.99),
        dict(start=20),  # the window fills up first
        dict(R=10, n=6, N=400, steps=120, discount_at=(50,)),  # the default identifier's shapes
    ],
)
def test_slid_sums_are_the_sums_of_the_moved_window(case):
    """After rows enter and leave (and discounts and forgetting scale the rest), the sums are
    their definition on the window as it is, and their fit is the dense reference's on its rows."""
    args = dict(P=6, R=4, n=3, N=60, steps=90) | case
    rng = np.random.default_rng(31)
    stats, C, W, Y0, A0, X, t, wts = _slid(rng, **args)
    S_ref, R_ref = linear_stats_reference(C, W, X, t, wts, stats.center)
    np.testing.assert_allclose(stats.S, S_ref, rtol=1e-10, atol=1e-11 * np.abs(S_ref).max())
    np.testing.assert_allclose(stats.Rr, R_ref, rtol=1e-10, atol=1e-11 * np.abs(R_ref).max())
    y, a, cost = stats.fit(np.arange(C.shape[0]), C, Y0, A0, float(wts @ t**2), float(wts.sum()), 0.1, 0.3)
    y_ref, a_ref, c_ref, _ = fit_linear_reference(C, W, Y0, A0, X, t, 0.1, wts, 0.3)
    scale = max(np.abs(y_ref).max(), np.abs(a_ref).max())
    np.testing.assert_allclose(y, y_ref, rtol=1e-8, atol=1e-8 * scale)
    np.testing.assert_allclose(a, a_ref, rtol=1e-8, atol=1e-8 * scale)
    np.testing.assert_allclose(cost, c_ref, rtol=1e-8)


@pytest.mark.skipif(not HAVE_NUMBA, reason="the sliding sums are the compiled path's")
def test_fit_from_sums_takes_the_lu_fallback_and_keeps_small_costs():
    """An indefinite system (negative weights, as in the Cholesky fallback's test) is solved by LU
    from the sums too; a near-exact model keeps its small cost despite the expanded form."""
    rng = np.random.default_rng(16)
    C, W, Y0, A0, X, t = _linear_case(rng, P=6, R=3, n=2, N=50, width=(0.8, 1.6))
    weights = np.ones(50)
    weights[:2] = -8.0
    center = X.mean(axis=0)
    *_, S, Rr = fit_linear_keep(C, W, Y0, A0, X, t, 0.1, weights, 1.0, center)
    stats = SlidingStats(6, 3, 2, center, 10)  # the reference's slope ridge is 1
    stats.store(np.arange(6), _ante(C, W), S, Rr)
    y, a, _ = stats.fit(np.arange(6), C, Y0, A0, float(weights @ t**2), float(weights.sum()), 0.1, 1.0)
    y_ref, a_ref, G = _dense_normal_equations(C, W, Y0, A0, X, t, 0.1, weights)
    assert (np.linalg.eigvalsh(G).min(axis=1) < 0).any()
    np.testing.assert_allclose(y, y_ref, rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(a, a_ref, rtol=1e-8, atol=1e-8)
    # targets a first-order model reaches up to 1e-4 noise: the cost is ~1e-8 of t't / N
    C, W, Y0, A0, X, _ = _linear_case(rng, P=3, R=4, n=3, N=300)
    t = 10.0 + X @ np.array([1.0, -2.0, 0.5]) + rng.normal(0, 1e-4, 300)
    center = X.mean(axis=0)
    *_, S, Rr = fit_linear_keep(C, W, Y0, A0, X, t, 1e-6, None, 1.0, center)
    stats = SlidingStats(3, 4, 3, center, 10)
    stats.store(np.arange(3), _ante(C, W), S, Rr)
    _, _, cost = stats.fit(np.arange(3), C, Y0, A0, float(t @ t), 300.0, 1e-6, 1.0)
    _, _, c_ref, _ = fit_linear_reference(C, W, Y0, A0, X, t, 1e-6, None, 1.0)
    assert c_ref.max() < 1e-7 * (t @ t) / 300
    np.testing.assert_allclose(cost, c_ref, rtol=1e-3)


def test_sliding_stats_hold_only_their_own_antecedents_and_age():
    """A row's sums count only for the antecedents they were computed for, for max_age slides."""
    rng = np.random.default_rng(32)
    C, W, *_ = _linear_case(rng, P=4, R=3, n=2)
    genes = np.concatenate([_ante(C, W), rng.normal(size=(4, 9))], axis=1)  # the consequents differ freely
    stats = SlidingStats(4, 3, 2, np.zeros(2), max_age=2)
    assert not stats.valid(np.arange(4), genes).any()
    stats.store(np.array([0, 2]), genes[[0, 2]], np.zeros((2, 6, 6)), np.zeros((2, 3, 3)))
    assert stats.valid(np.arange(4), genes).tolist() == [True, False, True, False]
    other = genes.copy()
    other[0, 1] += 1e-12
    other[2, -1] += 1.0
    assert stats.valid(np.arange(4), other).tolist() == [False, False, True, False]
    for _ in range(3):
        if HAVE_NUMBA:
            stats.slide(np.zeros(2), 0.0, 1.0, np.zeros(2), 0.0, 0.0, 1.0)
        else:
            stats.age[[0, 2]] += 1
    assert not stats.valid(np.arange(4), genes).any()
    stats.store(np.array([2]), genes[[2]], np.zeros((1, 6, 6)), np.zeros((1, 3, 3)))
    stats.drop(np.array([2]))
    assert not stats.valid(np.arange(4), genes).any()
