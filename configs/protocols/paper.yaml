# protocol=paper: the paper as written (docs/protocol.md lists every value, where the paper gives it and
# where it is silent; tests/test_protocols.py holds this file to that table). Applied over the defaults and
# under the command line: `python -m jaxpursuit.train stage=all protocol=paper [key=value ...]`.
# The mappings below replace the defaults' at the same keys; curriculum.stages is replaced whole, so no
# stage keeps a value of the league game (its own crash cost, env values, league or buffer reset).
env:
  obs_mode: paper         # the state (22): both cars' poses and speeds and one obstacle distance
  n_rays: 1               # (22) has one distance, d_vA along A's heading: the lidar's front ray
  collision_penalty: 0.0  # (25) is I_T + k3 P: no crash term
  k_rel: 0.0              # (8): A's reward reads A's indexes only
  stall_cost: 0.0
  capture_reward: 0.0
  v_min: 0.0              # no speed floor
  v_init_min: 0.0
sac:
  target_policy: true     # Algorithm 1 lines 2 and 20 keep a target policy network
curriculum:
  progressive: true
  reset_buffer: false     # Algorithm 1 line 3: one replay buffer, initialised once
  stages:                 # Table 1; V and VI: B is one frozen copy of A (after IV, then after V)
    I:   {b_mix: [0.5, 0.5, 0.0, 0.0], n_obstacles: [1, 3],   obstacle_size: [1.0, 4.0],  start_size: 30.0, env_steps: 400000, target_entropy: null}
    II:  {b_mix: [0.0, 0.0, 1.0, 0.0], n_obstacles: [2, 5],   obstacle_size: [2.0, 5.0],  start_size: 40.0, env_steps: 500000, target_entropy: null}
    III: {b_mix: [0.0, 0.0, 1.0, 0.0], n_obstacles: [3, 10],  obstacle_size: [3.0, 6.0],  start_size: 50.0, env_steps: 600000, target_entropy: null}
    IV:  {b_mix: [0.0, 0.0, 1.0, 0.0], n_obstacles: [8, 15],  obstacle_size: [4.0, 8.0],  start_size: 60.0, env_steps: 800000, target_entropy: null}
    V:   {b_mix: [0.0, 0.0, 0.0, 1.0], n_obstacles: [10, 17], obstacle_size: [4.0, 9.0],  start_size: 70.0, env_steps: 800000, target_entropy: null}
    VI:  {b_mix: [0.0, 0.0, 0.0, 1.0], n_obstacles: [12, 15], obstacle_size: [6.0, 20.0], start_size: 80.0, env_steps: 1000000, target_entropy: null}
