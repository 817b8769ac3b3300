"""The sensor's noise, measured from the run's own first samples, and the measurement filter
it calls for.

The identifier's rows hold backward differences of the measured angle up to order m (five in
the default regressor), which multiply white noise of ``sigma`` rad by ``sqrt(C(2m, m)) / dt^m``.
The m-th difference of the arm's smooth motion is of order ``dt^m`` times its m-th derivative,
far below any real sensor's noise, so the median absolute m-th difference over the first
:data:`NOISE_SAMPLES` samples measures the noise (an encoder's quantization too, while the arm
moves) and is not moved by the few large differences at a reference step.

Filtering costs accuracy on an ideal sensor, so below :data:`NOISE_FLOOR` the filter stays off.
Above it, :func:`noise_cutoff` holds the noise in the m-th derivative of the filtered angle
(which grows as ``sigma a^(m + 1/2)`` for a filter ``(a/(s+a))^order`` of order >= m) at the
level of the calibration point: :data:`CUTOFF_AT_CALIBRATION` rad/s at
:data:`CALIBRATION_NOISE` rad.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "NOISE_SAMPLES",
    "NOISE_FLOOR",
    "CALIBRATION_NOISE",
    "CUTOFF_AT_CALIBRATION",
    "estimate_noise",
    "noise_cutoff",
]

#: Samples the loop measures before choosing the filter (2 s at the default dt = 0.05 s).
NOISE_SAMPLES = 40
#: Noise (rad) below which the measurement filter stays off: the step of a 600,000-count encoder,
#: some 100 times the apparent noise of an ideal sensor's fifth difference at dt = 0.05 s.
NOISE_FLOOR = 1e-5
#: The calibration point: 6 rad/s at 0.005 rad of noise (the design notes' measurements: 10 rad/s
#: leaves the per-period error fluctuating above twice the nominal after a change, 5 rad/s costs
#: nominal accuracy).
CALIBRATION_NOISE = 0.005
CUTOFF_AT_CALIBRATION = 6.0
#: The MAD of a normal variable over its standard deviation.
_MAD_NORMAL = 0.6744897501960817


def estimate_noise(y: np.ndarray, order: int = 5, valid: np.ndarray | None = None) -> float:
    """The standard deviation (rad) of white noise on the samples ``y`` ``(N,)``: the median
    absolute ``order``-th difference over ``0.6745 sqrt(C(2 order, order))``. ``valid`` ``(N,)``
    (bool): differences that span an invalid sample are left out. 0 without a full difference."""
    y = np.asarray(y, dtype=float)
    d = np.diff(y, order)
    if valid is not None:
        bad = ~np.asarray(valid, dtype=bool)
        spans_bad = np.convolve(bad.astype(float), np.ones(order + 1), mode="valid") > 0
        d = d[~spans_bad]
    if d.size == 0:
        return 0.0
    return float(np.median(np.abs(d)) / _MAD_NORMAL / math.sqrt(math.comb(2 * order, order)))


def noise_cutoff(sigma: float, order: int) -> float:
    """The measurement filter's cutoff (rad/s) for noise ``sigma`` (rad) under rows with
    differences up to ``order``; 0 (off) below :data:`NOISE_FLOOR`."""
    if not sigma >= NOISE_FLOOR:
        return 0.0
    return CUTOFF_AT_CALIBRATION * (CALIBRATION_NOISE / sigma) ** (2.0 / (2 * order + 1))
