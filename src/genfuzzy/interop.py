"""Bridges to the wider ecosystem: python-control models of the arm, FuzzyLite Language rule bases.

python-control (optional extra ``control``)
    :func:`to_control_nlsys` wraps :func:`genfuzzy.plant.derivative` as a ``control.nlsys`` (states
    theta, omega, current; input V; output theta) and :func:`to_control_ss` wraps
    :func:`genfuzzy.plant.linearize` as a ``control.ss``, so the arm of Section II can be simulated,
    linearized, discretized and designed for with python-control's tools. The other way round,
    :func:`plant_from_control` makes a SISO ``NonlinearIOSystem`` (continuous or discrete) a plant
    the online loop controls (:class:`genfuzzy.plants.ODEPlant`).

FuzzyLite (optional extra ``fuzzylite``, needed only to *run* an exported engine)
    :func:`to_fll` writes a :class:`genfuzzy.fuzzy.FuzzySystem` in the FuzzyLite Language (FLL) as a
    Takagi-Sugeno engine that pyfuzzylite, fuzzylite (C++) and QtFuzzyLite evaluate to the same
    center-average output (Section III of the paper); :func:`from_fll` reads such a file back.

    How the rule base maps onto FLL:

    * one ``InputVariable`` per input, ``in1 .. inn``, with one ``Triangle`` term per rule,
      ``r<L>_<i>``, the rule's own membership on that input;
    * the input normalization ``x_n = (x - offset) / scale`` is **folded into the triangles**: the
      vertices are ``offset + scale * (c - w/2), offset + scale * c, offset + scale * (c + w/2)`` in
      physical units, so the engine takes physical inputs like the FuzzySystem does. The variable's
      ``range`` is ``[offset, offset + scale]`` (normalized [0, 1]) with ``lock-range: false``, so
      inputs are never clipped; :func:`from_fll` reads offset and scale back from it;
    * one ``OutputVariable``, ``out``, with one ``Constant`` term per rule, ``y<L>``, its output
      center (a ``Linear`` term ``sum_i k_i x_i + k0`` for a first-order rule, the normalization
      folded in), defuzzified by ``WeightedAverage TakagiSugeno``;
    * a ``RuleBlock`` with ``conjunction: AlgebraicProduct`` (the product firing of the paper),
      ``implication: none`` and ``activation: General``, and the rules
      ``if in1 is r<L>_1 and ... and inn is r<L>_n then out is y<L>``.

    FuzzyLite's weighted average is then ``sum_L w_L y_L / sum_L w_L`` with ``w_L`` the product
    firing: the center average. Every rule has its own output term, so FuzzyLite's grouping of
    activations by term (version 8) never merges two rules. The genfuzzy names of the inputs and of
    the output travel in the variables' ``description``.

    **Where no rule fires** (every ``w_L = 0``) the center average is 0/0. genfuzzy falls back to
    the output of the nearest rule; FuzzyLite has no such rule and returns ``nan`` (the exported
    ``default: nan`` and ``lock-previous: false`` keep it that way). Callers that query outside the
    rules' support must handle that case themselves.
"""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np

from .fuzzy import FuzzySystem, LinearFuzzySystem
from .plant import ArmParams, derivative, linearize

__all__ = ["from_fll", "plant_from_control", "to_control_nlsys", "to_control_ss", "to_fll"]

STATE_NAMES = ("theta", "omega", "current")
INPUT_NAME = "V"
OUTPUT_NAME = "theta"


# --------------------------------------------------------------------------------------------------
# python-control


def _import_control():
    try:
        import control
    except ImportError as exc:  # pragma: no cover - exercised only without the extra
        raise ImportError(
            "genfuzzy.interop needs python-control for this: pip install 'genfuzzy[control]'"
        ) from exc
    return control


def to_control_nlsys(params: ArmParams = ArmParams(), name: str = "arm"):  # noqa: B008 (frozen)
    """The arm as a python-control nonlinear I/O system.

    ``dx/dt = genfuzzy.plant.derivative(x, V, params)``, ``y = theta``.

    Parameters
    ----------
    params : ArmParams, default ArmParams()
        Physical parameters. They are also the system's python-control ``params``: pass
        ``params={"mass": 3.0}`` to ``control.input_output_response`` or ``control.linearize`` to
        override fields for one call (unknown names raise ``ValueError``).
    name : str, default "arm"

    Returns
    -------
    control.NonlinearIOSystem
        States ``theta`` (rad), ``omega`` (rad/s), ``current`` (A); input ``V`` (V); output ``theta``
        (rad); continuous time.
    """
    control = _import_control()
    if not isinstance(params, ArmParams):
        raise ValueError(f"params must be an ArmParams, got {type(params).__name__}")
    defaults = dataclasses.asdict(params)

    def updfcn(t, x, u, system_params):
        arm = params if system_params == defaults else ArmParams.from_mapping(system_params)
        return derivative(x, u[0], arm)

    def outfcn(t, x, u, system_params):
        return x[:1]

    return control.nlsys(
        updfcn,
        outfcn,
        states=list(STATE_NAMES),
        inputs=[INPUT_NAME],
        outputs=[OUTPUT_NAME],
        params=defaults,
        name=name,
        dt=0,
    )


