"""Compiled kernels of :mod:`genfuzzy.genetic`: roulette weights and wheel, breeding, replacement.

Each kernel computes the floating-point operations of the NumPy operators of
:mod:`genfuzzy.genetic` in the same order on the same random draws (the draws are made by the
caller from its ``numpy.random.Generator``), so :func:`genfuzzy.genetic.ask` equals
:func:`genfuzzy.genetic.ask_reference` bit for bit, and :func:`replace_rows` the NumPy scatter of
:func:`genfuzzy.genetic.tell`.
"""

from __future__ import annotations

import numpy as np

from . import njit

__all__ = ["breed", "mutate_clip", "replace_rows", "roulette", "weights"]


@njit
def weights(cost, method):
    """:func:`genfuzzy.genetic.cost_to_weight` (method: index in ``genetic.WEIGHTINGS``) and whether a finite cost is < 0."""
    P = cost.shape[0]
    weight = np.zeros(P)
    finite = np.isfinite(cost)
    F = 0
    for p in range(P):
        F += finite[p]
    if F == 0:
        return np.ones(P), False
    c = np.empty(F)
    k = 0
    for p in range(P):
        if finite[p]:
            c[k] = cost[p]
            k += 1
    if method == 2:  # rank, ties share their average rank (as np.unique's groups)
        srt = np.sort(c)
        for p in range(P):
            if finite[p]:
                first = np.searchsorted(srt, cost[p], side="left")
                count = np.searchsorted(srt, cost[p], side="right") - first
                weight[p] = F - (first + 0.5 * (count - 1))
        return weight, False
    if c.min() < 0:
        return weight, True
    if method == 0:  # inverse
        for p in range(P):
            if finite[p]:
                weight[p] = 1.0 / (1.0 + cost[p])
        return weight, False
    ref = np.inf  # inverse_relative: the smallest positive finite cost
    for k in range(F):
        if c[k] > 0 and c[k] < ref:
            ref = c[k]
    for p in range(P):
        if finite[p]:
            weight[p] = 1.0 if ref == np.inf else 1.0 / (1.0 + cost[p] / ref)
    return weight, False


@njit
def roulette(weight, u):
    """:func:`genfuzzy.genetic.roulette_select` of valid weights on the draws ``u``: searchsorted, right side."""
    cum = np.cumsum(weight)
    total = cum[-1]
    last = 0
    for p in range(weight.shape[0]):
        if weight[p] != 0.0:
            last = p
    idx = np.searchsorted(cum, u * total, side="right")
    for i in range(idx.shape[0]):
        if idx[i] > last:
            idx[i] = last
    return idx


@njit
def breed(genes, parents, u, low, span, sigma, hits, steps, per_child, lower, upper):
    """Crossover ``p1 + alpha (p2 - p1)`` (as ``(p2 - p1) alpha + p1``), mutation, clipping.

    ``u`` (n, G), (n, 1) or (1, 1) uniform draws, alpha = low + span u; ``hits`` are the
    mutated flat positions (or rows, ``per_child``) with their noise ``steps`` (hits, 1) (or
    (hits, G)), added as ``steps * sigma``. Clipping keeps NaN, like np.maximum/np.minimum.
    """
    n = parents.shape[0] // 2
    G = genes.shape[1]
    per_gene = u.shape[1] > 1
    per_row = u.shape[0] > 1
    out = np.empty((n, G))
    for i in range(n):
        g1 = genes[parents[i]]
        g2 = genes[parents[n + i]]
        ui = u[i if per_row else 0]
        o = out[i]
        if per_gene:
            for j in range(G):
                o[j] = (g2[j] - g1[j]) * (low + span * ui[j]) + g1[j]
        else:
            a = low + span * ui[0]
            for j in range(G):
                o[j] = (g2[j] - g1[j]) * a + g1[j]
    mutate_clip(out, sigma, hits, steps, per_child, lower, upper)
    return out


@njit
def mutate_clip(out, sigma, hits, steps, per_child, lower, upper):
    """:func:`breed` after the crossover, in place: mutation steps, then clipping."""
    n, G = out.shape
    if per_child:
        for h in range(hits.shape[0]):
            o = out[hits[h]]
            for j in range(G):
                o[j] += steps[h, j] * sigma[j]
    else:
        for h in range(hits.shape[0]):
            i = hits[h] // G
            j = hits[h] - i * G
            out[i, j] += steps[h, 0] * sigma[j]
    bounded = False
    for j in range(G):
        bounded |= lower[j] != -np.inf or upper[j] != np.inf
    if not bounded:  # clipping into (-inf, inf) keeps every value, NaN included
        return
    for i in range(n):
        o = out[i]
        for j in range(G):
            x = o[j]
            if x < lower[j]:
                x = lower[j]
            if x > upper[j]:
                x = upper[j]
            o[j] = x


@njit
def replace_rows(genes, cost, children, children_cost, replaced):
    """Copies of genes (P, G) and cost (P,) with row ``replaced[j]`` taken from child j."""
    P, G = genes.shape
    source = np.empty(P, np.int64)
    for r in range(P):
        source[r] = -1
    for j in range(replaced.shape[0]):
        source[replaced[j]] = j
    out = np.empty((P, G))
    out_cost = np.empty(P)
    for r in range(P):  # explicit loops: slice assignment compiles much slower
        j = source[r]
        o = out[r]
        if j < 0:
            g = genes[r]
            for k in range(G):
                o[k] = g[k]
            out_cost[r] = cost[r]
        else:
            g = children[j]
            for k in range(G):
                o[k] = g[k]
            out_cost[r] = children_cost[j]
    return out, out_cost
