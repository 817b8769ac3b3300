"""The online genetic-fuzzy inverse control loop (paper Section VII, Fig. 4).

Every sample k:

1. measure the arm, y(k) = theta(k) + noise (the noise has its own random stream);
2. push the regressor row of index k (inputs from y(k..), u(k-2..), target u(k-1)) into the
   identifier's sliding window (a ring buffer of ``window`` rows);
3. run ``generations_per_sample`` GA generations on the window (the survivors are re-evaluated,
   since the window moved);
4. copy the identifier's best chromosome into the controller and compute
   u(k) = f(yr(k+1), yr(k), ..., u(k-1), ...) with the same regressor function (equation 12);
5. apply u(k) (clipped to the voltage limit, if any) for one sample under zero-order hold.

Load changes replace plant parameters at scheduled times. The controller can also be a baseline
(PID, the exact-model inverse) running through the same loop, scenarios and metrics.
"""

from __future__ import annotations

import bisect
import math
import time
from collections import deque
from dataclasses import dataclass, field, replace

import numpy as np
from threadpoolctl import threadpool_limits

from . import fuzzy
from . import plant as plant_mod
from .fuzzy import evaluate_linear
from .identification import (
    Identifier,
    IdentifierConfig,
    fit_scaling,
    identify,
    regressor_rows,
    regressor_targets,
    valid_indices,
)
from .plant import ArmParams, PlantDivergenceError, SingleLinkArm
from .reference import DerivativeStream, LowPassFilter, ReferenceConfig, ReferenceStream
from .runlog import ArrayLog

__all__ = [
    "Disturbance",
    "ExcitationConfig",
    "FaultConfig",
    "LoopConfig",
    "RunResult",
    "excitation_voltage",
    "excitation_data",
    "warm_start",
    "run_online",
]


@dataclass(frozen=True)
class Disturbance:
    """At ``time`` (s) the plant parameters named in ``changes`` take new values (a load change)."""

    time: float
    changes: dict

    def apply(self, params: ArmParams) -> ArmParams:
        return replace(params, **self.changes)


@dataclass(frozen=True)
class ExcitationConfig:
    """The open-loop voltage that excites the arm for offline identification (the warm start).

    Random voltage levels, uniform in [-level, level] V, each held for a random time in
    [hold_min, hold_max] s, smoothed by the critically damped filter (a/(s+a))**3 with
    a = ``smoothing`` rad/s so that the voltage, like a tracking controller's, has no jumps. With
    the default +-18 V at 2 kg (18 V holds 1.16 rad) the arm stays in about +-1.5 rad, the
    working range of the +-1 rad reference.
    """

    level: float = 18.0  # V
    hold_min: float = 1.0  # s
    hold_max: float = 3.0  # s
    smoothing: float = 3.0  # rad/s
    duration: float = 120.0  # s


def excitation_voltage(config: ExcitationConfig, dt: float, rng: np.random.Generator) -> np.ndarray:
    """Voltage samples (V) of the excitation signal for ``config.duration`` seconds."""
    from .reference import reference_model_output

    n = int(round(config.duration / dt))
    holds = []
    total = 0.0
    while total < config.duration:
        h = rng.uniform(config.hold_min, config.hold_max)
        holds.append(h)
        total += h
    levels = rng.uniform(-config.level, config.level, len(holds))
    edges = np.cumsum(holds)
    t = np.arange(n) * dt
    raw = levels[np.searchsorted(edges, t, side="right").clip(0, len(levels) - 1)]
    return reference_model_output(raw, dt, config.smoothing, 3)[1:]


def excitation_data(params: ArmParams, dt: float, voltages: np.ndarray) -> np.ndarray:
    """Angles y(0..N-1) of the arm from rest driven by ``voltages`` (u(k) applied after y(k))."""
    states = plant_mod.simulate(params, dt, voltages)
    return states[:-1, 0]


@dataclass(frozen=True)
class CatchConfig:
    """The catch: a velocity brake for a runaway or swinging arm (beyond the paper).

    Why: the inverse controller is a feedforward of the reference, and the arm with a constant
    voltage is bistable. A damped pendulum driven by a constant torque has, beside its
    equilibrium, a running solution (the arm spinning at about V / (B + Kt Ke / Ra)) as soon as
    the torque exceeds a threshold of the order of 4 / pi times the normalized damping times
    m g d (about 0.4 m g d with Table I's damping at 1 kg), and the hold voltage at 1 rad is
    0.84 m g d. After a large load drop the 2 kg model's voltage throws the arm over the top, and
    no later feedforward voltage needs to stop it: the arm stays in the spin until a reversal of
    the reference happens to brake it (measured at 1 kg without the catch: caught again in 3 of 5 seeds, one late).

    When the measured speed differs from the reference model's by more than ``speed`` (rad/s,
    backward differences) for ``confirm`` samples in a row with the same sign (a single spike of
    the sensor gives two opposite signs), the controller adds ``-gain * (speed error)`` to its
    voltage until the speed error falls below ``release * speed``; with ``lead`` > 0 (s) the brake is
    ``-gain * (e + lead * de/dt)`` (``de/dt`` the backward difference of the speed error ``e``), a
    lead that cancels the armature's lag: the motor's torque follows its voltage with the time
    constant La/Ra (1 s with Table I's values), and a brake switched on and off at the peaks of
    the speed error then acts a second late, near the next swing's reversal, and pumps the swing
    instead of damping it (measured at 1 kg: the arm swung about the reference for 20 s under
    176-180 braking samples in two of five seeds, and a gain of 20 made it worse; with the lead
    24-26 samples). The default is Table I's La/Ra, a motor datasheet value; set it to your
    actuator's electrical time constant (0: the plain velocity brake). When a catch starts, every row
    in the identifier's window has its weight multiplied by ``discount`` (1 by default: the
    change detector already forgets the window after a load change; 0.05 was the default of the
    plain brake, before the detector). With ``learn`` false the rows whose lags or target hold a
    braking sample also stay out of the window.

    With the lead the brake damps, so the threshold came down from 2 to 1 rad/s (the reference's
    fastest speed is about 1.1 rad/s; in tracking the speed error stays far below it and the catch
    never acts: the nominal runs are bit-identical with and without it): after a load change the
    catch now also damps the first swings of the arm about the reference, which a feedforward
    cannot (measured over seeds 0-4, README: first period after 3 / 4 / 1 / 5 kg 0.15-0.16 /
    0.20-0.21 / 0.27-0.30 / 0.23-0.27 rad against 0.16-0.18 / 0.26-0.33 / 0.49-0.53 / 0.34-0.39
    at 2 rad/s). ``speed = 0``
    turns it off (the paper's pure inverse, and the paper preset).
    """

    speed: float = 1.0
    gain: float = 10.0
    confirm: int = 3
    release: float = 0.5
    learn: bool = True
    discount: float = 1.0
    lead: float = 1.0

    def __post_init__(self):
        if not (math.isfinite(self.lead) and 0 <= self.lead <= 100):
            raise ValueError(f"catch.lead must be a finite number in [0, 100] s, got {self.lead!r}")
        if not (math.isfinite(self.speed) and self.speed >= 0):
            raise ValueError(f"catch.speed must be a finite number >= 0 rad/s, got {self.speed!r}")
        if not (math.isfinite(self.gain) and self.gain >= 0):
            raise ValueError(f"catch.gain must be a finite number >= 0 V s/rad, got {self.gain!r}")
        if not (isinstance(self.confirm, int) and 1 <= self.confirm <= 1000):
            raise ValueError(f"catch.confirm must be an integer in [1, 1000], got {self.confirm!r}")
        if not (0 <= self.release <= 1):
            raise ValueError(f"catch.release must be in [0, 1], got {self.release!r}")
        if not (0 <= self.discount <= 1):
            raise ValueError(f"catch.discount must be in [0, 1], got {self.discount!r}")


