"""Hybrid least-squares step: output centers of every chromosome by ridge least squares.

For fixed centers and widths the center-average output is linear in the output centers y:
``f(x) = sum_L phi_L(x) y_L`` with ``phi`` the normalized firing (rows sum to one; a sample where
no rule fires puts all its weight on the nearest rule, as the fuzzy fallback does). So

    y* = argmin ||Phi y - t||^2 + lam ||y - y_prior||^2 = (Phi'Phi + lam I)^-1 (Phi't + lam y_prior).

The compiled kernel exploits that few rules fire for a sample: it stores each sample's nonzero
firings and accumulates the Gram matrix from them only (cost N k^2 instead of N R^2 for k rules
firing). :func:`fit_outputs_reference` is the dense NumPy version beside it, the test oracle and
the fallback without numba.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "normalized_firing",
    "fit_outputs_reference",
    "fit_outputs",
    "fit_linear_reference",
    "fit_linear",
    "HAVE_NUMBA",
]

from ._kernels import HAVE_NUMBA  # one switch for every compiled path (GENFUZZY_DISABLE_JIT)

if HAVE_NUMBA:
    import numba


def normalized_firing(centers: np.ndarray, widths: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Dense normalized firing (P, N, R) with the nearest-rule fallback, plain NumPy.

    Parameters
    ----------
    centers, widths : (P, R, n) ndarray
    X : (N, n) ndarray
    """
    d = np.abs(X[None, None, :, :] - centers[:, :, None, :]) * (2.0 / widths[:, :, None, :])  # (P,R,N,n)
    mu = np.maximum(0.0, 1.0 - d)
    fire = np.prod(mu, axis=-1)  # (P, R, N)
    total = fire.sum(axis=1)  # (P, N)
    phi = np.zeros_like(fire)
    ok = total > 0
    np.divide(fire, total[:, None, :], out=phi, where=ok[:, None, :])
    nearest = np.argmin(d.max(axis=-1), axis=1)  # (P, N), ties -> lowest index
    p_idx, n_idx = np.nonzero(~ok)
    phi[p_idx, nearest[p_idx, n_idx], n_idx] = 1.0
    return np.transpose(phi, (0, 2, 1)), (~ok)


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


if HAVE_NUMBA:

    @numba.njit(cache=True)
    def _fit_one(c, w, prior, X, t, lam, idx, val, cnt, gram, rhs):
        R, n = c.shape
        N = X.shape[0]
        inv = np.empty((R, n))
        for r in range(R):
            for i in range(n):
                inv[r, i] = 2.0 / w[r, i]
        unfired = 0
        for s in range(N):
            k = 0
            total = 0.0
            for r in range(R):
                f = 1.0
                for i in range(n):
                    m = 1.0 - abs(X[s, i] - c[r, i]) * inv[r, i]
                    if m <= 0.0:
                        f = 0.0
                        break
                    f *= m
                if f > 0.0:
                    idx[s, k] = r
                    val[s, k] = f
                    k += 1
                    total += f
            if k == 0:
                unfired += 1
                best = 0
                best_d = np.inf
                for r in range(R):
                    dmax = 0.0
                    for i in range(n):
                        d = abs(X[s, i] - c[r, i]) * inv[r, i]
                        if d > dmax:
                            dmax = d
                    if dmax < best_d:
                        best_d = dmax
                        best = r
                idx[s, 0] = best
                val[s, 0] = 1.0
                k = 1
            else:
                for j in range(k):
                    val[s, j] /= total
            cnt[s] = k
        for a in range(R):
            rhs[a] = lam * prior[a]
            for b in range(R):
                gram[a, b] = 0.0
            gram[a, a] = lam
        for s in range(N):
            k = cnt[s]
            ts = t[s]
            for j in range(k):
                a = idx[s, j]
                va = val[s, j]
                rhs[a] += va * ts
                for q in range(k):
                    gram[a, idx[s, q]] += va * val[s, q]
        y = np.linalg.solve(gram, rhs)
        sse = 0.0
        for s in range(N):
            pred = 0.0
            for j in range(cnt[s]):
                pred += val[s, j] * y[idx[s, j]]
            e = pred - t[s]
            sse += e * e
        return y, sse / N, unfired

    @numba.njit(cache=True)
    def _fit_all(C, W, Y0, X, t, lam):
        P, R, n = C.shape
        N = X.shape[0]
        idx = np.empty((N, R), dtype=np.int64)
        val = np.empty((N, R))
        cnt = np.empty(N, dtype=np.int64)
        gram = np.empty((R, R))
        rhs = np.empty(R)
        Y = np.empty((P, R))
        cost = np.empty(P)
        unf = np.empty(P, dtype=np.int64)
        for p in range(P):
            y, cst, u = _fit_one(C[p], W[p], Y0[p], X, t, lam, idx, val, cnt, gram, rhs)
            Y[p] = y
            cost[p] = cst
            unf[p] = u
        return Y, cost, unf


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
        return _fit_all(C, W, Y0, X, t, lam)
    return fit_outputs_reference(C, W, Y0, X, t, ridge)


# ------------------------------------------------------------------------------------------------
# First-order (linear) consequents: rule L outputs y_L + a_L . (x - c_L)
# ------------------------------------------------------------------------------------------------


