"""A Gymnasium environment of the single-link arm, and the inverse fuzzy controller as its policy.

Optional extra ``gym`` (``pip install genfuzzy[gym]``). Importing this module registers
``genfuzzy/SingleLinkArm-v0`` (4000 steps of 0.05 s, ten periods of the paper's square reference),
so either of these works::

    import genfuzzy.envs, gymnasium as gym
    env = gym.make("genfuzzy/SingleLinkArm-v0")
    env = gym.make("genfuzzy.envs:genfuzzy/SingleLinkArm-v0")  # imports the module itself

The environment adds nothing to the physics: every step is one :meth:`genfuzzy.plant.SingleLinkArm.step`
(zero-order hold on the voltage, fixed-step RK4), the reference is
:func:`genfuzzy.reference.reference_trajectory` and load changes replace plant parameters exactly as in
:mod:`genfuzzy.loop`, so a policy trained here sees the plant the paper's loop controls.
:class:`FuzzyInversePolicy` runs an identified inverse model as the controller of equation (12): it
needs the reference ``lead`` samples ahead (the regressor's lead, 3 by default), so make the
environment with ``preview=spec.lead``; a shorter preview is refused.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import fields, replace
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike

from .plant import ArmParams, PlantDivergenceError, SingleLinkArm
from .reference import REFERENCE_SHAPES, ReferenceConfig, reference_trajectory

if TYPE_CHECKING:
    from .identification import RegressorSpec

__all__ = ["ENV_ID", "FuzzyInversePolicy", "SingleLinkArmEnv"]

#: Gymnasium id registered on import.
ENV_ID = "genfuzzy/SingleLinkArm-v0"

_PARAM_FIELDS = tuple(field.name for field in fields(ArmParams))
#: Uniform half-range of the ``randomize`` initial perturbation: theta (rad), omega (rad/s), current (A).
_RANDOM_STATE_HALF_RANGE = np.array([0.05, 0.05, 0.05])
#: Reference samples computed at reset; doubled on demand for longer episodes.
_REFERENCE_HORIZON = 4096


def _is_real(value: object) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _param_changes(changes: object, where: str) -> dict:
    """Validate a mapping of ArmParams field names to values (the values are checked by ArmParams)."""
    if not isinstance(changes, Mapping):
        raise ValueError(f"{where} must be a mapping of ArmParams fields to values, got {changes!r}")
    for key in changes:
        if key not in _PARAM_FIELDS:
            raise ValueError(
                f"{where}: unknown ArmParams field {key!r}; allowed fields: {', '.join(_PARAM_FIELDS)}"
            )
    return dict(changes)


def _load_schedule(load_changes: object, params: ArmParams, where: str) -> tuple:
    """Sorted ``((time, changes), ...)``; each entry is ``(time, mapping)`` or has ``.time``/``.changes``.

    The changes are applied once, cumulatively, to ``params`` so an invalid value fails here and not
    in the middle of an episode.
    """
    if isinstance(load_changes, (str, bytes, Mapping)) or not isinstance(load_changes, Sequence):
        raise ValueError(
            f"{where} must be a sequence of (time, {{field: value}}) pairs, got {load_changes!r}"
        )
    schedule = []
    for entry in load_changes:
        if hasattr(entry, "time") and hasattr(entry, "changes"):  # genfuzzy.loop.Disturbance
            time, changes = entry.time, entry.changes
        elif isinstance(entry, Sequence) and len(entry) == 2:
            time, changes = entry
        else:
            raise ValueError(f"{where}: each entry must be (time, {{field: value}}), got {entry!r}")
        if not (_is_real(time) and math.isfinite(time) and time >= 0):
            raise ValueError(f"{where}: time must be a finite number >= 0 (s), got {time!r}")
        schedule.append((float(time), _param_changes(changes, where)))
    schedule.sort(key=lambda item: item[0])
    for _, changes in schedule:
        params = replace(params, **changes)  # raises ValueError on a bad value
    return tuple(schedule)


class SingleLinkArmEnv(gym.Env):
    """The single-link arm tracking a reference, one sample of the paper's loop per step.

    Observation (physical units, float64, unbounded), shape ``(4 + preview,)``
        ``[theta (rad), omega (rad/s), current (A), yr(k), yr(k+1), ..., yr(k+preview) (rad)]`` at
        sample k: the arm's state and the reference-model output now and ``preview`` samples
        ahead. The reference is known ahead; the inverse controller of equation (12) reads it
        up to ``k + lead``.
    Action
        ``[V]``, the armature voltage (V) held for one sample; clipped to ``[-max_voltage, max_voltage]``
        (by :class:`~genfuzzy.plant.SingleLinkArm`'s saturation, so clipping is the plant's own).
    Reward
        ``-(theta(k+1) - yr(k+1))**2`` (rad^2): minus the squared tracking error at the sample the
        step ends on. Summed over an episode it is ``-N * MSE``.
    Termination
        When the arm diverges (:class:`~genfuzzy.plant.PlantDivergenceError`: non-finite state or
        ``|theta| > angle_bound``); the observation is then the last good state and ``info["diverged"]``
        the reason. Truncation comes from ``max_episode_steps`` (TimeLimit) at registration.

    Parameters
    ----------
    params : ArmParams, default ArmParams()
        Plant parameters at the start of every episode (Table I by default).
    dt : float, default 0.05
        Sample time (s).
    max_voltage : float, default 50.0
        Voltage limit (V), > 0.
    reference : str, ReferenceConfig or None, default "square"
        A shape of :data:`genfuzzy.reference.REFERENCE_SHAPES` other than ``"csv"`` (built with
        ``period`` and ``amplitude`` and the reference defaults otherwise), a full
        :class:`~genfuzzy.reference.ReferenceConfig` (``period`` and ``amplitude`` are then unused),
        or None for ``yr = 0`` (regulation at the hanging rest).
    period : float, default 20.0
        Reference period (s).
    amplitude : float, default 1.0
        Reference amplitude (rad).
    load_changes : sequence of (time, mapping), default ()
        At ``time`` (s) the named ArmParams fields take the given values, e.g. ``((50.0, {"mass": 3.0}),)``;
        applied at the first step whose start time is at or after ``time`` (as in :mod:`genfuzzy.loop`).
        :class:`genfuzzy.loop.Disturbance` objects are accepted too.
    render_mode : {None, "rgb_array"}
    angle_bound : float, default 1e3
        ``|theta|`` (rad) beyond which the arm is declared diverged.
    preview : int, default 1
        Samples of reference ahead in the observation, in [1, 10]; at least the ``lead`` of the
        regressor of a :class:`FuzzyInversePolicy` (the default regressor needs 3). The default
        keeps the registered environment's observation of shape (5,).

    Notes
    -----
    ``reset(seed=..., options=...)`` accepts the options ``"params"`` (a mapping of ArmParams fields
    that replaces the constructor's values for this episode, or an ArmParams), ``"load_changes"``
    (replaces the schedule for this episode), ``"state"`` (initial ``(theta, omega, current)``) and
    ``"randomize"`` (True: add a uniform perturbation of +/-0.05 in each state component, drawn from
    ``self.np_random``, to the initial state). By default every episode starts at rest at 0 rad.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(
        self,
        params: ArmParams = ArmParams(),  # noqa: B008 (frozen, so a shared default is safe)
        dt: float = 0.05,
        max_voltage: float = 50.0,
        reference: str | ReferenceConfig | None = "square",
        period: float = 20.0,
        amplitude: float = 1.0,
        load_changes: Sequence = (),
        render_mode: str | None = None,
        angle_bound: float = 1e3,
        preview: int = 1,
    ) -> None:
        if not isinstance(params, ArmParams):
            raise ValueError(f"params must be an ArmParams, got {type(params).__name__}")
        if not (_is_real(max_voltage) and math.isfinite(max_voltage) and max_voltage > 0):
            raise ValueError(f"max_voltage must be a finite number > 0 (V), got {max_voltage!r}")
        if (
            isinstance(preview, (bool, np.bool_))
            or not isinstance(preview, numbers.Integral)
            or not 1 <= preview <= 10
        ):
            raise ValueError(f"preview must be an integer in [1, 10] (samples), got {preview!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if reference is None or isinstance(reference, ReferenceConfig):
            self._reference = reference
        elif isinstance(reference, str) and reference in REFERENCE_SHAPES and reference != "csv":
            self._reference = ReferenceConfig(shape=reference, period=period, amplitude=amplitude)
        else:
            shapes = [s for s in REFERENCE_SHAPES if s != "csv"]
            raise ValueError(
                f"reference must be one of {shapes}, a ReferenceConfig or None, got {reference!r}"
            )
        self._base_params = params
        # The arm validates dt and angle_bound; it is reset (not rebuilt) every episode.
        self._arm = SingleLinkArm(params, dt, voltage_limit=max_voltage, angle_bound=angle_bound)
        self._base_schedule = _load_schedule(load_changes, params, "load_changes")
        self.max_voltage = float(max_voltage)
        self.preview = int(preview)
        self.render_mode = render_mode
        self.action_space = spaces.Box(-self.max_voltage, self.max_voltage, shape=(1,), dtype=np.float64)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(4 + self.preview,), dtype=np.float64)
        self._schedule = self._base_schedule
        self._next_change = 0
        self._k = 0
        self._yr = np.zeros(0)
        self._figure = None

    # ------------------------------------------------------------------------------------------
    # read-only views

    @property
    def dt(self) -> float:
        """Sample time (s)."""
        return self._arm.dt

    @property
    def params(self) -> ArmParams:
        """Plant parameters in force (load changes included)."""
        return self._arm.params

    @property
    def sample(self) -> int:
        """Steps taken since the last reset (k)."""
        return self._k

    @property
    def reference(self) -> ReferenceConfig | None:
        return self._reference

    def reference_output(self, n_samples: int) -> np.ndarray:
        """``yr(0) .. yr(n_samples + 1)`` (rad) of this environment's reference (zeros if None)."""
        if self._reference is None:
            return np.zeros(n_samples + 2)
        return reference_trajectory(self._reference, self.dt, n_samples)[1]

    # ------------------------------------------------------------------------------------------
    # Gymnasium API

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        options = {} if options is None else options
        allowed = ("params", "load_changes", "state", "randomize")
        for key in options:
            if key not in allowed:
                raise ValueError(f"unknown reset option {key!r}; allowed options: {', '.join(allowed)}")
        params = options.get("params", self._base_params)
        if not isinstance(params, ArmParams):
            params = replace(self._base_params, **_param_changes(params, "options['params']"))
        schedule = self._base_schedule
        if "load_changes" in options:
            schedule = _load_schedule(options["load_changes"], params, "options['load_changes']")
        state = np.zeros(3) if options.get("state") is None else np.array(options["state"], dtype=float)
        if options.get("randomize", False):
            state = state + self.np_random.uniform(-_RANDOM_STATE_HALF_RANGE, _RANDOM_STATE_HALF_RANGE)
        self._arm.params = params
        self._arm.reset(state)  # validates shape, finiteness and the angle bound
        self._schedule = schedule
        self._next_change = 0
        self._k = 0
        if self._yr.size < _REFERENCE_HORIZON + 2:
            self._yr = self.reference_output(_REFERENCE_HORIZON)
        return self._observation(), self._info()

    def step(self, action: ArrayLike) -> tuple[np.ndarray, float, bool, bool, dict]:
        voltage = np.asarray(action, dtype=float).reshape(-1)
        if voltage.size != 1:
            raise ValueError(f"action must hold one voltage (V), got shape {np.shape(action)}")
        time = self._k * self.dt
        while self._next_change < len(self._schedule) and self._schedule[self._next_change][0] <= time + 1e-9:
            self._arm.params = replace(self._arm.params, **self._schedule[self._next_change][1])
            self._next_change += 1
        info = {}
        terminated = False
        try:
            self._arm.step(float(voltage[0]))  # saturates to max_voltage
        except PlantDivergenceError as exc:
            terminated = True
            info["diverged"] = exc.reason
        else:
            self._k += 1
        observation = self._observation()
        reward = -float((observation[0] - observation[3]) ** 2)
        info.update(self._info())
        return observation, reward, terminated, False, info

    def render(self) -> np.ndarray | None:
        """An RGB image (H, W, 3) uint8 of the arm (solid) and the reference angle (dashed)."""
        if self.render_mode is None:
            gym.logger.warn("render() called with render_mode=None; pass render_mode='rgb_array'")
            return None
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        if self._figure is None:
            figure = Figure(figsize=(3.0, 3.0), dpi=80)
            FigureCanvasAgg(figure)
            axes = figure.add_axes((0.05, 0.05, 0.9, 0.82))
            axes.set_xlim(-1.2, 1.2)
            axes.set_ylim(-1.2, 1.2)
            axes.set_aspect("equal")
            axes.set_axis_off()
            (reference_line,) = axes.plot([0, 0], [0, -1], "--", color="tab:gray", lw=1.5)
            (arm_line,) = axes.plot([0, 0], [0, -1], "-o", color="tab:blue", lw=3, markevery=[1])
            axes.plot([0], [0], "ks", ms=6)
            title = axes.set_title("", fontsize=9)
            self._figure = (figure, arm_line, reference_line, title)
        figure, arm_line, reference_line, title = self._figure
        theta, yr = self._arm.state[0], self._yr[self._k]
        # Angles from the downward vertical, counter-clockwise positive: the tip is (sin, -cos).
        arm_line.set_data([0.0, math.sin(theta)], [0.0, -math.cos(theta)])
        reference_line.set_data([0.0, math.sin(yr)], [0.0, -math.cos(yr)])
        title.set_text(f"t = {self._k * self.dt:.2f} s   theta = {theta:+.3f} rad")
        figure.canvas.draw()
        return np.asarray(figure.canvas.buffer_rgba())[..., :3].copy()

    def close(self) -> None:
        self._figure = None

    # ------------------------------------------------------------------------------------------

    def _observation(self) -> np.ndarray:
        k = self._k
        if k + self.preview >= self._yr.size:  # a longer episode than computed: recompute twice as far
            self._yr = self.reference_output(2 * (self._yr.size - 2))
        return np.concatenate([self._arm.state, self._yr[k : k + self.preview + 1]])

    def _info(self) -> dict:
        return {
            "time": self._k * self.dt,
            "voltage": self._arm.last_voltage,
            "saturated": self._arm.last_saturated,
            "mass": self._arm.params.mass,
        }


class FuzzyInversePolicy:
    """An identified inverse model used as the controller on :class:`SingleLinkArmEnv` observations.

    Equation (12) with the regressor's lead L: ``u(k) = f(yr(k+L), yr(k+L-1), ..., u(k-1), ...)``,
    the inverse model evaluated on the row of :func:`genfuzzy.identification.regressor_rows` at
    index ``k + L`` built from the reference in place of the measured angle, as
    :func:`genfuzzy.loop.run_online`'s controller builds it. The observation must carry the
    reference up to ``yr(k + L)`` (an environment made with ``preview >= L``). The policy keeps
    the last few ``yr`` values and its own past voltages; before the first sample both are zero,
    as the arm rests at 0 rad and 0 V (the loop's convention).

    Call :meth:`reset` at the start of every episode.

    Parameters
    ----------
    system : callable (N, n) -> (N,)
        The inverse model, normally a :class:`genfuzzy.fuzzy.FuzzySystem` trained on rows of
        ``regressor_spec``; physical units in (rad, V), volts out.
    regressor_spec : RegressorSpec
        The regressor the model was identified with; its ``lead`` is the preview the policy needs.
    dt : float
        Sample time (s); the environment's.
    voltage_limit : float or None, default None
        The environment's ``max_voltage``. The policy clips its output to it so that the voltages it
        remembers are the ones the plant received.
    """

    def __init__(
        self,
        system,
        regressor_spec: RegressorSpec,
        dt: float,
        voltage_limit: float | None = None,
    ) -> None:
        # Imported here so that the environment itself needs only the plant and the reference.
        from .identification import RegressorSpec, query_rows

        if not callable(system):
            raise ValueError(f"system must be callable on (N, n) rows, got {type(system).__name__}")
        if not isinstance(regressor_spec, RegressorSpec):
            raise ValueError(f"regressor_spec must be a RegressorSpec, got {type(regressor_spec).__name__}")
        if not (_is_real(dt) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a finite number > 0 (s), got {dt!r}")
        if voltage_limit is not None and not (_is_real(voltage_limit) and voltage_limit > 0):
            raise ValueError(f"voltage_limit must be a number > 0 (V) or None, got {voltage_limit!r}")
        self._query_rows = query_rows
        self.system = system
        self.regressor_spec = regressor_spec
        self.dt = float(dt)
        self.voltage_limit = None if voltage_limit is None else float(voltage_limit)
        # Index -1 holds sample k + lead, index -1 - lead sample k, ...
        self._size = regressor_spec.max_lag + regressor_spec.lead + 1
        self.reset()

    @property
    def preview(self) -> int:
        """Samples of reference ahead the policy reads: the regressor's lead (the env's ``preview``)."""
        return self.regressor_spec.lead

    def reset(self) -> None:
        """Forget the history: the reference and the voltage are zero before the first sample."""
        self._yr = np.zeros(self._size)
        self._u = np.zeros(self._size)

    def __call__(self, observation: ArrayLike) -> np.ndarray:
        """The voltage u(k) (V), shape (1,), for the observation of sample k."""
        observation = np.asarray(observation, dtype=float)
        lead = self.preview
        if observation.ndim != 1 or observation.size < 4 + lead:
            raise ValueError(
                f"observation must have shape ({4 + lead},) or longer: the regressor's lead {lead} needs "
                f"yr(k) .. yr(k + {lead}) (make the environment with preview={lead}), "
                f"got shape {observation.shape}"
            )
        self._yr[:-1] = self._yr[1:]
        self._u[:-1] = self._u[1:]
        self._yr[-1 - lead :] = observation[3 : 4 + lead]  # yr(k) .. yr(k + lead)
        self._u[-1 - lead :] = 0.0  # u(k) is being computed; later ones are never read (lags > lead)
        row = self._query_rows(self._yr, self._u, self._size - 1 - lead, self.regressor_spec, self.dt)
        voltage = float(np.asarray(self.system(row[None, :]), dtype=float).reshape(-1)[0])
        if self.voltage_limit is not None and math.isfinite(voltage):
            voltage = min(max(voltage, -self.voltage_limit), self.voltage_limit)
        self._u[-1 - lead] = voltage
        return np.array([voltage])


if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="genfuzzy.envs:SingleLinkArmEnv", max_episode_steps=4000)
