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

One definition, two sources. Every period RMSE is ``sqrt(sum / count)`` of the squared error's
per-period sum and sample count, accumulated by :class:`PeriodSums` (in time order, each period's
sum added up sample by sample, so the result does not depend on how the samples were split into
chunks). The array functions below (:func:`tracking_metrics`, :func:`change_metrics`) feed their
arrays through it in one chunk; a streamed run feeds it chunk by chunk as the samples are logged
and gets the same numbers from :func:`tracking_from_sums` and :func:`change_from_sums`, with
memory proportional to the number of periods, not of samples. Likewise :func:`voltage_metrics`
of a whole array equals :func:`merge_voltage_metrics` of its chunks' values.
"""

from __future__ import annotations

import math
import statistics

import numpy as np

__all__ = [
    "TRACKING_KEYS",
    "SUMMARY_KEYS",
    "rmse",
    "period_windows",
    "PeriodSums",
    "tracking_metrics",
    "tracking_from_sums",
    "change_metrics",
    "change_from_sums",
    "voltage_metrics",
    "merge_voltage_metrics",
    "over_seeds",
    "seed_statistics",
]

#: The tracking metrics of a run summary: RMSEs in rad, the recovery time in s.
TRACKING_KEYS = ("rmse_nominal", "rmse_after_change", "rmse_final", "recovery_time_s")
#: The metrics a summary is compared by across runs (tables, sweeps): tracking, the largest
#: voltage (V) and the loop's wall time per sample (ms: mean, 99th percentile).
SUMMARY_KEYS = (*TRACKING_KEYS, "max_abs_voltage", "ms_per_sample", "sample_ms_p99")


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


class PeriodSums:
    """Per-period sums of the squared tracking error and sample counts, fed in time order.

    Parameters
    ----------
    period : float
        Reference period in s, at least ``dt``.
    dt : float
        Sample interval in s (> 0): sets the boundary tolerance ``1e-6 dt`` and, with the first
        and last sample times, which periods are full (see the module docstring).
    start : float
        Start of period ``k = 0`` in s.

    Call :meth:`add` with consecutive chunks of sample times and errors (any chunk sizes); the
    state is a few numbers per period touched, so a run of any length fits in little memory.
    """

    def __init__(self, period: float, dt: float, start: float = 0.0):
        dt = float(dt)
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be finite and > 0; got {dt!r}")
        self.period = _check_period(period, dt)
        self.dt = dt
        self.start = float(start)
        self.tol = 1e-6 * dt
        self.sums: dict[int, float] = {}
        self.counts: dict[int, int] = {}
        self.n = 0
        self.t_first = math.nan
        self.t_last = math.nan

    def add(self, t: np.ndarray, error: np.ndarray) -> None:
        """Accumulate samples at times ``t`` (increasing, after the previous chunk's) with ``error``."""
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        e2 = np.asarray(error, dtype=np.float64).reshape(-1) ** 2
        if t.shape != e2.shape:
            raise ValueError(f"t and error must have the same shape; got {t.shape} and {e2.shape}")
        if t.size == 0:
            return
        if self.n and not t[0] > self.t_last:
            raise ValueError("chunks must follow each other in time")
        # Sample i is in period k when start + k period - tol <= t[i] < start + (k + 1) period - tol
        # (the boundaries of _full_periods, computed by the same expression).
        m0 = int(np.floor((t[0] - self.start) / self.period)) - 1
        m = np.arange(m0, int(np.floor((t[-1] - self.start) / self.period)) + 3)
        bounds = self.start + m * self.period - self.tol
        k = m0 + np.searchsorted(bounds, t, side="right") - 1
        cuts = np.flatnonzero(np.diff(k)) + 1
        for a, b in zip(np.r_[0, cuts], np.r_[cuts, t.size], strict=True):
            j = int(k[a])
            if j < 0:  # before the first period
                continue
            # cumsum adds in order: the same sum whether the period came in one chunk or several.
            self.sums[j] = float(np.cumsum(np.r_[self.sums.get(j, 0.0), e2[a:b]])[-1])
            self.counts[j] = self.counts.get(j, 0) + int(b - a)
        if not self.n:
            self.t_first = float(t[0])
        self.t_last = float(t[-1])
        self.n += int(t.size)

    def full_periods(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Starts (s), ends (s) and RMSEs of the full periods so far, shape (K,) each."""
        if self.n < 2:
            empty = np.zeros(0)
            return empty, empty, empty
        tol, period, start = self.tol, self.period, self.start
        k_first = max(0, int(np.ceil((self.t_first - tol - start) / period)))
        k_last = int(np.floor((self.t_last + self.dt + tol - start) / period)) - 1
        k = np.arange(k_first, k_last + 1)
        starts = start + k * period
        ends = start + (k + 1) * period
        values = np.array(
            [math.sqrt(self.sums[j] / self.counts[j]) if self.counts.get(j) else math.nan for j in k.tolist()]
        )
        return starts, ends, values.reshape(-1)


def _sums_of(t: np.ndarray, dt: float, error: np.ndarray, period: float, start: float) -> PeriodSums:
    sums = PeriodSums(period, dt, start)
    sums.add(t, error)
    return sums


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
    sums = _sums_of(t, dt, error, period, first_period_start)
    return change_from_sums(
        sums,
        change_time,
        end_time,
        rmse_nominal,
        recovery_factor=recovery_factor,
        recovery_atol=recovery_atol,
    )


def change_from_sums(
    sums: PeriodSums,
    change_time: float,
    end_time: float | None,
    rmse_nominal: float,
    *,
    recovery_factor: float = 2.0,
    recovery_atol: float = 0.0,
) -> dict:
    """:func:`change_metrics` of the samples accumulated in ``sums`` (same arguments, same dict)."""
    _check_recovery(recovery_factor, recovery_atol)
    if not (np.isfinite(rmse_nominal) and rmse_nominal >= 0):
        raise ValueError(f"rmse_nominal must be finite and >= 0; got {rmse_nominal!r}")
    end_time = np.inf if end_time is None else float(end_time)
    if not float(change_time) <= end_time:
        raise ValueError(f"end_time must be None or >= change_time; got {end_time} < {change_time}")
    starts, ends, values = sums.full_periods()
    return _change(
        starts,
        ends,
        values,
        sums.tol,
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
    sums = _sums_of(t, dt, error, period, first_period_start)
    return tracking_from_sums(
        sums, disturbance_times, recovery_factor=recovery_factor, recovery_atol=recovery_atol
    )


def tracking_from_sums(
    sums: PeriodSums,
    disturbance_times: tuple[float, ...] | list[float] | np.ndarray = (),
    *,
    recovery_factor: float = 2.0,
    recovery_atol: float = 0.0,
) -> dict:
    """:func:`tracking_metrics` of the samples accumulated in ``sums`` (same dict, same errors).

    The period and its first start are those ``sums`` was made with.
    """
    _check_recovery(recovery_factor, recovery_atol)
    changes = np.asarray(disturbance_times, dtype=np.float64).reshape(-1)
    if not np.all(np.isfinite(changes)) or np.any(np.diff(changes) < 0):
        raise ValueError("disturbance_times must be finite and ascending")
    period, start = sums.period, sums.start
    if sums.n < 2:
        raise ValueError(f"the run must hold at least 2 samples to measure tracking; got {sums.n}")
    starts, ends, values = sums.full_periods()
    if starts.size == 0:
        raise ValueError(
            f"the run ({sums.t_first:g} s to {sums.t_last:g} s) holds no full reference period of "
            f"{period:g} s (periods start at {start:g} s + k {period:g} s)"
        )
    tol = sums.tol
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


def merge_voltage_metrics(a: dict | None, b: dict) -> dict:
    """:func:`voltage_metrics` of two consecutive chunks joined, from each chunk's values.

    ``a`` may be None (nothing before ``b``). The maximum keeps NaN, as ``np.max`` does.
    """
    if a is None:
        return dict(b)
    ma, mb = a["max_abs_voltage"], b["max_abs_voltage"]
    sa, sb = a["saturated_samples"], b["saturated_samples"]
    return {
        "max_abs_voltage": float(np.max([ma, mb])),
        "saturated_samples": None if sa is None else int(sa + sb),
    }


def over_seeds(values) -> dict:
    """Median, quartiles, min, max and worst of one metric over runs (seeds).

    ``values``: numbers or None (a run that gave no value, e.g. never recovered). ``worst`` is the
    largest value, or None when any value is missing: a missing value counts as the worst.
    """
    values = list(values)
    finite = [v for v in values if v is not None]
    out = {
        "n": len(values),
        "missing": len(values) - len(finite),
        "median": None,
        "q1": None,
        "q3": None,
        "min": None,
        "max": None,
        "worst": None,
    }
    if finite:
        q1, q3 = np.percentile(finite, [25, 75])
        out.update(
            median=statistics.median(finite),
            q1=float(q1),
            q3=float(q3),
            min=min(finite),
            max=max(finite),
            worst=max(finite) if len(finite) == len(values) else None,
        )
    return out


def seed_statistics(summaries: dict, key: str) -> dict:
    """Median and worst (:func:`over_seeds`) of one metric per scenario over its seeds.

    ``summaries``: run name (``name@seedN``) -> summary; returns name -> ``median``, ``worst``,
    ``n``, ``missing``.
    """
    groups: dict = {}
    for k, s in summaries.items():
        groups.setdefault(k.split("@", 1)[0], []).append(s.get(key))
    out = {}
    for name, vals in groups.items():
        st = over_seeds(vals)
        out[name] = {k: st[k] for k in ("median", "worst", "n", "missing")}
    return out
