"""Angle helpers shared by the fields and the laws."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def wrap_angle(a: jax.Array) -> jax.Array:
    """Wrap to (−π, π]."""
    w = jnp.pi - jnp.mod(jnp.pi - a, 2.0 * jnp.pi)
    return jnp.where(w <= -jnp.pi, w + 2.0 * jnp.pi, w)  # mod may round up to 2π


def thesis_sign(x: jax.Array) -> jax.Array:
    """sgn of (4.3): +1 for x ≥ 0, −1 for x < 0 (so sgn(0) = +1, unlike ``numpy.sign``)."""
    return jnp.where(x >= 0, 1.0, -1.0)


def safe_atan2(y: jax.Array, x: jax.Array) -> jax.Array:
    """atan2 that returns 0 when both arguments are exactly zero (IEEE gives ±π for −0.0)."""
    both_zero = (x == 0) & (y == 0)
    return jnp.where(both_zero, 0.0, jnp.arctan2(y, jnp.where(both_zero, 1.0, x)))
