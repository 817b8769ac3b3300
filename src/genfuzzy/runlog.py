"""Where an online run's per-sample log goes: into memory, or streamed to a CSV file.

:func:`genfuzzy.loop.run_online` writes every sample's values (the reference's as it streams it,
see :class:`genfuzzy.reference.ReferenceStream`) into columns its log sink hands out
(``sink.start(config)``), and asks the sink for the arrays of its
:class:`~genfuzzy.results.RunResult` at the end (``sink.finish(done)``).

* :class:`ArrayLog` (the default) keeps every sample in preallocated arrays: the result holds the
  whole run (about 7.5 MB per simulated hour at dt = 0.05 s).
* :class:`StreamLog` keeps a chunk of ``chunk`` samples; each full chunk is appended to the CSV
  (the columns and format of :func:`genfuzzy.experiments.write_timeseries`), added to the
  summary's accumulators (:class:`RunStats`: per reference period sums, counts, maxima) and
  decimated into the copy kept for figures (every ``log_every``-th sample). The log's memory then
  is one chunk, the decimated copy and a few numbers per reference period.
  When the run stops (complete, diverged, sensor fault, signal) the rest is written, so the CSV
  holds every sample up to the last; on an exception :meth:`StreamLog.abort` writes every sample
  that was completed.

The summary metrics come from :class:`RunStats` in both cases (for an in-memory result it is fed
the whole arrays in one chunk), so the two give the same numbers (see :mod:`genfuzzy.metrics`).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from . import metrics

__all__ = [
    "COLUMNS",
    "FIGURE_SAMPLES",
    "auto_log_every",
    "pose_angle",
    "timeseries_rows",
    "RunStats",
    "ArrayLog",
    "StreamLog",
]

#: Header of a run's time series CSV.
COLUMNS = (
    "time",
    "reference_input",
    "reference_output",
    "angle_measured",
    "angle",
    "voltage",
    "voltage_command",
    "best_cost",
    "unfired",
    "mass",
    "sensor",
)
#: The RunResult field behind each CSV column, in order.
FIELDS = ("t", "r", "yr", "y", "theta", "u", "u_command", "best_cost", "unfired", "mass", "sensor")
#: With ``log_every`` unset, a streamed run keeps at most this many samples for its figures.
FIGURE_SAMPLES = 20000
#: Samples a :class:`StreamLog` holds before it appends them to the CSV.
CHUNK = 1000


def auto_log_every(n_samples: int) -> int:
    """The smallest stride that keeps at most :data:`FIGURE_SAMPLES` of ``n_samples`` samples."""
    return max(1, math.ceil(n_samples / FIGURE_SAMPLES))


def _fmt(v) -> str | int:
    return f"{v:.10g}" if isinstance(v, float) else v


def timeseries_rows(columns: dict) -> list:
    """CSV rows (lists of strings and ints) of the samples in ``columns`` (field name -> array)."""
    cols = [
        columns[f].tolist() if f not in ("unfired", "sensor") else columns[f].astype(int).tolist()
        for f in FIELDS
    ]
    return [[_fmt(v) for v in row] for row in zip(*cols, strict=True)]


def _empty_columns(size: int) -> dict:
    """The loop's per-sample columns for ``size`` samples (costs NaN and flags 0 until written)."""
    return {
        "t": np.empty(size),
        "r": np.empty(size),
        "yr": np.empty(size),
        "y": np.empty(size),
        "theta": np.empty(size),
        "u": np.empty(size),
        "u_command": np.empty(size),
        "best_cost": np.full(size, np.nan),
        "unfired": np.zeros(size, dtype=bool),
        "mass": np.empty(size),
        "sensor": np.zeros(size, dtype=np.int8),
    }


def pose_angle(theta: np.ndarray, yr: np.ndarray, wrap: bool = True) -> np.ndarray:
    """The plant angle as a pose relative to the reference, ``yr + wrap(theta - yr)`` (rad).

    An arm that swung over the top and came round to the reference pose is at the reference
    (theta and theta + 2 pi are the same pose); the tracking metrics and figures use this.
    ``wrap = False`` (an output that is not an angle: a level, a servo's position) returns
    ``theta`` itself.
    """
    from .identification import wrap_angle

    if not wrap:
        return np.asarray(theta)
    return yr + wrap_angle(theta - yr)


class RunStats:
    """The summary's accumulators of a run, fed chunk by chunk in time order.

    ``periods`` (:class:`genfuzzy.metrics.PeriodSums` of the pose error), ``voltage``
    (:func:`genfuzzy.metrics.voltage_metrics` of the voltage command, merged), the counts of
    unfired and flagged samples, the largest ``|theta - yr|`` (full turns) and the sample count.
    """

    def __init__(self, period: float, dt: float, voltage_limit: float | None = None, wrap: bool = True):
        self.periods = metrics.PeriodSums(period, dt)
        self.wrap = wrap
        self.voltage_limit = voltage_limit
        self.voltage: dict | None = None
        self.unfired = 0
        self.sensor = [0, 0, 0, 0]
        self.max_deviation = 0.0
        self.samples = 0

    @classmethod
    def for_loop(cls, config) -> RunStats:
        from .plant import output_wraps

        return cls(config.reference.period, config.dt, config.voltage_limit, output_wraps(config.plant))

    def add(self, columns: dict) -> None:
        """Accumulate a chunk: ``columns`` maps RunResult field names to arrays of equal length."""
        t = columns["t"]
        if t.size == 0:
            return
        theta, yr = columns["theta"], columns["yr"]
        self.periods.add(t, pose_angle(theta, yr, self.wrap) - yr)
        self.voltage = metrics.merge_voltage_metrics(
            self.voltage, metrics.voltage_metrics(columns["u_command"], self.voltage_limit)
        )
        self.unfired += int(np.count_nonzero(columns["unfired"]))
        counts = np.bincount(np.asarray(columns["sensor"], dtype=np.int64), minlength=4)
        self.sensor = [a + int(b) for a, b in zip(self.sensor, counts[:4], strict=True)]
        self.max_deviation = float(np.max([self.max_deviation, np.max(np.abs(theta - yr))]))
        self.samples += int(t.size)

    @classmethod
    def from_result(cls, config, result) -> RunStats:
        """The accumulators of an in-memory result (its arrays as one chunk)."""
        stats = cls.for_loop(config)
        stats.add({f: getattr(result, f) for f in FIELDS})
        return stats


