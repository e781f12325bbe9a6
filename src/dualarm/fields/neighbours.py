"""The sensing radius of the collision terms of (3.4) and the cell lists that make it O(N).

The thesis assumes every agent senses every other (G_i is a product over all j ≠ i). With a
sensing radius ``R`` (a *clearance*, metres from surface to surface) agent i only reacts to
the agents and obstacles whose clearance is below ``R``. Choice of this package (the thesis is
silent; docs/scale.md):

* the pair factor ``β = ‖q_i − q_j‖² − s²`` (``s`` the sum of radii) equals
  ``ρ = R (R + 2s)`` exactly where the clearance equals ``R``;
* it is replaced by ``ρ · c(β/ρ)`` with the C¹ clip ``c(u) = u`` for ``u ≤ ½``, the cubic
  Hermite blend ``½ + ½t + ½t² − ½t³`` (``t = 2u − 1``) on ``½ < u < 1`` and ``c = 1`` for
  ``u ≥ 1``. So near pairs (clearance ≲ 0.7 R) enter exactly as in (3.4), far pairs enter as the
  constant ρ, and the value and the gradient are continuous in between;
* the constant ``Σ_j log ρ_ij`` of the far pairs is precomputed (``log_far``), so with the
  radius larger than the domain the field is the all-pairs field exactly.

Two evaluations of the cut-off sum: ``capacity = None`` evaluates the clip on all N² pairs
(dense, still O(N²) per step) and ``capacity = C`` finds candidates with a cell list
(cell side = the largest centre distance that can be sensed, agents sorted by cell, 9 cells ×
C slots per agent, O(N log N) per step). A cell holding more than C agents is an *overflow*:
:func:`cell_overflow` reports it and the simulator stops with ``neighbour_overflow``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np


@jax.tree_util.register_pytree_node_class
class Sensing:
    """Sensing radius data of a :class:`~dualarm.fields.dipolar.DipolarSystem` (a pytree).

    ``radius`` (scalar) and ``log_far`` ((N,) ``Σ_j log ρ_ij + Σ_m log ρ_im``) are leaves;
    ``capacity`` (slots per cell, or None for the dense evaluation) is static.
    """

    def __init__(self, radius, log_far, cell_size, capacity: int | None):
        self.radius = radius
        self.log_far = log_far
        self.cell_size = cell_size
        self.capacity = capacity

    def tree_flatten(self):
        return (self.radius, self.log_far, self.cell_size), self.capacity

    @classmethod
    def tree_unflatten(cls, capacity, leaves):
        return cls(*leaves, capacity)


def make_sensing(
    radius: float, agent_radius: np.ndarray, obstacle_radius: np.ndarray, capacity: int | None
) -> Sensing:
    """Precompute the far-pair constants (NumPy, once per scenario)."""
    r = np.asarray(agent_radius, dtype=np.float64)
    s = r[:, None] + r[None, :]
    rho = radius * (radius + 2.0 * s)
    np.fill_diagonal(rho, 1.0)
    rho_obst = radius * (radius + 2.0 * (r[:, None] + np.asarray(obstacle_radius)[None, :]))
    log_far = np.log(rho).sum(axis=1) + np.log(rho_obst).sum(axis=1)
    # any sensed pair has centre distance < R + 2 max(r): one cell side
    cell = radius + 2.0 * float(r.max(initial=0.0))
    return Sensing(np.float64(radius), log_far, np.float64(cell), capacity)


def pair_rho(radius: jax.Array, s: jax.Array) -> jax.Array:
    """``ρ = R (R + 2s)``: the value of β at clearance R."""
    return radius * (radius + 2.0 * s)


def clip(u: jax.Array) -> tuple[jax.Array, jax.Array]:
    """``c(u)`` and ``c'(u)`` of the C¹ clip (module docstring)."""
    t = 2.0 * u - 1.0
    blend = 0.5 + 0.5 * t + 0.5 * t**2 - 0.5 * t**3
    dblend = 2.0 * (0.5 + t - 1.5 * t**2)
    value = jnp.where(u <= 0.5, u, jnp.where(u >= 1.0, 1.0, blend))
    slope = jnp.where(u <= 0.5, 1.0, jnp.where(u >= 1.0, 0.0, dblend))
    return value, slope


def clipped_factor(beta: jax.Array, rho: jax.Array) -> jax.Array:
    """``ρ c(β/ρ)``: the sensed pair factor that replaces β in (3.4)."""
    return rho * clip(beta / rho)[0]


class Candidates(NamedTuple):
    """For each agent, up to ``9 C`` candidate neighbours from the 3 × 3 cells around it."""

    index: jax.Array  # (N, 9C) int, agent index (or i itself in unused slots)
    valid: jax.Array  # (N, 9C) bool, a real other agent
    overflow: jax.Array  # () bool, some cell holds more than C agents


_OFFSET = 1 << 31


def _cell_keys(q: jax.Array, cell: jax.Array) -> tuple[jax.Array, jax.Array]:
    c = jnp.floor(q / cell).astype(jnp.int64)
    return c[:, 0], c[:, 1]


def candidates(q: jax.Array, cell: jax.Array, capacity: int) -> Candidates:
    """Cell-list candidates: agents sorted by cell key, ranges found by binary search."""
    n = q.shape[0]
    cx, cy = _cell_keys(q, cell)
    key = cx * _OFFSET + cy
    order = jnp.argsort(key)
    sorted_key = key[order]
    dx, dy = jnp.meshgrid(jnp.arange(-1, 2), jnp.arange(-1, 2), indexing="ij")
    nkey = (cx[:, None] + dx.reshape(-1)) * _OFFSET + (cy[:, None] + dy.reshape(-1))  # (N, 9)
    start = jnp.searchsorted(sorted_key, nkey, side="left")
    stop = jnp.searchsorted(sorted_key, nkey, side="right")
    slot = start[..., None] + jnp.arange(capacity)  # (N, 9, C)
    inside = slot < stop[..., None]
    idx = order[jnp.clip(slot, 0, n - 1)]
    me = jnp.arange(n)[:, None, None]
    valid = inside & (idx != me)
    idx = jnp.where(valid, idx, me)
    overflow = jnp.any(stop - start > capacity)
    return Candidates(idx.reshape(n, -1), valid.reshape(n, -1), overflow)


def cell_overflow(q: jax.Array, sensing: Sensing) -> jax.Array:
    """True where the cell list cannot hold every neighbour (always False when dense)."""
    if sensing.capacity is None:
        return jnp.array(False)
    return candidates(q, sensing.cell_size, sensing.capacity).overflow
