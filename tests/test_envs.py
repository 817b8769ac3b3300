"""The Gymnasium environment against the plant it wraps, and the inverse policy's time indices."""

import warnings
from dataclasses import replace

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
from gymnasium.utils.env_checker import check_env  # noqa: E402

from genfuzzy.envs import ENV_ID, FuzzyInversePolicy, SingleLinkArmEnv  # noqa: E402
from genfuzzy.identification import DEFAULT_REGRESSOR, PAPER_REGRESSOR, regressor_rows  # noqa: E402
from genfuzzy.plant import ArmParams, SingleLinkArm  # noqa: E402
from genfuzzy.reference import ReferenceConfig, reference_trajectory  # noqa: E402

# check_env's advice that does not apply: volts are not normalized, and omega and the current have
# no physical bound (omega grows without one if friction and back-EMF are both zero).
_EXPECTED_WARNINGS = ("symmetric and normalized space", "is probably too low", "is probably too high")


def _check_quietly(env, also_expected=()):
    expected = _EXPECTED_WARNINGS + tuple(also_expected)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    unexpected = [str(w.message) for w in caught if not any(s in str(w.message) for s in expected)]
    assert unexpected == []


def test_check_env_direct_and_through_make():
    # Built without gymnasium.make an env has no spec, so check_env cannot try other render modes.
    _check_quietly(SingleLinkArmEnv(), ["not having a spec"])
    _check_quietly(SingleLinkArmEnv(render_mode="rgb_array", reference=None), ["not having a spec"])
    env = gym.make(ENV_ID, render_mode="rgb_array")
    assert env.spec.max_episode_steps == 4000
    _check_quietly(env.unwrapped)
    env.close()


def test_reimport_does_not_fail_and_module_syntax_registers():
    import importlib

    import genfuzzy.envs

    importlib.reload(genfuzzy.envs)
    env = gym.make("genfuzzy.envs:" + ENV_ID)
    assert isinstance(env.unwrapped, genfuzzy.envs.SingleLinkArmEnv)


def test_step_equals_plant_exactly():
    params = ArmParams(mass=2.5)
    dt = 0.05
    env = SingleLinkArmEnv(params=params, dt=dt, max_voltage=30.0)
    observation, _ = env.reset(seed=3)
    arm = SingleLinkArm(params, dt, voltage_limit=30.0)
    voltages = np.random.default_rng(0).uniform(-40.0, 40.0, 200)  # some beyond the limit
    _, yr = reference_trajectory(ReferenceConfig(), dt, 200)
    for k, v in enumerate(voltages):
        assert np.array_equal(observation, np.concatenate([arm.state, yr[k : k + 2]]))
        observation, reward, terminated, truncated, info = env.step(np.array([v]))
        theta = arm.step(v)
        assert np.array_equal(observation[:3], arm.state)
        assert reward == -((theta - yr[k + 1]) ** 2)
        assert info["voltage"] == arm.last_voltage
        assert not (terminated or truncated)


def test_action_clipping():
    env = SingleLinkArmEnv(max_voltage=10.0)
    env.reset(seed=0)
    high, _, _, _, info = env.step(np.array([1e6]))
    assert info["voltage"] == 10.0 and info["saturated"]
    env.reset(seed=0)
    limit, _, _, _, info = env.step(np.array([10.0]))
    assert not info["saturated"]
    assert np.array_equal(high, limit)
    env.reset(seed=0)
    low, _, _, _, info = env.step(np.array([-55.0]))
    assert info["voltage"] == -10.0
    with pytest.raises(ValueError, match="one voltage"):
        env.step(np.array([1.0, 2.0]))


def test_load_change_takes_effect_at_its_sample():
    dt = 0.05
    env = SingleLinkArmEnv(dt=dt, load_changes=((1.0, {"mass": 3.5}), (0.5, {"friction": 0.8})))
    env.reset(seed=0)
    arm = SingleLinkArm(ArmParams(), dt, voltage_limit=50.0)
    for k in range(40):
        if k == 10:
            arm.params = replace(arm.params, friction=0.8)
        if k == 20:
            arm.params = replace(arm.params, mass=3.5)
        observation, _, _, _, info = env.step(np.array([15.0]))
        arm.step(15.0)
        assert np.array_equal(observation[:3], arm.state)
        assert info["mass"] == (3.5 if k >= 20 else 2.0)
    assert env.params == ArmParams(mass=3.5, friction=0.8)
    # the next episode starts from the constructor's parameters again
    env.reset()
    assert env.params == ArmParams()


