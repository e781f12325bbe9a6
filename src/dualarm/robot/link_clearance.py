"""Body-aware avoidance in the resolved-rate layer: the arms' links keep clear of each other and
of the object through the null space.

The laws steer hand points only; an arm's other links can still cross the other arm (the planar
pair shares one plane) or sweep through the object (the Panda's forearm and wrist). Each arm
models its links, and what it senses of the other arm (from that arm's measured joint angles)
and the object, as capsules (segments with radii), and descends the clearance potential

    V(q) = ½ Σ_i (max(0, d₀ − c_i(q)) / d₀)²,   c_i = min_k |s_i(q) − o_k| − r_i − r_k

(``c_i`` the clearance between own capsule i and its nearest obstacle capsule k, ``|·|`` the
distance between their segments) in the null space of its hand task,

    q̇ ← q̇ + (I − J# J)(−k_c ∇_q V),

so the hand's motion (what the law commands) is unchanged and only the redundant joints move
(Khatib 1986's potential fields; the null-space projection as for the joint-limit term,
Liégeois 1977). This is engineering on top of the thesis (whose agents are points).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from dualarm.robot.chains import Chain

EPS = 1e-12
FAR = 10.0  # m: the clearance to no obstacle at all


def segment_distance(p0, p1, q0, q1) -> jnp.ndarray:
    """Distance between segments [p0, p1] and [q0, q1] (Ericson, *Real-Time Collision Detection*,
    2005, §5.1.9: closest points with the parameters clamped to [0, 1]), as √(d² + 10⁻¹²) so the
    gradient stays finite at contact."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e, f = d1 @ d1 + EPS, d2 @ d2 + EPS, d2 @ r
    c, b = d1 @ r, d1 @ d2
    den = a * e - b * b
    s = jnp.where(den > 1e-9, jnp.clip((b * f - c * e) / jnp.maximum(den, 1e-9), 0.0, 1.0), 0.0)
    t = (b * s + f) / e
    t_c = jnp.clip(t, 0.0, 1.0)
    # t clamped, or the second segment a point (e ≈ 0) or parallel: the best s for that t
    again = (t != t_c) | (e < 1e-9) | (den <= 1e-9)
    s = jnp.where(again, jnp.clip((b * t_c - c) / a, 0.0, 1.0), s)
    diff = (p0 + s * d1) - (q0 + t_c * d2)
    return jnp.sqrt(diff @ diff + EPS)


def arm_capsules(chain: Chain, q, palm: tuple[float, float, float] | None):
    """An arm's links as capsules: segments between consecutive frame origins (the MJCF's link
    capsules) with the chain's link radius, and (Panda) the palm box as a segment across the
    finger axis ``(offset along −z_tool, half width, radius)``: ends (S, 2, 3), radii (S,)."""
    F = chain.frames(q)
    pts = F[:, :3, 3]
    keep = segments_of(chain)
    ends = jnp.stack([pts[keep], pts[keep + 1]], axis=1)
    radii = jnp.full(ends.shape[0], chain.link_radius)
    if palm is not None:
        off, half, rad = palm
        T = F[-1]
        mid = T[:3, 3] - off * T[:3, 2]
        across = half * T[:3, 1]
        ends = jnp.concatenate([ends, jnp.stack([mid - across, mid + across])[None]])
        radii = jnp.concatenate([radii, jnp.array([rad])])
    return ends, radii


def segments_of(chain: Chain) -> np.ndarray:
    """Which frame-to-frame segments have length: joint rows with a = d = 0 put the next frame's
    origin on this one's for every q (the Panda's joints 2, 6: half its segments), and the
    spheres such a segment would add lie inside the neighbouring capsules' caps."""
    rows = [k for k, j in enumerate(chain.joints) if j.a != 0.0 or j.d != 0.0]
    if np.any(chain.tool[:3, 3] != 0.0):
        rows.append(chain.n)
    return np.array(rows)


def nearest_clearances(ends, radii, ob_ends, ob_radii, weight) -> jnp.ndarray:
    """Each own capsule's clearance (S,) to its nearest obstacle capsule switched on (``FAR``
    where none is)."""

    def one(e, r):
        dist = jax.vmap(lambda oe: segment_distance(e[0], e[1], oe[0], oe[1]))(ob_ends)
        return jnp.min(jnp.where(weight > 0, dist - r - ob_radii, FAR))

    return jax.vmap(one)(ends, radii)


