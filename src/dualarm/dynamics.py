"""Agent dynamics: the unicycle (3.1)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from dualarm.angles import cos_sin


def unicycle(P: jax.Array, u: jax.Array, omega: jax.Array) -> jax.Array:
    """(3.1): ``x' = u cos θ, y' = u sin θ, θ' = ω`` for poses P (N, 3)."""
    cos_t, sin_t = cos_sin(P[:, 2])
    return jnp.stack([u * cos_t, u * sin_t, omega], axis=1)
