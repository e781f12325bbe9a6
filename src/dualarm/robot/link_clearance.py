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
from dualarm.robot.models import Hand

EPS = 1e-12
FAR = 10.0  # m: the clearance to no obstacle at all


def closest_points(p0, p1, q0, q1):
    """The closest points of segments [p0, p1] and [q0, q1] (Ericson, *Real-Time Collision
    Detection*, 2005, §5.1.9: the parameters clamped to [0, 1]): ``(s, t, diff)`` with
    ``diff = (p0 + s (p1 − p0)) − (q0 + t (q1 − q0))``."""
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
    return s, t_c, (p0 + s * d1) - (q0 + t_c * d2)


def segment_distance(p0, p1, q0, q1) -> jnp.ndarray:
    """Distance between segments [p0, p1] and [q0, q1] (:func:`closest_points`), as
    √(d² + 10⁻¹²) so the gradient stays finite at contact."""
    diff = closest_points(p0, p1, q0, q1)[2]
    return jnp.sqrt(diff @ diff + EPS)


def link_points(chain: Chain, q, hand: Hand):
    """The ends of an arm's link capsules (n + 1, 3): the origin of every link body of the MJCF
    (:mod:`dualarm.robot.loop_mjcf`: DH frame i less its offset d_i along its z axis, where
    joint i turns it) and the last link's end, ``reach`` short of the TCP along the tool's z.
    Link i's capsule joins points i and i + 1, as the MuJoCo model's geoms do: the controller's
    collision model is the plant's (tests/test_link_clearance.py checks one against the other)."""
    F = chain.frames(q)
    d = np.array([j.d for j in chain.joints])
    bodies = F[1 : chain.n + 1, :3, 3] - d[:, None] * F[1 : chain.n + 1, :3, 2]
    end = F[-1, :3, 3] - hand.reach * F[-1, :3, 2]
    return jnp.concatenate([bodies, end[None]]), F[-1]


def arm_capsules(chain: Chain, q, hand: Hand):
    """An arm's links as capsules (segments with radii): the chain's own ``capsules`` where it
    has them (fitted to a published model: the hand among them), else the MJCF's link capsules
    with the chain's link radius (:func:`link_points`; segments of zero length dropped, their
    spheres lie in the neighbours' caps) and, with a palm, the smallest capsule along the
    finger axis that holds the palm box: ends (S, 2, 3), radii (S,)."""
    if chain.capsules:  # fitted to the robot's own geometry: the hand's included
        F = chain.frames(q)
        ends = jnp.stack([
            jnp.stack([F[c.frame, :3, :3] @ jnp.asarray(p) + F[c.frame, :3, 3] for p in (c.a, c.b)])
            for c in chain.capsules
        ])  # fmt: skip
        return ends, jnp.asarray([c.radius for c in chain.capsules])
    pts, T = link_points(chain, q, hand)
    keep = segments_of(chain, hand)
    ends = jnp.stack([pts[keep], pts[keep + 1]], axis=1)
    radii = jnp.full(ends.shape[0], chain.link_radius)
    if hand.palm_half is not None:
        hx, hy, hz = hand.palm_half
        mid = T[:3, 3] - hand.palm_offset * T[:3, 2]
        across = hy * T[:3, 1]
        ends = jnp.concatenate([ends, jnp.stack([mid - across, mid + across])[None]])
        radii = jnp.concatenate([radii, jnp.array([float(np.hypot(hx, hz))])])
    return ends, radii


def segments_of(chain: Chain, hand: Hand) -> np.ndarray:
    """Which consecutive link points (:func:`link_points`) are apart (the same for every q: each
    pair is fixed in one link body): the Panda's joints 2 and 6 make zero-length links."""
    with jax.ensure_compile_time_eval():  # constants, also while a tick is traced
        pts = np.asarray(link_points(chain, np.zeros(chain.n), hand)[0])
    return np.flatnonzero(np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-9)


def pair_clearances(ends, radii, ob_ends, ob_radii, weight) -> jnp.ndarray:
    """The clearance (S, K) of every own capsule to every obstacle capsule switched on
    (``FAR`` where it is off)."""

    def one(e, r):
        dist = jax.vmap(lambda oe: segment_distance(e[0], e[1], oe[0], oe[1]))(ob_ends)
        return jnp.where(weight > 0, dist - r - ob_radii, FAR)

    return jax.vmap(one)(ends, radii)


def nearest_clearances(ends, radii, ob_ends, ob_radii, weight) -> jnp.ndarray:
    """Each own capsule's clearance (S,) to its nearest obstacle capsule switched on (``FAR``
    where none is)."""
    return jnp.min(pair_clearances(ends, radii, ob_ends, ob_radii, weight), axis=1)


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
    pairs: jnp.ndarray  # (S·K,) every own capsule's clearance to every obstacle capsule
    jacobian: jnp.ndarray  # (S·K, n) ∂/∂q of ``pairs`` (forward-mode): the safety filter's rows


