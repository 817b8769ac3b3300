"""Tests of genfuzzy.metrics against closed forms on constructed trajectories."""

import math

import numpy as np
import pytest

from genfuzzy.metrics import change_metrics, period_windows, rmse, tracking_metrics, voltage_metrics

DT = 0.05  # s
PERIOD = 4.0  # s, 80 samples


def make_run(period_errors, *, t0=0.0, start=0.0, n=None, before=100.0):
    """A run whose error in full period k is +-period_errors[k] (alternating sign by sample).

    The RMSE of period k is exactly |period_errors[k]|. Samples before ``start`` get error
    ``before``. Returns t, y, yr.
    """
    if n is None:
        n = int(round((start + len(period_errors) * PERIOD - t0) / DT))
    t = t0 + DT * np.arange(n)
    k = np.floor((t - start) / PERIOD + 1e-9).astype(int)
    sign = np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
    magnitude = np.where(k >= 0, np.asarray(period_errors, dtype=float)[np.clip(k, 0, None)], before)
    yr = np.sign(np.sin(2 * np.pi * (t - start) / PERIOD) + 0.5)
    return t, yr + sign * magnitude, yr


def brute_force_windows(t, period, start):
    """Independent oracle: group samples by period index, keep periods covered by the samples."""
    dt = (t[-1] - t[0]) / (t.size - 1)
    k = np.floor((t - start) / period + 1e-6 * dt / period).astype(int)
    windows = []
    for kk in range(0, k.max() + 1):
        idx = np.flatnonzero(k == kk)
        s, e = start + kk * period, start + (kk + 1) * period
        if idx.size and t[0] <= s + 1e-9 and t[-1] >= e - dt - 1e-9:
            windows.append((int(idx[0]), int(idx[-1]) + 1))
    return windows


# --------------------------------------------------------------------------------------------------
# rmse and windows


def test_rmse_closed_form():
    assert rmse(np.array([1.0, -1.0, 3.0, -3.0]), np.zeros(4)) == pytest.approx(math.sqrt(5.0), rel=1e-15)
    assert rmse(np.array([2.0, 2.0]), np.array([2.0, 2.0])) == 0.0
    with pytest.raises(ValueError, match="same shape"):
        rmse(np.zeros(3), np.zeros(4))
    with pytest.raises(ValueError, match="at least one sample"):
        rmse(np.zeros(0), np.zeros(0))


def test_period_windows_of_whole_periods():
    t = DT * np.arange(400)  # 0 .. 19.95 s: five full 4-s periods
    assert period_windows(t, PERIOD) == [(0, 80), (80, 160), (160, 240), (240, 320), (320, 400)]
    assert period_windows(t[:399], PERIOD) == [(0, 80), (80, 160), (160, 240), (240, 320)]
    # accumulated rounding in t does not move samples across boundaries
    t_accumulated = np.cumsum(np.full(400, DT)) - DT
    assert not np.array_equal(t_accumulated, t)
    assert period_windows(t_accumulated, PERIOD) == period_windows(t, PERIOD)


@pytest.mark.parametrize(
    ("t0", "start", "n"), [(0.0, 0.0, 400), (1.3, 0.0, 333), (0.0, 1.0, 400), (2.0, 1.0, 197)]
)
def test_period_windows_match_a_brute_force_oracle(t0, start, n):
    t = t0 + DT * np.arange(n)
    windows = period_windows(t, PERIOD, start)
    assert windows == brute_force_windows(t, PERIOD, start)
    for i0, i1 in windows:
        assert i1 - i0 == 80
        k = round((t[i0] - start) / PERIOD)
        assert t[i0] == pytest.approx(start + k * PERIOD, abs=1e-9)


def test_period_windows_start_at_the_first_boundary_inside_the_data():
    t = 1.3 + DT * np.arange(400)  # 1.3 .. 21.25 s
    windows = period_windows(t, PERIOD)
    assert [round(t[i0], 9) for i0, _ in windows] == [4.0, 8.0, 12.0, 16.0]
    assert period_windows(DT * np.arange(50), PERIOD) == []


