"""Evaluation: the paper's performance indexes (30)-(33) over fixed-seed episodes, and its CLI.

`make_evaluator(env, act, episodes)` builds a pure function that plays `episodes` envs in parallel
for one episode each (no auto-reset) with a deterministic policy and returns per-episode counts;
`summarise` turns them into the `eval` record:

- A.time_ratio = p1 and B.time_ratio = p3, eq (31): the share of an episode's steps with
  Delta I1 = I1_A - I1_B > 0 (resp. < 0), averaged over episodes; ties.time_ratio = p2. M is the
  number of steps the episode lasted (M = max_steps unless a collision ended it).
- A.episode_ratio = P1, B.episode_ratio = P3, ties.episode_ratio = P2, eq (33): the share of
  episodes whose cumulative advantage (32) is > 0 (< 0, = 0).
- collision_rate: the share of episodes that ended with that car hitting an obstacle or a wall.
- A.mean_return: the mean undiscounted return of A, eq (25).

    python -m jaxpursuit.evaluate run=runs/<name> episodes=100 [checkpoint=<step>] [seed=<n>]
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxpursuit.env import PursuitEnv
from jaxpursuit.env.params import EnvParams

# act(actor_params, obs) -> action in [-1, 1]^2, e.g. SAC.deterministic_action (tanh of the mean).
Act = Callable[[Any, jax.Array], jax.Array]


def make_evaluator(env: PursuitEnv, act: Act, episodes: int) -> Callable[[Any, EnvParams, jax.Array], dict]:
    """A pure `evaluate(actor_params, env_params, key) -> per-episode arrays`; jit it."""
    vreset = jax.vmap(env.reset, in_axes=(0, None))
    vstep = jax.vmap(env.step_env, in_axes=(0, 0, 0, None))

    def evaluate(actor_params: Any, env_params: EnvParams, key: jax.Array) -> dict:
        keys = jax.random.split(key, episodes)
        obs, state = vreset(keys, env_params)
        zeros_i = jnp.zeros(episodes, jnp.int32)
        zeros_b = jnp.zeros(episodes, bool)
        init = (obs, state, jnp.ones(episodes, bool), {
            "steps": zeros_i, "m1": zeros_i, "m2": zeros_i, "m3": zeros_i, "advantage": jnp.zeros(episodes),
            "return": jnp.zeros(episodes), "collision_A": zeros_b, "collision_B": zeros_b})

        def step(carry, _):
            obs, state, alive, acc = carry
            obs, state, reward, done, info = vstep(keys, state, act(actor_params, obs), env_params)
            delta = info["I1_A"] - info["I1_B"]
            live = alive.astype(jnp.int32)
            acc = {
                "steps": acc["steps"] + live,
                "m1": acc["m1"] + live * (delta > 0), "m2": acc["m2"] + live * (delta == 0),
                "m3": acc["m3"] + live * (delta < 0),
                "advantage": acc["advantage"] + jnp.where(alive, delta, 0.0),
                "return": acc["return"] + jnp.where(alive, reward, 0.0),
                "collision_A": acc["collision_A"] | (alive & info["collision_A"]),
                "collision_B": acc["collision_B"] | (alive & info["collision_B"]),
            }
            return (obs, state, alive & ~done, acc), None

        (_, _, _, acc), _ = jax.lax.scan(step, init, None, length=env.max_steps)
        return acc

    return evaluate


def summarise(per_episode: dict) -> dict:
    """The `eval` record of eqs (31) and (33) from `make_evaluator`'s per-episode arrays (host side)."""
    e = {k: np.asarray(v) for k, v in jax.device_get(per_episode).items()}
    steps = np.maximum(e["steps"], 1)
    adv = e["advantage"]

    def f(x):
        return float(np.mean(x))

    return {
        "episodes": int(len(steps)),
        "A": {"time_ratio": f(e["m1"] / steps), "episode_ratio": f(adv > 0), "collision_rate": f(e["collision_A"]),
              "mean_return": f(e["return"])},
        "B": {"time_ratio": f(e["m3"] / steps), "episode_ratio": f(adv < 0), "collision_rate": f(e["collision_B"])},
        "ties": {"time_ratio": f(e["m2"] / steps), "episode_ratio": f(adv == 0)},
        "mean_length": f(e["steps"]),
    }


