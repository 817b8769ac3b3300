import numpy as np
import pytest

from genfuzzy._hybrid import HAVE_NUMBA, fit_outputs, fit_outputs_reference, normalized_firing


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
