# CrossQ (agent=crossq; jaxpursuit/agents/crossq.py): SAC's actor, temperature, replay and loop, with
# batch-renormalised critics, no target networks, and (s, a) and (s', a') through the critics in one pass.
# The rest comes from sac.* (batch_size, hidden, lr, gamma, target_entropy, init_alpha, grad_clip); sac.tau and
# sac.target_policy do not apply. Override as crossq.<key>=value.
critic_hidden: null    # the critics' widths; null = sac.hidden (the method's paper uses 2048; CPU cost grows as width^2)
policy_delay: 3        # critic updates per actor and temperature update (the paper's 3)
adam_b1: 0.5           # Adam's first-moment decay, all optimisers (the paper's 0.5)
momentum: 0.99         # of batch renormalisation's running mean and variance
r_max: 3.0             # batch renormalisation clips r to [1/r_max, r_max] and d to [-d_max, d_max]
d_max: 5.0             # (d's clip, with r_max above)
warmup: 10000          # updates of plain batch norm before r and d apply (short: a stage here is ~25k updates)