@dataclass(frozen=True)
class DetectConfig:
    """The change detector: forget the window when the plant has changed (beyond the paper).

    Why: the sliding window keeps the old plant's rows for ``window`` samples after a sudden load
    change, and where the controller queries the model (the reference's plateaus) those stale rows
    are the only data, so the old voltage holds the arm off the reference until they leave (at
    4 kg the voltage stayed at 18-20 V against the 33 V needed for the whole first period).

    Every sample, before the new row enters the window, the best chromosome predicts its target
    (the innovation ``e = u - f(x)``); an exponential average of ``e**2`` with time constant
    ``time_constant`` (s) is compared with the best chromosome's cost on the window (its mean
    squared error, not below ``floor`` V^2), the lowest the cost was over the last ``memory`` s:
    the rows of a change enter the window as they are tested and raise its cost at once (one
    row of e**2 adds e**2 / window), so measured against the current cost an isolated large
    innovation can never exceed ``window * dt / time_constant`` times it (40 by default), and
    after a load change on a smooth reference the innovations stayed below ratio 50 in 4 of 5
    seeds while they were 2,600-9,500 times the cost before the change (``memory = 0``: the
    current cost, the behaviour before). When the average exceeds ``ratio`` times that for
    ``confirm`` samples in a row, every row then in the window has its weight multiplied by
    ``discount`` (rows pushed afterwards weigh 1). The detector rests for ``holdoff`` s after the
    start (the warm-start model meeting closed-loop data is no change of the plant) and after
    every detection.
    With that memory the innovations after the paper's load changes reach 730-16,000 times the
    cost before them (5 in a row), at most 80 in runs without a change (random steps, dt 0.05 s)
    and up to 290 while the model re-learns after a change at dt 0.02 s, hence ``ratio = 400``.
    Under the loop's measurement filter the detector fires at ``ratio * filter_scale``: the
    noise raises the cost and the filter smooths a change's first innovations over its time
    constant, so a 3 kg change reaches only 31-49 times the cost
    before it at 0.005 rad of noise (at most 6 before the change); at 400 * 0.05 it fires after
    every one (README, "the detector under the measurement filter").
    ``ratio = 0`` turns it off (the paper preset does; the default is on since it was measured
    to recover the 4 kg change in 3 periods in 10 of 10 seeds against 6 of 10). Measured in the
    README ("the change detector").

    With ``rescale`` > 0 (s, and the warm prior of ``ridge_target = "warm"``) the detector also
    rescales the prior the least squares pulls toward: for ``rescale`` s after a detection the
    prior is the one held at the detection times a gain ``g = sum(u f) / sum(f f)`` (limited to
    [0.1, 10]), refitted every sample over the rows pushed since the detection, ``f`` the
    prediction of the best chromosome's rules with the held prior's consequents. A load change
    mostly scales the arm's inverse (gravity and inertia grow with the mass), so the rules the
    new rows do not reach start near the new plant instead of the old one; afterwards the slow
    average of the prior goes on from there.

    With ``burst`` > 0 (s) the identifier runs ``burst_generations`` GA generations per sample
    (instead of the loop's ``generations_per_sample``) from ``burst_delay`` s after every
    detection for ``burst`` s, spending compute where the new plant's model is learned; a run
    without a detection is bit-identical to one without the burst. Off by default. Measured
    (seeds 0-9, 2 -> 0.5 and 2 -> 5 kg at 60 s; README, honest notes): four generations for 40
    s from the detection lower the median RMSE of the third period after the change from 0.0166
    / 0.0177 rad to 0.0135 / 0.0142 and the final from 0.0008 / 0.0012 to 0.0006 / 0.0012, but
    the recoveries within 3 periods go from 7 + 8 to 9 + 7 of 10 (the first period after 5 kg is
    worse: the window holds few of the new plant's rows and the extra selection fits them);
    with a 20 s delay 8 + 8; after the up-and-down suite case's drop to 1.5 kg the arm spins
    longer (seeds 0-1). Each extra generation costs about as much as the first, so the sample
    time during a burst of four is about twice the default's.
    """

    ratio: float = 400.0
    time_constant: float = 0.5
    confirm: int = 5
    holdoff: float = 30.0
    floor: float = 0.01
    memory: float = 0.5
    discount: float = 0.03
    rescale: float = 10.0
    filter_scale: float = 0.05
    burst: float = 0.0
    burst_generations: int = 4
    burst_delay: float = 0.0

    def __post_init__(self):
        for name, low, high, low_open in (
            ("ratio", 0.0, 1e6, False),
            ("filter_scale", 0.0, 1e3, True),
            ("time_constant", 0.0, 1e4, True),
            ("holdoff", 0.0, 1e6, False),
            ("floor", 0.0, 1e6, True),
            ("memory", 0.0, 1e4, False),
            ("discount", 0.0, 1.0, False),
            ("rescale", 0.0, 1e6, False),
            ("burst", 0.0, 1e6, False),
            ("burst_delay", 0.0, 1e6, False),
        ):
            v = getattr(self, name)
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            if not ok or v < low or v > high or (low_open and v == low):
                interval = f"({low:g}, {high:g}]" if low_open else f"[{low:g}, {high:g}]"
                raise ValueError(f"detect.{name} must be a finite number in {interval}, got {v!r}")
        if (
            isinstance(self.confirm, bool)
            or not isinstance(self.confirm, int)
            or not 1 <= self.confirm <= 1000
        ):
            raise ValueError(f"detect.confirm must be an integer in [1, 1000], got {self.confirm!r}")
        g = self.burst_generations
        if isinstance(g, bool) or not isinstance(g, int) or not 1 <= g <= 1000:
            raise ValueError(f"detect.burst_generations must be an integer in [1, 1000], got {g!r}")


