"""The training job: the host loop around the jitted chunk, as named steps over one `LoopState`.

    run(cfg) -> summary
      Session.start        a fresh runner (or curriculum.init_from's), or the latest checkpoint's on resume
      for each stage:
        begin_stage        the replay buffer is emptied if the stage asks (a self-play stage's first chunk
                           adds a frozen copy of A to the league: the stage's B)
        for each chunk:
          run_chunk        one call of the jitted `train_chunk` (env steps and SAC updates); its metrics line
          watchdog         stop (Diverged) before a non-finite value reaches a checkpoint
          checkpoint       every train.checkpoint_every chunks
        end_stage          evaluate (eqs (30)-(33)), stage checkpoint, results.json/md, learning and league curves
      table4               the final actor against eval.table4's stage's as B (the paper's Table 4)
      summary              summary.json: counters, timings, XLA's compilations of each program, stage records

Per chunk the host syncs once: it updates the progress bar and appends a line to `runs/<name>/metrics.jsonl`.
`resume=true` continues from the last complete checkpoint with the same RNG stream and buffer, so a resumed
run equals an uninterrupted one. SIGINT/SIGTERM stop at the next chunk boundary with a checkpoint. XLA's own
compile events count the compilations of each program (`CompileCounter`): a stage change that recompiled
the chunk would show as a second `train_chunk`, a second run of one shape in one process as none.
"""

from __future__ import annotations

import dataclasses
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
from tqdm import tqdm

from jaxpursuit import config
from jaxpursuit.agents.sac import SAC
from jaxpursuit.config import curriculum
from jaxpursuit.experiment import parallel, resources
from jaxpursuit.experiment.compile_counter import PROGRAMS, CompileCounter
from jaxpursuit.experiment.setup import Setup, Stage
from jaxpursuit.jobs import eval_record
from jaxpursuit.jobs.chunk_metrics import TIMING_KEYS, Diverged, chunk_record, nonfinite
from jaxpursuit.jobs.loop_state import LoopState
from jaxpursuit.jobs.stop_signals import StopSignals
from jaxpursuit.loop import league
from jaxpursuit.loop.fused import RunnerState
from jaxpursuit.metrics import figure, summarise_seeds
from jaxpursuit.report import tables
from jaxpursuit.runs import loading, loggers
from jaxpursuit.runs.atomic import write_json_atomic, write_text_atomic
from jaxpursuit.runs.checkpoint import Checkpointer
from jaxpursuit.runs.metrics_log import MetricsLog

__all__ = ["TIMING_KEYS", "Diverged", "LoopState", "Session", "run"]
OTHER = "other"  # compilations of anything but the named programs (small eager ops on the host side)


