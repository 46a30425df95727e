"""Value checks beyond the schema's types: each failure raises ConfigError naming the key, on the host,
before anything compiles (positive sizes, batch <= capacity, budgets the int32 counters hold, the
league's shares, and the env's physics through `EnvParams` validation)."""

from __future__ import annotations

import dataclasses

from jaxpursuit.agents.sac import check_hyper
from jaxpursuit.config import curriculum
from jaxpursuit.config.errors import ConfigError, env_error, need
from jaxpursuit.config.resolved import Config
from jaxpursuit.config.schema import AGENTS, SWEEPABLE, DistConfig
from jaxpursuit.config.sections import env_param_values, stage_chunks, static_env_options, sweep_values
from jaxpursuit.env import PursuitEnv
from jaxpursuit.env import params as params_lib
from jaxpursuit.loop import league


def validate(cfg: Config) -> None:
    """Every value check of a merged config (ConfigError naming the key), of the stages it trains and of
    those it does not (a value that would be refused were its stage trained is refused now)."""
    try:
        stages, previous = list(cfg.stages), cfg.previous_stage
        trained = {s.name for s in stages}
        whole = dataclasses.replace(cfg, stage="all", curriculum=dataclasses.replace(cfg.curriculum, progressive=True))
        untrained = [s for s in whole.stages if s.name not in trained]
    except curriculum.CurriculumError as e:
        raise ConfigError(str(e)) from None
    validate_run(cfg, stages, previous)
    validate_dist(cfg.dist)
    validate_train(cfg, stages)
    validate_agent(cfg, stages)
    need(cfg.eval.episodes >= 1, "eval.episodes", "must be >= 1", cfg.eval.episodes)
    need(cfg.eval.validation_episodes is None or cfg.eval.validation_episodes >= 1, "eval.validation_episodes",
         "must be >= 1 or null (as many as eval.episodes)", cfg.eval.validation_episodes)
    need(cfg.eval.table4 is None or cfg.eval.table4 in curriculum.names(cfg.curriculum), "eval.table4",
         f"must be null or a stage of the curriculum {curriculum.names(cfg.curriculum)}", cfg.eval.table4)
    validate_league(cfg, stages)
    validate_env(cfg, stages, untrained)
    validate_checks(cfg, stages + untrained)


def validate_run(cfg: Config, stages: list[curriculum.StageSpec], previous: str | None) -> None:
    need(previous is None or cfg.curriculum.init_from is not None, "curriculum.init_from",
         f"is needed: stage {stages[0].name} continues from the end of stage {previous}; pass "
         f"curriculum.init_from=<the run directory that trained {previous}>", cfg.curriculum.init_from)
    need(previous is not None or cfg.curriculum.init_from is None, "curriculum.init_from",
         "applies only to a run that starts after the curriculum's first stage", cfg.curriculum.init_from)
    need(bool(cfg.run.name) and "/" not in cfg.run.name and cfg.run.name not in (".", ".."), "run.name",
         "must be a plain directory name", cfg.run.name)
    need(cfg.seeds >= 1, "seeds", "must be >= 1 (how many seeds train side by side)", cfg.seeds)
    # A PRNG key holds 32 bits of the seed: beyond them two seeds would give the same key.
    need(0 <= cfg.seed <= 2**32 - cfg.seeds, "seed", f"must lie in [0, 2**32 - seeds] = [0, {2**32 - cfg.seeds}]",
         cfg.seed)
    need(0 <= cfg.eval.seed < 2**32, "eval.seed", "must lie in [0, 2**32)", cfg.eval.seed)
    need(0 <= cfg.eval.validation_seed < 2**32, "eval.validation_seed", "must lie in [0, 2**32)",
         cfg.eval.validation_seed)
    need(cfg.eval.validation_seed != cfg.eval.seed, "eval.validation_seed",
         f"must differ from eval.seed ({cfg.eval.seed}): the validation set would overlap the test set",
         cfg.eval.validation_seed)


def validate_dist(d: DistConfig) -> None:
    n = d.num_processes
    need(n == "auto" or (isinstance(n, int) and not isinstance(n, bool) and n >= 1), "dist.num_processes",
         "must be 'auto' or a whole number >= 1", n)
    if isinstance(n, int) and n > 1:
        need(d.coordinator is not None and ":" in str(d.coordinator), "dist.coordinator",
             "must be 'host:port' of process 0 when dist.num_processes > 1", d.coordinator)
        need(d.process_id is not None and 0 <= d.process_id < n, "dist.process_id",
             f"must be this process's rank, 0 .. {n - 1}", d.process_id)