class ArrayLog:
    """Every sample in memory: the default sink (the whole run in the result's arrays)."""

    def start(self, config) -> dict:
        """The columns (field name -> array of ``config.n_samples``) the loop writes into."""
        self._cols = _empty_columns(config.n_samples)
        return self._cols

    def finish(self, done: int) -> dict:
        """The RunResult arrays of the first ``done`` samples."""
        out = {k: v[:done].copy() for k, v in self._cols.items()}
        self._cols = {}
        return out


class _Column:
    """One column of a :class:`StreamLog`'s chunk, written by absolute sample index."""

    __slots__ = ("log", "data")

    def __init__(self, log: StreamLog, data: np.ndarray):
        self.log = log
        self.data = data

    def __setitem__(self, k: int, value) -> None:
        log = self.log
        if k >= log.base + log.chunk:  # the first value of a new chunk: the previous one is done
            log._flush(log.base + log.chunk)
        self.data[k - log.base] = value
        if k >= log.high:
            log.high = k + 1

    def __getitem__(self, k: int):
        return self.data[k - self.log.base]


class StreamLog:
    """Stream the per-sample log to a CSV file; keep accumulators and a decimated copy.

    Parameters
    ----------
    path : path or None
        CSV file to write (created or truncated at the start of the run); None: no file, only the
        summary's accumulators and the decimated copy.
    log_every : int or None
        Keep every ``log_every``-th sample (0, log_every, 2 log_every, ...) in the result's
        arrays, for figures; None: :func:`auto_log_every` of the run's length.
    chunk : int
        Samples held before they are appended to the file and the accumulators.

    After the run, the result's ``stats`` holds the :class:`RunStats` of every sample,
    ``samples`` the number of samples, ``log_every`` the stride and ``timeseries`` the CSV path.
    """

    def __init__(self, path=None, *, log_every: int | None = None, chunk: int = CHUNK):
        if log_every is not None and (
            isinstance(log_every, bool) or int(log_every) != log_every or log_every < 1
        ):
            raise ValueError(f"log_every must be None or an integer >= 1, got {log_every!r}")
        if int(chunk) != chunk or chunk < 1:
            raise ValueError(f"chunk must be an integer >= 1, got {chunk!r}")
        self.path = None if path is None else Path(path)
        self.log_every = log_every
        self.chunk = int(chunk)
        self.base = 0
        self.high = 0
        self.stats: RunStats | None = None
        self._fh = None
        self._writer = None
        self._kept: list[dict] = []

    def start(self, config) -> dict:
        """The columns (field name -> column of one chunk, indexed by sample) the loop writes into."""
        self.stride = auto_log_every(config.n_samples) if self.log_every is None else int(self.log_every)
        self.stats = RunStats.for_loop(config)
        c = self.chunk
        self._buf = _empty_columns(c)
        self.base = self.high = 0
        self._kept = []
        if self.path is not None:
            self._fh = open(self.path, "w", newline="")
            self._writer = csv.writer(self._fh)
            self._writer.writerow(COLUMNS)
            self._fh.flush()
        return {k: _Column(self, v) for k, v in self._buf.items()}

    def _flush(self, stop: int) -> None:
        """Write samples ``base .. stop - 1`` (all complete) and start the next chunk at ``stop``."""
        m = stop - self.base
        if m > 0:
            cols = {k: v[:m] for k, v in self._buf.items()}
            if self._writer is not None:
                self._writer.writerows(timeseries_rows(cols))
                self._fh.flush()
            self.stats.add(cols)
            first = (-self.base) % self.stride
            if first < m:
                self._kept.append({k: v[first : m : self.stride].copy() for k, v in cols.items()})
        self.base = stop
        self._buf["best_cost"][:] = np.nan
        self._buf["unfired"][:] = False
        self._buf["sensor"][:] = 0

    def _close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = self._writer = None

    def finish(self, done: int) -> dict:
        """Write the last samples, close the file; the RunResult arrays (decimated) and extras."""
        self._flush(done)
        self._close()
        kept = self._kept
        out = {
            f: np.concatenate([part[f] for part in kept])
            if kept
            else np.zeros(0, dtype=self._buf[f].dtype if f in self._buf else float)
            for f in FIELDS
        }
        self._kept = []
        out.update(samples=done, log_every=self.stride, stats=self.stats, timeseries=self.path)
        return out

    def abort(self) -> None:
        """After an exception in the run: write every completed sample and close the file."""
        if self.stats is None:
            return
        # The highest sample written to may be incomplete; the ones before it are done.
        self._flush(max(self.base, self.high - 1))
        self._close()
