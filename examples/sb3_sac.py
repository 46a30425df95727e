"""Stable-Baselines3's SAC (PyTorch), or sbx's (JAX, the same API), on `PursuitGymEnv`: the Gymnasium
wrapper is all a Gymnasium library needs.

    pip install -e ".[interop]" stable-baselines3        # or: sbx-rl
    python examples/sb3_sac.py [lib=sb3|sbx] [steps=20000] [episodes=20]

Trains car A against random B in stage I's scene (`PursuitGymEnv` with stage I's values), then plays
`episodes` evaluation episodes with the deterministic policy and with random actions, and prints A's
mean return and episode ratio P1 (33) for both. Our own trainer does the same job end to end in JAX
(`python -m jaxpursuit.train`); this is for users who bring their own library.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from jaxpursuit.config import arguments
from jaxpursuit.env import PursuitEnv
from jaxpursuit.wrappers import PursuitGymEnv


def play(env: PursuitGymEnv, act, episodes: int, seed: int = 1000) -> tuple[float, float]:
    """(mean return, P1) of `act(obs)` over `episodes` seeded episodes."""
    returns, wins = [], []
    for e in range(episodes):
        obs, _ = env.reset(seed=seed + e)
        total, advantage, done = 0.0, 0.0, False
        while not done:
            obs, reward, terminated, truncated, info = env.step(act(obs))
            total += reward
            advantage += info["I1_A"] - info["I1_B"]  # Delta I1 (30), summed as in (32)
            done = terminated or truncated
        returns.append(total)
        wins.append(advantage > 0)
    return float(np.mean(returns)), float(np.mean(wins))


USAGE = "usage: python examples/sb3_sac.py [lib=sb3|sbx] [steps=20000] [episodes=20]"


def main(argv: list[str]) -> None:
    args = arguments.parse(argv, ("lib", "steps", "episodes"), USAGE, ints=("steps", "episodes"), doc=__doc__)
    lib, steps, episodes = args.get("lib", "sb3"), int(args.get("steps", 20000)), int(args.get("episodes", 20))
    if lib == "sb3":
        from stable_baselines3 import SAC
    elif lib == "sbx":
        from sbx import SAC
    else:
        raise SystemExit(f"lib: sb3 or sbx, got {lib!r}")
    env = PursuitEnv(max_obstacles=3, n_rays=9, max_steps=500)
    params = env.make_params(b_mix=(0.0, 0.0, 1.0, 0.0), n_obstacles_min=1, n_obstacles_max=3, collision_penalty=10.0)
    gym_env = PursuitGymEnv(env, params)
    model = SAC("MlpPolicy", gym_env, learning_starts=1000, batch_size=256, seed=0, verbose=0,
                policy_kwargs={"net_arch": [256, 256]})
    start = time.perf_counter()
    model.learn(total_timesteps=steps)
    wall = time.perf_counter() - start
    trained = play(gym_env, lambda o: model.predict(o, deterministic=True)[0], episodes)
    rng = np.random.default_rng(0)
    untrained = play(gym_env, lambda o: rng.uniform(-1, 1, 2).astype(np.float32), episodes)
    print(f"{lib} SAC, {steps} env steps in {wall:.0f} s ({steps / wall:.0f} steps/s, one env, one update per step)")
    print(f"  trained: mean return {trained[0]:.1f}, P1 {trained[1]:.0%}  |  random actions: mean return "
          f"{untrained[0]:.1f}, P1 {untrained[1]:.0%}  ({episodes} episodes against random B)")


if __name__ == "__main__":
    main(sys.argv[1:])
