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
    python -m jaxpursuit.evaluate run=runs/<name> b_mix=0,0,1,0 scene=IV   # another opponent / obstacles
    python -m jaxpursuit.evaluate run=RUN_A opponent_run=RUN_B episodes=100 out=FILE   # head to head
    python -m jaxpursuit.evaluate run=runs/<name> plots=true   # + figures of the first episodes
    python -m jaxpursuit.evaluate matrix=true run=runs/<name> extra=runs/<baseline>   # cross-play (crossplay.py)

The record goes to `out` when given, else to runs/<name>/eval.json.

`run=` also takes a policy directory (`jaxpursuit.policy`), and `run=shipped` the policy shipped in the
package (A after the default stage=all); their record and plots go to runs/<policy name>/.
`plots=true` writes the trajectory and time-series figures of the first `plot_episodes` (3) evaluation
episodes, an animation of the first and the learning curve into runs/<name>/plots/ (for a head to
head, next to `out`: <out stem>_plots/).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxpursuit import cli
from jaxpursuit.env import PursuitEnv
from jaxpursuit.env.params import EnvParams

# act(actor_params, obs) -> action in [-1, 1]^2, e.g. SAC.deterministic_action (tanh of the mean).
Act = Callable[[Any, jax.Array], jax.Array]


def empty_counts(episodes: int) -> dict:
    """The per-episode counts before the first step."""
    zeros_i = jnp.zeros(episodes, jnp.int32)
    zeros_b = jnp.zeros(episodes, bool)
    return {"steps": zeros_i, "m1": zeros_i, "m2": zeros_i, "m3": zeros_i, "advantage": jnp.zeros(episodes),
            "return": jnp.zeros(episodes), "collision_A": zeros_b, "collision_B": zeros_b}


def count_step(acc: dict, alive: jax.Array, delta: jax.Array, reward: jax.Array, collision_a: jax.Array,
               collision_b: jax.Array) -> dict:
    """Add one step to the counts of the episodes still `alive`: delta = Delta I1 (30) goes to m1/m2/m3
    by its sign (31) and to the cumulative advantage (32)."""
    live = alive.astype(jnp.int32)
    return {
        "steps": acc["steps"] + live,
        "m1": acc["m1"] + live * (delta > 0), "m2": acc["m2"] + live * (delta == 0),
        "m3": acc["m3"] + live * (delta < 0),
        "advantage": acc["advantage"] + jnp.where(alive, delta, 0.0),
        "return": acc["return"] + jnp.where(alive, reward, 0.0),
        "collision_A": acc["collision_A"] | (alive & collision_a),
        "collision_B": acc["collision_B"] | (alive & collision_b),
    }


def make_evaluator(env: PursuitEnv, act: Act, episodes: int) -> Callable[[Any, EnvParams, jax.Array], dict]:
    """A pure `evaluate(actor_params, env_params, key) -> per-episode arrays`; jit it."""
    vreset = jax.vmap(env.reset, in_axes=(0, None))
    vstep = jax.vmap(env.step_env, in_axes=(0, 0, 0, None))

    def evaluate(actor_params: Any, env_params: EnvParams, key: jax.Array) -> dict:
        keys = jax.random.split(key, episodes)
        obs, state = vreset(keys, env_params)
        init = (obs, state, jnp.ones(episodes, bool), empty_counts(episodes))

        def step(carry, _):
            obs, state, alive, acc = carry
            obs, state, reward, done, info = vstep(keys, state, act(actor_params, obs), env_params)
            acc = count_step(acc, alive, info["I1_A"] - info["I1_B"], reward, info["collision_A"],
                             info["collision_B"])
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


def summarise_seeds(per_episode: dict) -> dict:
    """The `eval` record of per-episode arrays with a leading seed axis: one seed's record, or for K > 1
    seeds the mean of each figure over the seeds, with "spread" (their standard deviation, same layout),
    "seeds" and "per_seed" (each seed's record)."""
    e = {k: np.asarray(v) for k, v in jax.device_get(per_episode).items()}
    seeds = len(e["steps"])
    records = [summarise({k: v[i] for k, v in e.items()}) for i in range(seeds)]
    if seeds == 1:
        return records[0]
    figures = [{k: v for k, v in r.items() if k != "episodes"} for r in records]
    return {"episodes": records[0]["episodes"], "seeds": seeds,
            **jax.tree.map(lambda *xs: float(np.mean(xs)), *figures),
            "spread": jax.tree.map(lambda *xs: float(np.std(xs)), *figures), "per_seed": records}


