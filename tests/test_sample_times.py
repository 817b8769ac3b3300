"""The online loop's per-sample wall time (genfuzzy.loop.SampleTimes): quantiles against sorted
lists, the overrun count, and a run in which known samples are made late."""

import math
import time

import numpy as np
import pytest

from genfuzzy.experiments import TIMING_KEYS, run_scenario
from genfuzzy.loop import run_online
from genfuzzy.results import SampleTimes
from genfuzzy.scenarios import scenario_from_mapping

BIN = float(SampleTimes.EDGES[1] / SampleTimes.EDGES[0])  # one bin's width as a ratio


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("n", [1, 7, 1000])
def test_quantiles_bound_the_order_statistics_within_one_bin(seed, n):
    rng = np.random.default_rng(seed)
    times = np.exp(rng.normal(math.log(5e-3), 1.0, n))  # s, around 5 ms
    timer = SampleTimes(dt=0.01)
    for t in times:
        timer.add(float(t))
    ordered = np.sort(times)
    for q in (0.0, 0.25, 0.5, 0.9, 0.99, 1.0):
        exact = ordered[max(1, math.ceil(q * n)) - 1]  # the ceil(q n)-th smallest
        got = timer.quantile(q)
        assert exact <= got <= exact * BIN * (1 + 1e-12)
    assert timer.max == ordered[-1] and timer.quantile(1.0) == ordered[-1]
    assert timer.n == n and timer.overruns == int(np.sum(times > 0.01))
    s = timer.summary()
    assert s["sample_ms_max"] == pytest.approx(1e3 * ordered[-1], rel=1e-12)
    assert s["overrun_samples"] == timer.overruns


def test_empty_and_out_of_range_times():
    timer = SampleTimes(dt=0.05)
    assert timer.quantile(0.5) is None
    assert timer.summary() == {
        "sample_ms_median": None,
        "sample_ms_p99": None,
        "sample_ms_max": None,
        "overrun_samples": 0,
    }
    for t in (1e-9, 0.0, 500.0):  # below the first edge, zero, beyond the last
        timer.add(t)
    assert timer.n == 3 and timer.overruns == 1 and timer.max == 500.0
    assert timer.quantile(1.0) == 500.0 and timer.quantile(0.3) <= SampleTimes.EDGES[0]


TINY = {
    "duration": 4.0,
    "reference": {"period": 2.0},
    "identifier": {"window": 30, "warm_generations": 2, "generations_per_sample": 0},
    "excitation": {"duration": 5.0},
}


def test_every_sample_is_timed_and_late_samples_are_counted():
    """A callback that sleeps 1.5 dt on three samples makes at least those three late; every
    sample of the run is in the histogram, and the summary carries the figures."""
    sc = scenario_from_mapping(TINY, "tiny")
    dt = sc.loop.dt
    late = {5, 17, 30}

    def callback(k, n):
        if k in late:
            time.sleep(1.5 * dt)

    res = run_online(sc.loop, 0, callback=callback)
    times = res.sample_times
    assert times.n == res.n == 80
    assert times.overruns >= len(late) and times.max >= 1.5 * dt
    _, summary = run_scenario(sc, None, figures=False, stream=False)
    for key in ("sample_ms_median", "sample_ms_p99", "sample_ms_max", "overrun_samples"):
        assert key in summary and key in TIMING_KEYS
    assert 0 < summary["sample_ms_median"] <= summary["sample_ms_p99"] <= summary["sample_ms_max"] * BIN
