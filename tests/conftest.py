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


#: Tests not marked slow that still take several seconds each (test ids, or their part before
#: the parameters): they start right after the slow ones, so that none of them is left to run
#: alone at the end. Only the order changes: every test runs, as it is.
_LONG = (
    "tests/test_loop.py::test_catch_stops_the_runaway_arm_after_a_load_drop",
    "tests/test_loop.py::test_catch_lead_shortens_the_braking_after_a_load_drop",
    "tests/test_loop.py::test_catch_never_acts_while_tracking_so_the_run_is_unchanged",
    "tests/test_loop_memory.py::test_stream_log_run_memory_does_not_grow_with_its_length",
    "tests/test_sweep.py::test_sigint_stops_cleanly_and_resume_completes",
    "tests/test_loop.py::test_detector_filter_scale_applies_only_under_the_measurement_filter",
    "tests/test_runlog.py::test_streamed_summary_equals_the_in_memory_summary",
    "tests/test_runlog.py::test_chunk_size_does_not_change_anything",
    "tests/test_views.py::test_paper_worker_passes_views",
    "tests/test_views.py::test_observer_changes_nothing_and_figures_are_written",
    "tests/test_views.py::test_view_figures_of_the_paper_preset",
    "tests/test_loop.py::test_rescale_gain_matches_the_physics_of_the_load_change",
    "tests/test_loop.py::test_catch_ignores_sensor_spikes",
    "tests/test_sensor.py::test_the_loop_filters_a_noisy_sensor_and_not_an_ideal_one",
    "tests/test_loop.py::test_detector_on_by_default_off_in_the_paper_preset_and_silent_while_tracking",
)


def _order(item) -> int:
    if item.get_closest_marker("slow") is not None:
        return 0
    return 1 if item.nodeid.split("[")[0] in _LONG else 2


def pytest_collection_modifyitems(config, items):
    """The slow end-to-end tests first, then the other long ones (:data:`_LONG`): the two
    workers then share out the short ones at the end instead of one of them finishing a long
    test alone."""
    items.sort(key=_order)
