"""Test-session settings.

Under pytest-xdist every worker runs on one core: each limits numba's and the BLAS libraries'
threads to one (before anything imports them), so two workers on two cores do not each start
two threads and fight over the cores. Results do not depend on it (the loop pins BLAS itself,
and the parallel kernels give the serial ones' numbers).

Before the workers start, the controlling process fills numba's on-disk cache with the kernels
of a first-order and a zero-order loop, on both cores (``_warm_jit.py``: the first-order least
squares in one process, the loops in the other):
every worker then loads them instead of compiling its own copies (about a minute of compiling
per worker on a cold cache, a second or two on a warm one). The slow tests run first.
"""

import os
import subprocess
import sys
from pathlib import Path

_THREAD_VARIABLES = ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")

if os.environ.get("PYTEST_XDIST_WORKER"):
    for _name in _THREAD_VARIABLES:
        os.environ.setdefault(_name, "1")


def _warm_numba_cache() -> None:
    script = Path(__file__).with_name("_warm_jit.py")
    env = {**os.environ, **{name: "1" for name in _THREAD_VARIABLES}}
    procs = [
        subprocess.Popen([sys.executable, str(script), part], env=env, stdout=subprocess.DEVNULL)
        for part in ("least-squares", "loops")
    ]
    for proc in procs:
        proc.wait()  # a failure here is only a cold cache: the tests themselves report real errors


def pytest_configure(config):
    workers = getattr(config.option, "numprocesses", None)
    if os.environ.get("PYTEST_XDIST_WORKER") or not workers or os.environ.get("GENFUZZY_DISABLE_JIT") == "1":
        return
    if getattr(config.option, "collectonly", False):
        return
    _warm_numba_cache()


def pytest_collection_modifyitems(config, items):
    """The slow end-to-end tests first: the two workers then share out the short ones at the end
    instead of one of them finishing a long test alone."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)
