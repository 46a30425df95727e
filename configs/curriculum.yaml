# The progressive curriculum: the paper's Table 1, one entry per stage, trained in this order by
# `stage=all` (or a range `stage=II..IV`, or one stage `stage=III`). Override as
# curriculum.stages.<name>.<key>=value; add a stage (VII, ...) by config alone.
#   b_mix: per-episode probabilities of B's kinds (straight, circle, random, policy). A stage with
#          policy weight > 0 is a self-play stage: B is driven by a frozen copy of A's actor as it
#          was when the stage began (V: A after IV; VI: A after V; VII: A after VI, ...).
#   n_obstacles, obstacle_size: Table 1's ranges (size = a circle's diameter or a box's side, m).
#   start_size: side of the central square where both cars start; grows with the stages, as
#          section III.D has "larger random initial areas" from II on (our values).
#   env_steps: the stage's budget (curriculum.stage_env_steps overrides every stage's).
#   target_entropy: the stage's H-bar (Algorithm 1 line 7); null = sac.target_entropy.
#   collision_penalty: the stage's own (optional; absent = env.collision_penalty). Stage I keeps 10:
#          with 50 from the start A learns caution before pursuit, and chases less. IV and VI pay 100:
#          with 50, A crashes in 6% of IV's episodes, with 100 in 5% (docs/results/iv-crash100/).
#   reset_buffer: the stage's own (optional; absent = curriculum.reset_buffer). VI starts empty: V's
#          transitions show B as A after IV, not the new B.
#   env: the stage's own values of any other traced env.* field (optional), e.g.
#          curriculum.stages.V.env.v_min=2.0; shapes (max_obstacles, n_rays, ...) stay run-wide.
#   league: true makes it a league stage (optional; absent = false): B is drawn per episode from the
#          opponent league (the anchors, A's frozen copy from the stage's start and A's later snapshots,
#          by prioritized fictitious self-play; see league.* in train.yaml), and b_mix only says whom the
#          stage's evaluation plays (policy: A's copy from the stage's start). B one frozen copy
#          instead: curriculum.stages.VI.league=false (the paper's whole protocol: protocol=paper).
#   until: criteria that end the stage early (optional; absent = the whole budget), e.g.
#          [A.episode_ratio >= 0.95, A.time_ratio >= 0.9]: every check_every env steps (optional; absent =
#          5% of the budget, at least one chunk) the stage's evaluation on the validation episodes runs
#          (eval.validation_seed: what selects; never the test episodes, which are reported), and where all
#          are met the stage ends there. A figure is one of the eval record's (A.*, B.*, ties.*, standoff_rate,
#          mean_length; with seeds > 1 the seeds' mean). The budget stays the cap; nothing recompiles.
#   VI's env: k_rel 1 (A's reward also pays for B's attack index on A: zero-sum in I1), a stall cost of
#          0.3 per step at standstill and a speed floor of 1 m/s (v_min, v_init_min); with the paper's reward
#          (25) the self-play stages end in standoffs. A capture worth 100 that ends the episode
#          (env.capture_reward=100) was the default before; chosen on validation episodes over 3 seeds, VI
#          without it wins (docs/results.md#vi-on-validation-episodes). The paper's game, stages and
#          reward: protocol=paper (configs/protocols/paper.yaml).
progressive: true        # false: the non-progressive baseline - the selected stages' total budget spent
                         # directly in the last one's scene against random B (the paper's Figure 6)
init_from: null          # a run directory: a run starting at a later stage (stage=III) continues from that
                         # run's checkpoint at the end of the stage before (II): networks, optimisers, buffer
stage_env_steps: null    # every stage's budget in env steps; null = each stage's own env_steps
reset_buffer: false      # true empties the replay buffer at each stage change (Algorithm 1 keeps it)
stages:
  I:   {b_mix: [0.5, 0.5, 0.0, 0.0], n_obstacles: [1, 3],   obstacle_size: [1.0, 4.0],  start_size: 30.0, env_steps: 400000, target_entropy: null, collision_penalty: 10.0}
  II:  {b_mix: [0.0, 0.0, 1.0, 0.0], n_obstacles: [2, 5],   obstacle_size: [2.0, 5.0],  start_size: 40.0, env_steps: 500000, target_entropy: null}
  III: {b_mix: [0.0, 0.0, 1.0, 0.0], n_obstacles: [3, 10],  obstacle_size: [3.0, 6.0],  start_size: 50.0, env_steps: 600000, target_entropy: null}
  IV:  {b_mix: [0.0, 0.0, 1.0, 0.0], n_obstacles: [8, 15],  obstacle_size: [4.0, 8.0],  start_size: 60.0, env_steps: 800000, target_entropy: null, collision_penalty: 100.0}
  V:   {b_mix: [0.0, 0.0, 0.0, 1.0], n_obstacles: [10, 17], obstacle_size: [4.0, 9.0],  start_size: 70.0, env_steps: 800000, target_entropy: null}
  VI:  {b_mix: [0.0, 0.0, 0.0, 1.0], n_obstacles: [12, 15], obstacle_size: [6.0, 20.0], start_size: 80.0, env_steps: 1000000, target_entropy: null, reset_buffer: true, league: true, collision_penalty: 100.0,
         env: {k_rel: 1.0, stall_cost: 0.3, v_min: 1.0, v_init_min: 1.0}}
