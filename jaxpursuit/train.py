"""The training CLI: config -> stages -> host loop around the jitted `train_chunk` (all I/O lives here).

    python -m jaxpursuit.train stage=I train.num_envs=64 seed=3 run.name=demo env.k1=2.0
    python -m jaxpursuit.train run.name=demo resume=true

Per chunk the host syncs once: it updates the progress bar, appends a line to
`runs/<name>/metrics.jsonl` and, every `train.checkpoint_every` chunks and at the end, writes an
orbax checkpoint of the whole runner state. At the end of each stage the deterministic policy is
evaluated (eqs (30)-(33)); `summary.json` collects timings, compilations and the stage records.
`resume=true` continues from the last complete checkpoint with the same RNG stream and buffer, so a
resumed run equals an uninterrupted one.
"""

from __future__ import annotations

import functools
import json
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from jaxpursuit import config, curriculum, evaluate, parallel, policy
from jaxpursuit.agents.sac import SAC, SACHyper
from jaxpursuit.checkpoint import Checkpointer, CheckpointError
from jaxpursuit.env import PursuitEnv
from jaxpursuit.env.params import EnvParams
from jaxpursuit.loop import RunnerState, make_train, over_seeds

# Keys a resumed run may change; any other difference from the saved config.yaml is refused.
# run.dir and run.name say where it lives now (a run directory may be moved or copied and resumed).
RESUMABLE_KEYS = ("resume", "run.dir", "run.name", "train.total_env_steps", "curriculum.stage_env_steps",
                  "train.checkpoint_every", "train.keep_checkpoints", "train.devices", "train.debug_nans",
                  "dist.coordinator", "dist.num_processes", "dist.process_id", "eval.episodes", "eval.seed",
                  "eval.b_mix", "eval.scene")
TIMING_KEYS = ("time_s", "env_steps_per_s", "updates_per_s")  # the parts of a metrics line that vary run to run


def write_text_atomic(path: Path, text: str) -> None:
    """`write_bytes_atomic` of `text` in UTF-8."""
    write_bytes_atomic(path, text.encode())


def write_bytes_atomic(path: Path, data: bytes) -> None:
    """Write to a temporary file, fsync, then rename: readers see the old file or the new, never half."""
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def write_json_atomic(path: Path, obj: Any) -> None:
    write_text_atomic(path, json.dumps(obj, indent=2) + "\n")