def test_period_windows_validation():
    with pytest.raises(ValueError, match="strictly increasing"):
        period_windows(np.array([0.0, 0.1, 0.1]), PERIOD)
    with pytest.raises(ValueError, match="at least 2 sample times"):
        period_windows(np.array([0.0]), PERIOD)
    with pytest.raises(ValueError, match="period must be finite and at least the sample interval 0.05 s"):
        period_windows(DT * np.arange(10), 0.01)


# --------------------------------------------------------------------------------------------------
# tracking_metrics


def test_undisturbed_run():
    t, y, yr = make_run([0.3, 0.2, 0.1, 0.05])
    m = tracking_metrics(t, y, yr, PERIOD)
    assert m["rmse_nominal"] == pytest.approx(0.05, rel=1e-12)
    assert m["rmse_final"] == pytest.approx(0.05, rel=1e-12)
    assert m["rmse_after_change"] is None and m["recovery_time_s"] is None
    assert m["recovery_threshold"] is None
    starts, values = zip(*m["period_rmse"], strict=True)
    np.testing.assert_allclose(starts, [0.0, 4.0, 8.0, 12.0], atol=1e-12)
    np.testing.assert_allclose(values, [0.3, 0.2, 0.1, 0.05], rtol=1e-12)


def test_disturbance_in_mid_period():
    # nominal 0.1 over [4, 8); change at 9.0 s; [8, 12) straddles it and is measured by neither
    errors = [0.3, 0.1, 0.7, 0.5, 0.4, 0.15, 0.12, 0.19]
    t, y, yr = make_run(errors)
    m = tracking_metrics(t, y, yr, PERIOD, [9.0])
    assert m["rmse_nominal"] == pytest.approx(0.1, rel=1e-12)
    assert m["rmse_after_change"] == pytest.approx(0.5, rel=1e-12)  # [12, 16)
    assert m["rmse_final"] == pytest.approx(0.19, rel=1e-12)
    assert m["recovery_threshold"] == pytest.approx(0.2, rel=1e-12)
    # first period at <= 0.2 with all later ones too: [20, 24); 24 - 9 = 15 s
    assert m["recovery_time_s"] == pytest.approx(15.0, abs=1e-9)


def test_disturbance_exactly_on_a_boundary():
    errors = [0.3, 0.1, 0.7, 0.15, 0.12]
    t, y, yr = make_run(errors)
    m = tracking_metrics(t, y, yr, PERIOD, [8.0])
    assert m["rmse_nominal"] == pytest.approx(0.1, rel=1e-12)  # [4, 8) ends at the change
    assert m["rmse_after_change"] == pytest.approx(0.7, rel=1e-12)  # [8, 12) starts at it
    assert m["recovery_time_s"] == pytest.approx(16.0 - 8.0, abs=1e-9)


def test_immediate_recovery_takes_the_first_full_period():
    t, y, yr = make_run([0.1, 0.1, 0.15, 0.18, 0.1])
    m = tracking_metrics(t, y, yr, PERIOD, [5.0])
    # the least recovery time: to the end of the first full period after the change, [8, 12)
    assert m["recovery_time_s"] == pytest.approx(12.0 - 5.0, abs=1e-9)


def test_never_recovering():
    t, y, yr = make_run([0.1, 0.1, 0.5, 0.4, 0.3, 0.25])
    m = tracking_metrics(t, y, yr, PERIOD, [8.0])
    assert m["recovery_time_s"] is None
    assert m["rmse_final"] == pytest.approx(0.25, rel=1e-12)


def test_relapse_does_not_count_the_early_recovery():
    # recovered in [12, 16), relapses in [20, 24), recovered for good from [24, 28)
    errors = [0.1, 0.1, 0.9, 0.15, 0.1, 0.5, 0.2, 0.1]
    t, y, yr = make_run(errors)
    m = tracking_metrics(t, y, yr, PERIOD, [8.0])
    assert m["recovery_time_s"] == pytest.approx(28.0 - 8.0, abs=1e-9)


def test_relapse_in_the_last_period_means_no_recovery():
    t, y, yr = make_run([0.1, 0.1, 0.9, 0.15, 0.1, 0.5])
    assert tracking_metrics(t, y, yr, PERIOD, [8.0])["recovery_time_s"] is None


