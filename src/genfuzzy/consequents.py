"""Ridge least squares of the hybrid mode: the consequents of every chromosome in closed form.

For fixed centers and widths the center-average output is linear in the output centers y:
``f(x) = sum_L phi_L(x) y_L`` with ``phi`` the normalized firing (rows sum to one; a sample where
no rule fires puts all its weight on the nearest rule, as the fuzzy fallback does). So

    y* = argmin ||Phi y - t||^2 + lam ||y - y_prior||^2 = (Phi'Phi + lam I)^-1 (Phi't + lam y_prior).

First-order consequents (:func:`fit_linear`) have the features ``phi_L [1, x - c_L]`` instead.
The hybrid identifier lets the GA move the centers and widths and fits these in one step. The
public functions run the compiled kernels of :mod:`genfuzzy._jit.consequents`; the dense NumPy
references beside them (:func:`fit_outputs_reference`, :func:`fit_linear_reference`) are their
oracles and the path without numba.
"""

from __future__ import annotations

import numpy as np

from ._jit import HAVE_NUMBA
from ._jit.consequents import (
    fit_linear_jit,
    fit_linear_stats_jit,
    fit_outputs_given_slopes_jit,
    fit_outputs_jit,
    slide_linear_stats_jit,
)
from .fuzzy import normalized_firing

__all__ = [
    "fit_outputs_reference",
    "fit_outputs",
    "fit_linear_reference",
    "fit_linear",
    "fit_outputs_given_slopes_reference",
    "fit_outputs_given_slopes",
    "fit_linear_keep",
    "linear_stats_reference",
    "SlidingStats",
]


def fit_outputs_reference(centers, widths, prior, X, t, ridge):
    """Dense reference: (outputs (P, R), cost (P,), unfired (P,) int)."""
    phi, unfired = normalized_firing(centers, widths, X)
    P, N, R = phi.shape
    lam = ridge * N / R + 1e-12
    gram = np.einsum("pnr,pns->prs", phi, phi)
    gram[:, np.arange(R), np.arange(R)] += lam
    rhs = np.einsum("pnr,n->pr", phi, t) + lam * prior
    y = np.linalg.solve(gram, rhs[..., None])[..., 0]
    pred = np.einsum("pnr,pr->pn", phi, y)
    cost = np.mean((pred - t[None, :]) ** 2, axis=1)
    return y, cost, unfired.sum(axis=1)


def fit_outputs(centers, widths, prior, X, t, ridge):
    """Ridge least-squares output centers for every chromosome (compiled when numba is present).

    Parameters
    ----------
    centers, widths : (P, R, n) ndarray
    prior : (P, R) ndarray
        Current output centers; lam = ridge * N / R pulls rules the data barely reaches to them.
    X : (N, n) ndarray
        Normalized inputs.
    t : (N,) ndarray
        Targets.

    Returns
    -------
    outputs : (P, R) ndarray
    cost : (P,) ndarray
        Mean squared error with the fitted outputs.
    unfired : (P,) int ndarray
    """
    C = np.ascontiguousarray(centers, dtype=np.float64)
    W = np.ascontiguousarray(widths, dtype=np.float64)
    Y0 = np.ascontiguousarray(prior, dtype=np.float64)
    X = np.ascontiguousarray(X, dtype=np.float64)
    t = np.ascontiguousarray(t, dtype=np.float64)
    N, R = X.shape[0], C.shape[1]
    lam = ridge * N / R + 1e-12
    if HAVE_NUMBA:
        return fit_outputs_jit(C, W, Y0, X, t, lam)
    return fit_outputs_reference(C, W, Y0, X, t, ridge)


# ------------------------------------------------------------------------------------------------
# First-order (linear) consequents: rule L outputs y_L + a_L . (x - c_L)
# ------------------------------------------------------------------------------------------------


