"""The streamed run log: same CSV, same summary, bounded state, nothing lost when a run stops."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from _shared import computed_once, session_folder
from genfuzzy import metrics
from genfuzzy.animation import read_timeseries
from genfuzzy.experiments import TIMING_KEYS, run_scenario, summarize_run, write_timeseries
from genfuzzy.loop import run_online
from genfuzzy.runlog import FIELDS, FIGURE_SAMPLES, RunStats, StreamLog, auto_log_every
from genfuzzy.scenarios import scenario_from_mapping

# Short, but with everything the summary counts: a load change, saturation, noise, sensor faults.
BUSY = {
    "duration": 30.0,
    "reference": {"period": 5.0},
    "identifier": {"window": 60, "warm_generations": 5},
    "excitation": {"duration": 10.0},
    "disturbance": [{"time": 10.0, "mass": 3.0}],
    "voltage_limit": 15.0,
    "noise_std": 0.001,
    "faults": {"dropout_rate": 0.02, "spike_rate": 0.01, "spike_size": 2.0},
}
TIMING = set(TIMING_KEYS)
FROZEN = {"identifier": {"window": 60, "warm_generations": 5, "generations_per_sample": 0}}


def _scenario(name="busy", **extra):
    return scenario_from_mapping({**BUSY, **extra}, name)


@pytest.fixture(scope="module")
def busy_runs(tmp_path_factory):
    """The same run in memory and streamed, each writing its CSV; once per session, shared by
    the test workers (the tests only read the CSVs)."""
    sc = _scenario()
    folder = session_folder(tmp_path_factory) / "runlog-busy"
    mem_dir, stream_dir = folder / "memory", folder / "stream"

    def compute():
        for d in (mem_dir, stream_dir):
            d.mkdir(parents=True, exist_ok=True)
        mem = run_scenario(sc, mem_dir, stream=False, figures=False)
        streamed = run_scenario(sc, stream_dir, stream=True, figures=False)
        return mem, streamed

    mem, streamed = computed_once(folder, b"test_runlog busy runs" + repr(BUSY).encode(), compute)
    return sc, mem, streamed, mem_dir / "busy.csv", stream_dir / "busy.csv"


def test_streamed_summary_equals_the_in_memory_summary(busy_runs):
    _, (_, mem), (_, streamed), _, _ = busy_runs
    assert mem["status"] == "complete" and mem["samples"] == 600
    # The run exercises every accumulator.
    assert mem["saturated_samples"] > 0 and mem["dropped_samples"] > 0 and mem["rejected_samples"] > 0
    assert mem["rmse_after_change"] is not None and len(mem["period_rmse"]) == 6
    for key in set(mem) - TIMING:
        assert streamed[key] == mem[key], key  # exactly: the same sums in the same order


def test_streamed_csv_equals_the_in_memory_csv(busy_runs):
    _, (res, _), _, mem_csv, stream_csv = busy_runs
    assert stream_csv.read_bytes() == mem_csv.read_bytes()
    data = read_timeseries(stream_csv)
    np.testing.assert_array_equal(data["time"], np.round(res.t, 10))
    assert data["time"].size == res.n


def test_chunk_size_does_not_change_anything(tmp_path, busy_runs):
    sc, (mem, mem_summary), _, mem_csv, _ = busy_runs
    for chunk in (1, 33):  # the fixture's streamed run has one chunk larger than the run
        path = tmp_path / f"chunk{chunk}.csv"
        res = run_online(sc.loop, sc.seed, log=StreamLog(path, chunk=chunk, log_every=1))
        assert path.read_bytes() == mem_csv.read_bytes()
        for f in FIELDS:
            np.testing.assert_array_equal(getattr(res, f), getattr(mem, f))
        summary = summarize_run(sc, res)
        assert {k: v for k, v in summary.items() if k not in TIMING} == {
            k: v for k, v in mem_summary.items() if k not in TIMING
        }
        whole = RunStats.from_result(sc.loop, mem)
        for attr in ("voltage", "unfired", "sensor", "max_deviation", "samples"):
            assert getattr(res.stats, attr) == getattr(whole, attr), attr
        assert res.stats.periods.sums == whole.periods.sums


def test_decimated_copy_keeps_every_log_every_th_sample(busy_runs):
    sc, (mem, _), _, _, _ = busy_runs
    res = run_online(sc.loop, sc.seed, log=StreamLog(None, log_every=7, chunk=50))
    assert res.n == mem.n == 600 and res.log_every == 7 and res.samples == 600
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(res, f), getattr(mem, f)[::7])
    assert res.stats.samples == 600 and res.timeseries is None


def test_log_every_setting_reaches_the_figures_copy_and_the_summary(tmp_path):
    sc = _scenario(log_every=4, **FROZEN)
    assert sc.log_every == 4
    res, summary = run_scenario(sc, tmp_path)
    assert res.t.size == 150 and res.n == 600 and summary["log_every"] == 4 and summary["samples"] == 600
    assert read_timeseries(tmp_path / "busy.csv")["time"].size == 600
    assert (tmp_path / "busy.png").exists()


def test_auto_log_every_bounds_the_copy():
    assert auto_log_every(4000) == 1 and auto_log_every(FIGURE_SAMPLES) == 1
    assert auto_log_every(72000) == 4 and auto_log_every(288000) == 15
    for n in (1, 19999, 20001, 72000, 288000, 10**7):
        assert math.ceil(n / auto_log_every(n)) <= FIGURE_SAMPLES


def test_state_stays_bounded_while_the_log_streams(tmp_path):
    """What a streamed run holds besides its chunk: the figures' copy and a few numbers a period."""
    sc = _scenario(duration=60.0, log_every=50, **FROZEN)
    res = run_online(sc.loop, sc.seed, log=StreamLog(tmp_path / "x.csv", log_every=50, chunk=64))
    assert res.t.size == 24 and res.n == 1200
    assert len(res.stats.periods.sums) == 12 and len(res.stats.periods.counts) == 12


