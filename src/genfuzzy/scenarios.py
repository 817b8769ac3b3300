"""Scenario files (TOML), their validation, command-line overrides, and the paper's experiments.

A scenario file holds only what differs from the defaults; every key is checked before anything
runs, and an unknown key or an out-of-range value is a ``ValueError`` naming the key. See the
README for every key and its default.
"""

from __future__ import annotations

import copy
import math
import tomllib
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

from .genetic import GAConfig
from .identification import NUMERIC_SETTINGS, IdentifierConfig, RegressorSpec
from .loop import CatchConfig, DetectConfig, Disturbance, ExcitationConfig, FaultConfig, LoopConfig
from .plant import ArmParams
from .reference import ReferenceConfig

__all__ = [
    "Scenario",
    "load_scenario",
    "scenario_from_mapping",
    "parse_override",
    "apply_overrides",
    "paper_scenarios",
    "TOP_LEVEL_KEYS",
]

TOP_LEVEL_KEYS = {
    "seed": 0,
    "duration": 200.0,
    "dt": 0.05,
    "noise_std": 0.0,
    "measurement_filter": 0.0,
    "measurement_filter_order": 3,
    "voltage_limit": None,
    "controller": "fuzzy",
    "controller_average": 1,
    "angle_bound": 1e4,
    "name": None,
    "sensor_max_jump": 1.0,
    "stuck_samples": 20,
    "max_invalid_samples": 100,
    "log_every": None,
}
TABLES = (
    "plant",
    "reference",
    "disturbance",
    "identifier",
    "ga",
    "excitation",
    "pid",
    "feedback",
    "catch",
    "detect",
    "faults",
)
FAULT_KEYS = {"dropout_rate": 0.0, "spike_rate": 0.0, "spike_size": 0.5, "stuck_at": None, "stuck_for": 0.0}
IDENTIFIER_KEYS = {
    "preset": "default",
    "rules": 10,
    "y_lags": [0, 1, 2, 3, 4, 5],
    "u_lags": [],
    "coordinates": "differences",
    "wrap": True,
    "lead": 3,
    "mode": "hybrid",
    "consequent": "linear",
    "ridge": 0.1,
    "slope_ridge": IdentifierConfig().slope_ridge,  # 0.3 (one source)
    "init": "data",
    "init_width": 1.5,
    "center_sigma": 0.02,
    "width_sigma": 0.02,
    "output_sigma": 0.05,
    "min_width": 0.02,
    "max_width": 4.0,
    "window": 400,
    "generations_per_sample": 2,
    "warm_generations": 200,
    "online_mutation_scale": 0.05,
    "anchor_rows": 0,
    "anchor_weight": 0.1,
    "ridge_target": "warm",
    "prior_time_constant": 5.0,
    "forgetting": 0.0,
}
PID_KEYS = {"kp": 5.0, "ki": 20.0, "kd": 5.0}  # grid-tuned at 2 kg, see README
#: The inverse controllers' feedback term (LoopConfig.feedback_gains, one source); the paper
#: preset keeps it off (its pure inverse feedforward) whatever the default.
FEEDBACK_KEYS = dict(zip(("kp", "kd"), LoopConfig().feedback_gains, strict=True))
#: The catch's keys and defaults, those of genfuzzy.loop.CatchConfig (one source); the paper
#: preset turns it off (speed 0).
CATCH_KEYS = asdict(CatchConfig())
#: The change detector's keys and defaults, those of genfuzzy.loop.DetectConfig (one source); the
#: paper preset turns it off (ratio 0).
DETECT_KEYS = asdict(DetectConfig())
CONTROLLERS = ("fuzzy", "pid", "exact")
#: Largest value accepted for any plant parameter (SI units): beyond it nothing physical is left.
PLANT_MAX = 1e6
GA_LIMITS = {  # key: (low, high, integer)
    "population": (2, 10000, True),
    "elite": (1, 9999, True),
    "tournament_size": (1, 10000, True),
    "alpha_low": (-10.0, 10.0, False),
    "alpha_high": (-10.0, 10.0, False),
    "mutation_rate": (0.0, 1.0, False),
    "mutation_scale": (0.0, 1000.0, False),
}
NAME_CHARS = set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789._@+=,-")


