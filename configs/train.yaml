# Training run defaults. Every key can be overridden on the command line: `python -m jaxpursuit.train
# stage=I train.num_envs=64 seed=3 run.name=demo env.k1=2.0`. env.<field> keys come from configs/env.yaml
# (its static and params sections, flattened) and sac.<key> from configs/sac.yaml.
protocol: league       # the game and curriculum as a named preset (configs/protocols/): league (this project's)
                       # or paper (the paper as written); overrides go on top (docs/protocol.md)
stage: I               # the stage(s) to train: a name from configs/curriculum.yaml (Table 1), "all", or "II..IV"
agent: sac             # the learner: sac, or crossq (batch-renormalised critics, no target nets; configs/crossq.yaml)
seed: 0                # seeds the networks, the envs and the exploration noise
seeds: 1               # K > 1 trains seeds seed .. seed+K-1 side by side in one jitted program (vmap)
sweep: {}              # per-seed values of traced learner keys, e.g. seeds=3 sweep.sac.lr=[3e-4,1e-3,3e-3]:
                       # sac.lr, sac.gamma, sac.tau, sac.target_entropy, train.updates_per_iter (docs/training.md)
resume: false          # continue runs/<name> from its last complete checkpoint

run:
  name: null           # null = "stage<stage>-seed<seed>" ("stageall-paper-seed0" for protocol=paper, "-baseline"
                       # for curriculum=none, "-seeds<first>-<last>" for seeds > 1)
  dir: runs            # run directories live here: runs/<name>/{config.yaml, metrics.jsonl, checkpoints/, ...}

train:
  num_envs: 16               # envs stepped in parallel (CPU default; thousands on a GPU, see bench/)
  total_env_steps: null      # budget of a single-stage run (null: the stage's env_steps), rounded up to whole chunks
  updates_per_iter: 1        # SAC gradient steps per iteration (replay ratio = updates_per_iter / num_envs)
  learning_starts: 5000      # env steps of uniform random actions before the first update
  buffer_size: 400000        # replay capacity in transitions
  iters_per_chunk: 500       # iterations per jitted lax.scan chunk: metrics, progress and checkpoints come per chunk
  checkpoint_every: 10       # chunks between checkpoints (one is always written at the end)
  checkpoint_buffer: true    # include the replay buffer, so that a resumed run equals an uninterrupted one
  keep_checkpoints: 2        # how many recent checkpoints to keep
  devices: 1                 # data parallel: "auto" = every device (of every process, with dist below); the
                             # envs and each SAC batch are split across them (num_envs and sac.batch_size must divide)
  debug_nans: false          # a non-finite loss, parameter or observation always stops the run naming the chunk
                             # and what; true also turns on jax_debug_nans to find the op that made it (slow)
  log: [jsonl]               # where metrics go: metrics.jsonl always, plus tensorboard (runs/<name>/tb/, extra
                             # ".[tensorboard]") and/or wandb (extra ".[wandb]"), e.g. train.log=[jsonl,tensorboard]
  wandb_mode: auto           # auto: online when logged in to W&B, else offline (runs/<name>/wandb/); offline; online
  wandb_project: jaxpursuit  # the W&B project

dist:                  # several processes (hosts) in one run: each runs this command with its own process_id
  coordinator: null    # "host:port" of process 0 (needed when num_processes > 1)
  num_processes: 1     # 1 = one process; N joins N processes with jax.distributed.initialize; "auto" = detect
  process_id: null     # this process's rank, 0 .. num_processes-1

league:               # the opponent league of a league stage (curriculum.stages.<name>.league=true; jaxpursuit/loop/league.py)
  max_snapshots: 8     # static: slots for frozen snapshots of A's actor in the pool (the shape; values change freely)
  snapshots: null      # slots in use, 1 .. max_snapshots; null = all
  snapshot_every: 200000  # env steps between snapshots of A in a league stage (at least one chunk)
  rule: hard           # PFSP priority from A's recent win rate w: hard (1 - w)^power, variance w (1 - w), uniform
  power: 2.0           # the exponent of the hard rule
  newest_share: 0.2    # of the draws, to the newest snapshot
  anchor_share: 0.3    # of the draws, to the anchors below (by their priorities), so that A never forgets them
  window: 200.0        # episodes against a member over which its outcome counts fade (by 1 - 1/window each)
  anchors:             # the fixed members and their base weights (0 = not in the pool; with env.obs_mode=paper
                       # the controllers, which read egocentric observations, are left out)
    straight: 0.0
    circle: 0.0
    random: 1.0
    pure_pursuit: 1.0
    proportional_navigation: 1.0
    evasive: 1.0

eval:                  # two disjoint sets of episodes, each with the deterministic policy (tanh of the mean):
                       # test episodes for every reported figure (stage records, Table 4, league, matrix) and
                       # validation episodes for everything that selects (until criteria, variants, checkpoints)
  episodes: 100        # test episodes of the end-of-stage evaluation and the evaluation jobs
  seed: 12345          # the test episodes' seed, the same for every run, so runs compare on the same episodes
  validation_episodes: null  # validation episodes (until checks, each stage's `validation` record); null = eval.episodes
  validation_seed: 54321    # their seed, never eval.seed: the two sets share no episode
  b_mix: null          # B's kinds (straight, circle, random, policy) in the evaluation; null = the stage's own
  scene: null          # a stage name whose obstacles and start area the evaluation uses; null = the stage's own
  table4: V            # the paper's Table 4: at the end of a run, the final actor as A against this stage's final
                       # actor as B (the last stage's scene, eval.episodes episodes); written to summary.json
