"""Compiled kernels of :mod:`genfuzzy.fuzzy` (paper Section IV, eqs. 5-8), with their NumPy path.

A population of P zero-order systems (R rules over n inputs) on N samples: triangular membership
``mu = max(0, 1 - |x - c| * h)`` with ``h = 2 / w``, firing = product over the inputs in input
order, center-average output ``sum_L y_L fire_L / sum_L fire_L`` summed in rule order, and the
nearest-rule fallback where no rule fires. The kernels do the floating-point operations of the
plain reference (:func:`genfuzzy.fuzzy.evaluate_population_reference`) in the same order, without
contraction or reassociation, so their outputs equal it bit for bit; only the mean of the squared
errors may differ in the last ulp from ``np.mean`` (a sequential sum here, pairwise in NumPy).

How the fast kernel avoids work: once trained, most rules do not fire for most samples. The
samples are ordered once per call into a k-d tree whose leaves are blocks of ``BLOCK`` samples with
a tight box in every input. Per chromosome and block a test vectorized over the rules drops every
rule whose support misses the box in some input (the test evaluates the membership at the box
corner nearest the center with the kernel's own expression, and the computed membership is
monotone in x, so a dropped rule fires exactly 0 on the whole block). For each surviving (block,
rule) pair the firing is computed branch-free over the block's samples, all inputs in one loop
(4 or 6, fewer padded with identity inputs ``h = 0``; more go three at a time through a buffer),
as one explicit 8-lane vector step (:func:`_fire_lanes`, the same IEEE operations as the scalar
loop). The nearest-rule fallback runs only for the samples no rule fired.
"""

from __future__ import annotations

import struct

import numpy as np

from . import HAVE_NUMBA, njit, prange

__all__ = [
    "HAVE_NUMBA",
    "BLOCK",
    "LANES",
    "block_layout",
    "cost_jit",
    "cost_jit_cached",
    "cost_jit_parallel",
    "cost_numpy",
    "empty_aligned",
    "evaluate_jit",
    "evaluate_linear_jit",
    "evaluate_numpy",
    "nearest_rule",
]

#: Samples per k-d leaf: small blocks prune more (block, rule) pairs, large ones pay less per pair.
BLOCK = 40


def _sign_bits_python(x):
    return struct.unpack("<q", struct.pack("<d", x))[0]


#: Samples per explicit vector step of the 4- and 6-input block kernels (one 512-bit register).
LANES = 8


def _fire_lanes_python(xs, k, nv, dv, y_rule, cs, hs):
    for j in range(k, k + LANES):
        v = 1.0
        neg = False
        for xi, ci, hi in zip(xs, cs, hs, strict=True):
            t = 1.0 - abs(xi[j] - ci) * hi
            v *= t
            neg |= _sign_bits_python(t) < 0
        v = 0.0 if neg else v
        nv[j] += y_rule * v
        dv[j] += v


