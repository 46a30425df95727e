# Soft Actor-Critic (the paper's section III.A, eqs (13)-(21), Algorithm 1). Override as sac.<key>=value.
batch_size: 256        # m in Algorithm 1 line 15: transitions per gradient step
hidden: [256, 256]     # hidden widths of the actor and of each critic
lr: 1.0e-3             # Adam step of critics, actor and temperature (lambda_Q = lambda_pi = lambda); ours, not the
                       # usual 3e-4 (an early stage I probe, not committed); compare with seeds=3 sweep.sac.lr=[...]
gamma: 0.99            # discount
tau: 0.005             # Polyak rate of the target networks (Algorithm 1 lines 19-20)
target_entropy: null   # H-bar of eq (21); null = -|A| = -2 (a stage may set its own, Algorithm 1 line 7)
init_alpha: 1.0        # initial temperature
grad_clip: null        # global-norm gradient clipping; null = off
target_policy: false   # Algorithm 1 line 20: a Polyak-averaged target actor draws a' for the critic target
# Constrained SAC (jaxpursuit/agents/constrained_sac.py): A's collisions per episode held to a budget by a
# learned Lagrange multiplier and a cost critic. null = plain SAC.
cost_budget: null      # the share of episodes A may end in a collision (e.g. 0.01)
lagrange_lr: 1.0       # the multiplier's step per crash beyond the budget (reward units per crash)
init_lagrange: 0.0     # its starting value
