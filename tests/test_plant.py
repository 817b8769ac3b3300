"""Tests for genfuzzy.plant; every numerical check has an independent oracle."""

import math
from dataclasses import FrozenInstanceError, fields, replace

import numpy as np
import pytest
import scipy.linalg
import scipy.signal
from scipy.integrate import solve_ivp

from genfuzzy.plant import (
    DEFAULT_SUBSTEPS,
    ArmParams,
    PlantDivergenceError,
    SingleLinkArm,
    derivative,
    discretize,
    equilibrium_state,
    equilibrium_voltage,
    inverse_coefficients,
    linearize,
    poles,
    sampling_zeros,
    simulate,
    steady_speed,
    step,
)

MASSES = (1.0, 2.0, 3.0, 4.0)
POSITIVE = ("mass", "length", "inertia", "resistance", "inductance", "torque_constant")
NON_NEGATIVE = ("friction", "back_emf", "gravity")


def random_states(rng, n):
    """States spread over a few turns, fast rotation and large currents."""
    return np.column_stack(
        [rng.uniform(-7.0, 7.0, n), rng.uniform(-15.0, 15.0, n), rng.uniform(-30.0, 30.0, n)]
    )


# --------------------------------------------------------------------------------------------------
# Accuracy of the integrator against scipy


def piecewise_constant_profile(rng, dt, duration=20.0):
    """Voltage levels in +/-20 V, each held 0.5-2 s (a whole number of samples)."""
    levels = []
    while len(levels) * dt < duration:
        hold = round(rng.uniform(0.5, 2.0) / dt)
        levels.extend([rng.uniform(-20.0, 20.0)] * hold)
    return np.array(levels)


def solve_ivp_samples(params, dt, voltages):
    """Oracle: DOP853 over each hold interval from the previous interval's end state."""
    states = [np.zeros(3)]
    start = 0
    while start < len(voltages):
        end = start
        while end < len(voltages) and voltages[end] == voltages[start]:
            end += 1
        n = end - start
        solution = solve_ivp(
            lambda t, x, v=voltages[start]: derivative(x, v, params),
            (0.0, n * dt),
            states[-1],
            method="DOP853",
            rtol=1e-10,
            atol=1e-12,
            t_eval=dt * np.arange(1, n + 1),
        )
        assert solution.success
        states.extend(solution.y.T)
        start = end
    return np.array(states)


@pytest.mark.parametrize("dt", [0.05, 0.1])
@pytest.mark.parametrize("mass", MASSES)
def test_simulate_matches_solve_ivp(mass, dt):
    params = ArmParams(mass=mass)
    voltages = piecewise_constant_profile(np.random.default_rng(2005), dt)
    assert len(voltages) * dt >= 20.0
    expected = solve_ivp_samples(params, dt, voltages)
    states = simulate(params, dt, voltages)
    assert states.shape == (len(voltages) + 1, 3)
    np.testing.assert_allclose(states[:, 0], expected[:, 0], rtol=0, atol=1e-6)
    if mass > 1.0:  # the arm stays within a few rad (at 1 kg it spins over the top)
        assert np.abs(expected[:, 0]).max() < 3.0


# --------------------------------------------------------------------------------------------------
# Closed forms


@pytest.mark.parametrize(("mass", "volts"), [(1.0, 8.3), (2.0, 16.5), (3.0, 24.8), (4.0, 33.0)])
def test_equilibrium_voltage_reading_notes(mass, volts):
    params = ArmParams(mass=mass)
    assert equilibrium_voltage(1.0, params) == pytest.approx(volts, abs=0.05)
    assert equilibrium_voltage(1.0, params) == pytest.approx(1.0 * mass * 9.81 * 1.0 * math.sin(1.0) / 1.0)


