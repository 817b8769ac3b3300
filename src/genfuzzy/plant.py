"""The plant: a single-link rigid arm driven by an armature-controlled DC motor.

Implements Section II and Table I of Ali & Abd (2005), with the physics corrected as in
``READING-NOTES.md`` section 1. The state is ``x = (theta, omega, current)``: link angle from the
**downward vertical** (rad, counter-clockwise positive), angular velocity (rad/s) and armature
current (A). With a point load ``m`` at the end of a link of length ``d`` and ``Jt = m d^2 + J``::

    dtheta/dt        = omega
    Jt * domega/dt   = Kt i - B omega - m g d sin(theta)
    La * di/dt       = V - Ra i - Ke omega

Eliminating ``i`` gives the paper's equation (1), ``V = C3 theta''' + C2 theta'' + C1 theta' + C0``
(see :func:`inverse_coefficients`).

Everything here but :class:`SingleLinkArm` is a pure function over state arrays whose leading axes
are batch axes. Sampling is a zero-order hold on the voltage integrated by fixed-step classical RK4
(:func:`step`); :class:`SingleLinkArm` wraps it for sample-by-sample loops with a compiled scalar kernel,
voltage saturation and a divergence guard.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from ._jit.plant import rk4_scalar

__all__ = [
    "DEFAULT_SUBSTEPS",
    "ArmParams",
    "PlantDivergenceError",
    "SingleLinkArm",
    "Plant",
    "output_wraps",
    "derivative",
    "discretize",
    "equilibrium_state",
    "equilibrium_voltage",
    "inverse_coefficients",
    "linearize",
    "poles",
    "sampling_zeros",
    "simulate",
    "steady_speed",
    "step",
]

#: RK4 substeps per sample: against a tight ``solve_ivp`` the sampled angle is within 4e-8 rad at
#: dt <= 0.1 s (10 substeps: 6e-7 rad, too close to the tests' 1e-6); the plant page gives the table.
DEFAULT_SUBSTEPS = 20


# --------------------------------------------------------------------------------------------------
# Parameters


def _is_real(value: object) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


_POSITIVE_FIELDS = ("mass", "length", "inertia", "resistance", "inductance", "torque_constant")


@dataclass(frozen=True)
class ArmParams:
    """Physical parameters of the arm and its motor (Table I, all SI).

    Table I's unit column (in-oz/A, V/krpm) does not match the numbers the paper uses; every value is
    taken as SI. A load change is ``dataclasses.replace(params, mass=3.0)``.

    Raises
    ------
    ValueError
        If a field is not a finite real number (bool, NaN, inf and strings are rejected), or is
        not > 0 (mass, length, inertia, resistance, inductance, torque_constant) or not >= 0
        (friction, back_emf, gravity). Every field is stored as ``float``.
    """

    mass: float = 2.0  # m, kg: point load at the end of the link
    length: float = 1.0  # d, m: link length (pivot to load)
    inertia: float = 0.5  # J, kg m^2: link and rotor inertia about the pivot, load excluded
    friction: float = 0.5  # B, N m s/rad: viscous friction
    resistance: float = 1.0  # Ra, ohm: armature resistance
    inductance: float = 1.0  # La, H: armature inductance
    back_emf: float = 1.0  # Ke, V s/rad: back-EMF constant
    torque_constant: float = 1.0  # Kt, N m/A: motor torque constant
    gravity: float = 9.81  # g, m/s^2

    def __post_init__(self) -> None:
        for field in fields(self):
            value = getattr(self, field.name)
            strict = field.name in _POSITIVE_FIELDS
            bound = "> 0" if strict else ">= 0"
            ok = _is_real(value) and math.isfinite(value) and (value > 0 if strict else value >= 0)
            if not ok:
                raise ValueError(f"ArmParams.{field.name} must be a finite number {bound}, got {value!r}")
            # Store plain floats so the compiled kernel always sees one type.
            object.__setattr__(self, field.name, float(value))

    @property
    def total_inertia(self) -> float:
        """``Jt = m d^2 + J`` (kg m^2): inertia about the pivot, load included."""
        return self.mass * self.length**2 + self.inertia

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, object]) -> ArmParams:
        """Build from a mapping of field names to values; missing fields take Table I defaults.

        Raises
        ------
        ValueError
            If a key is not a field name (the message lists the allowed fields), or a value is invalid.
        TypeError
            If ``mapping`` is not a mapping.
        """
        if not isinstance(mapping, Mapping):
            raise TypeError(f"ArmParams.from_mapping expects a mapping, got {type(mapping).__name__}")
        allowed = [field.name for field in fields(cls)]
        for key in mapping:
            if key not in allowed:
                raise ValueError(f"unknown ArmParams field {key!r}; allowed fields: {', '.join(allowed)}")
        return cls(**mapping)


class _Coefficients(NamedTuple):
    """The numbers the equations use, computed once per parameter set (shared by both kernels)."""

    torque_constant: float  # Kt
    friction: float  # B
    gravity_torque: float  # m g d, N m: gravity torque at theta = pi/2
    total_inertia: float  # Jt
    resistance: float  # Ra
    back_emf: float  # Ke
    inductance: float  # La


def _coefficients(params: ArmParams) -> _Coefficients:
    if not isinstance(params, ArmParams):
        raise TypeError(f"params must be an ArmParams, got {type(params).__name__}")
    return _Coefficients(
        params.torque_constant,
        params.friction,
        params.mass * params.gravity * params.length,
        params.total_inertia,
        params.resistance,
        params.back_emf,
        params.inductance,
    )


# --------------------------------------------------------------------------------------------------
# Continuous-time model


def _rates(theta, omega, current, voltage, c: _Coefficients):
    """Right-hand side on separate components (arrays or floats); the one copy of the equations."""
    dtheta = omega
    domega = (c.torque_constant * current - c.friction * omega - c.gravity_torque * np.sin(theta)) / (
        c.total_inertia
    )
    dcurrent = (voltage - c.resistance * current - c.back_emf * omega) / c.inductance
    return dtheta, domega, dcurrent


def _as_state(state: ArrayLike, name: str = "state") -> np.ndarray:
    state = np.asarray(state, dtype=float)
    if state.ndim == 0 or state.shape[-1] != 3:
        raise ValueError(f"{name} must have shape (..., 3) = (theta, omega, current), got {state.shape}")
    return state


def derivative(state: ArrayLike, voltage: ArrayLike, params: ArmParams) -> np.ndarray:
    """Time derivative of the state.

    Parameters
    ----------
    state : array_like, shape (..., 3)
        ``(theta [rad], omega [rad/s], current [A])``; leading axes are batch axes.
    voltage : array_like, shape (...) or scalar
        Armature voltage V (V), broadcast against the batch axes of ``state``.
    params : ArmParams

    Returns
    -------
    ndarray, shape (broadcast batch shape, 3)
        ``(dtheta/dt [rad/s], domega/dt [rad/s^2], di/dt [A/s])``.
    """
    state = _as_state(state)
    coefficients = _coefficients(params)
    theta, omega, current = state[..., 0], state[..., 1], state[..., 2]
    rates = _rates(theta, omega, current, np.asarray(voltage, dtype=float), coefficients)
    return np.stack(np.broadcast_arrays(*rates), axis=-1)


def inverse_coefficients(theta: ArrayLike, params: ArmParams) -> tuple:
    """Coefficients of the paper's equation (1), ``V = C3 theta''' + C2 theta'' + C1 theta' + C0``.

    With ``Kl = 1/Kt`` (corrected from the printed equation, which repeats C2 and C0)::

        C3 = Kl La Jt
        C2 = Kl Ra Jt + Kl La B
        C1 = Kl La m g d cos(theta) + Kl Ra B + Ke
        C0 = Kl Ra m g d sin(theta)

    Parameters
    ----------
    theta : array_like, shape (...)
        Link angle (rad); C3 and C2 do not depend on it.
    params : ArmParams

    Returns
    -------
    (C3, C2, C1, C0) : tuple of float, float, ndarray (...), ndarray (...)
        In V s^3/rad, V s^2/rad, V s/rad and V.
    """
    c = _coefficients(params)
    theta = np.asarray(theta, dtype=float)
    kl = 1.0 / c.torque_constant
    c3 = kl * c.inductance * c.total_inertia
    c2 = kl * c.resistance * c.total_inertia + kl * c.inductance * c.friction
    c1 = kl * c.inductance * c.gravity_torque * np.cos(theta) + kl * c.resistance * c.friction + c.back_emf
    c0 = kl * c.resistance * c.gravity_torque * np.sin(theta)
    return c3, c2, c1, c0


def equilibrium_state(theta: ArrayLike, params: ArmParams) -> np.ndarray:
    """State at rest at angle ``theta``: ``(theta, 0, m g d sin(theta) / Kt)``, shape (..., 3)."""
    c = _coefficients(params)
    theta = np.asarray(theta, dtype=float)
    current = c.gravity_torque * np.sin(theta) / c.torque_constant
    return np.stack([theta, np.zeros_like(theta), current], axis=-1)


def equilibrium_voltage(theta: ArrayLike, params: ArmParams) -> np.ndarray | float:
    """Voltage that holds the arm at rest at ``theta`` (rad): ``V = Ra m g d sin(theta) / Kt`` (V).

    16.5 V at 1 rad with Table I (m = 2 kg). Broadcasts over ``theta``.
    """
    c = _coefficients(params)
    return c.resistance * c.gravity_torque * np.sin(np.asarray(theta, dtype=float)) / c.torque_constant


def steady_speed(voltage: ArrayLike, params: ArmParams) -> np.ndarray | float:
    """Steady angular velocity (rad/s) of the motor without gravity: ``Kt V / (Ra B + Kt Ke)``.

    Raises
    ------
    ValueError
        If ``params.gravity != 0`` (gravity makes the motion periodic, not steady), or if
        ``Ra B + Kt Ke == 0`` (no friction and no back-EMF: the speed grows without bound).
    """
    if params.gravity != 0.0:
        raise ValueError(
            "steady_speed assumes gravity = 0 (a DC motor with an inertial load), "
            f"got gravity={params.gravity}"
        )
    damping = params.resistance * params.friction + params.torque_constant * params.back_emf
    if damping == 0.0:
        raise ValueError(
            "steady_speed needs friction > 0 or back_emf > 0: with neither there is no steady speed"
        )
    return params.torque_constant * np.asarray(voltage, dtype=float) / damping


# --------------------------------------------------------------------------------------------------
# Sampling: zero-order hold on V, fixed-step RK4


def _check_dt(dt: float) -> float:
    if not (_is_real(dt) and math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a finite number > 0 (s), got {dt!r}")
    return float(dt)


def _check_substeps(substeps: int) -> int:
    if isinstance(substeps, (bool, np.bool_)) or not isinstance(substeps, numbers.Integral) or substeps < 1:
        raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
    return int(substeps)


def _rk4(theta, omega, current, voltage, h: float, substeps: int, c: _Coefficients):
    """Classical RK4 on components; ``_jit.plant.rk4_scalar`` repeats these operations in order."""
    half = 0.5 * h
    sixth = h / 6.0
    for _ in range(substeps):
        a1, b1, c1 = _rates(theta, omega, current, voltage, c)
        a2, b2, c2 = _rates(theta + half * a1, omega + half * b1, current + half * c1, voltage, c)
        a3, b3, c3 = _rates(theta + half * a2, omega + half * b2, current + half * c2, voltage, c)
        a4, b4, c4 = _rates(theta + h * a3, omega + h * b3, current + h * c3, voltage, c)
        theta = theta + sixth * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        omega = omega + sixth * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
        current = current + sixth * (c1 + 2.0 * c2 + 2.0 * c3 + c4)
    return theta, omega, current


def _split(state: np.ndarray, voltage: np.ndarray):
    batch = np.broadcast_shapes(state.shape[:-1], voltage.shape)
    state = np.broadcast_to(state, batch + (3,))
    return state[..., 0], state[..., 1], state[..., 2], np.broadcast_to(voltage, batch)


def step(
    state: ArrayLike,
    voltage: ArrayLike,
    params: ArmParams,
    dt: float,
    substeps: int = DEFAULT_SUBSTEPS,
) -> np.ndarray:
    """Advance the state by one sample of length ``dt`` with the voltage held constant.

    Fixed-step classical RK4 with ``substeps`` equal substeps (``h = dt / substeps``). Pure: no
    clipping, no checks on the result.

    Parameters
    ----------
    state : array_like, shape (..., 3)
        ``(theta [rad], omega [rad/s], current [A])`` at the start of the sample.
    voltage : array_like, shape (...) or scalar
        Voltage (V) held over the sample, broadcast against the batch axes of ``state``.
    params : ArmParams
    dt : float
        Sample time (s), finite and > 0.
    substeps : int, default DEFAULT_SUBSTEPS
        RK4 steps per sample, >= 1.

    Returns
    -------
    ndarray, shape (broadcast batch shape, 3)
        The state one sample later.
    """
    state = _as_state(state)
    dt = _check_dt(dt)
    substeps = _check_substeps(substeps)
    coefficients = _coefficients(params)
    theta, omega, current, voltage = _split(state, np.asarray(voltage, dtype=float))
    out = _rk4(theta, omega, current, voltage, dt / substeps, substeps, coefficients)
    return np.stack(out, axis=-1)


def simulate(
    params: ArmParams,
    dt: float,
    voltages: ArrayLike,
    state0: ArrayLike | None = None,
    substeps: int = DEFAULT_SUBSTEPS,
) -> np.ndarray:
    """States at every sample for a sequence of held voltages.

    Parameters
    ----------
    params : ArmParams
    dt : float
        Sample time (s).
    voltages : array_like, shape (N, ...)
        ``voltages[k]`` (V) is held over ``[k dt, (k+1) dt)``; trailing axes, if any, are batch axes.
    state0 : array_like, shape (..., 3), optional
        Initial state; zeros (at rest, hanging down) by default.
    substeps : int, default DEFAULT_SUBSTEPS

    Returns
    -------
    ndarray, shape (N + 1, ..., 3)
        ``states[k]`` is the state at time ``k dt``; ``states[0]`` is ``state0``.

    Raises
    ------
    ValueError
        For a non-finite voltage, a bad ``state0`` shape, ``dt`` or ``substeps``.
    """
    dt = _check_dt(dt)
    substeps = _check_substeps(substeps)
    coefficients = _coefficients(params)
    voltages = np.asarray(voltages, dtype=float)
    if voltages.ndim == 0:
        raise ValueError("voltages must have shape (N, ...), got a scalar")
    if not np.all(np.isfinite(voltages)):
        raise ValueError("voltages must be finite")
    state0 = np.zeros(3) if state0 is None else _as_state(state0, "state0")
    batch = np.broadcast_shapes(state0.shape[:-1], voltages.shape[1:])
    states = np.empty((voltages.shape[0] + 1,) + batch + (3,))
    states[0] = state0
    h = dt / substeps
    theta, omega, current = (np.broadcast_to(states[0, ..., j], batch) for j in range(3))
    for k in range(voltages.shape[0]):
        theta, omega, current = _rk4(theta, omega, current, voltages[k], h, substeps, coefficients)
        states[k + 1, ..., 0] = theta
        states[k + 1, ..., 1] = omega
        states[k + 1, ..., 2] = current
    return states


# --------------------------------------------------------------------------------------------------
# Linearization and sampling zeros


def linearize(params: ArmParams, theta0: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Linear model ``dx/dt = A dx + B dV``, ``dtheta = C dx`` about the rest equilibrium at ``theta0``.

    The equilibrium is ``(theta0, 0, m g d sin(theta0) / Kt)`` held by :func:`equilibrium_voltage`.

    Returns
    -------
    A : ndarray, shape (3, 3)
    B : ndarray, shape (3, 1)
    C : ndarray, shape (1, 3)
        Picks theta.
    """
    c = _coefficients(params)
    if not (_is_real(theta0) and math.isfinite(theta0)):
        raise ValueError(f"theta0 must be a finite number (rad), got {theta0!r}")
    jt, la = c.total_inertia, c.inductance
    a = np.array(
        [
            [0.0, 1.0, 0.0],
            [-c.gravity_torque * math.cos(theta0) / jt, -c.friction / jt, c.torque_constant / jt],
            [0.0, -c.back_emf / la, -c.resistance / la],
        ]
    )
    b = np.array([[0.0], [0.0], [1.0 / la]])
    output = np.array([[1.0, 0.0, 0.0]])
    return a, b, output


