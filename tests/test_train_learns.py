"""Training learns: a short stage I run beats the untrained policy on the same fixed-seed episodes.
(Its own file so that the test runner can give it a worker of its own beside tests/test_train.py.)"""

import jax

from jaxpursuit import config, metrics
from jaxpursuit.experiment import parallel
from jaxpursuit.experiment.setup import Setup
from jaxpursuit.jobs import host_loop


def test_short_stage_one_run_learns(tmp_path):
    """A small budget on stage I already beats the untrained policy on the same fixed-seed episodes."""
    cfg = config.load(LEARN + [f"run.dir={tmp_path}", "run.name=learn"])
    summary = host_loop.run(cfg, progress=False)
    trained = summary["stages"][0]["eval"]
    # the untrained actor, from the run's own programs (kept for its shape: nothing compiles again)
    setup = Setup.create(cfg)
    stage = setup.stages[0]
    fresh = parallel.committed(jax.jit(setup.programs().init)(setup.keys(), stage.env_params), None)
    per_episode = jax.jit(setup.evaluator(cfg.eval.episodes))(fresh.agent.actor_params, setup.opponent_template(),
                                                              stage.eval_params, jax.random.key(cfg.eval.seed))
    untrained = metrics.summarise_seeds(per_episode)
    print("untrained", untrained, "trained", trained)
    assert trained["A"]["mean_return"] > untrained["A"]["mean_return"] + LEARN_RETURN_MARGIN
    assert trained["A"]["collision_rate"] < untrained["A"]["collision_rate"] - LEARN_COLLISION_MARGIN


LEARN = ["env.max_obstacles=4", "sac.hidden=[64,64]", "sac.batch_size=128", "train.num_envs=8",
         "train.iters_per_chunk=500", "train.total_env_steps=40000", "train.learning_starts=2000",
         "train.buffer_size=40000", "train.checkpoint_every=100", "eval.episodes=50"]
# What 40k env steps of stage I show on any CPU: the return rises and the crashes fall, by far more than these
# margins (return -32.5 -> 24.2 and collisions 80% -> 2% on an AMD EPYC; the float sums of other CPUs take
# another trajectory). Its time ratio P1 need not move yet (53% -> 51% there), so it is not asserted.
LEARN_RETURN_MARGIN = 20.0
LEARN_COLLISION_MARGIN = 0.3
