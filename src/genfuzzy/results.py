"""The result of an online run: its time series and status, the per-sample wall times, and
saving and loading (an NPZ file of the arrays beside a JSON file of the rest)."""

from __future__ import annotations

import bisect
import json
import math
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

__all__ = ["RunResult", "SampleTimes", "SAMPLE_TIME_KEYS"]

#: Format tag of a saved :class:`RunResult`.
RESULT_FORMAT = "genfuzzy.RunResult/1"
#: The array fields of :class:`RunResult`, in order.
ARRAY_FIELDS = ("t", "y", "theta", "yr", "r", "u", "u_command", "best_cost", "unfired", "mass", "sensor")


#: The summary keys of :meth:`SampleTimes.summary` (one list: the summary, its placeholder for a
#: result without timer, and the wall-clock keys the tests leave out all read it).
SAMPLE_TIME_KEYS = ("sample_ms_median", "sample_ms_p99", "sample_ms_max", "overrun_samples")


class SampleTimes:
    """Wall time of every sample of the online loop, in bounded memory: a histogram on fixed
    geometric bins (1 us to 100 s, 800 bins, each 2.3 % wide), the largest time, and the samples
    that took longer than the sample period ``dt`` (overruns: an online controller late).

    A sample's time runs from the start of its loop iteration to the start of the next (the
    plant step, the identifier's generations, the controller, logging, callbacks: all of it).
    :meth:`quantile` returns the upper edge of the bin holding the quantile (capped at the
    largest time), so it is never below the exact order statistic and at most one bin (2.3 %)
    above it (tested against a sorted list).
    """

    EDGES = np.geomspace(1e-6, 100.0, 801)

    def __init__(self, dt: float):
        self.dt = float(dt)
        self._edges = self.EDGES.tolist()
        self.counts = [0] * (len(self._edges) + 1)  # up to 1 us, the 800 bins, above 100 s
        self.n = 0
        self.max = 0.0
        self.overruns = 0

    def add(self, seconds: float) -> None:
        self.counts[bisect.bisect_left(self._edges, seconds)] += 1
        self.n += 1
        if seconds > self.max:
            self.max = seconds
        if seconds > self.dt:
            self.overruns += 1

    def quantile(self, q: float) -> float | None:
        """An upper bound (within one bin, 2.3 %) of the q-quantile in s; None without samples."""
        if self.n == 0:
            return None
        rank = max(1, math.ceil(q * self.n))  # the rank-th smallest time
        seen = 0
        for i, c in enumerate(self.counts):
            seen += c
            if seen >= rank:
                return min(self._edges[i], self.max) if i < len(self._edges) else self.max
        return self.max

    def state(self) -> dict:
        """The timer's counts as plain values (:meth:`from_state` rebuilds it)."""
        return {
            "dt": self.dt,
            "counts": list(self.counts),
            "n": self.n,
            "max": self.max,
            "overruns": self.overruns,
        }

    @classmethod
    def from_state(cls, state: dict) -> SampleTimes:
        timer = cls(state["dt"])
        if len(state["counts"]) != len(timer.counts):
            raise ValueError("sample_times: the histogram has another number of bins")
        timer.counts = [int(c) for c in state["counts"]]
        timer.n, timer.max, timer.overruns = int(state["n"]), float(state["max"]), int(state["overruns"])
        return timer

    def summary(self) -> dict:
        """Milliseconds: median, 99th percentile (upper bounds, see :meth:`quantile`), max; and
        the overrun count."""

        def ms(v):
            return None if v is None else 1e3 * v

        values = (
            ms(self.quantile(0.5)),
            ms(self.quantile(0.99)),
            ms(self.max) if self.n else None,
            self.overruns,
        )
        return dict(zip(SAMPLE_TIME_KEYS, values, strict=True))


