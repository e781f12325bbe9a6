"""Agent dynamics: the unicycle (3.1)."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def unicycle(P: jax.Array, u: jax.Array, omega: jax.Array) -> jax.Array:
    """(3.1): ``x' = u cos θ, y' = u sin θ, θ' = ω`` for poses P (N, 3)."""
    return jnp.stack([u * jnp.cos(P[:, 2]), u * jnp.sin(P[:, 2]), omega], axis=1)
