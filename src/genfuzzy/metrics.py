"""Tracking metrics of a run: RMSE per reference period, nominal error, recovery after a change.

The paper judges its controller by eye (Figs. 10-16: the plant output tracking the reference
model before a mass change, the bad tracking right after it, and the tracking again after the
identifier has converged). These functions put numbers on the same three moments. They take plain
arrays: time ``t`` (N,) in s, plant output ``y`` (N,), reference-model output ``yr`` (N,) and
voltage ``u`` (N,).

Alignment. The reference is a square wave that starts at ``first_period_start`` (0 s by default),
so its periods are ``[first_period_start + k period, first_period_start + (k + 1) period)`` for
``k = 0, 1, ...``; time before ``first_period_start`` belongs to no period. A period is *full* if
the samples cover it: ``t[0] <= start`` and ``t[-1] >= end - dt``, where ``dt`` is the mean sample
interval (with uniform sampling, a run of ``n period / dt`` samples from 0 holds ``n`` full
periods). Sample ``i`` belongs to the period whose half-open interval holds ``t[i]``; times within
``1e-6 dt`` of a boundary count as on it, so accumulated rounding in ``t`` cannot move a sample
across. Only full periods are ever measured: a window after a change starts at the first period
boundary at or after the change, so a change in mid-period leaves that period out of both the
"before" and the "after" measurements.
"""

from __future__ import annotations

import numpy as np

__all__ = ["rmse", "period_windows", "tracking_metrics", "change_metrics", "voltage_metrics"]


def rmse(a: np.ndarray, b: np.ndarray) -> float:
    """Root-mean-square of ``a - b`` (same shape, not empty)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape != b.shape:
        raise ValueError(f"rmse needs arrays of the same shape; got {a.shape} and {b.shape}")
    if a.size == 0:
        raise ValueError("rmse needs at least one sample")
    return float(np.sqrt(np.mean((a - b) ** 2)))


def _check_time(t: np.ndarray) -> tuple[np.ndarray, float]:
    t = np.asarray(t, dtype=np.float64)
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"t must be a 1-D array of at least 2 sample times; got shape {t.shape}")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise ValueError("t must be finite and strictly increasing")
    return t, (t[-1] - t[0]) / (t.size - 1)


def _check_period(period: float, dt: float) -> float:
    period = float(period)
    if not np.isfinite(period) or period < dt * (1 - 1e-6):
        raise ValueError(f"period must be finite and at least the sample interval {dt:g} s; got {period!r}")
    return period


def _full_periods(
    t: np.ndarray, dt: float, period: float, start: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Starts, ends (s) and index ranges ``[i0, i1)`` of the full periods, shape (K,) each."""
    tol = 1e-6 * dt
    k_first = max(0, int(np.ceil((t[0] - tol - start) / period)))
    k_last = int(np.floor((t[-1] + dt + tol - start) / period)) - 1
    k = np.arange(k_first, k_last + 1)
    starts = start + k * period
    ends = start + (k + 1) * period
    i0 = np.searchsorted(t, starts - tol, side="left")
    i1 = np.searchsorted(t, ends - tol, side="left")
    return starts, ends, i0, i1


def period_windows(t: np.ndarray, period: float, start: float = 0.0) -> list[tuple[int, int]]:
    """Index ranges ``(i0, i1)`` of the full periods ``[start + k period, start + (k + 1) period)``.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times in s, strictly increasing, ``N >= 2``.
    period : float
        Reference period in s, at least the sample interval.
    start : float
        Start of period ``k = 0`` in s; no period starts before it.

    Returns
    -------
    list of (int, int)
        ``t[i0:i1]`` are the samples of one full period (see the module docstring); in time order,
        possibly empty.
    """
    t, dt = _check_time(t)
    period = _check_period(period, dt)
    _, _, i0, i1 = _full_periods(t, dt, period, float(start))
    return [(int(a), int(b)) for a, b in zip(i0, i1, strict=True)]


def _check_signals(t, y, yr) -> tuple[np.ndarray, float, np.ndarray]:
    t, dt = _check_time(t)
    y = np.asarray(y, dtype=np.float64)
    yr = np.asarray(yr, dtype=np.float64)
    if y.shape != t.shape or yr.shape != t.shape:
        raise ValueError(f"y and yr must have the shape of t {t.shape}; got {y.shape} and {yr.shape}")
    return t, dt, y - yr


