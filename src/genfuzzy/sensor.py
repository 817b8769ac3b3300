"""The sensor: an encoder's quantization, measurement noise and delay, injected faults and the
measurement guard.

The measured angle is ``theta`` plus white noise (``noise_std`` rad), rounded to the encoder's
step ``2 pi / encoder_counts`` rad (0 counts: ideal), and read ``measurement_delay`` whole
samples late (the arm rests, measured as at sample 0, before the first reading arrives).

The guard replaces a lost (non-finite), rejected (a jump larger than ``max_jump``) or stuck
measurement by the last good one and flags its sample, so the record stays continuous while no
regressor row that uses it reaches the identifier. The inverse controller is a feedforward of the
reference, so it goes on acting while the sensor is out; only learning pauses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .settings import setting, validate

__all__ = ["FaultConfig", "Sensor", "quantize", "SENSOR_OK", "SENSOR_DROPPED", "SENSOR_SPIKE", "SENSOR_STUCK"]

#: Sensor flags per sample (:class:`~genfuzzy.results.RunResult` ``sensor``).
SENSOR_OK, SENSOR_DROPPED, SENSOR_SPIKE, SENSOR_STUCK = 0, 1, 2, 3


def quantize(theta, counts: int):
    """The angle (rad) an encoder of ``counts`` counts per revolution reads: ``theta`` rounded to
    the nearest multiple of its step ``2 pi / counts`` (``counts = 0``: ``theta`` itself)."""
    if counts <= 0:
        return theta
    step = 2.0 * math.pi / counts
    return np.round(np.asarray(theta) / step) * step if np.ndim(theta) else round(theta / step) * step


@dataclass(frozen=True)
class FaultConfig:
    """Sensor faults injected into the measurement (robustness studies; off by default).

    Each sample the measurement is lost (NaN) with probability ``dropout_rate``, or gets a spike
    of +-``spike_size`` rad with probability ``spike_rate``; from ``stuck_at`` s for ``stuck_for``
    s the sensor repeats its last value. Drawn from a random stream of their own.
    """

    dropout_rate: float = setting(0.0, low=0, high=1, doc="probability of a lost sample")
    spike_rate: float = setting(0.0, low=0, high=1, doc="probability of a spike")
    spike_size: float = setting(0.5, low=0, high=1e6, unit="rad", doc="size of a spike")
    stuck_at: float | None = setting(None, low=0, high=1e7, allow_none=True, unit="s", doc="sensor sticks")
    stuck_for: float = setting(0.0, low=0, high=1e6, unit="s", doc="how long it sticks")

    def __post_init__(self):
        validate(self, "faults.")

    @property
    def active(self) -> bool:
        return (
            self.dropout_rate > 0 or self.spike_rate > 0 or (self.stuck_at is not None and self.stuck_for > 0)
        )


class Sensor:
    """Measures the true output ``theta`` (rad): noise, the encoder, the delay, faults, then the
    guard.

    ``measure`` returns the value to record and its flag; after more than ``max_invalid``
    invalid samples in a row :attr:`failed` holds the reason and the run should stop.
    """

    def __init__(
        self,
        noise_std: float,
        faults: FaultConfig,
        max_jump: float,
        stuck_samples: int,
        max_invalid: int,
        noise_rng: np.random.Generator,
        fault_rng: np.random.Generator,
        encoder_counts: int = 0,
        delay: int = 0,
    ):
        self.noise_std = noise_std
        self.encoder_counts = encoder_counts
        self.delay = delay
        self._queue = None  # the last ``delay`` readings, oldest first (filled at sample 0)
        self.faults = faults
        self.max_jump = max_jump
        self.stuck_samples = stuck_samples
        self.max_invalid = max_invalid
        self.noise_rng = noise_rng
        self.fault_rng = fault_rng
        self._stuck_start = faults.stuck_at if faults.stuck_at is not None else math.inf
        self._stuck_end = self._stuck_start + faults.stuck_for
        self._raw_prev = math.nan
        self._last_good = 0.0
        self._prev = 0.0  # the value recorded at the previous sample
        self._invalid_run = 0
        self._repeat_run = 0
        self.failed = ""

    def _read(self, theta: float) -> float:
        """The noisy, quantized reading of ``theta`` taken now, ``delay`` samples before it is
        delivered."""
        y = theta + (self.noise_rng.normal(0.0, self.noise_std) if self.noise_std > 0 else 0.0)
        if self.encoder_counts:
            y = quantize(y, self.encoder_counts)
        if not self.delay:
            return y
        if self._queue is None:
            self._queue = [y] * self.delay
        self._queue.append(y)
        return self._queue.pop(0)

    def _raw(self, theta: float, tk: float) -> float:
        y = self._read(theta)
        faults = self.faults
        if faults.active:
            draw = self.fault_rng.random(2)
            if self._stuck_start <= tk < self._stuck_end and math.isfinite(self._raw_prev):
                y = self._raw_prev
            elif draw[0] < faults.dropout_rate:
                y = math.nan
            elif draw[1] < faults.spike_rate:
                y += faults.spike_size if self.fault_rng.random() < 0.5 else -faults.spike_size
        self._raw_prev = y
        return y

    def measure(self, theta: float, k: int, tk: float) -> tuple[float, int]:
        """The measurement at sample ``k`` (time ``tk`` s) and its flag (``SENSOR_*``)."""
        y = self._raw(theta, tk)
        flag = SENSOR_OK
        if not math.isfinite(y):
            flag = SENSOR_DROPPED
        elif k > 0 and abs(y - self._last_good) > self.max_jump and self._invalid_run < 5:
            flag = SENSOR_SPIKE  # accepted again after 5 in a row: the arm really moved
        else:
            self._repeat_run = self._repeat_run + 1 if (k > 0 and y == self._prev) else 0
            if self._repeat_run >= self.stuck_samples:
                flag = SENSOR_STUCK
        if flag != SENSOR_OK:
            self._invalid_run += 1
            y = self._last_good
            if self._invalid_run > self.max_invalid:
                self.failed = f"{self._invalid_run} invalid measurements in a row up to sample {k}"
        else:
            self._invalid_run = 0
            self._last_good = y
        self._prev = y
        return y, flag
