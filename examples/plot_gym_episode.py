"""
A Gymnasium episode with the fuzzy inverse policy
=================================================

``genfuzzy.envs`` registers the arm as the Gymnasium environment ``genfuzzy/SingleLinkArm-v0``:
observation ``[theta, omega, current, yr(k), ..., yr(k+preview)]``, action the voltage, reward
minus the squared tracking error. Each step is exactly one sample of :class:`genfuzzy.SingleLinkArm`.

An inverse model identified offline drives it as a policy
(:class:`genfuzzy.envs.FuzzyInversePolicy`, the paper's equation (12)). This example trains a
quick model on excitation data with the default regressor (rows ``y(k..k-5) -> u(k-3)``: it
reads the reference three samples ahead, so the environment is made with ``preview =
policy.preview``), then runs a 60 s episode with a load change at 30 s. The
identifier does not learn during the episode (the online loop of
:func:`genfuzzy.run_online` does), so the heavier arm is tracked less well after the change.

Needs the ``gym`` extra: ``pip install "genfuzzy[gym]"``.
"""

import gymnasium as gym
import matplotlib.pyplot as plt
import numpy as np

import genfuzzy
import genfuzzy.envs  # registers genfuzzy/SingleLinkArm-v0
from genfuzzy.envs import FuzzyInversePolicy
from genfuzzy.identification import DEFAULT_REGRESSOR, regressor_rows, regressor_targets, valid_indices
from genfuzzy.plant import simulate
from genfuzzy.reference import reference_model_output

DT = 0.05  # s, the environment's sample time
spec = DEFAULT_REGRESSOR
config = genfuzzy.IdentifierConfig(regressor=spec)

# excitation: random levels in +-18 V held 1-3 s, smoothed (the warm start's signal)
rng = np.random.default_rng(0)
levels = rng.uniform(-18.0, 18.0, size=60)
raw = np.repeat(levels, rng.integers(20, 60, size=60))[:2400]
u = reference_model_output(raw, DT, 3.0, 3)[1:]
y = simulate(genfuzzy.ArmParams(), DT, u)[:-1, 0]
k = valid_indices(y.size, spec)
model = genfuzzy.identify(regressor_rows(y, u, k, spec, DT), regressor_targets(u, k, spec), config, rng, 15)

policy = FuzzyInversePolicy(model.system, spec, DT, voltage_limit=50.0)
env = gym.make(
    "genfuzzy/SingleLinkArm-v0",
    max_episode_steps=1200,
    load_changes=[(30.0, {"mass": 3.0})],
    preview=policy.preview,
)
obs, _ = env.reset(seed=0)
policy.reset()
log, done = [], False
while not done:
    action = policy(obs)
    obs, reward, terminated, truncated, _ = env.step(action)
    log.append((obs[0], obs[3], action[0], reward))
    done = terminated or truncated
env.close()

theta, yr, voltage, reward = np.array(log).T
t = DT * np.arange(1, theta.size + 1)
print(f"{theta.size} steps, tracking RMSE {np.sqrt(-reward.mean()):.4f} rad")
fig, (ax_angle, ax_voltage) = plt.subplots(2, 1, figsize=(8, 4.5), sharex=True, layout="constrained")
ax_angle.plot(t, yr, color="0.6", lw=2, label="reference model output")
ax_angle.plot(t, theta, color="C0", lw=1, label="arm angle")
ax_angle.set(ylabel="rad", title="Gymnasium episode, 2 -> 3 kg at 30 s, no online learning")
ax_angle.legend(loc="lower left", fontsize="small")
ax_voltage.plot(t, voltage, color="C2", lw=1)
ax_voltage.set(xlabel="time (s)", ylabel="action: voltage (V)")
plt.show()
