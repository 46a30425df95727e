"""Vectorisable sine and cosine for the per-step hot path.

XLA's CPU backend evaluates `sin` and `cos` element by element (about 8 ns each on the reference
2-core machine) and duplicates them into every fusion that consumes them, which made trigonometry the
largest cost of a step. `sincos` is plain arithmetic - Cody-Waite reduction by pi/2 and the classic
minimax polynomials of Cephes' sinf/cosf on [-pi/4, pi/4] - so XLA vectorises it; its error is below
4e-7 for |x| < 1e3 (tests/test_fastmath.py), ample for float32 physics. Angles here are bounded:
headings are wrapped and maneuver phases grow at most to omega * M * dt.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

_TWO_OVER_PI = 0.6366197723675814
# pi/2 split in three float32 parts so that k * part is exact for |k| < 2^12.
_PIO2_HI = 1.5703125
_PIO2_MID = 4.837512969970703125e-4
_PIO2_LO = 7.549789948768648e-8
_S1, _S2, _S3 = -1.6666654611e-1, 8.3321608736e-3, -1.9515295891e-4
_C1, _C2, _C3 = 4.166664568298827e-2, -1.388731625493765e-3, 2.443315711809948e-5


def sincos(x: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(sin x, cos x) in float32."""
    x = jnp.asarray(x, jnp.float32)
    k = jnp.round(x * _TWO_OVER_PI)
    r = ((x - k * _PIO2_HI) - k * _PIO2_MID) - k * _PIO2_LO
    z = r * r
    s = r + r * z * (_S1 + z * (_S2 + z * _S3))
    c = 1.0 - 0.5 * z + z * z * (_C1 + z * (_C2 + z * _C3))
    q = k.astype(jnp.int32) & 3
    sin = jnp.where(q == 0, s, jnp.where(q == 1, c, jnp.where(q == 2, -s, -c)))
    cos = jnp.where(q == 0, c, jnp.where(q == 1, -s, jnp.where(q == 2, -c, s)))
    return sin, cos


def sin(x: jax.Array) -> jax.Array:
    return sincos(x)[0]
