"""How often scripted car B ends an episode by its own collision, with and without its avoidance layer.

    python -m bench.b_avoidance

Car A brakes to a stop at its start, so every episode ends by B's collision or by truncation at
max_steps = 500 (50 s). Scenes follow Table 1's obstacle ranges (stage VI's opponent is self-play in
training; here its crowded scene is driven by random B). Prints one JSON object: per scene and
b_avoid, the episodes run and the share that ended with B colliding.
"""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp

from jaxpursuit.env import PursuitEnv

SCENES = {  # name: (b_mix, obstacle count range, obstacle size range)
    "I (straight/circle)": ((0.5, 0.5, 0.0, 0.0), (1, 3), (1.0, 4.0)),
    "III (random)": ((0.0, 0.0, 1.0, 0.0), (3, 10), (3.0, 6.0)),
    "IV (random)": ((0.0, 0.0, 1.0, 0.0), (8, 15), (4.0, 8.0)),
    "VI scene (random)": ((0.0, 0.0, 1.0, 0.0), (12, 15), (6.0, 20.0)),
}


def b_collision_share(env: PursuitEnv, params, num_envs: int, n_steps: int, seed: int = 0) -> tuple[int, float]:
    vstep = jax.vmap(env.step, in_axes=(0, 0, 0, None))
    brake = jnp.tile(jnp.array([-1.0, 0.0]), (num_envs, 1))

    def body(state, key):
        _, state, _, done, info = vstep(jax.random.split(key, num_envs), state, brake, params)
        return state, (done, info["collision_B"])

    _, state = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(jax.random.key(seed), num_envs), params)
    run = jax.jit(lambda s, ks: jax.lax.scan(body, s, ks)[1])
    done, coll_b = run(state, jax.random.split(jax.random.key(seed + 1), n_steps))
    episodes = int(done.sum())
    return episodes, float(coll_b.sum()) / episodes


def main() -> dict:
    env = PursuitEnv(max_obstacles=16, max_steps=500)
    rows = []
    for name, (mix, (n_lo, n_hi), (s_lo, s_hi)) in SCENES.items():
        for b_avoid in (0.0, 1.0):
            p = env.make_params(b_mix=mix, n_obstacles_min=n_lo, n_obstacles_max=n_hi, obstacle_size_min=s_lo,
                                obstacle_size_max=s_hi, b_avoid=b_avoid)
            episodes, share = b_collision_share(env, p, num_envs=256, n_steps=1000)
            rows.append({"scene": name, "b_avoid": b_avoid, "episodes": episodes, "b_collision_share": share})
    result = {"benchmark": "b_avoidance", "results": rows}
    print(json.dumps(result, indent=1))
    return result


if __name__ == "__main__":
    main()