def _period_rmse(error: np.ndarray, i0: np.ndarray, i1: np.ndarray) -> np.ndarray:
    return np.array([np.sqrt(np.mean(error[a:b] ** 2)) for a, b in zip(i0, i1, strict=True)])


def _change(
    starts, ends, values, tol, change_time, end_time, rmse_nominal, recovery_factor, recovery_atol
) -> dict:
    threshold = max(recovery_factor * rmse_nominal, recovery_atol)
    after = (starts >= change_time - tol) & (ends <= end_time + tol)
    e, v = ends[after], values[after]
    result = {
        "rmse_after_change": None,
        "rmse_final": None,
        "recovery_time_s": None,
        "recovery_threshold": threshold,
    }
    if v.size == 0:
        return result
    result["rmse_after_change"] = float(v[0])
    result["rmse_final"] = float(v[-1])
    # NaN (a diverged run) counts as above the threshold.
    above = np.flatnonzero(~(v <= threshold))
    j = 0 if above.size == 0 else above[-1] + 1
    if j < v.size:
        result["recovery_time_s"] = float(e[j] - change_time)
    return result


def _check_recovery(recovery_factor: float, recovery_atol: float) -> None:
    if not (np.isfinite(recovery_factor) and recovery_factor >= 0):
        raise ValueError(f"recovery_factor must be finite and >= 0; got {recovery_factor!r}")
    if not (np.isfinite(recovery_atol) and recovery_atol >= 0):
        raise ValueError(f"recovery_atol must be finite and >= 0; got {recovery_atol!r}")


def change_metrics(
    t: np.ndarray,
    y: np.ndarray,
    yr: np.ndarray,
    period: float,
    change_time: float,
    end_time: float | None,
    rmse_nominal: float,
    *,
    first_period_start: float = 0.0,
    recovery_factor: float = 2.0,
    recovery_atol: float = 0.0,
) -> dict:
    """Tracking after one change, up to the next change (or the end of the run).

    The periods considered are the full periods that start at or after ``change_time`` and end at
    or before ``end_time``.

    Parameters
    ----------
    t, y, yr : ndarray, shape (N,)
        Time (s), plant output and reference-model output.
    period : float
        Reference period in s.
    change_time : float
        Time of the change in s.
    end_time : float or None
        The next change time in s, or None for the end of the run.
    rmse_nominal : float
        The undisturbed RMSE the recovery is measured against, ``>= 0``.
    first_period_start : float
        Start of the reference's first period in s.
    recovery_factor, recovery_atol : float
        Recovered means a period RMSE ``<= max(recovery_factor * rmse_nominal, recovery_atol)``
        (default ``2 rmse_nominal``; with a zero nominal error that is exact zero, hence the
        absolute floor ``recovery_atol``).

    Returns
    -------
    dict
        ``rmse_after_change``: RMSE over the first period considered; ``rmse_final``: over the last
        one; ``recovery_time_s``: from ``change_time`` to the end of the first period considered
        whose RMSE and every later one's are at most the threshold (so its least value is the
        time to the end of the first full period after the change); ``recovery_threshold``. The
        first three are None if no period is considered, ``recovery_time_s`` also if the error
        never settles below the threshold.
    """
    t, dt, error = _check_signals(t, y, yr)
    period = _check_period(period, dt)
    _check_recovery(recovery_factor, recovery_atol)
    if not (np.isfinite(rmse_nominal) and rmse_nominal >= 0):
        raise ValueError(f"rmse_nominal must be finite and >= 0; got {rmse_nominal!r}")
    end_time = np.inf if end_time is None else float(end_time)
    if not float(change_time) <= end_time:
        raise ValueError(f"end_time must be None or >= change_time; got {end_time} < {change_time}")
    starts, ends, i0, i1 = _full_periods(t, dt, period, float(first_period_start))
    values = _period_rmse(error, i0, i1)
    return _change(
        starts,
        ends,
        values,
        1e-6 * dt,
        float(change_time),
        end_time,
        float(rmse_nominal),
        recovery_factor,
        recovery_atol,
    )