def potential_of(c, d0) -> jnp.ndarray:
    """``V = ½ Σ_i (max(0, d₀ − c_i)/d₀)²`` over the capsules' nearest clearances ``c``."""
    return 0.5 * jnp.sum(jnp.maximum(0.0, d0 - c) ** 2) / d0**2


def clearance_potential(ends, radii, ob_ends, ob_radii, d0, weight) -> jnp.ndarray:
    """V (module doc) for own capsules ``ends, radii`` among obstacle capsules (``weight``
    w_k ∈ {0, 1} switches an obstacle off without recompiling)."""
    return potential_of(nearest_clearances(ends, radii, ob_ends, ob_radii, weight), d0)


def min_clearance(ends, radii, ob_ends, ob_radii, weight) -> jnp.ndarray:
    """The smallest clearance c_ik (m; negative: overlapping) to the obstacles switched on."""
    return jnp.min(nearest_clearances(ends, radii, ob_ends, ob_radii, weight))


class ClearanceTerms(NamedTuple):
    null_space: jnp.ndarray  # (n,) (I − J#J)(−k_c ∇V): the redundant joints' motion
    repulsion: jnp.ndarray  # (n,) −k_c ∇V unprojected (a motion with no hand task)
    clearances: jnp.ndarray  # (S,) each own capsule's nearest clearance c_i
    barriers: jnp.ndarray  # (S,) … to the obstacles of ``barrier`` only
    jacobian: jnp.ndarray  # (S, n) ∂/∂q of ``barriers`` (forward-mode): the barriers' rows


def clearance_terms(chain, q, J, Jd, palm, ob_ends, ob_radii, weight, d0, gain, barrier=None):
    """The clearances of one arm's capsules, and the potential's descent
    ``−k_c ∇V = −k_c Σ_i ∂V/∂c_i ∇c_i``, with J the task rows of the arm's Jacobian, J# their
    damped pseudo-inverse; and the clearances to the obstacles switched on in ``barrier``
    (default: ``weight``) with their Jacobian, for the safety filter — one forward-mode pass
    for both."""
    barrier = weight if barrier is None else barrier

    def clearances(qq):
        e, r = arm_capsules(chain, qq, palm)
        return jnp.concatenate([
            nearest_clearances(e, r, ob_ends, ob_radii, weight),
            nearest_clearances(e, r, ob_ends, ob_radii, barrier),
        ])  # fmt: skip

    both, jac = clearances(q), jax.jacfwd(clearances)(q)
    S = both.shape[0] // 2
    c = both[:S]
    dV_dc = -jnp.maximum(0.0, d0 - c) / d0**2
    repel = -gain * (jac[:S].T @ dV_dc)
    P = jnp.eye(chain.n) - Jd @ J
    return ClearanceTerms(P @ repel, repel, c, both[S:], jac[S:])


def null_space_clearance(chain, q, J, Jd, palm, ob_ends, ob_radii, weight, d0, gain):
    """``(I − J# J)(−k_c ∇V)`` for one arm, the unprojected ``−k_c ∇V`` (for motions with no
    hand task: a retreat) and the smallest clearance to the obstacle capsules."""
    t = clearance_terms(chain, q, J, Jd, palm, ob_ends, ob_radii, weight, d0, gain)
    return t.null_space, t.repulsion, jnp.min(t.clearances)


def object_capsule(centre, radius: float, z_top: float) -> tuple[np.ndarray, np.ndarray]:
    """The object with what it stands on, as one vertical capsule from the floor to half a
    radius under its top (its cap reaches half a radius above; the pedestal is narrower than
    the object: conservative)."""
    c = np.asarray(centre, float)
    ends = np.array([[[c[0], c[1], 0.0], [c[0], c[1], z_top - 0.5 * radius]]])
    return ends, np.array([radius])


__all__ = [
    "ClearanceTerms",
    "arm_capsules",
    "clearance_terms",
    "nearest_clearances",
    "potential_of",
    "clearance_potential",
    "min_clearance",
    "null_space_clearance",
    "object_capsule",
    "segment_distance",
    "segments_of",
]