class MetricsLog:
    """`metrics.jsonl`: one JSON line per chunk, each written whole and fsynced."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def append(self, record: dict) -> None:
        with open(self.path, "a") as f:
            f.write(json.dumps(record) + "\n")
            f.flush()
            os.fsync(f.fileno())

    def read(self) -> list[dict]:
        if not self.path.exists():
            return []
        out = []
        for line in self.path.read_text().splitlines():
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:  # a line cut by a kill mid-write
                break
        return out

    def truncate(self, chunks: int) -> None:
        """Keep the lines of the first `chunks` chunks (those the checkpoint being resumed has seen)."""
        kept = [r for r in self.read() if r["chunk"] <= chunks]
        write_text_atomic(self.path, "".join(json.dumps(r) + "\n" for r in kept))


@dataclass
class Stage:
    name: str
    env_params: EnvParams  # with the template opponent; a self-play stage swaps in A's actor at its start
    eval_params: EnvParams  # of the end-of-stage evaluation (the stage's own unless eval.b_mix / eval.scene)
    env_steps: int  # budget
    hyper: SACHyper
    self_play: bool
    reset_buffer: bool  # empty the replay buffer when the stage begins


@dataclass
class Setup:
    """Everything a run builds from its config before compiling. Every per-seed array of a run (runner,
    opponent, evaluation counts) has a leading axis of `cfg.seeds` entries, also for one seed."""

    cfg: DictConfig
    env: PursuitEnv
    agent: SAC
    stages: list[Stage]

    @classmethod
    def create(cls, cfg: DictConfig) -> Setup:
        agent = config.make_agent(cfg, config.make_env(cfg))
        # Every run's env can take a policy B, so that any stage sequence shares one compiled chunk; a
        # stage without self-play skips the network (its b_mix gives the policy no weight), so its slot
        # holds zeros of the actor's shapes (from eval_shape: an eager init compiles dozens of tiny ops,
        # seconds at every start of a process).
        shapes = jax.eval_shape(agent.init, jax.random.key(0)).actor_params
        template = jax.tree.map(lambda s: np.zeros(s.shape, s.dtype), shapes)
        env = config.make_env(cfg, opponent=(agent.deterministic_action, template))
        stages = [Stage(name=s.name, env_params=config.make_env_params(cfg, env, **s.env_overrides),
                        eval_params=config.make_env_params(cfg, env, **s.eval_overrides), env_steps=s.env_steps,
                        hyper=config.make_hyper(cfg, env, s.target_entropy),
                        self_play=s.self_play, reset_buffer=s.reset_buffer) for s in curriculum.specs(cfg)]
        return cls(cfg=cfg, env=env, agent=agent, stages=stages)

    @property
    def seeds(self) -> int:
        return self.cfg.seeds

    @functools.cached_property
    def mesh(self):
        """The device mesh of train.devices > 1, else None (the plain single-device program)."""
        n = config.device_count(self.cfg)
        return parallel.make_mesh(n) if n > 1 else None

    def keys(self) -> jax.Array:
        """One PRNG key per seed: seed, seed + 1, ..."""
        data = [jax.random.key_data(jax.random.key(self.cfg.seed + i)) for i in range(self.seeds)]
        return jax.random.wrap_key_data(jnp.stack(data))

    def opponent_template(self) -> Any:
        """The opponent slot of a stage without self-play, one copy per seed."""
        template = self.stages[0].env_params.opponent_params
        return jax.tree.map(lambda x: jnp.broadcast_to(x, (self.seeds, *x.shape)), template)

    def make_train(self):
        """(init(keys, env_params), train_chunk(runner, env_params, opponent, hyper, updates_per_iter)) over
        the seed axis: each seed has its own runner and its own opponent actor; the rest is shared."""
        t, s = self.cfg.train, self.cfg.sac
        mesh = self.mesh
        init, train_chunk = make_train(self.env, self.agent, num_envs=t.num_envs, buffer_size=t.buffer_size,
                                       batch_size=s.batch_size, learning_starts=t.learning_starts,
                                       iters_per_chunk=t.iters_per_chunk,
                                       shard_batch=None if mesh is None else parallel.batch_constraint(mesh))

        def chunk(runner, env_params, opponent, hyper, updates_per_iter):
            return train_chunk(runner, env_params.replace(opponent_params=opponent), hyper, updates_per_iter)

        init_seeds = over_seeds(init, self.seeds, (0, None))
        if s.lr_per_seed is not None:  # each seed its own step size: a learning-rate sweep in one program
            lrs = jnp.asarray(list(s.lr_per_seed), jnp.float32)
            plain = init_seeds

            def init_seeds(keys, env_params):
                runner = plain(keys, env_params)
                return runner.replace(agent=SAC.with_lr(runner.agent, lrs))

        return init_seeds, over_seeds(chunk, self.seeds, (0, None, 0, None, None))

    def make_evaluator(self, episodes: int):
        """evaluate(actor_params, opponent, env_params, key) -> per-episode counts, per seed (jit it)."""
        evaluator = evaluate.make_evaluator(self.env, self.agent.deterministic_action, episodes)

        def one(actor_params, opponent, env_params, key):
            return evaluator(actor_params, env_params.replace(opponent_params=opponent), key)

        return over_seeds(one, self.seeds, (0, 0, None, None))

    def stored(self, runner: RunnerState, opponent: Any) -> dict:
        """What a checkpoint holds: the runner (without the buffer unless train.checkpoint_buffer) and
        the current stage's opponent actor."""
        if not self.cfg.train.checkpoint_buffer:
            runner = runner.replace(buffer=None)
        return {"runner": runner, "opponent": opponent}


