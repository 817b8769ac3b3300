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


def fit_linear_reference(centers, widths, prior_outputs, prior_slopes, X, t, ridge, weights=None):
    """Dense reference for first-order consequents.

    Features of sample s: for every rule L, ``phi_L(s) * [1, x_s - c_L]`` (n + 1 of them), so the
    model is ``sum_L phi_L (y_L + a_L . (x - c_L))``; ridge pulls (y, a) toward the priors.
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
    lam = ridge * N / K + 1e-12
    gram = np.einsum("pnk,pnj->pkj", feats, feats)
    gram[:, np.arange(K), np.arange(K)] += lam
    rhs = np.einsum("pnk,n->pk", feats, t) + lam * prior
    theta = np.linalg.solve(gram, rhs[..., None])[..., 0]
    pred = np.einsum("pnk,pk->pn", feats, theta)
    cost = np.sum((pred - t[None, :]) ** 2, axis=1) / N
    theta = theta.reshape(P, R, n + 1)
    return theta[..., 0], theta[..., 1:], cost, unfired.sum(axis=1)


# The compiled first-order fit. With z_s = [1, x_s - xbar] (inputs centered on their mean) and
# e_L = [0, c_L - xbar], rule L's features are phi_L(s) (z_s - e_L), so the Gram block of rules
# (L, M) is T_L S_LM T_M' with T_L = I - e_L [1, 0, ..., 0] and
#
#     S_LM = sum_s w_s phi_L(s) phi_M(s) z_s z_s'   ((n + 1) x (n + 1), symmetric).
#
# S needs only the R (R + 1) / 2 products phi_L phi_M against the (n + 1)(n + 2) / 2 monomials
# w_s z_sa z_sb, which are the same for every chromosome: one small matrix product per chromosome
# (BLAS, in cache) instead of the dense K x K Gram of K = R (n + 1) features (2.3 times fewer
# multiply-adds for n = 4, and no (P, N, K) feature array). The assembly, the Cholesky
# factorization and the triangular solves then run on blocks of LANES chromosomes with the
# chromosome as the innermost (vectorized) index, which small K x K systems otherwise waste.
# A chromosome whose factorization meets a pivot that is not positive (a Gram matrix singular to
# rounding) is solved again by least squares. The residual is computed from the features, not
# expanded, so small costs keep their relative accuracy.

#: Chromosomes factorized together, the vectorized index of the batched Cholesky.
LANES = 16


if HAVE_NUMBA:

    @numba.njit(cache=True)
    def _firing_lanes(C, W, XT, p0, pb, phi, tot):
        """phi[q] (R, N): normalized firing of chromosome p0 + q (q < pb); returns unfired counts."""
        _, R, n = C.shape
        N = XT.shape[1]
        unf = np.zeros(pb, dtype=np.int64)
        for q in range(pb):
            p = p0 + q
            for r in range(R):
                c = C[p, r, 0]
                h = 2.0 / W[p, r, 0]
                for s in range(N):
                    phi[q, r, s] = max(1.0 - abs(XT[0, s] - c) * h, 0.0)
                for i in range(1, n):
                    c = C[p, r, i]
                    h = 2.0 / W[p, r, i]
                    for s in range(N):
                        phi[q, r, s] *= max(1.0 - abs(XT[i, s] - c) * h, 0.0)
            for s in range(N):
                tot[s] = phi[q, 0, s]
            for r in range(1, R):
                for s in range(N):
                    tot[s] += phi[q, r, s]
            for s in range(N):
                if tot[s] == 0.0:  # no rule fires: all the weight on the nearest rule
                    unf[q] += 1
                    best = 0
                    best_d = np.inf
                    for r in range(R):
                        dmax = 0.0
                        for i in range(n):
                            d = abs(XT[i, s] - C[p, r, i]) * (2.0 / W[p, r, i])
                            if d > dmax:
                                dmax = d
                        if dmax < best_d:
                            best_d = dmax
                            best = r
                    phi[q, best, s] = 1.0
                tot[s] = 1.0 / tot[s] if tot[s] != 0.0 else 1.0
            for r in range(R):
                for s in range(N):
                    phi[q, r, s] *= tot[s]
        return unf

    @numba.njit(cache=True)
    def _assemble(Sb, Rb, E, qidx, prior, p0, pb, lam, G, rhs):
        """Gram matrices (upper triangle) and right-hand sides of lanes q < pb, lane innermost."""
        R, m, _ = E.shape
        K = R * m
        k = 0
        for a in range(R):
            for b in range(a, R):
                for u in range(m):
                    ju0 = qidx[u, 0]
                    row = a * m + u
                    for v in range(u if a == b else 0, m):
                        juv = qidx[u, v]
                        j0v = qidx[0, v]
                        col = b * m + v
                        for q in range(pb):
                            eu = E[a, u, q]
                            ev = E[b, v, q]
                            G[row, col, q] = (
                                Sb[k, juv, q]
                                - Sb[k, ju0, q] * ev
                                - eu * Sb[k, j0v, q]
                                + Sb[k, 0, q] * eu * ev
                            )
                k += 1
            for u in range(m):
                for q in range(pb):
                    rhs[a * m + u, q] = (
                        Rb[a, u, q] - E[a, u, q] * Rb[a, 0, q] + lam * prior[p0 + q, a * m + u]
                    )
        for j in range(K):
            for q in range(pb):
                G[j, j, q] += lam

    @numba.njit(cache=True)
    def _cholesky_solve_lanes(G, rhs, pb, bad):
        """Solve G x = rhs per lane by Cholesky G = U'U (upper, in place); x overwrites rhs.

        ``bad[q]`` is set where a pivot is not positive (or not finite); that lane's result is
        then meaningless and the caller solves it again.
        """
        K = G.shape[0]
        inv = np.empty(pb)
        for q in range(pb):
            bad[q] = False
        for j in range(K):
            for q in range(pb):
                d = G[j, j, q]
                if not (d > 0.0 and d < np.inf):
                    bad[q] = True
                    d = 1.0
                inv[q] = 1.0 / np.sqrt(d)
                G[j, j, q] = inv[q]  # the diagonal holds 1 / U[j, j]
            for v in range(j + 1, K):
                for q in range(pb):
                    G[j, v, q] *= inv[q]
            for i in range(j + 1, K):
                for v in range(i, K):
                    for q in range(pb):
                        G[i, v, q] -= G[j, i, q] * G[j, v, q]
        for j in range(K):  # U' y = rhs
            for q in range(pb):
                rhs[j, q] *= G[j, j, q]
            for v in range(j + 1, K):
                for q in range(pb):
                    rhs[v, q] -= rhs[j, q] * G[j, v, q]
        for j in range(K - 1, -1, -1):  # U x = y
            for v in range(j + 1, K):
                for q in range(pb):
                    rhs[j, q] -= G[j, v, q] * rhs[v, q]
            for q in range(pb):
                rhs[j, q] *= G[j, j, q]

    @numba.njit(cache=True)
    def _lstsq_lane(Sb, Rb, E, qidx, prior, p0, q, lam):
        """Lane q's system solved by least squares (the rare fallback of the Cholesky path)."""
        R, m, _ = E.shape
        K = R * m
        G = np.empty((K, K, 1))
        rhs = np.empty((K, 1))
        _assemble(
            Sb[:, :, q : q + 1], Rb[:, :, q : q + 1], E[:, :, q : q + 1], qidx, prior, p0 + q, 1, lam, G, rhs
        )
        A = np.empty((K, K))
        b = np.empty(K)
        for i in range(K):
            b[i] = rhs[i, 0]
            for j in range(i, K):
                A[i, j] = G[i, j, 0]
                A[j, i] = G[i, j, 0]
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(b))):
            return np.full(K, np.nan)
        return np.linalg.lstsq(A, b, rcond=-1.0)[0]

    @numba.njit(cache=True)
    def _fit_linear_jit(C, W, XT, Q, ZT, qidx, xbar, prior, lam, t, wts, neff):
        P, R, n = C.shape
        N = XT.shape[1]
        m = n + 1
        K = R * m
        npairs = R * (R + 1) // 2
        nq = Q.shape[1]
        theta = np.empty((P, K))
        cost = np.empty(P)
        unf = np.empty(P, dtype=np.int64)
        L = min(LANES, P)
        phi = np.empty((L, R, N))
        tot = np.empty(N)
        A = np.empty((npairs, N))
        Sb = np.empty((npairs, nq, L))
        Rb = np.empty((R, m, L))
        E = np.zeros((R, m, L))
        G = np.empty((K, K, L))
        rhs = np.empty((K, L))
        bad = np.empty(L, dtype=np.bool_)
        pred = np.empty(N)
        acc = np.empty(N)
        for p0 in range(0, P, L):
            pb = min(L, P - p0)
            unf[p0 : p0 + pb] = _firing_lanes(C, W, XT, p0, pb, phi, tot)
            for q in range(pb):
                k = 0
                for a in range(R):
                    for b in range(a, R):
                        for s in range(N):
                            A[k, s] = phi[q, a, s] * phi[q, b, s]
                        k += 1
                S = np.dot(A, Q)  # (npairs, nq): BLAS
                Rr = np.dot(phi[q], ZT)  # (R, m)
                for k in range(npairs):
                    for j in range(nq):
                        Sb[k, j, q] = S[k, j]
                for a in range(R):
                    for u in range(m):
                        Rb[a, u, q] = Rr[a, u]
                    for i in range(n):
                        E[a, 1 + i, q] = C[p0 + q, a, i] - xbar[i]
            _assemble(Sb, Rb, E, qidx, prior, p0, pb, lam, G, rhs)
            _cholesky_solve_lanes(G, rhs, pb, bad)
            for q in range(pb):
                p = p0 + q
                if bad[q]:
                    theta[p] = _lstsq_lane(Sb, Rb, E, qidx, prior, p0, q, lam)
                else:
                    for j in range(K):
                        theta[p, j] = rhs[j, q]
                for s in range(N):
                    pred[s] = 0.0
                for a in range(R):
                    y = theta[p, a * m]
                    for s in range(N):
                        acc[s] = y
                    for i in range(n):
                        ai = theta[p, a * m + 1 + i]
                        ci = C[p, a, i]
                        for s in range(N):
                            acc[s] += ai * (XT[i, s] - ci)
                    for s in range(N):
                        pred[s] += phi[q, a, s] * acc[s]
                sse = 0.0
                for s in range(N):
                    e = pred[s] - t[s]
                    sse += wts[s] * (e * e)
                cost[p] = sse / neff
        return theta, cost, unf