def plant_from_control(
    sys,
    dt: float,
    *,
    x0=None,
    input_limits: tuple = (-math.inf, math.inf),
    wraps: bool = False,
    output_bound: float = math.inf,
    substeps: int | None = None,
):
    """A python-control SISO ``NonlinearIOSystem`` as a plant for the online loop.

    Continuous (``sys.dt == 0``): ``sys.dynamics(t, x, u, params)`` is integrated over each
    sample with the input held (zero-order hold) by fixed-step classical RK4, ``substeps`` steps
    per sample (:data:`genfuzzy.plant.DEFAULT_SUBSTEPS` by default). Discrete: ``sys.dt`` must
    equal ``dt`` and ``sys.dynamics`` gives the next state, once per sample. The output is
    ``sys.output(t, x, 0, params)``: the system must have no direct feedthrough. The system is
    taken as time-invariant (``t = 0``). ``sys.params`` are the nominal parameters; a
    disturbance changes them by name (e.g. ``{"mass": 3.0}``).

    Parameters
    ----------
    sys : control.NonlinearIOSystem
        One input, one output.
    dt : float
        Sample time (s).
    x0 : array_like (nstates,), optional
        The state at reset; zeros by default.
    input_limits, wraps, output_bound
        As in :class:`genfuzzy.plants.ODEPlant`.

    Raises
    ------
    ValueError
        If the system is not SISO, or a discrete one's ``dt`` differs.
    """
    from .plant import DEFAULT_SUBSTEPS
    from .plants import ODEPlant

    control = _import_control()
    if not isinstance(sys, control.NonlinearIOSystem):
        raise ValueError(f"sys must be a control.NonlinearIOSystem, got {type(sys).__name__}")
    if sys.ninputs != 1 or sys.noutputs != 1:
        raise ValueError(f"sys must have one input and one output, got {sys.ninputs} and {sys.noutputs}")
    discrete = bool(sys.dt) and sys.dt is not True
    if sys.dt is True or (discrete and not math.isclose(float(sys.dt), dt, rel_tol=1e-12)):
        raise ValueError(f"a discrete sys must have sys.dt equal to dt = {dt}, got {sys.dt}")
    n = sys.nstates
    x0 = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float)
    if x0.shape != (n,):
        raise ValueError(f"x0 must have shape ({n},), got {x0.shape}")
    zero = np.zeros(1)

    def f(x, u, params):
        return np.asarray(sys.dynamics(0.0, x, np.array([u]), params), dtype=float).reshape(n)

    def output(x, params):
        return float(np.asarray(sys.output(0.0, x, zero, params)).reshape(-1)[0])

    return ODEPlant(
        f,
        output,
        x0,
        dict(sys.params),
        dt,
        input_limits=input_limits,
        wraps=wraps,
        output_bound=output_bound,
        substeps=DEFAULT_SUBSTEPS if substeps is None else substeps,
        discrete=discrete,
        model=f"control:{sys.name}",
    )


def to_control_ss(params: ArmParams = ArmParams(), theta0: float = 0.0, name: str = "arm_linear"):  # noqa: B008
    """The arm linearized at rest at ``theta0`` as a python-control state-space system.

    The matrices are :func:`genfuzzy.plant.linearize` ``(A, B, C)`` with ``D = 0``, in deviations
    from the equilibrium ``genfuzzy.plant.equilibrium_state(theta0, params)`` held by
    ``equilibrium_voltage(theta0, params)``.

    Returns
    -------
    control.StateSpace
        States ``theta``, ``omega``, ``current``; input ``V``; output ``theta``; continuous time.
    """
    control = _import_control()
    A, B, C = linearize(params, theta0)
    return control.ss(
        A,
        B,
        C,
        np.zeros((1, 1)),
        states=list(STATE_NAMES),
        inputs=[INPUT_NAME],
        outputs=[OUTPUT_NAME],
        name=name,
    )


