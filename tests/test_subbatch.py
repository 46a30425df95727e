"""subbatch: where_some (fn where the predicate holds, else the default; the same under vmap whether no
env, a few (the gathered sub-batch) or more than the sub-batch holds (the overflow pass) need it),
in_rounds (the same in rounds) and min_over_groups (the min over the groups each env needs)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxpursuit.env.subbatch import where_some


def fn(op):
    x, scale = op
    return {"y": x * scale + 1.0, "n": jnp.sum(x > 0.0)}


def expected(pred, x, scale, default):
    y = np.where(pred[:, None], np.asarray(x) * scale + 1.0, default["y"])
    n = np.where(pred, np.sum(np.asarray(x) > 0.0, axis=-1), default["n"])
    return y, n


def batched_against_a_select(run, n_true):
    """32 envs, `n_true` of them needing fn: `run(pred, fn, default, operand)` under jit(vmap) gives
    exactly the select of fn and the default; the scale is an unbatched operand leaf."""
    rng = np.random.default_rng(n_true)
    x = jnp.asarray(rng.normal(size=(32, 3)), jnp.float32)
    pred = np.zeros(32, bool)
    pred[rng.choice(32, n_true, replace=False)] = True
    default = {"y": jnp.full((32, 3), -7.0), "n": jnp.full((32,), -1, jnp.int32)}
    out = jax.jit(jax.vmap(lambda p, x, d: run(p, fn, d, (x, jnp.float32(2.0)))))(jnp.asarray(pred), x, default)
    y, n = expected(pred, x, 2.0, {"y": -7.0, "n": -1})
    np.testing.assert_array_equal(np.asarray(out["y"]), y)
    np.testing.assert_array_equal(np.asarray(out["n"]), n)
    return x


@pytest.mark.parametrize("n_true", [0, 1, 3, 4, 5, 32])
def test_batched_equals_a_select(n_true):
    # divisor 8: a sub-batch of 4, so 5 and 32 take the overflow pass
    batched_against_a_select(where_some, n_true)


def test_unbatched_is_a_conditional_and_unbatched_default_broadcasts():
    x = jnp.array([1.0, -2.0, 3.0])
    default = {"y": jnp.zeros(3), "n": jnp.int32(0)}
    assert float(jax.jit(lambda p: where_some(p, fn, default, (x, 1.0))["y"][0])(True)) == 2.0
    assert float(jax.jit(lambda p: where_some(p, fn, default, (x, 1.0))["y"][0])(False)) == 0.0
    # batched predicate, shared default and operand
    pred = jnp.array([True, False, True, False])
    out = jax.vmap(lambda p: where_some(p, fn, default, (x, 1.0)))(pred)
    np.testing.assert_array_equal(np.asarray(out["n"]), [2, 0, 2, 0])


def test_nested_vmap_over_seeds_and_envs():
    rng = np.random.default_rng(1)
    x = jnp.asarray(rng.normal(size=(3, 16, 2)), jnp.float32)
    pred = jnp.asarray(rng.random((3, 16)) < 0.3)
    default = {"y": jnp.zeros((3, 16, 2)), "n": jnp.zeros((3, 16), jnp.int32)}
    inner = jax.vmap(lambda p, x, d: where_some(p, fn, d, (x, 3.0)))
    out = jax.jit(jax.vmap(inner))(pred, x, default)
    for s in range(3):
        y, n = expected(np.asarray(pred[s]), x[s], 3.0, {"y": 0.0, "n": 0})
        np.testing.assert_allclose(np.asarray(out["y"][s]), y, rtol=1e-6)
        np.testing.assert_array_equal(np.asarray(out["n"][s]), n)


@pytest.mark.parametrize("n_true", [0, 1, 4, 5, 13, 32])
def test_in_rounds_equals_a_select(n_true):
    # divisor 4: rounds of 8, so 13 takes two and 32 four
    from jaxpursuit.env.subbatch import in_rounds

    x = batched_against_a_select(lambda p, f, d, op: in_rounds(p, f, d, op, divisor=4), n_true)
    one = {"y": jnp.zeros(3), "n": jnp.int32(0)}  # unbatched: a conditional
    got = float(jax.jit(lambda p: in_rounds(p, fn, one, (x[0], 1.0))["y"][0])(True))
    assert got == pytest.approx(float(x[0, 0]) + 1.0)


def group_fn(group, shared):
    x, scale = shared
    return {"lo": jnp.min(group) * scale + x, "hi": -jnp.max(group)}


@pytest.mark.parametrize("divisor", [1, 3])
@pytest.mark.parametrize("extra", [0.0, 0.3, 1.0])
def test_min_over_groups_is_the_min_over_the_needed_groups(divisor, extra):
    """20 envs, 4 groups of 5 values each: the first group needed by all, each other by a share `extra` of
    the envs; under jit(vmap), in rounds of 20 (divisor 1) or 7 (3) items, exactly the min over each
    env's needed groups, and unbatched the same."""
    from jaxpursuit.env.subbatch import min_over_groups

    rng = np.random.default_rng(int(10 * extra) + divisor)
    groups = jnp.asarray(rng.normal(size=(20, 4, 5)), jnp.float32)
    x = jnp.asarray(rng.normal(size=(20,)), jnp.float32)
    needed = rng.random((20, 4)) < extra
    needed[:, 0] = True
    run = jax.jit(jax.vmap(lambda n, g, x: min_over_groups(n, group_fn, g, (x, jnp.float32(2.0)), divisor)))
    out = run(jnp.asarray(needed), groups, x)
    g = np.asarray(groups)
    lo = np.where(needed, g.min(axis=2) * 2.0 + np.asarray(x)[:, None], np.inf).min(axis=1)
    hi = np.where(needed, -g.max(axis=2), np.inf).min(axis=1)
    np.testing.assert_array_equal(np.asarray(out["lo"]), lo.astype(np.float32))
    np.testing.assert_array_equal(np.asarray(out["hi"]), hi.astype(np.float32))
    one = jax.jit(lambda n, g, x: min_over_groups(n, group_fn, g, (x, jnp.float32(2.0))))(
        jnp.asarray(needed[7]), groups[7], x[7])
    assert float(one["lo"]) == lo[7] and float(one["hi"]) == hi[7]
    none = jax.jit(lambda g, x: min_over_groups(jnp.zeros(4, bool), group_fn, g, (x, jnp.float32(2.0))))(
        groups[0], x[0])
    assert float(none["lo"]) == np.inf