@dataclass(frozen=True)
class Scenario:
    """A named, validated experiment: loop settings and the seed.

    ``log_every``: a streamed run keeps every ``log_every``-th sample in memory for its figures
    (None: the smallest stride that keeps at most :data:`genfuzzy.runlog.FIGURE_SAMPLES`); the
    CSV and the summary always cover every sample.
    """

    name: str
    seed: int
    loop: LoopConfig
    source: dict
    log_every: int | None = None

    def with_seed(self, seed: int) -> Scenario:
        return replace(self, seed=seed)


def _number(key: str, value, *, low=None, high=None, low_open=False, integer=False, allow_none=False):
    if value is None and allow_none:
        return None
    ok_type = (int,) if integer else (int, float)
    if isinstance(value, bool) or not isinstance(value, ok_type):
        kind = "an integer" if integer else "a number"
        raise ValueError(f"{key} must be {kind}, got {value!r}")
    try:
        finite = math.isfinite(value)
    except OverflowError:  # an integer beyond float range (valid TOML)
        finite = False
    if not finite:
        raise ValueError(
            f"{key} must be a finite number"
            + (f" <= {high}" if high is not None else "")
            + f", got {value!r:.40}"
        )
    if low is not None and (value < low or (low_open and value == low)):
        bound = f"> {low}" if low_open else f">= {low}"
        raise ValueError(
            f"{key} must be {bound}" + (f" and <= {high}" if high is not None else "") + f", got {value!r}"
        )
    if high is not None and value > high:
        raise ValueError(f"{key} must be <= {high}, got {value!r}")
    return value


def _check_keys(table: str, data, allowed) -> None:
    if not isinstance(data, dict):
        raise ValueError(f"{table} must be a table of settings, got {type(data).__name__}")
    for key in data:
        if key not in allowed:
            prefix = f"{table}." if table else ""
            raise ValueError(f"unknown setting '{prefix}{key}' (allowed: {', '.join(sorted(allowed))})")


def _plant(data: dict, key: str, base: ArmParams | None = None) -> ArmParams:
    names = [f.name for f in fields(ArmParams)]
    _check_keys(key, data, names)
    for name, value in data.items():
        _number(f"{key}.{name}", value, high=PLANT_MAX)
    try:
        return replace(base or ArmParams(), **data)
    except ValueError as exc:
        raise ValueError(str(exc).replace("ArmParams.", f"{key}.")) from None