# --------------------------------------------------------------------------------------------------
# FuzzyLite Language


def _number(value: float) -> str:
    """Shortest string that parses back to the same double (FLL takes Python float syntax)."""
    return repr(float(value))


def to_fll(system: FuzzySystem, name: str = "genfuzzy") -> str:
    """The fuzzy system in the FuzzyLite Language, as a Takagi-Sugeno engine (see the module notes).

    Parameters
    ----------
    system : genfuzzy.fuzzy.FuzzySystem or genfuzzy.fuzzy.LinearFuzzySystem
        ``centers`` and ``widths`` (R, n) in normalized input units, ``outputs`` (R,),
        ``input_offset`` and ``input_scale`` (n,); first-order rules (``slopes`` (R, n)) become
        ``Linear`` output terms in physical units.
    name : str, default "genfuzzy"
        Engine name; letters, digits and underscores, not starting with a digit.

    Returns
    -------
    str
        FLL text. ``fuzzylite.FllImporter().from_string(text)`` gives an engine whose output equals
        ``system(x)`` wherever at least one rule fires, and ``nan`` where none does.
    """
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z_]\w*", name):
        raise ValueError(f"name must be an identifier (letters, digits, _), got {name!r}")
    centers = np.asarray(system.centers, dtype=float)
    widths = np.asarray(system.widths, dtype=float)
    outputs = np.asarray(system.outputs, dtype=float)
    offset = np.asarray(system.input_offset, dtype=float)
    scale = np.asarray(system.input_scale, dtype=float)
    if centers.ndim != 2 or widths.shape != centers.shape or outputs.shape != centers.shape[:1]:
        raise ValueError(
            f"system shapes must be centers (R, n), widths (R, n), outputs (R,); got {centers.shape}, "
            f"{widths.shape}, {outputs.shape}"
        )
    n_rules, n_inputs = centers.shape
    if offset.shape != (n_inputs,) or scale.shape != (n_inputs,) or np.any(scale <= 0):
        raise ValueError(f"system.input_offset and input_scale must be ({n_inputs},), scale > 0")
    for label, array in (("centers", centers), ("widths", widths), ("outputs", outputs)):
        if not np.all(np.isfinite(array)):
            raise ValueError(f"system.{label} must be finite to export")
    input_names = tuple(getattr(system, "input_names", None) or ())
    output_name = getattr(system, "output_name", None) or ""

    lines = [
        f"Engine: {name}",
        f"  description: genfuzzy FuzzySystem, {n_rules} rules on {n_inputs} inputs, center average",
    ]
    left = offset + scale * (centers - widths / 2.0)
    top = offset + scale * centers
    right = offset + scale * (centers + widths / 2.0)
    for i in range(n_inputs):
        lines.append(f"InputVariable: in{i + 1}")
        if i < len(input_names) and input_names[i]:
            lines.append(f"  description: {_description(input_names[i])}")
        lines += [
            "  enabled: true",
            f"  range: {_number(offset[i])} {_number(offset[i] + scale[i])}",
            "  lock-range: false",
        ]
        for rule in range(n_rules):
            a, b, c = left[rule, i], top[rule, i], right[rule, i]
            lines.append(f"  term: r{rule + 1}_{i + 1} Triangle {_number(a)} {_number(b)} {_number(c)}")
    lines.append("OutputVariable: out")
    if output_name:
        lines.append(f"  description: {_description(output_name)}")
    lines += [
        "  enabled: true",
        f"  range: {_number(outputs.min())} {_number(outputs.max())}",
        "  lock-range: false",
        "  aggregation: none",
        "  defuzzifier: WeightedAverage TakagiSugeno",
        "  default: nan",
        "  lock-previous: false",
    ]
    slopes = getattr(system, "slopes", None)
    if slopes is None:
        lines += [f"  term: y{rule + 1} Constant {_number(outputs[rule])}" for rule in range(n_rules)]
    else:
        # First-order rules (LinearFuzzySystem): y_L + a_L . ((x - offset)/scale - c_L) is the FLL
        # Linear term sum_i k_i x_i + k0 with k_i = a_Li / scale_i, k0 = y_L - a_L . (offset/scale + c_L).
        slopes = np.asarray(slopes, dtype=float)
        coef = slopes / scale[None, :]
        const = outputs - np.sum(slopes * (offset[None, :] / scale[None, :] + centers), axis=1)
        for rule in range(n_rules):
            numbers = " ".join(_number(v) for v in (*coef[rule], const[rule]))
            lines.append(f"  term: y{rule + 1} Linear {numbers}")
    lines += [
        "RuleBlock: rules",
        "  enabled: true",
        "  conjunction: AlgebraicProduct",
        "  disjunction: none",
        "  implication: none",
        "  activation: General",
    ]
    for rule in range(n_rules):
        antecedent = " and ".join(f"in{i + 1} is r{rule + 1}_{i + 1}" for i in range(n_inputs))
        lines.append(f"  rule: if {antecedent} then out is y{rule + 1}")
    return "\n".join(lines) + "\n"


