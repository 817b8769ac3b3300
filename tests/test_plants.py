"""Plants other than the arm: the generic ODE plant, the library plants, a user's own plant
through run_online and `genfuzzy run`, and the python-control adapter."""

import json
import math
import os
import subprocess
import sys
import textwrap
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from genfuzzy.identification import ExcitationConfig, excitation_voltage
from genfuzzy.loop import Disturbance, LoopConfig, for_plant, run_online
from genfuzzy.plant import ArmParams, Plant, SingleLinkArm, inverse_coefficients
from genfuzzy.plants import (
    MotorParams,
    ODEPlant,
    TankParams,
    dc_motor,
    load_plant,
    tank_equilibrium,
    two_tank,
)
from genfuzzy.reference import ReferenceConfig, ReferenceStream
from genfuzzy.scenarios import load_scenario, scenario_from_mapping

# A plant written from the protocol alone, in a few lines: a first-order lag tau y' = K u - y
# integrated exactly over each sample (the module source is also written to a file for the CLI).
LAG_SOURCE = """
import math


class Lag:
    def __init__(self, dt=0.05, gain=1.0, tau=0.5):
        self.dt, self.params, self.input_limits = dt, {"gain": gain, "tau": tau}, (-5.0, 5.0)
        self.nominal = dict(self.params)
        self.reset(None)

    def reset(self, rng):
        self.params, self.output, self.last_input = dict(self.nominal), 0.0, 0.0
        return self.output

    def step(self, u):
        u = min(max(u, -5.0), 5.0)
        a = math.exp(-self.dt / self.params["tau"])
        self.output = a * self.output + (1 - a) * self.params["gain"] * u
        self.last_input = u
        return self.output

    def change(self, changes):
        if set(changes) - set(self.params):
            raise ValueError(f"unknown parameter {sorted(set(changes) - set(self.params))}")
        self.params = {**self.params, **changes}


def lag(dt=0.05, **params):
    return Lag(dt, **params)
"""
_ns: dict = {}
exec(LAG_SOURCE, _ns)  # noqa: S102 (the test's own source)
Lag = _ns["Lag"]

SHORT = dict(
    duration=12.0,
    reference=ReferenceConfig(period=4.0, amplitude=0.5),
    window=60,
    warm_generations=5,
    excitation=ExcitationConfig(duration=12.0, level=3.0),
)


def test_the_library_plants_and_the_arm_are_plants():
    assert isinstance(Lag(), Plant)
    assert isinstance(two_tank(), Plant) and isinstance(dc_motor(), Plant)
    assert isinstance(SingleLinkArm(), Plant)
    assert SingleLinkArm().reset(np.random.default_rng(0)) == 0.0


@pytest.mark.parametrize("factory,u", [(two_tank, 7.5), (dc_motor, 3.0)])
def test_rk4_sampling_matches_solve_ivp(factory, u):
    """Oracle: a tight adaptive integration of the same right-hand side, input held."""
    plant = factory()
    x0 = plant.state
    n = 40
    ys = [plant.step(u) for _ in range(n)]
    f = plant._f
    sol = solve_ivp(
        lambda t, x: f(x, u, plant.params),
        (0, n * plant.dt),
        x0,
        rtol=1e-11,
        atol=1e-13,
        t_eval=np.arange(1, n + 1) * plant.dt,
    )
    out = sol.y[1] if factory is two_tank else sol.y[0]
    np.testing.assert_allclose(ys, out, rtol=0, atol=1e-7)


def test_tank_equilibrium_holds_and_obeys_torricelli():
    p = TankParams()
    x, u = tank_equilibrium(0.4, p)
    # independent closed form: both outflows equal the pump flow k u
    q = p.pump_gain * u
    assert math.isclose(p.outlet2 * math.sqrt(2 * p.gravity * 0.4), q, rel_tol=1e-12)
    assert math.isclose(p.outlet1 * math.sqrt(2 * p.gravity * x[0]), q, rel_tol=1e-12)
    plant = two_tank(level0=0.4)
    for _ in range(200):
        y = plant.step(u)
    assert abs(y - 0.4) < 1e-9


def test_tank_levels_stay_non_negative_and_the_pump_clips():
    """A negative command pumps nothing: from 0.3 the tanks drain (the level is below 0.01 after
    169 samples, both tanks empty after 192) and stay at zero, never below, to 1000 samples."""
    plant = two_tank()
    for _ in range(1000):
        plant.step(-10.0)
    assert plant.last_input == 0.0 and np.all(plant.state >= 0) and plant.output < 0.01
    plant.step(100.0)
    assert plant.last_input == 12.0