def _restore(setup: Setup, init, ckpt: Checkpointer, step: int | None) -> tuple[RunnerState, Any, dict]:
    """(runner, opponent actor params, host-loop meta) of checkpoint `step` (default: the latest)."""
    template = jax.eval_shape(init, setup.keys(), setup.stages[0].env_params)
    opponent = jax.eval_shape(setup.opponent_template)
    if setup.mesh is not None:  # restore straight onto the mesh (over several processes, nothing else can)
        template = parallel.with_shardings(template, parallel.runner_shardings(template, setup.mesh))
        opponent = parallel.with_shardings(opponent, parallel.replicated(opponent, setup.mesh))
    tree, meta = ckpt.restore(setup.stored(template, opponent), step)
    runner = tree["runner"]
    if runner.buffer is None:  # saved without the buffer: refill from empty
        runner = runner.replace(buffer=jax.tree.map(lambda x: jnp.zeros(x.shape, x.dtype), template.buffer))
    return runner, tree["opponent"], meta


def _continue_from(setup: Setup, init, cfg: DictConfig) -> tuple[RunnerState, Any]:
    """The runner and opponent at the end of the stage before this run's first, from curriculum.init_from."""
    previous = curriculum.previous_stage(cfg)
    source = Path(cfg.curriculum.init_from)
    step = curriculum.number(cfg, previous)
    ckpt = Checkpointer(source / "stage_checkpoints", keep=None)
    try:
        if step not in ckpt.all_steps():
            raise config.ConfigError(f"curriculum.init_from: {source} has no checkpoint of the end of stage "
                                     f"{previous} (expected {source / 'stage_checkpoints' / str(step)})")
        try:
            runner, opponent, meta = _restore(setup, init, ckpt, step)
        except CheckpointError as e:
            raise config.ConfigError(f"curriculum.init_from: {source}'s stage {previous} checkpoint does not fit "
                                     f"this run (seeds, num_envs, buffer, networks, env): {e}") from None
    finally:
        ckpt.close()
    print(f"continuing from {source}, end of stage {meta['stage']} ({int(runner.env_steps[0])} env steps)",
          file=sys.stderr)
    return runner, opponent


def load_actor(cfg: DictConfig, run_dir: Path, step: int | None = None):
    """(setup, env_params, actor_params, opponent, step) from a run's checkpoint (default: the latest),
    or from a policy directory (`jaxpursuit.policy`): the evaluation env params of the last stage the run
    trains, and A's and B's actors, one per seed."""
    setup = Setup.create(cfg)
    init, _ = setup.make_train()
    if policy.is_policy_dir(run_dir) and not (run_dir / "checkpoints").exists():
        if step is not None:
            raise config.ConfigError(f"checkpoint: {run_dir} is a policy directory; it holds one policy, no steps")
        template = {"actor": jax.eval_shape(init, setup.keys(), setup.stages[0].env_params).agent.actor_params,
                    "opponent": jax.eval_shape(setup.opponent_template)}
        actor, opponent, step = policy.load(run_dir, template)
        actor, opponent = jax.tree.map(jnp.asarray, (actor, opponent))
        return setup, setup.stages[-1].eval_params, actor, opponent, step
    ckpt = Checkpointer(run_dir / "checkpoints", keep=cfg.train.keep_checkpoints)
    try:
        runner, opponent, meta = _restore(setup, init, ckpt, step)
    finally:
        ckpt.close()
    return setup, setup.stages[-1].eval_params, runner.agent.actor_params, opponent, meta["chunk"]


def _resolve(argv: Sequence[str]) -> DictConfig:
    cfg = config.load(argv)
    saved = Path(cfg.run.dir) / cfg.run.name / "config.yaml"
    if not cfg.resume or not saved.exists():
        return cfg
    # A resumed run keeps its saved config; the command line may only change the keys that are safe.
    old = OmegaConf.load(saved)
    resumed = config.load(argv, base=old.copy())
    for key in _flat_keys(resumed):
        if key not in RESUMABLE_KEYS and OmegaConf.select(resumed, key) != OmegaConf.select(old, key):
            raise config.ConfigError(f"{key}: cannot change on resume (run has {OmegaConf.select(old, key)!r}, "
                                     f"got {OmegaConf.select(resumed, key)!r}); start a new run.name instead")
    return resumed