if HAVE_NUMBA:
    from llvmlite import ir as _llvm_ir
    from numba.core import cgutils as _cgutils
    from numba.core import types as _nb_types
    from numba.extending import intrinsic as _intrinsic

    @_intrinsic
    def _sign_bits(typingctx, x):
        """The bits of a float64 as an int64 (negative exactly when the sign bit is set)."""

        def codegen(context, builder, signature, args):
            return builder.bitcast(args[0], _llvm_ir.IntType(64))

        return _nb_types.int64(_nb_types.float64), codegen

    @_intrinsic
    def _fire_lanes(typingctx, xs, k, nv, dv, y_rule, cs, hs):
        """One explicit ``LANES``-wide step of the block kernels, samples k .. k + LANES - 1:

        ``t_i = 1 - |x_i - c_i| * h_i`` per input, ``v = (..(t_0 t_1) ..) t_{m-1}`` in input order,
        ``v = 0`` where the OR of the sign bits of the t_i is set, then ``nv += y_rule * v`` and
        ``dv += v``. xs: tuple of m 1-D C-contiguous input rows, cs, hs: tuples of m floats, nv, dv:
        1-D C-contiguous. The same IEEE operations as the scalar loop (no fast-math flags, so no
        contraction), written as <LANES x double> because LLVM's loop vectorizer stops at 256-bit
        vectors on AVX-512 CPUs (its prefer-256-bit tuning); without AVX-512 LLVM splits the step
        into narrower halves with the same results.
        """
        m = len(xs)
        if not (isinstance(xs, _nb_types.BaseTuple) and isinstance(cs, _nb_types.BaseTuple)):
            return None
        if len(cs) != m or len(hs) != m:
            return None
        if any(
            not (isinstance(a, _nb_types.Array) and a.ndim == 1 and a.layout == "C") for a in (*xs, nv, dv)
        ):
            return None
        sig = _nb_types.void(xs, k, nv, dv, y_rule, cs, hs)

        def codegen(context, builder, signature, args):
            xs_v, k_v, nv_v, dv_v, y_v, cs_v, hs_v = args
            vt = _llvm_ir.VectorType(_llvm_ir.DoubleType(), LANES)
            it = _llvm_ir.VectorType(_llvm_ir.IntType(64), LANES)
            zeros32 = _llvm_ir.Constant(_llvm_ir.VectorType(_llvm_ir.IntType(32), LANES), [0] * LANES)
            fabs = _cgutils.get_or_insert_function(
                builder.module, _llvm_ir.FunctionType(vt, [vt]), f"llvm.fabs.v{LANES}f64"
            )

            def lanes(aryty, val):
                data = context.make_array(aryty)(context, builder, val).data
                return builder.bitcast(builder.gep(data, [k_v]), vt.as_pointer())

            def splat(s):
                u = builder.insert_element(
                    _llvm_ir.Constant(vt, _llvm_ir.Undefined), s, _llvm_ir.Constant(_llvm_ir.IntType(32), 0)
                )
                return builder.shuffle_vector(u, _llvm_ir.Constant(vt, _llvm_ir.Undefined), zeros32)

            one = _llvm_ir.Constant(vt, [1.0] * LANES)
            prod = bits = None
            for i in range(m):
                x = builder.load(lanes(signature.args[0][i], builder.extract_value(xs_v, i)), align=8)
                a = builder.call(fabs, [builder.fsub(x, splat(builder.extract_value(cs_v, i)))])
                t = builder.fsub(one, builder.fmul(a, splat(builder.extract_value(hs_v, i))))
                b = builder.bitcast(t, it)
                prod = t if prod is None else builder.fmul(prod, t)
                bits = b if bits is None else builder.or_(bits, b)
            ok = builder.icmp_signed(">=", bits, _llvm_ir.Constant(it, [0] * LANES))
            v = builder.select(ok, prod, _llvm_ir.Constant(vt, [0.0] * LANES))
            pn = lanes(signature.args[2], nv_v)
            builder.store(builder.fadd(builder.load(pn, align=8), builder.fmul(splat(y_v), v)), pn, align=8)
            pd = lanes(signature.args[3], dv_v)
            builder.store(builder.fadd(builder.load(pd, align=8), v), pd, align=8)
            return context.get_dummy_value()

        return sig, codegen

else:  # pragma: no cover
    _sign_bits = _sign_bits_python
    _fire_lanes = _fire_lanes_python


# ----------------------------------------------------------------------------------------------
# NumPy fallback: loop over rules, broadcast over (P, N); the same operations in the same order
# ----------------------------------------------------------------------------------------------