# ------------------------------------------------------------------------- runs that stop midway
def _compare_prefix(sc, streamed_dir, name, mem):
    """The streamed run's CSV and summary equal those of the same run kept in memory."""
    mem_path = streamed_dir / "memory.csv"
    write_timeseries(mem_path, mem)
    assert (streamed_dir / f"{name}.csv").read_bytes() == mem_path.read_bytes()


def test_interrupted_run_leaves_every_sample(tmp_path):
    sc = _scenario(name="stopped", **FROZEN)
    calls = []

    def stop():
        calls.append(1)
        return "interrupted by test" if len(calls) >= 5 + 333 else ""

    res, summary = run_scenario(sc, tmp_path, stop=stop, figures=False)
    assert res.status == "interrupted" and summary["status"] == "interrupted" and res.n == 333
    assert summary["samples"] == 333 and summary["reason"] == "interrupted by test"
    calls.clear()
    mem = run_online(sc.loop, sc.seed, stop=stop)
    assert mem.n == 333
    _compare_prefix(sc, tmp_path, "stopped", mem)
    assert read_timeseries(tmp_path / "stopped.csv")["time"].size == 333
    s_mem = summarize_run(sc, mem)
    assert {k: v for k, v in summary.items() if k not in TIMING} == {
        k: v for k, v in s_mem.items() if k not in TIMING
    }


def test_diverged_run_leaves_every_sample(tmp_path):
    sc = _scenario(
        name="diverged",
        controller="pid",
        pid={"kp": 5000.0, "ki": 0.0, "kd": 0.0},
        angle_bound=50.0,
        voltage_limit=None,
    )
    res, summary = run_scenario(sc, tmp_path, figures=False)
    assert res.status == "diverged" and summary["status"] == "diverged"
    mem = run_online(sc.loop, sc.seed)
    assert res.n == mem.n == mem.status_sample + 1
    _compare_prefix(sc, tmp_path, "diverged", mem)


def test_sensor_fault_run_leaves_every_sample(tmp_path):
    sc = _scenario(name="dead", faults={"dropout_rate": 1.0}, max_invalid_samples=30)
    res, summary = run_scenario(sc, tmp_path, figures=False)
    assert summary["status"] == "sensor_fault" and res.n == 30 and summary["dropped_samples"] == 30
    _compare_prefix(sc, tmp_path, "dead", run_online(sc.loop, sc.seed))


def test_an_exception_midway_keeps_the_completed_samples(tmp_path):
    sc = _scenario(name="crash", **FROZEN)

    def callback(k, n):
        if k == 456:
            raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):
        run_scenario(sc, tmp_path, callback=callback)
    full = tmp_path / "full.csv"
    write_timeseries(full, run_online(sc.loop, sc.seed))
    lines = (tmp_path / "crash.csv").read_bytes().splitlines(keepends=True)
    expected = full.read_bytes().splitlines(keepends=True)
    # Every sample completed before the one being logged when it failed, none half-written.
    assert len(lines) == 1 + 456 and lines == expected[: len(lines)]