def test_zero_nominal_error_needs_exact_zero_unless_given_a_floor():
    t, y, yr = make_run([0.0, 0.0, 0.3, 0.0, 0.0])
    m = tracking_metrics(t, y, yr, PERIOD, [8.0])
    assert m["rmse_nominal"] == 0.0 and m["recovery_threshold"] == 0.0
    assert m["recovery_time_s"] == pytest.approx(16.0 - 8.0, abs=1e-9)
    t, y, yr = make_run([0.0, 0.0, 0.3, 1e-12, 1e-12])
    assert tracking_metrics(t, y, yr, PERIOD, [8.0])["recovery_time_s"] is None
    m = tracking_metrics(t, y, yr, PERIOD, [8.0], recovery_atol=1e-9)
    assert m["recovery_threshold"] == 1e-9
    assert m["recovery_time_s"] == pytest.approx(8.0, abs=1e-9)


def test_recovery_factor():
    t, y, yr = make_run([0.1, 0.1, 0.9, 0.25, 0.2])
    assert tracking_metrics(t, y, yr, PERIOD, [8.0])["recovery_time_s"] == pytest.approx(12.0, abs=1e-9)
    m = tracking_metrics(t, y, yr, PERIOD, [8.0], recovery_factor=3.0)
    assert m["recovery_time_s"] == pytest.approx(8.0, abs=1e-9)


def test_nan_output_never_counts_as_recovered():
    t, y, yr = make_run([0.1, 0.1, 0.9, 0.1, 0.1])
    y[t >= 18.0] = np.nan
    m = tracking_metrics(t, y, yr, PERIOD, [8.0])
    assert m["recovery_time_s"] is None
    assert math.isnan(m["rmse_final"])


def test_second_change_bounds_the_recovery_of_the_first():
    # change at 8 s, recovered from [12, 16); second change at 20 s, then bad again
    errors = [0.1, 0.1, 0.9, 0.1, 0.1, 0.8, 0.7]
    t, y, yr = make_run(errors)
    m = tracking_metrics(t, y, yr, PERIOD, [8.0, 20.0])
    assert m["recovery_time_s"] == pytest.approx(16.0 - 8.0, abs=1e-9)
    assert m["rmse_final"] == pytest.approx(0.7, rel=1e-12)
    # the per-change variant, second change: nominal 0.1 -> no recovery before the end
    c = change_metrics(t, y, yr, PERIOD, 20.0, None, m["rmse_nominal"])
    assert c["rmse_after_change"] == pytest.approx(0.8, rel=1e-12)
    assert c["rmse_final"] == pytest.approx(0.7, rel=1e-12)
    assert c["recovery_time_s"] is None


def test_change_metrics_window_between_changes():
    errors = [0.1, 0.1, 0.9, 0.3, 0.1, 0.6, 0.15, 0.1]
    t, y, yr = make_run(errors)
    # change at 9 s, next at 21 s: periods [12, 16) and [16, 20) only
    c = change_metrics(t, y, yr, PERIOD, 9.0, 21.0, 0.1)
    assert c["rmse_after_change"] == pytest.approx(0.3, rel=1e-12)
    assert c["rmse_final"] == pytest.approx(0.1, rel=1e-12)
    assert c["recovery_time_s"] == pytest.approx(20.0 - 9.0, abs=1e-9)
    assert c["recovery_threshold"] == pytest.approx(0.2, rel=1e-12)
    # a next change on a boundary keeps the period that ends at it
    c = change_metrics(t, y, yr, PERIOD, 8.0, 20.0, 0.1)
    assert c["rmse_final"] == pytest.approx(0.1, rel=1e-12)
    # no full period between the changes
    c = change_metrics(t, y, yr, PERIOD, 9.0, 15.0, 0.1)
    assert c == {
        "rmse_after_change": None,
        "rmse_final": None,
        "recovery_time_s": None,
        "recovery_threshold": 0.2,
    }
    with pytest.raises(ValueError, match="end_time must be None or >= change_time"):
        change_metrics(t, y, yr, PERIOD, 9.0, 5.0, 0.1)
    with pytest.raises(ValueError, match="rmse_nominal must be finite and >= 0"):
        change_metrics(t, y, yr, PERIOD, 9.0, None, np.nan)


