"""Counter-based uniforms for `reset`, drawn from one integer hash of the key.

A reset needs a few hundred random numbers. On CPU each `jax.random` call lowers to a threefry
loop costing ~100 us whatever its size, so drawing them call by call made auto-reset dearer than the
step itself. Here the key's words are hashed once into a seed and the i-th number is
lowbias32(lowbias32(i * golden + s1) ^ s2) (Wellons' 32-bit finaliser, full avalanche), then its top 24
bits scaled to [0, 1): plain vectorised integer arithmetic, deterministic in the key, and with
distinct keys from `jax.random.split` giving unrelated streams.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

_GOLDEN = 0x9E3779B9


def lowbias32(x: jax.Array) -> jax.Array:
    """Wellons' 32-bit integer finaliser (full avalanche), elementwise on uint32."""
    x = x ^ (x >> 16)
    x = x * jnp.uint32(0x7FEB352D)
    x = x ^ (x >> 15)
    x = x * jnp.uint32(0x846CA68B)
    return x ^ (x >> 16)


def key_words(key: jax.Array) -> jax.Array:
    """The uint32 words of a typed or raw (uint32) PRNG key."""
    if jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        key = jax.random.key_data(key)
    return key.reshape(-1).astype(jnp.uint32)


def bits(key: jax.Array, n: int) -> jax.Array:
    """n uint32 words, a deterministic function of `key`."""
    words = key_words(key)
    s1, s2 = jnp.uint32(0x243F6A88), jnp.uint32(0x85A308D3)
    for i in range(words.shape[0]):  # static: 2 words for threefry keys, 4 for rbg
        s1 = lowbias32(s1 ^ words[i])
        s2 = lowbias32(s2 + words[i] + s1)
    idx = jnp.arange(n, dtype=jnp.uint32)
    return lowbias32(lowbias32(idx * jnp.uint32(_GOLDEN) + s1) ^ s2)


def uniforms(key: jax.Array, n: int) -> jax.Array:
    """n float32 numbers uniform in [0, 1), a deterministic function of `key`."""
    return (bits(key, n) >> 8).astype(jnp.float32) * jnp.float32(2.0**-24)


def split(key: jax.Array, n: int) -> jax.Array:
    """n new keys of the same kind as `key` (typed or raw) from the hash: a cheap stand-in for
    `jax.random.split` when a loop must hand every env a fresh key at every step."""
    words = key_words(key)
    data = bits(key, n * words.shape[0]).reshape(n, words.shape[0])
    if jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        return jax.random.wrap_key_data(data, impl=jax.random.key_impl(key))
    return data
