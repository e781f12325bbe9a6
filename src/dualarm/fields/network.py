"""The general-neighbour law (5.2): every agent constrained relative to a set of neighbours.

Agents ``q`` (N, d), d = 2 or 3; a directed edge e = (i → j) says j ∈ N_i. For agent i

* goal (3.9): ``γ_i = Σ_{e=(i→j)} ‖q_i − q_j − c_e‖²``;
* constraint, per edge, either the distance-only (3.10) of Dimarogonas & Johansson
  ``(d_e − ‖c_e‖)² − ‖q_i − q_j − c_e‖²`` (with ``c_e = 0`` its consensus form), or the
  extended (5.1) ``β_1 β_2 β_3`` with ``β_1 = d_max² − ‖q_i − q_j‖²``,
  ``β_2 = ‖q_i − q_j‖² − d_min²`` and the angle factor ``β_3`` below;
* ``G_i`` the product over i's edges, ``φ_i`` (3.8) in the shared log-space core, and the law
  (5.2) ``u_i = −K ∂φ_i/∂q_i`` (the partial derivative: neighbours held still).

Angles are measured about a central agent, the hand h (thesis Section 3.3), ``r_i = q_i − q_h``:

* (3.11) ``"sector"``: ``θ_i = atan2(r_i) − θ_n,i``, each agent's bearing relative to the centre
  θ_n,i of its own sector; the hand's own angle is its heading θ_h;
* (3.12) ``"relative"``: ``θ_i = atan2(r_i)``, the plain bearing, so an edge between two fingers
  bounds the angle between them (thesis Figure 2: ``|θ_i − θ_j − θ_e| ≤ dθ``; Figure 3,
  one-sided: ``0 ≤ θ_i − θ_j − θ_e ≤ dθ`` with ``β_3 = ψ (dθ − ψ)``, SPEC §2 [R]).

Then ``ψ_e = wrap(θ_i − θ_j − θ_e)`` and ``β_3 = dθ_e² − ψ_e²``. In 3D ψ_e is the angle between
``r_i`` and ``r_j`` (finger neighbours) or between ``r_i`` and the edge's axis in the hand
frame (the hand as neighbour: the cone of SPEC §2), through the smooth ``angle_squared``.

``"neighbours"`` (no central agent, the thesis's §6.3): an angled edge i → j names a second
neighbour k (``ref``), and ψ_e is the angle at i between the directions to j and to k
(:func:`triple_angles`), from relative positions only. Its factor β_3 is *shared*: it is in
G_i, G_j and G_k, so each of the three agents' own gradients keeps it positive
(docs/fingers.md, "Angles without a central unit").
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from dualarm.angles import wrap_angle
from dualarm.arrays import Array
from dualarm.fields.holonomic import angle_squared
from dualarm.fields.logspace import navigation_value


class Network(NamedTuple):
    """Edges and parameters as arrays (a JAX pytree); offsets and axes in world axes."""

    src: Array  # (E,) int: agent i
    dst: Array  # (E,) int: neighbour j
    offset: Array  # (E, d) c_e
    extended: Array  # () bool: (5.1) if true, else (3.10)
    d: Array  # (E,) d_e of (3.10)
    d_min: Array  # (E,)
    d_max: Array  # (E,)
    has_angle: Array  # (E,) bool
    span: Array  # (E,) dθ_e
    center: Array  # (E,) θ_e (2D)
    axis: Array  # (E, 3) unit axis, world axes (3D, neighbour = hand)
    one_sided: Array  # (E,) bool
    sector_center: Array  # (N,) θ_n,i: subtracted under (3.11), zero under (3.12)
    hand: Array  # () int: the central agent
    hand_heading: Array  # () θ_h (2D)
    k: Array  # (N,)
    K: Array  # (N,) gains; zero for agents without neighbours (the hand)
    # angles = "neighbours": per edge the reference neighbour k of the angle at agent i
    # between j and k (relative positions only, no central agent); None: measured about the hand
    ref: Array | None = None  # (E,) int


def _bearings(net: Network, q: jax.Array) -> jax.Array:
    """θ_i of (3.11)/(3.12) for every agent (2D); the hand's is its heading."""
    is_hand = jnp.arange(q.shape[0]) == net.hand
    r = jnp.where(is_hand[:, None], 1.0, q - q[net.hand])  # keeps atan2 away from (0, 0)
    theta = jnp.arctan2(r[:, 1], r[:, 0]) - net.sector_center
    return jnp.where(is_hand, net.hand_heading, theta)


def triple_angles(q_i: jax.Array, q_j: jax.Array, q_k: jax.Array, center: Array) -> jax.Array:
    """The angle at agents ``q_i`` between the directions to ``q_j`` and to ``q_k`` (E, d):
    ``wrap(atan2(q_j − q_i) − atan2(q_k − q_i) − θ_e)`` in 2D (signed, less the edge's centre),
    its square ψ² through the smooth ``angle_squared`` in 3D. Relative positions only: it is
    the same for the whole formation turned or moved anywhere."""
    a, b = q_j - q_i, q_k - q_i
    if q_i.shape[-1] == 2:
        return wrap_angle(jnp.arctan2(a[:, 1], a[:, 0]) - jnp.arctan2(b[:, 1], b[:, 0]) - center)
    return jax.vmap(angle_squared)(a, b)


