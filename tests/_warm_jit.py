"""Compile genfuzzy's kernels into numba's on-disk cache before the test workers start.

``python tests/_warm_jit.py least-squares`` calls the first-order least squares and evaluation
(the largest kernels, about half of all compiling) and ``... loops`` runs a tiny loop with the
paper's identifier, then a tiny default (first-order, hybrid) one; the test session starts both
at once, so the kernels compile on two cores once, instead of on every worker. Nothing here is a
test: a kernel it misses is compiled by the first test that calls it, as without it.
"""

import sys

import numpy as np

from genfuzzy.consequents import fit_linear
from genfuzzy.fuzzy import evaluate_linear
from genfuzzy.loop import run_online
from genfuzzy.scenarios import scenario_from_mapping

SHORT = {"duration": 4.0, "reference": {"period": 2.0}, "excitation": {"duration": 20.0}}
IDENTIFIERS = {
    "first-order": {"window": 40, "warm_generations": 2},
    "zero-order": {"preset": "paper", "window": 40, "warm_generations": 2},
}


def least_squares() -> None:
    """The first-order kernels with the argument types the loop passes them."""
    rng = np.random.default_rng(0)
    P, R, n, N = 2, 3, 6, 40
    c, w = rng.uniform(0, 1, (P, R, n)), rng.uniform(1, 2, (P, R, n))
    y, a = rng.normal(size=(P, R)), rng.normal(size=(P, R, n))
    X, t = rng.uniform(0, 1, (N, n)), rng.normal(size=N)
    fit_linear(c, w, y, a, X, t, 0.1, None, 0.3)
    fit_linear(c, w, y, a, X, t, 0.1, np.ones(N), 0.3)
    evaluate_linear(c, w, y, a, X)
    evaluate_linear(c[:1], w[:1], y[:1], a[:1], X[:1], return_unfired=True)


if __name__ == "__main__":
    if sys.argv[1] == "least-squares":
        least_squares()
    else:
        for part in ("zero-order", "first-order"):
            run_online(scenario_from_mapping({**SHORT, "identifier": IDENTIFIERS[part]}, "warm").loop, 0)
