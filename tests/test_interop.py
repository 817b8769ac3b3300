"""python-control and FuzzyLite bridges, each against genfuzzy's own implementation."""

import math
from dataclasses import replace

import numpy as np
import pytest

from genfuzzy import plant
from genfuzzy.fuzzy import FuzzySystem
from genfuzzy.plant import ArmParams

# --------------------------------------------------------------------------------------------------
# python-control


@pytest.fixture(scope="module")
def control():
    return pytest.importorskip("control")


def _zoh_response(control, system, dt, voltages, params=None):
    """States at every sample of the nlsys under held voltages: one solve per hold, tight tolerances."""
    x = np.zeros(3)
    states = [x]
    for v in voltages:
        response = control.input_output_response(
            system,
            [0.0, dt],
            [v, v],
            x,
            params=params,
            solve_ivp_method="DOP853",
            solve_ivp_kwargs={"rtol": 1e-12, "atol": 1e-12},
        )
        x = response.states[:, -1]
        states.append(x)
    return np.array(states)


def test_nlsys_response_matches_simulate(control):
    from genfuzzy.interop import to_control_nlsys

    params = ArmParams()
    system = to_control_nlsys(params)
    assert system.state_labels == ["theta", "omega", "current"]
    assert system.input_labels == ["V"] and system.output_labels == ["theta"]
    dt = 0.05
    voltages = np.repeat(np.random.default_rng(1).uniform(-20.0, 20.0, 6), 10)  # 3 s of 0.5 s holds
    # RK4 with 20 substeps is within 2e-8 rad of solve_ivp at rtol 1e-13 (plant.DEFAULT_SUBSTEPS).
    np.testing.assert_allclose(
        _zoh_response(control, system, dt, voltages), plant.simulate(params, dt, voltages), rtol=0, atol=1e-7
    )
    # python-control's params override ArmParams fields for one call
    heavy = _zoh_response(control, system, dt, voltages[:20], params={"mass": 3.0})
    np.testing.assert_allclose(
        heavy, plant.simulate(replace(params, mass=3.0), dt, voltages[:20]), rtol=0, atol=1e-7
    )
    with pytest.raises(ValueError, match="unknown ArmParams field 'mas'"):
        _zoh_response(control, system, dt, voltages[:1], params={"mas": 3.0})


def test_nlsys_output_and_equilibrium(control):
    from genfuzzy.interop import to_control_nlsys

    params = ArmParams(mass=3.0)
    system = to_control_nlsys(params, name="heavy")
    assert system.name == "heavy"
    x = np.array([0.4, -0.2, 1.5])
    np.testing.assert_array_equal(system.dynamics(0.0, x, [7.0]), plant.derivative(x, 7.0, params))
    assert system.output(0.0, x, [7.0]) == pytest.approx([0.4], abs=0)
    xeq, ueq = control.find_eqpt(system, [0.9, 0.0, 0.0], [0.0], y0=[0.8], iy=[0])
    np.testing.assert_allclose(xeq, plant.equilibrium_state(0.8, params), atol=1e-9)
    np.testing.assert_allclose(ueq, [plant.equilibrium_voltage(0.8, params)], atol=1e-9)


def test_linearize_matches_plant(control):
    from genfuzzy.interop import to_control_nlsys

    params = ArmParams()
    system = to_control_nlsys(params)
    A, B, C = plant.linearize(params, 0.0)
    linear = control.linearize(system, plant.equilibrium_state(0.0, params), [0.0])
    for got, want in ((linear.A, A), (linear.B, B), (linear.C, C), (linear.D, np.zeros((1, 1)))):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-8)
    # Away from 0 python-control's forward difference (eps = 1e-6) is off by eps / 2 * |d2f/dtheta2|,
    # here m g d sin(theta0) / Jt * eps / 2, in A[1, 0] only.
    theta0, eps = 1.0, 1e-6
    A, B, C = plant.linearize(params, theta0)
    xeq = plant.equilibrium_state(theta0, params)
    linear = control.linearize(system, xeq, [plant.equilibrium_voltage(theta0, params)], eps=eps)
    curvature = params.mass * params.gravity * params.length * math.sin(theta0) / params.total_inertia
    np.testing.assert_allclose(linear.A, A, rtol=0, atol=0.51 * eps * curvature + 1e-8)
    np.testing.assert_allclose(np.delete(linear.A.ravel(), 3), np.delete(A.ravel(), 3), rtol=0, atol=1e-8)
    np.testing.assert_allclose(linear.B, B, rtol=0, atol=1e-8)


