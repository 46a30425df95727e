"""IPPO (independent PPO) for both cars of `PursuitMARL`, the JaxMARL view of the pursuit-evasion env.

    python examples/ippo_jaxmarl.py [total_steps=N] [num_envs=N] [seed=S] [stage=I] [out=PATH]
    python examples/ippo_jaxmarl.py summarise=A.json,B.json,C.json out=PATH   # mean and sd over seeds

A PureJaxRL-style single-file trainer: each car ("A", the paper's pursuer, and "B", the other car) has its
own actor-critic (no parameter sharing: the two rewards differ), a Gaussian policy with a state-independent
log-std whose samples are clipped to [-1, 1], GAE and the clipped surrogate. `make_train(config)` builds
the whole training - vmapped envs rolled out with `lax.scan`, minibatch epochs - as jitted functions; it
runs in a few chunks so that progress can be printed between them. The two learners are stacked along a
leading agent axis of size 2 and vmapped, so they stay independent (own optimiser, own gradient clipping)
but compile once.

At the end the policies are evaluated over one fixed set of episodes (the same scenes and random noise for
every matchup): trained A vs trained B, trained A vs uniformly random B, random A vs trained B, both
untrained (the initial parameters) and a few more, the network policies acting deterministically (the
clipped mean). The evaluation table is printed as markdown and written with the learning curve, the
config, versions and timings to a JSON file (`out=`, default runs/examples/ippo_jaxmarl-seed{seed}.json; the
committed results under examples/results/ are rewritten only where `out=` names them). The `--flag`
spelling of earlier releases still works, with a notice, until the next release.

The defaults (stage I, the easiest scene) finish in about 2-3 minutes on a 2-core CPU, compilation included.
What they learn there (3 seeds, examples/results/): within about 1.5M steps both cars stop crashing, mostly
by closing in on the other and then slowing almost to a standstill facing it (reward (25) charges speed
towards obstacles and stage I has no stall cost); captures stay rare.
"""

from __future__ import annotations

import datetime
import json
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace
from typing import Any, NamedTuple

# XLA:CPU's concurrency-optimised scheduler (jaxlib 0.10.2) deadlocks this program now and then: every
# thread idles in a futex wait and the first chunk never returns (every time with 16 envs on 2 cores, once
# in a dozen runs with 64). Off, the same programs run with no measurable cost. XLA reads the flag when jax
# starts its backend, which importing jaxmarl and jaxpursuit already does, so it is set before them.
if "concurrency_optimized_scheduler" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = " ".join([os.environ.get("XLA_FLAGS", ""),
                                        "--xla_cpu_enable_concurrency_optimized_scheduler=false"]).strip()

import distrax
import flax.linen as nn
import jax
import jax.numpy as jnp
import jaxmarl
import numpy as np
import optax
from flax.linen.initializers import constant, orthogonal
from flax.training.train_state import TrainState
from jaxmarl.wrappers.baselines import LogWrapper

from jaxpursuit.config import arguments
from jaxpursuit.wrappers.jaxmarl import AGENTS, ENV_ID, PursuitMARL, make

DEFAULTS: dict[str, Any] = {
    "STAGE": "I",
    "SEED": 0,
    "TOTAL_TIMESTEPS": 7_000_000,  # env steps (each one a step of both cars)
    "NUM_ENVS": 64,
    "NUM_STEPS": 128,  # rollout length per env and update
    "NUM_CHUNKS": 5,  # jitted pieces of the training, with a progress line after each
    "UPDATE_EPOCHS": 4,
    "NUM_MINIBATCHES": 4,
    "LR": 3e-4,
    "ANNEAL_LR": True,
    "GAMMA": 0.99,
    "GAE_LAMBDA": 0.95,
    "CLIP_EPS": 0.2,
    "ENT_COEF": 0.0,
    "VF_COEF": 0.5,
    "MAX_GRAD_NORM": 0.5,
    "REWARD_SCALE": 0.1,  # returns reach ~100 (a collision costs 10-100): value targets of order 1
    "HIDDEN": 64,
    "LOG_STD_INIT": -0.5,
    "EVAL_EPISODES": 256,
}