def clearance_terms(chain, q, J, Jd, hand, ob_ends, ob_radii, weight, d0, gain):
    """The clearances of one arm's capsules to the obstacles switched on, pair by pair with
    their Jacobian (the safety filter's rows: one per pair, so that an obstacle capsule next to
    the nearest one is guarded too — with one row per own capsule, two arms' links side by
    side traded the nearest pair tick by tick and closed in between the rows), and the
    potential's descent ``−k_c ∇V = −k_c Σ_i ∂V/∂c_i ∇c_i`` over the nearest ones, with J the
    task rows of the arm's Jacobian, J# their damped pseudo-inverse.

    Each pair's gradient is ``∇c_ik = uᵀ ((1 − s) ∂a_i/∂q + s ∂b_i/∂q)``: u the unit vector
    between the closest points, s the closest point's place on own segment [a_i, b_i] (the
    minimum's derivative with the minimizer held, Danskin's theorem; the obstacles do not move
    with q), from one forward-mode Jacobian of the capsules' ends. Forward-mode through every
    pair's distance instead doubled the Panda's C tick (56 pairs, 7 tangents each)."""

    def capsules(qq):
        ends, radii = arm_capsules(chain, qq, hand)
        return ends, (ends, radii)

    # the ends' Jacobian (S, 2, 3, n) and, from the same pass, the ends themselves
    ends_jac, (ends, radii) = jax.jacfwd(capsules, has_aux=True)(q)

    def one(e, de, r):
        def against(oe, o_r, w):
            s, _, diff = closest_points(e[0], e[1], oe[0], oe[1])
            dist = jnp.sqrt(diff @ diff + EPS)
            grad = (diff / dist) @ ((1.0 - s) * de[0] + s * de[1])
            return jnp.where(w > 0, dist - r - o_r, FAR), jnp.where(w > 0, grad, 0.0)

        return jax.vmap(against)(ob_ends, ob_radii, weight)

    pairs, jac = jax.vmap(one)(ends, ends_jac, radii)  # (S, K), (S, K, n)
    c = jnp.min(pairs, axis=1)
    nearest = (pairs <= c[:, None]).astype(pairs.dtype)  # ∂c_i/∂c_ik (ties share)
    nearest = nearest / jnp.sum(nearest, axis=1, keepdims=True)
    dV_dc = -jnp.maximum(0.0, d0 - c) / d0**2
    repel = -gain * jnp.einsum("s,sk,skn->n", dV_dc, nearest, jac)
    P = jnp.eye(chain.n) - Jd @ J
    S, K = pairs.shape
    return ClearanceTerms(P @ repel, repel, c, pairs.reshape(S * K), jac.reshape(S * K, -1))


def null_space_clearance(chain, q, J, Jd, hand, ob_ends, ob_radii, weight, d0, gain):
    """``(I − J# J)(−k_c ∇V)`` for one arm, the unprojected ``−k_c ∇V`` (for motions with no
    hand task: a retreat) and the smallest clearance to the obstacle capsules."""
    t = clearance_terms(chain, q, J, Jd, hand, ob_ends, ob_radii, weight, d0, gain)
    return t.null_space, t.repulsion, jnp.min(t.clearances)


def object_capsule(centre, radius: float, z_top: float) -> tuple[np.ndarray, np.ndarray]:
    """The object with what it stands on, as one vertical capsule of the object's radius from
    the floor to the object's top: it holds the cylinder, its top rim included (a capsule
    ending lower leaves the rim outside: a Panda wrist once passed 5.7 cm clear of such a
    capsule and into the object), and the narrower pedestal; its cap adds a dome of one radius
    above the top."""
    c = np.asarray(centre, float)
    ends = np.array([[[c[0], c[1], 0.0], [c[0], c[1], z_top]]])
    return ends, np.array([radius])


def covering_capsules(
    inset_curve: np.ndarray, outline: np.ndarray, spacing: float, z_top: float
) -> tuple[np.ndarray, np.ndarray]:
    """Vertical capsules (floor to ``z_top``) on points ``spacing`` apart along a closed curve
    inside a prism's ``outline`` (both (n, 2), first point repeated), each as wide as the
    farthest outline point nearer to it than to any other (plus half the outline's point
    spacing): every point of the outline lies in one, so they cover the prism's side
    conservatively — by construction, where a fixed radius would leave the corners out."""
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(inset_curve, axis=0).T))])
    count = max(3, int(np.ceil(arc[-1] / spacing)))
    s = np.linspace(0.0, arc[-1], count, endpoint=False)
    xy = np.stack([np.interp(s, arc, inset_curve[:, 0]), np.interp(s, arc, inset_curve[:, 1])], 1)
    rim = outline[:-1]
    gaps = np.hypot(*(rim[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))  # (rim, count)
    nearest = np.argmin(gaps, axis=1)
    reach = np.zeros(count)
    np.maximum.at(reach, nearest, gaps[np.arange(len(rim)), nearest])
    step = float(np.max(np.hypot(*np.diff(outline, axis=0).T)))
    ends = np.stack([np.c_[xy, np.zeros(count)], np.c_[xy, np.full(count, z_top)]], axis=1)
    return ends, reach + step / 2.0


__all__ = [
    "ClearanceTerms",
    "arm_capsules",
    "link_points",
    "clearance_terms",
    "closest_points",
    "nearest_clearances",
    "pair_clearances",
    "potential_of",
    "clearance_potential",
    "min_clearance",
    "null_space_clearance",
    "object_capsule",
    "covering_capsules",
    "segment_distance",
    "segments_of",
]
