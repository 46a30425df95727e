"""bench.sac_throughput's yardstick of the update's own matmuls: every dot of an HLO module, with its shapes,
dimension numbers and FLOPs."""

import jax
import jax.numpy as jnp

from bench.sac_throughput import dots_case, hlo_dots


def test_the_dots_of_a_module_are_found_with_their_shapes_and_flops():
    def f(a, b, c, d):
        return jnp.tanh(a @ b).sum() + jnp.einsum("kij,kjl->kil", c, d).sum()

    args = (jnp.ones((4, 3)), jnp.ones((3, 5)), jnp.ones((2, 6, 7)), jnp.ones((2, 7, 8)))
    dots = hlo_dots(jax.jit(f).lower(*args).as_text(dialect="hlo"))
    assert sorted(dots) == sorted([((4, 3), (3, 5), (((1,), (0,)), ((), ()))),
                                   ((2, 6, 7), (2, 7, 8), (((2,), (1,)), ((0,), (0,))))])
    run, flops = dots_case(dots, n_updates=2)
    assert flops == 2 * 4 * 3 * 5 + 2 * 2 * 6 * 7 * 8
    assert jnp.isfinite(run())