def fit_linear_reference(
    centers, widths, prior_outputs, prior_slopes, X, t, ridge, weights=None, slope_ridge=1.0
):
    """Dense reference for first-order consequents.

    Features of sample s: for every rule L, ``phi_L(s) * [1, x_s - c_L]`` (n + 1 of them), so the
    model is ``sum_L phi_L (y_L + a_L . (x - c_L))``; ridge pulls (y, a) toward the priors, with
    ``lam = ridge * N / K`` on every output center and ``slope_ridge * lam`` on every slope.
    ``weights`` (N,), optional, weigh the squared errors (rows scaled by their square roots; the
    cost is then the weighted mean and the ridge scales with the weight sum instead of N).

    Returns (outputs (P, R), slopes (P, R, n), cost (P,), unfired (P,) int).
    """
    phi, unfired = normalized_firing(centers, widths, X)  # (P, N, R)
    P, N, R = phi.shape
    n = X.shape[1]
    dx = X[None, :, None, :] - centers[:, None, :, :]  # (P, N, R, n)
    feats = np.concatenate([phi[..., None], phi[..., None] * dx], axis=-1).reshape(P, N, R * (n + 1))
    prior = np.concatenate([prior_outputs[..., None], prior_slopes], axis=-1).reshape(P, R * (n + 1))
    K = R * (n + 1)
    if weights is not None:
        wts = np.asarray(weights, dtype=np.float64)
        root = np.sqrt(wts)
        feats = feats * root[None, :, None]
        t = t * root
        N = float(wts.sum())
    lam0 = ridge * N / K
    lam = np.tile(np.r_[lam0, np.full(n, lam0 * slope_ridge)], R) + 1e-12  # (K,), rule-major
    gram = np.einsum("pnk,pnj->pkj", feats, feats)
    gram[:, np.arange(K), np.arange(K)] += lam
    rhs = np.einsum("pnk,n->pk", feats, t) + lam * prior
    theta = np.linalg.solve(gram, rhs[..., None])[..., 0]
    pred = np.einsum("pnk,pk->pn", feats, theta)
    cost = np.sum((pred - t[None, :]) ** 2, axis=1) / N
    theta = theta.reshape(P, R, n + 1)
    return theta[..., 0], theta[..., 1:], cost, unfired.sum(axis=1)


def fit_linear(centers, widths, prior_outputs, prior_slopes, X, t, ridge, weights=None, slope_ridge=1.0):
    """First-order consequents by ridge least squares for every chromosome (compiled if possible).

    ``weights`` (N,), optional: per-row weights of the squared errors (the cost is then the
    weighted mean); None weighs every row 1.

    Returns (outputs (P, R), slopes (P, R, n), cost (P,), unfired (P,) int); see
    :func:`fit_linear_reference` (the oracle, and the path without numba) for the model. The
    compiled path solves the same normal equations and agrees with the reference to rounding.
    """
    C = np.ascontiguousarray(centers, dtype=np.float64)
    W = np.ascontiguousarray(widths, dtype=np.float64)
    X = np.ascontiguousarray(X, dtype=np.float64)
    t = np.ascontiguousarray(t, dtype=np.float64)
    y0 = np.asarray(prior_outputs, dtype=np.float64)
    a0 = np.asarray(prior_slopes, dtype=np.float64)
    if not HAVE_NUMBA:
        return fit_linear_reference(C, W, y0, a0, X, t, ridge, weights, slope_ridge)
    wts = np.ones(X.shape[0]) if weights is None else np.ascontiguousarray(weights, dtype=np.float64)
    y0, a0 = np.ascontiguousarray(y0), np.ascontiguousarray(a0)
    none = np.empty((0, 0, 0))
    return fit_linear_jit(C, W, X, t, wts, y0, a0, float(ridge), float(slope_ridge), np.empty(0), none, none)


# ------------------------------------------------------------------------------------------------
# First-order rules with their slopes held: only the output centers by least squares
# ------------------------------------------------------------------------------------------------


