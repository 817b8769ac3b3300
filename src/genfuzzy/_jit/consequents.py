"""Compiled kernels of :mod:`genfuzzy.consequents`: the ridge least squares of the hybrid mode.

Zero-order outputs (:func:`fit_outputs_jit`): each sample's nonzero normalized firings are stored
and the Gram matrix is accumulated from them only (cost N k^2 for k rules firing, not N R^2).

First-order consequents (:func:`fit_linear_jit`). With z_s = [1, x_s - xbar] (inputs centered on
their mean) and e_L = [0, c_L - xbar], rule L's features are phi_L(s) (z_s - e_L), so the Gram
block of rules (L, M) is T_L S_LM T_M' with T_L = I - e_L [1, 0, ..., 0] and

    S_LM = sum_s w_s phi_L(s) phi_M(s) z_s z_s'   ((n + 1) x (n + 1), symmetric).

S needs only the R (R + 1) / 2 products phi_L phi_M against the (n + 1)(n + 2) / 2 monomials
w_s z_sa z_sb, which are the same for every chromosome: one small BLAS product per chromosome,
its operands in cache, instead of the dense K x K Gram of K = R (n + 1) features and no (P, N, K)
feature array. The assembly, the Cholesky factorization (right-looking, panels of four rows) and
the triangular solves run on blocks of chromosomes with the chromosome as the innermost,
vectorized index, which small K x K systems otherwise waste on loop overhead. A chromosome whose
factorization meets a pivot that is not positive (a Gram matrix singular to rounding) is solved
again by LU with partial pivoting. The cost's prediction is z . (sum_L phi_L theta'_L) with
theta'_L the consequent in z coordinates, not the expanded quadratic form, so small costs keep
their relative accuracy; centering on xbar keeps the cancellation in T_L S T_M' small. The
results agree with the dense references of :mod:`genfuzzy.consequents` to rounding.
"""

from __future__ import annotations

import numpy as np

from . import HAVE_NUMBA, njit
from .fuzzy import empty_aligned, nearest_rule

__all__ = [
    "LANES",
    "fit_linear_jit",
    "fit_linear_stats_jit",
    "fit_outputs_given_slopes_jit",
    "fit_outputs_jit",
    "slide_linear_stats_jit",
]

if HAVE_NUMBA:
    from numba import uint64 as _U  # unsigned offsets: no wraparound test on the index, loops vectorize
else:  # pragma: no cover
    _U = int

#: Most chromosomes factorized together (the vectorized index of the batched Cholesky): the
#: population is cut into equal blocks of at most LANES, rounded up to a multiple of 4
#: (50 -> 2 x 28, 40 -> 2 x 20, 10 -> 1 x 12). The blocking does not change a result: every lane
#: runs the same operations.
LANES = 28


@njit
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


@njit
def fit_outputs_jit(C, W, Y0, X, t, lam):
    """Ridge output centers (P, R), cost (P,) and unfired count (P,) of every chromosome; lam
    is the ridge weight (see :func:`genfuzzy.consequents.fit_outputs`)."""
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