@pytest.mark.parametrize(
    "params", [ArmParams(), ArmParams(mass=3.0, resistance=2.0, torque_constant=0.5, length=0.7)]
)
def test_equilibrium_voltage_holds_the_arm(params):
    theta = 1.0
    gravity_torque = params.mass * params.gravity * params.length * math.sin(theta)
    state0 = np.array([theta, 0.0, gravity_torque / params.torque_constant])
    np.testing.assert_allclose(equilibrium_state(theta, params), state0, rtol=1e-15)
    voltage = equilibrium_voltage(theta, params)
    np.testing.assert_allclose(derivative(state0, voltage, params), 0.0, atol=1e-13)
    states = simulate(params, 0.05, np.full(200, voltage), state0=state0)
    np.testing.assert_allclose(states, np.broadcast_to(state0, states.shape), rtol=0, atol=1e-10)


@pytest.mark.parametrize(
    "params",
    [ArmParams(gravity=0.0), ArmParams(gravity=0.0, friction=0.2, back_emf=0.8, torque_constant=1.3)],
)
def test_steady_speed_of_the_dc_motor(params):
    voltage = 10.0
    # Oracle: the steady state of the two linear equations, 0 = Kt i - B w, 0 = V - Ra i - Ke w.
    omega, current = np.linalg.solve(
        [[-params.friction, params.torque_constant], [-params.back_emf, -params.resistance]], [0.0, -voltage]
    )
    assert steady_speed(voltage, params) == pytest.approx(omega, rel=1e-14)
    states = simulate(params, 0.2, np.full(400, voltage))  # 80 s: many times the slowest time constant
    assert states[-1, 1] == pytest.approx(omega, rel=1e-9)
    assert states[-1, 2] == pytest.approx(current, rel=1e-9)


def test_steady_speed_rejects_gravity_and_no_damping():
    with pytest.raises(ValueError, match="gravity"):
        steady_speed(1.0, ArmParams())
    with pytest.raises(ValueError, match="friction > 0 or back_emf > 0"):
        steady_speed(1.0, ArmParams(gravity=0.0, friction=0.0, back_emf=0.0))


def test_inverse_coefficients_table_one():
    c3, c2, c1, c0 = inverse_coefficients(np.array([0.0, 1.0]), ArmParams())
    assert c3 == pytest.approx(2.5)  # La Jt / Kt, Jt = 2 * 1^2 + 0.5
    assert c2 == pytest.approx(3.0)  # (Ra Jt + La B) / Kt
    np.testing.assert_allclose(c1, [19.62 + 0.5 + 1.0, 19.62 * math.cos(1.0) + 1.5])
    np.testing.assert_allclose(c0, [0.0, 19.62 * math.sin(1.0)])


def test_equation_one_reproduces_the_voltage():
    """Equation (1) from theta and its derivatives (taken from the state equations) gives back V."""
    rng = np.random.default_rng(1)
    params = ArmParams(mass=3.0, inertia=0.3, friction=0.7, resistance=1.5, inductance=0.4, back_emf=0.9)
    states = random_states(rng, 200)
    voltages = rng.uniform(-30.0, 30.0, 200)
    theta, omega, current = states.T
    _, domega, dcurrent = derivative(states, voltages, params).T
    mgd = params.mass * params.gravity * params.length
    jerk = (params.torque_constant * dcurrent - params.friction * domega - mgd * np.cos(theta) * omega) / (
        params.total_inertia
    )
    c3, c2, c1, c0 = inverse_coefficients(theta, params)
    np.testing.assert_allclose(c3 * jerk + c2 * domega + c1 * omega + c0, voltages, rtol=1e-12, atol=1e-11)


# --------------------------------------------------------------------------------------------------
# Linearization, poles and sampling zeros


def test_poles_reading_notes():
    p = poles(ArmParams(mass=2.0))
    np.testing.assert_allclose(p, [-0.96, -0.12 - 2.86j, -0.12 + 2.86j], atol=0.01)


