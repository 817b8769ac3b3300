"""Hybrid least-squares step: output centers of every chromosome by ridge least squares.

For fixed centers and widths the center-average output is linear in the output centers y:
``f(x) = sum_L phi_L(x) y_L`` with ``phi`` the normalized firing (rows sum to one; a sample where
no rule fires puts all its weight on the nearest rule, as the fuzzy fallback does). So

    y* = argmin ||Phi y - t||^2 + lam ||y - y_prior||^2 = (Phi'Phi + lam I)^-1 (Phi't + lam y_prior).

The compiled kernel exploits that few rules fire for a sample: it stores each sample's nonzero
firings and accumulates the Gram matrix from them only (cost N k^2 instead of N R^2 for k rules
firing). :func:`fit_outputs_reference` is the dense NumPy version beside it, the test oracle and
the fallback without numba.

First-order consequents (:func:`fit_linear`, features ``phi_L [1, x - c_L]``) are solved from rule
pair products against shared monomials of the inputs and a batched Cholesky factorization (see
the comment above its kernel); :func:`fit_linear_reference` is their dense oracle.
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

from ._kernels import (  # one switch for every compiled path (GENFUZZY_DISABLE_JIT)
    HAVE_NUMBA,
    _empty_aligned,
    nearest_rule,
)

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
                best = nearest_rule(X[s], c, inv)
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


# The compiled first-order fit. With z_s = [1, x_s - xbar] (inputs centered on their mean) and
# e_L = [0, c_L - xbar], rule L's features are phi_L(s) (z_s - e_L), so the Gram block of rules
# (L, M) is T_L S_LM T_M' with T_L = I - e_L [1, 0, ..., 0] and
#
#     S_LM = sum_s w_s phi_L(s) phi_M(s) z_s z_s'   ((n + 1) x (n + 1), symmetric).
#
# S needs only the R (R + 1) / 2 products phi_L phi_M against the (n + 1)(n + 2) / 2 monomials
# w_s z_sa z_sb, which are the same for every chromosome: one small matrix product per chromosome
# (BLAS, its operands in cache) instead of the dense K x K Gram of K = R (n + 1) features (for
# R = 10, n = 4: 55 x 16 x N multiply-adds against 50 x 50 x N, and no (P, N, K) feature array).
# The assembly, the Cholesky factorization (right-looking, panels of four rows) and the
# triangular solves then run on blocks of chromosomes with the chromosome as the innermost,
# vectorized index, which small K x K systems otherwise waste on loop overhead. A chromosome
# whose factorization meets a pivot that is not positive (a Gram matrix singular to rounding) is
# solved again by LU with partial pivoting. The prediction for the cost is z . (sum_L phi_L theta'_L) with
# theta'_L the consequent in z coordinates, not the expanded quadratic form, so small costs keep
# their relative accuracy. Centering on xbar keeps the cancellation in T_L S T_M' small.
#
# Measured (CPU ms of one call, P = 40 children of the online identifier, R = 10, n = 4,
# N = 400, on the shared 2-core Xeon while other jobs ran; ratios are what carries over):
#   dense features, batched BLAS Gram, batched np.linalg.solve (the previous version)  4.4
#   pairs x monomials as one (P * 55, N) x (N, 16) product: bound by memory traffic    3.3
#   the same product per chromosome, in cache; scalar Cholesky per chromosome          2.5
#   batched Cholesky, lane loops of constant trip count (not vectorized: the
#   compiler cannot rule out aliasing after unrolling)                                 2.0
#   runtime lane count and unsigned offsets (vectorized), panels of four, BLAS
#   residual, four inputs per firing pass                                              1.4
# Of the last, the 40 small BLAS products are about 45 %: the floor of this formulation.
#
# Measured again on the online call itself (P = 50: the 10 survivors re-evaluated and the 40
# children of one sample; 40 windows captured from a 40 s online run, old and new alternating,
# 400 calls each, median of three runs; load average 1.7-3 on the 2 shared cores):
#   the version above (LANES 24: 3 x 20 lanes, 10 of them padding)                     1.64
#   LANES 28 (2 x 28 lanes); firing, pair products and BLAS one chromosome at a time;
#   the firing's 1 - |x - c| h as one FMA                                              1.54
# Its parts, timed alone for the 50 chromosomes: pair products A 0.20, A Q 0.48-0.57, phi Z 0.09,
# firing 0.20, assembly 0.05, Cholesky 0.24, prediction about 0.1 ms. Measured and left:
# - the firing on the online window is dense (1.4 % of the (rule, sample) entries are zero, no
#   rule pair is zero over the whole window, 9.9 of the 10 rules fire per sample): skipping zero
#   pairs or zero rules would save nothing there;
# - A Q is at the BLAS floor (9.5-11.5 us for 55 x 400 x 16; 15 columns 15.3 us, 24 columns
#   19.9, A Q in chunks of 100-200 samples 60 % slower, two chromosomes per call no faster);
# - Cholesky variants: two rows or two columns per trailing-update pass (slower or equal), one
#   lane at a time vectorized along the rows (13 against 5 us per lane), FMA contraction (equal);
# - survivors updated incrementally (the window slid by one row): at most the 10 survivors' A Q,
#   about 0.17 ms, and the running sums drift (and the centering xbar moves every sample).

#: Most chromosomes factorized together (the vectorized index of the batched Cholesky); the
#: population is cut into equal blocks of at most LANES, rounded up to a multiple of 4
#: (50 -> 2 x 28, 40 -> 2 x 20, 10 -> 1 x 12). The online call (P = 50: 10 survivors and 40
#: children) took 3 x 20 lanes with LANES = 24, 10 of them padding; 2 x 28 is 4 % faster over the
#: whole call (1.64 against 1.71 ms, old and new alternating on the same captured windows). The
#: blocking does not change a result: every lane runs the same operations.
LANES = 28


if HAVE_NUMBA:
    _U = numba.uint64  # unsigned offsets: no wraparound test on the index, the loops vectorize

    @numba.njit(cache=True, fastmath={"contract"})
    def _firing_lanes(C, W, XT, XP, p0, pb, phi, tot):
        """phi[q] (R, N): normalized firing of chromosome p0 + q (q < pb); returns unfired counts.

        ``XP`` is ``XT`` (n, N) padded with zero rows to a multiple of four inputs; the padded
        inputs get c = 0, h = 0, so their membership is exactly 1. Four inputs per pass over the
        samples (the product in input order, as the reference), the firing sum in the same pass.
        ``1 - |x - c| h`` as one fused multiply-add (fastmath "contract" only; no reassociation):
        12 % faster (0.197 against 0.225 ms for 50 chromosomes on the online window), memberships
        within one rounding of the reference's.
        """
        _, R, n = C.shape
        N = XT.shape[1]
        n4 = XP.shape[0]
        unf = np.zeros(pb, dtype=np.int64)
        cs = np.zeros(n4)
        hs = np.zeros(n4)
        for q in range(pb):
            p = p0 + q
            for s in range(N):
                tot[s] = 0.0
            for r in range(R):
                for i in range(n):
                    cs[i] = C[p, r, i]
                    hs[i] = 2.0 / W[p, r, i]
                c0, c1, c2, c3 = cs[0], cs[1], cs[2], cs[3]
                h0, h1, h2, h3 = hs[0], hs[1], hs[2], hs[3]
                x0, x1, x2, x3 = XP[0], XP[1], XP[2], XP[3]
                f = phi[q, r]
                if n4 == 4:
                    for s in range(N):
                        v = (
                            (max(1.0 - abs(x0[s] - c0) * h0, 0.0) * max(1.0 - abs(x1[s] - c1) * h1, 0.0))
                            * max(1.0 - abs(x2[s] - c2) * h2, 0.0)
                        ) * max(1.0 - abs(x3[s] - c3) * h3, 0.0)
                        f[s] = v
                        tot[s] += v
                else:
                    for s in range(N):
                        f[s] = (
                            (max(1.0 - abs(x0[s] - c0) * h0, 0.0) * max(1.0 - abs(x1[s] - c1) * h1, 0.0))
                            * max(1.0 - abs(x2[s] - c2) * h2, 0.0)
                        ) * max(1.0 - abs(x3[s] - c3) * h3, 0.0)
                    for i0 in range(4, n4, 4):
                        c0, c1, c2, c3 = cs[i0], cs[i0 + 1], cs[i0 + 2], cs[i0 + 3]
                        h0, h1, h2, h3 = hs[i0], hs[i0 + 1], hs[i0 + 2], hs[i0 + 3]
                        x0, x1, x2, x3 = XP[i0], XP[i0 + 1], XP[i0 + 2], XP[i0 + 3]
                        for s in range(N):
                            f[s] = (
                                (
                                    (f[s] * max(1.0 - abs(x0[s] - c0) * h0, 0.0))
                                    * max(1.0 - abs(x1[s] - c1) * h1, 0.0)
                                )
                                * max(1.0 - abs(x2[s] - c2) * h2, 0.0)
                            ) * max(1.0 - abs(x3[s] - c3) * h3, 0.0)
                    for s in range(N):
                        tot[s] += f[s]
            for s in range(N):
                if tot[s] == 0.0:  # no rule fires: all the weight on the nearest rule
                    unf[q] += 1
                    phi[q, nearest_rule(XT[:, s], C[p], 2.0 / W[p]), s] = 1.0
                tot[s] = 1.0 / tot[s] if tot[s] != 0.0 else 1.0
            for r in range(R):
                f = phi[q, r]
                for s in range(N):
                    f[s] *= tot[s]
        return unf

    @numba.njit(cache=True, error_model="numpy")
    def _assemble(Sb, Rb, E, qidx, Pb, lam, G, rhs):
        """Gram matrices (upper triangle) and right-hand sides of all lanes, lane innermost.

        Flat views with unsigned offsets, as in :func:`_cholesky_solve_lanes`.
        """
        R = _U(E.shape[0])
        m = _U(E.shape[1])
        L = _U(E.shape[2])
        nq = _U(Sb.shape[1])
        K = R * m
        sb = Sb.reshape(Sb.size)
        rb = Rb.reshape(Rb.size)
        e = E.reshape(E.size)
        pb = Pb.reshape(Pb.size)
        g = G.reshape(G.size)
        r = rhs.reshape(rhs.size)
        k = _U(0)
        for a in range(R):
            for b in range(a, R):
                ok = k * nq * L
                for u in range(m):
                    o_u0 = ok + _U(qidx[u, 0]) * L
                    o_eu = (a * m + u) * L
                    row = a * m + u
                    for v in range(u if a == b else _U(0), m):
                        o_uv = ok + _U(qidx[u, v]) * L
                        o_0v = ok + _U(qidx[0, v]) * L
                        o_ev = (b * m + v) * L
                        o_g = (row * K + b * m + v) * L
                        for q in range(L):
                            eu = e[o_eu + q]
                            ev = e[o_ev + q]
                            g[o_g + q] = (
                                sb[o_uv + q] - sb[o_u0 + q] * ev - eu * sb[o_0v + q] + sb[ok + q] * eu * ev
                            )
                k += _U(1)
            o_a0 = a * m * L
            for u in range(m):
                o = (a * m + u) * L
                for q in range(L):
                    r[o + q] = rb[o + q] - e[o + q] * rb[o_a0 + q] + lam[u] * pb[o + q]
        for j in range(K):
            o = (j * K + j) * L
            lj = lam[j % m]
            for q in range(L):
                g[o + q] += lj

    @numba.njit(cache=True, error_model="numpy")
    def _cholesky_solve_lanes(G, rhs, bad):
        """Solve G x = rhs in every lane by Cholesky G = U'U (upper, in place); x overwrites rhs.

        ``G`` (K, K, L) and ``rhs`` (K, L) are walked as flat vectors with unsigned
        offsets (no negative-index wraparound, so the lane loops vectorize). Right-looking, in
        panels of four rows: a panel is factorized on its own, then the trailing matrix gets the
        four rank-one updates in one pass. ``bad[q]`` is set where a pivot is not positive (or
        not finite); that lane's result is then meaningless and the caller solves it again.
        """
        K = _U(G.shape[0])
        L = _U(G.shape[2])
        g = G.reshape(G.size)
        r = rhs.reshape(rhs.size)
        B = _U(4)
        inv = np.empty(L)
        panel = np.zeros((B, K * L))  # rows jb..jb+3 of U, zero where past K
        a = np.empty((B, L))
        for q in range(L):
            bad[q] = False
        for jb in range(_U(0), K, B):
            je = min(jb + B, K)
            for j in range(jb, je):
                dj = (j * K + j) * L
                for q in range(L):
                    d = g[dj + q]
                    ok = d > 0.0 and d < np.inf
                    bad[q] |= not ok
                    inv[q] = 1.0 / np.sqrt(d if ok else 1.0)
                    g[dj + q] = inv[q]  # the diagonal holds 1 / U[j, j]
                pj = panel[j - jb]
                for v in range(j + _U(1), K):
                    o = (j * K + v) * L
                    for q in range(L):
                        x = g[o + q] * inv[q]
                        g[o + q] = x
                        pj[v * L + q] = x
                for i in range(j + _U(1), je):
                    ui = i * L
                    for v in range(i, K):
                        o = (i * K + v) * L
                        uv = v * L
                        for q in range(L):
                            g[o + q] -= pj[ui + q] * pj[uv + q]
            for k in range(je - jb, B):
                for v in range(K * L):
                    panel[k, v] = 0.0
            p0 = panel[0]
            p1 = panel[1]
            p2 = panel[2]
            p3 = panel[3]
            for i in range(je, K):
                ui = i * L
                for q in range(L):
                    a[0, q] = p0[ui + q]
                    a[1, q] = p1[ui + q]
                    a[2, q] = p2[ui + q]
                    a[3, q] = p3[ui + q]
                a0 = a[0]
                a1 = a[1]
                a2 = a[2]
                a3 = a[3]
                for v in range(i, K):
                    o = (i * K + v) * L
                    uv = v * L
                    for q in range(L):
                        g[o + q] -= ((a0[q] * p0[uv + q] + a1[q] * p1[uv + q]) + a2[q] * p2[uv + q]) + a3[
                            q
                        ] * p3[uv + q]
        for j in range(K):  # U' y = rhs
            dj = (j * K + j) * L
            oj = j * L
            for q in range(L):
                r[oj + q] *= g[dj + q]
            for v in range(j + _U(1), K):
                o = (j * K + v) * L
                ov = v * L
                for q in range(L):
                    r[ov + q] -= r[oj + q] * g[o + q]
        for jj in range(K):  # U x = y
            j = K - _U(1) - jj
            oj = j * L
            for v in range(j + _U(1), K):
                o = (j * K + v) * L
                ov = v * L
                for q in range(L):
                    r[oj + q] -= g[o + q] * r[ov + q]
            dj = (j * K + j) * L
            for q in range(L):
                r[oj + q] *= g[dj + q]

    @numba.njit(cache=True)
    def _lu_lane(Sb, Rb, E, qidx, Pb, q, lam):
        """Lane q's system solved by LU with partial pivoting (the rare fallback of the Cholesky
        path; plain loops, which compile in a fraction of the time of numba's LAPACK bindings).
        NaN where the system is not finite or exactly singular."""
        R, m, L = E.shape
        npairs, nq, _ = Sb.shape
        K = R * m
        one = np.zeros((npairs, nq, L))
        one_r = np.zeros((R, m, L))
        one_e = np.zeros((R, m, L))
        one_p = np.zeros((K, L))
        for k in range(npairs):
            for j in range(nq):
                one[k, j, 0] = Sb[k, j, q]
        for a in range(R):
            for u in range(m):
                one_r[a, u, 0] = Rb[a, u, q]
                one_e[a, u, 0] = E[a, u, q]
        for k in range(K):
            one_p[k, 0] = Pb[k, q]
        G = np.empty((K, K, L))
        rhs = np.empty((K, L))
        _assemble(one, one_r, one_e, qidx, one_p, lam, G, rhs)
        A = np.empty((K, K))
        b = np.empty(K)
        x = np.empty(K)
        finite = True
        for i in range(K):
            b[i] = rhs[i, 0]
            finite &= np.isfinite(b[i])
            for j in range(i, K):
                A[i, j] = G[i, j, 0]
                A[j, i] = G[i, j, 0]
                finite &= np.isfinite(G[i, j, 0])
        for j in range(K):
            piv = j
            for i in range(j + 1, K):
                if abs(A[i, j]) > abs(A[piv, j]):
                    piv = i
            if not finite or A[piv, j] == 0.0:
                for v in range(K):
                    x[v] = np.nan
                return x
            if piv != j:
                for v in range(K):
                    tmp = A[j, v]
                    A[j, v] = A[piv, v]
                    A[piv, v] = tmp
                tmp = b[j]
                b[j] = b[piv]
                b[piv] = tmp
            for i in range(j + 1, K):
                f = A[i, j] / A[j, j]
                for v in range(j + 1, K):
                    A[i, v] -= f * A[j, v]
                b[i] -= f * b[j]
        for j in range(K - 1, -1, -1):
            acc = b[j]
            for v in range(j + 1, K):
                acc -= A[j, v] * x[v]
            x[j] = acc / A[j, j]
        return x

    @numba.njit(cache=True)
    def _fit_linear_jit(C, W, X, t, wts, y0, a0, ridge, slope_ridge):
        P, R, n = C.shape
        N = X.shape[0]
        m = n + 1
        K = R * m
        npairs = R * (R + 1) // 2
        # Shared by all chromosomes: centered inputs z = [1, x - xbar], the weighted monomials
        # w z_u z_v (u <= v, columns padded to a multiple of 8 for BLAS) and w t z.
        neff = 0.0
        for s in range(N):
            neff += wts[s]
        XT = np.empty((n, N))
        xbar = np.zeros(n)
        for s in range(N):
            for i in range(n):
                XT[i, s] = X[s, i]
                xbar[i] += X[s, i]
        for i in range(n):
            xbar[i] /= N
        Z = np.empty((N, m))
        for s in range(N):
            Z[s, 0] = 1.0
            for i in range(n):
                Z[s, 1 + i] = X[s, i] - xbar[i]
        nq0 = m * (m + 1) // 2
        nq = -(-nq0 // 8) * 8
        qidx = np.empty((m, m), dtype=np.int64)
        j = 0
        for u in range(m):
            for v in range(u, m):
                qidx[u, v] = j
                qidx[v, u] = j
                j += 1
        Q = _empty_aligned(N * nq).reshape((N, nq))
        Q.fill(0.0)
        ZT = np.empty((N, m))
        for s in range(N):
            for u in range(m):
                for v in range(u, m):
                    Q[s, qidx[u, v]] = Z[s, u] * Z[s, v] * wts[s]
                ZT[s, u] = Z[s, u] * (wts[s] * t[s])
        # the ridge of each of a rule's m unknowns: its output center, then its n slopes
        lam = np.empty(m)
        lam[0] = ridge * neff / K + 1e-12
        for u in range(1, m):
            lam[u] = ridge * neff / K * slope_ridge + 1e-12
        theta = np.empty((P, K))
        cost = np.empty(P)
        unf = np.empty(P, dtype=np.int64)
        n_blocks = -(-P // LANES)
        L = -(-P // n_blocks)
        L = -(-L // 4) * 4  # whole 256-bit vectors; the padding lanes solve lam I x = 0
        L = max(1, min(L, 4_000_000 // (K * K)))  # G below 32 MB however many unknowns
        # 64-byte aligned work arrays (N * 8 bytes per row keeps every row aligned when N is a
        # multiple of 8): numba's own allocations are 32-byte aligned, and a split cache line on
        # every vector load made the call several per cent slower in the processes where the
        # arrays happened to land off a line.
        phi = _empty_aligned(L * R * N).reshape((L, R, N))
        tot = _empty_aligned(N)
        A = _empty_aligned(npairs * N).reshape((npairs, N))
        Sq = _empty_aligned(L * npairs * nq).reshape(
            (L, npairs, nq)
        )  # pair-monomial sums, chromosome-major (BLAS output)
        Sb = np.zeros((npairs, nq, L))  # the same, lane-innermost; lanes past the last stay 0: G = lam I
        Rb = np.zeros((R, m, L))
        E = np.zeros((R, m, L))
        Pb = np.zeros((K, L))
        G = np.empty((K, K, L))
        rhs = np.empty((K, L))
        bad = np.empty(L, dtype=np.bool_)
        pred = _empty_aligned(N)
        Tp = np.empty((m, R))
        XP = _empty_aligned(-(-n // 4) * 4 * N).reshape((-(-n // 4) * 4, N))  # inputs padded to 4
        XP.fill(0.0)
        for i in range(n):
            for s in range(N):
                XP[i, s] = XT[i, s]
        ZcT = _empty_aligned(n * N).reshape((n, N))  # x - xbar, input-major
        for i in range(n):
            for s in range(N):
                ZcT[i, s] = Z[s, 1 + i]
        for p0 in range(0, P, L):
            pb = min(L, P - p0)
            if pb < L:
                Sb.fill(0.0)
                Rb.fill(0.0)
                E.fill(0.0)
                Pb.fill(0.0)
            for q in range(pb):
                # firing, pair products and both products one chromosome at a time, so the
                # firing (32 kB) is still in L1 when the pair products read it
                unf[p0 + q] = _firing_lanes(C, W, XT, XP, p0 + q, 1, phi[q : q + 1], tot)[0]
                k = 0
                for a in range(R):
                    for b in range(a, R):
                        for s in range(N):
                            A[k, s] = phi[q, a, s] * phi[q, b, s]
                        k += 1
                np.dot(A, Q, Sq[q])  # (npairs, nq): BLAS
                Rr = np.dot(phi[q], ZT)  # (R, m)
                for a in range(R):
                    for u in range(m):
                        Rb[a, u, q] = Rr[a, u]
                    for i in range(n):
                        E[a, 1 + i, q] = C[p0 + q, a, i] - xbar[i]
                for a in range(R):
                    Pb[a * m, q] = y0[p0 + q, a]
                    for i in range(n):
                        Pb[a * m + 1 + i, q] = a0[p0 + q, a, i]
            for k in range(npairs):  # lane-innermost copy, after the lanes: not one cache line per value
                for j in range(nq):
                    for q in range(pb):
                        Sb[k, j, q] = Sq[q, k, j]
            _assemble(Sb, Rb, E, qidx, Pb, lam, G, rhs)
            _cholesky_solve_lanes(G, rhs, bad)
            for q in range(pb):
                p = p0 + q
                if bad[q]:
                    theta[p] = _lu_lane(Sb, Rb, E, qidx, Pb, q, lam)
                else:
                    for j in range(K):
                        theta[p, j] = rhs[j, q]
                # prediction sum_L phi_L (y_L + a_L . (x - c_L)) = z . (sum_L phi_L theta'_L), with
                # theta'_L = (y_L - a_L . (c_L - xbar), a_L): one small BLAS product per chromosome
                for a in range(R):
                    y = theta[p, a * m]
                    for i in range(n):
                        y -= theta[p, a * m + 1 + i] * E[a, 1 + i, q]
                    Tp[0, a] = y
                    for i in range(n):
                        Tp[1 + i, a] = theta[p, a * m + 1 + i]
                H = np.dot(Tp, phi[q])  # (m, N)
                for s in range(N):
                    pred[s] = H[0, s]
                for i in range(n):
                    for s in range(N):
                        pred[s] += H[1 + i, s] * ZcT[i, s]
                sse = 0.0
                for s in range(N):
                    e = pred[s] - t[s]
                    sse += wts[s] * (e * e)
                cost[p] = sse / neff
        y_out = np.empty((P, R))
        a_out = np.empty((P, R, n))
        for p in range(P):
            for a in range(R):
                y_out[p, a] = theta[p, a * m]
                for i in range(n):
                    a_out[p, a, i] = theta[p, a * m + 1 + i]
        return y_out, a_out, cost, unf


def fit_linear(centers, widths, prior_outputs, prior_slopes, X, t, ridge, weights=None, slope_ridge=1.0):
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
        return fit_linear_reference(C, W, y0, a0, X, t, ridge, weights, slope_ridge)
    wts = np.ones(X.shape[0]) if weights is None else np.ascontiguousarray(weights, dtype=np.float64)
    y0, a0 = np.ascontiguousarray(y0), np.ascontiguousarray(a0)
    return _fit_linear_jit(C, W, X, t, wts, y0, a0, float(ridge), float(slope_ridge))