def scenario_from_mapping(data: dict, name: str = "scenario") -> Scenario:
    """Validate a scenario mapping (as read from TOML) and build the :class:`Scenario`."""
    data = copy.deepcopy(data)
    _check_keys("", data, set(TOP_LEVEL_KEYS) | set(TABLES))
    top = {**TOP_LEVEL_KEYS, **{k: v for k, v in data.items() if k not in TABLES}}
    seed = _number("seed", top["seed"], low=0, high=2**63 - 1, integer=True)
    duration = _number("duration", top["duration"], low=0, low_open=True, high=1e6)
    dt = _number("dt", top["dt"], low=1e-4, high=1.0)
    if duration / dt > 2e7:
        raise ValueError(f"duration / dt must be at most 2e7 samples, got {duration / dt:.3g}")
    noise = _number("noise_std", top["noise_std"], low=0, high=1.0)
    mfilter = _number("measurement_filter", top["measurement_filter"], low=0, high=1e4)
    mfilter_order = _number(
        "measurement_filter_order", top["measurement_filter_order"], low=1, high=8, integer=True
    )
    vlim = _number("voltage_limit", top["voltage_limit"], low=0, low_open=True, high=1e4, allow_none=True)
    angle_bound = _number("angle_bound", top["angle_bound"], low=0, low_open=True, high=1e12)
    controller = top["controller"]
    if controller not in CONTROLLERS:
        raise ValueError(f"controller must be one of {CONTROLLERS}, got {controller!r}")
    controller_average = _number(
        "controller_average", top["controller_average"], low=1, high=1000, integer=True
    )
    if top["name"] is not None:
        if not isinstance(top["name"], str) or not top["name"].strip():
            raise ValueError(f"name must be a non-empty string, got {top['name']!r}")
        name = top["name"]
    if not name or name.startswith(".") or not set(name) <= NAME_CHARS:
        raise ValueError(
            f"name must be a file-name-safe string of letters, digits and ._@+=,- not starting "
            f"with '.', got {name!r}"
        )

    plant = _plant(data.get("plant", {}), "plant")

    ref_data = data.get("reference", {})
    ref_names = [f.name for f in fields(ReferenceConfig) if not f.name.startswith("_")]
    _check_keys("reference", ref_data, ref_names)
    if "csv_path" in ref_data and not isinstance(ref_data["csv_path"], str):
        raise ValueError(f"reference.csv_path must be a file path (a string), got {ref_data['csv_path']!r}")
    for key, high in (("bandwidth", 1e3), ("amplitude", 100.0), ("period", 1e6), ("step_time", 1e6)):
        if key in ref_data:
            _number(f"reference.{key}", ref_data[key], low=0, low_open=True, high=high)
    try:
        reference = ReferenceConfig(**ref_data)
    except TypeError as exc:
        raise ValueError(f"reference: {exc}") from None

    ident_data = data.get("identifier", {})
    _check_keys("identifier", ident_data, IDENTIFIER_KEYS)
    preset = ident_data.get("preset", "default")
    if preset not in ("default", "paper"):
        raise ValueError(f"identifier.preset must be 'default' or 'paper', got {preset!r}")
    base_ident = IdentifierConfig.paper() if preset == "paper" else IdentifierConfig()
    ga_data = data.get("ga", {})
    if not isinstance(ga_data, dict):
        raise ValueError("ga must be a table of settings")
    for key, (low, high, integer) in GA_LIMITS.items():
        if key in ga_data:
            _number(f"ga.{key}", ga_data[key], low=low, high=high, integer=integer)
    try:
        ga = GAConfig.from_mapping(
            {"preset": ga_data.get("preset", preset), **{k: v for k, v in ga_data.items() if k != "preset"}}
        )
    except (ValueError, TypeError) as exc:
        # GAConfig names its fields bare ("elite must ..."): name them as the file does, ga.elite
        msg = str(exc)
        field_name = msg.split(" ", 1)[0]
        known = {f.name for f in fields(GAConfig)}
        raise ValueError(f"ga.{msg}" if field_name in known else f"ga: {msg}") from None
    reg = base_ident.regressor
    reg_kwargs = {}
    for key in ("y_lags", "u_lags"):
        if key in ident_data:
            value = ident_data[key]
            if not isinstance(value, list):
                raise ValueError(f"identifier.{key} must be a list of integers, got {value!r}")
            reg_kwargs[key] = tuple(value)
    for key in ("coordinates", "wrap", "lead"):
        if key in ident_data:
            reg_kwargs[key] = ident_data[key]
    if "wrap" in reg_kwargs and not isinstance(reg_kwargs["wrap"], bool):
        raise ValueError(f"identifier.wrap must be true or false, got {reg_kwargs['wrap']!r}")
    regressor = RegressorSpec(**{**reg.__dict__, **reg_kwargs}) if reg_kwargs else reg
    ident_kwargs = {}
    for key in ("mode", "consequent", "init", *NUMERIC_SETTINGS):
        if key in ident_data:
            ident_kwargs[key] = ident_data[key]
    for key in NUMERIC_SETTINGS:
        if key in ident_data:
            _number(f"identifier.{key}", ident_data[key], low=0, high=1e6)
    if "rules" in ident_data:
        _number("identifier.rules", ident_data["rules"], low=1, high=1000, integer=True)
        ident_kwargs["n_rules"] = ident_data["rules"]
    identifier = replace(base_ident, regressor=regressor, ga=ga, **ident_kwargs)
    defaults = IDENTIFIER_KEYS
    window = _number(
        "identifier.window", ident_data.get("window", defaults["window"]), low=1, high=10**6, integer=True
    )
    min_window = max(2 * identifier.n_inputs, regressor.max_lag + 1)
    if window < min_window:
        raise ValueError(
            f"identifier.window must be at least {min_window} rows for these lags and inputs, got {window}"
        )
    gps = _number(
        "identifier.generations_per_sample",
        # the paper preset keeps one generation per sample (its runs stay those measured before
        # the default went to 2; the paper does not say how many it ran per sample)
        ident_data.get(
            "generations_per_sample", 1 if preset == "paper" else defaults["generations_per_sample"]
        ),
        low=0,
        high=1000,
        integer=True,
    )
    warm = _number(
        "identifier.warm_generations",
        ident_data.get("warm_generations", defaults["warm_generations"]),
        low=0,
        high=10**6,
        integer=True,
    )
    if preset == "paper":  # the paper's pure GA: no least squares, full online mutation steps
        defaults = {**defaults, "ridge_target": "previous", "prior_time_constant": 0.0}
    online_scale = _number(
        "identifier.online_mutation_scale",
        ident_data.get(
            "online_mutation_scale", 1.0 if preset == "paper" else defaults["online_mutation_scale"]
        ),
        low=0,
        high=100,
    )
    anchor_rows = _number(
        "identifier.anchor_rows",
        ident_data.get("anchor_rows", defaults["anchor_rows"]),
        low=0,
        high=10**6,
        integer=True,
    )
    ridge_target = ident_data.get("ridge_target", defaults["ridge_target"])
    if ridge_target not in ("previous", "warm"):
        raise ValueError(f"identifier.ridge_target must be 'previous' or 'warm', got {ridge_target!r}")
    prior_tc = _number(
        "identifier.prior_time_constant",
        ident_data.get("prior_time_constant", defaults["prior_time_constant"]),
        low=0,
        high=1e7,
    )
    forgetting = _number(
        "identifier.forgetting",
        ident_data.get("forgetting", defaults["forgetting"]),
        low=0,
        high=1e7,
    )
    anchor_weight = _number(
        "identifier.anchor_weight",
        ident_data.get("anchor_weight", defaults["anchor_weight"]),
        low=0,
        high=1e6,
    )

    ex_data = data.get("excitation", {})
    ex_names = [f.name for f in fields(ExcitationConfig)]
    _check_keys("excitation", ex_data, ex_names)
    for key, value in ex_data.items():
        _number(f"excitation.{key}", value, low=0, low_open=True, high=1e5)
    excitation = replace(ExcitationConfig(), **ex_data)
    if excitation.hold_min > excitation.hold_max:
        raise ValueError("excitation.hold_min must not exceed excitation.hold_max")
    if excitation.hold_min < dt:
        raise ValueError(
            f"excitation.hold_min must be at least one sample (dt = {dt} s), got {excitation.hold_min}"
        )
    min_ex = (regressor.max_lag + 4 * identifier.n_rules + 10) * dt
    if excitation.duration < min_ex:
        raise ValueError(
            f"excitation.duration must be at least {min_ex:g} s (enough rows for "
            f"{identifier.n_rules} rules at dt = {dt}), got {excitation.duration}"
        )

    pid_data = data.get("pid", {})
    _check_keys("pid", pid_data, PID_KEYS)
    pid = {**PID_KEYS, **pid_data}
    for key, value in pid.items():
        _number(f"pid.{key}", value, low=0, high=1e6)

    fault_data = data.get("faults", {})
    _check_keys("faults", fault_data, FAULT_KEYS)
    for key in ("dropout_rate", "spike_rate"):
        if key in fault_data:
            _number(f"faults.{key}", fault_data[key], low=0, high=1)
    for key in ("spike_size", "stuck_for"):
        if key in fault_data:
            _number(f"faults.{key}", fault_data[key], low=0, high=1e6)
    if "stuck_at" in fault_data:
        _number("faults.stuck_at", fault_data["stuck_at"], low=0, high=duration)
    sensor_max_jump = _number("sensor_max_jump", top["sensor_max_jump"], low=0, low_open=True, high=1e6)
    stuck_samples = _number("stuck_samples", top["stuck_samples"], low=2, high=10**7, integer=True)
    max_invalid = _number("max_invalid_samples", top["max_invalid_samples"], low=1, high=10**8, integer=True)
    log_every = _number("log_every", top["log_every"], low=1, high=10**6, integer=True, allow_none=True)

    fb_data = data.get("feedback", {})
    _check_keys("feedback", fb_data, FEEDBACK_KEYS)
    fb = {**FEEDBACK_KEYS, **({"kp": 0.0, "kd": 0.0} if preset == "paper" else {}), **fb_data}
    for key, value in fb.items():
        _number(f"feedback.{key}", value, low=0, high=1e6)

    catch_data = data.get("catch", {})
    _check_keys("catch", catch_data, CATCH_KEYS)
    catch_values = {**CATCH_KEYS, **({"speed": 0.0} if preset == "paper" else {}), **catch_data}
    if not isinstance(catch_values["learn"], bool):
        raise ValueError(f"catch.learn must be true or false, got {catch_values['learn']!r}")
    catch = CatchConfig(
        speed=float(_number("catch.speed", catch_values["speed"], low=0, high=1e3)),
        gain=float(_number("catch.gain", catch_values["gain"], low=0, high=1e4)),
        confirm=int(_number("catch.confirm", catch_values["confirm"], low=1, high=1000, integer=True)),
        release=float(_number("catch.release", catch_values["release"], low=0, high=1)),
        learn=catch_values["learn"],
        discount=float(_number("catch.discount", catch_values["discount"], low=0, high=1)),
        lead=float(_number("catch.lead", catch_values["lead"], low=0, high=100)),
    )

    detect_data = data.get("detect", {})
    _check_keys("detect", detect_data, DETECT_KEYS)
    det = {**DETECT_KEYS, **({"ratio": 0.0} if preset == "paper" else {}), **detect_data}
    detect = DetectConfig(
        ratio=float(_number("detect.ratio", det["ratio"], low=0, high=1e6)),
        time_constant=float(
            _number("detect.time_constant", det["time_constant"], low=0, low_open=True, high=1e4)
        ),
        confirm=int(_number("detect.confirm", det["confirm"], low=1, high=1000, integer=True)),
        holdoff=float(_number("detect.holdoff", det["holdoff"], low=0, high=1e6)),
        floor=float(_number("detect.floor", det["floor"], low=0, low_open=True, high=1e6)),
        memory=float(_number("detect.memory", det["memory"], low=0, high=1e4)),
        discount=float(_number("detect.discount", det["discount"], low=0, high=1)),
        rescale=float(_number("detect.rescale", det["rescale"], low=0, high=1e6)),
        filter_scale=float(
            _number("detect.filter_scale", det["filter_scale"], low=0, low_open=True, high=1e3)
        ),
        burst=float(_number("detect.burst", det["burst"], low=0, high=1e6)),
        burst_delay=float(_number("detect.burst_delay", det["burst_delay"], low=0, high=1e6)),
        burst_generations=int(
            _number("detect.burst_generations", det["burst_generations"], low=1, high=1000, integer=True)
        ),
    )

    dist_list = data.get("disturbance", [])
    if isinstance(dist_list, dict):
        dist_list = [dist_list]
    if not isinstance(dist_list, list):
        raise ValueError("disturbance must be an array of tables ([[disturbance]])")
    disturbances = []
    for i, entry in enumerate(dist_list):
        key = f"disturbance[{i}]"
        if not isinstance(entry, dict):
            raise ValueError(f"{key} must be a table")
        if "time" not in entry:
            raise ValueError(f"{key}.time is required (s, within (0, duration))")
        t = _number(f"{key}.time", entry["time"], low=0, low_open=True)
        if t >= duration:
            raise ValueError(f"{key}.time must be within (0, duration = {duration}), got {t}")
        changes = {k: v for k, v in entry.items() if k != "time"}
        if not changes:
            raise ValueError(f"{key} must change at least one plant parameter (e.g. mass = 3.0)")
        _plant(changes, key)
        disturbances.append(Disturbance(time=float(t), changes=changes))
    # Changes accumulate: check every intermediate parameter set.
    params = plant
    param_sets = [("plant", plant)]
    for i, d in enumerate(sorted(disturbances, key=lambda d: d.time)):
        params = _plant(d.changes, f"disturbance[{i}]", base=params)
        param_sets.append((f"disturbance[{i}]", params))

    if reference.step_time is not None and reference.step_time < dt:
        raise ValueError(f"reference.step_time must be at least dt = {dt} s, got {reference.step_time}")
    if dt > reference.period / 4:
        raise ValueError(f"dt must be at most reference.period / 4 = {reference.period / 4:g} s, got {dt}")
    # Explicit RK4 on the armature: the electrical time constant La/Ra must span a few substeps.
    from .plant import DEFAULT_SUBSTEPS

    for label, params_i in param_sets:
        tau = params_i.inductance / params_i.resistance
        if tau < dt / DEFAULT_SUBSTEPS / 2.5:
            raise ValueError(
                f"{label}.inductance / {label}.resistance (the armature time constant, "
                f"{tau:.3g} s) must be at least {dt / DEFAULT_SUBSTEPS / 2.5:.3g} s at dt = {dt} s "
                f"for the integrator to be stable"
            )
    if duration < reference.period:
        raise ValueError(
            f"duration ({duration} s) must be at least one reference period (reference.period = "
            f"{reference.period} s)"
        )
    loop = LoopConfig(
        dt=float(dt),
        duration=float(duration),
        plant=plant,
        disturbances=tuple(disturbances),
        reference=reference,
        identifier=identifier,
        window=window,
        generations_per_sample=gps,
        warm_generations=warm,
        online_mutation_scale=float(online_scale),
        anchor_rows=int(anchor_rows),
        anchor_weight=float(anchor_weight),
        ridge_target=ridge_target,
        prior_time_constant=float(prior_tc),
        forgetting=float(forgetting),
        excitation=excitation,
        noise_std=float(noise),
        measurement_filter=float(mfilter),
        measurement_filter_order=int(mfilter_order),
        voltage_limit=None if vlim is None else float(vlim),
        controller=controller,
        controller_average=int(controller_average),
        pid_gains=(float(pid["kp"]), float(pid["ki"]), float(pid["kd"])),
        feedback_gains=(float(fb["kp"]), float(fb["kd"])),
        catch=catch,
        detect=detect,
        faults=FaultConfig(
            **{k: (None if v is None else float(v)) for k, v in {**FAULT_KEYS, **fault_data}.items()}
        ),
        sensor_max_jump=float(sensor_max_jump),
        stuck_samples=int(stuck_samples),
        max_invalid_samples=int(max_invalid),
        angle_bound=float(angle_bound),
    )
    return Scenario(
        name=name,
        seed=int(seed),
        loop=loop,
        source=data,
        log_every=None if log_every is None else int(log_every),
    )


