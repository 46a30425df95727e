protocol: league
stage: all
agent: sac
seed: 3
seeds: 2
resume: false
sweep: {}
run:
  name: near-all-s34
  dir: /tmp/runs
train:
  num_envs: 16
  total_env_steps: null
  updates_per_iter: 1
  learning_starts: 5000
  buffer_size: 400000
  iters_per_chunk: 500
  checkpoint_every: 10
  checkpoint_buffer: true
  keep_checkpoints: 2
  devices: 1
  debug_nans: false
  log:
  - jsonl
  wandb_mode: auto
  wandb_project: jaxpursuit
eval:
  episodes: 100
  seed: 12345
  validation_episodes: null
  validation_seed: 54321
  b_mix: null
  scene: null
  table4: V
league:
  max_snapshots: 8
  snapshots: null
  snapshot_every: 200000
  rule: hard
  power: 2.0
  newest_share: 0.2
  anchor_share: 0.3
  window: 200.0
  anchors:
    straight: 0.0
    circle: 0.0
    random: 1.0
    pure_pursuit: 1.0
    proportional_navigation: 1.0
    evasive: 1.0
sac:
  batch_size: 256
  hidden:
  - 256
  - 256
  lr: 0.001
  gamma: 0.99
  tau: 0.005
  target_entropy: null
  init_alpha: 1.0
  grad_clip: null
  target_policy: false
  cost_budget: null
  lagrange_lr: 1.0
  init_lagrange: 0.0
crossq:
  critic_hidden: null
  policy_delay: 3
  adam_b1: 0.5
  momentum: 0.99
  r_max: 3.0
  d_max: 5.0
  warmup: 10000
curriculum:
  progressive: true
  init_from: null
  stage_env_steps: null
  reset_buffer: false
  stages:
    I:
      b_mix:
      - 0.5
      - 0.5
      - 0.0
      - 0.0
      n_obstacles:
      - 1
      - 3
      obstacle_size:
      - 1.0
      - 4.0
      start_size: 30.0
      env_steps: 400000
      target_entropy: null
      collision_penalty: 10.0
      reset_buffer: null
      env: {}
      league: false
      until: null
      check_every: null
    II:
      b_mix:
      - 0.0
      - 0.0
      - 1.0
      - 0.0
      n_obstacles:
      - 2
      - 5
      obstacle_size:
      - 2.0
      - 5.0
      start_size: 40.0
      env_steps: 500000
      target_entropy: null
      collision_penalty: null
      reset_buffer: null
      env: {}
      league: false
      until: null
      check_every: null
    III:
      b_mix:
      - 0.0
      - 0.0
      - 1.0
      - 0.0
      n_obstacles:
      - 3
      - 10
      obstacle_size:
      - 3.0
      - 6.0
      start_size: 50.0
      env_steps: 600000
      target_entropy: null
      collision_penalty: null
      reset_buffer: null
      env: {}
      league: false
      until: null
      check_every: null
    IV:
      b_mix:
      - 0.0
      - 0.0
      - 1.0
      - 0.0
      n_obstacles:
      - 8
      - 15
      obstacle_size:
      - 4.0
      - 8.0
      start_size: 60.0
      env_steps: 800000
      target_entropy: null
      collision_penalty: 100.0
      reset_buffer: null
      env: {}
      league: false
      until: null
      check_every: null
    V:
      b_mix:
      - 0.0
      - 0.0
      - 0.0
      - 1.0
      n_obstacles:
      - 10
      - 17
      obstacle_size:
      - 4.0
      - 9.0
      start_size: 70.0
      env_steps: 800000
      target_entropy: null
      collision_penalty: null
      reset_buffer: null
      env: {}
      league: false
      until: null
      check_every: null
    VI:
      b_mix:
      - 0.0
      - 0.0
      - 0.0
      - 1.0
      n_obstacles:
      - 12
      - 15
      obstacle_size:
      - 6.0
      - 20.0
      start_size: 80.0
      env_steps: 1000000
      target_entropy: null
      collision_penalty: 100.0
      reset_buffer: true
      env:
        k_rel: 1.0
        stall_cost: 0.3
        v_min: 1.0
        v_init_min: 1.0
      league: true
      until: null
      check_every: null
env:
  max_obstacles: 20
  n_rays: 9
  max_steps: 500
  obs_mode: egocentric_near
  shield_horizon: null
  shield_mode: nearest
  w1: 1.0
  w2: 1.0
  w4: 1.0
  d0: 5.0
  k1: 2.5
  k2: 0.5
  k3: 0.5
  collision_penalty: 50.0
  attack_angle: 0.5235987755982988
  attack_dist: 5.0
  k_rel: 0.0
  stall_cost: 0.0
  stall_speed: 2.0
  capture_time: 2.0
  capture_reward: 0.0
  l_r: 1.25
  l_f: 1.25
  dt: 0.1
  a_min: -3.0
  a_max: 3.0
  delta_min: -0.6
  delta_max: 0.6
  v_min: 0.0
  v_max: 10.0
  car_radius: 1.5
  x_min: -50.0
  x_max: 50.0
  y_min: -50.0
  y_max: 50.0
  lidar_range: 25.0
  lidar_fov: 3.141592653589793
  n_obstacles_min: 1
  n_obstacles_max: 3
  obstacle_size_min: 1.0
  obstacle_size_max: 4.0
  box_fraction: 0.5
  start_size: 30.0
  start_clearance: 2.0
  v_init_min: 0.0
  v_init_max: 5.0
  b_mix:
  - 0.5
  - 0.5
  - 0.0
  - 0.0
  b_varying_prob: 0.5
  b_speed_min: 3.0
  b_speed_max: 7.0
  b_circle_radius_min: 10.0
  b_circle_radius_max: 30.0
  b_maneuver_period_min: 4.0
  b_maneuver_period_max: 20.0
  b_avoid: 1.0
  b_avoid_dist: 8.0
  b_avoid_lookahead: 1.0
  shield: false
  shield_b: false
  shield_penalty: 0.0
  shield_margin: 0.1
dist:
  coordinator: null
  num_processes: 1
  process_id: null
