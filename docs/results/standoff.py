"""How the shipped policy's stage VI evaluation episodes end: how many run to the time limit, and in how
many of those both cars stand (under 0.5 m/s over the last 10 s).

    python docs/results/standoff.py      # writes docs/results/standoff-vi.json

The episodes are the evaluation's own (`eval.seed`, the run's last stage, A(VI) against A(V)), recorded
whole by jaxpursuit.viz.record.
"""

import json
from pathlib import Path

import jax

from jaxpursuit.runs import loading
from jaxpursuit.viz import record

SLOW, LAST_S = 0.5, 10.0

run = loading.load_actor("shipped")  # LoadedActor(setup, env_params, actor, opponent, step)
cfg = run.setup.cfg


def seed0(tree):
    return jax.tree.map(lambda x: x[0], tree)


episodes = record.record(run.setup.env, run.setup.agent.deterministic_action, seed0(run.actor),
                         run.env_params.replace(opponent_params=seed0(run.opponent)),
                         record.episode_keys(jax.random.key(cfg.eval.seed), cfg.eval.episodes))
last = int(round(LAST_S / float(run.env_params.dt)))
full = [e for e in episodes if e.steps == run.setup.env.max_steps]
standing = sum(bool((e.v[:, -last:].mean(axis=1) < SLOW).all()) for e in full)
out = {"command": "python docs/results/standoff.py", "policy": "shipped (jaxpursuit/policies/stageall-seed0)",
       "stage": run.setup.stages[-1].name, "episodes": len(episodes), "full_length": len(full),
       "both_standing": standing, "both_standing_share_of_full_length": standing / len(full),
       "slow_m_per_s": SLOW, "last_s": LAST_S}
path = Path(__file__).with_name("standoff-vi.json")
path.write_text(json.dumps(out, indent=2) + "\n")
print(json.dumps(out, indent=2))