def test_reset_options():
    env = SingleLinkArmEnv()
    observation, _ = env.reset(options={"params": {"mass": 4.0}, "state": [0.3, 0.0, 0.0]})
    assert env.params.mass == 4.0 and observation[0] == 0.3
    env.reset(options={"load_changes": [(0.0, {"mass": 1.0})]})
    env.step(np.array([0.0]))
    assert env.params.mass == 1.0
    with pytest.raises(ValueError, match="unknown ArmParams field 'mas'"):
        env.reset(options={"params": {"mas": 4.0}})
    with pytest.raises(ValueError, match="unknown reset option 'randomise'"):
        env.reset(options={"randomise": True})
    with pytest.raises(ValueError, match="mass must be a finite number > 0"):
        SingleLinkArmEnv(load_changes=((1.0, {"mass": -1.0}),))
    with pytest.raises(ValueError, match="max_voltage must be"):
        SingleLinkArmEnv(max_voltage=0.0)


def test_default_start_is_rest_and_randomize_is_seeded():
    observation, _ = SingleLinkArmEnv().reset(seed=1)
    assert np.array_equal(observation[:3], np.zeros(3))

    def episode(seed):
        env = SingleLinkArmEnv()
        observation, _ = env.reset(seed=seed, options={"randomize": True})
        env.action_space.seed(seed)
        out = [observation]
        for _ in range(30):
            out.append(env.step(env.action_space.sample())[0])
        return np.array(out)

    first, second, other = episode(7), episode(7), episode(8)
    assert np.array_equal(first, second)
    assert not np.array_equal(first[0], other[0])
    assert np.all(np.abs(first[0, :3]) <= 0.05) and np.any(first[0, :3] != 0)


def test_divergence_terminates():
    env = SingleLinkArmEnv(params=ArmParams(gravity=0.0), max_voltage=50.0, angle_bound=2.0)
    env.reset(seed=0)
    for _ in range(200):
        observation, reward, terminated, truncated, info = env.step(np.array([50.0]))
        if terminated:
            break
    assert terminated and not truncated
    assert "exceeds angle_bound" in info["diverged"]
    assert abs(observation[0]) <= 2.0 and np.isfinite(reward)


def test_truncation_by_time_limit_and_long_reference():
    env = gym.make(ENV_ID, max_episode_steps=5000)  # beyond the precomputed reference horizon
    env.reset(seed=0)
    _, yr = reference_trajectory(ReferenceConfig(), 0.05, 5000)
    for _ in range(5000):
        observation, _, terminated, truncated, _ = env.step(np.zeros(1))
        assert not terminated
    assert truncated
    assert np.array_equal(observation[3:], yr[5000:5002])


