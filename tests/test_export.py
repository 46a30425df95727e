"""Export to .npz and the NumPy actor: the same deterministic action as the JAX actor, on real
observations, without importing JAX."""

import subprocess
import sys

import jax
import numpy as np
import pytest

from jaxpursuit import export
from jaxpursuit.agents import numpy_actor
from jaxpursuit.runs import loading


@pytest.fixture(scope="module")
def shipped(tmp_path_factory):
    out = export.main(["run=shipped", f"out={tmp_path_factory.mktemp('export') / 'policy.npz'}"])
    loaded = loading.load_actor("shipped")
    setup, env_params, actor = loaded.setup, loaded.env_params, loaded.actor
    return out, setup, env_params, jax.tree.map(lambda x: x[0], actor)


def test_numpy_actor_matches_the_jax_actor_on_env_observations(shipped):
    path, setup, env_params, actor = shipped
    keys = jax.random.split(jax.random.key(0), 256)
    obs, _ = jax.vmap(setup.env.reset, in_axes=(0, None))(keys, env_params)
    want = np.asarray(setup.agent.deterministic_action(actor, obs))
    got = numpy_actor.load(path).act(np.asarray(obs))
    assert got.dtype == np.float32 and got.shape == want.shape == (256, 2)
    np.testing.assert_allclose(got, want, atol=1e-5)
    assert np.std(want, axis=0).min() > 0.01  # the observations drive the actions: not a trivial match


def test_numpy_actor_maps_to_physical_units_and_checks_the_obs_size(shipped):
    pol = numpy_actor.load(shipped[0])
    accel, steer = pol.physical(np.array([[-1.0, 1.0], [1.0, -1.0], [0.0, 0.0]]))
    env_params = shipped[2]
    np.testing.assert_allclose(accel, [env_params.a_min, env_params.a_max, 0.5 * (env_params.a_min + env_params.a_max)])
    np.testing.assert_allclose(steer, [env_params.delta_max, env_params.delta_min, 0.0], atol=1e-7)
    assert pol.meta["obs_mode"] == "egocentric" and pol.meta["n_rays"] == "9"
    with pytest.raises(ValueError, match="last axis must be 21"):
        pol.act(np.zeros((3, 20)))
    with pytest.raises(SystemExit, match="seed: .* has 1 seed"):
        export.main(["run=shipped", f"out={shipped[0].parent / 'x.npz'}", "seed=4"])


def test_numpy_actor_runs_without_jax(shipped):
    code = ("import sys, numpy as np; from jaxpursuit.agents import numpy_actor as m; "
            f"p = m.load({str(shipped[0])!r}); a = p.act(np.zeros((4, p.obs_size))); "
            "assert a.shape == (4, 2); assert 'jax' not in sys.modules, 'jax was imported'")
    subprocess.run([sys.executable, "-c", code], check=True)
