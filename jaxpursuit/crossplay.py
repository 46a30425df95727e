"""Cross-play: every policy of a set against every other, as A (rows) and as B (columns).

    python -m jaxpursuit.evaluate matrix=true [run=runs/stageall-seed0 | run=shipped] [extra=runs/<baseline>,...]
                                  [episodes=100] [seed=<n>] [out=<dir>]

The set: the run's actor at the end of each stage (its stage checkpoints; a policy directory gives its
one final actor), each `extra` run's final actor, the classical controllers (`jaxpursuit.baselines`:
pure pursuit, proportional navigation, evasive) and a random player. Every pairing plays the same
`episodes` fixed-seed episodes among the run's last-stage obstacles, in one compiled program: a player
is a `Player` value (its kind picks the branch of `act`), so changing players changes values only. Writes
matrix.json (P1 and p1 of A, both collision rates, per pairing), matrix.md and matrix.png (heatmaps).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxpursuit.baselines import controllers
from jaxpursuit.env import hashrng
from jaxpursuit.env.params import B_POLICY

ACTOR, CONTROLLER, RANDOM = 0, 1, 2
CONTROLLER_LABELS = {"pure_pursuit": "pure pursuit", "proportional_navigation": "prop. navigation",
                     "evasive": "evasive"}


@struct.dataclass
class Player:
    kind: jax.Array  # int32: ACTOR, CONTROLLER or RANDOM
    actor: Any  # actor parameters (a template where kind != ACTOR)
    controller: controllers.ControllerParams  # (a template where kind != CONTROLLER)


def random_action(obs: jax.Array) -> jax.Array:
    """Uniform actions in [-1, 1]^2 drawn from a hash of the observation's bits: a random player that
    needs no RNG state, deterministic in what it sees (and so reproducible across runs)."""
    bits = jax.lax.bitcast_convert_type(obs, jnp.uint32)
    salt = jnp.arange(obs.shape[-1], dtype=jnp.uint32) * jnp.uint32(0x9E3779B9)
    h = hashrng._lowbias32(jnp.sum(hashrng._lowbias32(bits ^ salt), axis=-1, dtype=jnp.uint32))
    u = jnp.stack([hashrng._lowbias32(h ^ jnp.uint32(0x243F6A88)), hashrng._lowbias32(h ^ jnp.uint32(0x85A308D3))],
                  -1)
    return (u >> 8).astype(jnp.float32) * (2.0 / 2**24) - 1.0


def make_act(actor_apply: Callable[[Any, jax.Array], jax.Array]) -> Callable[[Player, jax.Array], jax.Array]:
    """act(player, obs) -> action: the player's kind picks the actor, a controller or random."""
    branches = (lambda p, o: actor_apply(p.actor, o), lambda p, o: controllers.act(p.controller, o),
                lambda p, o: random_action(o))

    def act(player: Player, obs: jax.Array) -> jax.Array:
        return jax.lax.switch(player.kind, branches, player, obs)

    return act