def test_change_and_reset_restore_the_nominal_parameters():
    plant = dc_motor()
    plant.change({"coulomb": 2.0})
    assert plant.params.coulomb == 2.0
    with pytest.raises(ValueError, match="unknown setting 'change.mass'"):
        plant.change({"mass": 1.0})
    with pytest.raises(ValueError, match="plant.inertia"):
        plant.change({"inertia": -1.0})
    plant.step(1.0)
    assert plant.reset(None) == 0.0 and plant.params == MotorParams()


def test_arm_inverse_input_is_equation_1():
    arm = SingleLinkArm(ArmParams(mass=3.0))
    c3, c2, c1, c0 = inverse_coefficients(0.7, arm.params)
    assert arm.inverse_input(0.7, 0.1, -0.2, 0.3) == float(c3 * 0.3 + c2 * -0.2 + c1 * 0.1 + c0)


@pytest.mark.parametrize(
    "plant,reference,bound",
    [
        (two_tank(), ReferenceConfig(offset=0.3, amplitude=0.1, bandwidth=0.5), 1e-4),
        # an integrating plant keeps the offset of its first samples' mid-sample error
        (dc_motor(coulomb=0.0), ReferenceConfig(), 2e-3),
        (dc_motor(), ReferenceConfig(), 2e-2),  # the Coulomb term's steep tanh at each reversal
    ],
)
def test_exact_inverse_tracks_the_nominal_plant(plant, reference, bound):
    """The library plants' exact inverses, fed the reference model's exact derivatives, make the
    plant follow the model: the error is the mid-sample evaluation's, far below the reference."""
    cfg = LoopConfig(plant=plant, controller="exact", duration=40.0, reference=reference)
    res = run_online(cfg, 0)
    assert res.status == "complete"
    err = res.theta[int(20 / cfg.dt) :] - res.yr[int(20 / cfg.dt) :]
    assert np.sqrt(np.mean(err**2)) < bound


def test_reference_offset_shifts_input_and_model():
    """Oracle: the stream without an offset, plus the offset."""
    base = ReferenceConfig(shape="sine", amplitude=0.1, bandwidth=0.5)
    r0, y0 = ReferenceStream(base, 0.05).next(500)
    r1, y1 = ReferenceStream(replace(base, offset=0.3), 0.05).next(500)
    np.testing.assert_array_equal(r1, r0 + 0.3)
    np.testing.assert_array_equal(y1, y0 + 0.3)
    assert y1[0] == 0.3


def test_excitation_center_moves_the_levels():
    u = excitation_voltage(ExcitationConfig(center=6.0, level=6.0), 0.05, np.random.default_rng(1))
    assert 0.0 <= u.min() and u.max() <= 12.0 and u[-1000:].min() < 5.0 < 7.0 < u[-1000:].max()


def test_own_plant_runs_through_run_online():
    cfg = LoopConfig(plant=Lag(), disturbances=(Disturbance(6.0, {"gain": 1.5}),), **SHORT)
    res = run_online(cfg, 3)
    assert res.status == "complete" and res.n == 240
    assert np.all(np.abs(res.u) <= 5.0)
    # the loop resets the plant: the same seed gives the same run, through plant= too
    res2 = run_online(cfg, 3, plant=Lag())
    np.testing.assert_array_equal(res.theta, res2.theta)
    # the lag is not an angle: no wrapping of its output
    assert not getattr(Lag(), "wraps", False)


def test_own_plant_settings_are_checked_before_the_run():
    with pytest.raises(ValueError, match="unknown parameter"):
        LoopConfig(plant=Lag(), disturbances=(Disturbance(6.0, {"mass": 3.0}),), **SHORT)
    with pytest.raises(ValueError, match="controller = 'exact' needs a plant with an exact inverse"):
        LoopConfig(plant=Lag(), controller="exact", **SHORT)
    with pytest.raises(ValueError, match="plant's dt"):
        LoopConfig(plant=Lag(dt=0.1), **SHORT)
    with pytest.raises(ValueError, match="voltage_limit is the arm's"):
        LoopConfig(plant=Lag(), voltage_limit=3.0, **SHORT)
    with pytest.raises(ValueError, match="plant must be an ArmParams or a plant"):
        LoopConfig(plant=object())


