"""Plants other than the arm: a generic sampled ODE plant and three library plants.

The online loop talks to a plant only through the :class:`~genfuzzy.plant.Plant` protocol
(``reset(rng) -> y0``, ``step(u) -> y``, ``dt``, ``input_limits``, ``change(changes)``,
``params``, ``output``, ``last_input``; optionally ``wraps`` and ``inverse_input``).
:class:`ODEPlant` implements it for any ``f(x, u, params) -> dx/dt`` with an output function,
integrated by fixed-step classical RK4 with the input held over the sample (zero-order hold).

The library plants, each a factory ``f(dt=..., **params)`` that a scenario file names as
``plant.model = "genfuzzy.plants:two_tank"``:

* :func:`two_tank`: a coupled two-tank level process (pump voltage in, lower tank level out),
  outflows through the square root of the levels (Torricelli);
* :func:`dc_motor`: a DC motor position servo with viscous and Coulomb friction, no gravity.

The third plant of the documentation, the arm with another motor, is the arm itself
(``[plant] torque_constant = 0.5, inductance = 2.0``). They live here, beside the protocol's
generic implementation, so a user finds them by ``import genfuzzy.plants`` and a scenario file
by module path; none of the loop's defaults was tuned on them (docs/plants.md).
"""

from __future__ import annotations

import copy
import importlib
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields, is_dataclass, replace

import numpy as np

from .plant import DEFAULT_SUBSTEPS, Plant, PlantDivergenceError
from .settings import check_number

__all__ = ["ODEPlant", "TankParams", "MotorParams", "two_tank", "dc_motor", "load_plant", "plant_params"]


def plant_params(params) -> dict:
    """Plant parameters (a dataclass or a mapping, a plant's ``params``) as a plain dict."""
    if is_dataclass(params):
        return {f.name: getattr(params, f.name) for f in fields(params)}
    if isinstance(params, Mapping):
        return dict(params)
    raise ValueError(f"a plant's params must be a dataclass or a mapping, got {type(params).__name__}")


def _changed(params, changes: dict, where: str = "change"):
    """``params`` with ``changes`` applied: ``dataclasses.replace`` or a mapping update; an
    unknown name is a ValueError listing the allowed ones."""
    names = [f.name for f in fields(params)] if is_dataclass(params) else list(params)
    for key in changes:
        if key not in names:
            raise ValueError(f"unknown setting '{where}.{key}' (allowed: {', '.join(sorted(names))})")
    if is_dataclass(params):
        return replace(params, **changes)
    return {**params, **changes}


