"""The online genetic-fuzzy inverse control loop (paper Section VII, Fig. 4).

Every sample k: (1) apply the scheduled changes of the plant; (2) measure y(k) through the
sensor; (3) the online identifier takes the newest regressor row into its sliding window and runs
its GA generations; (4) the controller copies the identifier's best chromosome and computes u(k)
from the reference model's output ahead (equation 12); (5) the plant holds u(k) for one sample.
The baselines (PID, the exact-model inverse, the adaptive inverses) run through the same loop,
sensor, scenarios and metrics. Unless ``measurement_filter`` is set, the identifier's filter is
chosen from the noise measured over the first samples (:mod:`genfuzzy.noise`).
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, field, fields, replace

import numpy as np
from threadpoolctl import threadpool_limits

from .control import (
    ADAPTIVE_BASES,
    PID,
    AdaptiveInverse,
    CatchConfig,
    ExactInverse,
    FuzzyInverse,
)
from .detect import ChangeDetector, DetectConfig
from .identification import ExcitationConfig, IdentifierConfig, excitation_rows
from .noise import NOISE_SAMPLES, estimate_noise, noise_cutoff
from .online import OnlineIdentifier, reference_row_range, warm_start
from .plant import DEFAULT_SUBSTEPS, ArmParams, Plant, PlantDivergenceError, SingleLinkArm, output_wraps
from .reference import LowPassFilter, ReferenceConfig, ReferenceStream
from .results import RunResult, SampleTimes
from .runlog import ArrayLog
from .sensor import SENSOR_OK, FaultConfig, Sensor
from .settings import check_number, setting, validate

__all__ = [
    "Disturbance",
    "LoopConfig",
    "History",
    "run_online",
    "for_plant",
    "LOOP_BLAS_THREADS",
    "PLANT_MAX",
]

#: BLAS threads inside :func:`run_online`: the loop's products are small, a second thread costs
#: more than it gives, and a run's last bits then do not depend on the machine's thread count.
LOOP_BLAS_THREADS = 1
#: Largest value accepted for any plant parameter (SI units): beyond it nothing physical is left.
PLANT_MAX = 1e6
CONTROLLERS = ("fuzzy", "pid", "exact", *ADAPTIVE_BASES)
#: Samples between two shifts of the loop's rolling histories (and reference rows streamed per
#: shift); the loop's memory is a few arrays of about this length, whatever the run's length.
_HISTORY_CHUNK = 1000
#: Reference rows per block when the input scaling takes their range.
_SCALING_CHUNK = 10_000


@dataclass(frozen=True)
class Disturbance:
    """At ``time`` (s) the plant parameters named in ``changes`` take new values (a load change)."""

    time: float
    changes: dict


def _gains(key: str, names: tuple, values) -> tuple:
    if not isinstance(values, (tuple, list)) or len(values) != len(names):
        raise ValueError(f"{key} must be a tuple of {len(names)} gains ({', '.join(names)}), got {values!r}")
    return tuple(
        float(check_number(f"{key}.{n}", v, low=0, high=1e6)) for n, v in zip(names, values, strict=True)
    )


@dataclass(frozen=True)
class LoopConfig:
    """Everything an online run needs besides the random seed.

    Each setting's unit, range and meaning are in its field's metadata
    (:func:`genfuzzy.settings.setting_rows`, the scenario-file reference); messages name the
    settings as a scenario file does. ``plant``, ``reference``, ``identifier``, ``excitation``,
    ``catch``, ``detect`` and ``faults`` are config objects of their own; ``pid_gains`` is
    (Kp V/rad, Ki V/(rad s), Kd V s/rad) and ``feedback_gains`` (Kp V/rad, Kd V s/rad) a feedback
    term u = f(yr...) + Kp (yr - y) + Kd (dyr - dy) added to the inverse controllers (beyond the
    paper; (0, 0) is its pure feedforward). :meth:`paper` is the paper's configuration.

    ``plant`` is the arm's :class:`~genfuzzy.plant.ArmParams` (the default) or any
    :class:`~genfuzzy.plant.Plant` object (e.g. :mod:`genfuzzy.plants`): its ``dt`` must be
    ``dt``, its disturbances are tried on a copy of it before the run, it clips its own input
    (``input_limits``; ``voltage_limit`` and ``angle_bound`` are the arm's) and, unless it is an
    angle (``wraps``), the regressor does not wrap its output. The gains and the units named
    V and rad are then the plant's input and output units.
    """

    dt: float = setting(0.05, low=1e-4, high=1.0, unit="s", doc="sample time")
    duration: float = setting(200.0, low=0, low_open=True, high=1e6, unit="s", doc="length of the run")
    plant: ArmParams | Plant = field(default_factory=ArmParams)
    disturbances: tuple = ()
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    identifier: IdentifierConfig = field(default_factory=IdentifierConfig)
    window: int = setting(
        400, key="identifier.window", low=1, high=10**6, integer=True, doc="rows in the window"
    )
    generations_per_sample: int = setting(
        2, key="identifier.generations_per_sample", low=0, high=1000, integer=True, doc="online (0: frozen)"
    )
    online_full_fits: int = setting(
        4,
        key="identifier.online_full_fits",
        low=1,
        high=10**6,
        integer=True,
        doc="children per online generation given the full least squares (first-order hybrid)",
    )
    warm_generations: int = setting(
        200, key="identifier.warm_generations", low=0, high=10**6, integer=True, doc="offline warm start"
    )
    online_mutation_scale: float = setting(
        0.05, key="identifier.online_mutation_scale", low=0, high=100, doc="mutation steps online, relative"
    )
    ridge_target: str = setting(
        "warm", key="identifier.ridge_target", choices=("previous", "warm"), doc="least-squares prior"
    )
    prior_time_constant: float = setting(
        5.0, key="identifier.prior_time_constant", low=0, high=1e7, unit="s", doc="prior's average"
    )
    forgetting: float = setting(
        0.0, key="identifier.forgetting", low=0, high=1e7, unit="s", doc="row weight exp(-age/forgetting)"
    )
    excitation: ExcitationConfig = field(default_factory=ExcitationConfig)
    noise_std: float = setting(0.0, low=0, high=1.0, unit="rad", doc="measurement noise")
    encoder_counts: int = setting(
        0, low=0, high=10**9, integer=True, doc="encoder counts per revolution (0: ideal)"
    )
    measurement_delay: int = setting(
        0, low=0, high=1000, integer=True, doc="whole samples the measurement arrives late"
    )
    measurement_filter: float | None = setting(
        None,
        low=0,
        high=1e4,
        allow_none=True,
        unit="rad/s",
        doc="low-pass of the identifier's signals (0: off; unset: from the measured noise)",
    )
    measurement_filter_order: int = setting(5, low=1, high=8, integer=True, doc="its order")
    voltage_limit: float | None = setting(
        None, low=0, low_open=True, high=1e4, allow_none=True, unit="V", doc="input saturation"
    )
    controller: str = setting(
        "fuzzy", choices=CONTROLLERS, doc="fuzzy inverse, PID, exact inverse or an adaptive inverse"
    )
    pid_gains: tuple = (5.0, 20.0, 5.0)
    feedback_gains: tuple = (0.0, 0.0)
    catch: CatchConfig = field(default_factory=CatchConfig)
    detect: DetectConfig = field(default_factory=DetectConfig)
    angle_bound: float = setting(1e4, low=0, low_open=True, high=1e12, unit="rad", doc="divergence bound")
    faults: FaultConfig = field(default_factory=FaultConfig)
    sensor_max_jump: float = setting(
        1.0, low=0, low_open=True, high=1e6, unit="rad", doc="a larger jump is a spike"
    )
    stuck_samples: int = setting(20, low=2, high=10**7, integer=True, doc="repeats that mean a stuck sensor")
    max_invalid_samples: int = setting(
        100, low=1, high=10**8, integer=True, doc="invalid samples in a row that stop the run"
    )

    def __post_init__(self):
        validate(self)
        if not isinstance(self.plant, (ArmParams, Plant)):
            raise ValueError(
                "plant must be an ArmParams or a plant (reset, step, change, dt, input_limits, params, "
                f"output, last_input), got {type(self.plant).__name__}"
            )
        for name, cls in (
            ("reference", ReferenceConfig),
            ("identifier", IdentifierConfig),
            ("excitation", ExcitationConfig),
            ("catch", CatchConfig),
            ("detect", DetectConfig),
            ("faults", FaultConfig),
        ):
            if not isinstance(getattr(self, name), cls):
                raise ValueError(f"{name} must be a {cls.__name__}, got {type(getattr(self, name)).__name__}")
        object.__setattr__(self, "pid_gains", _gains("pid", ("kp", "ki", "kd"), self.pid_gains))
        object.__setattr__(self, "feedback_gains", _gains("feedback", ("kp", "kd"), self.feedback_gains))
        object.__setattr__(self, "disturbances", tuple(self.disturbances))
        self._check_consistent()

    def _check_consistent(self) -> None:
        """The checks between settings (each names the settings involved)."""
        dt, duration = self.dt, self.duration
        if duration / dt > 2e7:
            raise ValueError(f"duration / dt must be at most 2e7 samples, got {duration / dt:.3g}")
        ident = self.identifier
        spec = ident.regressor
        min_window = max(2 * ident.n_inputs, spec.max_lag + 1)
        if self.window < min_window:
            raise ValueError(
                f"identifier.window must be at least {min_window} rows for these lags and inputs, got {self.window}"
            )
        ex = self.excitation
        if ex.hold_min < dt:
            raise ValueError(
                f"excitation.hold_min must be at least one sample (dt = {dt} s), got {ex.hold_min}"
            )
        min_ex = (spec.max_lag + 4 * ident.n_rules + 10) * dt
        if ex.duration < min_ex:
            raise ValueError(
                f"excitation.duration must be at least {min_ex:g} s (enough rows for "
                f"{ident.n_rules} rules at dt = {dt}), got {ex.duration}"
            )
        if self.faults.stuck_at is not None:
            check_number("faults.stuck_at", self.faults.stuck_at, low=0, high=duration)
        if not isinstance(self.plant, ArmParams):
            self._check_plant()
        else:
            self._check_arm()
        ref = self.reference
        if ref.step_time is not None and ref.step_time < dt:
            raise ValueError(f"reference.step_time must be at least dt = {dt} s, got {ref.step_time}")
        if dt > ref.period / 4:
            raise ValueError(f"dt must be at most reference.period / 4 = {ref.period / 4:g} s, got {dt}")
        if duration < ref.period:
            raise ValueError(
                f"duration ({duration} s) must be at least one reference period (reference.period = "
                f"{ref.period} s)"
            )

    def _check_plant(self) -> None:
        """A plant object: its dt, the arm-only settings, the exact inverse, and every scheduled
        change tried in time order on a copy of it (the plant's own checks, messages naming the
        disturbance)."""
        plant = self.plant
        if plant.dt != self.dt:
            raise ValueError(f"the plant's dt ({plant.dt} s) must equal dt = {self.dt} s")
        if self.voltage_limit is not None:
            raise ValueError(
                "voltage_limit is the arm's saturation; a plant of its own clips its input "
                f"(input_limits = {plant.input_limits})"
            )
        if self.controller == "exact" and not callable(getattr(plant, "inverse_input", None)):
            raise ValueError(
                f"controller = 'exact' needs a plant with an exact inverse (inverse_input); "
                f"{type(plant).__name__} has none"
            )
        trial = copy.deepcopy(plant)
        trial.reset(None)
        for i, d in enumerate(self.disturbances):
            _check_disturbance(d, f"disturbance[{i}]", self.duration, arm=False)
        for i, d in enumerate(sorted(self.disturbances, key=lambda d: d.time)):
            try:
                trial.change(dict(d.changes))
            except (ValueError, TypeError) as exc:
                msg = (
                    str(exc)
                    .replace("'change.", f"'disturbance[{i}].")
                    .replace("plant.", f"disturbance[{i}].")
                )
                raise ValueError(msg) from None

    def _check_arm(self) -> None:
        """The arm's parameters, their changes and the integrator's stability."""
        dt, duration = self.dt, self.duration
        for name in (f.name for f in fields(ArmParams)):
            check_number(f"plant.{name}", getattr(self.plant, name), high=PLANT_MAX)
        param_sets = [("plant", self.plant)]
        params = self.plant
        for i, d in enumerate(self.disturbances):
            _check_disturbance(d, f"disturbance[{i}]", duration)
        for i, d in enumerate(sorted(self.disturbances, key=lambda d: d.time)):
            try:
                params = replace(params, **d.changes)
            except ValueError as exc:
                raise ValueError(str(exc).replace("ArmParams.", f"disturbance[{i}].")) from None
            param_sets.append((f"disturbance[{i}]", params))
        for label, p in param_sets:  # explicit RK4: La/Ra must span a few substeps
            tau = p.inductance / p.resistance
            if tau < dt / DEFAULT_SUBSTEPS / 2.5:
                raise ValueError(
                    f"{label}.inductance / {label}.resistance (the armature time constant, "
                    f"{tau:.3g} s) must be at least {dt / DEFAULT_SUBSTEPS / 2.5:.3g} s at dt = {dt} s "
                    f"for the integrator to be stable"
                )

    @classmethod
    def paper(cls, **changes) -> LoopConfig:
        """The paper's configuration: its identifier and GA, pure GA online with full mutation
        steps and one generation per sample, no feedback, catch or change detector."""
        base = {
            "identifier": IdentifierConfig.paper(),
            "generations_per_sample": 1,
            "online_mutation_scale": 1.0,
            "ridge_target": "previous",
            "prior_time_constant": 0.0,
            "feedback_gains": (0.0, 0.0),
            "catch": CatchConfig(speed=0.0),
            "detect": DetectConfig(ratio=0.0),
        }
        return cls(**{**base, **changes})

    @property
    def n_samples(self) -> int:
        return int(round(self.duration / self.dt))


def _check_disturbance(d, key: str, duration: float, arm: bool = True) -> None:
    """A disturbance's time and values; its names against the arm's parameters (``arm=False``:
    a plant object checks them itself)."""
    if not isinstance(d, Disturbance):
        raise ValueError(f"{key} must be a Disturbance, got {type(d).__name__}")
    t = check_number(f"{key}.time", d.time, low=0, low_open=True)
    if t >= duration:
        raise ValueError(f"{key}.time must be within (0, duration = {duration}), got {t}")
    if not isinstance(d.changes, dict) or not d.changes:
        raise ValueError(f"{key} must change at least one plant parameter (e.g. mass = 3.0)")
    if not arm:
        for name, value in d.changes.items():
            check_number(f"{key}.{name}", value, low=-PLANT_MAX, high=PLANT_MAX)
        return
    names = [f.name for f in fields(ArmParams)]
    for name, value in d.changes.items():
        if name not in names:
            raise ValueError(f"unknown setting '{key}.{name}' (allowed: {', '.join(sorted(names))})")
        check_number(f"{key}.{name}", value, high=PLANT_MAX)
    try:
        ArmParams(**d.changes)
    except ValueError as exc:
        raise ValueError(str(exc).replace("ArmParams.", f"{key}.")) from None


class History:
    """The loop's rolling padded histories of the reference (``r``, model output ``yr``), the
    measurement ``y``, the input ``u``, the sensor's ``valid`` flags, and the identifier's
    filtered ``yf``, ``uf`` (``y``, ``u`` themselves without the measurement filter).

    Index ``pad + k - off`` holds sample k; the plant rests at 0 V and its output ``y0`` (the
    reference at its offset) before t = 0. The
    reference is streamed ahead (the controller reads its output ``lead`` samples ahead); when a
    read would pass the end, the last ``keep`` entries move to the front and the rest is refilled,
    so the loop's memory stays a few arrays of about ``chunk`` entries however long the run.
    The first ``head`` samples' measurements, flags and inputs are also kept in order (``head_y``,
    ``head_valid``, ``head_u``), whatever the shifts: the noise probe reads them.
    """

    def __init__(
        self,
        reference,
        dt: float,
        spec,
        cutoff: float = 0.0,
        order: int = 3,
        chunk: int = 1000,
        y0: float = 0.0,
        head: int = 0,
    ):
        self.head = head
        self.head_y, self.head_valid, self.head_u = [], [], []
        self.pad = spec.max_lag + 2
        self.lead = spec.lead
        self.chunk = chunk
        self.keep = max(self.pad, self.lead) + self.lead
        self.size = size = self.keep + chunk
        self.off = 0
        self._stream = ReferenceStream(reference, dt)
        self.r, self.yr = np.zeros(size), np.zeros(size)
        self.r[self.pad :], self.yr[self.pad :] = self._stream.next(size - self.pad)
        self.y, self.u = np.zeros(size), np.zeros(size)
        if reference.offset:
            self.r[: self.pad] = self.yr[: self.pad] = reference.offset
        if y0:
            self.y[: self.pad] = y0
        self.valid = np.ones(size, dtype=bool)
        self._filters = None
        self.yf, self.uf = self.y, self.u
        if cutoff > 0:
            self._filters = (LowPassFilter(cutoff, order, dt), LowPassFilter(cutoff, order, dt))
            self.yf, self.uf = np.zeros(size), np.zeros(size)

    def index(self, k: int) -> int:
        """The history index of sample ``k`` (shifting the histories when needed)."""
        i = self.pad + k - self.off
        if i + self.lead == self.size:
            zero_fill = [self.y, self.u] + ([self.yf, self.uf] if self._filters else [])
            keep, chunk = self.keep, self.chunk
            for h in [self.r, self.yr, self.valid, *zero_fill]:
                h[:keep] = h[chunk:]
            self.r[keep:], self.yr[keep:] = self._stream.next(chunk)
            self.valid[keep:] = True
            for h in zero_fill:
                h[keep:] = 0.0
            self.off += chunk
            i -= chunk
        return i

    def start_filter(self, cutoff: float, order: int, dt: float, i: int) -> None:
        """Switch the filter on at history index ``i``, the last of the ``head`` samples (its
        angle recorded, not its voltage), filtering them from rest as if it had run from the start."""
        self._filters = (LowPassFilter(cutoff, order, dt), LowPassFilter(cutoff, order, dt))
        self.yf, self.uf = np.zeros(self.size), np.zeros(self.size)
        pairs = ((self.yf, self.head_y, i + 1), (self.uf, self.head_u, i))
        for (h, seq, end), filt in zip(pairs, self._filters, strict=True):
            f = filt.apply(seq)
            m = min(f.size, end)  # the samples still held (all of them before the first shift)
            h[end - m : end] = f[f.size - m :]

    def record_y(self, i: int, y: float) -> None:
        self.y[i] = y
        if len(self.head_y) < self.head:
            self.head_y.append(y)
            self.head_valid.append(bool(self.valid[i]))
        if self._filters:
            self.yf[i] = self._filters[0].step(y)

    def record_u(self, i: int, u: float) -> None:
        self.u[i] = u
        if len(self.head_u) < self.head:
            self.head_u.append(u)
        if self._filters:
            self.uf[i] = self._filters[1].step(u)


def _start_identifier(config: LoopConfig, rng, stop):
    """Warm-start the online identifier; its input scaling also covers the controller's queries,
    known ahead from the reference (with past voltages in the rows they are not: data only)."""
    spec = config.identifier.regressor
    ref_rows = None
    if not spec.u_lags:
        ref_rows = reference_row_range(
            config.reference, spec, config.dt, config.n_samples, int(_SCALING_CHUNK)
        )
    ident, info, (Xe, te) = warm_start(config, rng, scaling_rows=ref_rows, stop=stop)
    online = OnlineIdentifier(config, ident, Xe, te)
    online.prepare()
    return online, info


def _controller(config: LoopConfig, online, plant, warm_rng):
    if config.controller == "fuzzy":
        return FuzzyInverse(online, config.feedback_gains, config.catch, config.dt)
    if config.controller == "pid":
        return PID(config.pid_gains, config.dt)
    if config.controller in ADAPTIVE_BASES:
        # the fuzzy identifier's memory: its forgetting time, else its window's length
        f = config.forgetting
        lam = math.exp(-config.dt / f) if f > 0 else 1.0 - 1.0 / config.window
        basis, spec = ADAPTIVE_BASES[config.controller]
        spec = spec or config.identifier.regressor
        X0, t0, _ = excitation_rows(config.excitation, config.plant, config.dt, warm_rng, spec)
        return AdaptiveInverse(basis, spec, config.dt, lam, config.feedback_gains, X0, t0)
    return ExactInverse(
        plant, config.reference, config.dt, config.n_samples, config.feedback_gains, chunk=int(_HISTORY_CHUNK)
    )


class _NoiseProbe:
    """The measurement filter chosen from the measured noise (``measurement_filter`` unset):
    the learner (the online identifier, or an adaptive controller) is copied before it learns;
    after :data:`~genfuzzy.noise.NOISE_SAMPLES` samples :meth:`decide` estimates the noise
    (:func:`~genfuzzy.noise.estimate_noise`); if it calls for a filter, the histories are
    filtered from the start and the learner restarts from its copy, so no noisy row stays in
    its memory. Without noise nothing changes: the run is the unfiltered one, bit for bit."""

    def __init__(self, config: LoopConfig, learner, rows_spec):
        self.pending = config.measurement_filter is None and learner is not None
        self.saved = copy.deepcopy(learner) if self.pending else None
        self.order = max(rows_spec.y_lags)
        self.info = {}

    def decide(self, config: LoopConfig, hist: History, i: int):
        """The restarted learner if the filter starts now, else None."""
        self.pending = False
        sigma = estimate_noise(np.array(hist.head_y), valid=np.array(hist.head_valid))
        cutoff = noise_cutoff(sigma, self.order)
        self.info = {"noise_estimate": sigma, "measurement_filter": cutoff}
        if cutoff <= 0:
            return None
        hist.start_filter(cutoff, config.measurement_filter_order, config.dt, i)
        learner = self.saved
        if hasattr(learner, "detector"):
            learner.detector = ChangeDetector(config.detect, config.dt, filtered=True)
        return learner


def _may_learn(config: LoopConfig, hist: History, i: int, k: int, spec=None) -> bool:
    """Whether sample ``k``'s row (of ``spec``, the identifier's by default) may enter the
    window: online learning on, a full row and every lag valid."""
    spec = spec or config.identifier.regressor
    if config.generations_per_sample <= 0 or k < spec.first_row + 1:
        return False
    return all(hist.valid[i - j] for j in spec.y_lags)


def run_online(
    config: LoopConfig, rng, *, plant=None, callback=None, stop=None, log=None, observer=None
) -> RunResult:
    """Run the online identify-and-control loop (or a baseline controller through the same loop).

    ``plant`` (a :class:`~genfuzzy.plant.Plant`) replaces ``config.plant``, checked as there;
    the loop resets it (nominal parameters, initial state) before the warm start's excitation and
    again before the run.

    ``rng`` (a seed or Generator) is the root of independent streams: warm start, GA, noise,
    faults. ``callback(k, n)`` is called after every sample; ``stop()`` is polled every sample and a
    non-empty string stops the run cleanly with that reason (everything so far is returned).
    ``log`` (:class:`~genfuzzy.runlog.ArrayLog` by default, or a streaming
    :class:`~genfuzzy.runlog.StreamLog`) receives every sample. ``observer`` watches the fuzzy
    controller: ``on_warm_start(system, warm_info)`` once, then ``on_sample(k, t, system, xn)``
    with the system that computed u(k) and its normalized query row; it must not change them.
    BLAS runs on :data:`LOOP_BLAS_THREADS` thread for the whole run.
    """
    if plant is not None:
        config = replace(config, plant=plant)
    with threadpool_limits(limits=LOOP_BLAS_THREADS, user_api="blas"):
        return _run_online(config, rng, callback, stop, log, observer)


def for_plant(config: LoopConfig) -> LoopConfig:
    """The config as the loop runs it on its plant (the arm's: ``config`` itself).

    For a plant object the regressor wraps the output only if it is an angle (``wraps``), and
    the catch, the arm's brake for a runaway over the top, works only if the plant names the
    output rate that is a runaway (``runaway_rate``, output units per second), which is then
    the catch's speed; a level or a servo without one has no catch.
    """
    if isinstance(config.plant, ArmParams):
        return config
    spec = config.identifier.regressor
    if spec.wrap and not output_wraps(config.plant):
        config = replace(config, identifier=replace(config.identifier, regressor=replace(spec, wrap=False)))
    rate = getattr(config.plant, "runaway_rate", None)
    speed = 0.0 if rate is None or config.catch.speed == 0 else float(rate)
    if speed != config.catch.speed:
        config = replace(config, catch=replace(config.catch, speed=speed))
    return config


def _make_plant(config: LoopConfig, rng):
    """The plant of a run and its output y(0): the arm built from its parameters at rest, or the
    config's plant object reset (its own random initial state from ``rng``)."""
    if isinstance(config.plant, ArmParams):
        arm = SingleLinkArm(
            config.plant, config.dt, voltage_limit=config.voltage_limit, angle_bound=config.angle_bound
        )
        return arm, arm.output
    plant = config.plant
    return plant, float(plant.reset(rng.spawn(1)[0]))


def _run_online(config: LoopConfig, rng, callback, stop, log, observer) -> RunResult:
    rng = np.random.default_rng(rng)
    warm_rng, ga_rng, noise_rng, fault_rng = rng.spawn(4)
    config = for_plant(config)
    started = time.perf_counter()
    dt, n = config.dt, config.n_samples
    fuzzy_ctrl = config.controller == "fuzzy"
    adaptive = config.controller in ADAPTIVE_BASES
    online, warm_info = _start_identifier(config, warm_rng, stop) if fuzzy_ctrl else (None, {})
    plant, y0 = _make_plant(config, rng)
    spec = config.identifier.regressor
    if adaptive and ADAPTIVE_BASES[config.controller][1] is not None:  # rows of its own
        own = ADAPTIVE_BASES[config.controller][1]
        lags = tuple(range(max(spec.max_lag, own.max_lag) + 1))
        spec = replace(spec, y_lags=lags, u_lags=(), coordinates="lags", lead=max(spec.lead, own.lead))
    hist = History(
        config.reference,
        dt,
        spec,
        (config.measurement_filter or 0.0) if fuzzy_ctrl or adaptive else 0.0,
        config.measurement_filter_order,
        chunk=int(_HISTORY_CHUNK),
        y0=y0,
        head=NOISE_SAMPLES if config.measurement_filter is None else 0,
    )
    controller = _controller(config, online, plant, warm_rng)
    sensor = Sensor(
        config.noise_std,
        config.faults,
        config.sensor_max_jump,
        config.stuck_samples,
        config.max_invalid_samples,
        noise_rng,
        fault_rng,
        encoder_counts=config.encoder_counts,
        delay=config.measurement_delay,
    )
    rows_spec = controller.spec if adaptive else config.identifier.regressor
    probe = _NoiseProbe(config, online if fuzzy_ctrl else controller if adaptive else None, rows_spec)
    schedule = sorted(config.disturbances, key=lambda d: d.time)
    next_change = 0
    log = ArrayLog() if log is None else log
    cols = log.start(config)
    system = None  # the controller's FuzzySystem, built only for an observer
    if observer is not None and online is not None:
        system = online.ident.best_system()
        observer.on_warm_start(system, warm_info)
    status, status_sample, reason = "complete", None, ""
    timer = SampleTimes(dt)
    loop_start = tick = time.perf_counter()
    k = 0
    for k in range(n):
        if k:
            now = time.perf_counter()
            timer.add(now - tick)
            tick = now
        tk = k * dt
        while next_change < len(schedule) and schedule[next_change].time <= tk + 1e-9:
            plant.change(schedule[next_change].changes)
            next_change += 1
        theta = plant.output
        y, flag = sensor.measure(theta, k, tk)
        i = hist.index(k)
        if flag != SENSOR_OK:
            cols["sensor"][k] = flag
            hist.valid[i] = False
            if sensor.failed:
                status, status_sample, reason = "sensor_fault", k, sensor.failed
                break
        hist.record_y(i, y)
        if probe.pending and k + 1 >= NOISE_SAMPLES:
            restarted = probe.decide(config, hist, i)
            warm_info["sensor_noise"] = probe.info
            if restarted is not None and online is not None:
                online = controller.online = restarted
                if observer is not None:
                    system = online.ident.best_system()
            elif restarted is not None:
                controller = restarted
        if online is not None:
            if _may_learn(config, hist, i, k):
                if online.learn(hist.yf, hist.uf, i, k, ga_rng) and observer is not None:
                    system = online.ident.best_system()
                cols["best_cost"][k] = online.ident.state.best_cost
        elif adaptive and _may_learn(config, hist, i, k, controller.spec):
            controller.learn(hist.yf, hist.uf, i)
        u_cmd = controller.voltage(k, i, hist)
        if online is not None:
            cols["unfired"][k] = controller.unfired
        hist.u[i] = u_cmd
        _record(cols, k, tk, hist, i, theta, u_cmd, plant)
        try:
            if not math.isfinite(u_cmd):
                raise PlantDivergenceError(
                    k, getattr(plant, "state", plant.output), f"non-finite voltage command at sample {k}"
                )
            plant.step(u_cmd)
        except PlantDivergenceError as exc:
            cols["u"][k] = u_cmd
            status, status_sample, reason = "diverged", k, str(exc)
            k += 1
            break
        cols["u"][k] = plant.last_input
        hist.record_u(i, plant.last_input)
        if callback is not None:
            callback(k, n)
        if observer is not None and online is not None:
            observer.on_sample(k, tk, system, controller.query)
        why = stop() if stop is not None else ""
        if why:
            status, status_sample, reason = "interrupted", k, why
            k += 1
            break
    else:
        k = n
    end = time.perf_counter()
    if k > timer.n:  # the last sample's iteration
        timer.add(end - tick)
    return RunResult(
        **log.finish(k),
        status=status,
        status_sample=status_sample,
        reason=reason,
        seconds=time.perf_counter() - started,
        loop_seconds=end - loop_start,
        warm_start=warm_info,
        catch_samples=controller.catch.samples if online is not None else 0,
        detections=tuple(online.detections) if online is not None else (),
        sample_times=timer,
    )


def _record(cols: dict, k: int, tk: float, hist: History, i: int, theta: float, u_cmd: float, plant) -> None:
    """Sample ``k``'s log entries before the plant steps."""
    cols["t"][k] = tk
    cols["r"][k] = hist.r[i]
    cols["yr"][k] = hist.yr[i]
    cols["y"][k] = hist.y[i]
    cols["theta"][k] = theta
    cols["u_command"][k] = u_cmd
    cols["mass"][k] = getattr(plant.params, "mass", math.nan)