@pytest.mark.parametrize("theta0", [0.0, 0.6, -1.0])
@pytest.mark.parametrize("mass", MASSES)
def test_poles_are_roots_of_linearized_equation_one(mass, theta0):
    """Oracle: C3 s^3 + C2 s^2 + C1 s + dC0/dtheta = 0, from equation (1) linearized at rest."""
    params = ArmParams(mass=mass)
    c3, c2, c1, _ = inverse_coefficients(theta0, params)
    dc0 = params.resistance * params.mass * params.gravity * params.length * math.cos(theta0)
    dc0 /= params.torque_constant
    roots = np.sort_complex(np.roots([c3, c2, c1, dc0]))
    np.testing.assert_allclose(np.sort_complex(poles(params, theta0)), roots, rtol=1e-10)


@pytest.mark.parametrize("theta0", [0.0, 0.7, -1.2])
@pytest.mark.parametrize("mass", [1.0, 4.0])
def test_linearize_matches_finite_difference_jacobian(mass, theta0):
    params = ArmParams(mass=mass, friction=0.3, back_emf=0.8)
    a, b, c = linearize(params, theta0)
    x0 = equilibrium_state(theta0, params)
    v0 = equilibrium_voltage(theta0, params)
    eps = 1e-6
    jacobian = np.column_stack(
        [
            (derivative(x0 + eps * e, v0, params) - derivative(x0 - eps * e, v0, params)) / (2 * eps)
            for e in np.eye(3)
        ]
    )
    np.testing.assert_allclose(a, jacobian, rtol=1e-8, atol=1e-8)
    column = (derivative(x0, v0 + eps, params) - derivative(x0, v0 - eps, params)) / (2 * eps)
    np.testing.assert_allclose(b[:, 0], column, atol=1e-8)
    np.testing.assert_array_equal(c, [[1.0, 0.0, 0.0]])