@dataclass(frozen=True)
class RunResult:
    """Time series and status of one online run (arrays of length ``n`` = samples completed).

    ``y`` is the measured angle, ``theta`` the true one, ``yr`` the reference-model output, ``r``
    the reference input, ``u`` the applied voltage, ``u_command`` the controller's output before
    saturation, ``best_cost`` the identifier's best cost after each sample (V^2), ``unfired``
    whether the controller's rules all failed to fire at that sample (fallback used), ``mass``
    the plant mass in force.

    From a streamed run (:class:`~genfuzzy.runlog.StreamLog`) the arrays hold every
    ``log_every``-th sample only; ``samples`` is then the number completed, ``stats`` the
    summary's accumulators over every sample (:class:`~genfuzzy.runlog.RunStats`) and
    ``timeseries`` the CSV file holding every sample (or None).
    """

    t: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    yr: np.ndarray
    r: np.ndarray
    u: np.ndarray
    u_command: np.ndarray
    best_cost: np.ndarray
    unfired: np.ndarray
    mass: np.ndarray
    sensor: np.ndarray
    status: str
    status_sample: int | None
    reason: str
    seconds: float
    loop_seconds: float
    warm_start: dict
    samples: int | None = None
    log_every: int = 1
    stats: object = None
    timeseries: object = None
    catch_samples: int = 0
    detections: tuple = ()
    sample_times: SampleTimes | None = None

    @property
    def n(self) -> int:
        """Samples completed (the arrays hold every ``log_every``-th of them)."""
        return int(self.t.size) if self.samples is None else int(self.samples)

    @property
    def ms_per_sample(self) -> float:
        return 1e3 * self.loop_seconds / max(self.n, 1)

    def save(self, path) -> Path:
        """Write the result to ``path`` (``.npz``, the arrays) and ``path`` with suffix ``.json``
        (status, warm start, detections, sample times). A streamed result is refused: its arrays
        hold only every ``log_every``-th sample, and its CSV file already holds every sample."""
        if self.stats is not None:
            raise ValueError(
                f"a streamed run's result is not saved (its arrays hold every {self.log_every}-th "
                f"sample); its time series is in {self.timeseries}"
            )
        path = Path(path).with_suffix(".npz")
        np.savez(path, **{f: getattr(self, f) for f in ARRAY_FIELDS})
        times = self.sample_times
        meta = {
            "format": RESULT_FORMAT,
            "status": self.status,
            "status_sample": self.status_sample,
            "reason": self.reason,
            "seconds": self.seconds,
            "loop_seconds": self.loop_seconds,
            "warm_start": self.warm_start,
            "samples": self.samples,
            "log_every": self.log_every,
            "catch_samples": self.catch_samples,
            "detections": list(self.detections),
            "sample_times": None if times is None else times.state(),
        }
        path.with_suffix(".json").write_text(json.dumps(meta, indent=1, allow_nan=True))
        return path

    @classmethod
    def load(cls, path) -> RunResult:
        """Read a result written by :meth:`save`; a file of another format is refused."""
        path = Path(path).with_suffix(".npz")
        try:
            meta = json.loads(path.with_suffix(".json").read_text())
        except (OSError, ValueError) as exc:
            raise ValueError(f"cannot read {path.with_suffix('.json')}: {exc}") from None
        if not isinstance(meta, dict) or meta.get("format") != RESULT_FORMAT:
            raise ValueError(f"{path.with_suffix('.json')} is not a saved RunResult ({RESULT_FORMAT})")
        with np.load(path, allow_pickle=False) as data:
            if set(data.files) != set(ARRAY_FIELDS):
                raise ValueError(f"{path} holds arrays {sorted(data.files)}, expected {list(ARRAY_FIELDS)}")
            arrays = {f: data[f] for f in ARRAY_FIELDS}
        times = meta.pop("sample_times")
        meta.pop("format")
        meta["detections"] = tuple(meta["detections"])
        known = {f.name for f in fields(cls)}
        if not set(meta) <= known:
            raise ValueError(f"{path.with_suffix('.json')} has unknown keys {sorted(set(meta) - known)}")
        return cls(**arrays, **meta, sample_times=None if times is None else SampleTimes.from_state(times))

    def plot(self, path, *, title: str = "online run", **kwargs) -> Path:
        """Save the tracking figure (angle and voltage over time) to ``path``
        (:func:`genfuzzy.plots.plot_tracking`)."""
        from .plots import plot_tracking

        return plot_tracking(self, path, title=title, **kwargs)