@dataclass(frozen=True)
class FaultConfig:
    """Sensor faults injected into the measurement (for robustness studies; off by default).

    Each sample the measurement is lost (NaN) with probability ``dropout_rate``, or gets a spike
    of +-``spike_size`` rad with probability ``spike_rate``; from ``stuck_at`` s for ``stuck_for``
    s the sensor repeats its last value. Drawn from a random stream of their own.
    """

    dropout_rate: float = 0.0
    spike_rate: float = 0.0
    spike_size: float = 0.5  # rad
    stuck_at: float | None = None  # s
    stuck_for: float = 0.0  # s

    @property
    def active(self) -> bool:
        return (
            self.dropout_rate > 0 or self.spike_rate > 0 or (self.stuck_at is not None and self.stuck_for > 0)
        )


#: Sensor flags per sample in :class:`RunResult` ``sensor``.
SENSOR_OK, SENSOR_DROPPED, SENSOR_SPIKE, SENSOR_STUCK = 0, 1, 2, 3


@dataclass(frozen=True)
class LoopConfig:
    """Everything an online run needs besides the random seed.

    Attributes
    ----------
    dt : float
        Sample time (s).
    duration : float
        Length of the run (s).
    plant : ArmParams
        Plant parameters at the start.
    disturbances : tuple of Disturbance
    reference : ReferenceConfig
    identifier : IdentifierConfig
    window : int
        Rows in the identifier's sliding window (W).
    generations_per_sample : int
        GA generations per sample online (0 freezes the identifier: no online learning). 2 by
        default: with the six-lag, lead-3 regressor the second generation halves the final
        tracking error after a load change (README, honest notes); the paper preset runs 1.
    warm_generations : int
        Offline generations on excitation data before the loop starts (0: no warm start; the
        controller then starts from the untrained initial population).
    anchor_rows, anchor_weight : int, float
        Online, ``anchor_rows`` rows of the warm-start data (equally spaced) stay in every
        least-squares fit with weight ``anchor_weight`` each (first-order consequents only): a
        leak toward the offline model in the directions closed-loop data does not excite (the
        sigma-modification of adaptive control, in data form). 0 rows: off.
    ridge_target : {"previous", "warm"}
        What the hybrid least squares pulls the consequents toward online: each chromosome's
        current values (``previous``: a long memory that lets unexcited directions random-walk)
        or the warm-start model's (``warm``: a fixed leak toward the offline model, the
        sigma-modification of adaptive control).
    prior_time_constant : float
        s; with ``ridge_target = "warm"`` and a value > 0 the fixed prior becomes a slow
        exponential average of the best chromosome's consequents with this time constant, so the
        leak's bias after a load change fades while drift stays slow.
    forgetting : float
        s; > 0 weighs each window row by exp(-age / forgetting) in the identifier's costs and
        least squares (exponential forgetting inside the window: recent rows count more, so the
        model follows a load change sooner). 0: every row of the window weighs 1 (the paper).
    online_mutation_scale : float
        Online, the GA's mutation steps are multiplied by this factor: the antecedents (centers,
        widths) then drift slowly while the consequents follow the data by least squares. Measured:
        full-size steps online let the selection overfit the closed-loop window (see README).
    excitation : ExcitationConfig
    noise_std : float
        Measurement noise (rad, standard deviation of Gaussian noise on the measured angle).
    measurement_filter : float
        rad/s; > 0 passes the measured angle and the applied voltage through the same
        (a/(s+a))**order low-pass filter (:class:`~genfuzzy.reference.LowPassFilter`) before they
        form the identifier's rows, so its differences of the angle are not differences of
        noise; the relation between the filtered pair is the plant's inverse as before, and the
        controller still reads the (noise-free) reference. 0: off (the paper's raw signals).
    measurement_filter_order : int
        Order of that filter (1..8): an order above 3 also bounds the noise in the third
        difference, whose gain a filter of order 3 only flattens to a**3 above ``a``.
    voltage_limit : float or None
        Saturation of the applied voltage (V).
    controller : {"fuzzy", "pid", "exact"}
        ``fuzzy``: the genetic-fuzzy inverse controller (the paper). ``pid``: a PID baseline
        (gains ``pid_gains``). ``exact``: the exact-model inverse, equation (1) with the true
        parameters and the reference model's exact derivatives (an upper bound).
    controller_average : int
        ``fuzzy`` controller: its voltage is the mean of the outputs, at the sample's query, of
        the identifier's best chromosomes of the last ``controller_average`` samples (1: the
        best of this sample, the paper's copy). Why: with a noisy sensor the population's costs
        on the window differ by noise, the best chromosome changes at almost every sample
        (measured at 0.005 rad: its antecedents changed in 94-99% of the samples, the voltage
        by 0.3 V each time against 0.003-0.008 V when it stayed), and that switching noise on
        a plateau sets the lightly damped arm ringing. The mean over the last bests averages it
        out at a lag of half the span. Measured with 10 (README, honest notes; seeds 0-4, 2 -> 3
        kg under the measurement filter): median final RMSE 0.0104 against 0.0158 rad at 0.001
        rad of noise, 0.0168 against 0.0187 at 0.005, the recoveries unchanged (4 of 5 each);
        without noise it is worse after a load change, because the mean lags the new model
        (within 3 periods: 5 kg 2 of 5 against 4, 0.5 kg 2 against 3). Hence 1 by default.
    pid_gains : tuple of float
        (Kp V/rad, Ki V/(rad s), Kd V s/rad) for ``controller = "pid"``.
    feedback_gains : tuple of float
        (Kp V/rad, Kd V s/rad) of a feedback term added to the inverse controllers' output
        (``fuzzy`` and ``exact``), u = f(yr...) + Kp (yr - y) + Kd (dyr - dy) with
        backward-difference rates (beyond the paper; (0, 0) is the paper's pure inverse
        feedforward, the default). On the exact inverse it gives the like-for-like bound for a
        fuzzy controller run with the same term. Measured at the default (README, honest notes):
        kd = 1 damps the arm's ringing after a transition, a better nominal and 3 kg / 1 kg
        tracking, but a slower convergence after 4 kg. The identifier learns from the voltage
        actually applied, so it still identifies the plant's inverse.
    catch : CatchConfig
        The velocity brake for a runaway arm (fuzzy controller only; ``speed = 0``: off).
    detect : DetectConfig
        The change detector that forgets the window after a sudden change of the plant (fuzzy
        controller with online learning only; ``ratio = 0``: off).
    angle_bound : float
        |theta| beyond which the plant is declared diverged (rad).
    faults : FaultConfig
        Injected sensor faults (off by default).
    sensor_max_jump : float
        rad; a measurement further than this from the last good one is a spike and rejected.
    stuck_samples : int
        This many exactly repeated measurements in a row mean a stuck sensor.
    max_invalid_samples : int
        After this many invalid measurements in a row (lost, rejected or stuck) the run stops
        cleanly with status ``sensor_fault``.

    The measurement guard: a lost (non-finite), rejected (spike) or stuck measurement is replaced
    by the last good one for the record, its sample is flagged, and no regressor row that uses it
    enters the identifier's window. The inverse controller is a feedforward of the reference, so
    it goes on acting while the sensor is out; only learning pauses.
    """

    dt: float = 0.05
    duration: float = 200.0
    plant: ArmParams = field(default_factory=ArmParams)
    disturbances: tuple = ()
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    identifier: IdentifierConfig = field(default_factory=IdentifierConfig)
    window: int = 400
    generations_per_sample: int = 2
    warm_generations: int = 200
    online_mutation_scale: float = 0.05
    anchor_rows: int = 0
    anchor_weight: float = 0.1
    ridge_target: str = "warm"
    prior_time_constant: float = 5.0
    forgetting: float = 0.0
    excitation: ExcitationConfig = field(default_factory=ExcitationConfig)
    noise_std: float = 0.0
    measurement_filter: float = 0.0
    measurement_filter_order: int = 3
    voltage_limit: float | None = None
    controller: str = "fuzzy"
    controller_average: int = 1
    pid_gains: tuple = (5.0, 20.0, 5.0)
    feedback_gains: tuple = (0.0, 0.0)
    catch: CatchConfig = field(default_factory=CatchConfig)
    detect: DetectConfig = field(default_factory=DetectConfig)
    angle_bound: float = 1e4
    faults: FaultConfig = field(default_factory=FaultConfig)
    sensor_max_jump: float = 1.0
    stuck_samples: int = 20
    max_invalid_samples: int = 100

    def __post_init__(self):
        m = self.controller_average
        if isinstance(m, bool) or not isinstance(m, int) or not 1 <= m <= 1000:
            raise ValueError(f"controller_average must be an integer in [1, 1000], got {m!r}")

    @property
    def n_samples(self) -> int:
        return int(round(self.duration / self.dt))