def players(run_dir: Path, extra: Sequence[Path], setup: Any,
            env_params: Any) -> tuple[list[str], list[Player], str]:
    """The labelled set (the run's stage actors or its final one, the extras', the controllers, random)
    and the label of the run's final actor."""
    from jaxpursuit import curriculum, policy, train
    from jaxpursuit.checkpoint import Checkpointer
    from jaxpursuit.evaluate import _run_config

    template_actor = setup.stages[0].env_params.opponent_params
    template_ctrl = controllers.make(setup.env, env_params)
    labels, out = [], []

    def first(tree: Any) -> Any:  # seed 0 of a K-seed run
        return jax.tree.map(lambda x: x[0], tree)

    def add_actor(label: str, actor: Any, source: Path) -> None:
        if jax.tree.map(jnp.shape, actor) != jax.tree.map(jnp.shape, template_actor):
            raise SystemExit(f"extra: {source}'s actor has other shapes (sac.hidden, env obs) than {run_dir}'s")
        labels.append(label)
        out.append(Player(kind=jnp.int32(ACTOR), actor=actor, controller=template_ctrl))

    stage_dir = run_dir / "stage_checkpoints"
    if stage_dir.exists() and not policy.is_policy_dir(run_dir):
        init, _ = setup.make_train()
        ckpt = Checkpointer(stage_dir, keep=None)
        try:
            saved = set(ckpt.all_steps())
            for name in curriculum.select(setup.cfg):
                step = curriculum.number(setup.cfg, name)
                if step in saved:
                    runner, _, _ = train._restore(setup, init, ckpt, step)
                    add_actor(name, first(runner.agent.actor_params), run_dir)
        finally:
            ckpt.close()
    if not labels:
        _, _, actor, _, _ = train.load_actor(setup.cfg, run_dir)
        add_actor(run_dir.name, first(actor), run_dir)
    final = labels[-1]
    for d in extra:
        _, _, actor, _, _ = train.load_actor(_run_config(d, [], "extra"), d)
        add_actor(d.name, first(actor), d)
    for kind in controllers.KINDS:
        labels.append(CONTROLLER_LABELS[kind])
        out.append(Player(kind=jnp.int32(CONTROLLER), actor=template_actor,
                          controller=controllers.make(setup.env, env_params, kind)))
    labels.append("random")
    out.append(Player(kind=jnp.int32(RANDOM), actor=template_actor, controller=template_ctrl))
    # Fresh host-made arrays for every player: arrays restored by orbax are committed to a device and
    # loaded ones are not, and jit compiles once per such combination.
    out = [jax.tree.map(lambda x, t: jnp.asarray(np.asarray(x), t.dtype), p, out[0]) for p in out]
    if len(set(labels)) != len(labels):
        raise SystemExit(f"extra: two players share a name ({labels}); give the runs distinct directory names")
    return labels, out, final


def play_all(setup: Any, env_params: Any, labels: list[str], roster: list[Player], episodes: int,
             key: jax.Array) -> dict:
    """Every pairing (row player as A, column player as B) over the same episodes; one compilation."""
    from jaxpursuit import config, evaluate

    act = make_act(setup.agent.deterministic_action)
    env = config.make_env(setup.cfg, opponent=(act, roster[0]))
    params = env.validate(env_params.replace(opponent_params=roster[0]))
    params = params.replace(b_mix=jnp.zeros(4, jnp.float32).at[B_POLICY].set(1.0))
    evaluator = jax.jit(evaluate.make_evaluator(env, act, episodes))
    n = len(roster)
    fields = {k: np.zeros((n, n)) for k in ("P1_A", "P1_B", "p1_A", "collision_A", "collision_B", "return_A")}
    for i, a in enumerate(roster):
        for j, b in enumerate(roster):
            rec = evaluate.summarise(evaluator(a, params.replace(opponent_params=b), key))
            fields["P1_A"][i, j], fields["P1_B"][i, j] = rec["A"]["episode_ratio"], rec["B"]["episode_ratio"]
            fields["p1_A"][i, j], fields["return_A"][i, j] = rec["A"]["time_ratio"], rec["A"]["mean_return"]
            fields["collision_A"][i, j] = rec["A"]["collision_rate"]
            fields["collision_B"][i, j] = rec["B"]["collision_rate"]
    return {"players": labels, "episodes": episodes, "rows": "A", "columns": "B",
            **{k: v.tolist() for k, v in fields.items()}, "compilations": evaluator._cache_size()}


def verdict(record: dict, player: str) -> dict:
    """`player` against each classical controller: its P1 as A (row) and as B (column), and whether it
    wins (> 50%) both ways."""
    names = record["players"]
    i = names.index(player)
    out = {}
    for label in CONTROLLER_LABELS.values():
        j = names.index(label)
        as_a, as_b = record["P1_A"][i][j], record["P1_B"][j][i]
        out[label] = {"P1_as_A": as_a, "P1_as_B": as_b, "beats": bool(as_a > 0.5 and as_b > 0.5)}
    return out