@pytest.mark.parametrize("dt", [0.01, 0.3])
def test_discretize_matches_cont2discrete(dt):
    a, b, c = linearize(ArmParams(), 0.4)
    ad, bd, cd = discretize(a, b, c, dt)
    expected = scipy.signal.cont2discrete((a, b, c, np.zeros((1, 1))), dt, method="zoh")
    np.testing.assert_allclose(ad, expected[0], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(bd, expected[1], rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(cd, c)


def test_linear_discrete_model_predicts_small_nonlinear_motion():
    """Oracle: the nonlinear simulation about an equilibrium. The linear model is its exact first-order
    term, so the mismatch must shrink with the square of the perturbation."""
    params, theta0, dt = ArmParams(mass=3.0), 0.5, 0.05
    ad, bd, cd = discretize(*linearize(params, theta0), dt)
    x0 = equilibrium_state(theta0, params)
    square_wave = np.sign(np.sin(0.8 * dt * np.arange(200)))
    mismatch = []
    for amplitude in (1e-2, 1e-3):
        dv = amplitude * square_wave
        states = simulate(params, dt, equilibrium_voltage(theta0, params) + dv, state0=x0)
        dx = np.zeros(3)
        linear = [0.0]
        for u in dv:
            dx = ad @ dx + bd[:, 0] * u
            linear.append((cd @ dx)[0])
        deviation = states[:, 0] - theta0
        mismatch.append(np.abs(deviation - linear).max() / np.abs(deviation).max())
    assert mismatch[1] < 1e-4
    assert 9.0 < mismatch[0] / mismatch[1] < 11.0  # relative mismatch linear in amplitude


def rosenbrock_zeros(ad, bd, cd):
    """Oracle: finite invariant zeros of (Ad, Bd, Cd) from the generalized eigenvalues of the pencil."""
    n = ad.shape[0]
    system = np.block([[ad, bd], [cd, np.zeros((1, 1))]])
    pencil = np.zeros((n + 1, n + 1))
    pencil[:n, :n] = np.eye(n)
    values = scipy.linalg.eigvals(system, pencil)
    return np.sort_complex(values[np.isfinite(values)])


@pytest.mark.parametrize("theta0", [-1.0, 0.0, 1.0])
@pytest.mark.parametrize("mass", MASSES)
@pytest.mark.parametrize("dt", [0.01, 0.05, 0.1, 0.3])
def test_sampling_zero_outside_unit_circle(dt, mass, theta0):
    params = ArmParams(mass=mass)
    zeros = sampling_zeros(params, dt, theta0)
    assert zeros.shape == (2,)
    np.testing.assert_allclose(
        zeros, rosenbrock_zeros(*discretize(*linearize(params, theta0), dt)), rtol=1e-6
    )
    outer = zeros[0]
    assert outer.imag == 0.0
    assert abs(outer) > 1.0  # an exact discrete inverse is unstable
    assert -3.74 < outer.real < -3.2  # "near -3.7" (it drifts to about -3.26 at dt = 0.3 s)


def test_sampling_zeros_tend_to_the_third_order_limit():
    """For relative degree 3 and dt -> 0 the ZOH sampling zeros tend to -2 -/+ sqrt(3)."""
    zeros = sampling_zeros(ArmParams(), 0.001)
    np.testing.assert_allclose(zeros, [-2 - math.sqrt(3), -2 + math.sqrt(3)], rtol=1e-3)


# --------------------------------------------------------------------------------------------------
# Vectorization and the fast scalar path


def test_derivative_broadcasts():
    rng = np.random.default_rng(4)
    params = ArmParams()
    states = random_states(rng, 4)
    voltages = rng.uniform(-20, 20, (2, 1))
    out = derivative(states, voltages, params)
    assert out.shape == (2, 4, 3)
    for i in range(2):
        for j in range(4):
            np.testing.assert_array_equal(out[i, j], derivative(states[j], voltages[i, 0], params))
    assert derivative(np.zeros(3), 0.0, params).shape == (3,)


def test_batched_step_equals_row_by_row():
    rng = np.random.default_rng(5)
    params = ArmParams(mass=3.0)
    states = random_states(rng, 12).reshape(3, 4, 3)
    voltages = rng.uniform(-20.0, 20.0, (3, 4))
    batched = step(states, voltages, params, 0.05)
    rows = np.array([[step(states[i, j], voltages[i, j], params, 0.05) for j in range(4)] for i in range(3)])
    assert np.array_equal(batched, rows)
    scalar_voltage = step(states, 7.0, params, 0.05)
    assert np.array_equal(scalar_voltage[1, 2], step(states[1, 2], 7.0, params, 0.05))


def test_batched_simulate_equals_columns():
    rng = np.random.default_rng(6)
    params = ArmParams()
    voltages = rng.uniform(-15.0, 15.0, (30, 2))
    state0 = random_states(rng, 2)
    batched = simulate(params, 0.05, voltages, state0=state0)
    assert batched.shape == (31, 2, 3)
    for j in range(2):
        assert np.array_equal(batched[:, j], simulate(params, 0.05, voltages[:, j], state0=state0[j]))


def test_simulate_equals_repeated_step():
    rng = np.random.default_rng(7)
    params = ArmParams(mass=4.0)
    voltages = rng.uniform(-20.0, 20.0, 25)
    states = simulate(params, 0.1, voltages, substeps=3)
    x = np.zeros(3)
    for k, v in enumerate(voltages):
        x = step(x, v, params, 0.1, substeps=3)
        assert np.array_equal(states[k + 1], x)


@pytest.mark.parametrize("substeps", [1, DEFAULT_SUBSTEPS])
def test_scalar_fast_path_equals_vectorized_step(substeps):
    rng = np.random.default_rng(8)
    params = ArmParams(mass=1.5, friction=0.3)
    arm = SingleLinkArm(params, 0.07, substeps=substeps, angle_bound=np.inf)
    states = random_states(rng, 300)
    voltages = rng.uniform(-30.0, 30.0, 300)
    fast = np.empty_like(states)
    for k in range(300):
        arm.reset(states[k])
        angle = arm.step(voltages[k])
        fast[k] = arm.state
        assert angle == fast[k, 0]
    np.testing.assert_allclose(fast, step(states, voltages, params, 0.07, substeps), rtol=1e-14, atol=1e-14)


def test_arm_trajectory_equals_simulate():
    rng = np.random.default_rng(9)
    voltages = piecewise_constant_profile(rng, 0.05, duration=10.0)
    arm = SingleLinkArm(ArmParams(mass=1.0), 0.05)  # spins over the top: a sensitive trajectory
    angles = [arm.step(v) for v in voltages]
    expected = simulate(ArmParams(mass=1.0), 0.05, voltages)
    np.testing.assert_allclose(angles, expected[1:, 0], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(arm.state, expected[-1], rtol=1e-12, atol=1e-12)
    assert arm.sample == len(voltages)
    assert arm.time == pytest.approx(0.05 * len(voltages))


# --------------------------------------------------------------------------------------------------
# Energy


def energy(states, params):
    theta, omega, current = np.moveaxis(states, -1, 0)
    mgd = params.mass * params.gravity * params.length
    return (
        0.5 * params.total_inertia * omega**2
        + mgd * (1.0 - np.cos(theta))
        + 0.5 * params.inductance * current**2
    )


@pytest.mark.parametrize(
    "params",
    [ArmParams(), ArmParams(mass=3.3, length=0.6, inertia=0.2, friction=0.9, resistance=2.5,
                            inductance=0.3, back_emf=0.7, torque_constant=0.7, gravity=3.7)],
)  # fmt: skip
def test_energy_rate_is_minus_dissipation(params):
    rng = np.random.default_rng(10)
    states = random_states(rng, 500)
    theta, omega, current = states.T
    _, domega, dcurrent = derivative(states, 0.0, params).T
    mgd = params.mass * params.gravity * params.length
    terms = np.array(
        [
            params.total_inertia * omega * domega,
            mgd * np.sin(theta) * omega,
            params.inductance * current * dcurrent,
        ]
    )
    dissipation = params.resistance * current**2 + params.friction * omega**2
    scale = np.abs(terms).sum(axis=0) + dissipation
    assert np.all(np.abs(terms.sum(axis=0) + dissipation) <= 1e-12 * scale)


def test_energy_never_increases_along_a_trajectory():
    params = ArmParams()
    states = simulate(params, 0.05, np.zeros(600), state0=[2.5, 3.0, -4.0])
    e = energy(states, params)
    assert np.all(np.diff(e) <= 1e-12 * e[0])
    assert e[-1] < 1e-3 * e[0]


# --------------------------------------------------------------------------------------------------
# Parameters and validation


def test_arm_params_defaults_and_total_inertia():
    params = ArmParams()
    assert [f.name for f in fields(ArmParams)] == [
        "mass", "length", "inertia", "friction", "resistance", "inductance", "back_emf",
        "torque_constant", "gravity",
    ]  # fmt: skip
    assert (params.mass, params.length, params.inertia, params.friction) == (2.0, 1.0, 0.5, 0.5)
    assert (params.resistance, params.inductance, params.back_emf, params.torque_constant) == (1, 1, 1, 1)
    assert params.gravity == 9.81
    assert params.total_inertia == 2.5
    assert ArmParams(mass=3, length=2).total_inertia == 12.5
    with pytest.raises(FrozenInstanceError):
        params.mass = 3.0


def test_arm_params_store_floats():
    params = ArmParams(mass=3, length=np.float32(0.5), gravity=np.int64(0))
    assert all(type(getattr(params, f.name)) is float for f in fields(params))


@pytest.mark.parametrize("name", POSITIVE + NON_NEGATIVE)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, -1.0, "1.0", True, None, 1 + 2j])
def test_arm_params_reject_bad_values(name, bad):
    with pytest.raises(ValueError, match=rf"ArmParams\.{name} must be a finite number"):
        ArmParams(**{name: bad})


@pytest.mark.parametrize("name", POSITIVE)
def test_arm_params_reject_zero_where_positive(name):
    with pytest.raises(ValueError, match=rf"ArmParams\.{name} must be a finite number > 0, got 0"):
        ArmParams(**{name: 0.0})


@pytest.mark.parametrize("name", NON_NEGATIVE)
def test_arm_params_allow_zero_where_non_negative(name):
    assert getattr(ArmParams(**{name: 0}), name) == 0.0


def test_arm_params_message_example():
    with pytest.raises(ValueError, match=r"^ArmParams\.mass must be a finite number > 0, got nan$"):
        ArmParams(mass=math.nan)


def test_from_mapping():
    assert ArmParams.from_mapping({"mass": 3.0, "gravity": 0}) == ArmParams(mass=3.0, gravity=0.0)
    assert ArmParams.from_mapping({}) == ArmParams()
    with pytest.raises(ValueError, match=r"unknown ArmParams field 'mas'; allowed fields: mass, length, "):
        ArmParams.from_mapping({"mas": 3.0})
    with pytest.raises(ValueError, match=r"ArmParams\.inertia"):
        ArmParams.from_mapping({"inertia": -1})
    with pytest.raises(TypeError, match="mapping"):
        ArmParams.from_mapping([("mass", 3.0)])


@pytest.mark.parametrize("bad", [0.0, -0.05, math.nan, math.inf, "0.05", True])
def test_dt_rejected(bad):
    with pytest.raises(ValueError, match="dt must be a finite number > 0"):
        step(np.zeros(3), 0.0, ArmParams(), bad)
    with pytest.raises(ValueError, match="dt must be a finite number > 0"):
        simulate(ArmParams(), bad, np.zeros(3))
    with pytest.raises(ValueError, match="dt must be a finite number > 0"):
        SingleLinkArm(dt=bad)


@pytest.mark.parametrize("bad", [0, -1, 2.0, True, "4"])
def test_substeps_rejected(bad):
    with pytest.raises(ValueError, match="substeps must be an integer >= 1"):
        step(np.zeros(3), 0.0, ArmParams(), 0.05, substeps=bad)
    with pytest.raises(ValueError, match="substeps must be an integer >= 1"):
        SingleLinkArm(substeps=bad)


def test_pure_functions_reject_bad_input():
    with pytest.raises(ValueError, match=r"state must have shape \(\.\.\., 3\)"):
        derivative(np.zeros(2), 0.0, ArmParams())
    with pytest.raises(ValueError, match=r"state0 must have shape"):
        simulate(ArmParams(), 0.05, np.zeros(3), state0=np.zeros(4))
    with pytest.raises(ValueError, match="voltages must be finite"):
        simulate(ArmParams(), 0.05, [1.0, math.nan])
    with pytest.raises(TypeError, match="params must be an ArmParams"):
        step(np.zeros(3), 0.0, {"mass": 2.0}, 0.05)
    with pytest.raises(ValueError, match="theta0 must be a finite number"):
        linearize(ArmParams(), math.nan)


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, "inf"])
def test_angle_bound_rejected(bad):
    with pytest.raises(ValueError, match="angle_bound must be a number > 0"):
        SingleLinkArm(angle_bound=bad)


