"""The change detector: notice that the plant has changed, so the identifier forgets the window.

After a sudden load change the sliding window still holds the old plant's rows, and where the
controller queries the model (the reference's plateaus) they are its only data. The detector
compares the best model's innovations on new rows with its own cost on the window; a run of large
innovations is a change (the design notes give the measurements behind every default).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from .settings import setting, validate

__all__ = ["DetectConfig", "ChangeDetector"]


@dataclass(frozen=True)
class DetectConfig:
    """The change detector's settings (beyond the paper; ``ratio = 0`` turns it off).

    Every sample, before the new row enters the window, the best chromosome predicts its target
    (the innovation ``e``, V). An exponential average of ``e**2`` with time constant
    ``time_constant`` s is compared with the lowest best cost (V^2, not below ``floor``) of the last
    ``memory`` s; above ``ratio`` times it for ``confirm`` samples in a row is a detection: every
    row then in the window has its weight multiplied by ``discount``. The detector rests for
    ``holdoff`` s after the start and after every detection. Under the measurement filter it fires
    at ``ratio * filter_scale`` (the filter smooths a change's first innovations).

    After a detection, for ``rescale`` s the least-squares prior is the one held at the detection
    times a gain fitted to the new rows (a load change mostly scales the inverse), and every
    online generation gives at least ``full_fits`` children the full least squares (instead of
    ``identifier.online_full_fits``): the search is widest while the model re-forms.
    """

    ratio: float = setting(400.0, low=0, high=1e6, doc="innovation-to-cost ratio of a change (0: off)")
    time_constant: float = setting(0.5, low=0, low_open=True, high=1e4, unit="s", doc="innovation average")
    confirm: int = setting(5, low=1, high=1000, integer=True, doc="samples in a row above the ratio")
    holdoff: float = setting(30.0, low=0, high=1e6, unit="s", doc="rest after the start and a detection")
    floor: float = setting(0.01, low=0, low_open=True, high=1e6, unit="V^2", doc="lowest cost compared")
    memory: float = setting(0.5, low=0, high=1e4, unit="s", doc="span of the lowest cost")
    discount: float = setting(0.03, low=0, high=1, doc="weight factor of the window's rows at a detection")
    rescale: float = setting(10.0, low=0, high=1e6, unit="s", doc="prior rescaled for this long (0: off)")
    filter_scale: float = setting(0.05, low=0, low_open=True, high=1e3, doc="ratio factor under the filter")
    full_fits: int = setting(
        8,
        low=1,
        high=10**6,
        integer=True,
        doc="children fully fitted per online generation for `rescale` s, at least",
    )

    def __post_init__(self):
        validate(self, "detect.")


class ChangeDetector:
    """The detector's state, one :meth:`update` per row entering the window.

    ``dt`` is the sample time (s); ``filtered`` whether the rows come through the measurement
    filter (the ratio is then ``ratio * filter_scale``).
    """

    def __init__(self, config: DetectConfig, dt: float, filtered: bool):
        self.config = config
        self.dt = dt
        self.ratio = config.ratio * (config.filter_scale if filtered else 1.0)
        self._gain = min(1.0, dt / config.time_constant)
        self._level = math.nan  # exponential average of the squared innovation (V^2)
        self._run = 0
        self._rest = int(round(config.holdoff / dt))  # samples left in the hold-off
        self._costs = deque(maxlen=int(round(config.memory / dt)) + 1)

    @property
    def active(self) -> bool:
        return self.ratio > 0

    def update(self, innovation: float, best_cost: float) -> bool:
        """Take one innovation (V) and the best cost before it (V^2); True at a detection."""
        e2 = innovation * innovation
        level = self._level
        self._level = e2 if math.isnan(level) else level + self._gain * (e2 - level)
        self._costs.append(best_cost)
        if self._rest > 0:
            self._rest -= 1
            self._run = 0
            return False
        if self._level > self.ratio * max(min(self._costs), self.config.floor):
            self._run += 1
            if self._run >= self.config.confirm:
                self._run = 0
                self._rest = int(round(self.config.holdoff / self.dt))
                return True
            return False
        self._run = 0
        return False