def fit_outputs_given_slopes_reference(centers, widths, prior_outputs, slopes, X, t, ridge, weights=None):
    """Dense reference: (outputs (P, R), cost (P,), unfired (P,) int) of first-order rules whose
    slopes ``slopes`` (P, R, n) are held; the outputs minimize the weighted squared error plus
    ``lam ||y - prior_outputs||^2`` with :func:`fit_linear_reference`'s output ridge,
    ``lam = ridge * N / (R (n + 1))`` (N the weight sum)."""
    phi, unfired = normalized_firing(centers, widths, X)  # (P, N, R)
    P, N, R = phi.shape
    n = X.shape[1]
    wts = np.ones(N) if weights is None else np.asarray(weights, dtype=np.float64)
    neff = float(wts.sum())
    lam = ridge * neff / (R * (n + 1)) + 1e-12
    dx = X[None, :, None, :] - centers[:, None, :, :]  # (P, N, R, n)
    tp = t[None, :] - np.einsum("pnr,pnr->pn", phi, np.einsum("pri,pnri->pnr", slopes, dx))
    gram = np.einsum("pnr,pns,n->prs", phi, phi, wts)
    gram[:, np.arange(R), np.arange(R)] += lam
    rhs = np.einsum("pnr,pn,n->pr", phi, tp, wts) + lam * prior_outputs
    y = np.linalg.solve(gram, rhs[..., None])[..., 0]
    e = tp - np.einsum("pnr,pr->pn", phi, y)
    cost = (e * e) @ wts / neff
    return y, cost, unfired.sum(axis=1)


def fit_outputs_given_slopes(
    centers, widths, prior_outputs, slopes, X, t, ridge, weights=None, single: bool = False
):
    """Output centers of first-order rules by ridge least squares with their slopes held
    (compiled if possible): an R-unknown fit instead of :func:`fit_linear`'s R (n + 1), the
    online identifier's screen of its children. Same model, ridge and cost as
    :func:`fit_linear`; see :func:`fit_outputs_given_slopes_reference` (the oracle).

    ``single``: the firing and the sums over rows in float32 (compiled path only), about twice
    as fast; outputs and costs then agree with the float64 fit to about 1e-5 relative."""
    C = np.ascontiguousarray(centers, dtype=np.float64)
    W = np.ascontiguousarray(widths, dtype=np.float64)
    X = np.ascontiguousarray(X, dtype=np.float64)
    t = np.ascontiguousarray(t, dtype=np.float64)
    y0 = np.ascontiguousarray(prior_outputs, dtype=np.float64)
    A = np.ascontiguousarray(slopes, dtype=np.float64)
    if not HAVE_NUMBA:
        return fit_outputs_given_slopes_reference(C, W, y0, A, X, t, ridge, weights)
    wts = np.ones(X.shape[0]) if weights is None else np.ascontiguousarray(weights, dtype=np.float64)
    R, n = C.shape[1], C.shape[2]
    lam = float(ridge) * float(wts.sum()) / (R * (n + 1)) + 1e-12
    real = np.float32 if single else np.float64
    return fit_outputs_given_slopes_jit(
        C.astype(real),
        W.astype(real),
        np.ascontiguousarray(X.T, dtype=real),
        t.astype(real),
        wts.astype(real),
        y0,
        A.astype(real),
        lam,
    )


# ------------------------------------------------------------------------------------------------
# First-order fits on a sliding window: each chromosome's sums moved by one row per sample
# ------------------------------------------------------------------------------------------------


def linear_stats_reference(centers, widths, X, t, weights, center):
    """Dense reference of :class:`SlidingStats`' sums of chromosomes (E, R, n) on rows ``X``:
    ``S`` (E, R (R + 1) / 2, m (m + 1) / 2), sum_s w_s phi_L phi_M z_u z_v over pairs L <= M and
    monomials u <= v of z = [1, x - center] (m = n + 1), and ``Rr`` (E, R, m), sum_s w_s phi_L t_s z_u."""
    phi, _ = normalized_firing(centers, widths, X)  # (E, N, R)
    N, n = X.shape
    z = np.concatenate([np.ones((N, 1)), X - center], axis=1)
    L, M = np.triu_indices(centers.shape[1])
    u, v = np.triu_indices(n + 1)
    S = np.einsum("s,esk,sj->ekj", weights, phi[:, :, L] * phi[:, :, M], z[:, u] * z[:, v])
    Rr = np.einsum("s,esr,su->eru", weights * t, phi, z)
    return S, Rr