@pytest.mark.parametrize("bad", [0.0, -5.0, math.nan, "10"])
def test_voltage_limit_rejected(bad):
    with pytest.raises(ValueError, match="voltage_limit must be a number > 0"):
        SingleLinkArm(voltage_limit=bad)


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        ([0.0, math.nan, 0.0], "state must be finite"),
        ([math.inf, 0.0, 0.0], "state must be finite"),
        (np.zeros(2), r"state must have shape \(3,\)"),
        (np.zeros((1, 3)), r"state must have shape \(3,\)"),
        ([20.0, 0.0, 0.0], "exceeds angle_bound"),
    ],
)
def test_reset_rejects_bad_state(bad, match):
    arm = SingleLinkArm(angle_bound=10.0)
    with pytest.raises(ValueError, match=match):
        arm.reset(bad)
    with pytest.raises(ValueError, match=match):
        SingleLinkArm(angle_bound=10.0, state=bad)


def test_reset_and_state_copy():
    arm = SingleLinkArm(state=[0.1, 0.2, 0.3])
    np.testing.assert_array_equal(arm.state, [0.1, 0.2, 0.3])
    arm.state[0] = 5.0  # a copy: the arm is unchanged
    assert arm.state[0] == 0.1
    arm.step(3.0)
    arm.reset()
    np.testing.assert_array_equal(arm.state, np.zeros(3))
    assert (arm.sample, arm.time, arm.saturated_samples, arm.last_saturated) == (0, 0.0, 0, False)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, np.float64("nan"), "1.0", None, np.ones(2)])
