"""Compile genfuzzy's kernels into numba's on-disk cache before the test workers start.

``python tests/_warm_jit.py first-order`` runs a tiny default (first-order, hybrid) loop and
``... zero-order`` a tiny loop with the paper's identifier; the test session starts both at once,
so the two halves of the kernels compile on two cores once, instead of on every worker. Nothing
here is a test: a kernel it misses is compiled by the first test that calls it, as without it.
"""

import sys

from genfuzzy.loop import run_online
from genfuzzy.scenarios import scenario_from_mapping

SHORT = {"duration": 4.0, "reference": {"period": 2.0}, "excitation": {"duration": 20.0}}
IDENTIFIERS = {
    "first-order": {"window": 40, "warm_generations": 2},
    "zero-order": {"preset": "paper", "window": 40, "warm_generations": 2},
}

if __name__ == "__main__":
    run_online(scenario_from_mapping({**SHORT, "identifier": IDENTIFIERS[sys.argv[1]]}, "warm").loop, 0)