def _description(text: str) -> str:
    # FLL has no escapes: a "#" starts a comment and a newline ends the line.
    return str(text).replace("#", "_").replace("\n", " ").strip()


_RULE = re.compile(
    r"if\s+(?P<antecedent>.+?)\s+then\s+(?P<variable>\w+)\s+is\s+(?P<term>\w+)(?:\s+with\s+\S+)?$"
)
_PROPOSITION = re.compile(r"(?P<variable>\w+)\s+is\s+(?P<term>\w+)$")


def _parse_blocks(text: str) -> list[tuple[str, str, list[tuple[str, str]]]]:
    """``[(component, name, [(key, value), ...]), ...]`` from FLL text, comments stripped."""
    blocks: list = []
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        key, sep, value = line.partition(":")
        if not sep:
            raise ValueError(f"FLL line {number}: expected 'key: value', got {raw.strip()!r}")
        key, value = key.strip(), value.strip()
        if key in ("Engine", "InputVariable", "OutputVariable", "RuleBlock"):
            blocks.append((key, value, []))
        elif not blocks:
            raise ValueError(f"FLL line {number}: {key!r} outside an Engine, variable or RuleBlock")
        else:
            blocks[-1][2].append((key, value))
    return blocks


def _float(value: str, where: str) -> float:
    try:
        return float(value)
    except ValueError:
        raise ValueError(f"{where}: expected a number, got {value!r}") from None