@njit
def _padded_inputs(XT):
    """``XT`` (n, N) with zero rows added up to a multiple of four inputs, 64-byte aligned: the
    layout :func:`_firing_lanes` reads."""
    n, N = XT.shape
    XP = empty_aligned(-(-n // 4) * 4 * N).reshape((-(-n // 4) * 4, N))
    XP.fill(0.0)
    for i in range(n):
        for s in range(N):
            XP[i, s] = XT[i, s]
    return XP


@njit(fastmath={"contract"})
def _firing_lanes(C, W, XT, XP, p0, pb, phi, tot):
    """phi[q] (R, N): normalized firing of chromosome p0 + q (q < pb); returns unfired counts.

    ``XP`` is ``XT`` (n, N) padded with zero rows to a multiple of four inputs; the padded
    inputs get c = 0, h = 0, so their membership is exactly 1. Four inputs per pass over the
    samples (the product in input order, as the reference), the firing sum in the same pass.
    ``1 - |x - c| h`` as one fused multiply-add (fastmath "contract" only; no reassociation),
    faster, with memberships within one rounding of the reference's.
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
                    rest = n - i0  # a padded input's membership is exactly 1: its product is skipped
                    if rest >= 4:
                        for s in range(N):
                            f[s] = (
                                (
                                    (f[s] * max(1.0 - abs(x0[s] - c0) * h0, 0.0))
                                    * max(1.0 - abs(x1[s] - c1) * h1, 0.0)
                                )
                                * max(1.0 - abs(x2[s] - c2) * h2, 0.0)
                            ) * max(1.0 - abs(x3[s] - c3) * h3, 0.0)
                    elif rest == 3:
                        for s in range(N):
                            f[s] = (
                                (f[s] * max(1.0 - abs(x0[s] - c0) * h0, 0.0))
                                * max(1.0 - abs(x1[s] - c1) * h1, 0.0)
                            ) * max(1.0 - abs(x2[s] - c2) * h2, 0.0)
                    elif rest == 2:
                        for s in range(N):
                            f[s] = (f[s] * max(1.0 - abs(x0[s] - c0) * h0, 0.0)) * max(
                                1.0 - abs(x1[s] - c1) * h1, 0.0
                            )
                    else:
                        for s in range(N):
                            f[s] = f[s] * max(1.0 - abs(x0[s] - c0) * h0, 0.0)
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


@njit(error_model="numpy")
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


@njit(error_model="numpy")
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
            if L <= _U(8):  # a few lanes: four at a time, without the vector loop's remainder
                for v in range(i, K):
                    o = (i * K + v) * L
                    uv = v * L
                    for q4 in range(_U(0), L, _U(4)):
                        for q in range(q4, q4 + _U(4)):
                            x = (a0[q] * p0[uv + q] + a1[q] * p1[uv + q]) + a2[q] * p2[uv + q]
                            g[o + q] -= x + a3[q] * p3[uv + q]
            else:
                for v in range(i, K):
                    o = (i * K + v) * L
                    uv = v * L
                    for q in range(L):
                        x = (a0[q] * p0[uv + q] + a1[q] * p1[uv + q]) + a2[q] * p2[uv + q]
                        g[o + q] -= x + a3[q] * p3[uv + q]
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


@njit
def _lu_small(G, b):
    """x with G x = b, by LU with partial pivoting on copies (NaN where a pivot is 0 or not
    finite): the small systems' solve, and the fallback of the batched Cholesky."""
    R = b.shape[0]
    M = G.copy()
    r = b.copy()
    x = np.empty(R)
    for j in range(R):
        piv = j
        for i in range(j + 1, R):
            if abs(M[i, j]) > abs(M[piv, j]):
                piv = i
        if not (M[piv, j] != 0.0 and np.isfinite(M[piv, j])):
            x[:] = np.nan
            return x
        if piv != j:
            for v in range(R):
                tmp = M[j, v]
                M[j, v] = M[piv, v]
                M[piv, v] = tmp
            tmp = r[j]
            r[j] = r[piv]
            r[piv] = tmp
        for i in range(j + 1, R):
            g = M[i, j] / M[j, j]
            for v in range(j + 1, R):
                M[i, v] -= g * M[j, v]
            r[i] -= g * r[j]
    for j in range(R - 1, -1, -1):
        acc = r[j]
        for v in range(j + 1, R):
            acc -= M[j, v] * x[v]
        x[j] = acc / M[j, j]
    return x


@njit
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
    if not finite:
        for v in range(K):
            x[v] = np.nan
        return x
    return _lu_small(A, b)


@njit
def _monomial_index(m):
    """qidx (m, m): the column of monomial z_u z_v (u <= v, row-major over u) either way round."""
    qidx = np.empty((m, m), dtype=np.int64)
    j = 0
    for u in range(m):
        for v in range(u, m):
            qidx[u, v] = j
            qidx[v, u] = j
            j += 1
    return qidx


@njit
def _ridge_weights(m, K, neff, ridge, slope_ridge):
    """The ridge of each of a rule's m unknowns: its output center, then its n slopes."""
    lam = np.empty(m)
    lam[0] = ridge * neff / K + 1e-12
    for u in range(1, m):
        lam[u] = ridge * neff / K * slope_ridge + 1e-12
    return lam


@njit
def _lane_count(P, K):
    """Chromosomes per block of the batched solve: equal blocks of at most LANES, whole 256-bit
    vectors (the padding lanes solve lam I x = 0), G below 32 MB however many unknowns."""
    n_blocks = -(-P // LANES)
    L = -(-P // n_blocks)
    L = -(-L // 4) * 4
    return max(1, min(L, 4_000_000 // (K * K)))


@njit
def _lane_inputs(C, y0, a0, center, Rr, p, q, Rb, E, Pb):
    """Lane q's right-hand side products ``Rr`` (R, m), offsets c - center and prior, of chromosome p."""
    R, n = C.shape[1], C.shape[2]
    m = n + 1
    for a in range(R):
        for u in range(m):
            Rb[a, u, q] = Rr[a, u]
        for i in range(n):
            E[a, 1 + i, q] = C[p, a, i] - center[i]
    for a in range(R):
        Pb[a * m, q] = y0[p, a]
        for i in range(n):
            Pb[a * m + 1 + i, q] = a0[p, a, i]


@njit
def _z_consequents(theta, E, q, Tp):
    """Tp (m, R): theta'_L = (y_L - a_L . e_L, a_L) of the solution ``theta`` (K,) in z coordinates."""
    m, R = Tp.shape
    for a in range(R):
        y = theta[a * m]
        for i in range(m - 1):
            y -= theta[a * m + 1 + i] * E[a, 1 + i, q]
        Tp[0, a] = y
        for i in range(m - 1):
            Tp[1 + i, a] = theta[a * m + 1 + i]


@njit
def _unpack(theta, R, n):
    """(outputs (P, R), slopes (P, R, n)) of the solutions ``theta`` (P, R (n + 1)), rule-major."""
    P = theta.shape[0]
    m = n + 1
    y_out = np.empty((P, R))
    a_out = np.empty((P, R, n))
    for p in range(P):
        for a in range(R):
            y_out[p, a] = theta[p, a * m]
            for i in range(n):
                a_out[p, a, i] = theta[p, a * m + 1 + i]
    return y_out, a_out


@njit(fastmath={"reassoc", "contract"})
def _firing_products(f, WT, out):
    """out[L, u] = sum_s f[L, s] WT[u, s]: the right-hand side's products (sums reassociated,
    vectorized; a BLAS call costs more at these sizes)."""
    R, N = f.shape
    for a in range(R):
        fa = f[a]
        for u in range(WT.shape[0]):
            wu = WT[u]
            acc = 0.0
            for s in range(N):
                acc += fa[s] * wu[s]
            out[a, u] = acc


@njit(fastmath={"contract"})
def _prediction(Tp, f, ZcT, pred, lin):
    """pred[s] = sum_L f[L, s] (Tp[0, L] + sum_i Tp[1 + i, L] ZcT[i, s]) (elementwise, in order)."""
    m, R = Tp.shape
    N = f.shape[1]
    for s in range(N):
        pred[s] = 0.0
    for a in range(R):
        t0 = Tp[0, a]
        for s in range(N):
            lin[s] = t0
        for i in range(m - 1):
            ti = Tp[1 + i, a]
            z = ZcT[i]
            for s in range(N):
                lin[s] += ti * z[s]
        fa = f[a]
        for s in range(N):
            pred[s] += fa[s] * lin[s]


@njit
def fit_linear_jit(C, W, X, t, wts, y0, a0, ridge, slope_ridge, center, S_out, R_out):
    """:func:`genfuzzy.consequents.fit_linear` with row weights wts (N,): (outputs, slopes, cost, unfired).

    ``center`` (n,) is the inputs' center x0 of z = [1, x - x0] (empty: the rows' mean). With
    ``S_out`` (P, npairs, nq0) and ``R_out`` (P, R, n + 1) (else empty), every chromosome's
    sufficient statistics are written there (see :func:`fit_linear_stats_jit`).
    """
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
    if center.shape[0] == n:
        for i in range(n):
            xbar[i] = center[i]
    keep = S_out.shape[0] == P
    Z = np.empty((N, m))
    for s in range(N):
        Z[s, 0] = 1.0
        for i in range(n):
            Z[s, 1 + i] = X[s, i] - xbar[i]
    nq0 = m * (m + 1) // 2
    nq = -(-nq0 // 8) * 8
    qidx = _monomial_index(m)
    Q = empty_aligned(N * nq).reshape((N, nq))
    Q.fill(0.0)
    ZT = np.empty((N, m))
    for s in range(N):
        for u in range(m):
            for v in range(u, m):
                Q[s, qidx[u, v]] = Z[s, u] * Z[s, v] * wts[s]
            ZT[s, u] = Z[s, u] * (wts[s] * t[s])
    lam = _ridge_weights(m, K, neff, ridge, slope_ridge)
    theta = np.empty((P, K))
    cost = np.empty(P)
    unf = np.empty(P, dtype=np.int64)
    L = _lane_count(P, K)
    # 64-byte aligned work arrays (N * 8 bytes per row keeps every row aligned when N is a
    # multiple of 8): numba's own allocations are 32-byte aligned, and a vector load split
    # over two cache lines is slow.
    phi = empty_aligned(L * R * N).reshape((L, R, N))
    tot = empty_aligned(N)
    A = empty_aligned(npairs * N).reshape((npairs, N))
    Sq = empty_aligned(L * npairs * nq).reshape(
        (L, npairs, nq)
    )  # pair-monomial sums, chromosome-major (BLAS output)
    Sb = np.zeros((npairs, nq, L))  # the same, lane-innermost; lanes past the last stay 0: G = lam I
    Rb = np.zeros((R, m, L))
    E = np.zeros((R, m, L))
    Pb = np.zeros((K, L))
    G = np.empty((K, K, L))
    rhs = np.empty((K, L))
    bad = np.empty(L, dtype=np.bool_)
    pred = empty_aligned(N)
    lin = empty_aligned(N)
    Rr = np.empty((R, m))
    Tp = np.empty((m, R))
    XP = _padded_inputs(XT)
    ZcT = empty_aligned(n * N).reshape((n, N))  # x - xbar, input-major
    for i in range(n):
        for s in range(N):
            ZcT[i, s] = Z[s, 1 + i]
    WT = empty_aligned(m * N).reshape((m, N))  # w t z, monomial-major
    for u in range(m):
        for s in range(N):
            WT[u, s] = ZT[s, u]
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
            _firing_products(phi[q], WT, Rr)  # (R, m)
            if keep:
                for k in range(npairs):
                    for j in range(nq0):
                        S_out[p0 + q, k, j] = Sq[q, k, j]
                for a in range(R):
                    for u in range(m):
                        R_out[p0 + q, a, u] = Rr[a, u]
            _lane_inputs(C, y0, a0, xbar, Rr, p0 + q, q, Rb, E, Pb)
        _to_lanes(Sq, 0, pb, Sb)
        _solve_lanes(Sb, Rb, E, qidx, Pb, lam, G, rhs, bad, theta, p0, pb)
        for q in range(pb):
            p = p0 + q
            # prediction sum_L phi_L (y_L + a_L . (x - c_L)) = z . (sum_L phi_L theta'_L), with
            # theta'_L = (y_L - a_L . (c_L - xbar), a_L)
            _z_consequents(theta[p], E, q, Tp)
            _prediction(Tp, phi[q], ZcT, pred, lin)
            sse = 0.0
            for s in range(N):
                e = pred[s] - t[s]
                sse += wts[s] * (e * e)
            cost[p] = sse / neff
    y_out, a_out = _unpack(theta, R, n)
    return y_out, a_out, cost, unf


@njit
def _solve_lanes(Sb, Rb, E, qidx, Pb, lam, G, rhs, bad, theta, p0, pb):
    """Assemble and solve a block's systems (batched Cholesky, LU where a pivot fails) into
    theta[p0 + q] for its pb lanes."""
    K = theta.shape[1]
    _assemble(Sb, Rb, E, qidx, Pb, lam, G, rhs)
    _cholesky_solve_lanes(G, rhs, bad)
    for q in range(pb):
        if bad[q]:
            theta[p0 + q] = _lu_lane(Sb, Rb, E, qidx, Pb, q, lam)
        else:
            for j in range(K):
                theta[p0 + q, j] = rhs[j, q]


@njit
def _to_lanes(src, p0, pb, Sb):
    """Sb[k, j, q] = src[p0 + q, k, j] for the pb lanes: the lane-innermost copy, made after the
    lanes' products (not one cache line per value)."""
    npairs, ncols, _ = Sb.shape
    for k in range(npairs):
        for j in range(ncols):
            for q in range(pb):
                Sb[k, j, q] = src[p0 + q, k, j]


# ------------------------------------------------------------------------------------------------
# Sliding sufficient statistics of first-order fits: a window that moves by one row
# ------------------------------------------------------------------------------------------------


@njit
def _row_firing(c, inv, x, phi):
    """Normalized firing ``phi`` (R,) of one row ``x`` (n,) for rules ``c``, ``inv = 2 / widths``
    (R, n); a row no rule reaches puts all its weight on the nearest rule, as the fits do."""
    R, n = c.shape
    tot = 0.0
    for r in range(R):
        f = 1.0
        for i in range(n):
            f *= max(1.0 - abs(x[i] - c[r, i]) * inv[r, i], 0.0)
        phi[r] = f
        tot += f
    if tot == 0.0:
        phi[nearest_rule(x, c, inv)] = 1.0
    else:
        for r in range(R):
            phi[r] /= tot


@njit
def _monomials(x, center, z, q):
    """z = [1, x - center] (m,) and its monomials z_u z_v, u <= v, in :func:`fit_linear_jit`'s order."""
    m = z.shape[0]
    z[0] = 1.0
    for i in range(m - 1):
        z[1 + i] = x[i] - center[i]
    j = 0
    for u in range(m):
        for v in range(u, m):
            q[j] = z[u] * z[v]
            j += 1


@njit
def slide_linear_stats_jit(rows, ante, S, Rr, center, x_new, t_new, w_new, x_old, t_old, w_old, scale):
    """Move the statistics of the chromosomes ``rows`` with the window, in place.

    ``ante`` (P, 2 R n) holds their antecedent genes (centers, then widths, rule-major);
    ``S`` (P, npairs, nq0) holds sum_s w_s phi_L phi_M z_u z_v over the window's rows (pairs
    L <= M, monomials u <= v, z = [1, x - center]) and ``Rr`` (E, R, n + 1) sum_s w_s phi_L t_s z_u:
    :func:`fit_linear_jit`'s products. The row ``x_old`` (target ``t_old``, weight ``w_old``; 0:
    nothing leaves) leaves, every remaining row's weight is multiplied by ``scale``, and ``x_new``
    enters with weight ``w_new``: O(R^2 n^2) per chromosome instead of the window's N rows.
    """
    R, m = Rr.shape[1], Rr.shape[2]
    n = m - 1
    nq0 = S.shape[2]
    zn = np.empty(m)
    zo = np.empty(m)
    qn = np.empty(nq0)
    qo = np.empty(nq0)
    _monomials(x_new, center, zn, qn)
    _monomials(x_old, center, zo, qo)
    inv = np.empty((R, n))
    pn = np.zeros(R)
    po = np.zeros(R)
    c = np.empty((R, n))
    for e in rows:
        for r in range(R):
            for i in range(n):
                c[r, i] = ante[e, r * n + i]
                inv[r, i] = 2.0 / ante[e, (R + r) * n + i]
        pn[:] = 0.0
        po[:] = 0.0
        _row_firing(c, inv, x_new, pn)
        if w_old != 0.0:
            _row_firing(c, inv, x_old, po)
        k = 0
        for a in range(R):
            for b in range(a, R):
                fn = w_new * (pn[a] * pn[b])
                fo = w_old * (po[a] * po[b])
                for j in range(nq0):
                    S[e, k, j] = scale * (S[e, k, j] - fo * qo[j]) + fn * qn[j]
                k += 1
            gn = w_new * pn[a] * t_new
            go = w_old * po[a] * t_old
            for u in range(m):
                Rr[e, a, u] = scale * (Rr[e, a, u] - go * zo[u]) + gn * zn[u]


@njit(error_model="numpy")
def fit_linear_stats_jit(C, S, Rr, center, y0, a0, tt, neff, ridge, slope_ridge):
    """:func:`fit_linear_jit`'s ridge fit from the statistics ``S``, ``Rr`` (see
    :func:`slide_linear_stats_jit`), ``tt`` = sum_s w_s t_s^2 and ``neff`` = sum_s w_s of the
    window: (outputs (E, R), slopes (E, R, n), cost (E,)), no pass over the rows.

    The same assembly, batched Cholesky and LU fallback as :func:`fit_linear_jit`; the cost is
    the expanded quadratic form tt - 2 theta'.r + theta'' S theta' (theta' in z coordinates),
    clipped at 0, so it loses about log10(tt / sse) of its digits to cancellation.
    """
    E, R, n = C.shape
    m = n + 1
    K = R * m
    npairs = R * (R + 1) // 2
    nq0 = S.shape[2]
    qidx = _monomial_index(m)
    lam = _ridge_weights(m, K, neff, ridge, slope_ridge)
    L = _lane_count(max(E, 1), K)
    Sb = np.zeros((npairs, nq0, L))
    Rb = np.zeros((R, m, L))
    Eo = np.zeros((R, m, L))
    Pb = np.zeros((K, L))
    G = np.empty((K, K, L))
    rhs = np.empty((K, L))
    bad = np.empty(L, dtype=np.bool_)
    theta = np.empty((E, K))
    Tp = np.empty((m, R))
    cost = np.empty(E)
    for p0 in range(0, E, L):
        pb = min(L, E - p0)
        if pb < L:
            Sb.fill(0.0)
            Rb.fill(0.0)
            Eo.fill(0.0)
            Pb.fill(0.0)
        _to_lanes(S, p0, pb, Sb)
        for q in range(pb):
            _lane_inputs(C, y0, a0, center, Rr[p0 + q], p0 + q, q, Rb, Eo, Pb)
        _solve_lanes(Sb, Rb, Eo, qidx, Pb, lam, G, rhs, bad, theta, p0, pb)
        for q in range(pb):
            p = p0 + q
            _z_consequents(theta[p], Eo, q, Tp)  # theta' = (y - a . (c - center), a)
            lin = 0.0
            for a in range(R):
                for u in range(m):
                    lin += Tp[u, a] * Rr[p, a, u]
            quad = 0.0
            k = 0
            for a in range(R):
                for b in range(a, R):
                    acc = 0.0
                    for u in range(m):
                        for v in range(m):
                            acc += Tp[u, a] * S[p, k, qidx[u, v]] * Tp[v, b]
                    quad += acc if a == b else 2.0 * acc
                    k += 1
            cost[p] = max(tt - 2.0 * lin + quad, 0.0) / neff
    y_out, a_out = _unpack(theta, R, n)
    return y_out, a_out, cost


@njit(fastmath={"contract"})
def _screen_firing(C, W, XT, p, f, tot):
    """f (R, N): chromosome p's rule firing, not normalized; tot (N,): its sum over the rules.

    Elementwise only, without reassociation: ``1 - |x - c| h`` stays one multiply-add with
    ``h = 2 / w`` hoisted out of the loop (reassociation turns it back into a division per
    sample, twice the time).
    """
    R, n = C.shape[1], C.shape[2]
    N = XT.shape[1]
    real = XT.dtype.type
    one = real(1.0)
    zero = real(0.0)
    two = real(2.0)
    for s in range(N):
        tot[s] = zero
    for r in range(R):
        fr = f[r]
        x = XT[0]
        c0 = C[p, r, 0]
        h0 = two / W[p, r, 0]
        for s in range(N):
            fr[s] = max(one - abs(x[s] - c0) * h0, zero)
        for i in range(1, n):
            x = XT[i]
            ci = C[p, r, i]
            hi = two / W[p, r, i]
            for s in range(N):
                fr[s] *= max(one - abs(x[s] - ci) * hi, zero)
        for s in range(N):
            tot[s] += fr[s]


@njit(fastmath={"contract"})
def _screen_residual(C, A, XT, t, wts, p, f, tot, tp, lin, fw):
    """Normalizes f by tot (tot becomes 1 / tot); tp = t less the slopes' part
    sum_L f_L a_L . (x - c_L); fw = f * wts. Elementwise only."""
    R, n = C.shape[1], C.shape[2]
    N = XT.shape[1]
    real = XT.dtype.type
    one = real(1.0)
    for s in range(N):
        tot[s] = one / tot[s]
        tp[s] = t[s]
    for a in range(R):
        k = real(0.0)  # a . c, so that a . (x - c) = a . x - k
        for i in range(n):
            k += A[p, a, i] * C[p, a, i]
        x = XT[0]
        a0 = A[p, a, 0]
        for s in range(N):
            lin[s] = a0 * x[s] - k
        for i in range(1, n):
            x = XT[i]
            ai = A[p, a, i]
            for s in range(N):
                lin[s] += ai * x[s]
        fa = f[a]
        wa = fw[a]
        for s in range(N):
            v = fa[s] * tot[s]
            fa[s] = v
            tp[s] -= v * lin[s]
            wa[s] = v * wts[s]


@njit(fastmath={"reassoc", "contract"})
def _screen_gram(f, fw, tp, G, b):
    """G = fw f' (R x R) and b = fw tp, the sums over rows reassociated (vectorized) and four
    columns of G per pass: independent sums, so the adds do not wait on each other."""
    R, N = f.shape
    zero = f.dtype.type(0.0)
    for a in range(R):
        wa = fw[a]
        acc = zero
        for s in range(N):
            acc += wa[s] * tp[s]
        b[a] = np.float64(acc)
        c = a
        while c + 4 <= R:
            f0, f1, f2, f3 = f[c], f[c + 1], f[c + 2], f[c + 3]
            g0 = zero
            g1 = zero
            g2 = zero
            g3 = zero
            for s in range(N):
                v = wa[s]
                g0 += v * f0[s]
                g1 += v * f1[s]
                g2 += v * f2[s]
                g3 += v * f3[s]
            G[a, c] = g0
            G[a, c + 1] = g1
            G[a, c + 2] = g2
            G[a, c + 3] = g3
            c += 4
        while c < R:
            fc = f[c]
            acc = zero
            for s in range(N):
                acc += wa[s] * fc[s]
            G[a, c] = acc
            c += 1
        for c in range(a):
            G[a, c] = G[c, a]


@njit(fastmath={"reassoc", "contract"})
def _screen_sse(f, y, tp, wts):
    """sum_s wts (tp - sum_L f_L y_L)^2 (tp is overwritten with the residual)."""
    R, N = f.shape
    real = f.dtype.type
    for a in range(R):
        fa = f[a]
        ya = real(y[a])
        for s in range(N):
            tp[s] -= fa[s] * ya
    sse = real(0.0)
    for s in range(N):
        e = tp[s]
        sse += wts[s] * (e * e)
    return np.float64(sse)


@njit
def fit_outputs_given_slopes_jit(C, W, XT, t, wts, y0, A, lam):
    """:func:`genfuzzy.consequents.fit_outputs_given_slopes`: (outputs (P, R), cost (P,), unfired (P,)).

    Per chromosome: the firing, the targets less the slopes' part, the R x R weighted Gram of
    the firing and its LU solve (float64); ``lam`` is the outputs' ridge weight. ``C``, ``W``,
    ``A`` (P, R, n), ``XT`` (n, N), ``t`` and ``wts`` (N,) share one precision, the one the
    firing and the sums over rows run in (float32: twice the vector width, outputs and costs to
    about 1e-5 of float64, enough to rank children); ``y0`` (P, R) is float64. The sums over
    rows may be reassociated (vectorized).
    """
    P, R, n = C.shape
    N = XT.shape[1]
    real = XT.dtype.type
    one = real(1.0)
    zero = real(0.0)
    neff = 0.0
    for s in range(N):
        neff += wts[s]
    f = np.empty((R, N), dtype=XT.dtype)
    tot = np.empty(N, dtype=XT.dtype)
    tp = np.empty(N, dtype=XT.dtype)
    lin = np.empty(N, dtype=XT.dtype)
    fw = np.empty((R, N), dtype=XT.dtype)
    G = np.empty((R, R))
    b = np.empty(R)
    y_out = np.empty((P, R))
    cost = np.empty(P)
    unf = np.zeros(P, dtype=np.int64)
    for p in range(P):
        _screen_firing(C, W, XT, p, f, tot)
        for s in range(N):
            if tot[s] == zero:  # no rule fires: all the weight on the nearest rule
                unf[p] += 1
                best = 0
                best_d = np.inf
                for r in range(R):
                    dmax = 0.0
                    for i in range(n):
                        d = abs(np.float64(XT[i, s]) - C[p, r, i]) * (2.0 / W[p, r, i])
                        if d > dmax:
                            dmax = d
                    if dmax < best_d:
                        best_d = dmax
                        best = r
                f[best, s] = one
                tot[s] = one
        _screen_residual(C, A, XT, t, wts, p, f, tot, tp, lin, fw)
        _screen_gram(f, fw, tp, G, b)
        for a in range(R):
            b[a] += lam * y0[p, a]
            G[a, a] += lam
        y = _lu_small(G, b)
        cost[p] = _screen_sse(f, y, tp, wts) / neff
        for a in range(R):
            y_out[p, a] = y[a]
    return y_out, cost, unf