def tracking_metrics(
    t: np.ndarray,
    y: np.ndarray,
    yr: np.ndarray,
    period: float,
    disturbance_times: tuple[float, ...] | list[float] | np.ndarray = (),
    *,
    first_period_start: float = 0.0,
    recovery_factor: float = 2.0,
    recovery_atol: float = 0.0,
) -> dict:
    """Nominal tracking, tracking right after the first change, recovery, and final tracking.

    Parameters
    ----------
    t, y, yr : ndarray, shape (N,)
        Time (s), plant output and reference-model output.
    period : float
        Reference period in s.
    disturbance_times : sequence of float
        Change times in s, ascending (empty: an undisturbed run).
    first_period_start : float
        Start of the reference's first period in s.
    recovery_factor, recovery_atol : float
        As in :func:`change_metrics`.

    Returns
    -------
    dict
        ``rmse_nominal``: RMSE of ``y - yr`` over the last full period that ends at or before the
        first change (without changes: the last full period of the run).
        ``rmse_after_change``: over the first full period that starts at or after the first change.
        ``recovery_time_s``: from the first change to the end of the first full period after it
        whose RMSE, and that of every later full period before the second change (or the end), is
        at most ``max(recovery_factor * rmse_nominal, recovery_atol)``.
        ``rmse_final``: over the last full period of the run.
        ``recovery_threshold``: that threshold.
        ``period_rmse``: list of ``(start_s, rmse)`` of every full period.
        Without changes ``rmse_after_change`` and ``recovery_time_s`` are None (and
        ``recovery_threshold`` too); with changes they are None if the run ends before a full period
        after the first change, ``recovery_time_s`` also if the error never settles.

    Raises
    ------
    ValueError
        If the run holds no full period, or no full period ends at or before the first change
        (the nominal error, and so the recovery threshold, would be undefined).
    """
    t, dt, error = _check_signals(t, y, yr)
    period = _check_period(period, dt)
    _check_recovery(recovery_factor, recovery_atol)
    changes = np.asarray(disturbance_times, dtype=np.float64).reshape(-1)
    if not np.all(np.isfinite(changes)) or np.any(np.diff(changes) < 0):
        raise ValueError("disturbance_times must be finite and ascending")
    start = float(first_period_start)
    starts, ends, i0, i1 = _full_periods(t, dt, period, start)
    if starts.size == 0:
        raise ValueError(
            f"the run ({t[0]:g} s to {t[-1]:g} s) holds no full reference period of {period:g} s "
            f"(periods start at {start:g} s + k {period:g} s)"
        )
    values = _period_rmse(error, i0, i1)
    tol = 1e-6 * dt
    result = {
        "rmse_nominal": float(values[-1]),
        "rmse_after_change": None,
        "recovery_time_s": None,
        "rmse_final": float(values[-1]),
        "recovery_threshold": None,
        "period_rmse": [(float(s), float(v)) for s, v in zip(starts, values, strict=True)],
    }
    if changes.size == 0:
        return result
    before = np.flatnonzero(ends <= changes[0] + tol)
    if before.size == 0:
        raise ValueError(
            f"no full reference period of {period:g} s ends at or before the first disturbance at "
            f"{changes[0]:g} s, so the nominal RMSE is undefined"
        )
    nominal = float(values[before[-1]])
    end_time = changes[1] if changes.size > 1 else np.inf
    change = _change(starts, ends, values, tol, changes[0], end_time, nominal, recovery_factor, recovery_atol)
    result.update(
        rmse_nominal=nominal,
        rmse_after_change=change["rmse_after_change"],
        recovery_time_s=change["recovery_time_s"],
        recovery_threshold=change["recovery_threshold"],
    )
    return result


def voltage_metrics(u: np.ndarray, limit: float | None = None) -> dict:
    """Largest voltage magnitude and, given a limit, the number of saturated samples.

    Parameters
    ----------
    u : ndarray, shape (N,)
        Voltage in V, not empty.
    limit : float, optional
        Saturation limit in V, ``> 0``; a sample is saturated when ``|u| >= limit``.

    Returns
    -------
    dict
        ``max_abs_voltage`` (V; NaN if ``u`` holds NaN) and ``saturated_samples`` (int, None
        without a limit).
    """
    u = np.asarray(u, dtype=np.float64)
    if u.size == 0:
        raise ValueError("u must hold at least one sample")
    saturated = None
    if limit is not None:
        if not (np.isfinite(limit) and limit > 0):
            raise ValueError(f"limit must be None or finite and > 0; got {limit!r}")
        saturated = int(np.count_nonzero(np.abs(u) >= limit))
    return {"max_abs_voltage": float(np.max(np.abs(u))), "saturated_samples": saturated}