def fit_linear_reference(centers, widths, prior_outputs, prior_slopes, X, t, ridge):
    """Dense reference for first-order consequents.

    Features of sample s: for every rule L, ``phi_L(s) * [1, x_s - c_L]`` (n + 1 of them), so the
    model is ``sum_L phi_L (y_L + a_L . (x - c_L))``; ridge pulls (y, a) toward the priors.

    Returns (outputs (P, R), slopes (P, R, n), cost (P,), unfired (P,) int).
    """
    phi, unfired = normalized_firing(centers, widths, X)  # (P, N, R)
    P, N, R = phi.shape
    n = X.shape[1]
    dx = X[None, :, None, :] - centers[:, None, :, :]  # (P, N, R, n)
    feats = np.concatenate([phi[..., None], phi[..., None] * dx], axis=-1).reshape(P, N, R * (n + 1))
    prior = np.concatenate([prior_outputs[..., None], prior_slopes], axis=-1).reshape(P, R * (n + 1))
    K = R * (n + 1)
    lam = ridge * N / K + 1e-12
    gram = np.einsum("pnk,pnj->pkj", feats, feats)
    gram[:, np.arange(K), np.arange(K)] += lam
    rhs = np.einsum("pnk,n->pk", feats, t) + lam * prior
    theta = np.linalg.solve(gram, rhs[..., None])[..., 0]
    pred = np.einsum("pnk,pk->pn", feats, theta)
    cost = np.mean((pred - t[None, :]) ** 2, axis=1)
    theta = theta.reshape(P, R, n + 1)
    return theta[..., 0], theta[..., 1:], cost, unfired.sum(axis=1)


if HAVE_NUMBA:

    @numba.njit(cache=True)
    def _linear_features(C, W, X):
        """Dense first-order features (P, N, R (n + 1)) and unfired counts, firing with early exit."""
        P, R, n = C.shape
        N = X.shape[0]
        m = n + 1
        F = np.zeros((P, N, R * m))
        unf = np.zeros(P, dtype=np.int64)
        fire = np.empty(R)
        for p in range(P):
            inv = np.empty((R, n))
            for r in range(R):
                for i in range(n):
                    inv[r, i] = 2.0 / W[p, r, i]
            for s in range(N):
                total = 0.0
                for r in range(R):
                    f = 1.0
                    for i in range(n):
                        mu = 1.0 - abs(X[s, i] - C[p, r, i]) * inv[r, i]
                        if mu <= 0.0:
                            f = 0.0
                            break
                        f *= mu
                    fire[r] = f
                    total += f
                if total == 0.0:
                    unf[p] += 1
                    best = 0
                    best_d = np.inf
                    for r in range(R):
                        dmax = 0.0
                        for i in range(n):
                            d = abs(X[s, i] - C[p, r, i]) * inv[r, i]
                            if d > dmax:
                                dmax = d
                        if dmax < best_d:
                            best_d = dmax
                            best = r
                        fire[r] = 0.0
                    fire[best] = 1.0
                    total = 1.0
                for r in range(R):
                    v = fire[r] / total
                    if v > 0.0:
                        F[p, s, r * m] = v
                        for i in range(n):
                            F[p, s, r * m + 1 + i] = v * (X[s, i] - C[p, r, i])
        return F, unf


def fit_linear(centers, widths, prior_outputs, prior_slopes, X, t, ridge, weights=None):
    """First-order consequents by ridge least squares for every chromosome (compiled if possible).

    ``weights`` (N,), optional: per-row weights of the squared errors (the cost is then the
    weighted mean); None weighs every row 1.

    The sparse firing is turned into dense features by a compiled kernel; the Gram matrices and
    solves go to BLAS/LAPACK through batched NumPy calls. Returns (outputs (P, R), slopes
    (P, R, n), cost (P,), unfired (P,) int); see :func:`fit_linear_reference` for the model.
    """
    C = np.ascontiguousarray(centers, dtype=np.float64)
    W = np.ascontiguousarray(widths, dtype=np.float64)
    X = np.ascontiguousarray(X, dtype=np.float64)
    t = np.ascontiguousarray(t, dtype=np.float64)
    if not HAVE_NUMBA and weights is None:
        return fit_linear_reference(C, W, prior_outputs, prior_slopes, X, t, ridge)
    P, R, n = C.shape
    N = X.shape[0]
    K = R * (n + 1)
    if HAVE_NUMBA:
        F, unfired = _linear_features(C, W, X)
    else:
        phi, mask = normalized_firing(C, W, X)
        dx = X[None, :, None, :] - C[:, None, :, :]
        F = np.concatenate([phi[..., None], phi[..., None] * dx], axis=-1).reshape(P, N, K)
        unfired = mask.sum(axis=1)
    if weights is not None:
        wts = np.asarray(weights, dtype=np.float64)
        root = np.sqrt(wts)
        F = F * root[None, :, None]
        t = t * root
        N = float(wts.sum())
    prior = np.concatenate(
        [np.asarray(prior_outputs, dtype=np.float64)[..., None], np.asarray(prior_slopes, dtype=np.float64)],
        axis=-1,
    ).reshape(P, K)
    lam = ridge * N / K + 1e-12
    Ft = np.transpose(F, (0, 2, 1))
    gram = Ft @ F
    gram[:, np.arange(K), np.arange(K)] += lam
    rhs = Ft @ t + lam * prior
    theta = np.linalg.solve(gram, rhs[..., None])[..., 0]
    resid = F @ theta[..., None]
    cost = np.sum((resid[..., 0] - t[None, :]) ** 2, axis=1) / N
    theta = theta.reshape(P, R, n + 1)
    return theta[..., 0], theta[..., 1:], cost, unfired