def markdown(record: dict) -> str:
    names = record["players"]
    head = "| A \\ B | " + " | ".join(names) + " |\n|---|" + "---:|" * len(names) + "\n"

    def table(key: str) -> str:
        rows = [f"| {a} | " + " | ".join(f"{v:.0%}" for v in record[key][i]) + " |" for i, a in enumerate(names)]
        return head + "\n".join(rows) + "\n"

    final = record["final"]
    lines = [f"# Cross-play, {record['episodes']} episodes per pairing (rows play A, columns B)\n",
             "## P1 of A (episode ratio, eq 33)\n", table("P1_A"), "## A's collision rate\n", table("collision_A"),
             "## B's collision rate\n", table("collision_B"),
             f"## {final} against the classical controllers\n",
             "| controller | P1 as A | P1 as B | beats it both ways |\n|---|---:|---:|---|"]
    for label, v in record["final_vs_classical"].items():
        lines.append(f"| {label} | {v['P1_as_A']:.0%} | {v['P1_as_B']:.0%} | {'yes' if v['beats'] else 'no'} |")
    return "\n".join(lines) + "\n"


def heatmap(record: dict, out: Path) -> Path:
    from matplotlib.figure import Figure

    from jaxpursuit.viz.figures import save

    names, n = record["players"], len(record["players"])
    fig = Figure(figsize=(2 * (0.55 * n + 1.6), 0.55 * n + 1.4))
    axes = fig.subplots(1, 2)
    for ax, key, title, cmap in ((axes[0], "P1_A", "P1 of A (row) against B (column)", "RdBu"),
                                 (axes[1], "collision_A", "A's collision rate", "Reds")):
        m = np.asarray(record[key])
        im = ax.imshow(m, vmin=0, vmax=1, cmap=cmap)
        for i in range(n):
            for j in range(n):
                dark = abs(m[i, j] - 0.5) > 0.3 if cmap == "RdBu" else m[i, j] > 0.6
                ax.text(j, i, f"{m[i, j]:.0%}", ha="center", va="center", fontsize=7,
                        color="white" if dark else "black")
        ax.set_xticks(range(n), names, rotation=45, ha="right", fontsize=8)
        ax.set_yticks(range(n), names, fontsize=8)
        ax.set_xlabel("B")
        ax.set_ylabel("A")
        ax.set_title(title, fontsize=9)
        fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
    fig.tight_layout()
    return save(fig, out)


def main(args: dict[str, str]) -> dict:
    """`evaluate matrix=true`: build the set, play every pairing, write and print the results."""
    from jaxpursuit import policy, train
    from jaxpursuit.evaluate import _run_config

    run_dir = policy.SHIPPED if args.get("run", "shipped") == "shipped" else Path(args["run"])
    extra = [Path(p) for p in args["extra"].split(",") if p] if args.get("extra") else []
    overrides = [f"eval.{k}={args[k]}" for k in ("episodes", "seed") if k in args]
    cfg = _run_config(run_dir, overrides, "run")
    setup, env_params, _, _, _ = train.load_actor(cfg, run_dir)
    labels, roster, final = players(run_dir, extra, setup, env_params)
    record = play_all(setup, env_params, labels, roster, cfg.eval.episodes, jax.random.key(cfg.eval.seed))
    record.update(run=str(run_dir), extra=[str(d) for d in extra], seed=cfg.eval.seed, final=final)
    record["final_vs_classical"] = verdict(record, final)
    results_dir = Path("runs") / run_dir.name if policy.is_policy_dir(run_dir) else run_dir
    out = Path(args["out"]) if "out" in args else results_dir / "matrix"
    out.mkdir(parents=True, exist_ok=True)
    train.write_json_atomic(out / "matrix.json", record)
    text = markdown(record)
    train.write_text_atomic(out / "matrix.md", text)
    heatmap(record, out / "matrix.png")
    print(text)
    print(f"cross-play: {len(labels)} players, {len(labels) ** 2} pairings, {record['compilations']} compilation; "
          f"written to {out}/matrix.{{json,md,png}}")
    return record