class Session:
    """One process's part of a run: the jitted programs, the runner and opponent it trains, the loop
    state, the run directory's files. Its methods are the loop's named steps (see the module doc)."""

    def __init__(self, cfg: config.Config, run_dir: Path, ckpt: Checkpointer, stage_ckpt: Checkpointer,
                 counter: CompileCounter, progress: bool) -> None:
        self.cfg, self.run_dir, self.ckpt, self.stage_ckpt, self.counter = cfg, run_dir, ckpt, stage_ckpt, counter
        self.wall0 = time.perf_counter()
        self.primary = parallel.is_primary()  # of several processes, only process 0 writes the run's files
        self.setup = Setup.create(cfg)
        self.mesh = self.setup.mesh
        programs = self.setup.programs()
        t = cfg.train
        self.steps_per_chunk = t.num_envs * t.iters_per_chunk
        self.chunks_per_stage = [config.stage_chunks(s.env_steps, t) for s in self.setup.stages]
        self.updates_per_iter = self.setup.updates_per_iter()
        self.log = MetricsLog(run_dir / "metrics.jsonl")
        self.loggers: loggers.RunLoggers | None = None  # train.log's TensorBoard and W&B, opened by `start`
        if self.mesh is None:
            self.shardings = None
            self.init = jax.jit(programs.init)
            self.chunk_fn = jax.jit(programs.chunk, donate_argnums=0)
        else:
            self.shardings = parallel.runner_shardings(self.setup.runner_shapes, self.mesh)
            self.init = jax.jit(programs.init, out_shardings=self.shardings)
            self.chunk_fn = jax.jit(programs.chunk, donate_argnums=0,
                                    out_shardings=(self.shardings, parallel.replicated(0, self.mesh)))
        self.evaluate = jax.jit(programs.evaluate)  # of the test episodes; the validation ones' where as many
        episodes = config.episode_set(cfg.eval, config.VALIDATION)[1]
        self.evaluate_validation = (self.evaluate if episodes == cfg.eval.episodes
                                    else jax.jit(self.setup.evaluator(episodes)))
        self.state = LoopState()
        self.earlier = LoopState()  # the totals of the sessions before this one
        self.runner: RunnerState | None = None
        self.opponent: Any = None
        self.bar: tqdm | None = None
        self.progress = progress

    # -- placing arguments on the mesh (nothing to do on one device) --

    def replicate(self, tree: Any) -> Any:
        """`tree` replicated on the mesh (as the chunk's replicated outputs are); as it is on one device."""
        return tree if self.mesh is None else parallel.put(tree, parallel.replicated(tree, self.mesh))

    def placed(self, runner: RunnerState, *rest: Any) -> tuple:
        """The chunk's arguments on the mesh: the runner's per-env arrays split, the rest replicated."""
        return (runner if self.mesh is None else parallel.put(runner, self.shardings), *self.replicate(rest))

    # -- the named steps --

    def start(self) -> None:
        """A fresh runner (or the end of curriculum.init_from's previous stage), or on resume the latest
        checkpoint's runner, opponent and loop state."""
        if self.cfg.train.debug_nans:  # every jitted op checks its outputs and raises at the first NaN (slow)
            jax.config.update("jax_debug_nans", True)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.opponent = parallel.committed(self.replicate(self.setup.opponent_template()), self.mesh)  # B's, for now
        if self.ckpt.latest_step() is not None:
            restored = loading.restore(self.setup, self.ckpt, None, sharded=True)
            self.runner, self.opponent = restored.runner, restored.opponent
            self.earlier = LoopState.from_meta(restored.meta)
            self.state = dataclasses.replace(self.earlier, stages=list(self.earlier.stages),
                                             stage_ends=list(self.earlier.stage_ends))
            if self.primary:
                self.log.truncate(self.state.chunk)
                self.loggers = self.open_loggers(start_step=int(self.runner.env_steps[0]))
            print(f"resumed {self.run_dir} at chunk {self.state.chunk} ({int(self.runner.env_steps[0])} env steps)",
                  file=sys.stderr)
            self.reopen_last_stage()
        else:
            if self.cfg.curriculum.init_from is not None:
                previous = self.cfg.previous_stage
                restored = loading.continue_from(self.setup, Path(self.cfg.curriculum.init_from), previous,
                                                 curriculum.number(self.cfg.curriculum, previous))
                self.runner, self.opponent = restored.runner, restored.opponent
                # the counters go on from the earlier run; its steps are not this run's throughput
                self.state.start_env_steps = int(self.runner.env_steps[0])
                self.state.start_updates = int(self.runner.agent.updates[0])
            else:
                runner = self.init(self.setup.keys(), self.setup.stages[0].env_params)
                self.runner = parallel.committed(runner, self.mesh)
            if self.primary:
                write_text_atomic(self.run_dir / "config.yaml", config.to_yaml(self.cfg))
                self.log.path.unlink(missing_ok=True)
                shutil.rmtree(self.run_dir / "tb", ignore_errors=True)  # a fresh run's curves start empty
                self.loggers = self.open_loggers()
        self.state.sessions = self.earlier.sessions + 1
        self.bar = tqdm(total=sum(self.chunks_per_stage) * self.steps_per_chunk,
                        initial=self.state.chunk * self.steps_per_chunk, unit="step", unit_scale=True,
                        dynamic_ncols=True, disable=not (self.progress and self.primary), desc=self.cfg.run.name)

    def reopen_last_stage(self) -> None:
        """On resume of a complete run whose last stage's budget is now larger (train.total_env_steps or
        curriculum.stage_env_steps raised), that stage trains on to it: its record is dropped from the loop
        state and the run's files (results.json/md, eval.json), to be made again at its new end. A stage
        that ended on its until criteria stays ended, and so does every stage before the last (their
        budgets stay those they trained with)."""
        s, stages = self.state, self.setup.stages
        if (s.stage_index != len(stages) or not s.stages or len(s.stage_ends) != len(s.stages)
                or s.stages[-1].get("until", {}).get("met")):
            return
        start = s.stage_ends[-2]["env_steps"] if len(s.stage_ends) > 1 else s.start_env_steps
        trained = (s.stage_ends[-1]["env_steps"] - start) // self.steps_per_chunk
        if self.chunks_per_stage[-1] <= trained:
            return
        s.stages.pop()
        s.stage_ends.pop()
        s.stage_index, s.stage_chunks = len(stages) - 1, trained
        if self.primary:  # a session cut before the stage's new end leaves no record of its old one
            self.write_results()
            (self.run_dir / "eval.json").unlink(missing_ok=True)
        print(f"stage {stages[-1].name} trains on from {trained * self.steps_per_chunk} to "
              f"{self.chunks_per_stage[-1] * self.steps_per_chunk} env steps", file=sys.stderr)

    def write_results(self) -> None:
        """results.json and results.md: the finished stages' records so far."""
        write_json_atomic(self.run_dir / "results.json", self.state.stages)
        write_text_atomic(self.run_dir / "results.md", tables.results_markdown(self.state.stages))

    def open_loggers(self, start_step: int | None = None) -> loggers.RunLoggers:
        c = self.cfg
        return loggers.RunLoggers(c.train, self.run_dir, c.seed, c.seeds, config.as_dict(c), start_step=start_step)

    def begin_stage(self, stage: Stage) -> None:
        """At a stage's first chunk (a resume mid-stage keeps the saved buffer): the buffer is emptied
        where the stage asks. (A self-play stage's frozen copy of A joins the league in its first chunk.)"""
        if self.state.stage_chunks:
            return
        if stage.reset_buffer and (self.state.stage_index > 0 or self.cfg.curriculum.init_from is not None):
            buffer = self.runner.buffer  # fresh arrays each: the chunk donates its inputs, one buffer twice fails
            self.runner = self.runner.replace(buffer=buffer.replace(pos=jnp.zeros_like(buffer.pos),
                                                                    size=jnp.zeros_like(buffer.size)))

    def run_chunk(self, stage: Stage) -> dict:
        """One jitted chunk; its metrics line (appended to metrics.jsonl) with its throughput. The time
        XLA spent compiling during the call counts as compile time, not as training."""
        compiling = self.counter.total_seconds()
        t0 = time.perf_counter()
        first = stage.self_play and self.state.stage_chunks == 0  # the stage's B: A as it is now
        league_params = stage.league.replace(snapshot_now=jnp.bool_(first))
        args = self.placed(self.runner, stage.env_params, league_params, stage.hyper, self.updates_per_iter)
        self.runner, metrics = self.chunk_fn(*args)
        if first:
            self.opponent = self.setup.newest_snapshot(self.runner)
        metrics = jax.device_get(metrics)
        seconds = max(time.perf_counter() - t0 - (self.counter.total_seconds() - compiling), 1e-9)
        self.state.train_s += seconds
        self.state.chunk += 1
        self.state.stage_chunks += 1
        rec = chunk_record(metrics, self.state.chunk, stage.name)
        seeds = self.setup.seeds
        rec.update(time_s=seconds, env_steps_per_s=seeds * self.steps_per_chunk / seconds,  # all seeds
                   updates_per_s=seeds * rec["updates"] / seconds)
        if self.primary:
            self.log.append(rec)
            self.loggers.chunk(rec)
        return rec

    def watchdog(self, rec: dict, stage: Stage) -> None:
        """Stop before this chunk's state can reach a checkpoint where anything in it is not finite."""
        bad = nonfinite(rec)
        if not bad:
            return
        last = self.ckpt.latest_step()
        raise Diverged(f"chunk {self.state.chunk} (stage {stage.name}): {', '.join(bad)} not finite; training "
                       "stopped. " + ("No checkpoint was written before it." if last is None else
                                      f"The last good checkpoint, chunk {last}, is intact in "
                                      f"{self.run_dir / 'checkpoints'}.") +
                       " To find the cause: train.debug_nans=true (jax_debug_nans, slow).")

    def show(self, rec: dict) -> None:
        self.bar.update(self.steps_per_chunk)
        self.bar.set_postfix(ep=rec["episodes"], ret=f"{rec['mean_return']:.1f}", p1=f"{rec['time_ratio_A']:.2f}",
                             alpha=f"{rec['alpha']:.3f}", refresh=False)

    def evaluation(self, stage: Stage, split: str = config.TEST, params: Any = None, opponent: Any = None) -> dict:
        """The deterministic policy's eval record on the stage's evaluation params (or `params`, against
        `opponent`), over the test episodes (what is reported) or the validation ones (what selects)."""
        seed, _ = config.episode_set(self.cfg.eval, split)
        evaluate = self.evaluate if split == config.TEST else self.evaluate_validation
        per_episode = evaluate(*self.replicate((self.runner.agent.actor_params,
                                                self.opponent if opponent is None else opponent,
                                                stage.eval_params if params is None else params, jax.random.key(seed))))
        return summarise_seeds(per_episode)

    def until_met(self, stage: Stage) -> dict | None:
        """A check of the stage's `until` criteria (on the seeds' mean record of the validation episodes):
        the record where all are met, else None. It reads the runner and changes nothing, so a stage that
        goes on trains as one without criteria would."""
        record = self.evaluation(stage, config.VALIDATION)
        met = all(c.met(record) for c in stage.spec.until)
        shown = ", ".join(f"{c.path} {figure(record, c.path):.3g}" for c in stage.spec.until)
        self.bar.write(f"stage {stage.name} check at {int(self.runner.env_steps[0])} env steps: {shown}: "
                       + ("met, the stage ends" if met else "not yet"))
        return record if met else None

    def end_stage(self, stage: Stage, record: dict | None = None) -> None:
        """Evaluate the deterministic policy on the stage's evaluation params, on the test episodes (`eval`,
        reported) and the validation ones (`validation`: `record`, where an until check just made it), keep a
        stage checkpoint (for curriculum.init_from), write results.json/md and the curves, and checkpoint."""
        early = record is not None
        validation = self.evaluation(stage, config.VALIDATION) if record is None else record
        record = self.evaluation(stage)
        env_steps = int(self.runner.env_steps[0])
        entry = {"name": stage.name, "env_steps": env_steps, "eval": record, "validation": validation}
        if stage.spec.until:  # checks come every `every` chunks before the budget's last
            every = config.check_chunks(stage.spec, self.cfg.train)
            budget = self.chunks_per_stage[self.state.stage_index]
            entry["until"] = {"criteria": [str(c) for c in stage.spec.until], "met": early,
                              "read": {c.path: figure(validation, c.path) for c in stage.spec.until},
                              "checks": (self.state.stage_chunks if early else budget - 1) // every,
                              "stage_env_steps": self.state.stage_chunks * self.steps_per_chunk,
                              "budget_env_steps": budget * self.steps_per_chunk}
        self.state.stages.append(entry)
        self.state.stage_ends.append({"name": stage.name, "wall_s": self.totals().wall_s, "env_steps": env_steps,
                                      "updates": int(self.runner.agent.updates[0])})
        self.bar.write(f"stage {stage.name} done at {env_steps} env steps"
                       + (" (its until criteria met)" if early else "") + f": {tables.format_record(record)}")
        if stage.spec.number is not None:  # the baseline's one stage is no curriculum stage to continue from
            self.stage_ckpt.save(stage.spec.number, self.setup.stored(self.runner, self.opponent),
                                 {"stage": stage.name, "run": str(self.run_dir)})
        if self.primary:
            self.write_results()
            self.plot_curves()
            self.loggers.evaluation(entry, f"eval/{stage.name}")
            for name in ("learning_curve", "league"):
                self.loggers.figure(f"curves/{name}", self.run_dir / "plots" / f"{name}.png", env_steps)
        self.state.stage_index += 1
        self.state.stage_chunks = 0
        self.save()

    def plot_curves(self) -> None:
        from jaxpursuit.report import curves  # matplotlib is imported only when a stage ends

        for warning in curves.run_curves(self.run_dir, league.member_names(self.cfg.league.max_snapshots)):
            self.bar.write(f"warning: {warning}")

    def table4(self) -> dict | None:
        """The paper's Table 4 comparison at the end of a complete run: the final actor as A against the
        actor at the end of stage eval.table4 as B, on the final stage's evaluation episodes and scene;
        None where this run did not train that stage or ends with it."""
        name = self.cfg.eval.table4
        trained = [s.name for s in self.setup.stages]
        if name is None or name not in trained or trained[-1] == name:
            return None
        number = curriculum.number(self.cfg.curriculum, name)
        versus, _, _ = loading.restore_actor(self.setup, self.stage_ckpt, number)
        last = self.setup.stages[-1]
        params = last.eval_params.replace(b_mix=jnp.asarray(eval_record.POLICY_B, jnp.float32))
        record, validation = (self.evaluation(last, split, params, versus) for split in config.SPLITS)
        self.bar.write(f"Table 4: the final actor against A after {name} as B: {tables.format_record(record)}")
        return {"name": "table4", "versus": f"A after {name}", "scene": last.name,
                "env_steps": int(self.runner.env_steps[0]), "eval": record, "validation": validation}

    def totals(self) -> LoopState:
        """The loop state with this session's compilations and wall time added to the earlier ones'."""
        counts = {**dict.fromkeys(PROGRAMS, 0), **self.earlier.compilations}  # 0: none compiled
        for name, n in self.counter.counts.items():
            key = name if name in PROGRAMS else OTHER
            counts[key] = counts.get(key, 0) + n
        return dataclasses.replace(self.state, compilations=counts,
                                   compile_s=self.earlier.compile_s + self.counter.total_seconds(),
                                   wall_s=self.earlier.wall_s + time.perf_counter() - self.wall0)

    def save(self) -> None:
        """A checkpoint of the runner, the opponent and the loop state at the current chunk."""
        self.ckpt.save(self.state.chunk, self.setup.stored(self.runner, self.opponent),
                       dataclasses.asdict(self.totals()))

    def train(self, stop_after_chunks: int | None, signals: StopSignals) -> str | None:
        """The loop over stages and chunks; returns why it stopped early ("stop_after_chunks" or a
        signal's name), None when the run is complete."""
        stages = self.setup.stages
        while self.state.stage_index < len(stages):
            stage = stages[self.state.stage_index]
            self.begin_stage(stage)
            budget = self.chunks_per_stage[self.state.stage_index]
            every = config.check_chunks(stage.spec, self.cfg.train) if stage.spec.until else None
            met = None
            while self.state.stage_chunks < budget:
                if stop_after_chunks is not None and self.state.chunk >= stop_after_chunks:
                    return "stop_after_chunks"
                if signals.requested():
                    if self.ckpt.latest_step() != self.state.chunk:
                        self.save()  # the chunk just finished is the one a resume continues from
                    return signals.received or "a signal to another process"
                rec = self.run_chunk(stage)
                self.watchdog(rec, stage)
                self.show(rec)
                # the last chunk's check is the stage's own evaluation; a met check ends the stage here, and a
                # resume from an earlier checkpoint makes the same checks at the same chunks
                if every and self.state.stage_chunks % every == 0 and self.state.stage_chunks < budget:
                    met = self.until_met(stage)
                    if met is not None:
                        self.bar.update((budget - self.state.stage_chunks) * self.steps_per_chunk)
                        break
                if self.state.chunk % self.cfg.train.checkpoint_every == 0 and self.state.stage_chunks < budget:
                    self.save()  # the stage's end saves after its evaluation
            self.end_stage(stage, met)
        return None

    def summary(self, stopped: str | None) -> dict:
        """summary.json (written by process 0), and eval.json of the last stage of a complete run."""
        state = self.totals()
        env_steps, updates = int(self.runner.env_steps[0]), int(self.runner.agent.updates[0])  # per seed
        seeds, train_s = self.setup.seeds, state.train_s
        summary = {
            "seeds": seeds,
            "lr_per_seed": [float(f"{v:.7g}") for v in SAC.lr(self.runner.agent).reshape(-1)],  # as given
            "sweep": self.setup.sweep,
            "devices": 1 if self.mesh is None else self.mesh.size,
            "processes": jax.process_count(),
            "envs_per_device": int(self.runner.obs.addressable_shards[0].data.shape[1]),
            "sessions": state.sessions,
            "compilations": state.compilations,  # XLA's compile events, per program, over all sessions
            "compile_s": state.compile_s,
            "wall_time_s": state.wall_s,
            "env_steps": env_steps,
            "updates": updates,
            "env_steps_per_s": seeds * (env_steps - state.start_env_steps) / train_s if train_s else 0.0,
            "updates_per_s": seeds * (updates - state.start_updates) / train_s if train_s else 0.0,
            "complete": stopped is None,
            "chunks": state.chunk,
            "interrupted": None if stopped == "stop_after_chunks" else stopped,  # the signal that stopped it
            "stages": state.stages,
            "stage_ends": state.stage_ends,
        }
        if stopped is None:
            table4 = self.table4()
            if table4 is not None:
                summary["table4"] = table4
                if self.primary:
                    self.loggers.evaluation(table4, "table4")
        if self.primary:
            if state.stages and not stopped:
                write_json_atomic(self.run_dir / "eval.json", state.stages[-1]["eval"])
            write_json_atomic(self.run_dir / "summary.json", summary)
        return summary


