"""The loop's rolling histories and streamed reference: the same bits, memory independent of n."""

import gc
import tracemalloc

import numpy as np
import pytest

from genfuzzy import loop, reference
from genfuzzy.loop import run_online
from genfuzzy.reference import reference_trajectory
from genfuzzy.runlog import StreamLog
from genfuzzy.scenarios import scenario_from_mapping

TINY = {
    "duration": 8.0,
    "reference": {"period": 4.0},
    "identifier": {"window": 40, "warm_generations": 3},
    "excitation": {"duration": 10.0},
}
FAULTS = {"dropout_rate": 0.05, "spike_rate": 0.05, "stuck_at": 3.0, "stuck_for": 1.5}

CASES = {
    "fuzzy": {},
    "fuzzy-filter-noise": {"noise_std": 0.01, "measurement_filter": 20.0},
    "fuzzy-faults": {"faults": FAULTS},
    # lead 5 reads u(k - 5), deeper than the padding (max lag 1 + 2): the deepest read back.
    "fuzzy-lead5-steps": {
        "identifier": {**TINY["identifier"], "y_lags": [0, 1], "coordinates": "lags", "lead": 5},
        "reference": {"shape": "steps", "step_time": 1.3, "period": 4.0},
    },
    "fuzzy-paper-sine": {
        "identifier": {**TINY["identifier"], "preset": "paper"},
        "excitation": {"duration": 15.0},
        "reference": {"shape": "sine", "period": 4.0},
    },
    # 12 s: five detections (at 2.5 s, then every 2.25 s) and 84 braked samples (seed 0)
    "fuzzy-detect-load-change": {
        "duration": 12.0,
        "disturbance": [{"time": 6.0, "mass": 4.0}],
        "detect": {"holdoff": 2.0, "ratio": 3.0},
        "catch": {"speed": 0.5},
        "feedback": {"kp": 2.0, "kd": 0.5},
    },
    "pid-faults-load-change": {
        "controller": "pid",
        "faults": FAULTS,
        "disturbance": [{"time": 3.0, "mass": 3.0}],
    },
    "exact-sine-order4": {"controller": "exact", "reference": {"shape": "sine", "period": 4.0, "order": 4}},
    "exact-steps": {"controller": "exact", "reference": {"shape": "steps", "step_time": 0.77, "period": 4.0}},
}


def _loop_config(extra):
    return scenario_from_mapping({**TINY, **extra}, "t").loop


def _run(monkeypatch, config, chunk, *, log=None, stop=None):
    """run_online with histories shifted every ``chunk`` samples (and small scaling blocks)."""
    monkeypatch.setattr(loop, "_HISTORY_CHUNK", chunk)
    monkeypatch.setattr(loop, "_SCALING_CHUNK", 13 if chunk < config.n_samples else 10_000)
    monkeypatch.setattr(reference, "_DERIVATIVE_BLOCK", 64 if chunk < config.n_samples else 4096)
    return run_online(config, 0, log=log, stop=stop)