#: The summary keys of :meth:`SampleTimes.summary` (one list: the summary, its placeholder for a
#: result without timer, and the wall-clock keys the tests leave out all read it).
SAMPLE_TIME_KEYS = ("sample_ms_median", "sample_ms_p99", "sample_ms_max", "overrun_samples")


class SampleTimes:
    """Wall time of every sample of the online loop, in bounded memory: a histogram on fixed
    geometric bins (1 us to 100 s, 800 bins, each 2.3 % wide), the largest time, and the samples
    that took longer than the sample period ``dt`` (overruns: an online controller late).

    A sample's time runs from the start of its loop iteration to the start of the next (the
    plant step, the identifier's generations, the controller, logging, callbacks: all of it).
    :meth:`quantile` returns the upper edge of the bin holding the quantile (capped at the
    largest time), so it is never below the exact order statistic and at most one bin (2.3 %)
    above it (tested against a sorted list).
    """

    EDGES = np.geomspace(1e-6, 100.0, 801)

    def __init__(self, dt: float):
        self.dt = float(dt)
        self._edges = self.EDGES.tolist()
        self.counts = [0] * (len(self._edges) + 1)  # up to 1 us, the 800 bins, above 100 s
        self.n = 0
        self.max = 0.0
        self.overruns = 0

    def add(self, seconds: float) -> None:
        self.counts[bisect.bisect_left(self._edges, seconds)] += 1
        self.n += 1
        if seconds > self.max:
            self.max = seconds
        if seconds > self.dt:
            self.overruns += 1

    def quantile(self, q: float) -> float | None:
        """An upper bound (within one bin, 2.3 %) of the q-quantile in s; None without samples."""
        if self.n == 0:
            return None
        rank = max(1, math.ceil(q * self.n))  # the rank-th smallest time
        seen = 0
        for i, c in enumerate(self.counts):
            seen += c
            if seen >= rank:
                return min(self._edges[i], self.max) if i < len(self._edges) else self.max
        return self.max

    def summary(self) -> dict:
        """Milliseconds: median, 99th percentile (upper bounds, see :meth:`quantile`), max; and
        the overrun count."""

        def ms(v):
            return None if v is None else 1e3 * v

        values = (
            ms(self.quantile(0.5)),
            ms(self.quantile(0.99)),
            ms(self.max) if self.n else None,
            self.overruns,
        )
        return dict(zip(SAMPLE_TIME_KEYS, values, strict=True))


@dataclass(frozen=True)
class RunResult:
    """Time series and status of one online run (arrays of length ``n`` = samples completed).

    ``y`` is the measured angle, ``theta`` the true one, ``yr`` the reference-model output, ``r``
    the reference input, ``u`` the applied voltage, ``u_command`` the controller's output before
    saturation, ``best_cost`` the identifier's best cost after each sample (V^2), ``unfired``
    whether the controller's rules all failed to fire at that sample (fallback used), ``mass``
    the plant mass in force.

    From a streamed run (:class:`~genfuzzy.runlog.StreamLog`) the arrays hold every
    ``log_every``-th sample only; ``samples`` is then the number completed, ``stats`` the
    summary's accumulators over every sample (:class:`~genfuzzy.runlog.RunStats`) and
    ``timeseries`` the CSV file holding every sample (or None).
    """

    t: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    yr: np.ndarray
    r: np.ndarray
    u: np.ndarray
    u_command: np.ndarray
    best_cost: np.ndarray
    unfired: np.ndarray
    mass: np.ndarray
    sensor: np.ndarray
    status: str
    status_sample: int | None
    reason: str
    seconds: float
    loop_seconds: float
    warm_start: dict
    samples: int | None = None
    log_every: int = 1
    stats: object = None
    timeseries: object = None
    catch_samples: int = 0
    detections: tuple = ()
    sample_times: SampleTimes | None = None

    @property
    def n(self) -> int:
        """Samples completed (the arrays hold every ``log_every``-th of them)."""
        return int(self.t.size) if self.samples is None else int(self.samples)

    @property
    def ms_per_sample(self) -> float:
        return 1e3 * self.loop_seconds / max(self.n, 1)