def _flat_keys(cfg: DictConfig, prefix: str = "") -> list[str]:
    keys = []
    for k, v in cfg.items():
        full = f"{prefix}{k}"
        keys += _flat_keys(v, full + ".") if isinstance(v, DictConfig) else [full]
    return keys


COUNT_KEYS = ("env_steps", "updates", "episodes", "collisions_A", "collisions_B", "nonfinite_params", "nonfinite_obs")


class StopSignals:
    """Once installed (in the main thread), SIGINT and SIGTERM ask the run to stop at the next chunk
    boundary instead of killing it; the first one puts the previous handlers back, so a second one acts
    at once (Ctrl-C twice: KeyboardInterrupt, leaving the last complete checkpoint)."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.received: str | None = None
        self._previous: dict = {}

    def install(self) -> None:
        if threading.current_thread() is threading.main_thread():  # elsewhere Python refuses handlers
            self._previous = {s: signal.signal(s, self._handle) for s in self.SIGNALS}

    def restore(self) -> None:
        for s, handler in self._previous.items():
            signal.signal(s, handler)
        self._previous = {}

    def _handle(self, signum: int, frame: object) -> None:
        self.received = signal.Signals(signum).name
        self.restore()
        print(f"\n{self.received}: saving a checkpoint after this chunk, then stopping (again: stop at once)",
              file=sys.stderr)

    def requested(self) -> bool:
        """Whether to stop now; over several processes, whether any of them was signalled (all agree,
        so that none waits in a collective for the others)."""
        asked = self.received is not None
        if jax.process_count() > 1:
            from jax.experimental import multihost_utils

            asked = bool(np.any(multihost_utils.process_allgather(np.int32(asked))))
        return asked


class Diverged(RuntimeError):
    """Training produced a non-finite loss, parameter or observation; the message names the chunk and what."""


def _nonfinite(rec: dict) -> list[str]:
    """What in a metrics line is not finite: losses and other means by name, parameters and observations
    by their count of non-finite entries (summed over seeds)."""
    bad = [k for k, v in rec.items() if isinstance(v, float) and not math.isfinite(v) and k not in TIMING_KEYS]
    for key, what in (("nonfinite_params", "network parameters"), ("nonfinite_obs", "observations")):
        total = sum(rec["per_seed"][key]) if "per_seed" in rec else rec[key]
        if total:
            bad.append(f"{what} ({int(total)} non-finite entries)")
    return bad


def _chunk_record(m: dict, chunk: int, stage: str) -> dict:
    """A metrics.jsonl line from the chunk's per-seed metrics: the values of one seed, or for several
    their mean and, under "per_seed", each seed's."""
    rec = {"chunk": chunk, "stage": stage}
    seeds = len(m["env_steps"])
    for k, v in m.items():
        one_count = k == "env_steps" or (k in COUNT_KEYS and seeds == 1)  # env_steps is the same for all seeds
        rec[k] = int(v[0]) if one_count else float(v.mean())
    if seeds > 1:
        rec["per_seed"] = {k: [int(x) if k in COUNT_KEYS else float(x) for x in v] for k, v in m.items()
                           if k != "env_steps"}
    return rec


def _plot_learning_curve(run_dir: Path, bar: tqdm) -> None:
    from jaxpursuit import plotting  # matplotlib is imported only when a stage ends

    try:
        plotting.learning_curves([run_dir], run_dir / "plots" / "learning_curve.png", labels=[run_dir.name])
    except Exception as e:  # a figure must never cost the run: say so and go on
        bar.write(f"warning: could not draw {run_dir / 'plots' / 'learning_curve.png'}: {e}")