def edge_angles(net: Network, q_self: jax.Array, q: jax.Array) -> jax.Array:
    """ψ_e per edge (2D, signed) or ψ_e² (3D): agent i taken from ``q_self``, j from ``q``."""
    if net.ref is not None:  # the angle at i between its neighbours j and ref
        return triple_angles(q_self[net.src], q[net.dst], q[net.ref], net.center)
    if q.shape[-1] == 2:
        th_i = _bearings(net, q_self)[net.src]
        th_j = _bearings(net, q)[net.dst]
        return wrap_angle(th_i - th_j - net.center)
    r_i = q_self[net.src] - q[net.hand]
    r_j = q[net.dst] - q[net.hand]
    ref = jnp.where((net.dst == net.hand)[:, None], net.axis, r_j)
    return jax.vmap(angle_squared)(r_i, ref)


def angle_factor(net: Network, ang: jax.Array, dim: int) -> jax.Array:
    """β_3 per edge from ψ (2D) or ψ² (3D); 1 where the edge has no angle."""
    if dim == 2:
        two = net.span**2 - ang**2
        beta3: Array = jnp.where(net.one_sided, ang * (net.span - ang), two)
    else:
        beta3 = net.span**2 - ang
    return jnp.where(net.has_angle, beta3, 1.0)


def edge_factors(net: Network, q_self: jax.Array, q: jax.Array) -> jax.Array:
    """(E, 3) factors: (5.1) ``[β_1, β_2, β_3]`` (β_3 = 1 without an angle), or (3.10) in
    column 0 and ones elsewhere."""
    diff = q_self[net.src] - q[net.dst]
    dist_sq = jnp.sum(diff**2, axis=-1)
    err_sq = jnp.sum((diff - net.offset) ** 2, axis=-1)
    dj = (net.d - jnp.linalg.norm(net.offset, axis=-1)) ** 2 - err_sq
    beta3 = angle_factor(net, edge_angles(net, q_self, q), q.shape[-1])
    ones = jnp.ones_like(dj)
    ext = jnp.stack([net.d_max**2 - dist_sq, dist_sq - net.d_min**2, beta3], axis=1)
    return jnp.where(net.extended, ext, jnp.stack([dj, ones, ones], axis=1))


def agent_parts(net: Network, q_self: jax.Array, q: jax.Array) -> tuple[jax.Array, jax.Array]:
    """``γ_i`` (3.9) and ``log G_i`` per agent (N,); NaN/−inf where a factor is ≤ 0."""
    n = q.shape[0]
    err_sq = jnp.sum((q_self[net.src] - q[net.dst] - net.offset) ** 2, axis=-1)
    gamma = jax.ops.segment_sum(err_sq, net.src, num_segments=n)
    log_g = jax.ops.segment_sum(
        jnp.sum(jnp.log(edge_factors(net, q_self, q)), axis=1), net.src, num_segments=n
    )
    if net.ref is not None:  # the angle at i is shared with j and ref: each keeps it too
        dim = q.shape[-1]
        for who, angles in (
            (net.dst, triple_angles(q[net.src], q_self[net.dst], q[net.ref], net.center)),
            (net.ref, triple_angles(q[net.src], q[net.dst], q_self[net.ref], net.center)),
        ):
            log_g = log_g + jax.ops.segment_sum(
                jnp.log(angle_factor(net, angles, dim)), who, num_segments=n
            )
    return gamma, log_g


def navigation_functions(net: Network, q_self: jax.Array, q: jax.Array) -> jax.Array:
    """φ_i (3.8) of every agent, (N,); the agent's own position read from ``q_self``."""
    gamma, log_g = agent_parts(net, q_self, q)
    return navigation_value(gamma, log_g, net.k)


def edge_margins(net: Network, q: jax.Array) -> jax.Array:
    """(E, 3) margins in natural units, each positive exactly when its factor is: (5.1)
    ``[d_max − ρ, ρ − d_min, angle margin]`` (angle +inf without one), or (3.10)
    ``[d − ‖c‖ − ‖q_i − q_j − c‖, +inf, +inf]``."""
    diff = q[net.src] - q[net.dst]
    rho = jnp.linalg.norm(diff, axis=-1)
    dj = net.d - jnp.linalg.norm(net.offset, axis=-1) - jnp.linalg.norm(diff - net.offset, axis=-1)
    ang = edge_angles(net, q, q)
    if q.shape[-1] == 2:
        angle: Array = jnp.where(
            net.one_sided, jnp.minimum(ang, net.span - ang), net.span - jnp.abs(ang)
        )
    else:
        angle = net.span - jnp.sqrt(jnp.maximum(ang, 0.0))
    angle = jnp.where(net.has_angle, angle, jnp.inf)
    inf = jnp.full_like(dj, jnp.inf)
    ext = jnp.stack([net.d_max - rho, rho - net.d_min, angle], axis=1)
    return jnp.where(net.extended, ext, jnp.stack([dj, inf, inf], axis=1))