class ODEPlant:
    """A sampled plant ``dx/dt = f(x, u, params)``, ``y = output(x, params)``.

    Each :meth:`step` clips the input to ``input_limits``, holds it for ``dt`` and integrates
    ``substeps`` classical RK4 steps, then applies ``project`` to the state (e.g. levels >= 0)
    and returns the output.

    Parameters
    ----------
    f : callable ``(x (n,), u float, params) -> dx/dt (n,)``
    output : callable ``(x (n,), params) -> float``
    x0 : array_like (n,), or callable ``(params, rng) -> x (n,)``
        The state at :meth:`reset`.
    params : frozen dataclass or mapping
        Nominal parameters; :meth:`reset` restores them, :meth:`change` replaces some.
    dt : float
        Sample time (s).
    input_limits : (float, float), default (-inf, inf)
        The input saturation (the plant's units, e.g. V).
    wraps : bool, default False
        Whether the output is an angle (the regressor and the tracking error wrap it).
    output_bound : float, default inf
        ``|y|`` beyond which a step raises :class:`~genfuzzy.plant.PlantDivergenceError`.
    runaway_rate : float, optional
        The output rate (output units/s) of a runaway; the loop's catch brakes only a plant
        that names one (:func:`genfuzzy.loop.for_plant`).
    inverse : callable ``(y, dy, d2y, d3y, params) -> u``, optional
        The exact-model inverse on output derivatives (the ``exact`` controller); without it that
        controller is refused.
    project : callable ``(x, params) -> x``, optional
        Applied to the state after each step (physical constraints).
    validate : callable ``(params) -> None``, optional
        Raises ValueError for invalid parameters (called at construction and on every change).
    substeps : int, default DEFAULT_SUBSTEPS
    discrete : bool, default False
        ``f(x, u, params)`` is the next state ``x(k+1)`` itself (a discrete-time plant), taken
        once per step instead of integrated.
    model : str
        A name for summaries (e.g. ``"genfuzzy.plants:two_tank"``).
    """

    def __init__(
        self,
        f: Callable,
        output: Callable,
        x0,
        params,
        dt: float,
        *,
        input_limits: tuple = (-math.inf, math.inf),
        wraps: bool = False,
        output_bound: float = math.inf,
        runaway_rate: float | None = None,
        inverse: Callable | None = None,
        project: Callable | None = None,
        validate: Callable | None = None,
        substeps: int = DEFAULT_SUBSTEPS,
        discrete: bool = False,
        model: str = "",
    ) -> None:
        self.dt = float(check_number("dt", dt, low=0, low_open=True))
        lo, hi = (float(v) for v in input_limits)
        if not lo < hi or math.isnan(lo) or math.isnan(hi):
            raise ValueError(f"input_limits must be (low, high) with low < high, got {input_limits!r}")
        self.input_limits = (lo, hi)
        self.wraps = bool(wraps)
        self.output_bound = float(output_bound)
        if runaway_rate is not None:
            self.runaway_rate = float(check_number("runaway_rate", runaway_rate, low=0, low_open=True))
        self.substeps = int(check_number("substeps", substeps, low=1, integer=True))
        self._f, self._output, self._x0 = f, output, x0
        self._project, self._validate = project, validate
        self._inverse = inverse
        self.model = model
        self.discrete = bool(discrete)
        if validate is not None:
            validate(params)
        self.nominal = params
        self.reset(None)

    def reset(self, rng=None) -> float:
        """Nominal parameters, the initial state, counters cleared; returns the output y(0)."""
        self.params = self.nominal
        x0 = self._x0(self.params, rng) if callable(self._x0) else self._x0
        self._x = np.array(x0, dtype=float)
        self.sample = 0
        self.last_input = 0.0
        self.output = float(self._output(self._x, self.params))
        return self.output

    @property
    def state(self) -> np.ndarray:
        """A copy of the state, shape (n,)."""
        return self._x.copy()

    def __getattr__(self, name: str):
        # inverse_input exists only when an inverse was given (the exact controller checks for it)
        if name == "inverse_input" and self.__dict__.get("_inverse") is not None:
            inverse = self.__dict__["_inverse"]
            return lambda y, d1, d2, d3: float(inverse(y, d1, d2, d3, self.params))
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def change(self, changes: dict) -> None:
        """Replace some parameters (e.g. ``{"outlet2": 3e-5}``), effective from the next step."""
        params = _changed(self.params, changes)
        if self._validate is not None:
            self._validate(params)
        self.params = params

    def step(self, u: float) -> float:
        """Hold ``u`` (clipped to the input limits) for ``dt`` and return the output at the end."""
        u = float(u)
        if not math.isfinite(u):
            raise ValueError(f"the input must be finite, got {u!r} at sample {self.sample}")
        lo, hi = self.input_limits
        u = min(max(u, lo), hi)
        f, p, x = self._f, self.params, self._x
        h = self.dt / self.substeps
        for _ in range(0 if self.discrete else self.substeps):
            k1 = np.asarray(f(x, u, p), dtype=float)
            k2 = np.asarray(f(x + 0.5 * h * k1, u, p), dtype=float)
            k3 = np.asarray(f(x + 0.5 * h * k2, u, p), dtype=float)
            k4 = np.asarray(f(x + h * k3, u, p), dtype=float)
            x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        if self.discrete:
            x = np.asarray(f(x, u, p), dtype=float)
        if self._project is not None:
            x = np.asarray(self._project(x, p), dtype=float)
        y = float(self._output(x, p))
        if not (np.all(np.isfinite(x)) and math.isfinite(y)):
            raise PlantDivergenceError(self.sample, x, "non-finite state")
        if abs(y) > self.output_bound:
            raise PlantDivergenceError(self.sample, x, f"|y| = {abs(y):.6g} exceeds {self.output_bound:g}")
        self._x, self.output, self.last_input = x, y, u
        self.sample += 1
        return y

    def __repr__(self) -> str:
        return f"ODEPlant(model={self.model!r}, params={self.params!r}, dt={self.dt})"


