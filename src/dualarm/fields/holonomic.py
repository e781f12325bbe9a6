"""Connectivity-constrained navigation fields for the fingertips (Chapter 5), in 2D and 3D.

Each finger i is a single integrator (3.7) with its hand as the only neighbour (``N_i = {0}``).
With ``r = q_i − q_0`` the finger's offset from the hand, in world coordinates, and
``r_h = R_0ᵀ r`` the same offset in the hand frame:

* goal (3.9) with the hand-relative formation vector of (5.3): ``γ_i = ‖r_h − c_i0‖²``;
* constraint (5.1): ``G_i = β_1 β_2 β_3`` with
  ``β_1 = d_max² − ‖r‖²`` (stay connected), ``β_2 = ‖r‖² − d_min²`` (no collision) and the
  angle factor ``β_3 = dθ² − ψ²`` (two-sided span, thesis Figure 2) or, one-sided
  (Figure 3, reconstructed [R] in SPEC §2), ``β_3 = ψ (dθ − ψ)``;
* the angle ψ (3.11): in 2D ``ψ = wrap(atan2(r_h,y, r_h,x) − θ_n)``; in 3D the angle between
  ``r_h`` and the sector's unit axis, ``ψ = atan2(‖a × r_h‖, a · r_h)`` ([R] SPEC §2);
* optionally the grasped object (circle / sphere) as one more factor of G_i,
  ``β_o = ‖r_h − o‖² − R_o²`` (:func:`object_factor`), so the fingertip cannot enter it, and
  obstacles of any registered shape (:mod:`dualarm.fields.obstacles`, e.g. a capsule) in the
  hand frame, one factor ``d(r_h, K)² − r²`` each;
* φ_i (3.8) through the shared log-space core, and the law (5.2)/(5.3) ``u = −K ∂φ_i/∂q_i``.

The distance-only constraint (3.10) of Dimarogonas & Johansson for general neighbour sets is
:func:`distance_constraint_log`.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from dualarm.angles import wrap_angle
from dualarm.arrays import Array
from dualarm.fields.logspace import navigation_value
from dualarm.fields.obstacles import ShapeSet, shape_log_term


class FingerSystem(NamedTuple):
    """Parameters of F fingers of one hand, as arrays (a JAX pytree). ``goal`` fixes d = 2 or 3."""

    goal: Array  # (F, d) c_i0 in the hand frame
    d_min: Array  # (F,)
    d_max: Array  # (F,)
    span: Array  # (F,) dθ: half-aperture (two-sided) or sector width (one-sided)
    center: Array  # (F,) θ_n, 2D sector centre (one-sided: the sector's first edge)
    axis: Array  # (F, 3) 3D sector axis in the hand frame (unit); ignored in 2D
    one_sided: Array  # (F,) bool
    k: Array  # (F,)
    K: Array  # (F,) gain of (5.2)
    # an object the fingertips keep out of (a circle / sphere in the hand frame); None: none
    object_center: Array | None = None  # (d,)
    object_radius: Array | None = None  # ()
    # further obstacles of any registered shape, in the hand frame (None: none)
    shapes: ShapeSet | None = None
    # two-link fingers (2D): (F, 3) rows (l1, l2, elbow sign ±1) — the region is the tip's
    # reachable set (:func:`elbow_angle`); a row of zeros, or None, is the thesis's sector
    links: Array | None = None


@jax.custom_jvp
def angle_squared(u: jax.Array, v: jax.Array) -> jax.Array:
    """ψ² with ψ the angle between 3-vectors u and v, smooth where they are parallel.

    The JVP uses ``∇_u ψ² = (2/‖u‖²) [ψ cot ψ · u_⊥ − ψ ‖u‖ sin ψ · v̂]``, ``u_⊥ = u − (v̂·u) v̂``,
    with ``ψ cot ψ → 1`` as ψ → 0 (SPEC §2); by symmetry the same with u and v exchanged.
    """
    return _angle(u, v) ** 2


def _angle(u, v):
    return jnp.arctan2(jnp.linalg.norm(jnp.cross(u, v)), jnp.dot(u, v))


def _angle_sq_grad(u, v):
    psi = _angle(u, v)
    v_hat = v / jnp.linalg.norm(v)
    rho = jnp.linalg.norm(u)
    u_perp = u - jnp.dot(v_hat, u) * v_hat
    small = psi < 1e-6
    psi_cot = jnp.where(small, 1.0 - psi**2 / 3.0, psi / jnp.tan(jnp.where(small, 1.0, psi)))
    return (2.0 / rho**2) * (psi_cot * u_perp - psi * rho * jnp.sin(psi) * v_hat)


@angle_squared.defjvp
def _angle_squared_jvp(primals, tangents):
    u, v = primals
    du, dv = tangents
    value = _angle(u, v) ** 2
    return value, jnp.dot(_angle_sq_grad(u, v), du) + jnp.dot(_angle_sq_grad(v, u), dv)


ELBOW_EDGE = 1e-12  # cos q2 is kept this far inside ±1 (the band's edges: q2 = 0 or π)


def elbow_angle(links: jax.Array, rho: jax.Array) -> jax.Array:
    """How far a two-link finger's tip leads its base joint, ``φ(ρ) = atan2(l2 sin q2,
    l1 + l2 cos q2)``, at tip distance ρ: ``cos q2 = (ρ² − l1² − l2²)/(2 l1 l2)``, sin q2 of
    the elbow's sign (``links = (l1, l2, sign)``); 0 for a row of zeros (no kinematics).

    The tip of a planar 2R finger from the hand's origin is at ``l1 e^{i q1} + l2 e^{i(q1+q2)}``:
    its distance depends on q2 alone (monotone on an elbow range inside (0, π) or (−π, 0)) and
    its angle is ``q1 + φ(q2)``, so the reachable set of joint limits ``q1 ∈ [a, b]``,
    ``q2 ∈ [c, d]`` is the band ``ρ(d) ≤ ρ ≤ ρ(c)`` whose angle, less φ(ρ), lies in [a, b]: the
    thesis's annular sector with its straight edges bent by φ (docs/fingers.md)."""
    l1, l2, sign = links[0], links[1], links[2]
    given = l1 > 0
    denominator = jnp.where(given, 2.0 * l1 * l2, 1.0)
    cos2 = jnp.clip((rho**2 - l1**2 - l2**2) / denominator, -1.0 + ELBOW_EDGE, 1.0 - ELBOW_EDGE)
    sin2 = sign * jnp.sqrt(1.0 - cos2**2)
    return jnp.where(given, jnp.arctan2(l2 * sin2, l1 + l2 * cos2), 0.0)