def format_record(record: dict) -> str:
    a, b, t = record["A"], record["B"], record["ties"]
    seeds = f", mean of {record['seeds']} seeds" if "seeds" in record else ""
    return (f"{record['episodes']} episodes{seeds}: A return {a['mean_return']:.1f}, "
            f"time ratio p1 {a['time_ratio']:.1%} "
            f"(B p3 {b['time_ratio']:.1%}, ties {t['time_ratio']:.1%}), episode ratio P1 {a['episode_ratio']:.1%} "
            f"(P3 {b['episode_ratio']:.1%}), collisions A {a['collision_rate']:.1%} B {b['collision_rate']:.1%}")


def results_markdown(stages: list[dict]) -> str:
    """The stage records laid out like the paper's Tables 2-4: a Car A and a Car B row per stage; with
    several seeds each cell is "mean ± standard deviation" over the seeds."""
    rows = ["| after stage | car | time ratio | episode ratio | collision rate | mean return |",
            "|---|---|---:|---:|---:|---:|"]

    def cell(rec: dict, car: str, key: str, fmt: str = ".1%") -> str:
        text = format(rec[car][key], fmt)
        return f"{text} ± {format(rec['spread'][car][key], fmt)}" if "spread" in rec else text

    for s in stages:
        rec = s["eval"]
        rows.append(f"| {s['name']} | Car A | {cell(rec, 'A', 'time_ratio')} | {cell(rec, 'A', 'episode_ratio')} | "
                    f"{cell(rec, 'A', 'collision_rate')} | {cell(rec, 'A', 'mean_return', '.1f')} |")
        rows.append(f"| {s['name']} | Car B | {cell(rec, 'B', 'time_ratio')} | {cell(rec, 'B', 'episode_ratio')} | "
                    f"{cell(rec, 'B', 'collision_rate')} | |")
        if rec["ties"]["time_ratio"] or rec["ties"]["episode_ratio"]:
            rows.append(f"| {s['name']} | ties | {cell(rec, 'ties', 'time_ratio')} | "
                        f"{cell(rec, 'ties', 'episode_ratio')} | | |")
    return "\n".join(rows) + "\n"


USAGE = ("usage: python -m jaxpursuit.evaluate run=runs/<name> [episodes=100] [checkpoint=<step>] [seed=<n>] "
         "[b_mix=<straight>,<circle>,<random>,<policy>] [scene=<stage>] [opponent_run=runs/<other> out=<file.json>] "
         "[plots=true [plot_episodes=3]] | matrix=true [run=...] [extra=<run>,...] [episodes=100] [out=<dir>]")


def _parse(argv: Sequence[str] | None) -> dict[str, str]:
    out = cli.parse(argv, ("run", "episodes", "checkpoint", "seed", "b_mix", "scene", "opponent_run", "out", "plots",
                           "plot_episodes", "matrix", "extra"), USAGE, ints=("episodes", "checkpoint", "seed"))
    if out.get("matrix", "false") not in ("true", "false"):
        raise SystemExit(f"matrix: true or false, got {out['matrix']!r}")
    if out.get("matrix") == "true":
        clash = sorted(set(out) - {"matrix", "run", "extra", "episodes", "seed", "out"})
        if clash:
            raise SystemExit(f"{clash[0]}: not with matrix=true (it takes run, extra, episodes, seed, out)")
        return out
    if "extra" in out:
        raise SystemExit("extra: only with matrix=true")
    if "run" not in out:
        raise SystemExit("run: required (the run directory, e.g. run=runs/stageI-seed0)")
    if "opponent_run" in out and "out" not in out:
        raise SystemExit("opponent_run needs out: the head-to-head record is written to out")
    if "opponent_run" in out and "b_mix" in out:
        raise SystemExit("b_mix: not with opponent_run (there B is always opponent_run's actor)")
    if out.get("plots", "false") not in ("true", "false"):
        raise SystemExit(f"plots: true or false, got {out['plots']!r}")
    if not out.get("plot_episodes", "1").isdigit() or int(out.get("plot_episodes", "1")) < 1:
        raise SystemExit(f"plot_episodes: a whole number >= 1, got {out['plot_episodes']!r}")
    return out


