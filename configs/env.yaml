# Simulator defaults. `static` options fix array shapes and modes (PursuitEnv constructor arguments);
# `params` are traced values (EnvParams), so changing them never recompiles. Units: m, s, rad, m/s, m/s^2.
# These values equal jaxpursuit.env.params.DEFAULTS (tests/test_configs.py keeps the two in step).
# The paper gives no numbers for weights, car lengths, arena or limits: the choices below are ours.

static:
  max_obstacles: 20       # obstacle slots per env (Table 1 uses at most 17)
  n_rays: 9               # lidar rays per car: ray 0 is the paper's front ray along psi (the one I2 uses), 8 more fan out in front
  max_steps: 500          # episode length M (50 s at dt = 0.1)
  obs_mode: egocentric    # "egocentric_near" adds the nearest surface all round; "paper" is eq (22); see jaxpursuit/env/observation.py
  shield_horizon: null    # steps over which the safety filter predicts a path (jaxpursuit/env/shield.py); null: 40 (4 s, braking from 10 m/s) or max_steps, whichever is fewer
  shield_mode: nearest    # what replaces an unsafe action: "nearest" safe one of a grid, or "backup" (the safest brake-and-turn)

params:
  # Indices and reward, eqs (6)-(8), (24), (25).
  w1: 1.0                 # weight of cos<v_A, v_B> in I1
  w2: 1.0                 # weight of cos<v_A, p_B - p_A> in I1
  w4: 1.0                 # distance penalty magnitude P_A
  d0: 5.0                 # keeps denominators of I1, I2 positive; I1 peaks at (w1 + w2) / d0 = 0.4
  k1: 2.5                 # I1 weight: at most 1.0 reward per step from the attack index
  k2: 0.5                 # I2 weight: -1.0 per step when at full speed onto an obstacle
  k3: 0.5                 # penalty weight
  collision_penalty: 50.0 # subtracted when A collides (about a trailing A's discounted future); 0 = the paper
  attack_angle: 0.5235987755982988  # alpha = 30 deg: half-angle of the attack sector (info and plots only)
  attack_dist: 5.0        # best attack point p0 lies this far behind the target along its psi
  # Levers against standoffs (0 = the paper's reward (25)); curriculum stages may set their own.
  k_rel: 0.0              # weight of B's attack index on A in A's reward: r -= k_rel k1 I1_B (1 = zero-sum in I1)
  stall_cost: 0.0         # per step at standstill, falling linearly to 0 at stall_speed
  stall_speed: 2.0        # m/s below which stall_cost applies
  capture_time: 2.0       # s that a car must hold the other in its attack sector within attack_dist: a capture
  capture_reward: 0.0     # > 0: a capture ends the episode, +this to A for its capture, -this for B's (0 = the paper)
  # Kinematic bicycle, eqs (1)-(5), both cars: a car 2.5 m between axles, 3 m across its disc.
  l_r: 1.25              # rear axle to the centre of mass
  l_f: 1.25              # front axle to the centre of mass
  dt: 0.1                 # time step, s
  a_min: -3.0             # acceleration limits (the action's first component is scaled to them)
  a_max: 3.0
  delta_min: -0.6         # about 34 deg of front-wheel steering
  delta_max: 0.6          # (the action's second component is scaled to [delta_min, delta_max])
  v_min: 0.0              # no reversing by default; set < 0 to allow it
  v_max: 10.0             # speed limit, m/s
  car_radius: 1.5         # collision disc
  # Arena: a 100 m x 100 m square whose bounds are walls (fits Table 1's 15 obstacles of up to 20 m).
  x_min: -50.0
  x_max: 50.0
  y_min: -50.0
  y_max: 50.0
  lidar_range: 25.0       # beyond this a ray reads inf (I2 = 0)
  lidar_fov: 3.141592653589793  # fan of the extra rays when n_rays > 1: the half plane in front (2 pi = all round)
  # Scene (Table 1, curriculum I). Size = a circle's diameter or a box's side (each side drawn apart).
  n_obstacles_min: 1      # obstacles per episode, drawn from [min, max] (a stage sets its own)
  n_obstacles_max: 3
  obstacle_size_min: 1.0  # obstacle sizes, drawn from [min, max] (a stage sets its own)
  obstacle_size_max: 4.0
  box_fraction: 0.5       # share of the obstacles that are boxes (the rest circles)
  start_size: 30.0        # side of the square, centred on the arena, where both cars start
  start_clearance: 2.0    # free margin between a car's start disc and any obstacle
  v_init_min: 0.0         # start speeds, drawn from [min, max]
  v_init_max: 5.0
  # Car B: probabilities of (straight, circle, random, policy) per episode, and its maneuvers.
  b_mix: [0.5, 0.5, 0.0, 0.0]  # B's kinds per episode (a stage sets its own)
  b_varying_prob: 0.5     # chance that a straight/circle B varies its speed
  b_speed_min: 3.0        # a scripted B's speeds, drawn from [min, max]
  b_speed_max: 7.0
  b_circle_radius_min: 10.0  # radii of a circling B, drawn from [min, max]
  b_circle_radius_max: 30.0
  b_maneuver_period_min: 4.0   # periods of the sinusoids of random maneuvering / varying speed
  b_maneuver_period_max: 20.0
  b_avoid: 1.0            # strength of B's avoidance layer (0 = off)
  b_avoid_dist: 8.0       # obstacles and walls closer than this to the look-ahead point push B away
  b_avoid_lookahead: 1.0  # seconds of travel to the look-ahead point
  # The safety filter (jaxpursuit/env/shield.py), switched by value (no recompilation): true replaces an
  # action whose predicted path would hit an obstacle or wall by the nearest safe one.
  shield: false           # A's actions
  shield_b: false         # B's actions (its policy, scripted maneuvers or a controller alike)
  shield_penalty: 0.0     # subtracted from A's reward per step its filter replaces its action
  shield_margin: 0.1      # m: the clearance beyond the car's disc that a predicted path must keep
  start_check: false      # true: each car starts where the filter certifies a way out (its drawn heading
                          # turned, or the slowest start speed, where the drawn one has none); see docs/environment.md