def test_arm_step_rejects_non_finite_voltage(bad):
    arm = SingleLinkArm()
    with pytest.raises(ValueError, match="voltage must be a finite real number"):
        arm.step(bad)
    assert arm.sample == 0


def test_arm_step_accepts_numpy_scalars():
    a, b, c = SingleLinkArm(), SingleLinkArm(), SingleLinkArm()
    assert a.step(np.float64(2.0)) == b.step(np.array(2.0)) == c.step(2)


def test_divergence_guard_on_angle_bound():
    arm = SingleLinkArm(dt=0.05, angle_bound=0.5)
    angles = []
    with pytest.raises(PlantDivergenceError, match=r"plant diverged at sample \d+: \|theta\|") as info:
        for _ in range(1000):
            angles.append(arm.step(40.0))
    error = info.value
    assert isinstance(error, RuntimeError)
    assert error.sample == arm.sample == len(angles)
    assert f"sample {error.sample}:" in str(error)
    assert "exceeds angle_bound" in error.reason
    assert error.state.shape == (3,) and abs(error.state[0]) > 0.5
    # the arm kept its last good state; the offending one is what step() would have produced
    assert arm.state[0] == angles[-1] and abs(angles[-1]) <= 0.5
    np.testing.assert_allclose(error.state, step(arm.state, 40.0, arm.params, 0.05), rtol=1e-14)


