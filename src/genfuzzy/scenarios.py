"""Scenario files (TOML): a named run's settings, mapped onto the config dataclasses.

A scenario file holds only what differs from the defaults. This layer maps each table and key to
its dataclass field and checks that no key is unknown; every value is validated by the dataclass
it lands in (the same checks a Python user gets), so a bad value is a ``ValueError`` naming the
key as the file spells it. :func:`setting_rows` lists every key, its default and range.
"""

from __future__ import annotations

import copy
import tomllib
from dataclasses import dataclass, fields, replace
from pathlib import Path

from .control import CatchConfig
from .detect import DetectConfig
from .genetic import LIMITS as GA_LIMITS
from .genetic import GAConfig
from .identification import DEFAULT_REGRESSOR, ExcitationConfig, IdentifierConfig
from .loop import PLANT_MAX, Disturbance, LoopConfig
from .plant import ArmParams
from .reference import ReferenceConfig
from .sensor import FaultConfig
from .settings import check_number
from .settings import setting_rows as _rows

__all__ = [
    "Scenario",
    "load_scenario",
    "read_scenario_file",
    "scenario_from_mapping",
    "plant_from_mapping",
    "parse_override",
    "apply_overrides",
    "setting_rows",
    "TOP_LEVEL_KEYS",
    "IDENTIFIER_KEYS",
    "PID_KEYS",
]


def _loop_fields(keyed: bool) -> dict:
    """LoopConfig's settings: the top-level ones (no key of their own) or those filed under
    ``[identifier]`` (name -> default)."""
    out = {}
    for f in fields(LoopConfig):
        rng = f.metadata.get("setting")
        if rng is not None and bool(rng.key) == keyed:
            out[f.name] = f.default
    return out