def _same(a, b) -> bool:
    """Equal bit for bit (NaN equal to NaN), through arrays, containers and plain objects."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return (
            isinstance(a, np.ndarray)
            and isinstance(b, np.ndarray)
            and a.dtype == b.dtype
            and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")
        )
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if hasattr(a, "__dict__") and type(a) is type(b):
        return _same(vars(a), vars(b))
    if isinstance(a, float) and isinstance(b, float) and np.isnan(a) and np.isnan(b):
        return True
    return a == b


def _assert_same_result(a, b):
    for name, value in vars(a).items():
        if name not in ("seconds", "loop_seconds", "timeseries", "sample_times"):  # wall clock
            assert _same(value, getattr(b, name)), name


@pytest.mark.parametrize("case", list(CASES))
def test_history_chunk_does_not_change_a_bit(monkeypatch, case):
    """Oracle: the same run with histories longer than the run (no shift: the whole-run arrays of
    before the rolling buffers), bit for bit, against a shift every 7 samples."""
    config = _loop_config(CASES[case])
    whole = _run(monkeypatch, config, config.n_samples + 10)
    rolled = _run(monkeypatch, config, 7)
    _assert_same_result(whole, rolled)
    assert whole.status == "complete" and whole.n == config.n_samples
    if case == "fuzzy-detect-load-change":
        assert len(whole.detections) >= 2 and whole.catch_samples > 0  # the paths were taken
    if case == "fuzzy-faults":
        assert np.count_nonzero(whole.sensor) > 10
    # The logged reference is reference_trajectory's (an independent whole-run oracle).
    r, yr = reference_trajectory(config.reference, config.dt, config.n_samples)
    assert np.array_equal(rolled.r, r[: rolled.n]) and np.array_equal(rolled.yr, yr[: rolled.n])


def test_history_chunk_with_a_stream_log_an_interruption_and_a_divergence(monkeypatch, tmp_path):
    config = _loop_config({"faults": FAULTS, "noise_std": 0.005, "measurement_filter": 15.0})
    calls = []

    def stop():
        calls.append(1)
        return "stop" if len(calls) >= 120 else ""

    runs = []
    for chunk, name in ((config.n_samples + 10, "whole.csv"), (7, "rolled.csv")):
        calls.clear()
        log = StreamLog(tmp_path / name, chunk=50, log_every=3)
        runs.append(_run(monkeypatch, config, chunk, log=log, stop=stop))
    _assert_same_result(*runs)
    assert runs[0].status == "interrupted" and runs[0].n == 117  # 3 polls in the warm start
    assert (tmp_path / "whole.csv").read_text() == (tmp_path / "rolled.csv").read_text()

    diverging = _loop_config(
        {"controller": "pid", "pid": {"kp": 5000.0, "ki": 0.0, "kd": 0.0}, "angle_bound": 50.0}
    )
    a = _run(monkeypatch, diverging, diverging.n_samples + 10)
    b = _run(monkeypatch, diverging, 3)
    _assert_same_result(a, b)
    assert a.status == "diverged" and a.n > 6


def _reset_peak_after_the_first_sample(k, n):
    """A progress callback: the peak then covers the loop, not the set-up's transients (the warm
    start's, threadpoolctl's), which would hide growth below them; what the set-up left
    allocated (before the change: the whole-run reference and histories) stays in the peak."""
    if k == 0:
        tracemalloc.reset_peak()


def _peak_bytes(config, log):
    gc.collect()  # garbage of the runs before, collected at a run's own pace, moves the peak
    tracemalloc.reset_peak()
    base = tracemalloc.get_traced_memory()[0]
    res = run_online(config, 0, log=log, callback=_reset_peak_after_the_first_sample)
    assert res.status == "complete"
    return tracemalloc.get_traced_memory()[1] - base


FROZEN = {"identifier": {**TINY["identifier"], "generations_per_sample": 0}, "measurement_filter": 20.0}


@pytest.mark.parametrize(
    "controller, extra, control",
    [
        # (The PID baseline spins the arm away after 98 s on the 20 s square wave: a sine here.)
        ("pid", {"reference": {"shape": "sine", "period": 20.0}}, True),
        ("exact", {}, False),
        ("fuzzy", FROZEN, False),  # frozen identifier, with the measurement filter's histories
    ],
)
def test_stream_log_run_memory_does_not_grow_with_its_length(monkeypatch, controller, extra, control):
    """Peak traced allocation (tracemalloc) of N = 1000 and 4N samples, StreamLog keeping one.

    Before the rolling histories the loop held about 60 bytes a sample for the whole run (the
    reference, the padded histories; 32 more for the exact baseline's derivatives): on that code
    this probe measures 4N - N differences of 183, 275 and 341 kB (pid, exact, fuzzy; 61, 92 and
    114 bytes x 3N). The bound is 10 bytes x 3N = 30 kB, six times less than the least of them;
    measured now: 7-9 kB for pid and exact, 1 kB for the fuzzy case (the per-period accumulators,
    and NumPy's cache of small freed blocks filling with more sizes; the fuzzy warm start has
    filled it already). The in-memory log, which keeps every sample by design (13 columns, 74
    bytes a sample, copied at the end), is the control: the same probe must see it grow by more
    than 60 x 3N bytes (measured 444 kB), so the bound is not met because the probe misses growth.
    (Under tracemalloc a sample costs about 0.5 ms: hence N = 1000 and one control.)"""
    monkeypatch.setattr(reference, "_DERIVATIVE_BLOCK", 128)  # the exact baseline's block
    monkeypatch.setattr(loop, "_HISTORY_CHUNK", 256)
    n = 1000
    base = {**TINY, "controller": controller, "reference": {"period": 20.0}, **extra}
    short, long = (scenario_from_mapping({**base, "duration": m * 0.05}, "m").loop for m in (n, 4 * n))
    # first-call allocations (imports, caches, a kernel compiled on a cold cache), on the longest
    # run, so that none is first met inside a probed one; before tracing, which slows every
    # allocation and has nothing to count here
    assert run_online(long, 0, log=StreamLog(None)).status == "complete"
    tracemalloc.start()
    try:
        # A log chunk shorter than N: a run shorter than one chunk would peak lower at its flush.
        # each probe twice, the lesser peak kept: what another thread of the worker allocates
        # meanwhile only ever adds to a peak
        stream = [
            min(_peak_bytes(c, StreamLog(None, log_every=10**9, chunk=100)) for _ in range(2))
            for c in (short, long)
        ]
        memory = [_peak_bytes(c, None) for c in (short, long)] if control else None
    finally:
        tracemalloc.stop()
    three_n = 3 * n
    assert stream[1] - stream[0] < 10 * three_n, stream
    if control:
        assert memory[1] - memory[0] > 60 * three_n, memory
