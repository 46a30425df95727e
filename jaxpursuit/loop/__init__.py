"""The fused training loop (pure core): the jitted chunk of act, env step, replay add and SAC updates
(`fused`), and the opponent league it draws B from (`league`)."""