def evaluate_numpy(c, w, y, x):
    """Outputs (P, N) and unfired mask (P, N) of P systems; c, w (P, R, n), y (P, R), x (N, n)."""
    P, R, n = c.shape
    N = x.shape[0]
    h = 2.0 / w
    xT = x.T
    num = np.zeros((P, N))
    den = np.zeros((P, N))
    for L in range(R):
        fire = np.maximum(1.0 - np.abs(xT[0] - c[:, L, 0, None]) * h[:, L, 0, None], 0.0)
        for i in range(1, n):
            fire *= np.maximum(1.0 - np.abs(xT[i] - c[:, L, i, None]) * h[:, L, i, None], 0.0)
        num += y[:, L, None] * fire
        den += fire
    unfired = den == 0.0
    out = np.divide(num, den, out=np.zeros((P, N)), where=~unfired)
    pp, ss = np.nonzero(unfired)
    for a in range(0, len(pp), 1024):  # chunks bound the (K, R, n) temporary
        p, s = pp[a : a + 1024], ss[a : a + 1024]
        dist = (np.abs(x[s][:, None, :] - c[p]) * h[p]).max(axis=-1)  # (K, R), Chebyshev
        out[p, s] = y[p, np.argmin(dist, axis=-1)]  # argmin: ties -> lowest rule index
    return out, unfired


def cost_numpy(c, w, y, x, t):
    """Mean squared error (P,) and unfired count (P,) of P systems against targets t (N,)."""
    out, unfired = evaluate_numpy(c, w, y, x)
    return np.mean((out - t) ** 2, axis=1), unfired.sum(axis=1)


# ----------------------------------------------------------------------------------------------
# Compiled kernels
# ----------------------------------------------------------------------------------------------