def test_scenario_names_the_plant():
    sc = scenario_from_mapping(
        {"plant": {"model": "genfuzzy.plants:two_tank", "outlet2": 3e-5}, "reference": {"offset": 0.3}}
    )
    assert sc.loop.plant.params.outlet2 == 3e-5
    assert scenario_from_mapping({"plant": {"model": "arm", "mass": 3.0}}).loop.plant == ArmParams(mass=3.0)
    with pytest.raises(ValueError, match="plant.model must be 'arm' or 'package.module:factory'"):
        scenario_from_mapping({"plant": {"model": "tank"}})
    with pytest.raises(ValueError, match="cannot import"):
        scenario_from_mapping({"plant": {"model": "no_such_module_xyz:f"}})
    with pytest.raises(ValueError, match="refuses these parameters"):
        scenario_from_mapping({"plant": {"model": "genfuzzy.plants:two_tank", "mass": 3.0}})
    with pytest.raises(ValueError, match="plant.outlet2 must be > 0"):
        scenario_from_mapping({"plant": {"model": "genfuzzy.plants:two_tank", "outlet2": 0.0}})
    with pytest.raises(ValueError, match=r"unknown setting 'disturbance\[0\].mass'"):
        scenario_from_mapping(
            {"plant": {"model": "genfuzzy.plants:dc_motor"}, "disturbance": [{"time": 50.0, "mass": 3.0}]}
        )
    with pytest.raises(ValueError, match=r"unknown setting 'plant.model2'"):
        scenario_from_mapping({"plant": {"model2": "x"}})


def test_load_plant_refuses_what_is_not_a_plant():
    with pytest.raises(ValueError, match="must return a plant"):
        load_plant("builtins:dict", 0.05, {})