def parse_override(text: str) -> tuple[list, object]:
    """Parse ``key.sub=value`` (value in TOML syntax, else a bare string)."""
    if "=" not in text:
        raise ValueError(f"--set expects key=value, got {text!r}")
    key, raw = text.split("=", 1)
    key = key.strip()
    if not key or any(not part for part in key.split(".")):
        raise ValueError(f"--set expects key=value with a dotted key, got {text!r}")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return key.split("."), value


def apply_overrides(data: dict, overrides) -> dict:
    """Return a copy of ``data`` with ``--set`` overrides applied (``disturbance.0.mass=3`` too)."""
    data = copy.deepcopy(data)
    for text in overrides:
        path, value = parse_override(text)
        node = data
        for j, part in enumerate(path[:-1]):
            if part == "disturbance":
                node = node.setdefault("disturbance", [])
                continue
            if isinstance(node, list):
                if not part.isdigit() or int(part) >= len(node):
                    raise ValueError(f"--set {text!r}: no disturbance number {part}")
                node = node[int(part)]
                continue
            nxt = node.setdefault(part, {})
            if not isinstance(nxt, dict):
                raise ValueError(f"--set {text!r}: {'.'.join(path[: j + 1])} is not a table")
            node = nxt
        if isinstance(node, list):
            raise ValueError(f"--set {text!r}: name a disturbance number, e.g. disturbance.0.mass=3")
        node[path[-1]] = value
    return data


