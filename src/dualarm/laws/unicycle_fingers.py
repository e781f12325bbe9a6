"""Unicycle fingertips (not in the thesis; its §6.3 asks for a non-holonomic finger): each
fingertip a planar unicycle ``ẋ = v cos θ, ẏ = v sin θ, θ̇ = ω`` driven by the same φ_i as (5.3).

* **Speed**: the holonomic velocity of (5.3) projected on the heading h = (cos θ, sin θ),
  ``v_i = −K_i ∇φ_i·h``, so ``φ̇_i = ∇φ_i·(v_i h) = −K_i (∇φ_i·h)² ≤ 0``: φ_i never increases,
  and the constraint set {φ_i < 1}, inside which every factor of G_i is positive, is never left.
* **Turning**: ``ω_i = K_ω e_i σ_i`` with e_i the angle from h to −∇φ_i — folded to the nearer
  end of that line when the tip may reverse, as the end effectors' hybrid law does
  (:func:`~dualarm.laws.hybrid.fold_to_axis`) — and ``σ_i = s²/(s² + s_0²)`` of the holonomic
  speed ``s = K_i ‖∇φ_i‖``: where −∇φ_i has no direction (the goal, a saddle) the tip stops
  turning instead of chasing it, and ω is continuous there (0 at ∇φ_i = 0, no NaN).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from dualarm.angles import cos_sin, safe_atan2
from dualarm.arrays import Array
from dualarm.fields.holonomic import FingerSystem
from dualarm.laws.gradient import finger_velocities
from dualarm.laws.hybrid import fold_to_axis


class UnicycleGains(NamedTuple):
    """The unicycles' turning, per finger (a JAX pytree)."""

    K_omega: Array  # (F,) rad/s per rad of heading error
    still_speed: Array  # (F,) s_0 (m/s): the turning fades below about this holonomic speed
    reverse: Array  # (F,) bool: steer to the line of −∇φ_i (drive either way), not its ray


class UnicycleInputs(NamedTuple):
    v: jax.Array  # (F,) forward speed along the heading (m/s)
    omega: jax.Array  # (F,) turning rate (rad/s)


def unicycle_inputs(fs: FingerSystem, gains: UnicycleGains, states: jax.Array) -> UnicycleInputs:
    """``(v, ω)`` of every fingertip at states (F, 3) = (x, y, θ) in the hand frame."""
    u = finger_velocities(fs, states[:, :2], jnp.eye(2))  # (5.3)'s −K ∇φ_i
    c, s = cos_sin(states[:, 2])
    v = u[:, 0] * c + u[:, 1] * s
    err = safe_atan2(c * u[:, 1] - s * u[:, 0], v)  # from h to −∇φ_i, in (−π, π]
    err = jnp.where(gains.reverse, fold_to_axis(err), err)
    speed_sq = u[:, 0] ** 2 + u[:, 1] ** 2
    fade = speed_sq / (speed_sq + gains.still_speed**2)
    return UnicycleInputs(v=v, omega=gains.K_omega * err * fade)


def unicycle_rates(fs: FingerSystem, gains: UnicycleGains, states: jax.Array) -> jax.Array:
    """``(ẋ, ẏ, θ̇)`` of every fingertip, (F, 3)."""
    v, omega = unicycle_inputs(fs, gains, states)
    c, s = cos_sin(states[:, 2])
    return jnp.stack([v * c, v * s, omega], axis=1)