def warm_start(
    config: LoopConfig, rng: np.random.Generator, scaling_rows: np.ndarray | None = None, stop=None
):
    """Offline identification on excitation data: the identifier the online loop starts from.

    Returns the :class:`Identifier` (whole population), a dict describing the warm start, and
    the normalized excitation rows and targets (the online window starts from their tail).
    """
    ident_cfg = config.identifier
    spec = ident_cfg.regressor
    ex_rng, id_rng = rng.spawn(2)
    u = excitation_voltage(config.excitation, config.dt, ex_rng)
    y = excitation_data(config.plant, config.dt, u)
    k = valid_indices(y.size, spec)
    X = regressor_rows(y, u, k, spec, config.dt)
    t = regressor_targets(u, k, spec)
    rows = X if scaling_rows is None else np.concatenate([X, scaling_rows])
    scaling = fit_scaling(rows)
    if config.warm_generations > 0:
        result = identify(
            X,
            t,
            ident_cfg,
            id_rng,
            config.warm_generations,
            scaling=scaling,
            snapshot_at=(),
            callback=None if stop is None else (lambda g, cost: bool(stop())),
        )
        ident = Identifier(ident_cfg, scaling, result.state)
        info = {
            "generations": len(result.best_cost) - 1,
            "best_cost": float(result.best_cost[-1]),
            "rmse": float(math.sqrt(result.best_cost[-1])),
            "target_std": float(np.std(t)),
        }
    else:
        ident = Identifier.create(ident_cfg, X, t, id_rng, scaling)
        info = {"generations": 0, "best_cost": float(ident.state.best_cost), "target_std": float(np.std(t))}
    info["nrmse"] = float(math.sqrt(info["best_cost"]) / (np.std(t) or 1.0))
    return ident, info, (scaling.apply(X), t)


class _Window:
    """Ring buffer of the last ``size`` normalized regressor rows and their targets."""

    def __init__(self, size: int, n_inputs: int):
        self.X = np.zeros((size, n_inputs))
        self.t = np.zeros(size)
        self.w = np.ones(size)
        self.count = 0
        self.size = size
        self.discounted = False

    def push(self, x: np.ndarray, target: float) -> None:
        i = self.count % self.size
        self.X[i] = x
        self.t[i] = target
        self.w[i] = 1.0
        self.count += 1

    def discount(self, factor: float) -> None:
        """Multiply the weight of every row held now by ``factor`` (rows pushed later weigh 1)."""
        self.w *= factor
        self.discounted = True

    def weights(self) -> np.ndarray | None:
        """Each row's own weight, in :meth:`view`'s order (None while every row weighs 1)."""
        if not self.discounted:
            return None
        n = min(self.count, self.size)
        return self.w[:n]

    def view(self) -> tuple[np.ndarray, np.ndarray]:
        n = min(self.count, self.size)
        return self.X[:n], self.t[:n]

    def ages(self) -> np.ndarray:
        """Age in rows (0: the newest) of every row of :meth:`view`, in its order."""
        n = min(self.count, self.size)
        return (self.count - 1 - np.arange(n)) % self.size


def _rescaled_prior(ident, base: tuple, window: _Window, rows: int) -> tuple:
    """``base`` (outputs, slopes or None) times the gain that best maps the model of the best
    chromosome's rules with ``base``'s consequents onto the targets of the newest ``rows`` rows
    of ``window`` (least squares through the origin; see DetectConfig.rescale)."""
    X, t = window.view()
    newest = window.ages() < rows
    Xr, tr = X[newest], t[newest]
    c, w, _, _ = ident.config.decode(ident.state.best_genes)
    y0, a0 = base
    if a0 is not None:
        f = evaluate_linear(c[None], w[None], y0[None], a0[None], Xr)[0]
    else:
        f = fuzzy.evaluate_population(c, w, y0, Xr)
    ff = float(f @ f)
    if not (ff > 0 and math.isfinite(ff)):
        return base
    g = min(10.0, max(0.1, float(tr @ f) / ff))
    return (g * y0, None if a0 is None else g * a0)


def _exact_inverse_voltage(params: ArmParams, yr_derivs: np.ndarray) -> float:
    """Equation (1) with the true parameters: V = C3 th''' + C2 th'' + C1 th' + C0."""
    th, d1, d2, d3 = yr_derivs
    m, d, J, B = params.mass, params.length, params.inertia, params.friction
    Ra, La, Ke, Kt, g = (
        params.resistance,
        params.inductance,
        params.back_emf,
        params.torque_constant,
        params.gravity,
    )
    jt = m * d * d + J
    kl = 1.0 / Kt
    c3 = kl * La * jt
    c2 = kl * Ra * jt + kl * La * B
    c1 = kl * La * m * g * d * math.cos(th) + kl * Ra * B + Ke
    c0 = kl * Ra * m * g * d * math.sin(th)
    return c3 * d3 + c2 * d2 + c1 * d1 + c0


#: BLAS threads inside :func:`run_online` (see there).
LOOP_BLAS_THREADS = 1
#: Samples between two shifts of the loop's rolling histories (and the reference streamed per
#: shift); the loop's memory is a few arrays of about this length, whatever the run's length.
_HISTORY_CHUNK = 1000
#: Reference rows per block when the input scaling takes their range.
_SCALING_CHUNK = 10_000


def _feedback(gains: tuple, yr_h: np.ndarray, y_h: np.ndarray, i: int, k: int, dt: float) -> float:
    """The inverse controllers' feedback term Kp e + Kd de/dt on the tracking error e = yr - y at
    history index ``i`` (sample ``k``; backward difference, 0 rate at the first sample)."""
    kp, kd = gains
    if not (kp or kd):
        return 0.0
    err = yr_h[i] - y_h[i]
    derr = (err - (yr_h[i - 1] - y_h[i - 1])) / dt if k > 0 else 0.0
    return kp * err + kd * derr