def _check_positive(params, names, where: str) -> None:
    for f in fields(params):
        value = getattr(params, f.name)
        if f.name in names:
            check_number(f"{where}.{f.name}", value, low=0, low_open=True, high=1e6)
        else:
            check_number(f"{where}.{f.name}", value, low=0, high=1e6)


# --------------------------------------------------------------------------------------------------
# Coupled two-tank level process


@dataclass(frozen=True)
class TankParams:
    """A pump fills the upper tank, which drains into the lower one, which drains out (SI).

    ``A1 dh1/dt = k u - a1 sqrt(2 g h1)``, ``A2 dh2/dt = a1 sqrt(2 g h1) - a2 sqrt(2 g h2)``;
    the output is the lower level h2. A valve change is ``outlet2`` (the lower outlet's area).
    At 6 V the levels settle at about 0.3 m with a time constant of a few seconds each.
    """

    pump_gain: float = 8e-6  # k, m^3/(s V): pump flow per volt
    area1: float = 5e-4  # A1, m^2: upper tank cross-section
    area2: float = 5e-4  # A2, m^2: lower tank cross-section
    outlet1: float = 2e-5  # a1, m^2: upper outlet (into the lower tank)
    outlet2: float = 2e-5  # a2, m^2: lower outlet (the valve)
    gravity: float = 9.81  # g, m/s^2
    level0: float = 0.3  # m: initial lower level (both tanks at rest there at start)

    def __post_init__(self):
        _check_positive(self, ("pump_gain", "area1", "area2", "outlet1", "outlet2", "gravity"), "plant")


def _tank_rates(x, u, p: TankParams):
    h1, h2 = max(x[0], 0.0), max(x[1], 0.0)
    g2 = 2.0 * p.gravity
    q1 = p.outlet1 * math.sqrt(g2 * h1)
    q2 = p.outlet2 * math.sqrt(g2 * h2)
    return np.array([(p.pump_gain * u - q1) / p.area1, (q1 - q2) / p.area2])


def tank_equilibrium(level: float, p: TankParams) -> tuple[np.ndarray, float]:
    """State (h1, h2) and pump voltage that hold the lower level at ``level`` (m) at rest."""
    q = p.outlet2 * math.sqrt(2.0 * p.gravity * level)
    h1 = (q / p.outlet1) ** 2 / (2.0 * p.gravity)
    return np.array([h1, level]), q / p.pump_gain


def _lower_level(x, p: TankParams) -> float:
    return x[1]


def _tank_start(p: TankParams, rng) -> np.ndarray:
    return tank_equilibrium(p.level0, p)[0]


def _non_negative(x, p) -> np.ndarray:
    return np.maximum(x, 0.0)


def _tank_inverse(y, d1, d2, d3, p: TankParams) -> float:
    """Pump voltage that makes h2 follow (y, y', y''): h1 from the lower tank's balance, then
    the upper tank's inflow (relative degree 2; d3 unused)."""
    s2g = math.sqrt(2.0 * p.gravity)
    y = max(y, 1e-9)
    s1 = max((p.area2 * d1 + p.outlet2 * s2g * math.sqrt(y)) / (p.outlet1 * s2g), 0.0)  # sqrt(h1)
    ds1 = (p.area2 * d2 + p.outlet2 * s2g * d1 / (2.0 * math.sqrt(y))) / (p.outlet1 * s2g)
    dh1 = 2.0 * s1 * ds1
    return (p.area1 * dh1 + p.outlet1 * s2g * s1) / p.pump_gain


def two_tank(dt: float = 0.05, *, voltage_max: float = 12.0, **params) -> ODEPlant:
    """The coupled two-tank level process (:class:`TankParams`): pump voltage in [0, voltage_max]
    V, lower level (m) out, starting at rest at ``level0``; levels are kept >= 0."""
    p = TankParams(**params)
    check_number("plant.voltage_max", voltage_max, low=0, low_open=True, high=1e4)
    return ODEPlant(
        _tank_rates,
        _lower_level,
        _tank_start,
        p,
        dt,
        input_limits=(0.0, float(voltage_max)),
        output_bound=1e3,
        inverse=_tank_inverse,
        project=_non_negative,
        model="genfuzzy.plants:two_tank",
    )


# --------------------------------------------------------------------------------------------------
# DC motor position servo