# ---------------------------------------------------------------------------------------------- network
class ActorCritic(nn.Module):
    """Separate actor and critic MLPs (tanh); the actor's log-std is a free parameter (state-independent)."""

    action_dim: int
    hidden: int = 64
    log_std_init: float = -0.5

    @nn.compact
    def __call__(self, x: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
        a = nn.tanh(nn.Dense(self.hidden, kernel_init=orthogonal(np.sqrt(2)), bias_init=constant(0.0))(x))
        a = nn.tanh(nn.Dense(self.hidden, kernel_init=orthogonal(np.sqrt(2)), bias_init=constant(0.0))(a))
        # a small last layer: the initial policy's mean is about 0 for every observation (PureJaxRL's init)
        mean = nn.Dense(self.action_dim, kernel_init=orthogonal(0.01), bias_init=constant(0.0))(a)
        log_std = self.param("log_std", constant(self.log_std_init), (self.action_dim,))
        c = nn.tanh(nn.Dense(self.hidden, kernel_init=orthogonal(np.sqrt(2)), bias_init=constant(0.0))(x))
        c = nn.tanh(nn.Dense(self.hidden, kernel_init=orthogonal(np.sqrt(2)), bias_init=constant(0.0))(c))
        value = nn.Dense(1, kernel_init=orthogonal(1.0), bias_init=constant(0.0))(c)
        return mean, log_std, jnp.squeeze(value, axis=-1)


def gaussian(mean: jax.Array, log_std: jax.Array) -> distrax.MultivariateNormalDiag:
    """The policy's distribution over raw (unclipped) actions."""
    return distrax.MultivariateNormalDiag(mean, jnp.exp(log_std))


class Transition(NamedTuple):
    """One rollout step; agent-stacked fields have a leading axis (A, B)."""

    obs: jax.Array  # (2, N, obs)
    action: jax.Array  # (2, N, 2), raw samples: the log-prob belongs to these, not to the clipped ones
    log_prob: jax.Array  # (2, N)
    value: jax.Array  # (2, N)
    reward: jax.Array  # (2, N)
    done: jax.Array  # (2, N), the same for both: an episode ends for both cars at once
    info: dict[str, jax.Array]


def stack_agents(x: dict[str, jax.Array]) -> jax.Array:
    """A per-agent dict as one array with a leading agent axis (A, B)."""
    return jnp.stack([x[a] for a in AGENTS])


def unstack_agents(x: jax.Array) -> dict[str, jax.Array]:
    """The inverse of `stack_agents`."""
    return {a: x[i] for i, a in enumerate(AGENTS)}


def finalize(config: dict[str, Any]) -> dict[str, Any]:
    """`config` with the derived sizes; the total is rounded to whole chunks of whole updates."""
    config = dict(config)
    batch = config["NUM_ENVS"] * config["NUM_STEPS"]
    per_chunk = max(1, round(config["TOTAL_TIMESTEPS"] / (batch * config["NUM_CHUNKS"])))
    config["UPDATES_PER_CHUNK"] = per_chunk
    config["NUM_UPDATES"] = per_chunk * config["NUM_CHUNKS"]
    config["ENV_STEPS"] = config["NUM_UPDATES"] * batch
    config["MINIBATCH_SIZE"] = batch // config["NUM_MINIBATCHES"]
    return config


# ---------------------------------------------------------------------------------------------- training
def make_train(config: dict[str, Any], env: PursuitMARL | None = None) -> tuple[Callable, Callable, ActorCritic]:
    """(init(rng) -> runner_state, train_chunk(runner_state) -> (runner_state, metrics), network) for a
    `finalize`d config; train_chunk runs UPDATES_PER_CHUNK PPO updates of both cars. `env`: the
    unwrapped env (default: `make` of config["STAGE"])."""
    env = LogWrapper(make(ENV_ID, stage=config["STAGE"]) if env is None else env)
    num_envs = config["NUM_ENVS"]
    obs_dim = env.observation_space("A").shape[0]
    action_dim = env.action_space("A").shape[0]
    network = ActorCritic(action_dim, config["HIDDEN"], config["LOG_STD_INIT"])

    def linear_schedule(count: jax.Array) -> jax.Array:
        frac = 1.0 - (count // (config["NUM_MINIBATCHES"] * config["UPDATE_EPOCHS"])) / config["NUM_UPDATES"]
        return config["LR"] * frac

    lr = linear_schedule if config["ANNEAL_LR"] else config["LR"]
    tx = optax.chain(optax.clip_by_global_norm(config["MAX_GRAD_NORM"]), optax.adam(lr, eps=1e-5))

    def init(rng: jax.Array) -> tuple:
        rng, rng_net, rng_env = jax.random.split(rng, 3)
        params = jax.vmap(network.init, in_axes=(0, None))(jax.random.split(rng_net, len(AGENTS)),
                                                          jnp.zeros((obs_dim,)))
        # vmapped so that each car gets its own optimiser state (and its own global-norm clipping)
        train_states = jax.vmap(lambda p: TrainState.create(apply_fn=network.apply, params=p, tx=tx))(params)
        obs, env_state = jax.vmap(env.reset)(jax.random.split(rng_env, num_envs))
        return train_states, env_state, stack_agents(obs), rng

    def act(params: Any, obs: jax.Array, rng: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
        mean, log_std, value = network.apply(params, obs)
        pi = gaussian(mean, log_std)
        action = pi.sample(seed=rng)
        return action, pi.log_prob(action), value

    def calculate_gae(traj: Transition, last_val: jax.Array) -> tuple[jax.Array, jax.Array]:
        """One car's advantages and value targets; traj fields are (T, N, ...)."""

        def _step(carry: tuple, t: Transition) -> tuple:
            gae, next_value = carry
            not_done = 1.0 - t.done
            reward = t.reward * config["REWARD_SCALE"]
            delta = reward + config["GAMMA"] * next_value * not_done - t.value
            gae = delta + config["GAMMA"] * config["GAE_LAMBDA"] * not_done * gae
            return (gae, t.value), gae

        _, advantages = jax.lax.scan(_step, (jnp.zeros_like(last_val), last_val), traj, reverse=True, unroll=16)
        return advantages, advantages + traj.value

    def update_agent(train_state: TrainState, traj: Transition, advantages: jax.Array, targets: jax.Array,
                     rng: jax.Array) -> tuple[TrainState, jax.Array]:
        """UPDATE_EPOCHS epochs of minibatch PPO for one car; traj fields are (T, N, ...)."""

        def loss_fn(params: Any, t: Transition, gae: jax.Array, target: jax.Array) -> tuple:
            mean, log_std, value = network.apply(params, t.obs)
            pi = gaussian(mean, log_std)
            log_prob = pi.log_prob(t.action)
            value_clipped = t.value + jnp.clip(value - t.value, -config["CLIP_EPS"], config["CLIP_EPS"])
            value_loss = 0.5 * jnp.maximum(jnp.square(value - target), jnp.square(value_clipped - target)).mean()
            ratio = jnp.exp(log_prob - t.log_prob)
            gae = (gae - gae.mean()) / (gae.std() + 1e-8)
            surrogate = jnp.minimum(ratio * gae, jnp.clip(ratio, 1 - config["CLIP_EPS"], 1 + config["CLIP_EPS"]) * gae)
            actor_loss = -surrogate.mean()
            entropy = pi.entropy().mean()
            total = actor_loss + config["VF_COEF"] * value_loss - config["ENT_COEF"] * entropy
            return total, (value_loss, actor_loss, entropy)

        def _epoch(carry: tuple, _: None) -> tuple:
            train_state, rng = carry
            rng, rng_perm = jax.random.split(rng)
            batch = jax.tree.map(lambda x: x.reshape((-1, *x.shape[2:])), (traj, advantages, targets))
            perm = jax.random.permutation(rng_perm, batch[1].shape[0])
            minibatches = jax.tree.map(
                lambda x: jnp.take(x, perm, axis=0).reshape((config["NUM_MINIBATCHES"], -1, *x.shape[1:])), batch)

            def _minibatch(train_state: TrainState, mb: tuple) -> tuple:
                grads, losses = jax.grad(loss_fn, has_aux=True)(train_state.params, *mb)
                return train_state.apply_gradients(grads=grads), jnp.stack(losses)

            train_state, losses = jax.lax.scan(_minibatch, train_state, minibatches)
            return (train_state, rng), losses

        (train_state, _), losses = jax.lax.scan(_epoch, (train_state, rng), None, config["UPDATE_EPOCHS"])
        return train_state, losses.mean(axis=(0, 1))

    def _update_step(runner_state: tuple, _: None) -> tuple:
        # COLLECT TRAJECTORIES: both cars act at once in NUM_ENVS envs for NUM_STEPS steps
        def _env_step(runner_state: tuple, _: None) -> tuple:
            train_states, env_state, last_obs, rng = runner_state
            rng, rng_act, rng_step = jax.random.split(rng, 3)
            action, log_prob, value = jax.vmap(act)(train_states.params, last_obs,
                                                    jax.random.split(rng_act, len(AGENTS)))
            env_action = unstack_agents(jnp.clip(action, -1.0, 1.0))
            obs, env_state, reward, done, info = jax.vmap(env.step)(jax.random.split(rng_step, num_envs),
                                                                    env_state, env_action)
            done = jnp.broadcast_to(done["__all__"], (len(AGENTS), num_envs)).astype(jnp.float32)
            transition = Transition(last_obs, action, log_prob, value, stack_agents(reward), done, info)
            return (train_states, env_state, stack_agents(obs), rng), transition

        runner_state, traj = jax.lax.scan(_env_step, runner_state, None, config["NUM_STEPS"])
        train_states, env_state, last_obs, rng = runner_state

        # ADVANTAGES, per car: time-major (T, 2, N) swapped to agent-major (2, T, N) for the vmaps below.
        # Truncation at max_steps is treated as termination, as in PureJaxRL (the wrapper returns the new
        # episode's observation, not the last one): a small bias, since 500 steps >> the 1 / (1 - gamma) horizon.
        _, _, last_val = jax.vmap(network.apply)(train_states.params, last_obs)
        per_agent = Transition(*(jnp.swapaxes(x, 0, 1) for x in traj[:-1]), info={})
        advantages, targets = jax.vmap(calculate_gae)(per_agent, last_val)

        # UPDATE both networks, each from its own car's data
        rng, rng_update = jax.random.split(rng)
        train_states, losses = jax.vmap(update_agent)(train_states, per_agent, advantages, targets,
                                                      jax.random.split(rng_update, len(AGENTS)))

        # METRICS over the episodes that ended in this rollout; infos are (T, N, 2): (A's, B's)
        info = traj.info
        ended = info["returned_episode"][..., 0]
        metrics = {
            "episodes": ended.sum(),
            "return_sum": (info["returned_episode_returns"] * ended[..., None]).sum(axis=(0, 1)),
            "length_sum": (info["returned_episode_lengths"][..., 0] * ended).sum(),
            "collision_sum": (info["collision"] * ended[..., None]).sum(axis=(0, 1)),
            "losses": losses,  # (2, 3): value, actor, entropy
        }
        return (train_states, env_state, last_obs, rng), metrics

    def train_chunk(runner_state: tuple) -> tuple[tuple, dict[str, jax.Array]]:
        return jax.lax.scan(_update_step, runner_state, None, config["UPDATES_PER_CHUNK"])

    return init, train_chunk, network


# ---------------------------------------------------------------------------------------------- evaluation
def make_evaluate(config: dict[str, Any], network: ActorCritic, env: PursuitMARL) -> Callable:
    """evaluate(params, random_mask, rng) -> per-episode outcomes of EVAL_EPISODES episodes, one per env.

    `params` are agent-stacked network parameters acting deterministically (the clipped mean); an agent
    whose `random_mask` entry is True acts uniformly at random instead. The episodes and the random
    actions depend on `rng` alone, so every matchup given the same `rng` plays the same scenes."""
    n = config["EVAL_EPISODES"]
    max_steps = env.env.max_steps

    def evaluate(params: Any, random_mask: jax.Array, rng: jax.Array) -> dict[str, jax.Array]:
        rng_reset, rng_steps = jax.random.split(rng)
        obs, state = jax.vmap(env.reset)(jax.random.split(rng_reset, n))
        two = jnp.zeros((n, len(AGENTS)))
        # per-episode sums over its steps, and the flags of the step that ended it
        sums = {"returns": two, "length": jnp.zeros(n), "in_sector": two, "distance": jnp.zeros(n), "speed": two}
        flags = {"captured": two.astype(bool), "collision": two.astype(bool), "capture_at_end": two.astype(bool),
                 "terminated": jnp.zeros(n, bool), "truncated": jnp.zeros(n, bool)}

        def _step(carry: tuple, rng: jax.Array) -> tuple:
            state, obs, alive, sums, flags = carry
            rng_rand, rng_env = jax.random.split(rng)
            mean, _, _ = jax.vmap(network.apply)(params, obs)
            random = jax.random.uniform(rng_rand, mean.shape, minval=-1.0, maxval=1.0)
            action = jnp.where(random_mask[:, None, None], random, jnp.clip(mean, -1.0, 1.0))
            obs, state, reward, done, info = jax.vmap(env.step)(jax.random.split(rng_env, n), state,
                                                                unstack_agents(action))
            done = done["__all__"]
            step = {"returns": stack_agents(reward).T, "length": jnp.ones(n), "in_sector": info["in_sector"],
                    "distance": info["distance"][:, 0], "speed": info["speed"]}
            sums = {k: v + step[k] * (alive if v.ndim == 1 else alive[:, None]) for k, v in sums.items()}
            last = alive & done
            now = {"collision": info["collision"], "capture_at_end": info["capture"],
                   "terminated": info["terminated"][:, 0], "truncated": info["truncated"][:, 0]}
            # with capture_reward = 0 (stages I-V) a capture does not end the episode: count it at any step
            captured = flags.pop("captured") | (info["capture"] & alive[:, None])
            flags = {k: jnp.where(last if v.ndim == 1 else last[:, None], now[k], v) for k, v in flags.items()}
            flags["captured"] = captured
            # the env auto-resets an ended episode; `alive` keeps only each env's first one
            return (state, stack_agents(obs), alive & ~done, sums, flags), None

        carry0 = (state, stack_agents(obs), jnp.ones(n, bool), sums, flags)
        (_, _, alive, sums, flags), _ = jax.lax.scan(_step, carry0, jax.random.split(rng_steps, max_steps))
        return {**sums, **{k: v.astype(jnp.float32) for k, v in {**flags, "unfinished": alive}.items()}}

    return jax.jit(evaluate)


MATCHUPS = {  # name -> (A's player, B's player): "trained", "initial" (untrained parameters) or "random"
    "trained A vs trained B": ("trained", "trained"),
    "trained A vs random B": ("trained", "random"),
    "random A vs trained B": ("random", "trained"),
    "untrained A vs untrained B": ("initial", "initial"),
    "trained A vs untrained B": ("trained", "initial"),
    "untrained A vs trained B": ("initial", "trained"),
    "random A vs random B": ("random", "random"),
}


def play_matchups(evaluate: Callable, trained: Any, initial: Any, rng: jax.Array) -> dict[str, dict[str, float]]:
    """The evaluation table: every matchup of MATCHUPS over the same episodes."""
    table = {}
    for name, players in MATCHUPS.items():
        # a random player's parameters are never used (its actions are replaced); the initial ones fill in
        params = jax.tree.map(lambda t, i, ps=players: jnp.stack([t[k] if p == "trained" else i[k]
                                                                  for k, p in enumerate(ps)]), trained, initial)
        out = jax.device_get(evaluate(params, jnp.asarray([p == "random" for p in players]), rng))
        steps = out["length"].sum()
        table[name] = {
            "A_return": float(out["returns"][:, 0].mean()), "B_return": float(out["returns"][:, 1].mean()),
            "A_capture_rate": float(out["captured"][:, 0].mean()),
            "B_capture_rate": float(out["captured"][:, 1].mean()),
            "A_collision_rate": float(out["collision"][:, 0].mean()),
            "B_collision_rate": float(out["collision"][:, 1].mean()),
            "A_capture_at_end_rate": float(out["capture_at_end"][:, 0].mean()),
            "B_capture_at_end_rate": float(out["capture_at_end"][:, 1].mean()),
            "terminated_rate": float(out["terminated"].mean()), "truncated_rate": float(out["truncated"].mean()),
            "mean_length": float(out["length"].mean()), "unfinished": float(out["unfinished"].sum()),
            # per step, over all steps of all episodes: how a car plays while the episode lasts
            "A_reward_per_step": float(out["returns"][:, 0].sum() / steps),
            "B_reward_per_step": float(out["returns"][:, 1].sum() / steps),
            "A_in_sector_frac": float(out["in_sector"][:, 0].sum() / steps),
            "B_in_sector_frac": float(out["in_sector"][:, 1].sum() / steps),
            "A_mean_speed": float(out["speed"][:, 0].sum() / steps),
            "B_mean_speed": float(out["speed"][:, 1].sum() / steps),
            "mean_distance": float(out["distance"].sum() / steps),
        }
    return table


def markdown_table(table: dict[str, dict[str, float]]) -> str:
    """The evaluation table as markdown."""
    cols = [("A return", "A_return", ".1f"), ("B return", "B_return", ".1f"), ("A capt", "A_capture_rate", ".3f"),
            ("B capt", "B_capture_rate", ".3f"), ("A coll", "A_collision_rate", ".3f"),
            ("B coll", "B_collision_rate", ".3f"), ("length", "mean_length", ".1f")]
    lines = ["| matchup | " + " | ".join(c[0] for c in cols) + " |", "|---" * (len(cols) + 1) + "|"]
    for name, row in table.items():
        lines.append(f"| {name} | " + " | ".join(format(row[k], f) for _, k, f in cols) + " |")
    return "\n".join(lines)


def summarise(paths: list[str], out: str) -> dict[str, Any]:
    """Mean and sample sd (ddof=1) over runs (one per seed) of every evaluation figure and of the wall time."""
    runs = [json.loads(Path(p).read_text()) for p in paths]
    if len(runs) < 2:
        raise SystemExit("summarise: needs the results of two or more runs")

    def spread(values: list[float]) -> dict[str, Any]:
        return {"mean": float(np.mean(values)), "sd": float(np.std(values, ddof=1)), "per_seed": values}

    matchups = runs[0]["evaluation"]["matchups"]
    summary = {
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "runs": [{"file": p, "seed": r["config"]["SEED"], "command": r["command"]}
                 for p, r in zip(paths, runs, strict=True)],
        "seconds_total_with_imports": spread([r["seconds"]["total_with_imports"] for r in runs]),
        "evaluation": {m: {k: spread([r["evaluation"]["matchups"][m][k] for r in runs]) for k in row}
                       for m, row in matchups.items()},
    }
    Path(out).write_text(json.dumps(summary, indent=2) + "\n")
    print(f"wrote {out}")
    return summary


# ---------------------------------------------------------------------------------------------- main
def process_age() -> float | None:
    """Seconds since this process started (imports included), where /proc tells; else None."""
    try:
        start_ticks = int(Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()[19])
        return time.clock_gettime(time.CLOCK_BOOTTIME) - start_ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError, AttributeError):
        return None


KEYS = ("total_steps", "num_envs", "seed", "stage", "summarise", "out")
USAGE = ("usage: python examples/ippo_jaxmarl.py [seed=0] [stage=I] [total_steps=N] [num_envs=N] [out=FILE] | "
         "summarise=A.json,B.json,... out=FILE")
OUT = "runs/examples/ippo_jaxmarl-seed{seed}.json"  # under runs/: the committed results stay as they are
# The --flag spelling of earlier releases, still taken (with a one-line notice) until the next one.
FLAGS = {"--total-steps": "total_steps", "--num-envs": "num_envs", "--seed": "seed", "--stage": "stage",
         "--summarise": "summarise", "--out": "out"}


def from_flags(argv: list[str]) -> list[str]:
    """`argv` with each old `--flag value` (`--summarise A B ...`: several) as key=value."""
    out, i = [], 0
    while i < len(argv):
        flag, eq, value = argv[i].partition("=")
        if flag not in FLAGS:
            out.append(argv[i])
            i += 1
            continue
        values, i = ([value], i + 1) if eq else ([], i + 1)
        while not eq and i < len(argv) and not argv[i].startswith("--") and "=" not in argv[i]:
            values.append(argv[i])
            i += 1
            if flag != "--summarise":
                break
        print(f"note: {flag} is now {FLAGS[flag]}=...; the --flag spelling goes in the next release", file=sys.stderr)
        out.append(f"{FLAGS[flag]}={','.join(values)}")
    return out


def parse_args(argv: list[str]) -> SimpleNamespace:
    """The command line: key=value (`--help` prints the usage and this file's docstring)."""
    args = arguments.parse(from_flags(argv), KEYS, USAGE, ints=("total_steps", "num_envs", "seed"), doc=__doc__)
    return SimpleNamespace(total_steps=int(args.get("total_steps", DEFAULTS["TOTAL_TIMESTEPS"])),
                           num_envs=int(args.get("num_envs", DEFAULTS["NUM_ENVS"])),
                           seed=int(args.get("seed", DEFAULTS["SEED"])), stage=args.get("stage", DEFAULTS["STAGE"]),
                           summarise=[p for p in args["summarise"].split(",") if p] if "summarise" in args else None,
                           out=args.get("out", OUT))


def main(argv: list[str]) -> dict[str, Any]:
    """Train, evaluate, print and write the results."""
    args = parse_args(argv)
    if args.summarise:
        return summarise(args.summarise, args.out)
    start = time.perf_counter()
    load_start = os.getloadavg()[0]
    config = finalize({**DEFAULTS, "TOTAL_TIMESTEPS": args.total_steps, "NUM_ENVS": args.num_envs,
                       "SEED": args.seed, "STAGE": args.stage})
    print(f"IPPO on {ENV_ID} stage {config['STAGE']}: {config['ENV_STEPS']:,} env steps, {config['NUM_ENVS']} envs, "
          f"{config['NUM_UPDATES']} updates in {config['NUM_CHUNKS']} chunks; jax {jax.__version__}, "
          f"{jax.devices()[0].platform}, {os.cpu_count()} cpus")

    # one env for training and evaluation (building one reads the stage's config files)
    env = make(ENV_ID, stage=config["STAGE"])
    init, train_chunk, network = make_train(config, env)
    rng_train, rng_eval = jax.random.split(jax.random.PRNGKey(config["SEED"]))
    runner_state = jax.jit(init)(rng_train)
    initial_params = runner_state[0].params
    t0 = time.perf_counter()
    # compiled ahead of time, so that the compile time is measured apart from the training
    chunk = jax.jit(train_chunk).lower(runner_state).compile()
    compile_seconds = time.perf_counter() - t0

    curve = []
    t0 = time.perf_counter()
    for i in range(config["NUM_CHUNKS"]):
        runner_state, metrics = chunk(runner_state)
        m = jax.device_get(metrics)
        episodes = max(float(m["episodes"].sum()), 1.0)
        point = {"env_steps": (i + 1) * config["UPDATES_PER_CHUNK"] * config["NUM_ENVS"] * config["NUM_STEPS"],
                 "episodes": int(m["episodes"].sum()),
                 "A_return": float(m["return_sum"][:, 0].sum() / episodes),
                 "B_return": float(m["return_sum"][:, 1].sum() / episodes),
                 "mean_length": float(m["length_sum"].sum() / episodes),
                 "A_collision_rate": float(m["collision_sum"][:, 0].sum() / episodes),
                 "B_collision_rate": float(m["collision_sum"][:, 1].sum() / episodes),
                 # the policies' entropy (state-independent): whether they still explore
                 "A_entropy": float(m["losses"][:, 0, 2].mean()), "B_entropy": float(m["losses"][:, 1, 2].mean()),
                 "seconds": time.perf_counter() - t0}
        curve.append(point)
        print(f"  {point['env_steps']:>10,} steps | return A {point['A_return']:7.1f}  B {point['B_return']:7.1f} | "
              f"collisions A {point['A_collision_rate']:.2f}  B {point['B_collision_rate']:.2f} | "
              f"length {point['mean_length']:5.1f} | {point['episodes']} episodes | {point['seconds']:.0f} s")
    train_seconds = time.perf_counter() - t0

    t0 = time.perf_counter()
    evaluate = make_evaluate(config, network, env)
    table = play_matchups(evaluate, runner_state[0].params, initial_params, rng_eval)
    eval_seconds = time.perf_counter() - t0
    print(f"\nEvaluation over {config['EVAL_EPISODES']} fixed episodes (network policies deterministic; "
          "capt = episodes with a capture by that car, coll = episodes ended by that car's collision):\n")
    print(markdown_table(table))

    wall = time.perf_counter() - start
    age = process_age()
    results = {
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "versions": {"jax": jax.__version__, "jaxmarl": getattr(jaxmarl, "__version__", "unknown"),
                     "python": sys.version.split()[0]},
        "cpu_count": os.cpu_count(), "platform": jax.devices()[0].platform, "xla_flags": os.environ["XLA_FLAGS"],
        "load_average_1min": {"start": load_start, "end": os.getloadavg()[0]},
        "config": config,
        "seconds": {"total_with_imports": age, "main": wall, "compile_train": compile_seconds,
                    "train": train_seconds, "evaluate_with_compile": eval_seconds},
        "learning_curve": curve,
        "evaluation": {"episodes": config["EVAL_EPISODES"], "deterministic": True, "matchups": table},
    }
    out = Path(args.out.format(seed=config["SEED"]))
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=2) + "\n")
    total = f"{age:.0f} s with imports" if age is not None else f"{wall:.0f} s"
    print(f"\n{total} (compile {compile_seconds:.0f} s, train {train_seconds:.0f} s, "
          f"evaluate {eval_seconds:.0f} s); wrote {out}")
    return results


if __name__ == "__main__":
    main(sys.argv[1:])