def format_record(record: dict) -> str:
    a, b, t = record["A"], record["B"], record["ties"]
    return (f"{record['episodes']} episodes: A return {a['mean_return']:.1f}, time ratio p1 {a['time_ratio']:.1%} "
            f"(B p3 {b['time_ratio']:.1%}, ties {t['time_ratio']:.1%}), episode ratio P1 {a['episode_ratio']:.1%} "
            f"(P3 {b['episode_ratio']:.1%}), collisions A {a['collision_rate']:.1%} B {b['collision_rate']:.1%}")


def results_markdown(stages: list[dict]) -> str:
    """The stage records laid out like the paper's Tables 2-4: a Car A and a Car B row per stage."""
    rows = ["| after stage | car | time ratio | episode ratio | collision rate | mean return |",
            "|---|---|---:|---:|---:|---:|"]
    for s in stages:
        a, b, t = s["eval"]["A"], s["eval"]["B"], s["eval"]["ties"]
        rows.append(f"| {s['name']} | Car A | {a['time_ratio']:.1%} | {a['episode_ratio']:.1%} | "
                    f"{a['collision_rate']:.1%} | {a['mean_return']:.1f} |")
        rows.append(f"| {s['name']} | Car B | {b['time_ratio']:.1%} | {b['episode_ratio']:.1%} | "
                    f"{b['collision_rate']:.1%} | |")
        if t["time_ratio"] or t["episode_ratio"]:
            rows.append(f"| {s['name']} | ties | {t['time_ratio']:.1%} | {t['episode_ratio']:.1%} | | |")
    return "\n".join(rows) + "\n"


def _parse(argv: Sequence[str]) -> dict[str, str]:
    allowed = {"run", "episodes", "checkpoint", "seed"}
    out = {}
    for arg in argv:
        key, sep, value = arg.partition("=")
        if not sep or key not in allowed:
            raise SystemExit(f"usage: python -m jaxpursuit.evaluate run=runs/<name> [episodes=100] "
                             f"[checkpoint=<step>] [seed=<n>]; bad argument {arg!r}")
        out[key] = value
    if "run" not in out:
        raise SystemExit("run: required (the run directory, e.g. run=runs/stageI-seed0)")
    return out


def main(argv: Sequence[str] | None = None) -> dict:
    from jaxpursuit import config, train  # host side only

    args = _parse(sys.argv[1:] if argv is None else argv)
    run_dir = Path(args["run"])
    if not (run_dir / "config.yaml").exists():
        raise SystemExit(f"run: {run_dir} has no config.yaml (not a run directory)")
    overrides = [f"eval.{k}={args[k]}" for k in ("episodes", "seed") if k in args]
    try:
        cfg = config.load(overrides, base=config.OmegaConf.load(run_dir / "config.yaml"))
    except config.ConfigError as e:
        raise SystemExit(f"config error: {e}") from None
    step = int(args["checkpoint"]) if "checkpoint" in args else None
    env, env_params, agent, actor_params, step = train.load_actor(cfg, run_dir, step)
    evaluate = jax.jit(make_evaluator(env, agent.deterministic_action, cfg.eval.episodes))
    record = summarise(evaluate(actor_params, env_params, jax.random.key(cfg.eval.seed)))
    record = {"checkpoint": step, "seed": cfg.eval.seed, **record}
    print(format_record(record))
    train.write_json_atomic(run_dir / "eval.json", record)
    return record


if __name__ == "__main__":
    main()