def validate_train(cfg: Config, stages: list[curriculum.StageSpec]) -> None:
    t = cfg.train
    for k in ("num_envs", "updates_per_iter", "buffer_size", "iters_per_chunk", "checkpoint_every",
              "keep_checkpoints"):
        need(getattr(t, k) >= 1, f"train.{k}", "must be >= 1", getattr(t, k))
    need(t.total_env_steps is None or t.total_env_steps >= 1, "train.total_env_steps", "must be >= 1 or null",
         t.total_env_steps)
    need(t.total_env_steps is None or len(stages) == 1, "train.total_env_steps",
         "sets the budget of a single-stage run; for several stages use curriculum.stage_env_steps",
         t.total_env_steps)
    total = sum(s.env_steps for s in stages)
    need(t.learning_starts >= 0, "train.learning_starts", "must be >= 0", t.learning_starts)
    need(t.learning_starts <= total, "train.learning_starts",
         f"must not exceed the run's budget of {total} env steps", t.learning_starts)
    need(t.num_envs <= t.buffer_size, "train.num_envs", f"must not exceed train.buffer_size={t.buffer_size}",
         t.num_envs)
    need(t.buffer_size < 2**31, "train.buffer_size", "must be < 2**31 (int32 ring-buffer indices)", t.buffer_size)
    budget = sum(stage_chunks(s.env_steps, t) * t.num_envs * t.iters_per_chunk for s in stages)
    budget_key = ("train.total_env_steps" if t.total_env_steps is not None else "curriculum.stage_env_steps"
                  if cfg.curriculum.stage_env_steps is not None else "curriculum.stages.<name>.env_steps")
    need(budget < 2**31 and budget // t.num_envs * t.updates_per_iter < 2**31, budget_key,
         f"gives a run of {budget} env steps ({budget // t.num_envs * t.updates_per_iter} updates); the int32 "
         "step and update counters hold < 2**31", budget)
    devices = t.devices
    need(devices == "auto" or (isinstance(devices, int) and not isinstance(devices, bool) and devices >= 1),
         "train.devices", "must be 'auto' or a whole number >= 1 (the machine's count is checked when training "
         "starts)", devices)


def validate_checks(cfg: Config, stages: list[curriculum.StageSpec]) -> None:
    t = cfg.train
    for stage in stages:
        need(stage.check_every is None or stage.check_every >= t.num_envs * t.iters_per_chunk,
             f"curriculum.stages.{stage.name}.check_every",
             f"must be null or at least one chunk (train.num_envs * train.iters_per_chunk = "
             f"{t.num_envs * t.iters_per_chunk} env steps)", stage.check_every)


def validate_agent(cfg: Config, stages: list[curriculum.StageSpec]) -> None:
    need(cfg.agent in AGENTS, "agent", f"is not a known agent; known: {', '.join(AGENTS)}", cfg.agent)
    q = cfg.crossq
    need(q.critic_hidden is None or (len(q.critic_hidden) >= 1 and all(h >= 1 for h in q.critic_hidden)),
         "crossq.critic_hidden", "must be null or a non-empty list of positive widths",
         None if q.critic_hidden is None else list(q.critic_hidden))
    need(q.policy_delay >= 1, "crossq.policy_delay", "must be >= 1", q.policy_delay)
    need(0 <= q.adam_b1 < 1, "crossq.adam_b1", "must lie in [0, 1)", q.adam_b1)
    need(0 <= q.momentum < 1, "crossq.momentum", "must lie in [0, 1)", q.momentum)
    need(q.r_max >= 1, "crossq.r_max", "must be >= 1", q.r_max)
    need(q.d_max >= 0, "crossq.d_max", "must be >= 0", q.d_max)
    need(q.warmup >= 0, "crossq.warmup", "must be >= 0", q.warmup)
    s = cfg.sac
    try:  # SAC's own bounds, one definition (agents.sac.HYPER_BOUNDS)
        check_hyper(batch_size=s.batch_size, hidden=list(s.hidden), lr=s.lr, gamma=s.gamma, tau=s.tau,
                    init_alpha=s.init_alpha, grad_clip=s.grad_clip, cost_budget=s.cost_budget,
                    lagrange_lr=s.lagrange_lr, init_lagrange=s.init_lagrange)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    need(s.cost_budget is None or cfg.agent == "sac", "sac.cost_budget",
         f"is constrained SAC's: it needs agent=sac, not agent={cfg.agent}", s.cost_budget)
    need(s.batch_size <= cfg.train.buffer_size, "sac.batch_size",
         f"must not exceed train.buffer_size={cfg.train.buffer_size}", s.batch_size)
    validate_sweep(cfg, stages)