def test_run_ending_before_a_full_period_after_the_change():
    t, y, yr = make_run([0.1, 0.1, 0.5], n=int(round(11.0 / DT)))  # 0 .. 10.95 s
    m = tracking_metrics(t, y, yr, PERIOD, [8.0])
    assert m["rmse_nominal"] == pytest.approx(0.1, rel=1e-12)
    assert m["rmse_after_change"] is None and m["recovery_time_s"] is None
    assert m["rmse_final"] == pytest.approx(0.1, rel=1e-12)  # [4, 8) is the last full period


def test_t_not_starting_at_zero_and_a_shifted_reference():
    # samples from 1.3 s; periods aligned to 0: [0, 4) is not covered, the first full one is [4, 8)
    t, y, yr = make_run([9.0, 0.2, 0.1, 0.6, 0.15], t0=1.3)
    m = tracking_metrics(t, y, yr, PERIOD, [12.0])
    np.testing.assert_allclose([s for s, _ in m["period_rmse"]], [4.0, 8.0, 12.0, 16.0], atol=1e-9)
    assert m["rmse_nominal"] == pytest.approx(0.1, rel=1e-12)
    assert m["recovery_time_s"] == pytest.approx(20.0 - 12.0, abs=1e-9)
    # the reference starts at 1 s; the error before it (100) is in no period
    t, y, yr = make_run([0.2, 0.1, 0.6, 0.15], start=1.0, t0=0.0)
    m = tracking_metrics(t, y, yr, PERIOD, [9.0], first_period_start=1.0)
    np.testing.assert_allclose([s for s, _ in m["period_rmse"]], [1.0, 5.0, 9.0, 13.0], atol=1e-9)
    assert m["rmse_nominal"] == pytest.approx(0.1, rel=1e-12)
    assert m["rmse_after_change"] == pytest.approx(0.6, rel=1e-12)
    assert m["recovery_time_s"] == pytest.approx(17.0 - 9.0, abs=1e-9)


def test_runs_too_short_are_errors():
    t, y, yr = make_run([0.1], n=79)  # 3.95 s of a 4-s period
    with pytest.raises(ValueError, match="holds no full reference period of 4 s"):
        tracking_metrics(t, y, yr, PERIOD)
    t, y, yr = make_run([0.1, 0.1, 0.1])
    with pytest.raises(
        ValueError, match="no full reference period of 4 s ends at or before the first disturbance at 3"
    ):
        tracking_metrics(t, y, yr, PERIOD, [3.0])


def test_tracking_metrics_validation():
    t, y, yr = make_run([0.1, 0.1])
    with pytest.raises(ValueError, match="y and yr must have the shape of t"):
        tracking_metrics(t, y[:-1], yr, PERIOD)
    with pytest.raises(ValueError, match="disturbance_times must be finite and ascending"):
        tracking_metrics(t, y, yr, PERIOD, [6.0, 5.0])
    with pytest.raises(ValueError, match="recovery_factor must be finite and >= 0"):
        tracking_metrics(t, y, yr, PERIOD, recovery_factor=-1.0)


def test_disturbance_after_the_run():
    t, y, yr = make_run([0.3, 0.2])
    m = tracking_metrics(t, y, yr, PERIOD, [100.0])
    assert m["rmse_nominal"] == pytest.approx(0.2, rel=1e-12)
    assert m["rmse_after_change"] is None and m["recovery_time_s"] is None


# --------------------------------------------------------------------------------------------------
# voltage


def test_voltage_metrics():
    u = np.array([0.0, 3.0, -12.0, 11.99, 12.0, -4.0])
    assert voltage_metrics(u) == {"max_abs_voltage": 12.0, "saturated_samples": None}
    assert voltage_metrics(u, 12.0) == {"max_abs_voltage": 12.0, "saturated_samples": 2}
    assert voltage_metrics(u, 3.0)["saturated_samples"] == 5
    with pytest.raises(ValueError, match="limit must be None or finite and > 0"):
        voltage_metrics(u, 0.0)
    with pytest.raises(ValueError, match="at least one sample"):
        voltage_metrics(np.zeros(0))