def test_divergence_guard_on_non_finite_state():
    arm = SingleLinkArm(angle_bound=math.inf)
    arm.step(1.0)
    good = arm.state
    with pytest.raises(PlantDivergenceError, match="plant diverged at sample 1: non-finite state") as info:
        arm.step(1e308)
    assert info.value.sample == 1
    assert not np.all(np.isfinite(info.value.state))
    np.testing.assert_array_equal(arm.state, good)
    assert arm.sample == 1


def test_saturation_clips_and_counts():
    arm = SingleLinkArm(voltage_limit=5.0)
    reference = SingleLinkArm()
    for command, applied, saturated in [(12.0, 5.0, True), (-7.0, -5.0, True), (3.0, 3.0, False)]:
        angle = arm.step(command)
        assert angle == reference.step(applied)
        assert arm.last_voltage == applied
        assert arm.last_saturated is saturated
    assert arm.saturated_samples == 2
    np.testing.assert_array_equal(arm.state, reference.state)
    assert SingleLinkArm().step(1e3) != arm.step(1e3)  # unclipped differs


def test_load_change_takes_effect_on_next_step():
    rng = np.random.default_rng(11)
    voltages = rng.uniform(-20.0, 20.0, 40)
    arm = SingleLinkArm(ArmParams(mass=2.0), 0.05)
    for v in voltages[:20]:
        arm.step(v)
    arm.params = replace(arm.params, mass=3.0)
    assert arm.params.mass == 3.0
    for v in voltages[20:]:
        arm.step(v)
    before = simulate(ArmParams(mass=2.0), 0.05, voltages[:20])
    after = simulate(ArmParams(mass=3.0), 0.05, voltages[20:], state0=before[-1])
    np.testing.assert_allclose(arm.state, after[-1], rtol=1e-14, atol=1e-14)
    unchanged = simulate(ArmParams(mass=2.0), 0.05, voltages)
    assert not np.allclose(arm.state, unchanged[-1])
    with pytest.raises(TypeError, match="params must be an ArmParams"):
        arm.params = {"mass": 3.0}
    assert arm.params.mass == 3.0
    with pytest.raises(TypeError, match="params must be an ArmParams"):
        SingleLinkArm(params={"mass": 3.0})
