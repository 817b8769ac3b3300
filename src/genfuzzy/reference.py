"""Reference inputs and the reference model the inverse controller makes the arm follow.

The paper (Section VIII) drives the loop with a "step input between 1 and -1" through a reference
model it does not specify. A step cannot be inverted (the plant has relative degree 3, so an exact
inverse would need an infinite voltage; READING-NOTES section 1), so the reference input ``r`` is
shaped by a critically damped third-order model

    Y_r(s) / R(s) = (a / (s + a))**order,    order >= 3,

discretized exactly under a zero-order hold on ``r`` at the sample time. Because ``y_r(k + 1)``
depends on ``r(k)`` and earlier only, the desired next output is known one sample ahead, as
equation (12) needs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .settings import setting, validate

__all__ = [
    "ReferenceConfig",
    "REFERENCE_SHAPES",
    "reference_input",
    "reference_model_output",
    "reference_trajectory",
    "reference_model_states",
    "reference_derivatives",
    "ReferenceStream",
    "DerivativeStream",
    "LowPassFilter",
]

REFERENCE_SHAPES = ("square", "sine", "steps", "csv")


@dataclass(frozen=True)
class ReferenceConfig:
    """Reference input and model settings.

    Attributes
    ----------
    shape : {"square", "sine", "steps", "csv"}
        ``square``: +amplitude / -amplitude, switching every half period, starting at +amplitude
        (the paper's "step input between 1 and -1"). ``sine``: amplitude * sin(2 pi t / period).
        ``steps``: a new level drawn uniformly in [-amplitude, amplitude] every ``step_time``
        seconds from the reference's own random stream (``seed``). ``csv``: a user's file with
        columns ``time, value`` (s, rad), held between rows.
    amplitude : float
        rad (the plant output's unit), > 0.
    offset : float
        The level the reference moves about (the plant output's unit; 0 for the arm): the
        reference input and the model output are ``offset`` plus those of the settings above,
        and the model starts at rest at ``offset``.
    period : float
        s, > 0; also the window of the per-period tracking metrics.
    bandwidth : float
        a in rad/s of the reference model (a / (s + a))**order, > 0.
    order : int
        Order of the reference model, >= 3 so that the arm (relative degree 3) can follow it.
    step_time : float
        s, hold time of each random level for ``shape = "steps"``; defaults to half a period.
    seed : int
        Seed of the random levels for ``shape = "steps"``.
    csv_path : str
        File for ``shape = "csv"``.
    """

    shape: str = setting("square", key="reference.shape", choices=REFERENCE_SHAPES, doc="reference input")
    amplitude: float = setting(1.0, key="reference.amplitude", low=0, low_open=True, high=100.0, unit="rad")
    offset: float = setting(
        0.0, key="reference.offset", low=-1e6, high=1e6, doc="level the reference moves about"
    )
    period: float = setting(20.0, key="reference.period", low=0, low_open=True, high=1e6, unit="s")
    bandwidth: float = setting(2.0, key="reference.bandwidth", low=0, low_open=True, high=1e3, unit="rad/s")
    order: int = setting(3, key="reference.order", low=3, high=8, integer=True, doc="reference model order")
    step_time: float | None = setting(
        None, key="reference.step_time", low=0, low_open=True, high=1e6, allow_none=True, unit="s"
    )
    seed: int = setting(0, key="reference.seed", low=0, integer=True, doc="random levels' seed")
    csv_path: str | None = None
    _csv: tuple = field(default=(), repr=False, compare=False)

    def __post_init__(self):
        validate(self)
        if self.csv_path is not None and not isinstance(self.csv_path, str):
            raise ValueError(f"reference.csv_path must be a file path (a string), got {self.csv_path!r}")
        if self.shape == "csv":
            if not self.csv_path:
                raise ValueError("reference.csv_path is required when reference.shape = 'csv'")
            object.__setattr__(self, "_csv", _read_reference_csv(self.csv_path))


def _read_reference_csv(path: str) -> tuple:
    try:
        data = np.genfromtxt(path, delimiter=",", names=True, dtype=float)
    except (OSError, ValueError) as exc:
        raise ValueError(f"reference.csv_path: cannot read {path!r}: {exc}") from None
    names = data.dtype.names or ()
    if "time" not in names or "value" not in names:
        raise ValueError(f"reference.csv_path: {path!r} needs a header with columns 'time' and 'value'")
    t = np.atleast_1d(data["time"]).astype(float)
    v = np.atleast_1d(data["value"]).astype(float)
    if t.size == 0 or not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
        raise ValueError(f"reference.csv_path: {path!r} must hold finite numbers in at least one row")
    if np.any(np.diff(t) <= 0):
        raise ValueError(f"reference.csv_path: {path!r} times must increase strictly")
    return (t, v)


def reference_input(config: ReferenceConfig, t: np.ndarray) -> np.ndarray:
    """The reference input r(t) (rad) at times ``t`` (s), before the reference model."""
    t = np.asarray(t, dtype=float)
    a, period = config.amplitude, config.period
    if config.shape == "square":
        phase = np.floor(2.0 * t / period + 1e-9).astype(np.int64)
        return np.where(phase % 2 == 0, a, -a)
    if config.shape == "sine":
        return a * np.sin(2.0 * np.pi * t / period)
    if config.shape == "steps":
        index = _step_index(config, t)
        n_levels = int(index.max()) + 1 if index.size else 0
        levels = np.random.default_rng(config.seed).uniform(-a, a, n_levels)
        return levels[index]
    tc, vc = config._csv
    index = np.clip(np.searchsorted(tc, t, side="right") - 1, 0, tc.size - 1)
    return vc[index]


def _step_index(config: ReferenceConfig, t: np.ndarray) -> np.ndarray:
    """Which random level of ``shape = "steps"`` holds at times ``t`` (non-decreasing in t)."""
    hold = config.step_time if config.step_time is not None else config.period / 2.0
    return np.floor(t / hold + 1e-9).astype(np.int64)


def _companion(bandwidth: float, order: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(a/(s+a))**order in companion form: state (y, y', ..., y^(order-1)), input r."""
    coeffs = np.poly(-bandwidth * np.ones(order))  # s^order + c1 s^(order-1) + ... + c_order
    A = np.zeros((order, order))
    A[:-1, 1:] = np.eye(order - 1)
    A[-1, :] = -coeffs[1:][::-1]
    B = np.zeros(order)
    B[-1] = bandwidth**order
    return A, B, coeffs


def _zoh(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    from scipy import signal  # here: importing scipy.signal costs seconds (the CLI's start)

    order = A.shape[0]
    Ad, Bd, _, _, _ = signal.cont2discrete((A, B[:, None], np.eye(order), np.zeros((order, 1))), dt, "zoh")
    return Ad, Bd[:, 0]


def reference_model_states(r: np.ndarray, dt: float, bandwidth: float, order: int = 3) -> np.ndarray:
    """Sampled states (y_r and its first order - 1 derivatives) of (a/(s+a))**order, r held.

    Exact zero-order-hold discretization; the model starts at rest at ``r[0]``.

    Returns
    -------
    (N + 1, order) ndarray
        States at samples 0..N; state k + 1 depends on ``r[0..k]`` only.
    """
    r = np.asarray(r, dtype=float)
    A, B, _ = _companion(bandwidth, order)
    Ad, bd = _zoh(A, B, dt)
    x = np.zeros(order)
    x[0] = r[0] if r.size else 0.0
    out = np.empty((r.size + 1, order))
    for k in range(r.size):
        out[k] = x
        x = Ad @ x + bd * r[k]
    out[r.size] = x
    return out


class LowPassFilter:
    """(a/(s+a))**order as a streaming discrete filter (exact ZOH), unity DC gain, from rest at 0.

    ``step(v)`` takes sample v(k) and returns the filtered value after it, w(k), which depends on
    v(0..k). The loop passes the measured angle and the applied voltage through two copies of
    the same filter: a linear filter commutes with the (linearized) plant, so the filtered pair
    obeys the same inverse relation as the raw one, while measurement noise above ``a`` rad/s is
    cut before the identifier takes differences of it.
    """

    def __init__(self, bandwidth: float, order: int, dt: float):
        if not (math.isfinite(bandwidth) and bandwidth > 0):
            raise ValueError(f"filter bandwidth must be a finite number > 0 rad/s, got {bandwidth!r}")
        A, B, _ = _companion(bandwidth, order)
        self._Ad, self._bd = _zoh(A, B, dt)
        self._x = np.zeros(order)

    def step(self, value: float) -> float:
        self._x = self._Ad @ self._x + self._bd * value
        return float(self._x[0])

    def apply(self, values: np.ndarray) -> np.ndarray:
        """Filter a whole sequence (continuing from the current state)."""
        return np.array([self.step(v) for v in np.asarray(values, dtype=float)])


def reference_model_output(r: np.ndarray, dt: float, bandwidth: float, order: int = 3) -> np.ndarray:
    """Sampled output of (a/(s+a))**order driven by ``r`` held between samples, from rest at r[0].

    Parameters
    ----------
    r : (N,) ndarray
        Reference input samples (rad).
    dt : float
        Sample time (s).

    Returns
    -------
    (N + 1,) ndarray
        ``y_r(0) ... y_r(N)``; ``y_r(k + 1)`` depends on ``r(0..k)`` only.
    """
    return reference_model_states(r, dt, bandwidth, order)[:, 0]


def reference_derivatives(config: ReferenceConfig, dt: float, n_samples: int, at: float = 0.5) -> np.ndarray:
    """Exact angle, velocity, acceleration and jerk of the reference model at (k + at) dt.

    For k = 0..n_samples - 1, consistent with :func:`reference_trajectory`. Used by the
    exact-model inverse baseline; ``at = 0.5`` evaluates mid-sample, the best single point for a
    voltage held over the sample.

    Returns
    -------
    (n_samples, 4) ndarray
    """
    order = config.order
    A, B, _ = _companion(config.bandwidth, order)
    t = np.arange(n_samples + 1) * dt
    r = np.concatenate([[0.0], reference_input(config, t)])
    states = reference_model_states(r, dt, config.bandwidth, order)[1:]  # state at sample k
    Ad, bd = _zoh(A, B, at * dt)
    rk = r[1 : n_samples + 1]
    mid = states[:n_samples] @ Ad.T + bd[None, :] * rk[:, None]
    out = np.zeros((n_samples, 4))
    m = min(order, 4)
    out[:, :m] = mid[:, :m]
    if order == 3:
        out[:, 3] = mid @ A[-1] + B[-1] * rk
    if config.offset:
        out[:, 0] += config.offset
    return out


def reference_trajectory(config: ReferenceConfig, dt: float, n_samples: int) -> tuple[np.ndarray, np.ndarray]:
    """Reference input and model output for a run of ``n_samples`` samples.

    Returns
    -------
    r : (n_samples + 1,) ndarray
        Reference input at t = 0, dt, ..., n_samples * dt.
    yr : (n_samples + 2,) ndarray
        Reference-model output at the same times plus one sample ahead, so ``yr[k + 1]`` exists
        for every control sample k.
    """
    t = np.arange(n_samples + 1) * dt
    r = reference_input(config, t)
    # The model starts at rest at zero, as the arm does, so the first transient is a real one.
    yr = reference_model_output(np.concatenate([[0.0], r]), dt, config.bandwidth, config.order)[1:]
    if config.offset:
        return r + config.offset, yr + config.offset
    return r, yr


class ReferenceStream:
    """:func:`reference_trajectory` in pieces, for runs of any length in fixed memory.

    ``next(m)`` returns the reference input and model output of the next ``m`` samples; the
    chunks, concatenated, are bit-identical to ``reference_trajectory(config, dt, n)``'s first
    samples for any chunk sizes: the input is the same function of ``t = k dt``, the model's
    state is carried across chunks through the same recursion ``x = Ad @ x + bd * r`` in the same
    order, and the random levels of ``shape = "steps"`` come from one generator of the same seed,
    drawn as they are needed (the first m values of a stream of uniform draws do not depend on
    how many are drawn at once). The state is a few numbers: the model's state, the last input,
    the current random level and the generator.
    """

    def __init__(self, config: ReferenceConfig, dt: float):
        self.config = config
        self.dt = dt
        A, B, _ = _companion(config.bandwidth, config.order)
        self._Ad, self._bd = _zoh(A, B, dt)
        # The model starts at rest at zero, as the arm does: its first input is 0.0.
        self._x = np.zeros(config.order)
        self._r_prev = 0.0
        self.position = 0  # the next sample's index
        if config.shape == "steps":
            self._rng = np.random.default_rng(config.seed)
            self._levels = np.zeros(0)  # the levels of indices level0, level0 + 1, ...
            self._level0 = 0

    def _input(self, t: np.ndarray) -> np.ndarray:
        config = self.config
        if config.shape != "steps":
            return reference_input(config, t)
        index = _step_index(config, t)
        drawn = self._level0 + self._levels.size
        need = int(index[-1]) + 1 - drawn
        if need > 0:
            a = config.amplitude
            self._levels = np.concatenate([self._levels, self._rng.uniform(-a, a, need)])
        r = self._levels[index - self._level0]
        # Times only increase: the levels before the last one used are never needed again.
        drop = int(index[-1]) - self._level0
        self._levels = self._levels[drop:]
        self._level0 += drop
        return r

    def _advance(self, m: int) -> tuple[np.ndarray, np.ndarray]:
        """Inputs r(k) and model states of the next ``m`` samples (the state whose first entry
        is y_r(k), after the input r(k - 1))."""
        if isinstance(m, bool) or int(m) != m or m < 0:
            raise ValueError(f"the number of samples must be an integer >= 0, got {m!r}")
        m = int(m)
        order = self.config.order
        if m == 0:
            return np.zeros(0), np.zeros((0, order))
        k0 = self.position
        r = self._input(np.arange(k0, k0 + m) * self.dt)
        r_in = np.empty(m)
        r_in[0] = self._r_prev
        r_in[1:] = r[:-1]
        states = np.empty((m, order))
        Ad, bd = self._Ad, self._bd
        x = self._x
        for j in range(m):
            x = Ad @ x + bd * r_in[j]
            states[j] = x
        self._x = x
        self._r_prev = r[-1]
        self.position = k0 + m
        return r, states

    def next(self, m: int) -> tuple[np.ndarray, np.ndarray]:
        """Reference input ``r`` (m,) and model output ``yr`` (m,) of the next ``m`` samples."""
        r, states = self._advance(m)
        offset = self.config.offset
        if offset:
            return r + offset, states[:, 0] + offset
        return r, states[:, 0].copy()


#: Rows of each product in :class:`DerivativeStream` (a multiple of :data:`_ALIGN`).
_DERIVATIVE_BLOCK = 4096
#: Blocks of :class:`DerivativeStream` start at multiples of this from sample 0.
_ALIGN = 64


class DerivativeStream:
    """:func:`reference_derivatives` in pieces: ``next(m)`` gives the next ``m`` rows (m, 4).

    The rows come from the same matrix products as in :func:`reference_derivatives`, taken over
    blocks of rows instead of the whole run. A product's row can depend on where it sits in the
    block (BLAS kernels handle a block's last rows by other code paths, and a single row goes
    through a matrix-vector product: measured with OpenBLAS for ``order = 8``), so the blocks
    keep the whole run's layout: they start at multiples of 64 samples, each is computed
    together with the 64 rows before it (no block of one row), and the last one ends at
    ``n_samples``, as the whole run's product does. Bit-identical to
    ``reference_derivatives(config, dt, n_samples, at)`` on this layout as measured (tests);
    it is a property of the BLAS, not a guarantee.
    """

    def __init__(self, config: ReferenceConfig, dt: float, n_samples: int, at: float = 0.5):
        self.config = config
        self.n_samples = int(n_samples)
        order = config.order
        self._A, self._B, _ = _companion(config.bandwidth, order)
        self._Ad, self._bd = _zoh(self._A, self._B, at * dt)
        self._stream = ReferenceStream(config, dt)
        self._prev_states = np.zeros((0, order))
        self._prev_r = np.zeros(0)
        self._rows = np.zeros((0, 4))  # computed, not yet handed out
        self.position = 0

    def _block(self) -> np.ndarray:
        start = self._stream.position
        m = min(_DERIVATIVE_BLOCK, self.n_samples - start)
        r, states = self._stream._advance(m)
        lead_in = self._prev_r.size
        states_b = np.concatenate([self._prev_states, states])
        rk = np.concatenate([self._prev_r, r])
        order = self.config.order
        mid = states_b @ self._Ad.T + self._bd[None, :] * rk[:, None]
        out = np.zeros((rk.size, 4))
        k = min(order, 4)
        out[:, :k] = mid[:, :k]
        if order == 3:
            out[:, 3] = mid @ self._A[-1] + self._B[-1] * rk
        if self.config.offset:
            out[:, 0] += self.config.offset
        self._prev_states = states[-_ALIGN:]
        self._prev_r = r[-_ALIGN:]
        return out[lead_in:]

    def next(self, m: int) -> np.ndarray:
        """Rows k .. k + m - 1 of ``reference_derivatives(config, dt, n_samples, at)``."""
        if isinstance(m, bool) or int(m) != m or m < 0:
            raise ValueError(f"the number of rows must be an integer >= 0, got {m!r}")
        m = int(m)
        if self.position + m > self.n_samples:
            raise ValueError(
                f"only {self.n_samples - self.position} of the {self.n_samples} rows are left, asked for {m}"
            )
        parts = [self._rows]
        have = self._rows.shape[0]
        while have < m:
            parts.append(self._block())
            have += parts[-1].shape[0]
        rows = np.concatenate(parts) if len(parts) > 1 else parts[0]
        self._rows = rows[m:]
        self.position += m
        return rows[:m]
