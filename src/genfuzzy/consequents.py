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
from ._jit.consequents import fit_linear_jit, fit_outputs_given_slopes_jit, fit_outputs_jit
from .fuzzy import normalized_firing

__all__ = [
    "fit_outputs_reference",
    "fit_outputs",
    "fit_linear_reference",
    "fit_linear",
    "fit_outputs_given_slopes_reference",
    "fit_outputs_given_slopes",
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
    return fit_linear_jit(C, W, X, t, wts, y0, a0, float(ridge), float(slope_ridge))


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


def fit_outputs_given_slopes(centers, widths, prior_outputs, slopes, X, t, ridge, weights=None):
    """Output centers of first-order rules by ridge least squares with their slopes held
    (compiled if possible): an R-unknown fit instead of :func:`fit_linear`'s R (n + 1), the
    online identifier's screen of its children. Same model, ridge and cost as
    :func:`fit_linear`; see :func:`fit_outputs_given_slopes_reference` (the oracle)."""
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
    return fit_outputs_given_slopes_jit(C, W, X, t, wts, y0, A, lam)