def _run_config(run_dir: Path, overrides: list[str], key: str):
    from jaxpursuit import config

    if not (run_dir / "config.yaml").exists():
        raise SystemExit(f"{key}: {run_dir} has no config.yaml (not a run directory)")
    try:
        return config.load(overrides, base=config.OmegaConf.load(run_dir / "config.yaml"))
    except config.ConfigError as e:
        raise SystemExit(f"config error in {run_dir}: {e}") from None


def main(argv: Sequence[str] | None = None) -> dict:
    """Evaluate a run's actor (every seed of it) in its last stage's env, or with b_mix / scene in another;
    with opponent_run, against that run's actor as B (head to head, seed i against seed i, among the first
    run's last-stage obstacles), written to `out`."""
    from jaxpursuit.checkpoint import CheckpointError

    try:
        return _main(argv)
    except CheckpointError as e:
        raise SystemExit(f"checkpoint error: {e}") from None


def _main(argv: Sequence[str] | None) -> dict:
    from jaxpursuit import policy, train  # host side only

    args = _parse(argv)
    if args.get("matrix") == "true":
        from jaxpursuit import crossplay

        return crossplay.main(args)
    run_dir = policy.SHIPPED if args["run"] == "shipped" else Path(args["run"])
    # A policy directory (maybe inside the installed package) is not written to: its record and plots
    # go to runs/<its name>/ unless out says otherwise.
    results_dir = Path("runs") / run_dir.name if policy.is_policy_dir(run_dir) else run_dir
    overrides = [f"eval.{k}={args[k]}" for k in ("episodes", "seed", "scene") if k in args]
    if "b_mix" in args:
        overrides.append(f"eval.b_mix=[{args['b_mix']}]")
    cfg = _run_config(run_dir, overrides, "run")
    step = int(args["checkpoint"]) if "checkpoint" in args else None
    setup, env_params, actor_params, opponent, step = train.load_actor(cfg, run_dir, step)
    record = {"checkpoint": step, "seed": cfg.eval.seed}
    if "opponent_run" in args:
        opp_dir = Path(args["opponent_run"])
        opp_cfg = _run_config(opp_dir, [], "opponent_run")
        _, _, opponent, _, opp_step = train.load_actor(opp_cfg, opp_dir)
        k_a, k_b = (jax.tree.leaves(p)[0].shape[0] for p in (actor_params, opponent))
        if k_b == 1 and k_a > 1:  # one opponent for every seed of A
            opponent = jax.tree.map(lambda x: jnp.broadcast_to(x, (k_a, *x.shape[1:])), opponent)
        elif k_b != k_a:
            raise SystemExit(f"opponent_run: {opp_dir} has {k_b} seeds and {run_dir} {k_a}; pair equal counts or "
                             "use a one-seed opponent")
        shapes = [jax.tree.map(jnp.shape, p) for p in (opponent, actor_params)]
        if shapes[0] != shapes[1]:
            raise SystemExit(f"opponent_run: {opp_dir}'s actor has other shapes (sac.hidden, env obs) than {run_dir}'s")
        env_params = env_params.replace(b_mix=jnp.array([0.0, 0.0, 0.0, 1.0], jnp.float32))
        record.update(run=str(run_dir), opponent_run=str(opp_dir), opponent_checkpoint=opp_step)
    evaluate = jax.jit(setup.make_evaluator(cfg.eval.episodes))
    record.update(summarise_seeds(evaluate(actor_params, opponent, env_params, jax.random.key(cfg.eval.seed))))
    print(format_record(record))
    out = Path(args["out"]) if "out" in args else results_dir / "eval.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    train.write_json_atomic(out, record)
    if args.get("plots") == "true":
        from jaxpursuit.viz.run_figures import episode_figures

        plot_dir = out.with_name(f"{out.stem}_plots") if "out" in args else results_dir / "plots"
        paths = episode_figures(setup, env_params, actor_params, opponent, jax.random.key(cfg.eval.seed),
                                cfg.eval.episodes, plot_dir, n=int(args.get("plot_episodes", 3)),
                                run_dir=run_dir if "opponent_run" not in args else None)
        print(f"plots: {len(paths)} files in {plot_dir}")
    return record


if __name__ == "__main__":
    main()