def test_cli_run_streams_the_time_series(tmp_path):
    from genfuzzy.cli import main

    scenario = tmp_path / "s.toml"
    scenario.write_text(
        "duration = 8.0\nlog_every = 3\n[reference]\nperiod = 4.0\n[identifier]\nwindow = 40\nwarm_generations = 3\n"
        "[excitation]\nduration = 10.0\n"
    )
    assert main(["run", str(scenario), "--out", str(tmp_path / "out")]) == 0
    data = json.loads((tmp_path / "out" / "summary.json").read_text())
    s = data["scenarios"]["s"]
    assert data["complete"] and s["samples"] == 160 and s["log_every"] == 3
    assert read_timeseries(tmp_path / "out" / "s.csv")["time"].size == 160


# ------------------------------------------------------------------------------- the accumulators
def test_period_sums_do_not_depend_on_the_chunks():
    rng = np.random.default_rng(3)
    t = np.arange(1234) * 0.05
    e = rng.normal(size=t.size)
    whole = metrics.PeriodSums(4.0, 0.05)
    whole.add(t, e)
    for cuts in ([1], [80, 81, 82], sorted(rng.choice(np.arange(1, t.size), 40, replace=False))):
        parts = metrics.PeriodSums(4.0, 0.05)
        for a, b in zip([0, *cuts], [*cuts, t.size], strict=True):
            parts.add(t[a:b], e[a:b])
        assert parts.sums == whole.sums and parts.counts == whole.counts
        for x, y in zip(parts.full_periods(), whole.full_periods(), strict=True):
            np.testing.assert_array_equal(x, y)


def test_tracking_from_sums_equals_tracking_metrics_on_arrays():
    rng = np.random.default_rng(4)
    t = 0.3 + np.arange(700) * 0.05
    y, yr = rng.normal(size=t.size), rng.normal(size=t.size)
    sums = metrics.PeriodSums(2.0, 0.05)
    for a in range(0, t.size, 97):
        sums.add(t[a : a + 97], (y - yr)[a : a + 97])
    arrays = metrics.tracking_metrics(t, y, yr, 2.0, [10.0, 20.0])
    streamed = metrics.tracking_from_sums(sums, [10.0, 20.0])
    assert streamed.keys() == arrays.keys()
    for key, value in arrays.items():
        if key == "period_rmse":
            np.testing.assert_allclose(streamed[key], value, rtol=1e-12, atol=0)
        else:
            assert streamed[key] == pytest.approx(value, rel=1e-12), key
    assert arrays["period_rmse"][0][0] == 2.0  # the partial first period is left out
    c = metrics.change_metrics(t, y, yr, 2.0, 20.0, None, arrays["rmse_nominal"])
    assert metrics.change_from_sums(sums, 20.0, None, arrays["rmse_nominal"]) == pytest.approx(c, rel=1e-12)


def test_period_sums_reject_chunks_out_of_order():
    sums = metrics.PeriodSums(1.0, 0.1)
    sums.add(np.array([0.0, 0.1]), np.zeros(2))
    with pytest.raises(ValueError, match="follow each other"):
        sums.add(np.array([0.1]), np.zeros(1))


def test_too_short_for_a_period_is_a_value_error():
    sums = metrics.PeriodSums(1.0, 0.1)
    sums.add(np.array([0.0]), np.zeros(1))
    with pytest.raises(ValueError, match="at least 2 samples"):
        metrics.tracking_from_sums(sums)
    sums.add(np.array([0.1, 0.2]), np.zeros(2))
    with pytest.raises(ValueError, match="no full reference period"):
        metrics.tracking_from_sums(sums)


def test_merged_voltage_metrics_equal_the_whole():
    u = np.array([1.0, -5.0, 2.0, 7.0, -7.5, 0.0])
    for limit in (None, 5.0):
        merged = None
        for part in (u[:1], u[1:4], u[4:]):
            merged = metrics.merge_voltage_metrics(merged, metrics.voltage_metrics(part, limit))
        assert merged == metrics.voltage_metrics(u, limit)
    nan = metrics.merge_voltage_metrics(
        metrics.voltage_metrics(u), metrics.voltage_metrics(np.array([np.nan]))
    )
    assert math.isnan(nan["max_abs_voltage"])


@pytest.mark.parametrize("bad", [0, -1, 2.5, True])
def test_stream_log_rejects_a_bad_log_every(bad):
    with pytest.raises(ValueError, match="log_every"):
        StreamLog(None, log_every=bad)


def test_in_memory_result_is_unchanged():
    """The default sink keeps the whole RunResult: every sample, no accumulators."""
    sc = _scenario(duration=12.0, **FROZEN)
    res = run_online(sc.loop, sc.seed)
    assert res.samples is None and res.stats is None and res.log_every == 1 and res.t.size == res.n == 240
    assert dataclasses.replace(res).n == 240