def sector_angle(fs: FingerSystem, r_h: jax.Array, i) -> jax.Array:
    """ψ (3.11) of finger i in 2D: its angle from the sector's centre, less the elbow angle of
    a two-link finger (:func:`elbow_angle`)."""
    psi = jnp.arctan2(r_h[1], r_h[0]) - fs.center[i]
    if fs.links is not None:
        psi = psi - elbow_angle(fs.links[i], jnp.sqrt(jnp.sum(r_h**2)))
    return wrap_angle(psi)


def sector_angle_factor(fs: FingerSystem, r_h: jax.Array, i) -> jax.Array:
    """β_3 of (5.1) for finger i at hand-frame offset ``r_h``."""
    if r_h.shape[-1] == 2:
        psi = sector_angle(fs, r_h, i)
        two_sided = fs.span[i] ** 2 - psi**2
        one_sided = psi * (fs.span[i] - psi)
        return jnp.where(fs.one_sided[i], one_sided, two_sided)
    # 3D: a cone of half-aperture dθ about the axis (one-sided has no meaning there)
    return fs.span[i] ** 2 - angle_squared(r_h, fs.axis[i])


def constraint_factors(fs: FingerSystem, r: jax.Array, R0: jax.Array, i) -> jax.Array:
    """``[β_1, β_2, β_3]`` of (5.1) for finger i at world offset ``r`` from a hand rotated R0."""
    rho_sq = jnp.sum(r**2)
    r_h = R0.T @ r
    return jnp.stack(
        [fs.d_max[i] ** 2 - rho_sq, rho_sq - fs.d_min[i] ** 2, sector_angle_factor(fs, r_h, i)]
    )


def object_factor(fs: FingerSystem, r_h: jax.Array) -> jax.Array:
    """``β_o = ‖r_h − o‖² − R_o²``: an obstacle factor for the grasped object (the form of the
    thesis's obstacle factors, (3.4)), multiplied into G_i so the fingertip cannot enter it;
    1 without an object."""
    if fs.object_center is None or fs.object_radius is None:  # both None, or both set
        return jnp.ones(())
    return jnp.sum((r_h - fs.object_center) ** 2) - fs.object_radius**2


def finger_parts(fs: FingerSystem, r: jax.Array, R0: jax.Array, i) -> jax.Array:
    """``[γ_i, log G_i]`` for finger i; log G is NaN/−inf outside the allowed region."""
    r_h = R0.T @ r
    gamma = jnp.sum((r_h - fs.goal[i]) ** 2)
    log_g = jnp.sum(jnp.log(constraint_factors(fs, r, R0, i))) + jnp.log(object_factor(fs, r_h))
    if fs.shapes is not None:  # (3.4)'s factor of each obstacle shape, for a point fingertip
        log_g = log_g + shape_log_term(fs.shapes, r_h, jnp.zeros(()))
    return jnp.stack([gamma, log_g])


def finger_navigation_function(fs: FingerSystem, r: jax.Array, R0: jax.Array, i) -> jax.Array:
    """φ_i of (3.8) with the constraint (5.1)."""
    gamma, log_g = finger_parts(fs, r, R0, i)
    return navigation_value(gamma, log_g, fs.k[i])


def distance_constraint_log(
    q_i: jax.Array, q_neighbours: jax.Array, c: jax.Array, d_i: jax.Array
) -> jax.Array:
    """log G_i of (3.10): ``Σ_j log((d_i − ‖c_ij‖)² − ‖q_i − q_j − c_ij‖²)`` (Dimarogonas &
    Johansson); with ``c = 0`` the consensus form."""
    err = q_i - q_neighbours - c
    bound = (d_i - jnp.linalg.norm(c, axis=-1)) ** 2
    return jnp.sum(jnp.log(bound - jnp.sum(err**2, axis=-1)))


def formation_goal(q_i: jax.Array, q_neighbours: jax.Array, c: jax.Array) -> jax.Array:
    """γ_i of (3.9): ``Σ_j ‖q_i − q_j − c_ij‖²``."""
    return jnp.sum((q_i - q_neighbours - c) ** 2)