def discretize(
    A: ArrayLike, B: ArrayLike, C: ArrayLike, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretization: ``Ad = e^(A dt)``, ``Bd = int_0^dt e^(A s) ds B``, ``Cd = C``.

    Computed as the matrix exponential of the augmented matrix ``[[A, B], [0, 0]] dt``.

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, m)
    C : array_like, shape (p, n)
    dt : float
        Sample time (s).
    """
    dt = _check_dt(dt)
    a, b, output = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (A, B, C))
    n, m = b.shape
    if a.shape != (n, n) or output.shape[1] != n:
        raise ValueError(f"incompatible shapes A {a.shape}, B {b.shape}, C {output.shape}")
    augmented = np.zeros((n + m, n + m))
    augmented[:n, :n] = a
    augmented[:n, n:] = b
    phi = scipy.linalg.expm(augmented * dt)
    return phi[:n, :n], phi[:n, n:], output.copy()


def poles(params: ArmParams, theta0: float = 0.0) -> np.ndarray:
    """Continuous-time eigenvalues (1/s) of the model linearized at ``theta0``, sorted by real part."""
    a, _, _ = linearize(params, theta0)
    eigenvalues = np.linalg.eigvals(a)
    return eigenvalues[np.lexsort((eigenvalues.imag, eigenvalues.real))]


def sampling_zeros(params: ArmParams, dt: float, theta0: float = 0.0) -> np.ndarray:
    """Zeros of the zero-order-hold transfer function ``theta(z) / V(z)`` at ``theta0``.

    The plant has relative degree 3, so the continuous model has no zeros and the discrete one has two
    sampling zeros; for small ``dt`` they tend to ``-2 +/- sqrt(3)`` (about -3.73 and -0.27). The one
    outside the unit circle makes an exact discrete inverse unstable.

    Returns
    -------
    ndarray, shape (2,)
        Sorted by real part (the outer zero first).
    """
    ad, bd, cd = discretize(*linearize(params, theta0), dt)
    import scipy.signal  # here: importing scipy.signal costs seconds, and only this needs it

    numerator, _ = scipy.signal.ss2tf(ad, bd, cd, np.zeros((1, 1)))
    zeros = np.roots(numerator[0])  # np.roots drops the exactly-zero leading coefficient
    return zeros[np.lexsort((zeros.imag, zeros.real))]


# --------------------------------------------------------------------------------------------------
# Stateful arm for sample-by-sample loops


class PlantDivergenceError(RuntimeError):
    """The arm's state became non-finite or left ``|theta| <= angle_bound``.

    Attributes
    ----------
    sample : int
        Index k of the step that diverged (the step from ``k dt`` to ``(k+1) dt``); equals
        ``arm.sample`` when that step was called.
    state : ndarray, shape (3,)
        The offending state the step produced (the arm itself keeps the last good one).
    reason : str
    """

    def __init__(self, sample: int, state: np.ndarray, reason: str) -> None:
        super().__init__(f"plant diverged at sample {sample}: {reason}")
        self.sample = sample
        self.state = state
        self.reason = reason


class SingleLinkArm:
    """The arm as a stateful object for sample-by-sample loops.

    Each :meth:`step` holds one voltage for ``dt`` and returns the angle sampled at the end. The
    integration is the same RK4 as :func:`step`, run on scalars by the compiled kernel
    :func:`genfuzzy._jit.plant.rk4_scalar` (plain Python when the JIT is off), which avoids NumPy's
    per-call overhead on a single state; it agrees with :func:`step` to rounding.

    Parameters
    ----------
    params : ArmParams, default ArmParams()
        Settable later as ``arm.params = replace(arm.params, mass=3.0)`` (a load change, effective
        from the next step).
    dt : float, default 0.05
        Sample time (s), finite and > 0.
    voltage_limit : float or None, default None
        If given (> 0), the applied voltage is clipped to ``[-voltage_limit, voltage_limit]``.
    angle_bound : float, default 1e3
        ``|theta|`` (rad) beyond which a step raises :class:`PlantDivergenceError`; > 0, inf allowed.
    substeps : int, default DEFAULT_SUBSTEPS
    state : array_like, shape (3,), optional
        Initial state; zeros by default.

    Attributes
    ----------
    sample : int
        Steps taken since the last reset.
    saturated_samples : int
        Steps whose voltage was clipped.
    last_voltage : float
        Voltage (V) applied in the last step, after clipping (0.0 before the first step).
    last_saturated : bool
        Whether the last step's voltage was clipped.
    """

    def __init__(
        self,
        params: ArmParams = ArmParams(),  # noqa: B008 (frozen, so a shared default is safe)
        dt: float = 0.05,
        *,
        voltage_limit: float | None = None,
        angle_bound: float = 1e3,
        substeps: int = DEFAULT_SUBSTEPS,
        state: ArrayLike | None = None,
    ) -> None:
        self.params = params
        self._dt = _check_dt(dt)
        if voltage_limit is not None and not (
            _is_real(voltage_limit) and not math.isnan(voltage_limit) and voltage_limit > 0
        ):
            raise ValueError(f"voltage_limit must be a number > 0 (V) or None, got {voltage_limit!r}")
        self._voltage_limit = None if voltage_limit is None else float(voltage_limit)
        if not (_is_real(angle_bound) and not math.isnan(angle_bound) and angle_bound > 0):
            raise ValueError(f"angle_bound must be a number > 0 (rad, inf allowed), got {angle_bound!r}")
        self._angle_bound = float(angle_bound)
        self._substeps = _check_substeps(substeps)
        self._h = self._dt / self._substeps
        self.reset(state)

    # read-only settings
    @property
    def dt(self) -> float:
        """Sample time (s)."""
        return self._dt

    @property
    def substeps(self) -> int:
        """RK4 substeps per sample."""
        return self._substeps

    @property
    def voltage_limit(self) -> float | None:
        """Saturation level (V), or None for no saturation."""
        return self._voltage_limit

    @property
    def angle_bound(self) -> float:
        """Divergence bound on ``|theta|`` (rad)."""
        return self._angle_bound

    @property
    def params(self) -> ArmParams:
        """Physical parameters; assign a new :class:`ArmParams` to change the load."""
        return self._params

    @params.setter
    def params(self, params: ArmParams) -> None:
        self._coefficients = _coefficients(params)  # raises TypeError for anything else
        self._params = params

    @property
    def state(self) -> np.ndarray:
        """A copy of the state ``(theta [rad], omega [rad/s], current [A])``, shape (3,)."""
        return np.array([self._theta, self._omega, self._current])

    @property
    def time(self) -> float:
        """Time (s) since the last reset: ``sample * dt``."""
        return self.sample * self._dt

    def reset(self, state: ArrayLike | np.random.Generator | None = None) -> float:
        """Set the state (zeros by default) and clear the sample and saturation counters; returns
        the angle. A random generator (the :class:`Plant` protocol's ``reset(rng)``) is taken as
        no state: the arm starts at rest.

        Raises
        ------
        ValueError
            If ``state`` is not a finite array of shape (3,) or its angle exceeds ``angle_bound``.
        """
        if state is None or isinstance(state, np.random.Generator):
            state = np.zeros(3)
        state = np.asarray(state, dtype=float)
        if state.shape != (3,):
            raise ValueError(f"state must have shape (3,) = (theta, omega, current), got {state.shape}")
        if not np.all(np.isfinite(state)):
            raise ValueError(f"state must be finite, got {state}")
        if abs(state[0]) > self._angle_bound:
            raise ValueError(f"state's |theta| = {abs(state[0])} exceeds angle_bound = {self._angle_bound}")
        self._theta, self._omega, self._current = (float(x) for x in state)
        self.sample = 0
        self.saturated_samples = 0
        self.last_voltage = 0.0
        self.last_saturated = False
        return self._theta

    def step(self, voltage: float) -> float:
        """Hold ``voltage`` (V) for one sample and return the angle theta (rad) at its end.

        Raises
        ------
        ValueError
            If ``voltage`` is not a finite real number.
        PlantDivergenceError
            If the new state is non-finite or ``|theta| > angle_bound``; the arm keeps its last good
            state and counters.
        """
        if type(voltage) is not float:
            if isinstance(voltage, np.ndarray) and voltage.shape == ():
                voltage = voltage[()]
            if not _is_real(voltage):
                raise ValueError(f"voltage must be a finite real number (V), got {voltage!r}")
            voltage = float(voltage)
        if not math.isfinite(voltage):
            raise ValueError(
                f"voltage must be a finite real number (V), got {voltage!r} at sample {self.sample}"
            )
        limit = self._voltage_limit
        saturated = limit is not None and abs(voltage) > limit
        if saturated:
            voltage = math.copysign(limit, voltage)
        theta, omega, current = rk4_scalar(
            self._theta, self._omega, self._current, voltage, self._h, self._substeps, *self._coefficients
        )
        if not (math.isfinite(theta) and math.isfinite(omega) and math.isfinite(current)):
            reason = "non-finite state"
        elif abs(theta) > self._angle_bound:
            reason = f"|theta| = {abs(theta):.6g} rad exceeds angle_bound = {self._angle_bound:g} rad"
        else:
            self._theta, self._omega, self._current = theta, omega, current
            self.sample += 1
            self.saturated_samples += saturated
            self.last_voltage = voltage
            self.last_saturated = saturated
            return theta
        raise PlantDivergenceError(self.sample, np.array([theta, omega, current]), reason)

    @property
    def output(self) -> float:
        """The true output now: the angle theta (rad)."""
        return self._theta

    @property
    def last_input(self) -> float:
        """The input applied in the last step after clipping: :attr:`last_voltage` (V)."""
        return self.last_voltage

    def change(self, changes: dict) -> None:
        """A scheduled change of parameters (e.g. ``{"mass": 3.0}``), effective from the next step."""
        self.params = replace(self.params, **changes)

    #: The output is an angle: the regressor and the tracking error wrap it.
    wraps = True

    @property
    def input_limits(self) -> tuple[float, float]:
        """The voltage saturation ``(-voltage_limit, voltage_limit)`` (V; infinite without one)."""
        limit = math.inf if self._voltage_limit is None else self._voltage_limit
        return (-limit, limit)

    def inverse_input(self, theta: float, d1: float, d2: float, d3: float) -> float:
        """Equation (1) with the parameters in force: the voltage (V) that gives the angle
        ``theta`` (rad) its derivatives ``d1, d2, d3`` (rad/s, rad/s^2, rad/s^3)."""
        c3, c2, c1, c0 = inverse_coefficients(theta, self._params)
        return float(c3 * d3 + c2 * d2 + c1 * d1 + c0)

    def __repr__(self) -> str:
        return (
            f"SingleLinkArm(params={self._params!r}, dt={self._dt}, voltage_limit={self._voltage_limit}, "
            f"angle_bound={self._angle_bound}, substeps={self._substeps}, state={self.state.tolist()})"
        )


@runtime_checkable
class Plant(Protocol):
    """What the online loop needs of a plant (:class:`SingleLinkArm` is one,
    :class:`genfuzzy.plants.ODEPlant` another).

    ``reset(rng)`` restores the nominal parameters and the initial state (``rng`` for a random
    one, may be None) and returns the output y(0); ``step(u)`` holds the input ``u`` for one
    sample of ``dt`` s, clipped to ``input_limits = (low, high)``, and returns the true output at
    its end (raising :class:`PlantDivergenceError` if the plant diverges); ``output`` is the true
    output now, ``last_input`` the input the last step applied (after clipping), ``change`` a
    scheduled change of parameters (a disturbance: a mapping of parameter names to values,
    ValueError for a bad one), ``params`` the parameters in force (a dataclass or a mapping).

    Optional: ``wraps`` (True when the output is an angle; the regressor and the tracking error
    then wrap it; False if absent), ``runaway_rate`` (the output rate of a runaway, output units
    per second: the loop's catch brakes only a plant that names one; the arm's is the catch's
    own ``catch.speed``) and ``inverse_input(y, dy, d2y, d3y) -> u`` (the exact-model inverse,
    needed by the ``exact`` controller).
    """

    dt: float
    params: object

    @property
    def output(self) -> float: ...

    @property
    def last_input(self) -> float: ...

    @property
    def input_limits(self) -> tuple: ...

    def reset(self, rng) -> float: ...

    def step(self, u: float) -> float: ...

    def change(self, changes: dict) -> None: ...


def output_wraps(plant) -> bool:
    """Whether a plant's output is an angle: the arm's parameters (:class:`ArmParams`) or a plant
    whose ``wraps`` is True; the regressor and the tracking error then wrap it."""
    return isinstance(plant, ArmParams) or bool(getattr(plant, "wraps", False))