def _reference_row_range(reference: ReferenceConfig, spec, dt: float, n: int, chunk: int) -> np.ndarray:
    """Minima and maxima (2, n_inputs) of the controller's query rows of samples 0..n-1.

    The rows are ``regressor_rows(yr_h, ., pad + k + lead, spec, dt)`` of the padded reference
    ``yr_h`` (zeros before sample 0; outputs only: ``spec`` has no ``u_lags``), built from a
    fresh :class:`~genfuzzy.reference.ReferenceStream` ``chunk`` rows at a time, so only one
    block of rows and its ``max_lag`` earlier reference samples are held.
    """
    pad = spec.max_lag + 2
    lead = spec.lead
    stream = ReferenceStream(reference, dt)
    seg = np.zeros(pad)  # yr_h[a0 : a0 + seg.size]; yr_h[pad + j] = yr(j)
    a0 = 0
    lo = hi = None
    for k0 in range(0, n, chunk):
        k1 = min(n, k0 + chunk)
        end = pad + k1 + lead  # the block's rows read yr_h up to index end - 1
        _, yr = stream.next(end - (a0 + seg.size))
        seg = np.concatenate([seg, yr])
        block = regressor_rows(seg, seg, np.arange(pad + k0 + lead, end) - a0, spec, dt)
        bmin, bmax = block.min(axis=0), block.max(axis=0)
        lo = bmin if lo is None else np.minimum(lo, bmin)
        hi = bmax if hi is None else np.maximum(hi, bmax)
        cut = end - spec.max_lag - a0  # the next block reads from index end - max_lag on
        seg = seg[cut:]
        a0 += cut
    return np.stack([lo, hi])


def run_online(config: LoopConfig, rng, *, callback=None, stop=None, log=None, observer=None) -> RunResult:
    """Run the online identify-and-control loop (or a baseline controller through the same loop).

    BLAS runs on :data:`LOOP_BLAS_THREADS` thread (threadpoolctl) for the whole run, warm start
    included: the loop's least-squares products are small, a second thread costs more than it
    gives (measured: 15 rules 10.7 against 7.3 ms per sample; with two runs on two cores up to
    82 against 16 ms), and a run's last bits then do not depend on the thread count BLAS would
    pick from the machine or the environment (``OPENBLAS_NUM_THREADS``).

    Parameters
    ----------
    config : LoopConfig
    rng : seed or numpy.random.Generator
        Root of three independent streams: warm start, GA, measurement noise.
    callback : callable(k, n) or None
        Called after every sample (progress).
    stop : callable() -> str or None
        Polled every sample; a non-empty string stops the run cleanly with that reason
        (used for SIGINT / SIGTERM). Everything produced so far is returned.
    log : genfuzzy.runlog.ArrayLog, genfuzzy.runlog.StreamLog or None
        Where the per-sample log goes. None (an :class:`~genfuzzy.runlog.ArrayLog`): every sample
        in the result's arrays. A :class:`~genfuzzy.runlog.StreamLog` appends the samples to a CSV
        file in chunks as the run goes and keeps only the summary's accumulators (the result's
        ``stats``) and every ``log_every``-th sample (the result's arrays) in memory. The loop
        itself holds fixed-size buffers (rolling histories, the reference streamed chunk by
        chunk), so with a StreamLog a run's memory does not grow with its length.
    observer : object or None
        Watches the fuzzy controller (ignored for the baselines; e.g.
        :class:`genfuzzy.views.RuleRecorder`): ``observer.on_warm_start(system, warm_info)`` once
        after the warm start, then ``observer.on_sample(k, t, system, xn)`` after every sample's
        control computation, with the sample index, its time (s), the controller's system that
        computed u(k) and the normalized query row ``xn`` (n,) it evaluated. Read-only: the
        observer must not change what it is given.
    """
    with threadpool_limits(limits=LOOP_BLAS_THREADS, user_api="blas"):
        return _run_online(config, rng, callback=callback, stop=stop, log=log, observer=observer)