@dataclass(frozen=True)
class MotorParams:
    """A DC motor turning an inertia, no gravity (SI): state (theta, omega, current).

    ``J domega/dt = Kt i - B omega - Fc tanh(omega / slip)``, ``La di/dt = V - Ra i - Ke omega``;
    the output is the position theta (rad, not wrapped: a servo's position). Coulomb friction
    ``Fc`` is smoothed over ``slip`` rad/s so the fixed-step integrator stays exact enough.
    """

    inertia: float = 0.5  # J, kg m^2
    friction: float = 0.2  # B, N m s/rad: viscous friction
    coulomb: float = 1.0  # Fc, N m: Coulomb friction
    slip: float = 0.05  # rad/s: speed over which the Coulomb friction changes sign
    resistance: float = 1.0  # Ra, ohm
    inductance: float = 0.5  # La, H
    back_emf: float = 1.0  # Ke, V s/rad
    torque_constant: float = 1.0  # Kt, N m/A

    def __post_init__(self):
        _check_positive(self, ("inertia", "slip", "resistance", "inductance", "torque_constant"), "plant")


def _motor_rates(x, u, p: MotorParams):
    omega, current = x[1], x[2]
    torque = p.torque_constant * current - p.friction * omega - p.coulomb * math.tanh(omega / p.slip)
    return np.array(
        [omega, torque / p.inertia, (u - p.resistance * current - p.back_emf * omega) / p.inductance]
    )


def _position(x, p: MotorParams) -> float:
    return x[0]


def _motor_inverse(y, d1, d2, d3, p: MotorParams) -> float:
    """V = Ra i + La di/dt + Ke omega with i = (J y'' + B y' + Fc tanh(y'/slip)) / Kt."""
    tanh = math.tanh(d1 / p.slip)
    current = (p.inertia * d2 + p.friction * d1 + p.coulomb * tanh) / p.torque_constant
    dfric = p.coulomb * (1.0 - tanh * tanh) / p.slip * d2
    dcurrent = (p.inertia * d3 + p.friction * d2 + dfric) / p.torque_constant
    return p.resistance * current + p.inductance * dcurrent + p.back_emf * d1


def dc_motor(dt: float = 0.05, *, voltage_max: float = 24.0, **params) -> ODEPlant:
    """The DC motor position servo (:class:`MotorParams`): voltage in [-voltage_max,
    voltage_max] V, position (rad) out, from rest at 0."""
    p = MotorParams(**params)
    check_number("plant.voltage_max", voltage_max, low=0, low_open=True, high=1e4)
    return ODEPlant(
        _motor_rates,
        _position,
        np.zeros(3),
        p,
        dt,
        input_limits=(-float(voltage_max), float(voltage_max)),
        output_bound=1e4,
        inverse=_motor_inverse,
        model="genfuzzy.plants:dc_motor",
    )


# --------------------------------------------------------------------------------------------------
# Plants named by a scenario file


def load_plant(model: str, dt: float, params: Mapping | None = None):
    """The plant ``"package.module:factory"`` builds: ``factory(dt=dt, **params)``.

    Raises
    ------
    ValueError
        Naming ``plant.model`` if the name is malformed, the module or factory cannot be
        imported, the factory refuses the parameters, or what it returns is not a
        :class:`~genfuzzy.plant.Plant` (its ``dt`` must be ``dt``).
    """
    if not isinstance(model, str) or model.count(":") != 1 or not all(model.split(":")):
        raise ValueError(f"plant.model must be 'arm' or 'package.module:factory', got {model!r}")
    module_name, attr = model.split(":")
    try:
        factory = getattr(importlib.import_module(module_name), attr)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"plant.model = {model!r}: cannot import it ({exc})") from None
    try:
        plant = factory(dt=dt, **dict(params or {}))
    except TypeError as exc:
        raise ValueError(f"plant.model = {model!r}: the factory refuses these parameters ({exc})") from None
    if not isinstance(plant, Plant):
        raise ValueError(
            f"plant.model = {model!r} must return a plant (reset, step, change, dt, input_limits, "
            f"params, output, last_input), got {type(plant).__name__}"
        )
    if plant.dt != dt:
        raise ValueError(f"plant.model = {model!r}: the plant's dt {plant.dt} differs from dt = {dt}")
    if not getattr(plant, "model", ""):
        try:
            plant.model = model
        except AttributeError:
            pass
    return plant


def trial_copy(plant):
    """A deep copy of ``plant`` to try changes on (validation before a run)."""
    return copy.deepcopy(plant)