@pytest.mark.parametrize("theta0", [0.0, 0.7])
def test_ss_poles_and_zoh_match_plant(control, theta0):
    from genfuzzy.interop import to_control_ss

    params = ArmParams(mass=1.5)
    system = to_control_ss(params, theta0)
    A, B, C = plant.linearize(params, theta0)
    np.testing.assert_array_equal(system.A, A)
    np.testing.assert_array_equal(system.B, B)
    np.testing.assert_array_equal(system.C, C)
    poles = system.poles()
    poles = poles[np.lexsort((poles.imag, poles.real))]
    np.testing.assert_allclose(poles, plant.poles(params, theta0), rtol=1e-12)
    dt = 0.05
    sampled = control.c2d(system, dt, "zoh")
    Ad, Bd, Cd = plant.discretize(A, B, C, dt)
    assert sampled.dt == dt
    np.testing.assert_allclose(sampled.A, Ad, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sampled.B, Bd, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(sampled.C, Cd)


# --------------------------------------------------------------------------------------------------
# FuzzyLite Language


def _center_average(system, X):
    """The plain oracle: product firing of triangles on normalized inputs, center average (nan if none)."""
    Xn = (np.asarray(X, dtype=float) - system.input_offset) / system.input_scale
    out = np.empty(len(Xn))
    for s, x in enumerate(Xn):
        num = den = 0.0
        for center, width, y in zip(system.centers, system.widths, system.outputs, strict=True):
            fire = 1.0
            for xi, ci, wi in zip(x, center, width, strict=True):
                fire *= max(0.0, 1.0 - 2.0 * abs(xi - ci) / wi)
            num += fire * y
            den += fire
        out[s] = num / den if den > 0 else math.nan
    return out


class _Rules:
    """A rule base with the attributes to_fll reads (genfuzzy.fuzzy.FuzzySystem's contract)."""

    def __init__(self, rng, n_rules=7, n_inputs=3):
        self.centers = rng.uniform(0.0, 1.0, (n_rules, n_inputs))
        self.widths = rng.uniform(0.4, 1.0, (n_rules, n_inputs))
        self.outputs = rng.normal(0.0, 10.0, n_rules)
        self.input_offset = rng.uniform(-3.0, 3.0, n_inputs)
        self.input_scale = rng.uniform(0.5, 4.0, n_inputs)
        self.input_names = ("y(k)",) + tuple(f"y(k-{j})" for j in range(1, n_inputs))
        self.output_name = "u(k-1)"


def _inputs_near_rules(system, rng, n=200):
    """Physical inputs within 0.2 (normalized) of a rule center on every input: that rule fires."""
    rules = rng.integers(0, len(system.outputs), n)
    Xn = system.centers[rules] + rng.uniform(-0.2, 0.2, (n, system.centers.shape[1]))
    return system.input_offset + system.input_scale * Xn


def _fuzzylite_outputs(fl, text, X):
    engine = fl.FllImporter().from_string(text)
    engine.input_values = X
    with np.errstate(invalid="ignore"):  # 0/0 where no rule fires
        engine.process()
    return engine.output_values[:, 0]


def _genfuzzy_system(rules):
    return FuzzySystem(
        centers=rules.centers,
        widths=rules.widths,
        outputs=rules.outputs,
        input_offset=rules.input_offset,
        input_scale=rules.input_scale,
        input_names=rules.input_names,
        output_name=rules.output_name,
    )


def test_fll_layout():
    from genfuzzy.interop import to_fll

    text = to_fll(_Rules(np.random.default_rng(0), n_rules=2, n_inputs=2), name="arm_inverse")
    assert text.startswith("Engine: arm_inverse\n")
    assert "  conjunction: AlgebraicProduct\n" in text
    assert "  defuzzifier: WeightedAverage TakagiSugeno\n" in text
    assert "  rule: if in1 is r2_1 and in2 is r2_2 then out is y2\n" in text
    assert text.count("Triangle") == 4 and text.count("Constant") == 2
    with pytest.raises(ValueError, match="name must be an identifier"):
        to_fll(_Rules(np.random.default_rng(0)), name="my engine")


def test_pyfuzzylite_reproduces_the_center_average():
    fl = pytest.importorskip("fuzzylite")
    from genfuzzy.interop import to_fll

    rng = np.random.default_rng(1)
    rules = _Rules(rng)
    X = _inputs_near_rules(rules, rng)
    expected = _center_average(rules, X)
    assert np.all(np.isfinite(expected))
    np.testing.assert_allclose(_fuzzylite_outputs(fl, to_fll(rules), X), expected, rtol=0, atol=1e-9)
    system = _genfuzzy_system(rules)
    np.testing.assert_allclose(system(X), expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(_fuzzylite_outputs(fl, to_fll(system), X), system(X), rtol=0, atol=1e-9)


def test_no_rule_fires_fuzzylite_nan_genfuzzy_nearest_rule():
    fl = pytest.importorskip("fuzzylite")
    from genfuzzy.interop import to_fll

    rules = _Rules(np.random.default_rng(2), n_rules=3, n_inputs=2)
    rules.centers = np.array([[0.2, 0.2], [0.5, 0.5], [0.8, 0.9]])
    rules.widths = np.full((3, 2), 0.3)
    # Normalized (0.8, 0.2) is outside every rule. The distances max_i 2|x_i - c_i| / w_i are 4, 2 and
    # 14/3: rule 2 is nearest. At (0.2, 0.25) rule 1 alone fires, so both give its output.
    X = rules.input_offset + rules.input_scale * np.array([[0.8, 0.2], [0.2, 0.25]])
    lite = _fuzzylite_outputs(fl, to_fll(rules), X)
    assert math.isnan(lite[0])
    assert lite[1] == pytest.approx(rules.outputs[0], abs=1e-12)
    system = _genfuzzy_system(rules)
    assert system(X[:1])[0] == rules.outputs[1]


def test_fll_round_trip():
    from genfuzzy.interop import from_fll, to_fll

    rng = np.random.default_rng(3)
    system = _genfuzzy_system(_Rules(rng, n_rules=9, n_inputs=4))
    back = from_fll(to_fll(system))
    X = _inputs_near_rules(system, rng)
    X = np.vstack([X, system.input_offset + system.input_scale * 3.0])  # and one where no rule fires
    np.testing.assert_allclose(back(X), system(X), rtol=0, atol=1e-12)
    np.testing.assert_allclose(back.centers, system.centers, rtol=0, atol=1e-13)
    np.testing.assert_allclose(back.widths, system.widths, rtol=0, atol=1e-13)
    np.testing.assert_array_equal(back.outputs, system.outputs)
    assert tuple(back.input_names) == tuple(system.input_names)
    assert back.output_name == system.output_name


def test_from_fll_reads_what_pyfuzzylite_writes():
    fl = pytest.importorskip("fuzzylite")
    from genfuzzy.interop import from_fll, to_fll

    rng = np.random.default_rng(4)
    system = _genfuzzy_system(_Rules(rng))
    engine = fl.FllImporter().from_string(to_fll(system))
    with fl.settings.context(decimals=17):  # fuzzylite writes 3 decimals by default
        rewritten = fl.FllExporter().to_string(engine)
    back = from_fll(rewritten)
    X = _inputs_near_rules(system, rng)
    np.testing.assert_allclose(back(X), system(X), rtol=0, atol=1e-12)


def test_from_fll_rejects_what_it_cannot_represent():
    from genfuzzy.interop import from_fll, to_fll

    text = to_fll(_Rules(np.random.default_rng(5), n_rules=2, n_inputs=2))
    with pytest.raises(ValueError, match="conjunction must be AlgebraicProduct"):
        from_fll(text.replace("AlgebraicProduct", "Minimum"))
    with pytest.raises(ValueError, match="must be Triangle"):
        from_fll(text.replace("r1_1 Triangle", "r1_1 Trapezoid 0.0"))
    with pytest.raises(ValueError, match="name every input variable exactly once"):
        from_fll(text.replace("if in1 is r1_1 and in2 is r1_2", "if in1 is r1_1"))
    with pytest.raises(ValueError, match="symmetric triangle"):
        lines = text.splitlines()
        i = next(j for j, line in enumerate(lines) if "r1_1 Triangle" in line)
        a, b, c = (float(v) for v in lines[i].split()[-3:])
        lines[i] = f"  term: r1_1 Triangle {a} {b} {c + 1.0}"
        from_fll("\n".join(lines))


def test_first_order_system_exports_linear_terms_that_fuzzylite_reproduces():
    fl = pytest.importorskip("fuzzylite")
    from genfuzzy.fuzzy import LinearFuzzySystem
    from genfuzzy.interop import from_fll, to_fll

    rng = np.random.default_rng(11)
    R, n = 5, 3
    system = LinearFuzzySystem(
        centers=rng.uniform(0, 1, (R, n)),
        widths=rng.uniform(1.0, 2.0, (R, n)),
        outputs=rng.normal(0, 5, R),
        slopes=rng.normal(0, 3, (R, n)),
        input_offset=rng.normal(0, 1, n),
        input_scale=rng.uniform(0.5, 2, n),
    )
    X = system.input_offset + system.input_scale * rng.uniform(0.2, 0.8, (50, n))
    ours = system(X)
    text = to_fll(system)
    assert "Linear" in text
    engine = fl.FllImporter().from_string(text)
    engine.input_values = X
    engine.process()
    np.testing.assert_allclose(engine.output_values[:, 0], ours, rtol=1e-9, atol=1e-9)
    back = from_fll(text)
    assert isinstance(back, LinearFuzzySystem)
    np.testing.assert_allclose(back(X), ours, rtol=1e-12, atol=1e-10)


def test_fll_round_trip_keeps_the_order_of_the_rules():
    """FLL folds the scaling into physical numbers (equal to rounding); the class is kept exactly."""
    from genfuzzy.fuzzy import LinearFuzzySystem
    from genfuzzy.interop import from_fll, to_fll

    rng = np.random.default_rng(12)
    zero = _genfuzzy_system(_Rules(rng, n_rules=6, n_inputs=3))
    first = LinearFuzzySystem(
        zero.centers,
        zero.widths,
        zero.outputs,
        slopes=rng.normal(0, 3, (6, 3)),
        input_offset=zero.input_offset,
        input_scale=zero.input_scale,
    )
    X = np.vstack([_inputs_near_rules(zero, rng), zero.input_offset + zero.input_scale * 3.0])
    for system in (zero, first):
        back = from_fll(to_fll(system))
        assert type(back) is type(system)
        np.testing.assert_allclose(back(X), system(X), rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose(from_fll(to_fll(first)).slopes, first.slopes, rtol=1e-12, atol=1e-12)
    text = to_fll(first)
    mixed = text.replace(
        text[text.index("  term: y1 Linear") : text.index("\n", text.index("  term: y1 Linear"))],
        "  term: y1 Constant 1.0",
    )
    with pytest.raises(ValueError, match="Linear term 'y1' needs 4 numbers"):
        from_fll(mixed)  # a rule base of both orders is refused, never read as one of them