@njit
def _select(key, idx, kth):
    """Quickselect: permute key and idx (m,) alike so that key[:kth] <= key[kth] <= key[kth + 1:]."""
    lo = 0
    hi = key.shape[0]
    while hi - lo > 1:
        a, b, c = key[lo], key[(lo + hi - 1) // 2], key[hi - 1]
        pivot = max(min(a, b), min(max(a, b), c))  # median of three
        i = lo
        j = hi - 1
        while i <= j:
            while key[i] < pivot:
                i += 1
            while key[j] > pivot:
                j -= 1
            if i <= j:
                key[i], key[j] = key[j], key[i]
                idx[i], idx[j] = idx[j], idx[i]
                i += 1
                j -= 1
        if kth <= j:
            hi = j + 1
        elif kth >= i:
            lo = i
        else:
            return


@njit
def empty_aligned(size):
    """``np.empty(size)`` starting on a 64-byte boundary, so that each 8-lane load reads one cache
    line (numba's own allocations are only 32-byte aligned, and a load split over two lines is slow)."""
    buf = np.empty(size + 8)
    off = ((64 - buf.ctypes.data % 64) % 64) // 8
    return buf[off : off + size]


@njit
def _block_layout(x, block, n_pad):
    """Order the samples into k-d leaves of exactly ``block`` samples.

    Each node is split at a block boundary near its median along the input of largest spread.
    Returns ``rank`` (N,): position of each sample in the blocked order; ``xb`` (nb, n_pad, block):
    the inputs per block, input-major, inputs n..n_pad-1 zero; ``lo``, ``hi`` (n, nb): the blocks'
    boxes. N is padded to whole blocks with copies of the last sample (whose results
    are discarded).
    """
    N, n = x.shape
    nb = (N + block - 1) // block
    npad = nb * block
    order = np.empty(npad, np.int64)
    for k in range(npad):
        order[k] = min(k, N - 1)
    key = np.empty(npad)
    stack = np.empty((nb + 1, 2), np.int64)  # depth-first: fewer pending ranges than blocks
    stack[0, 0] = 0
    stack[0, 1] = nb
    sp = 1
    while sp > 0:
        sp -= 1
        b0 = stack[sp, 0]
        b1 = stack[sp, 1]
        if b1 - b0 < 2:
            continue
        s0 = b0 * block
        m = (b1 - b0) * block
        best = -1.0
        d = 0
        for i in range(n):
            lo = np.inf
            hi = -np.inf
            for k in range(s0, s0 + m):
                v = x[order[k], i]
                lo = min(lo, v)
                hi = max(hi, v)
            if hi - lo > best:
                best = hi - lo
                d = i
        for k in range(m):
            key[k] = x[order[s0 + k], d]
        bm = b0 + (b1 - b0) // 2
        _select(key[:m], order[s0 : s0 + m], (bm - b0) * block)
        stack[sp, 0] = b0
        stack[sp, 1] = bm
        stack[sp + 1, 0] = bm
        stack[sp + 1, 1] = b1
        sp += 2
    rank = np.empty(N, np.int64)
    for k in range(npad - 1, -1, -1):
        rank[order[k]] = k
    xb = empty_aligned(nb * n_pad * block).reshape((nb, n_pad, block))
    xb[:] = 0.0
    lo = np.empty((n, nb))
    hi = np.empty((n, nb))
    for b in range(nb):
        for i in range(n):
            lo_i = np.inf
            hi_i = -np.inf
            for j in range(block):
                v = x[order[b * block + j], i]
                xb[b, i, j] = v
                lo_i = min(lo_i, v)
                hi_i = max(hi_i, v)
            lo[i, b] = lo_i
            hi[i, b] = hi_i
    return rank, xb, lo, hi


@njit
def _block_size(N):
    """BLOCK, or N rounded up to a multiple of LANES when smaller (one block, little padding)."""
    return min(BLOCK, LANES * ((N + LANES - 1) // LANES))


@njit(inline="always")
def _mu(x, c, h):
    return max(1.0 - abs(x - c) * h, 0.0)


@njit
def _input_padding(n):
    """Inputs the block kernels see: 4 (n <= 4), 6 (n = 5, 6), else a multiple of 3."""
    if n <= 4:
        return 4
    if n <= 6:
        return 6
    return 3 * ((n + 2) // 3)


@njit
def _compact(g, active):
    """Indices L with g_L < 1 into ``active``, ascending; returns their number."""
    n_active = 0
    for L in range(g.shape[0]):
        active[n_active] = L
        n_active += g[L] < 1.0
    return n_active


@njit
def _active_rules(b, lo, hi, cT, hT, g, active):
    """Rules that may fire in block b, ascending; the others fire exactly 0 on the whole block.

    g_L = max_i h_iL * (distance from c_iL to the box [lo_ib, hi_ib]); g_L >= 1 means that the
    computed membership of input i is 0 at the box corner nearest c_iL, hence on the whole box
    (the computed membership is monotone in x).
    """
    n = lo.shape[0]
    R = cT.shape[1]
    lo_i = lo[0, b]
    hi_i = hi[0, b]
    for L in range(R):
        g[L] = max(lo_i - cT[0, L], cT[0, L] - hi_i) * hT[0, L]
    for i in range(1, n):
        lo_i = lo[i, b]
        hi_i = hi[i, b]
        for L in range(R):
            g[L] = max(g[L], max(lo_i - cT[i, L], cT[i, L] - hi_i) * hT[i, L])
    return _compact(g, active)


# The block kernels: for each block, the active rules in ascending order, and for each of them
# one branch-free loop over the block's samples computing the firing (product over the inputs in
# input order) and adding it to num and den. Each loop is written out with its inputs as scalars
# and rows: helper functions taking array views, or the mode as an argument, are much slower
# (reference counting of the views and lost vectorization).
#
# For 4 and 6 inputs the clamp max(t, 0) of every membership t = 1 - |x - c| h is replaced by one
# test of the OR of the sign bits of all t: the product of the raw t equals the reference's
# product of max(t, 0) bit for bit when every t > 0 (or one is +0 and the rest positive: both
# give +0), and is replaced by 0 whenever some t < 0, whatever the raw product (even inf or NaN).
# The OR runs on the integer/logic ports, which saves one floating-point operation per membership.


@njit
def _blocks4(y, xb, lo, hi, num, den, cT, hT, g, active, f):
    nb, _, block = xb.shape
    for b in range(nb):
        n_active = _active_rules(b, lo, hi, cT, hT, g, active)
        xs = (xb[b, 0], xb[b, 1], xb[b, 2], xb[b, 3])
        nv = num[b * block : (b + 1) * block]
        dv = den[b * block : (b + 1) * block]
        nv[:] = 0.0
        dv[:] = 0.0
        for q in range(n_active):
            L = active[q]
            cs = (cT[0, L], cT[1, L], cT[2, L], cT[3, L])
            hs = (hT[0, L], hT[1, L], hT[2, L], hT[3, L])
            yL = y[L]
            for k in range(0, block, LANES):
                _fire_lanes(xs, k, nv, dv, yL, cs, hs)


@njit
def _blocks6(y, xb, lo, hi, num, den, cT, hT, g, active, f):
    nb, _, block = xb.shape
    for b in range(nb):
        n_active = _active_rules(b, lo, hi, cT, hT, g, active)
        xs = (xb[b, 0], xb[b, 1], xb[b, 2], xb[b, 3], xb[b, 4], xb[b, 5])
        nv = num[b * block : (b + 1) * block]
        dv = den[b * block : (b + 1) * block]
        nv[:] = 0.0
        dv[:] = 0.0
        for q in range(n_active):
            L = active[q]
            cs = (cT[0, L], cT[1, L], cT[2, L], cT[3, L], cT[4, L], cT[5, L])
            hs = (hT[0, L], hT[1, L], hT[2, L], hT[3, L], hT[4, L], hT[5, L])
            yL = y[L]
            for k in range(0, block, LANES):
                _fire_lanes(xs, k, nv, dv, yL, cs, hs)


@njit
def _blocks_chain(y, xb, lo, hi, num, den, cT, hT, g, active, f):
    """Any n (padded to a multiple of 3, at least 9): three inputs per pass through ``f``."""
    nb, n_pad, block = xb.shape
    for b in range(nb):
        n_active = _active_rules(b, lo, hi, cT, hT, g, active)
        xs = xb[b]
        nv = num[b * block : (b + 1) * block]
        dv = den[b * block : (b + 1) * block]
        nv[:] = 0.0
        dv[:] = 0.0
        for q in range(n_active):
            L = active[q]
            yL = y[L]
            xa, xb_, xc = xs[0], xs[1], xs[2]
            ca, ha, cb, hb, cc, hc = cT[0, L], hT[0, L], cT[1, L], hT[1, L], cT[2, L], hT[2, L]
            for k in range(block):
                f[k] = (_mu(xa[k], ca, ha) * _mu(xb_[k], cb, hb)) * _mu(xc[k], cc, hc)
            for i in range(3, n_pad - 3, 3):
                xa, xb_, xc = xs[i], xs[i + 1], xs[i + 2]
                ca, ha, cb, hb = cT[i, L], hT[i, L], cT[i + 1, L], hT[i + 1, L]
                cc, hc = cT[i + 2, L], hT[i + 2, L]
                for k in range(block):
                    f[k] = ((f[k] * _mu(xa[k], ca, ha)) * _mu(xb_[k], cb, hb)) * _mu(xc[k], cc, hc)
            i = n_pad - 3
            xa, xb_, xc = xs[i], xs[i + 1], xs[i + 2]
            ca, ha, cb, hb = cT[i, L], hT[i, L], cT[i + 1, L], hT[i + 1, L]
            cc, hc = cT[i + 2, L], hT[i + 2, L]
            for k in range(block):
                v = ((f[k] * _mu(xa[k], ca, ha)) * _mu(xb_[k], cb, hb)) * _mu(xc[k], cc, hc)
                nv[k] += yL * v
                dv[k] += v


@njit
def _fire_sums(c, w, y, xb, lo, hi, num, den, cT, hT, g, active, f):
    """Sums ``num = sum_L y_L fire_L`` and ``den = sum_L fire_L`` of one system, blocked order.

    c, w (R, n), y (R,); cT, hT (n_pad, R) work arrays receive the centers and 2 / w transposed
    (padded inputs: c = 0, h = 0, so mu = 1 exactly); num, den (nb * block,) are overwritten.
    """
    R, n = c.shape
    n_pad = xb.shape[1]
    for L in range(R):
        for i in range(n):
            cT[i, L] = c[L, i]
            hT[i, L] = 2.0 / w[L, i]
        for i in range(n, n_pad):
            cT[i, L] = 0.0
            hT[i, L] = 0.0
    if n_pad == 4:
        _blocks4(y, xb, lo, hi, num, den, cT, hT, g, active, f)
    elif n_pad == 6:
        _blocks6(y, xb, lo, hi, num, den, cT, hT, g, active, f)
    else:
        _blocks_chain(y, xb, lo, hi, num, den, cT, hT, g, active, f)


@njit(inline="always")
def _argmin_first(dist):
    """Index of the smallest entry, the first one on ties."""
    # the minimum is exact in any order: four partial minima break the dependency chain
    R = dist.shape[0]
    m0 = m1 = m2 = m3 = np.inf
    L = 0
    while L + 4 <= R:
        m0 = min(m0, dist[L])
        m1 = min(m1, dist[L + 1])
        m2 = min(m2, dist[L + 2])
        m3 = min(m3, dist[L + 3])
        L += 4
    best = min(min(m0, m1), min(m2, m3))
    while L < R:
        best = min(best, dist[L])
        L += 1
    for L in range(R):
        if dist[L] == best:
            return L
    return 0


@njit
def nearest_rule(x, c, inv):
    """Rule with the smallest ``max_i |x_i - c_Li| * inv_Li`` (first on ties): the no-firing fallback.

    x (n,), c and inv (R, n) with inv = 2 / widths, for the kernels whose layout is (R, n).
    """
    R, n = c.shape
    best = 0
    best_d = np.inf
    for r in range(R):
        dmax = 0.0
        for i in range(n):
            d = abs(x[i] - c[r, i]) * inv[r, i]
            if d > dmax:
                dmax = d
        if dmax < best_d:
            best_d = dmax
            best = r
    return best


@njit(inline="always")
def _nearest(cT, hT, x, s, dist):
    """Rule with the smallest ``max_i |x_si - c_iL| * h_iL`` (first on ties); dist (R,) is work."""
    n = x.shape[1]
    R = cT.shape[1]
    xi = x[s, 0]
    for L in range(R):
        dist[L] = abs(xi - cT[0, L]) * hT[0, L]
    for i in range(1, n):
        xi = x[s, i]
        for L in range(R):
            dist[L] = max(dist[L], abs(xi - cT[i, L]) * hT[i, L])
    return _argmin_first(dist)


@njit
def _work(R, n_pad, nb, block):
    """Per-chromosome work arrays: num, den, cT, hT, g, active, f, dist."""
    return (
        empty_aligned(nb * block),
        empty_aligned(nb * block),
        np.empty((n_pad, R)),
        np.empty((n_pad, R)),
        np.empty(R),
        np.empty(R, np.int64),
        np.empty(block),
        np.empty(R),
    )


@njit
def _cost_one(c, w, y, x, t, rank, xb, lo, hi, work):
    num, den, cT, hT, g, active, f, dist = work
    _fire_sums(c, w, y, xb, lo, hi, num, den, cT, hT, g, active, f)
    N = x.shape[0]
    acc = 0.0
    unfired = 0
    for s in range(N):
        k = rank[s]
        if den[k] > 0.0:
            out = num[k] / den[k]
        else:
            out = y[_nearest(cT, hT, x, s, dist)]
            unfired += 1
        e = out - t[s]
        acc += e * e
    return acc / N, unfired


@njit
def cost_jit(c, w, y, x, t):
    """Mean squared error (P,) and unfired count (P,); c, w (P, R, n), y (P, R), x (N, n), t (N,)."""
    rank, xb, lo, hi = _block_layout(x, _block_size(x.shape[0]), _input_padding(c.shape[2]))
    return _cost_layout(c, w, y, x, t, rank, xb, lo, hi)


@njit
def _cost_layout(c, w, y, x, t, rank, xb, lo, hi):
    """:func:`cost_jit` on a given sample layout (from :func:`block_layout`)."""
    P, R, n = c.shape
    work = _work(R, xb.shape[1], xb.shape[0], xb.shape[2])
    cost = np.empty(P)
    unfired = np.empty(P, np.int64)
    for p in range(P):
        cost[p], unfired[p] = _cost_one(c[p], w[p], y[p], x, t, rank, xb, lo, hi, work)
    return cost, unfired


_LAYOUT = None  # (samples, layout) of the last call: a GA evaluates many populations on one window


def block_layout(x):
    """The k-d sample layout (rank, xb, lo, hi) of ``x`` (N, n), float64 C-contiguous.

    The layout of the last samples is kept and reused when ``x`` is the same bit for bit (every
    generation of an offline run, both evaluations of an online generation). The arrays are never
    written to, so sharing them is safe.
    """
    global _LAYOUT
    last = _LAYOUT
    if (
        last is not None
        and last[0].shape == x.shape
        and np.array_equal(last[0].view(np.int64), x.view(np.int64))
    ):
        return last[1]
    layout = _block_layout(x, _block_size(x.shape[0]), _input_padding(x.shape[1]))
    _LAYOUT = (x.copy(), layout)
    return layout


def cost_jit_cached(c, w, y, x, t):
    """:func:`cost_jit` with the sample layout from :func:`block_layout` (same results)."""
    return _cost_layout(c, w, y, x, t, *block_layout(x))


@njit(parallel=True)
def cost_jit_parallel(c, w, y, x, t):
    """:func:`cost_jit` with the chromosomes spread over threads (same results, bit for bit)."""
    P, R, n = c.shape
    rank, xb, lo, hi = _block_layout(x, _block_size(x.shape[0]), _input_padding(n))
    cost = np.empty(P)
    unfired = np.empty(P, np.int64)
    for p in prange(P):
        work = _work(R, xb.shape[1], xb.shape[0], xb.shape[2])
        cost[p], unfired[p] = _cost_one(c[p], w[p], y[p], x, t, rank, xb, lo, hi, work)
    return cost, unfired


@njit
def evaluate_jit(c, w, y, x):
    """Outputs (P, N) and unfired mask (P, N); c, w (P, R, n), y (P, R), x (N, n)."""
    P, R, n = c.shape
    N = x.shape[0]
    rank, xb, lo, hi = _block_layout(x, _block_size(x.shape[0]), _input_padding(n))
    num, den, cT, hT, g, active, f, dist = _work(R, xb.shape[1], xb.shape[0], xb.shape[2])
    out = np.empty((P, N))
    unfired = np.zeros((P, N), np.bool_)
    for p in range(P):
        _fire_sums(c[p], w[p], y[p], xb, lo, hi, num, den, cT, hT, g, active, f)
        for s in range(N):
            k = rank[s]
            if den[k] > 0.0:
                out[p, s] = num[k] / den[k]
            else:
                out[p, s] = y[p, _nearest(cT, hT, x, s, dist)]
                unfired[p, s] = True
    return out, unfired


@njit
def evaluate_linear_jit(c, w, y, a, x):
    """Outputs (P, N) and unfired mask (P, N) of P first-order systems: rule L outputs
    ``y_L + a_L . (x - c_L)``; c, w, a (P, R, n), y (P, R), x (N, n). Firing and nearest-rule
    fallback as above; equal to :func:`genfuzzy.fuzzy.evaluate_linear_reference` to rounding."""
    P, R, n = c.shape
    N = x.shape[0]
    out = np.empty((P, N))
    unfired = np.zeros((P, N), dtype=np.bool_)
    fire = np.empty(R)
    for p in range(P):
        for s in range(N):
            total = 0.0
            for r in range(R):
                f = 1.0
                for i in range(n):
                    f *= max(1.0 - abs(x[s, i] - c[p, r, i]) * (2.0 / w[p, r, i]), 0.0)
                fire[r] = f
                total += f
            if total == 0.0:
                unfired[p, s] = True
                fire[:] = 0.0
                fire[nearest_rule(x[s], c[p], 2.0 / w[p])] = 1.0
                total = 1.0
            acc = 0.0
            for r in range(R):
                if fire[r] != 0.0:
                    v = y[p, r]
                    for i in range(n):
                        v += a[p, r, i] * (x[s, i] - c[p, r, i])
                    acc += (fire[r] / total) * v
            out[p, s] = acc
    return out, unfired