def test_render_rgb_array():
    env = SingleLinkArmEnv(render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    for _ in range(20):
        env.step(np.array([30.0]))
    second = env.render()
    assert first.dtype == np.uint8 and first.ndim == 3 and first.shape[2] == 3
    assert first.shape == second.shape and not np.array_equal(first, second)
    env.close()


class _LinearInverse:
    """A stand-in inverse model: any callable on regressor rows will do for the time indices."""

    def __init__(self, weights):
        self.weights = np.asarray(weights, dtype=float)

    def __call__(self, rows):
        return rows @ self.weights


def test_policy_rows_match_regressor_rows_on_whole_histories():
    spec, dt, n = PAPER_REGRESSOR, 0.05, 120
    model = _LinearInverse([40.0, -30.0, 5.0, 2.0, 0.3, -0.2])
    env = SingleLinkArmEnv(dt=dt, max_voltage=15.0)
    policy = FuzzyInversePolicy(model, spec, dt, voltage_limit=15.0)
    for _ in range(2):  # a second episode checks that reset clears the history
        observation, _ = env.reset(seed=0)
        policy.reset()
        applied = []
        for _ in range(n):
            action = policy(observation)
            observation, _, _, _, info = env.step(action)
            assert info["voltage"] == action[0]
            applied.append(action[0])
    # The oracle: rows from the whole padded histories, as genfuzzy.loop builds them.
    pad = spec.max_lag + 2
    _, yr = reference_trajectory(ReferenceConfig(), dt, n)
    yr_h = np.concatenate([np.zeros(pad), yr])
    u_h = np.concatenate([np.zeros(pad), applied, [0.0]])
    expected = np.clip(model(regressor_rows(yr_h, u_h, pad + np.arange(n) + 1, spec, dt)), -15.0, 15.0)
    np.testing.assert_allclose(applied, expected, rtol=0, atol=1e-12)
    assert np.any(np.abs(expected) == 15.0) and np.any(np.abs(expected) < 15.0)


def test_policy_with_a_fuzzy_system_equals_the_sample_loop():
    """The frozen-identifier controller of genfuzzy.loop.run_online, written out, is the oracle."""
    from genfuzzy.fuzzy import FuzzySystem
    from genfuzzy.identification import fit_scaling

    spec, dt, n = DEFAULT_REGRESSOR, 0.05, 200
    pad = spec.max_lag + 2
    _, yr = reference_trajectory(ReferenceConfig(), dt, n + spec.lead)  # yr(0) .. yr(n + lead + 1)
    yr_h = np.concatenate([np.zeros(pad), yr])
    queries = pad + np.arange(n) + spec.lead  # the controller reads the reference lead samples ahead
    scaling = fit_scaling(regressor_rows(yr_h, np.zeros_like(yr_h), queries, spec, dt))
    rng = np.random.default_rng(5)
    system = FuzzySystem(
        centers=rng.uniform(0.0, 1.0, (12, spec.n_inputs)),
        widths=np.full((12, spec.n_inputs), 0.8),
        outputs=rng.normal(0.0, 15.0, 12),
        input_offset=scaling.offset,
        input_scale=scaling.scale,
    )
    arm = SingleLinkArm(ArmParams(), dt, voltage_limit=50.0)
    u_h = np.zeros(pad + n + 1)
    thetas = [arm.state[0]]
    for k in range(n):
        u_h[pad + k] = system.evaluate(regressor_rows(yr_h, u_h, pad + k + spec.lead, spec, dt)[None, :])[0]
        thetas.append(arm.step(u_h[pad + k]))
        u_h[pad + k] = arm.last_voltage

    env = SingleLinkArmEnv(dt=dt, max_voltage=50.0, preview=spec.lead)
    policy = FuzzyInversePolicy(system, spec, dt, voltage_limit=50.0)
    observation, _ = env.reset(seed=0)
    policy.reset()
    voltages, env_thetas = [], [observation[0]]
    for _ in range(n):
        action = policy(observation)
        observation, *_ = env.step(action)
        voltages.append(action[0])
        env_thetas.append(observation[0])
    assert np.array_equal(voltages, u_h[pad : pad + n])
    assert np.array_equal(env_thetas, thetas)
    assert np.ptp(voltages) > 1.0


def test_policy_validates():
    with pytest.raises(ValueError, match="regressor_spec must be a RegressorSpec"):
        FuzzyInversePolicy(np.sum, (0, 1), 0.05)
    policy = FuzzyInversePolicy(lambda rows: rows.sum(axis=1), PAPER_REGRESSOR, 0.05)
    with pytest.raises(ValueError, match=r"observation must have shape \(5,\)"):
        policy(np.zeros(3))
    policy = FuzzyInversePolicy(lambda rows: rows.sum(axis=1), DEFAULT_REGRESSOR, 0.05)
    with pytest.raises(ValueError, match=r"observation must have shape \(7,\)"):
        policy(np.zeros((1, 7)))


class _KeepModel:
    """Observer of run_online: the controller's model after the warm start (frozen afterwards)."""

    def on_warm_start(self, system, info):
        self.system = system

    def on_sample(self, k, t, system, xn):
        assert system is self.system


@pytest.mark.parametrize("lead", [3, 1])
def test_policy_voltage_equals_the_online_loops_controller(tmp_path, lead):
    """Same model, same reference: the policy's action is run_online's own voltage command."""
    from genfuzzy.control import CatchConfig
    from genfuzzy.fuzzy import LinearFuzzySystem, load_system
    from genfuzzy.identification import ExcitationConfig, IdentifierConfig
    from genfuzzy.loop import LoopConfig, run_online
    from genfuzzy.reference import ReferenceConfig

    spec = replace(DEFAULT_REGRESSOR, lead=lead)
    config = LoopConfig(
        duration=12.0,
        reference=ReferenceConfig(period=6.0),  # two periods
        identifier=IdentifierConfig(n_rules=6, regressor=spec),
        generations_per_sample=0,  # frozen identifier: the warm start's model throughout
        warm_generations=4,
        excitation=ExcitationConfig(duration=15.0),
        catch=CatchConfig(speed=0.0),  # the loop's corrections beyond the inverse model: off
        voltage_limit=50.0,
    )
    keep = _KeepModel()
    result = run_online(config, 3, observer=keep)
    assert result.status == "complete"
    path = tmp_path / "inverse.json"
    keep.system.save(path)
    system = load_system(path)
    assert type(system) is LinearFuzzySystem

    env = SingleLinkArmEnv(dt=config.dt, max_voltage=50.0, reference=config.reference, preview=lead)
    policy = FuzzyInversePolicy(system, spec, config.dt, voltage_limit=50.0)
    observation, _ = env.reset(seed=0)
    policy.reset()
    actions, thetas = [], [observation[0]]
    for _ in range(config.n_samples):
        action = policy(observation)
        observation, *_ = env.step(action)
        actions.append(action[0])
        thetas.append(observation[0])
    assert np.max(np.abs(result.u_command)) < 50.0  # no clipping: the command is the action
    assert np.ptp(result.u_command) > 5.0
    assert np.array_equal(actions, result.u_command)
    assert np.array_equal(thetas[:-1], result.theta)


def test_observation_carries_the_reference_preview():
    dt, n = 0.05, 30
    _, yr = reference_trajectory(ReferenceConfig(), dt, n + 3)
    env = SingleLinkArmEnv(dt=dt, preview=3)
    assert env.observation_space.shape == (7,)
    _check_quietly(env, ["not having a spec"])
    observation, _ = env.reset(seed=0)
    for k in range(n):
        assert np.array_equal(observation[3:], yr[k : k + 4])  # yr(k) .. yr(k + 3)
        observation, reward, *_ = env.step(np.array([5.0]))
        assert reward == -((observation[0] - yr[k + 1]) ** 2)
    for preview in (0, 11, 2.0, True):
        with pytest.raises(ValueError, match=r"preview must be an integer in \[1, 10\]"):
            SingleLinkArmEnv(preview=preview)


def test_policy_refuses_an_observation_without_its_preview():
    policy = FuzzyInversePolicy(lambda rows: rows.sum(axis=1), DEFAULT_REGRESSOR, 0.05)
    assert DEFAULT_REGRESSOR.lead == 3 and policy.preview == 3
    observation, _ = SingleLinkArmEnv().reset(seed=0)  # preview 1: yr(k), yr(k + 1)
    with pytest.raises(ValueError, match=r"shape \(7,\) or longer.*lead 3.*preview=3"):
        policy(observation)
    # a longer preview than the lead is served: the policy reads what it needs
    long_env = SingleLinkArmEnv(preview=5)
    lead_env = SingleLinkArmEnv(preview=3)
    a, b = long_env.reset(seed=0)[0], lead_env.reset(seed=0)[0]
    twin = FuzzyInversePolicy(lambda rows: rows.sum(axis=1), DEFAULT_REGRESSOR, 0.05)
    for _ in range(20):
        u, v = policy(a), twin(b)
        assert np.array_equal(u, v)
        a, b = long_env.step(u)[0], lead_env.step(v)[0]