def run(cfg: DictConfig, stop_after_chunks: int | None = None, progress: bool = True) -> dict:
    """Train as `cfg` says; returns the summary (also written to summary.json). `stop_after_chunks`
    ends the session early after that many chunks in total, as a kill would (used by tests)."""
    wall0 = time.perf_counter()
    run_dir = Path(cfg.run.dir) / cfg.run.name
    ckpt = Checkpointer(run_dir / "checkpoints", keep=cfg.train.keep_checkpoints)
    try:  # whatever ends the run (its end, a signal, Diverged, a bad checkpoint, any error) closes both
        if ckpt.latest_step() is not None and not cfg.resume:
            raise config.ConfigError(f"run.name: {run_dir} already holds a run; pass resume=true to continue it "
                                     "or choose another run.name")
        stage_ckpt = Checkpointer(run_dir / "stage_checkpoints", keep=None)  # each stage's end, kept for init_from
        try:
            return _train(cfg, run_dir, ckpt, stage_ckpt, stop_after_chunks, progress, wall0)
        finally:
            stage_ckpt.close()
    finally:
        ckpt.close()


def _train(cfg: DictConfig, run_dir: Path, ckpt: Checkpointer, stage_ckpt: Checkpointer,
           stop_after_chunks: int | None, progress: bool, wall0: float) -> dict:
    if cfg.train.debug_nans:  # every jitted op checks its outputs and raises at the first NaN (slow)
        jax.config.update("jax_debug_nans", True)
    has_ckpt = ckpt.latest_step() is not None
    run_dir.mkdir(parents=True, exist_ok=True)
    primary = parallel.is_primary()  # of several processes, only process 0 writes the run's files
    setup = Setup.create(cfg)
    t = cfg.train
    init, train_chunk = setup.make_train()
    keys = setup.keys()
    updates_per_iter = jnp.int32(t.updates_per_iter)
    log = MetricsLog(run_dir / "metrics.jsonl")

    traces = []

    def counted(*args):
        traces.append(1)  # runs once per compilation (at trace time)
        return train_chunk(*args)

    mesh = setup.mesh
    if mesh is None:
        chunk_fn = jax.jit(counted, donate_argnums=0)
    else:
        shardings = parallel.runner_shardings(jax.eval_shape(init, keys, setup.stages[0].env_params), mesh)
        chunk_fn = jax.jit(counted, donate_argnums=0, out_shardings=(shardings, parallel.replicated(0, mesh)))

    def replicate(tree):
        """`tree` replicated on the mesh (as the chunk's replicated outputs are); as it is on one device."""
        return tree if mesh is None else parallel.put(tree, parallel.replicated(tree, mesh))

    def placed(runner, *rest):
        """The chunk's arguments on the mesh: the runner's per-env arrays split, the rest replicated."""
        return (runner if mesh is None else parallel.put(runner, shardings), *replicate(rest))
    evaluator = jax.jit(setup.make_evaluator(cfg.eval.episodes))

    state = {"chunk": 0, "stage_index": 0, "stage_chunks": 0, "stages": [], "train_s": 0.0, "compile_s": 0.0,
             "wall_s": 0.0, "compilations": 0}
    # until a self-play stage begins; on the mesh, as every array a checkpoint holds must be
    opponent = replicate(setup.opponent_template())
    if has_ckpt:
        runner, opponent, state = _restore(setup, init, ckpt, None)
        if primary:
            log.truncate(state["chunk"])
        print(f"resumed {run_dir} at chunk {state['chunk']} ({int(runner.env_steps[0])} env steps)",
              file=sys.stderr)
    else:
        if cfg.curriculum.init_from is not None:
            runner, opponent = _continue_from(setup, init, cfg)
            # the counters go on from the earlier run; its steps are not this run's throughput
            state.update(start_env_steps=int(runner.env_steps[0]), start_updates=int(runner.agent.updates[0]))
        else:
            runner = jax.jit(init, out_shardings=None if mesh is None else shardings)(keys, setup.stages[0].env_params)
        if primary:
            write_text_atomic(run_dir / "config.yaml", config.to_yaml(cfg))
            log.path.unlink(missing_ok=True)
    session = {"train_s": 0.0, "compile_s": 0.0}

    steps_per_chunk = t.num_envs * t.iters_per_chunk
    chunks_per_stage = [config.stage_chunks(s.env_steps, t) for s in setup.stages]
    bar = tqdm(total=sum(chunks_per_stage) * steps_per_chunk, initial=state["chunk"] * steps_per_chunk, unit="step",
               unit_scale=True, dynamic_ncols=True, disable=not (progress and primary), desc=cfg.run.name)

    def save() -> None:
        ckpt.save(state["chunk"], setup.stored(runner, opponent), {
            **state, "train_s": state["train_s"] + session["train_s"],
            "compile_s": state["compile_s"] + session["compile_s"],
            "wall_s": state["wall_s"] + time.perf_counter() - wall0,
            "compilations": state["compilations"] + len(traces)})

    stopped = None  # why this session ends before the run does: "stop_after_chunks" or a signal's name
    signals = StopSignals()
    signals.install()
    try:
        while state["stage_index"] < len(setup.stages) and stopped is None:
            stage = setup.stages[state["stage_index"]]
            if state["stage_chunks"] == 0:  # the stage begins (a resume mid-stage keeps the saved opponent)
                if stage.self_play:  # B becomes a frozen copy of A as it is now
                    opponent = jax.tree.map(jnp.copy, runner.agent.actor_params)
                if stage.reset_buffer and (state["stage_index"] > 0 or cfg.curriculum.init_from is not None):
                    buffer = runner.buffer  # fresh arrays each: the chunk donates its inputs, one buffer twice fails
                    runner = runner.replace(buffer=buffer.replace(pos=jnp.zeros_like(buffer.pos),
                                                                  size=jnp.zeros_like(buffer.size)))
            while state["stage_chunks"] < chunks_per_stage[state["stage_index"]]:
                if stop_after_chunks is not None and state["chunk"] >= stop_after_chunks:
                    stopped = "stop_after_chunks"
                    break
                if signals.requested():
                    stopped = signals.received or "a signal to another process"
                    break
                t0 = time.perf_counter()
                args = placed(runner, stage.env_params, opponent, stage.hyper, updates_per_iter)
                if not traces:  # compile ahead, timed apart; a Compiled refuses (never recompiles) a new shape
                    chunk_fn = chunk_fn.lower(*args).compile()
                    session["compile_s"] += time.perf_counter() - t0
                    t0 = time.perf_counter()
                runner, metrics = chunk_fn(*args)
                metrics = jax.device_get(metrics)
                seconds = time.perf_counter() - t0
                session["train_s"] += seconds
                state["chunk"] += 1
                state["stage_chunks"] += 1
                rec = _chunk_record(metrics, state["chunk"], stage.name)
                rec.update(time_s=seconds, env_steps_per_s=setup.seeds * steps_per_chunk / seconds,  # all seeds
                           updates_per_s=setup.seeds * rec["updates"] / seconds)
                if primary:
                    log.append(rec)
                bad = _nonfinite(rec)
                if bad:  # stop before this chunk's state can reach a checkpoint
                    last = ckpt.latest_step()
                    raise Diverged(f"chunk {state['chunk']} (stage {stage.name}): {', '.join(bad)} not finite; "
                                   "training stopped. " + ("No checkpoint was written before it." if last is None
                                                           else f"The last good checkpoint, chunk {last}, is "
                                                           f"intact in {run_dir / 'checkpoints'}.") +
                                   " To find the cause: train.debug_nans=true (jax_debug_nans, slow).")
                bar.update(steps_per_chunk)
                bar.set_postfix(ep=rec["episodes"], ret=f"{rec['mean_return']:.1f}",
                                p1=f"{rec['time_ratio_A']:.2f}", alpha=f"{rec['alpha']:.3f}", refresh=False)
                last = state["stage_chunks"] == chunks_per_stage[state["stage_index"]]
                if state["chunk"] % t.checkpoint_every == 0 and not last:  # the stage's end saves after eval
                    save()
            if stopped is not None:
                break
            per_episode = evaluator(*replicate((runner.agent.actor_params, opponent, stage.eval_params,
                                                jax.random.key(cfg.eval.seed))))
            record = evaluate.summarise_seeds(per_episode)
            env_steps = int(runner.env_steps[0])
            state["stages"].append({"name": stage.name, "env_steps": env_steps, "eval": record})
            bar.write(f"stage {stage.name} done at {env_steps} env steps: {evaluate.format_record(record)}")
            number = curriculum.number(cfg, stage.name)
            if number is not None:  # the baseline's one stage is no curriculum stage to continue from
                stage_ckpt.save(number, setup.stored(runner, opponent), {"stage": stage.name, "run": str(run_dir)})
            if primary:
                write_json_atomic(run_dir / "results.json", state["stages"])
                write_text_atomic(run_dir / "results.md", evaluate.results_markdown(state["stages"]))
                _plot_learning_curve(run_dir, bar)
            state["stage_index"] += 1
            state["stage_chunks"] = 0
            save()
        if stopped not in (None, "stop_after_chunks") and ckpt.latest_step() != state["chunk"]:
            save()  # stopped by a signal: the chunk just finished is the one a resume continues from
    finally:  # also on Diverged, a second Ctrl-C (KeyboardInterrupt) or any error (run() closes the checkpoints)
        signals.restore()
        bar.close()

    train_s = state["train_s"] + session["train_s"]
    env_steps, updates = int(runner.env_steps[0]), int(runner.agent.updates[0])  # per seed
    summary = {
        "seeds": setup.seeds,
        "lr_per_seed": [float(f"{v:.7g}") for v in SAC.lr(runner.agent).reshape(-1)],  # as given, not float32's
        "devices": 1 if mesh is None else mesh.size,
        "processes": jax.process_count(),
        "envs_per_device": int(runner.obs.addressable_shards[0].data.shape[1]),
        "compilations": state["compilations"] + len(traces),
        "compile_s": state["compile_s"] + session["compile_s"],
        "wall_time_s": state["wall_s"] + time.perf_counter() - wall0,
        "env_steps": env_steps,
        "updates": updates,
        "env_steps_per_s": setup.seeds * (env_steps - state.get("start_env_steps", 0)) / train_s if train_s else 0.0,
        "updates_per_s": setup.seeds * (updates - state.get("start_updates", 0)) / train_s if train_s else 0.0,
        "complete": stopped is None,
        "chunks": state["chunk"],
        "interrupted": None if stopped == "stop_after_chunks" else stopped,  # the signal that stopped it, if any
        "stages": state["stages"],
    }
    if primary and state["stages"] and not stopped:
        write_json_atomic(run_dir / "eval.json", state["stages"][-1]["eval"])
    if primary:
        write_json_atomic(run_dir / "summary.json", summary)
    return summary


