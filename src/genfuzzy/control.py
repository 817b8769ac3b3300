"""Controllers behind one small interface, and the catch.

A controller's :meth:`voltage` gives u(k) (V) at history index ``i`` of sample ``k`` from the
loop's histories (:class:`~genfuzzy.loop.History`): the fuzzy inverse (the paper's controller,
a copy of the online identifier's best chromosome), a PID baseline, the exact-model inverse
(equation (1) with the true parameters, an upper bound) and two indirect adaptive inverses by
recursive least squares: on equation (1)'s own basis (the structure known, not the parameters)
and on genfuzzy's regressor rows (the linear special case of the fuzzy model).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .identification import RegressorSpec, query_rows, regressor_rows, regressor_targets
from .reference import DerivativeStream
from .settings import setting, validate

__all__ = [
    "CatchConfig",
    "Catch",
    "FuzzyInverse",
    "PID",
    "ExactInverse",
    "AdaptiveInverse",
    "RecursiveLeastSquares",
    "physics_basis",
    "PHYSICS_REGRESSOR",
    "linear_basis",
    "ADAPTIVE_BASES",
    "feedback",
]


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


class RecursiveLeastSquares:
    """Recursive least squares with exponential forgetting ``lam`` in (0, 1].

    After rows phi_1..phi_n (each ``(p,)``) and targets t_1..t_n, :attr:`theta` minimizes
    ``sum_k lam^(n-k) (t_k - phi_k . theta)^2 + lam^n (theta - theta0)' P0^-1 (theta - theta0)``
    with ``P0 = p0 I``: the weighted least squares of the rows, a row of age a weighing lam^a.
    """

    def __init__(self, n: int, lam: float, p0: float = 1e6, theta0=None):
        self.lam = lam
        self.theta = np.zeros(n) if theta0 is None else np.array(theta0, dtype=float)
        self.P = np.eye(n) * p0

    def update(self, phi: np.ndarray, target: float) -> None:
        P, lam = self.P, self.lam
        p_phi = P @ phi
        gain = p_phi / (lam + phi @ p_phi)
        self.theta = self.theta + gain * (target - phi @ self.theta)
        P = (P - np.outer(gain, p_phi)) / lam
        self.P = 0.5 * (P + P.T)


#: The rows of the physics basis: the angle and its first three backward differences, each
#: divided by dt^order, with lead 2: the third difference at k is centered at k - 1.5, the middle
#: of the hold of u(k - 2), the target.
PHYSICS_REGRESSOR = RegressorSpec((0, 1, 2, 3), (), "differences", wrap=False, lead=2)


def physics_basis(rows: np.ndarray) -> np.ndarray:
    """Equation (1)'s basis ``(..., 5)`` of :data:`PHYSICS_REGRESSOR` rows ``(..., 4)``: the
    third, second and first derivative of the angle, cos(theta) times the first, and sin(theta).
    The voltage is linear in them, with the coefficients C3, C2, the two parts of C1 and C0 of
    :func:`genfuzzy.plant.inverse_coefficients`."""
    rows = np.asarray(rows, dtype=float)
    th, d1, d2, d3 = rows[..., 0], rows[..., 1], rows[..., 2], rows[..., 3]
    return np.stack([d3, d2, d1, np.cos(th) * d1, np.sin(th)], axis=-1)


def linear_basis(rows: np.ndarray) -> np.ndarray:
    """The regressor row itself and a constant 1 ``(..., n_inputs + 1)``: an affine model, the
    one-rule linear special case of the fuzzy model."""
    rows = np.asarray(rows, dtype=float)
    return np.concatenate([rows, np.ones(rows.shape[:-1] + (1,))], axis=-1)


#: The adaptive controllers: name -> (basis of a row, the rows' spec; None: the identifier's).
ADAPTIVE_BASES = {
    "adaptive-physics": (physics_basis, PHYSICS_REGRESSOR),
    "adaptive-linear": (linear_basis, None),
}


class AdaptiveInverse:
    """An indirect adaptive inverse: recursive least squares (:class:`RecursiveLeastSquares`) of
    the voltage u(k - lead) on ``basis`` of the identifier's regressor row, and the controller
    applying the current estimate at the query row (equation 12), plus the feedback term.

    It starts from the same excitation data as genfuzzy's warm start (the rows ``X0``, ``t0``
    run through the recursion), learns from the rows the fuzzy identifier takes, and forgets
    with ``lam`` per sample.
    """

    def __init__(self, basis, spec, dt: float, lam: float, feedback_gains: tuple, X0, t0):
        self.basis = basis
        self.spec = spec
        self.dt = dt
        self.gains = feedback_gains
        phi = basis(X0)
        self.rls = RecursiveLeastSquares(phi.shape[1], lam)
        for row, target in zip(phi, t0, strict=True):
            self.rls.update(row, float(target))
        self.catch = Catch(CatchConfig(speed=0.0), dt)  # no catch (the loop counts its samples)
        self.unfired = False

    def learn(self, yf: np.ndarray, uf: np.ndarray, i: int) -> None:
        """Take the row of history index ``i`` from the identifier's histories ``yf``, ``uf``."""
        row = regressor_rows(yf, uf, i, self.spec, self.dt)
        self.rls.update(self.basis(row), float(regressor_targets(uf, i, self.spec)))

    def voltage(self, k: int, i: int, hist) -> float:
        phi = self.basis(query_rows(hist.yr, hist.u, i, self.spec, self.dt))
        return float(phi @ self.rls.theta) + feedback(self.gains, hist, i, k, self.dt)