def run(cfg: config.Config, stop_after_chunks: int | None = None, progress: bool = True) -> dict:
    """Train as `cfg` says; returns the summary (also written to summary.json). `stop_after_chunks`
    ends the session early after that many chunks in total, as a kill would (used by tests)."""
    resources.check_resources(cfg)  # devices, processes (joined first), memory: before anything is opened
    loggers.check(cfg.train)  # train.log's packages and W&B login, likewise
    run_dir = Path(cfg.run.dir) / cfg.run.name
    eval_record.check_training_may_use(run_dir)
    ckpt = Checkpointer(run_dir / "checkpoints", keep=cfg.train.keep_checkpoints)
    stage_ckpt = session = None
    signals = StopSignals()
    try:  # whatever ends the run (its end, a signal, Diverged, a bad checkpoint, any error) closes everything
        if ckpt.latest_step() is not None and not cfg.resume:
            raise config.ConfigError(f"run.name: {run_dir} already holds a run; pass resume=true to continue it, "
                                     "another run.name, or overwrite=true to replace it")
        stage_ckpt = Checkpointer(run_dir / "stage_checkpoints", keep=None)  # each stage's end, kept for init_from
        with CompileCounter(PROGRAMS, others=True) as counter:
            session = Session(cfg, run_dir, ckpt, stage_ckpt, counter, progress)
            session.start()
            signals.install()
            stopped = session.train(stop_after_chunks, signals)
            return session.summary(stopped)
    finally:
        signals.restore()
        if session is not None and session.bar is not None:
            session.bar.close()
        if session is not None and session.loggers is not None:
            session.loggers.close()
        if stage_ckpt is not None:
            stage_ckpt.close()
        ckpt.close()