def fit_linear(centers, widths, prior_outputs, prior_slopes, X, t, ridge, weights=None):
    """First-order consequents by ridge least squares for every chromosome (compiled if possible).

    ``weights`` (N,), optional: per-row weights of the squared errors (the cost is then the
    weighted mean); None weighs every row 1.

    Returns (outputs (P, R), slopes (P, R, n), cost (P,), unfired (P,) int); see
    :func:`fit_linear_reference` (the oracle, and the path without numba) for the model. The
    compiled path (see the comment above) solves the same normal equations; it agrees with the
    reference to rounding (about 1e-13 relative on the online identifier's data).
    """
    C = np.ascontiguousarray(centers, dtype=np.float64)
    W = np.ascontiguousarray(widths, dtype=np.float64)
    X = np.ascontiguousarray(X, dtype=np.float64)
    t = np.ascontiguousarray(t, dtype=np.float64)
    y0 = np.asarray(prior_outputs, dtype=np.float64)
    a0 = np.asarray(prior_slopes, dtype=np.float64)
    if not HAVE_NUMBA:
        return fit_linear_reference(C, W, y0, a0, X, t, ridge, weights)
    P, R, n = C.shape
    N = X.shape[0]
    m = n + 1
    K = R * m
    if weights is None:
        wts = np.ones(N)
        neff = float(N)
    else:
        wts = np.ascontiguousarray(weights, dtype=np.float64)
        neff = float(wts.sum())
    XT = np.ascontiguousarray(X.T)
    xbar = XT.mean(axis=1)
    Z = np.empty((N, m))
    Z[:, 0] = 1.0
    np.subtract(X, xbar, out=Z[:, 1:])
    iu, ju = np.triu_indices(m)
    nq = iu.size
    qidx = np.empty((m, m), dtype=np.int64)
    qidx[iu, ju] = np.arange(nq)
    qidx[ju, iu] = np.arange(nq)
    Q = np.zeros((N, -(-nq // 8) * 8))  # columns padded to a multiple of 8 (faster BLAS)
    np.multiply(Z[:, iu] * Z[:, ju], wts[:, None], out=Q[:, :nq])
    ZT = Z * (wts * t)[:, None]
    prior = np.empty((P, R, m))
    prior[..., 0] = y0
    prior[..., 1:] = a0
    lam = ridge * neff / K + 1e-12
    theta, cost, unfired = _fit_linear_jit(
        C, W, XT, Q, ZT, qidx, xbar, prior.reshape(P, K), lam, t, wts, neff
    )
    theta = theta.reshape(P, R, m)
    return theta[..., 0], theta[..., 1:], cost, unfired