def main(argv: Sequence[str] | None = None) -> dict:
    try:
        cfg = _resolve(sys.argv[1:] if argv is None else argv)
    except config.ConfigError as e:
        raise SystemExit(f"config error: {e}") from None
    try:
        summary = run(cfg)
    except config.ConfigError as e:  # found only once the run directory is read (run.name taken, init_from)
        raise SystemExit(f"config error: {e}") from None
    except Diverged as e:
        raise SystemExit(f"diverged: {e}") from None
    except CheckpointError as e:
        raise SystemExit(f"checkpoint error: {e}") from None
    if summary["interrupted"]:  # the user asked to stop: a checkpoint holds the chunk reached; exit 0
        print(f"{summary['interrupted']}: stopped after chunk {summary['chunks']}, checkpoint saved in "
              f"{Path(cfg.run.dir) / cfg.run.name / 'checkpoints'}. Resume with: python -m jaxpursuit.train "
              f"run.dir={cfg.run.dir} run.name={cfg.run.name} resume=true", file=sys.stderr)
        return summary
    if summary["stages"]:  # the stage records laid out like the paper's Tables 2-4
        print(evaluate.results_markdown(summary["stages"]), end="")
    print(json.dumps({k: v for k, v in summary.items() if k != "stages"}))
    return summary


if __name__ == "__main__":
    main()