_LOOP_TOP = _loop_fields(keyed=False)
_LOOP_IDENTIFIER = _loop_fields(keyed=True)
#: The keys at the top of a scenario file and their defaults.
TOP_LEVEL_KEYS = {"seed": 0, "name": None, "log_every": None, **_LOOP_TOP}
_REGRESSOR_KEYS = ("y_lags", "u_lags", "coordinates", "wrap", "lead")
_IDENTIFIER_FIELDS = {
    (f.metadata["setting"].key.split(".", 1)[1]): f.name
    for f in fields(IdentifierConfig)
    if "setting" in f.metadata
}
#: The ``[identifier]`` table's keys and defaults (the regressor's, the identifier's, the loop's).
IDENTIFIER_KEYS = {
    "preset": "default",
    **{k: list(v) if isinstance(v, tuple) else v for k, v in vars(DEFAULT_REGRESSOR).items()},
    **{key: getattr(IdentifierConfig(), name) for key, name in _IDENTIFIER_FIELDS.items()},
    **_LOOP_IDENTIFIER,
}
_PID_NAMES, _FEEDBACK_NAMES = ("kp", "ki", "kd"), ("kp", "kd")
#: The ``[pid]`` table's keys and defaults (LoopConfig.pid_gains).
PID_KEYS = dict(zip(_PID_NAMES, LoopConfig().pid_gains, strict=True))
_TABLES = {
    "plant": ArmParams,
    "reference": ReferenceConfig,
    "identifier": None,
    "ga": GAConfig,
    "excitation": ExcitationConfig,
    "pid": None,
    "feedback": None,
    "catch": CatchConfig,
    "detect": DetectConfig,
    "faults": FaultConfig,
    "disturbance": None,
}
#: Settings removed by the settings audit (docs/design.md): a file may still give the value they
#: had by default, which changes nothing; any other value is refused, naming the setting.
REMOVED = {
    "controller_average": 1,
    "identifier.anchor_rows": 0,
    "identifier.anchor_weight": 0.1,
    "catch.learn": True,
    "catch.discount": 1.0,
    "detect.burst": 0.0,
    "detect.burst_generations": 4,
    "detect.burst_delay": 0.0,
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


def _check_keys(table: str, data, allowed) -> None:
    if not isinstance(data, dict):
        raise ValueError(f"{table} must be a table of settings, got {type(data).__name__}")
    for key in data:
        if key not in allowed:
            prefix = f"{table}." if table else ""
            raise ValueError(f"unknown setting '{prefix}{key}' (allowed: {', '.join(sorted(allowed))})")


def _table(data: dict, name: str, allowed) -> dict:
    table = data.get(name, {})
    _check_keys(name, table, allowed)
    return table


def plant_from_mapping(data: dict, key: str = "plant", base: ArmParams | None = None) -> ArmParams:
    """The :class:`ArmParams` of a ``[plant]`` table (keys checked, messages naming ``key``)."""
    if not isinstance(data, dict):
        raise ValueError(f"{key} must be a table of settings, got {type(data).__name__}")
    data = {k: v for k, v in data.items() if not (k == "model" and v == ARM_MODEL)}
    names = [f.name for f in fields(ArmParams)]
    _check_keys(key, data, names)
    for name, value in data.items():
        check_number(f"{key}.{name}", value, high=PLANT_MAX)
    try:
        return replace(base or ArmParams(), **data)
    except ValueError as exc:
        raise ValueError(str(exc).replace("ArmParams.", f"{key}.")) from None


#: ``plant.model`` of the arm (the default); any other value is ``"package.module:factory"``.
ARM_MODEL = "arm"


def _plant(data: dict, dt: float):
    """The plant of a ``[plant]`` table: the arm's parameters, or the object ``plant.model``'s
    factory builds from the table's other keys (``factory(dt=dt, **keys)``), so a plant of
    one's own is named in a scenario file like the arm."""
    table = data.get("plant", {})
    if not isinstance(table, dict):
        raise ValueError(f"plant must be a table of settings, got {type(table).__name__}")
    model = table.get("model", ARM_MODEL)
    if model == ARM_MODEL:
        return plant_from_mapping(table, "plant")
    from .plants import load_plant

    params = {k: v for k, v in table.items() if k != "model"}
    for name, value in params.items():
        if isinstance(value, (int, float)):
            check_number(f"plant.{name}", value, low=-PLANT_MAX, high=PLANT_MAX)
    check_number("dt", dt, low=1e-4, high=1.0)
    return load_plant(model, dt, params)


def _ga(ga_data: dict, preset: str) -> GAConfig:
    try:
        return GAConfig.from_mapping({"preset": preset, **ga_data})
    except (ValueError, TypeError) as exc:
        # GAConfig names its fields bare ("elite must ..."): name them as the file does, ga.elite
        msg = str(exc)
        known = {f.name for f in fields(GAConfig)}
        raise ValueError(f"ga.{msg}" if msg.split(" ", 1)[0] in known else f"ga: {msg}") from None


#: The GA settings' ranges as text, for :func:`setting_rows` (GAConfig checks them).
_GA_RANGES = {
    "population": f"integer in [2, {GA_LIMITS['population']}]",
    "elite": "integer in [1, population)",
    "tournament_size": f"integer in [1, {GA_LIMITS['tournament_size']}]",
    "alpha_low": f"number in [-{GA_LIMITS['alpha']:g}, alpha_high]",
    "alpha_high": f"number in [alpha_low, {GA_LIMITS['alpha']:g}]",
    "mutation_rate": "number in [0, 1]",
    "mutation_scale": f"number in [0, {GA_LIMITS['mutation_scale']:g}]",
}


def _identifier(ident_data: dict, ga_data: dict, base: IdentifierConfig) -> IdentifierConfig:
    preset = ident_data.get("preset", "default")
    regressor_changes = {}
    for key in ("y_lags", "u_lags"):
        if key in ident_data:
            if not isinstance(ident_data[key], list):
                raise ValueError(f"identifier.{key} must be a list of integers, got {ident_data[key]!r}")
            regressor_changes[key] = tuple(ident_data[key])
    for key in ("coordinates", "wrap", "lead"):
        if key in ident_data:
            regressor_changes[key] = ident_data[key]
    regressor = replace(base.regressor, **regressor_changes) if regressor_changes else base.regressor
    changes = {name: ident_data[key] for key, name in _IDENTIFIER_FIELDS.items() if key in ident_data}
    if not isinstance(ga_data, dict):
        raise ValueError("ga must be a table of settings")
    return replace(base, regressor=regressor, ga=_ga(ga_data, ga_data.get("preset", preset)), **changes)


def _gains(data: dict, name: str, names: tuple, base: tuple) -> tuple:
    table = _table(data, name, names)
    return tuple(table.get(n, b) for n, b in zip(names, base, strict=True))


def _name(top: dict, name: str) -> str:
    if top.get("name") is not None:
        if not isinstance(top["name"], str) or not top["name"].strip():
            raise ValueError(f"name must be a non-empty string, got {top['name']!r}")
        name = top["name"]
    if not name or name.startswith(".") or not set(name) <= NAME_CHARS:
        raise ValueError(
            f"name must be a file-name-safe string of letters, digits and ._@+=,- not starting "
            f"with '.', got {name!r}"
        )
    return name


def _disturbances(data: dict) -> tuple:
    dist_list = data.get("disturbance", [])
    if isinstance(dist_list, dict):
        dist_list = [dist_list]
    if not isinstance(dist_list, list):
        raise ValueError("disturbance must be an array of tables ([[disturbance]])")
    out = []
    for i, entry in enumerate(dist_list):
        key = f"disturbance[{i}]"
        if not isinstance(entry, dict):
            raise ValueError(f"{key} must be a table")
        if "time" not in entry:
            raise ValueError(f"{key}.time is required (s, within (0, duration))")
        out.append(Disturbance(time=entry["time"], changes={k: v for k, v in entry.items() if k != "time"}))
    return tuple(out)


def _drop_removed(data: dict) -> None:
    """Take the :data:`REMOVED` settings out of ``data`` (at their old default) or refuse them."""
    for path, neutral in REMOVED.items():
        table, _, key = path.rpartition(".")
        node = data.get(table) if table else data
        if not isinstance(node, dict) or key not in node:
            continue
        value = node.pop(key)
        if type(value) is not type(neutral) and not (isinstance(neutral, float) and type(value) is int):
            value = None
        if value != neutral:
            raise ValueError(
                f"{path} was removed (it changed nothing measurable or stayed off: see the design "
                f"notes); only its former default {neutral!r} is accepted, got {value!r}"
            )


def scenario_from_mapping(data: dict, name: str = "scenario") -> Scenario:
    """Map a scenario mapping (as read from TOML) onto the dataclasses: the :class:`Scenario`."""
    data = copy.deepcopy(data)
    _drop_removed(data)
    _check_keys("", data, set(TOP_LEVEL_KEYS) | set(_TABLES))
    top = {k: v for k, v in data.items() if k not in _TABLES}
    seed = check_number("seed", top.get("seed", 0), low=0, high=2**63 - 1, integer=True)
    ident_data = _table(data, "identifier", IDENTIFIER_KEYS)
    preset = ident_data.get("preset", "default")
    if preset not in ("default", "paper"):
        raise ValueError(f"identifier.preset must be 'default' or 'paper', got {preset!r}")
    base = LoopConfig.paper() if preset == "paper" else LoopConfig()
    loop_changes = {k: top[k] for k in _LOOP_TOP if k in top}
    loop_changes.update({k: ident_data[k] for k in _LOOP_IDENTIFIER if k in ident_data})
    ref_data = _table(
        data, "reference", [f.name for f in fields(ReferenceConfig) if not f.name.startswith("_")]
    )
    try:
        reference = ReferenceConfig(**ref_data)
    except TypeError as exc:
        raise ValueError(f"reference: {exc}") from None
    catch = _table(data, "catch", [f.name for f in fields(CatchConfig)])
    detect = _table(data, "detect", [f.name for f in fields(DetectConfig)])
    loop = replace(
        base,
        plant=_plant(data, top.get("dt", base.dt)),
        reference=reference,
        identifier=_identifier(ident_data, data.get("ga", {}), base.identifier),
        excitation=replace(
            base.excitation, **_table(data, "excitation", [f.name for f in fields(ExcitationConfig)])
        ),
        pid_gains=_gains(data, "pid", _PID_NAMES, base.pid_gains),
        feedback_gains=_gains(data, "feedback", _FEEDBACK_NAMES, base.feedback_gains),
        catch=replace(base.catch, **catch),
        detect=replace(base.detect, **detect),
        faults=FaultConfig(**_table(data, "faults", [f.name for f in fields(FaultConfig)])),
        disturbances=_disturbances(data),
        **loop_changes,
    )
    log_every = check_number(
        "log_every", top.get("log_every"), low=1, high=10**6, integer=True, allow_none=True
    )
    return Scenario(name=_name(top, name), seed=int(seed), loop=loop, source=data, log_every=log_every)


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


def read_scenario_file(path) -> dict:
    """The mapping of a scenario file (TOML), not yet validated; ValueError if unreadable."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ValueError(f"cannot read scenario file {str(path)!r}: {exc.strerror or exc}") from None
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise ValueError(f"scenario file {str(path)!r} is not UTF-8 text (a binary file?)") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"scenario file {str(path)!r} is not valid TOML: {exc}") from None


def load_scenario(path, overrides=()) -> Scenario:
    """Read, override and validate a scenario file; the scenario is named after the file."""
    data = apply_overrides(read_scenario_file(path), overrides)
    return scenario_from_mapping(data, name=Path(path).stem)


def _plain_rows(obj, prefix: str, limits: dict | None = None, names=None) -> list[dict]:
    """Rows for a dataclass without setting metadata (the fields of the default ``obj``; ranges
    from ``limits``)."""
    rows = []
    for f in fields(obj):
        if f.name.startswith("_") or (names is not None and f.name not in names):
            continue
        value = getattr(obj, f.name)
        lim = (limits or {}).get(f.name)
        text = "" if lim is None else f"{'integer' if lim[2] else 'number'} in [{lim[0]:g}, {lim[1]:g}]"
        rows.append({"key": prefix + f.name, "default": value, "range": text, "unit": "", "doc": ""})
    return rows


_PLANT_UNITS = {
    "mass": ("kg", "load mass m"),
    "length": ("m", "distance d of the load from the joint"),
    "inertia": ("kg m^2", "link inertia J (the load adds m d^2)"),
    "friction": ("N m s/rad", "viscous friction B"),
    "resistance": ("ohm", "armature resistance Ra"),
    "inductance": ("H", "armature inductance La"),
    "back_emf": ("V s/rad", "back-emf constant Ke"),
    "torque_constant": ("N m/A", "torque constant Kt"),
    "gravity": ("m/s^2", "gravity g"),
}


def setting_rows() -> list[dict]:
    """Every key a scenario file may hold: ``key``, ``default``, ``range`` (text), ``unit``,
    ``doc``; generated from the dataclasses, so the documentation cannot drift from them."""
    rows = [
        {"key": "seed", "default": 0, "range": "integer >= 0", "unit": "", "doc": "the run's random seed"},
        {"key": "name", "default": None, "range": "file-name-safe text", "unit": "", "doc": "the run's name"},
        {"key": "log_every", "default": None, "range": "integer >= 1 or none", "unit": "", "doc": "stride"},
    ]
    rows += [r for r in _rows(LoopConfig) if "." not in r["key"]]
    plant_lim = {f.name: (0, PLANT_MAX, False) for f in fields(ArmParams)}
    plant_rows = _plain_rows(ArmParams(), "plant.", plant_lim)
    for row in plant_rows:
        row["unit"], row["doc"] = _PLANT_UNITS[row["key"].split(".", 1)[1]]
    rows.append(
        {
            "key": "plant.model",
            "default": ARM_MODEL,
            "range": "'arm' or 'package.module:factory'",
            "unit": "",
            "doc": "the plant; a factory's parameters are the table's other keys",
        }
    )
    rows += plant_rows
    rows += _rows(ReferenceConfig)
    rows.append(
        {
            "key": "identifier.preset",
            "default": "default",
            "range": "'default' or 'paper'",
            "unit": "",
            "doc": "",
        }
    )
    rows += _plain_rows(DEFAULT_REGRESSOR, "identifier.", names=_REGRESSOR_KEYS)
    rows += _rows(IdentifierConfig) + [r for r in _rows(LoopConfig) if r["key"].startswith("identifier.")]
    ga_rows = _plain_rows(GAConfig.default(), "ga.")
    for row in ga_rows:
        row["range"] = _GA_RANGES.get(row["key"][3:], "")
    rows += ga_rows
    rows += _rows(ExcitationConfig, "excitation.")
    for table, names, gains in (
        ("pid", _PID_NAMES, PID_KEYS.values()),
        ("feedback", _FEEDBACK_NAMES, (0.0, 0.0)),
    ):
        for n, g in zip(names, gains, strict=True):
            rows.append(
                {"key": f"{table}.{n}", "default": g, "range": "number in [0, 1e+06]", "unit": "", "doc": ""}
            )
    rows += _rows(CatchConfig, "catch.") + _rows(DetectConfig, "detect.") + _rows(FaultConfig, "faults.")
    rows.append(
        {
            "key": "disturbance.time",
            "default": None,
            "range": "required, in (0, duration)",
            "unit": "s",
            "doc": "when the plant keys of a [[disturbance]] take their new values",
        }
    )
    return rows