def validate_sweep(cfg: Config, stages: list[curriculum.StageSpec]) -> None:
    for key, values in sweep_values(cfg.sweep).items():
        name = f"sweep.{key}"
        need(key in SWEEPABLE, name, "cannot differ between the seeds of one program: only the traced learner values "
             f"{', '.join(SWEEPABLE)} can (shapes such as sac.hidden, sac.batch_size or train.num_envs: compare them "
             "as separate runs, e.g. with python -m bench.time_to_target)", values)
        values = list(values) if isinstance(values, tuple) else values
        need(isinstance(values, list) and len(values) == cfg.seeds, name,
             f"must be a list of seeds={cfg.seeds} values, one per seed", values)
        if key == "train.updates_per_iter":
            need(all(isinstance(v, int) and not isinstance(v, bool) and v >= 1 for v in values), name,
                 "must hold whole numbers >= 1", values)
        elif key == "sac.target_entropy":
            need(all(isinstance(v, int | float) and not isinstance(v, bool) for v in values), name,
                 "must hold numbers", values)
            own = [st.name for st in stages if st.target_entropy is not None]
            need(not own, name, f"would be overridden by the stages' own target_entropy ({', '.join(own)})", values)
        else:
            field_name = key.split(".", 1)[1]
            for v in values:
                try:
                    check_hyper(**{field_name: v})
                except ValueError as e:
                    raise ConfigError(f"{name}: {e}") from None


def validate_league(cfg: Config, stages: list[curriculum.StageSpec]) -> None:
    lg, t = cfg.league, cfg.train
    need(lg.max_snapshots >= 1, "league.max_snapshots", "must be >= 1 (snapshot slots of the pool)",
         lg.max_snapshots)
    need(lg.max_snapshots <= 64, "league.max_snapshots", "must be <= 64 (each slot is an actor kept on device)",
         lg.max_snapshots)
    need(lg.snapshots is None or 1 <= lg.snapshots <= lg.max_snapshots, "league.snapshots",
         f"must be null or from 1 to league.max_snapshots={lg.max_snapshots}", lg.snapshots)
    need(lg.rule in league.RULES, "league.rule", f"must be one of {list(league.RULES)}", lg.rule)
    need(lg.power >= 0, "league.power", "must be >= 0", lg.power)
    for key in ("newest_share", "anchor_share"):
        need(0 <= getattr(lg, key) <= 1, f"league.{key}", "must lie in [0, 1]", getattr(lg, key))
    need(lg.newest_share + lg.anchor_share <= 1, "league.anchor_share",
         f"plus league.newest_share={lg.newest_share} must not exceed 1", lg.anchor_share)
    need(lg.window >= 1, "league.window", "must be >= 1 (episodes)", lg.window)
    for name, w in lg.anchors.items():
        need(name in league.ANCHORS, f"league.anchors.{name}", f"is no member of the pool; the anchors are "
             f"{list(league.ANCHORS)}", w)
        need(isinstance(w, (int, float)) and not isinstance(w, bool) and w >= 0 and w < float("inf"),
             f"league.anchors.{name}", "must be a finite weight >= 0", w)
    if not any(s.league for s in stages):
        return
    need(lg.anchor_share == 0 or sum(lg.anchors.values()) > 0, "league.anchors",
         f"are all 0 but league.anchor_share={lg.anchor_share} gives them a share of the draws",
         dict(lg.anchors))
    chunk = t.num_envs * t.iters_per_chunk
    need(lg.snapshot_every >= chunk, "league.snapshot_every", f"must be at least one chunk (train.num_envs x "
         f"train.iters_per_chunk = {chunk} env steps): a snapshot is taken at a chunk's end", lg.snapshot_every)


def validate_env(cfg: Config, stages: list[curriculum.StageSpec], untrained: list[curriculum.StageSpec] = ()) -> None:
    """The env's static options, and its values as each stage of `stages` sets them (and evaluates with);
    those of the `untrained` stages too, but not against this run's shapes (a stage I run may well have
    fewer obstacle slots than stage II draws)."""
    for name in curriculum.STAGE_FIELDS:
        given, default = getattr(cfg.env, name), params_lib.DEFAULTS[name]
        need(list(given) == list(default) if isinstance(given, tuple) else given == default, f"env.{name}",
             "is set per stage: change curriculum.stages.<name>.{b_mix, n_obstacles, obstacle_size, start_size} "
             "instead", given)
    try:  # a stand-in policy opponent: only its presence counts (the stages' b_mix may give it weight)
        env = PursuitEnv(**static_env_options(cfg.env), opponent_apply=lambda p, obs: obs[..., :2], opponent_params={})
    except ValueError as e:
        raise env_error(e) from None
    values = env_param_values(cfg.env)
    for stage in [*stages, *untrained]:
        slots = max(env.max_obstacles, int(stage.env_overrides["n_obstacles_max"])) if stage in untrained else None
        checker = env if slots is None else PursuitEnv(**{**static_env_options(cfg.env), "max_obstacles": slots},
                                                       opponent_apply=env.opponent_apply, opponent_params={})
        own = [(f"curriculum.stages.{stage.name}", stage.env_overrides)]
        for where, overrides in own + ([] if slots is not None else [("eval.b_mix / eval.scene",
                                                                       stage.eval_overrides)]):
            try:
                checker.check_params(**{**values, **overrides})
            except ValueError as e:
                raise ConfigError(f"{where}: {env_error(e)}") from None