def from_fll(text: str) -> FuzzySystem:
    """Read a Takagi-Sugeno engine in the layout :func:`to_fll` writes back into a fuzzy system.

    The reader accepts FLL with: input variables whose ``range`` gives the normalization
    ``[offset, offset + scale]`` and whose terms are all ``Triangle``; one output variable with
    ``Constant`` terms (zero order) or ``Linear`` terms (first order, all of them) and the
    ``WeightedAverage`` defuzzifier; one rule block with ``conjunction: AlgebraicProduct`` in which
    every rule names every input once. Triangles need not be symmetric in FLL, but genfuzzy's are:
    an asymmetric one raises ``ValueError``.

    Returns
    -------
    genfuzzy.fuzzy.FuzzySystem or genfuzzy.fuzzy.LinearFuzzySystem
        The order of the engine's output terms. ``centers = (b - offset) / scale`` and
        ``widths = (c - a) / scale`` of each rule's triangle ``(a, b, c)``; slopes and outputs from
        the ``Linear`` coefficients (the inverse of :func:`to_fll`'s folding, equal to rounding);
        input and output names from the variables' descriptions (or their FLL names).
    """
    if not isinstance(text, str):
        raise ValueError(f"text must be FLL as a str, got {type(text).__name__}")
    inputs: list[dict] = []
    output: dict | None = None
    rules: list[tuple[list[tuple[str, str]], str, str]] = []
    conjunction = None
    engine_name = ""
    for component, block_name, entries in _parse_blocks(text):
        if component == "Engine":
            engine_name = block_name
            continue
        if component == "RuleBlock":
            for key, value in entries:
                if key == "conjunction":
                    conjunction = value
                elif key == "rule":
                    match = _RULE.match(value)
                    if match is None:
                        raise ValueError(f"FLL rule not understood: {value!r}")
                    propositions = []
                    for part in re.split(r"\s+and\s+", match["antecedent"]):
                        prop = _PROPOSITION.match(part.strip())
                        if prop is None:
                            raise ValueError(
                                f"FLL rule {value!r}: only 'var is term' joined by 'and' is read"
                            )
                        propositions.append((prop["variable"], prop["term"]))
                    rules.append((propositions, match["variable"], match["term"]))
            continue
        variable = {"name": block_name, "description": "", "range": None, "terms": {}, "defuzzifier": ""}
        for key, value in entries:
            where = f"FLL {component} {block_name!r}"
            if key == "description":
                variable["description"] = value
            elif key == "range":
                parts = value.split()
                if len(parts) != 2:
                    raise ValueError(f"{where}: range needs two numbers, got {value!r}")
                variable["range"] = (_float(parts[0], where), _float(parts[1], where))
            elif key == "defuzzifier":
                variable["defuzzifier"] = value
            elif key == "term":
                parts = value.split()
                if len(parts) < 3:
                    raise ValueError(f"{where}: term needs a name, a type and parameters, got {value!r}")
                term_name, kind, *numbers = parts
                expected = {"InputVariable": ("Triangle", 3), "OutputVariable": ("Constant", 1)}[component]
                if component == "OutputVariable" and kind == "Linear":
                    expected = ("Linear", len(numbers))
                    variable["linear"] = True
                if kind != expected[0] or len(numbers) != expected[1]:
                    raise ValueError(
                        f"{where}: term {term_name!r} must be {expected[0]} with {expected[1]} "
                        f"number(s), got {value!r}"
                    )
                variable["terms"][term_name] = [_float(x, where) for x in numbers]
        if component == "InputVariable":
            inputs.append(variable)
        else:
            if output is not None:
                raise ValueError("FLL engine must have exactly one OutputVariable")
            output = variable

    if not inputs or output is None or not rules:
        raise ValueError("FLL engine must have input variables, one output variable and rules")
    if conjunction != "AlgebraicProduct":
        raise ValueError(f"FLL RuleBlock conjunction must be AlgebraicProduct, got {conjunction!r}")
    if not output["defuzzifier"].startswith("WeightedAverage"):
        raise ValueError(f"FLL output defuzzifier must be WeightedAverage, got {output['defuzzifier']!r}")
    position = {variable["name"]: i for i, variable in enumerate(inputs)}
    n_inputs, n_rules = len(inputs), len(rules)
    offset = np.empty(n_inputs)
    scale = np.empty(n_inputs)
    for i, variable in enumerate(inputs):
        if variable["range"] is None or not variable["range"][1] > variable["range"][0]:
            raise ValueError(
                f"FLL InputVariable {variable['name']!r} needs a range lo < hi (the input normalization)"
            )
        offset[i] = variable["range"][0]
        scale[i] = variable["range"][1] - variable["range"][0]
    centers = np.empty((n_rules, n_inputs))
    widths = np.empty((n_rules, n_inputs))
    outputs = np.empty(n_rules)
    for rule, (propositions, out_variable, out_term) in enumerate(rules):
        if out_variable != output["name"] or out_term not in output["terms"]:
            raise ValueError(f"FLL rule {rule + 1}: unknown output {out_variable} is {out_term}")
        seen = sorted(position.get(variable, -1) for variable, _ in propositions)
        if seen != list(range(n_inputs)):
            raise ValueError(f"FLL rule {rule + 1} must name every input variable exactly once")
        for variable, term in propositions:
            i = position[variable]
            if term not in inputs[i]["terms"]:
                raise ValueError(f"FLL rule {rule + 1}: {variable} has no term {term!r}")
            a, b, c = inputs[i]["terms"][term]
            if not (a < b < c) or not math.isclose(b - a, c - b, rel_tol=1e-9, abs_tol=1e-12 * scale[i]):
                raise ValueError(
                    f"FLL term {variable}.{term} must be a symmetric triangle a < b < c, got {a} {b} {c}"
                )
            centers[rule, i] = (b - offset[i]) / scale[i]
            widths[rule, i] = (c - a) / scale[i]
        outputs[rule] = output["terms"][out_term][0]
    common = dict(
        centers=centers,
        widths=widths,
        input_offset=offset,
        input_scale=scale,
        input_names=tuple(variable["description"] or variable["name"] for variable in inputs),
        output_name=output["description"] or output["name"],
        metadata={"source": "fll", "engine": engine_name},
    )
    if not output.get("linear"):
        return FuzzySystem(outputs=outputs, **common)
    slopes = np.empty((n_rules, n_inputs))
    for rule, (_, _, out_term) in enumerate(rules):
        k = output["terms"][out_term]
        if len(k) != n_inputs + 1:
            raise ValueError(f"FLL Linear term {out_term!r} needs {n_inputs + 1} numbers, got {len(k)}")
        slopes[rule] = np.asarray(k[:n_inputs]) * scale
        outputs[rule] = k[n_inputs] + np.sum(slopes[rule] * (offset / scale + centers[rule]))
    return LinearFuzzySystem(outputs=outputs, slopes=slopes, **common)