def load_scenario(path, overrides=()) -> Scenario:
    """Read, override and validate a scenario file; the scenario is named after the file."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ValueError(f"cannot read scenario file {str(path)!r}: {exc.strerror or exc}") from None
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise ValueError(f"scenario file {str(path)!r} is not UTF-8 text (a binary file?)") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"scenario file {str(path)!r} is not valid TOML: {exc}") from None
    data = apply_overrides(data, overrides)
    return scenario_from_mapping(data, name=path.stem)


def paper_scenarios(quick: bool = False, base: dict | None = None) -> dict:
    """The paper's control experiments with our defaults: name -> :class:`Scenario`.

    ``nominal`` (2 kg throughout, Fig. 10); ``mass-3kg``, ``mass-4kg``, ``mass-1kg``: the mass
    changes from 2 kg at t = 60 s (three reference periods of 20 s) and the run goes on to
    200 s (Figs. 11-16); the same three with the identifier frozen (``*-frozen``), the baseline
    that shows what online learning buys. ``quick`` shortens everything for tests.
    """
    base = copy.deepcopy(base or {})
    if quick:
        base.setdefault("duration", 60.0)
        base.setdefault("reference", {}).setdefault("period", 10.0)
        base.setdefault("identifier", {}).setdefault("warm_generations", 30)
        base["identifier"].setdefault("window", 200)
        change = 20.0
    else:
        change = 60.0
    out = {"nominal": scenario_from_mapping(base, "nominal")}
    for mass in (3, 4, 1):
        d = copy.deepcopy(base)
        d["disturbance"] = [{"time": change, "mass": float(mass)}]
        out[f"mass-{mass}kg"] = scenario_from_mapping(d, f"mass-{mass}kg")
    for mass in (3, 4, 1):
        d = copy.deepcopy(base)
        d["disturbance"] = [{"time": change, "mass": float(mass)}]
        d.setdefault("identifier", {})["generations_per_sample"] = 0
        out[f"mass-{mass}kg-frozen"] = scenario_from_mapping(d, f"mass-{mass}kg-frozen")
    return out


CONTROLLER_VARIANTS = {
    "genfuzzy": {},
    "paper-preset": {"identifier": {"preset": "paper"}},
    "frozen": {"identifier": {"generations_per_sample": 0}},
    "pid": {"controller": "pid"},
    "exact-inverse": {"controller": "exact"},  # with genfuzzy's feedback term, if one is set
}


def compare_scenarios(quick: bool = False, base: dict | None = None, masses=(3.0, 4.0, 1.0)) -> dict:
    """Baselines through the same loop, scenarios and metrics: (mass, variant) -> Scenario.

    Variants: genfuzzy's default, the paper's exact configuration, the frozen identifier (no
    online learning), a PID controller tuned once at 2 kg, and the exact-model inverse (equation
    1 with the true parameters at every sample: an upper bound for any inverse controller; with
    the same feedback term as genfuzzy's when ``base`` sets one, so the bound stays like for like).
    """
    out = {}
    for mass in masses:
        for variant, extra in CONTROLLER_VARIANTS.items():
            data = copy.deepcopy(base or {})
            if quick:
                data.setdefault("duration", 60.0)
                data.setdefault("reference", {}).setdefault("period", 10.0)
                data.setdefault("identifier", {}).setdefault("warm_generations", 30)
            change = 20.0 if quick else 60.0
            data["disturbance"] = [{"time": change, "mass": float(mass)}]
            for key, value in extra.items():
                if isinstance(value, dict):
                    data.setdefault(key, {}).update(value)
                else:
                    data[key] = value
            name = f"mass-{mass:g}kg-{variant}"
            out[(mass, variant)] = scenario_from_mapping(data, name)
    return out


#: The generalization suite: name -> (scenario overrides, noise-free?). Masses 0.5-5 kg up and
#: down (several changes in one run), friction halved and doubled, measurement noise, other
#: reference shapes, another sample time.
SUITE_CASES = {
    "mass-0.5kg": {"disturbance": [{"time": 60.0, "mass": 0.5}]},
    "mass-5kg": {"disturbance": [{"time": 60.0, "mass": 5.0}]},
    "mass-up-down": {
        "duration": 300.0,
        "disturbance": [
            {"time": 60.0, "mass": 4.0},
            {"time": 160.0, "mass": 1.5},
            {"time": 220.0, "mass": 3.0},
        ],
    },
    "friction-half": {"disturbance": [{"time": 60.0, "friction": 0.25}]},
    "friction-double": {"disturbance": [{"time": 60.0, "friction": 1.0}]},
    # With a noisy sensor the user switches the measurement filter on (without it: see the
    # README's choices study, noise 0.005 rad ends near 0.28 rad).
    "noise-0.001": {
        "noise_std": 0.001,
        "measurement_filter": 10.0,
        "measurement_filter_order": 5,
        "disturbance": [{"time": 60.0, "mass": 3.0}],
    },
    "noise-0.005": {
        "noise_std": 0.005,
        "measurement_filter": 10.0,
        "measurement_filter_order": 5,
        "disturbance": [{"time": 60.0, "mass": 3.0}],
    },
    "sine": {"reference": {"shape": "sine"}, "disturbance": [{"time": 60.0, "mass": 3.0}]},
    "random-steps": {
        "reference": {"shape": "steps", "amplitude": 1.2, "step_time": 5.0},
        "disturbance": [{"time": 60.0, "mass": 3.0}],
    },
    # At 20 ms per sample the user keeps one GA generation per sample (one took 9-15 ms per sample
    # in the suite, two runs at a time; two would take about the whole period; README, suite).
    "dt-0.02": {
        "dt": 0.02,
        "identifier": {"generations_per_sample": 1},
        "disturbance": [{"time": 60.0, "mass": 3.0}],
    },
}


def suite_scenarios(quick: bool = False, base: dict | None = None, cases=None) -> dict:
    """The generalization suite's scenarios (name -> Scenario); ``quick`` shortens them for tests."""
    out = {}
    for name, extra in SUITE_CASES.items():
        if cases is not None and name not in cases:
            continue
        data = copy.deepcopy(base or {})
        for key, value in copy.deepcopy(extra).items():
            if isinstance(value, dict):
                data.setdefault(key, {}).update(value)
            else:
                data[key] = value
        if quick:
            scale = 1.0 / 6.0
            data["duration"] = float(data.get("duration", 200.0)) * scale
            data.setdefault("reference", {})["period"] = 20.0 * scale
            if "step_time" in data["reference"]:
                data["reference"]["step_time"] *= scale
            data.setdefault("identifier", {}).setdefault("warm_generations", 10)
            data["identifier"].setdefault("window", 120)
            for d in data.get("disturbance", []):
                d["time"] *= scale
        out[name] = scenario_from_mapping(data, name)
    return out


def _late_periods(summary: dict, after: float, period: float, bound: dict | None = None) -> str:
    """The periods ending at or after ``after`` s whose RMSE is above twice the nominal one (the
    recovery threshold at :func:`genfuzzy.metrics.change_metrics`' defaults), as text: what kept
    the recovery time beyond ``after``. With ``bound`` (the exact-model inverse's summary of the
    same scenario), each period also gives the bound's RMSE over the same period."""
    nominal = summary.get("rmse_nominal")
    rows = summary.get("period_rmse") or []
    if nominal is None or not rows:
        return ""
    threshold = 2.0 * nominal
    bound_at = {round(start, 6): value for start, value in (bound or {}).get("period_rmse") or []}

    def one(start, value):
        text = f"{start:g}-{start + period:g} s at {value:.3g}"
        b = bound_at.get(round(start, 6))
        return text if b is None else f"{text} (exact inverse {b:.3g})"

    late = [
        one(start, value)
        for start, value in rows
        if start + period >= after - 1e-9 and not value <= threshold
    ]
    return f"{', '.join(late)} rad > 2 x nominal {threshold:.3g}" if late else ""


def suite_verdict(
    name: str, summary: dict, scenario: Scenario, periods: int = 3, bound: dict | None = None
) -> tuple[bool, str]:
    """Pass/fail against the suite's targets, with the measured reason.

    Target: the loop recovers (recovery time not null and at most ``periods`` reference periods)
    to a final RMSE of at most 0.05 rad with noise, 0.03 rad without. ``bound``: the exact-model
    inverse's summary of the same case; a late recovery's periods then also give its RMSE over
    each of them (is the late period late for the ideal feedforward too?).
    """
    limit = 0.05 if scenario.loop.noise_std > 0 else 0.03
    period = scenario.loop.reference.period
    final = summary.get("rmse_final")
    rec = summary.get("recovery_time_s")
    if summary.get("status") != "complete":
        return False, f"run {summary.get('status')}: {summary.get('reason')}"
    if final is None:
        return False, "no full period to measure"
    reasons = []
    if scenario.loop.disturbances:
        if rec is None:
            reasons.append("never recovered to 2 x rmse_nominal")
        elif rec > periods * period + 1e-9:
            why = f"recovery {rec:g} s > {periods} periods ({periods * period:g} s)"
            after = scenario.loop.disturbances[0].time + periods * period
            late = _late_periods(summary, after, period, bound)
            reasons.append(why + (f": {late}" if late else ""))
    if final > limit:
        reasons.append(f"final RMSE {final:.3g} rad > {limit} rad")
    return (not reasons), "; ".join(reasons) or "ok"
plant_from_mapping = _plant  # public name for the CLI
