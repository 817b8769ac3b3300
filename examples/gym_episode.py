"""One Gymnasium episode of the arm under the genetic-fuzzy inverse controller.

Identifies an inverse model offline on open-loop excitation data with the default regressor (the
warm start of :func:`genfuzzy.loop.run_online`, without the online learning), or loads a saved one,
and runs ``genfuzzy/SingleLinkArm-v0`` with it as the policy, printing the tracking RMSE. The
regressor's lead (3) is the reference preview the policy needs in its observation::

    python examples/gym_episode.py                     # ~60 generations, then a 100 s episode
    python examples/gym_episode.py --generations 200 --save inverse.json
    python examples/gym_episode.py --system inverse.json

Needs the ``gym`` extra: ``pip install "genfuzzy[gym]"``.
"""

from __future__ import annotations

import argparse
import math
import time

import gymnasium as gym
import numpy as np

import genfuzzy.envs  # noqa: F401 (registers genfuzzy/SingleLinkArm-v0)
from genfuzzy.envs import ENV_ID, FuzzyInversePolicy
from genfuzzy.fuzzy import FuzzySystem, load_system
from genfuzzy.identification import DEFAULT_REGRESSOR
from genfuzzy.loop import LoopConfig
from genfuzzy.online import reference_row_range, warm_start

DT = 0.05  # s, the environment's default
MAX_VOLTAGE = 50.0  # V, the environment's default


def train(generations: int, seed: int, episode_steps: int) -> FuzzySystem:
    """The loop's own offline warm start (:func:`genfuzzy.online.warm_start`) on the default
    excitation (120 s); the input scaling also covers the episode's queries (rows at k + lead),
    known ahead from the reference."""
    config = LoopConfig(duration=max(episode_steps * DT, 20.0), warm_generations=generations)
    spec = config.identifier.regressor  # DEFAULT_REGRESSOR: angle and its differences, lead 3
    queries = reference_row_range(config.reference, spec, DT, episode_steps)
    ident, info, _ = warm_start(config, np.random.default_rng(seed), scaling_rows=queries)
    print(f"  {info['generations']} generations: RMSE {info['rmse']:.4f} V (NRMSE {info['nrmse']:.4f})")
    return ident.best_system()


def run_episode(system: FuzzySystem, steps: int, seed: int) -> tuple[float, int, str]:
    """Tracking RMSE (rad) of one episode, the steps it lasted and how it ended."""
    policy = FuzzyInversePolicy(system, DEFAULT_REGRESSOR, DT, voltage_limit=MAX_VOLTAGE)
    env = gym.make(ENV_ID, max_episode_steps=steps, max_voltage=MAX_VOLTAGE, preview=policy.preview)
    observation, _ = env.reset(seed=seed)
    policy.reset()
    rewards = []
    terminated = truncated = False
    while not (terminated or truncated):
        observation, reward, terminated, truncated, info = env.step(policy(observation))
        rewards.append(reward)
    env.close()
    ending = f"diverged: {info['diverged']}" if terminated else "time limit"
    return math.sqrt(-np.mean(rewards)), len(rewards), ending


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--system", help="load this rule-table JSON (either order) instead of training")
    parser.add_argument("--save", help="save the trained system to this JSON file")
    parser.add_argument("--generations", type=int, default=60, help="GA generations offline")
    parser.add_argument("--steps", type=int, default=2000, help="episode length in samples of 0.05 s")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    started = time.perf_counter()
    if args.system:
        system = load_system(args.system)
        print(f"loaded {args.system}")
    else:
        print(f"identifying the inverse offline ({args.generations} generations)")
        system = train(args.generations, args.seed, args.steps)
        if args.save:
            system.save(args.save)
            print(f"saved {args.save}")
    rmse, steps, ending = run_episode(system, args.steps, args.seed)
    print(f"episode: {steps} steps ({steps * DT:.0f} s), {ending}")
    print(f"tracking RMSE {rmse:.4f} rad   ({time.perf_counter() - started:.1f} s in all)")


if __name__ == "__main__":
    main()