@pytest.mark.slow
def test_own_plant_runs_through_genfuzzy_run(tmp_path):
    (tmp_path / "mylag.py").write_text(LAG_SOURCE)
    scenario = tmp_path / "lag.toml"
    scenario.write_text(
        textwrap.dedent(
            """
            duration = 12.0
            [plant]
            model = "mylag:lag"
            tau = 0.4
            [reference]
            period = 4.0
            amplitude = 0.5
            [identifier]
            window = 60
            warm_generations = 5
            [excitation]
            duration = 12.0
            level = 3.0
            [[disturbance]]
            time = 6.0
            gain = 1.5
            """
        )
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])}
    out = tmp_path / "out"
    p = subprocess.run(
        [sys.executable, "-m", "genfuzzy.cli", "run", str(scenario), "--out", str(out)],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert p.returncode == 0, p.stderr
    s = json.loads((out / "summary.json").read_text())["scenarios"]["lag"]
    assert s["status"] == "complete" and s["samples"] == 240
    assert s["settings"]["plant"] == {"model": "mylag:lag", "gain": 1.0, "tau": 0.4}
    assert s["rmse_nominal"] is not None and s["rmse_nominal"] < 0.5


def _control():
    return pytest.importorskip("control")


def _lag_nlsys(ct, dt=0):
    def upd(t, x, u, params):
        if dt:
            a = math.exp(-dt / params["tau"])
            return [a * x[0] + (1 - a) * params["gain"] * u[0]]
        return [(params["gain"] * u[0] - x[0]) / params["tau"]]

    return ct.nlsys(
        upd,
        lambda t, x, u, params: [x[0]],
        inputs=1,
        outputs=1,
        states=1,
        params={"gain": 2.0, "tau": 0.5},
        dt=dt,
        name="lag",
    )


def test_plant_from_control_continuous_matches_input_output_response():
    ct = _control()
    from genfuzzy.interop import plant_from_control

    sys_ = _lag_nlsys(ct)
    plant = plant_from_control(sys_, 0.05, input_limits=(-1.0, 1.0))
    u = np.sin(np.arange(60) * 0.2) * 0.8
    ys = [plant.step(v) for v in u]
    # oracles: python-control's own simulation of each held sample, and the exact hold formula
    x, via_control = np.zeros(1), []
    for v in u:
        resp = ct.input_output_response(
            sys_, [0.0, 0.05], [v, v], X0=x, return_x=True, solve_ivp_kwargs={"rtol": 1e-11, "atol": 1e-13}
        )
        x = resp.states[:, -1]
        via_control.append(float(resp.outputs[-1]))
    a = math.exp(-0.05 / 0.5)
    exact = [0.0]
    for v in u:
        exact.append(a * exact[-1] + (1 - a) * 2.0 * v)
    np.testing.assert_allclose(ys, exact[1:], atol=1e-9)
    np.testing.assert_allclose(ys, via_control, atol=1e-8)
    plant.change({"gain": 3.0})
    assert plant.params["gain"] == 3.0 and plant.reset(None) == 0.0 and plant.params["gain"] == 2.0
    plant.step(5.0)
    assert plant.last_input == 1.0


def test_plant_from_control_discrete_and_errors():
    ct = _control()
    from genfuzzy.interop import plant_from_control

    plant = plant_from_control(_lag_nlsys(ct, dt=0.05), 0.05)
    cont = plant_from_control(_lag_nlsys(ct), 0.05)
    for v in (1.0, -0.5, 0.3):
        assert abs(plant.step(v) - cont.step(v)) < 1e-9
    with pytest.raises(ValueError, match="sys.dt equal to dt"):
        plant_from_control(_lag_nlsys(ct, dt=0.1), 0.05)
    two = ct.nlsys(lambda t, x, u, p: -x, None, inputs=2, outputs=2, states=2)
    with pytest.raises(ValueError, match="one input and one output"):
        plant_from_control(two, 0.05)


def test_plant_from_control_runs_through_run_online():
    ct = _control()
    from genfuzzy.interop import plant_from_control

    plant = plant_from_control(_lag_nlsys(ct), 0.05, input_limits=(-5.0, 5.0))
    res = run_online(LoopConfig(plant=plant, disturbances=(Disturbance(6.0, {"gain": 3.0}),), **SHORT), 0)
    assert res.status == "complete" and res.n == 240


def test_odeplant_checks_its_settings():
    with pytest.raises(ValueError, match="input_limits"):
        ODEPlant(lambda x, u, p: -x, lambda x, p: x[0], [0.0], {}, 0.05, input_limits=(1.0, 1.0))
    plant = ODEPlant(lambda x, u, p: x, lambda x, p: x[0], [1.0], {}, 0.05, output_bound=10.0)
    from genfuzzy.plant import PlantDivergenceError

    with pytest.raises(PlantDivergenceError):
        for _ in range(100):
            plant.step(0.0)


def test_for_plant_wraps_and_catches_only_what_the_plant_says():
    arm = LoopConfig()
    assert for_plant(arm) is arm
    lag = for_plant(LoopConfig(plant=Lag(), **SHORT))
    assert lag.identifier.regressor.wrap is False and lag.catch.speed == 0.0
    runaway = Lag()
    runaway.wraps, runaway.runaway_rate = True, 2.5
    cfg = for_plant(LoopConfig(plant=runaway, **SHORT))
    assert cfg.identifier.regressor.wrap is True and cfg.catch.speed == 2.5


@pytest.mark.slow
@pytest.mark.parametrize("name", ["two_tank", "dc_motor", "arm_motor"])
def test_the_example_scenario_files_run(name):
    """Each plant's scenario file, shortened (a few warm generations, two reference periods of
    10 s, the change at 10 s); the exact inverse tracks the period before it (RMS error 1e-5,
    0.005 and 0.0009 of the amplitude: two_tank, dc_motor, arm_motor; seed 0)."""
    path = Path(__file__).resolve().parents[1] / "examples" / "plants" / f"{name}.toml"
    short = ["duration=20.0", "disturbance.0.time=10.0", "reference.period=10.0"]
    short += ["identifier.warm_generations=3", "identifier.window=100", "excitation.duration=30.0"]
    sc = load_scenario(path, short)
    res = run_online(sc.loop, 0)
    assert res.status == "complete" and res.n == 400
    exact = run_online(replace(sc.loop, controller="exact"), 0)
    err = exact.theta[: int(10 / 0.05)] - exact.yr[: int(10 / 0.05)]
    assert np.sqrt(np.mean(err**2)) < 0.05 * sc.loop.reference.amplitude


def test_run_scenario_takes_a_plant():
    from genfuzzy.experiments import run_scenario

    sc = scenario_from_mapping({"duration": 12.0, "reference": {"period": 4.0, "amplitude": 0.5}})
    sc = replace(sc, loop=replace(sc.loop, window=60, warm_generations=5, excitation=SHORT["excitation"]))
    result, summary = run_scenario(sc, plant=Lag(tau=0.3), figures=False)
    assert result.status == "complete" and summary["settings"]["plant"] == {
        "model": "Lag",
        "gain": 1.0,
        "tau": 0.3,
    }
    assert (
        summary["settings"]["catch"]["speed"] == 0.0
    )  # the loop's own view of a plant without a runaway rate


def test_library_plants_pickle_for_worker_processes():
    import pickle

    for plant in (two_tank(), dc_motor()):
        copy_ = pickle.loads(pickle.dumps(plant))
        assert copy_.step(5.0) == plant.step(5.0) and callable(copy_.inverse_input)
    assert not hasattr(ODEPlant(lambda x, u, p: -x, lambda x, p: x[0], [0.0], {}, 0.05), "inverse_input")