def _run_online(config: LoopConfig, rng, *, callback, stop, log, observer) -> RunResult:
    rng = np.random.default_rng(rng)
    warm_rng, ga_rng, noise_rng, fault_rng = rng.spawn(4)
    faults = config.faults
    started = time.perf_counter()
    dt = config.dt
    n = config.n_samples
    spec = config.identifier.regressor
    pad = spec.max_lag + 2
    lead = spec.lead
    # Rolling padded histories: index pad + k - off holds sample k (off: the samples shifted out);
    # the arm rests at 0 V and 0 rad before t = 0. The reference (input r_h, model output yr_h)
    # is streamed ahead, since the controller reads the model output ``lead`` samples ahead (it is
    # known ahead). When yr_h's next read would pass the end, the last ``keep`` entries (the
    # deepest read back is i - max(pad, lead)) move to the front and the rest is refilled.
    chunk = int(_HISTORY_CHUNK)
    keep = max(pad, lead) + lead
    size = keep + chunk
    off = 0
    ref_stream = ReferenceStream(config.reference, dt)
    r_h = np.zeros(size)
    yr_h = np.zeros(size)
    r_h[pad:], yr_h[pad:] = ref_stream.next(size - pad)
    y_h = np.zeros(size)
    u_h = np.zeros(size)
    valid_h = np.ones(size, dtype=bool)

    ident = None
    warm_info: dict = {}
    fuzzy_ctrl = config.controller == "fuzzy"
    if fuzzy_ctrl:
        # The controller's queries are known ahead (the reference), so the input scaling covers
        # them as well as the excitation data. Only each input's range matters to the scaling: take
        # it from a second pass of the reference in chunks of rows, so a long run never holds all
        # of its reference rows at once (two rows: the minima and maxima).
        ref_rows = None
        if not spec.u_lags:  # with u columns the rows are not known ahead: scale them from data
            ref_rows = _reference_row_range(config.reference, spec, dt, n, int(_SCALING_CHUNK))
        ident, warm_info, (Xe, te) = warm_start(config, warm_rng, scaling_rows=ref_rows, stop=stop)
        window = _Window(config.window, spec.n_inputs)
        decay = None
        if config.forgetting > 0:
            decay = np.exp(-dt / config.forgetting * np.arange(config.window))
        # The window starts full of the warm-start data and slides into closed-loop data, so the
        # online GA never fits a handful of rows.
        for x_row, target in zip(Xe[-config.window :], te[-config.window :], strict=True):
            window.push(x_row, target)
        prior = None
        if config.ridge_target == "warm" and ident.config.mode == "hybrid":
            _, _, y0, a0 = ident.config.decode(ident.state.best_genes)
            prior = (y0.copy(), None if a0 is None else a0.copy())
        anchor = None
        if config.anchor_rows > 0 and ident.config.linear:
            ia = np.linspace(0, te.size - 1, min(config.anchor_rows, te.size)).round().astype(np.int64)
            anchor = (Xe[ia], te[ia])
        system = None  # the controller's FuzzySystem, built only for an observer
        if observer is not None:
            system = ident.best_system()
            observer.on_warm_start(system, warm_info)
        # Filtered histories for the identifier's rows (the raw ones when the filter is off).
        if config.measurement_filter > 0:
            filter_y = LowPassFilter(config.measurement_filter, config.measurement_filter_order, dt)
            filter_u = LowPassFilter(config.measurement_filter, config.measurement_filter_order, dt)
            yf_h = np.zeros(size)
            uf_h = np.zeros(size)
        else:
            filter_y = filter_u = None
            yf_h, uf_h = y_h, u_h
        if config.online_mutation_scale != 1.0:
            ga = ident.config.ga
            ident.config = replace(
                ident.config, ga=replace(ga, mutation_scale=ga.mutation_scale * config.online_mutation_scale)
            )
    elif config.controller == "exact":
        deriv_stream = DerivativeStream(config.reference, dt, n)
        derivs = np.zeros((0, 4))  # rows d0 .. d0 + len - 1 of reference_derivatives
        d0 = 0
    # The rolling buffers (yf_h, uf_h are y_h, u_h without the measurement filter).
    zero_fill = [y_h, u_h] + ([yf_h, uf_h] if fuzzy_ctrl and yf_h is not y_h else [])

    arm = SingleLinkArm(config.plant, dt, voltage_limit=config.voltage_limit, angle_bound=config.angle_bound)
    schedule = sorted(config.disturbances, key=lambda d: d.time)
    next_dist = 0

    # The per-sample log: columns indexed by sample, kept in memory or streamed (see runlog).
    log = ArrayLog() if log is None else log
    cols = log.start(config)
    out_t, out_y, out_theta, out_u, out_uc = (cols[f] for f in ("t", "y", "theta", "u", "u_command"))
    out_r, out_yr = cols["r"], cols["yr"]
    out_cost, out_unfired, out_mass, out_sensor = (
        cols[f] for f in ("best_cost", "unfired", "mass", "sensor")
    )
    last_good = 0.0
    invalid_run = 0
    repeat_run = 0
    stuck_start = faults.stuck_at if faults.stuck_at is not None else math.inf
    stuck_end = stuck_start + faults.stuck_for
    raw_prev = math.nan
    status, status_sample, reason = "complete", None, ""
    integ = 0.0
    prev_err = 0.0
    catching = False  # the catch (see CatchConfig) is braking the arm
    catch_run = 0  # consecutive samples with the speed error beyond the catch threshold, signed
    since_catch = math.inf  # samples since the catch last braked
    speed_err = prev_speed_err = 0.0
    catch_samples = 0
    detect = config.detect
    det_gain = min(1.0, dt / detect.time_constant)
    det_ratio = detect.ratio * (detect.filter_scale if config.measurement_filter > 0 else 1.0)
    det_level = math.nan  # exponential average of the squared innovation (V^2)
    det_run = 0
    det_rest = int(round(detect.holdoff / dt))  # samples left in the hold-off (also after the start)
    # The best costs of the last ``memory`` s: the innovation is measured against their lowest.
    det_costs = deque(maxlen=int(round(detect.memory / dt)) + 1)
    detections = []
    rescale_base = None  # the prior held at the last detection, while the rescale lasts
    rescale_rows = 0  # rows pushed since that detection
    rescale_end = -1  # last sample of the rescale
    burst_start, burst_end = 0, -1  # first and last samples of the burst after a detection
    # the best chromosomes of the last controller_average samples (the controller's mean)
    recent_best = deque(maxlen=config.controller_average) if config.controller_average > 1 else None
    loop_start = time.perf_counter()
    timer = SampleTimes(dt)
    tick = loop_start
    k = 0
    for k in range(n):
        if k:
            now = time.perf_counter()
            timer.add(now - tick)
            tick = now
        tk = k * dt
        while next_dist < len(schedule) and schedule[next_dist].time <= tk + 1e-9:
            arm.params = schedule[next_dist].apply(arm.params)
            next_dist += 1
        theta = arm.state[0]
        y = theta + (noise_rng.normal(0.0, config.noise_std) if config.noise_std > 0 else 0.0)
        if faults.active:
            draw = fault_rng.random(2)
            if stuck_start <= tk < stuck_end and math.isfinite(raw_prev):
                y = raw_prev
            elif draw[0] < faults.dropout_rate:
                y = math.nan
            elif draw[1] < faults.spike_rate:
                y += faults.spike_size if fault_rng.random() < 0.5 else -faults.spike_size
        raw_prev = y
        i = pad + k - off
        if i + lead == size:  # shift the histories by one chunk (see above)
            for h in [r_h, yr_h, valid_h, *zero_fill]:
                h[:keep] = h[chunk:]
            r_h[keep:], yr_h[keep:] = ref_stream.next(chunk)
            valid_h[keep:] = True
            for h in zero_fill:
                h[keep:] = 0.0
            off += chunk
            i -= chunk
        # The measurement guard (see LoopConfig): flag, substitute the last good value, go on.
        flag = SENSOR_OK
        if not math.isfinite(y):
            flag = SENSOR_DROPPED
        elif k > 0 and abs(y - last_good) > config.sensor_max_jump and invalid_run < 5:
            flag = SENSOR_SPIKE  # accepted again after 5 in a row: the arm really moved
        else:
            repeat_run = repeat_run + 1 if (k > 0 and y == y_h[i - 1]) else 0
            if repeat_run >= config.stuck_samples:
                flag = SENSOR_STUCK
        if flag != SENSOR_OK:
            out_sensor[k] = flag
            valid_h[i] = False
            invalid_run += 1
            y = last_good
            if invalid_run > config.max_invalid_samples:
                status, status_sample = "sensor_fault", k
                reason = f"{invalid_run} invalid measurements in a row up to sample {k}"
                break
        else:
            invalid_run = 0
            last_good = y
        y_h[i] = y

        if fuzzy_ctrl:
            if filter_y is not None:
                yf_h[i] = filter_y.step(y)
            lags_valid = all(valid_h[i - j] for j in spec.y_lags)
            if not config.catch.learn and since_catch <= spec.max_lag + lead:
                lags_valid = False  # the row or its target holds a braking sample
            if config.generations_per_sample > 0 and k >= spec.first_row + 1 and lags_valid:
                row = regressor_rows(yf_h, uf_h, i, spec, dt)
                row_n = ident.scaling.apply(row)
                if det_ratio > 0:
                    innovation = uf_h[i - lead] - ident.best_output(row_n)[0]
                    e2 = innovation * innovation
                    det_level = e2 if math.isnan(det_level) else det_level + det_gain * (e2 - det_level)
                    det_costs.append(ident.state.best_cost)
                    if det_rest > 0:
                        det_rest -= 1
                        det_run = 0
                    elif det_level > det_ratio * max(min(det_costs), detect.floor):
                        det_run += 1
                        if det_run >= detect.confirm:
                            window.discount(detect.discount)
                            detections.append(tk)
                            if detect.rescale > 0 and prior is not None:
                                rescale_base, rescale_rows = prior, 0
                                rescale_end = k + int(round(detect.rescale / dt))
                            if detect.burst > 0:
                                burst_start = k + int(round(detect.burst_delay / dt))
                                burst_end = burst_start + int(round(detect.burst / dt))
                            det_run = 0
                            det_rest = int(round(detect.holdoff / dt))
                    else:
                        det_run = 0
                window.push(row_n, uf_h[i - lead])
                if rescale_base is not None:
                    if k > rescale_end:
                        rescale_base = None
                    else:
                        rescale_rows += 1
                        if rescale_rows >= 3:
                            prior = _rescaled_prior(ident, rescale_base, window, rescale_rows)
                Xw, tw = window.view()
                weights = None if decay is None else decay[window.ages()]
                own = window.weights()
                if own is not None:
                    weights = own if weights is None else weights * own
                if anchor is not None:
                    Xw = np.concatenate([Xw, anchor[0]])
                    tw = np.concatenate([tw, anchor[1]])
                    aw = np.full(anchor[1].size, config.anchor_weight)
                    weights = np.concatenate([np.ones(tw.size - aw.size) if weights is None else weights, aw])
                if Xw.shape[0] >= min(config.window, 4 * spec.n_inputs):
                    gens = (
                        detect.burst_generations
                        if burst_start <= k <= burst_end
                        else config.generations_per_sample
                    )
                    for g in range(gens):
                        ident.generation(Xw, tw, ga_rng, moved=(g == 0), weights=weights, prior=prior)
                    if observer is not None:
                        system = ident.best_system()
                    if prior is not None and config.prior_time_constant > 0 and rescale_base is None:
                        _, _, yb, ab = ident.config.decode(ident.state.best_genes)
                        gain = min(1.0, dt / config.prior_time_constant)
                        prior = (
                            prior[0] + gain * (yb - prior[0]),
                            None if ab is None else prior[1] + gain * (ab - prior[1]),
                        )
                out_cost[k] = ident.state.best_cost
                if recent_best is not None:
                    recent_best.append(ident.state.best_genes.copy())
            xq = regressor_rows(yr_h, u_h, i + lead, spec, dt)
            xqn = ident.scaling.apply(xq)
            u_cmd, out_unfired[k] = ident.best_output(xqn)
            if recent_best is not None and len(recent_best) > 1:
                u_cmd = ident.mean_output(np.stack(recent_best), xqn)
            u_cmd += _feedback(config.feedback_gains, yr_h, y_h, i, k, dt)
            catch = config.catch
            if catch.speed > 0 and k > 0 and valid_h[i] and valid_h[i - 1]:
                prev_speed_err = speed_err
                speed_err = ((y - y_h[i - 1]) - (yr_h[i] - yr_h[i - 1])) / dt
                if abs(speed_err) > catch.speed:
                    sign = 1 if speed_err > 0 else -1
                    catch_run = catch_run + sign if catch_run * sign > 0 else sign
                    if not catching and abs(catch_run) >= catch.confirm:
                        catching = True
                        if catch.discount != 1.0:
                            window.discount(catch.discount)
                else:
                    catch_run = 0
                    if abs(speed_err) < catch.release * catch.speed:
                        catching = False
            if catching:  # set only after a valid speed error: on an invalid sample, the last one holds
                u_cmd -= catch.gain * (speed_err + catch.lead * (speed_err - prev_speed_err) / dt)
                since_catch = 0
                catch_samples += 1
            else:
                since_catch += 1
        elif config.controller == "pid":
            kp, ki, kd = config.pid_gains
            err = yr_h[i] - y
            integ += err * dt
            deriv = (err - prev_err) / dt if k > 0 else 0.0
            prev_err = err
            u_cmd = kp * err + ki * integ + kd * deriv
        else:
            if k - d0 == derivs.shape[0]:
                d0 = k
                derivs = deriv_stream.next(min(chunk, n - k))
            u_cmd = _exact_inverse_voltage(arm.params, derivs[k - d0])
            u_cmd += _feedback(config.feedback_gains, yr_h, y_h, i, k, dt)

        u_h[i] = u_cmd
        out_t[k] = tk
        out_r[k] = r_h[i]
        out_yr[k] = yr_h[i]
        out_y[k] = y
        out_theta[k] = theta
        out_uc[k] = u_cmd
        out_mass[k] = arm.params.mass
        try:
            if not math.isfinite(u_cmd):
                raise PlantDivergenceError(k, arm.state, f"non-finite voltage command at sample {k}")
            arm.step(u_cmd)
        except PlantDivergenceError as exc:
            out_u[k] = u_cmd
            status, status_sample, reason = "diverged", k, str(exc)
            k += 1
            break
        out_u[k] = arm.last_voltage
        u_h[i] = arm.last_voltage
        if fuzzy_ctrl and filter_u is not None:
            uf_h[i] = filter_u.step(u_h[i])
        if callback is not None:
            callback(k, n)
        if observer is not None and fuzzy_ctrl:
            observer.on_sample(k, tk, system, xqn)
        if stop is not None:
            why = stop()
            if why:
                status, status_sample, reason = "interrupted", k, why
                k += 1
                break
    else:
        k = n
    done = k
    end = time.perf_counter()
    if done > timer.n:  # the last sample's iteration
        timer.add(end - tick)
    loop_seconds = end - loop_start
    return RunResult(
        **log.finish(done),
        status=status,
        status_sample=status_sample,
        reason=reason,
        seconds=time.perf_counter() - started,
        loop_seconds=loop_seconds,
        warm_start=warm_info,
        catch_samples=catch_samples,
        detections=tuple(detections),
        sample_times=timer,
    )
