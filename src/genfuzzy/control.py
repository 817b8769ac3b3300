"""Controllers behind one small interface, and the catch.

A controller's :meth:`voltage` gives u(k) (V) at history index ``i`` of sample ``k`` from the
loop's histories (:class:`~genfuzzy.loop.History`): the fuzzy inverse (the paper's controller,
a copy of the online identifier's best chromosome), a PID baseline and the exact-model inverse
(equation (1) with the true parameters, an upper bound).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .identification import query_rows
from .reference import DerivativeStream
from .settings import setting, validate

__all__ = ["CatchConfig", "Catch", "FuzzyInverse", "PID", "ExactInverse", "feedback"]


@dataclass(frozen=True)
class CatchConfig:
    """The catch: a velocity brake for a runaway or swinging arm (beyond the paper).

    The inverse controller is a feedforward, and an arm under a constant voltage is bistable:
    after a large load drop the old model's voltage can throw it over the top into a spin that no
    later feedforward stops. When the measured speed differs from the reference model's by more
    than ``speed`` rad/s for ``confirm`` samples in a row with one sign, the controller adds
    ``-gain * (e + lead * de/dt)`` (``e`` the speed error) until ``|e|`` falls below
    ``release * speed``. The lead (s, the armature's La/Ra by default) cancels the motor's lag,
    so the brake damps instead of pumping the swing; the braking samples stay in the window (the
    identifier learns from the voltage applied). ``speed = 0`` turns it off (the paper's pure
    inverse).
    """

    speed: float = setting(
        1.0, low=0, high=1e3, unit="rad/s", doc="speed error that starts the brake (0: off)"
    )
    gain: float = setting(10.0, low=0, high=1e4, unit="V s/rad", doc="brake gain")
    confirm: int = setting(3, low=1, high=1000, integer=True, doc="samples in a row beyond the speed")
    release: float = setting(0.5, low=0, high=1, doc="release below this fraction of the speed")
    lead: float = setting(1.0, low=0, high=100, unit="s", doc="lead of the brake (the motor's La/Ra)")

    def __post_init__(self):
        validate(self, "catch.")


class Catch:
    """The catch's state: :meth:`update` after each measurement, :meth:`brake` its voltage."""

    def __init__(self, config: CatchConfig, dt: float):
        self.config = config
        self.dt = dt
        self.catching = False
        self.samples = 0  # braking samples so far
        self._run = 0  # consecutive samples beyond the threshold, signed
        self._err = self._prev_err = 0.0

    def update(self, k: int, i: int, hist) -> bool:
        """Measure the speed error at history index ``i``; True when a catch starts."""
        cfg = self.config
        if not (cfg.speed > 0 and k > 0 and hist.valid[i] and hist.valid[i - 1]):
            return False  # on an invalid sample the last speed error holds
        y, yr = hist.y, hist.yr
        self._prev_err = self._err
        self._err = e = ((y[i] - y[i - 1]) - (yr[i] - yr[i - 1])) / self.dt
        if abs(e) > cfg.speed:
            sign = 1 if e > 0 else -1
            self._run = self._run + sign if self._run * sign > 0 else sign
            if not self.catching and abs(self._run) >= cfg.confirm:
                self.catching = True
                return True
        else:
            self._run = 0
            if abs(e) < cfg.release * cfg.speed:
                self.catching = False
        return False

    def brake(self) -> float:
        """The voltage (V) to subtract this sample (0 while not catching)."""
        if not self.catching:
            return 0.0
        self.samples += 1
        cfg = self.config
        return cfg.gain * (self._err + cfg.lead * (self._err - self._prev_err) / self.dt)


def feedback(gains: tuple, hist, i: int, k: int, dt: float) -> float:
    """The inverse controllers' feedback term Kp e + Kd de/dt (V) on the tracking error
    e = yr - y at history index ``i`` (backward difference, 0 rate at the first sample)."""
    kp, kd = gains
    if not (kp or kd):
        return 0.0
    yr, y = hist.yr, hist.y
    err = yr[i] - y[i]
    derr = (err - (yr[i - 1] - y[i - 1])) / dt if k > 0 else 0.0
    return kp * err + kd * derr


class FuzzyInverse:
    """The paper's inverse controller: the online identifier's best chromosome queried with the
    reference model's output ``lead`` samples ahead (equation 12), plus feedback and the catch."""

    def __init__(self, online, feedback_gains: tuple, catch: CatchConfig, dt: float):
        self.online = online
        self.gains = feedback_gains
        self.catch = Catch(catch, dt)
        self.dt = dt
        self.query = None  # the last normalized query row
        self.unfired = False

    def voltage(self, k: int, i: int, hist) -> float:
        online = self.online
        spec = online.spec
        self.query = online.scaling.apply(query_rows(hist.yr, hist.u, i, spec, self.dt))
        u, self.unfired = online.output(self.query)
        u += feedback(self.gains, hist, i, k, self.dt)
        self.catch.update(k, i, hist)
        u -= self.catch.brake()
        return u


class PID:
    """A PID baseline on the tracking error (gains Kp V/rad, Ki V/(rad s), Kd V s/rad)."""

    def __init__(self, gains: tuple, dt: float):
        self.gains = gains
        self.dt = dt
        self._integral = 0.0
        self._prev = 0.0

    def voltage(self, k: int, i: int, hist) -> float:
        kp, ki, kd = self.gains
        err = hist.yr[i] - hist.y[i]
        self._integral += err * self.dt
        deriv = (err - self._prev) / self.dt if k > 0 else 0.0
        self._prev = err
        return kp * err + ki * self._integral + kd * deriv


class ExactInverse:
    """The plant's exact inverse with its true parameters in force (equation (1) for the arm:
    ``plant.inverse_input``) on the reference model's exact derivatives
    (:class:`~genfuzzy.reference.DerivativeStream`): the bound a learned inverse can reach,
    plus the same feedback term."""

    def __init__(self, plant, reference, dt: float, n: int, feedback_gains: tuple, chunk: int = 1000):
        if not callable(getattr(plant, "inverse_input", None)):
            raise ValueError(
                "controller = 'exact' needs a plant with an exact inverse (inverse_input); "
                f"{type(plant).__name__} has none"
            )
        self.plant = plant
        self.gains = feedback_gains
        self.dt = dt
        self.n = n
        self.chunk = chunk
        self._stream = DerivativeStream(reference, dt, n)
        self._derivs = np.zeros((0, 4))  # rows d0 .. d0 + len - 1 of the reference derivatives
        self._d0 = 0

    def voltage(self, k: int, i: int, hist) -> float:
        if k - self._d0 == self._derivs.shape[0]:
            self._d0 = k
            self._derivs = self._stream.next(min(self.chunk, self.n - k))
        th, d1, d2, d3 = self._derivs[k - self._d0]
        u = self.plant.inverse_input(th, d1, d2, d3)
        return u + feedback(self.gains, hist, i, k, self.dt)