class SlidingStats:
    """Each population row's first-order least-squares sums on the online window, moved by one row
    per sample, so a chromosome whose antecedents did not change is refitted without a pass over
    the window's rows.

    A row of the population holds sums only while its antecedents are the ones they were computed
    for (checked at every use) and for at most ``max_age`` slides, after which it is fitted from
    the rows again (the rounding of the updates never accumulates past that). ``center`` (n,) is
    the fixed center of z = [1, x - center] of every fit that uses or fills these sums.
    """

    def __init__(self, population: int, n_rules: int, n_inputs: int, center, max_age: int):
        m = n_inputs + 1
        self.center = np.ascontiguousarray(center, dtype=np.float64)
        self.n_ante = 2 * n_rules * n_inputs
        self.shape = (n_rules, n_inputs)
        self.ante = np.full((population, self.n_ante), np.nan)
        self.S = np.zeros((population, n_rules * (n_rules + 1) // 2, m * (m + 1) // 2))
        self.Rr = np.zeros((population, n_rules, m))
        self.age = np.zeros(population, dtype=np.int64)
        self.max_age = int(max_age)

    def valid(self, rows, genes) -> np.ndarray:
        """Which of the population ``rows`` hold sums for their ``genes``' antecedents."""
        rows = np.asarray(rows)
        same = np.all(self.ante[rows] == genes[:, : self.n_ante], axis=1)
        return same & (self.age[rows] <= self.max_age)

    def store(self, rows, genes, S, Rr) -> None:
        """Rows ``rows`` now hold the sums ``S``, ``Rr`` of ``genes``' antecedents (age 0)."""
        self.ante[rows] = genes[:, : self.n_ante]
        self.S[rows] = S
        self.Rr[rows] = Rr
        self.age[rows] = 0

    def drop(self, rows) -> None:
        self.ante[rows] = np.nan

    def slide(self, x_new, t_new, w_new, x_old, t_old, w_old, scale) -> None:
        """The window drops ``x_old`` (weight ``w_old``, 0 for none), scales its other rows' weights
        by ``scale`` and takes ``x_new`` (weight ``w_new``): every held row's sums follow."""
        rows = np.flatnonzero(~np.isnan(self.ante[:, 0]))
        slide_linear_stats_jit(
            rows,
            self.ante,
            self.S,
            self.Rr,
            self.center,
            x_new,
            float(t_new),
            float(w_new),
            x_old,
            float(t_old),
            float(w_old),
            float(scale),
        )
        self.age[rows] += 1

    def fit(self, rows, centers, prior_outputs, prior_slopes, tt, neff, ridge, slope_ridge):
        """(outputs (E, R), slopes (E, R, n), cost (E,)) of the population ``rows`` from their sums,
        as :func:`fit_linear` on the window's rows gives to rounding; ``tt`` = sum w t^2 and
        ``neff`` = sum w are the window's."""
        return fit_linear_stats_jit(
            np.ascontiguousarray(centers, dtype=np.float64),
            self.S[rows],
            self.Rr[rows],
            self.center,
            np.ascontiguousarray(prior_outputs, dtype=np.float64),
            np.ascontiguousarray(prior_slopes, dtype=np.float64),
            float(tt),
            float(neff),
            float(ridge),
            float(slope_ridge),
        )


def fit_linear_keep(centers, widths, prior_outputs, prior_slopes, X, t, ridge, weights, slope_ridge, center):
    """:func:`fit_linear` centered on ``center`` (compiled path only), with every chromosome's
    :class:`SlidingStats` sums: (outputs, slopes, cost, unfired, S, Rr)."""
    C = np.ascontiguousarray(centers, dtype=np.float64)
    W = np.ascontiguousarray(widths, dtype=np.float64)
    P, R, n = C.shape
    m = n + 1
    wts = np.ones(X.shape[0]) if weights is None else np.ascontiguousarray(weights, dtype=np.float64)
    S = np.empty((P, R * (R + 1) // 2, m * (m + 1) // 2))
    Rr = np.empty((P, R, m))
    out = fit_linear_jit(
        C,
        W,
        np.ascontiguousarray(X, dtype=np.float64),
        np.ascontiguousarray(t, dtype=np.float64),
        wts,
        np.ascontiguousarray(prior_outputs, dtype=np.float64),
        np.ascontiguousarray(prior_slopes, dtype=np.float64),
        float(ridge),
        float(slope_ridge),
        np.ascontiguousarray(center, dtype=np.float64),
        S,
        Rr,
    )
    return (*out, S, Rr)
