"""The modulated law: a dipolar attractor bent around every obstacle, with a barrier on the speed.

Not in the thesis. Designed from where the dipolar navigation field stalls outside circle worlds
(docs/convergence.md, "The modulated law"): φ of (3.2) is a navigation function only for sphere
worlds and large enough k, and capsules, boxes and crowds make local minima of it at any k. This
law keeps what the thesis's system is — decentralized, reactive feedback on a dipolar field with
a leader–follower formation — and replaces the gradient of φ by a *modulated dynamical system*
(Khansari-Zadeh & Billard 2012; Huber, Billard & Slotine 2019), whose flow enters no star-shaped
obstacle by construction and has no spurious attractor around a convex one:

For agent i at ``q`` with heading θ, goal ``p_d = (q_d, θ_d)`` (a follower's from the sensed pose
of its source), ``e = q − q_d``, ``n_d = (cos θ_d, sin θ_d)``, ``a = e·n_d``:

* **One-sided dipolar attractor** ``f = Kv (−c e + (b/‖e‖)(−b n_d + a m_d))`` (``m_d`` = n_d
  turned +90°, ``b = e·m_d``, c = ``RADIAL``): ``d‖e‖/dt = −Kv c ‖e‖`` and ψ = atan2(b, a) turns
  to π at the rate ``Kv sin ψ`` — the goal is the only equilibrium, the flow is the same at any
  length scale (degree 1 in e), and every flow line arrives from behind the goal along +n_d,
  tangent to its axis. The line in front of the goal (through the object an end effector
  faces) repels; a two-sided dipole led agents onto the object's back (:func:`dipolar_attractor`).
* **Modulation** by every obstacle and every other agent m, in turn, on the reference direction
  r (from the shape's centre, ``ObstacleShape.reference_point``; the normal n for circles and
  agents) and the boundary's tangent t: ``v = α r + β t → λ_r α r + λ_t β t``, with
  ``λ_r = 1 − w_m/Γ_m`` when v points into m (else 1: no tail effect), ``λ_t = 1 + w_m/Γ_m``,
  ``Γ_m = 1 + (c_m − δ)₊/‖e‖`` (``c_m`` the clearance, δ = ``MARGIN`` ‖e‖ and 0 around an
  obstacle that holds the goal: scale-free, and fading as the agent nears a goal that may lie
  next to an object), ``w_m ∝ 1/c_m`` (1 at m's boundary, 0 at the others'). At m's boundary
  the flow has no inward component (:func:`modulate`).
* **Keep right.** Where two agents head into each other (v·n_ij < 0) the agent adds
  ``κ w_ij/Γ_ij (−v·n_ij) t_ij`` with ``t_ij`` the normal turned +90°: each passes the other on
  its own right, which breaks the head-on saddle of two agents (and the mirror symmetry of a
  mirror formation, where both would otherwise turn the same way and meet).
* **Unicycle.** ``v`` softly saturated to ``u_max``, ``u = v·(cos θ, sin θ)``; the heading turns
  to the axis (forwards or backwards, as the hybrid law) of v tilted outwards from whatever is
  within ``STANDOFF`` of its margin (:func:`heading_target`), ``ω = sat(K_ω e_θ, ω_max)``;
  inside ``arrive_radius`` the heading turns to θ_d instead.
* **Barrier on the speed.** A unicycle lags the flow it follows, so the speed is clipped to the
  interval where every clearance obeys ``ċ_m ≥ −γ(c_m − c_f)`` under the agent's own motion,
  ``γ(g) = α g min(1, g/δ_m)`` (α = Kv; δ_m the flow's margin, or the goal's clearance where
  smaller; the agents' shared clearance gets α/2 from each, so the pair obeys it when both do;
  ``c_f`` a floor of 1e-6 of δ_m, against round-off). The interval always contains u = 0: it
  is never infeasible, and in continuous time no clearance falls below ``min(c(0), c_f) > 0``.
  Within δ_m the rate is quadratic: an agent held against something (at the stagnation point
  behind an obstacle, or pressed by another) closes in as ``δ/(1 + αt)``, not ``e^{−αt}``,
  which at dt = 1e-2 had carried agents to 1e-5 m. The clip is Lipschitz, closed-form, and
  one scalar: no QP.

The thesis's k, λ, ε_nh and h are not used: nothing to tune.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from dualarm.angles import cos_sin, safe_atan2, wrap_angle
from dualarm.arrays import Array
from dualarm.fields.dipolar import DipolarSystem, OwnGradient, agent_goals
from dualarm.fields.obstacles import ShapeSet, shape_class, shape_clearances, shape_radii
from dualarm.laws.hybrid import fold_to_axis, soft_saturation
from dualarm.laws.registry import Law, LawOutput, register_law

BRANCH_DRIVE, BRANCH_ARRIVE = 5, 6
MODULATED_LIMITS = (float("inf"), 10.0)  # (u_max, ω_max): speed bounded by Kv‖e‖ alone
RADIAL = 0.5  # c: the attractor's radial rate, against its turning rate 1 (tangent arrival)
# κ: the sidestep of two agents heading into each other (1 jammed 64-agent crowds at the
# centre; 4 makes a roundabout of them: docs/convergence.md)
KEEP_RIGHT = 4.0
SIDE_GAIN = 5.0  # how strongly the sidestep turns away from a side where other things are near
MARGIN = 0.03  # the flow keeps this fraction of its distance to the goal from every boundary
MAX_OBLIQUITY = 2.0  # largest |tan| of the angle between the reference direction and the normal
# the barrier keeps this fraction of the margin (or of the goal's clearance): a floor for round-off
# (an agent pressed for seconds would otherwise creep to 1e-17 m and through); larger floors
# were measured to hold agents that must slide past a seated one (docs/convergence.md)
FLOOR = 1e-6
AGENT_FLOOR = 1e-6  # the same for a pair of agents
STANDOFF = 0.1  # the heading turns outwards within this fraction of the margin
UNROLLED_COLUMNS = 8  # up to this many agents + obstacles the modulation is unrolled
TINY = 1e-300


def dipolar_attractor(q: jax.Array, goal: jax.Array, gain: Array) -> jax.Array:
    """``f(e) = Kv (−c e + (b/‖e‖)(−b n_d + a m_d))`` for every agent, (N, 2); 0 at the goal.

    ``a = e·n_d``, ``b = e·m_d`` (``m_d`` = n_d turned +90°), ψ = atan2(b, a): the distance
    shrinks at the rate ``Kv c`` and ψ turns towards π at the rate ``Kv sin ψ``, so every flow
    line arrives from behind the goal along +n_d, tangent to its axis (π − ψ ∝ ‖e‖^(1/c)).
    One-sided on purpose: the line ψ = 0 in front of the goal (through the object an end
    effector faces) repels, where a two-sided dipole would lead onto it, behind the object.
    """
    e = q - goal[:, :2]
    cos_d, sin_d = cos_sin(goal[:, 2])
    a = e[:, 0] * cos_d + e[:, 1] * sin_d
    b = -e[:, 0] * sin_d + e[:, 1] * cos_d
    dist = jnp.sqrt(e[:, 0] ** 2 + e[:, 1] ** 2)
    sin_psi = jnp.where(dist > 0, b / jnp.where(dist > 0, dist, 1.0), 0.0)
    along_n = sin_psi * (-b)  # the turn of ψ, on n_d and m_d
    along_m = sin_psi * a
    fx = -RADIAL * e[:, 0] + along_n * cos_d - along_m * sin_d
    fy = -RADIAL * e[:, 1] + along_n * sin_d + along_m * cos_d
    return jnp.asarray(gain)[:, None] * jnp.stack([fx, fy], axis=1)


def _unit(d: jax.Array) -> tuple[jax.Array, jax.Array]:
    """``(d/‖d‖, ‖d‖)`` on the last axis (0 and 0 for d = 0)."""
    norm = jnp.sqrt(jnp.sum(d**2, axis=-1))
    safe = jnp.where(norm > 0, norm, 1.0)
    return jnp.where(norm[..., None] > 0, d / safe[..., None], 0.0), norm


def shape_normals(shapes: ShapeSet, Q: jax.Array, agent_radius: Array):
    """Clearance ``d(q, K) − r − r_i``, the outward unit normal and the unit reference
    direction (from the shape's :meth:`~dualarm.fields.obstacles.ObstacleShape.reference_point`,
    else the normal) of every agent to every obstacle of ``shapes``: (N, M'), (N, M', 2) twice.
    The normal is the autodiff gradient of the shape's ``d²`` (inside the core, where that is
    zero, the reference direction)."""

    def one(q, r):
        out_c, out_n, out_r = [], [], []
        for kind, p in shapes.groups.items():
            cls = shape_class(kind)

            def d_sq(point, one_p, cls=cls):
                return cls.core_distance_sq(one_p, point, jnp)

            val, grad = jax.vmap(jax.value_and_grad(d_sq), in_axes=(None, 0))(q, p)
            dist = jnp.sqrt(jnp.maximum(val, 0.0))
            safe = jnp.where(dist > 0, dist, 1.0)
            normal = jnp.where(dist[:, None] > 0, grad / (2.0 * safe[:, None]), 0.0)
            ref = jax.vmap(lambda one_p, cls=cls: cls.reference_point(one_p, jnp))(p)
            if isinstance(ref, type(None)):
                out_r.append(normal)
            else:
                away = _unit(q[None, :] - ref)[0]
                out_r.append(away)
                # inside the core (d = 0: a hand sensed over the object, never in a kinematic
                # run) the direction out from the reference point, where ∇d² is zero
                normal = jnp.where(dist[:, None] > 0, normal, away)
            out_n.append(normal)
            out_c.append(dist)
        dist = jnp.concatenate(out_c)
        return dist - shape_radii(shapes) - r, jnp.concatenate(out_n), jnp.concatenate(out_r)

    return jax.vmap(one)(Q, agent_radius)


class Surroundings(NamedTuple):
    """What agent i senses, as columns of one (N, K) table (agents, then circles, then the
    other shapes): the clearance, the outward normal ``n`` and the reference direction ``r``
    ((N, K, 2); r = n for agents and circles), ``agent`` (the column is another agent) and
    ``used`` (False for i itself and, with a sensing radius, for what is beyond it)."""

    clearance: jax.Array
    normal: jax.Array
    reference: jax.Array
    agent: jax.Array
    used: jax.Array
    goal_clearance: jax.Array  # of i's goal to the column's obstacle (inf for agents)


def surroundings(sys: DipolarSystem, P: jax.Array, goal: jax.Array) -> Surroundings:
    """The :class:`Surroundings` of every agent at poses P, whose goals are ``goal``."""
    n = P.shape[0]
    q = P[:, :2]
    n_aa, d_aa = _unit(q[:, None, :] - q[None, :, :])
    c_aa = d_aa - (sys.radius[:, None] + sys.radius[None, :])
    n_ao, d_ao = _unit(q[:, None, :] - sys.obstacle_center[None, :, :])
    c_ao = d_ao - (sys.radius[:, None] + sys.obstacle_radius[None, :])
    c, normal, ref = [c_aa, c_ao], [n_aa, n_ao], [n_aa, n_ao]
    g = goal[:, :2]
    d_go = jnp.sqrt(jnp.sum((g[:, None, :] - sys.obstacle_center[None, :, :]) ** 2, axis=-1))
    goal_c = [
        jnp.full_like(c_aa, jnp.inf),
        d_go - (sys.radius[:, None] + sys.obstacle_radius[None, :]),
    ]
    if sys.shapes is not None:
        c_s, n_s, r_s = shape_normals(sys.shapes, q, sys.radius)
        c.append(c_s)
        normal.append(n_s)
        ref.append(r_s)
        goal_c.append(shape_clearances(sys.shapes, g, sys.radius))
    clearance = jnp.concatenate(c, axis=1)
    k = clearance.shape[1]
    agent = jnp.broadcast_to(jnp.arange(k)[None, :] < n, (n, k))
    used = jnp.broadcast_to(jnp.arange(k)[None, :] != jnp.arange(n)[:, None], (n, k))
    if sys.sensing is not None:
        used = used & (clearance < sys.sensing.radius)
    normals = jnp.concatenate(normal, axis=1)
    reference = bounded_reference(normals, jnp.concatenate(ref, axis=1))
    goal_clearance = jnp.concatenate(goal_c, axis=1)
    return Surroundings(clearance, normals, reference, agent, used, goal_clearance)


def bounded_reference(n: jax.Array, r: jax.Array) -> jax.Array:
    """The reference direction turned towards the normal until ``|tan ∠(r, n)| ≤
    MAX_OBLIQUITY``: the modulation divides by ``r·n``, which a long thin shape makes small."""
    r_n = jnp.sum(r * n, axis=-1)
    r_t = -r[..., 0] * n[..., 1] + r[..., 1] * n[..., 0]
    slope = jnp.clip(r_t / jnp.maximum(r_n, TINY), -MAX_OBLIQUITY, MAX_OBLIQUITY)
    slope = jnp.where(r_n > 0, slope, 0.0)  # behind the reference point: the normal itself
    tangent = jnp.stack([-n[..., 1], n[..., 0]], axis=-1)
    return _unit(n + slope[..., None] * tangent)[0]


def modulation_strength(s: Surroundings, length: jax.Array) -> jax.Array:
    """``w_m / Γ_m`` of every column, (N, K): ``Γ_m = 1 + (c_m − δ)₊ / ‖e‖`` with the margin
    δ = ``MARGIN`` ‖e‖ (none around an obstacle that holds i's goal: i is to rest on its
    boundary) and ``w_m ∝ 1/c_m`` from the clearance itself, so that inside one margin the
    others are still seen."""
    margin = jnp.where(s.goal_clearance <= 0, 0.0, MARGIN * length[:, None])
    gap = jnp.maximum(s.clearance - margin, 0.0) / length[:, None]  # Γ − 1
    inverse = jnp.where(s.used, length[:, None] / jnp.maximum(s.clearance, TINY), 0.0)
    weight = inverse / jnp.maximum(jnp.sum(inverse, axis=1, keepdims=True), TINY)
    return jnp.where(s.used, weight / (1.0 + gap), 0.0)


def modulate(v: jax.Array, s: Surroundings, length: jax.Array) -> jax.Array:
    """``v`` (N, 2) bent around every used column (the modulation of the module docstring):
    decomposed on the reference direction r and the tangent t of the boundary,
    ``v = α r + β t`` with ``α = (v·n)/(r·n)``, ``β = (r × v)/(r·n)``, then
    ``v ← λ_r α r + λ_t β t``. Columns in turn: unrolled for a few, a loop for many."""
    strength = modulation_strength(s, length)
    # the outward normals of everything near, weighted: where a sidestep would lead into
    near = jnp.sum(strength[:, :, None] * s.normal, axis=1)

    def bend(m, v):
        nx, ny = s.normal[:, m, 0], s.normal[:, m, 1]
        rx, ry = s.reference[:, m, 0], s.reference[:, m, 1]
        w = strength[:, m]
        used = s.used[:, m]
        r_n = jnp.where(used, rx * nx + ry * ny, 1.0)
        vn = v[:, 0] * nx + v[:, 1] * ny
        alpha = vn / r_n
        beta = (rx * v[:, 1] - ry * v[:, 0]) / r_n
        lam_r = jnp.where(vn < 0, 1.0 - w, 1.0)
        # keep right (t = n turned +90°) unless right leads into something else that is near
        others = near - w[:, None] * s.normal[:, m]
        toward = -ny * others[:, 0] + nx * others[:, 1]  # t·(the others' normals)
        # (never left: where right is blocked, the other agent's right is free, and it is the
        # one that goes round; both turning to one side would hold them face to face)
        side_sign = jnp.clip(1.0 + SIDE_GAIN * toward, 0.0, 1.0)
        side = jnp.where(s.agent[:, m] & (vn < 0), KEEP_RIGHT * side_sign * w * (-vn), 0.0)
        alpha = lam_r * alpha
        beta = (1.0 + w) * beta + side
        bent = jnp.stack([alpha * rx - beta * ny, alpha * ry + beta * nx], axis=1)
        return jnp.where(used[:, None], bent, v)  # i itself, or unsensed: nothing to bend on

    columns = s.clearance.shape[1]

    if columns <= UNROLLED_COLUMNS:
        for k in range(columns):
            v = bend(k, v)
        return v
    return jax.lax.fori_loop(0, columns, bend, v)


def barrier_reference(s: Surroundings, length: jax.Array) -> jax.Array:
    """The clearance each column's barrier is measured against, (N, K): the flow's margin
    ``MARGIN ‖e‖``, or the goal's own clearance to an obstacle where that is smaller (0 where
    the goal is inside it); 0 at the goal."""
    margin = MARGIN * length[:, None]
    return jnp.where(s.agent, margin, jnp.minimum(margin, jnp.maximum(s.goal_clearance, 0.0)))


def barrier_floor(s: Surroundings, reference: jax.Array) -> jax.Array:
    """The clearance each column's barrier keeps, (N, K): ``FLOOR`` (``AGENT_FLOOR`` for an
    agent) of its reference (:func:`barrier_reference`)."""
    return jnp.where(s.agent, AGENT_FLOOR, FLOOR) * reference


def barrier_interval(u, heading, s: Surroundings, rate, floor, reference=None):
    """``u`` clipped to where ``u (h·n_m) ≥ −γ_m(c_m − c_floor,m)`` for every used column m:
    no approach at all below a floor, above it the class-K rate ``γ(g) = α g min(1, g/c_ref)``
    (α = Kv; a pair of agents shares it, α/2 each; ``c_ref`` the column's reference, and the
    rate linear, ``α g``, where that is 0 or ``reference`` is None: the rate to compare
    with). The interval always contains 0."""
    along = jnp.sum(heading[:, None, :] * s.normal, axis=-1)  # h·n_m
    alpha = jnp.where(s.agent, 0.5, 1.0) * rate[:, None]
    gap = jnp.maximum(s.clearance - floor, 0.0)
    if reference is not None:
        ratio = jnp.where(reference > 0, gap / jnp.where(reference > 0, reference, 1.0), 1.0)
        gap = gap * jnp.minimum(ratio, 1.0)
    room = alpha * gap
    safe = jnp.where(jnp.abs(along) > 0, jnp.abs(along), 1.0)
    lower = jnp.where(s.used & (along > 0), -room / safe, -jnp.inf)
    upper = jnp.where(s.used & (along < 0), room / safe, jnp.inf)
    return jnp.clip(u, jnp.max(lower, axis=1), jnp.min(upper, axis=1))


def heading_target(v: jax.Array, s: Surroundings, length: jax.Array) -> jax.Array:
    """Where the heading turns: the flow, tilted outwards from whatever is within ``STANDOFF`` of
    the margin (by ``|v| (1 − c_m / (STANDOFF δ_m))₊ n_m``). The flow at a boundary is tangent
    to it; a heading that lags it from the inside keeps closing in at the rate the barrier
    allows, and would slide along for seconds at round-off distance."""
    margin = jnp.where(s.goal_clearance <= 0, 0.0, MARGIN * length[:, None])
    band = STANDOFF * margin
    push = jnp.where(
        s.used & (band > 0), jnp.maximum(1.0 - s.clearance / jnp.maximum(band, TINY), 0.0), 0.0
    )
    speed = jnp.sqrt(jnp.sum(v**2, axis=1))
    return v + speed[:, None] * jnp.sum(push[:, :, None] * s.normal, axis=1)


def modulated_law(sys: DipolarSystem, P: jax.Array, reverse: bool = True):
    """``(u, ω, branch, θ_v, goal, v)`` of every agent under the modulated law; ``reverse``:
    the heading turns to the nearer end of the flow's axis (it may drive backwards), else to
    the flow itself (it drives forwards, so it arrives facing along its last approach)."""
    goal = agent_goals(sys, P)
    q = P[:, :2]
    distance = jnp.sqrt(jnp.sum((q - goal[:, :2]) ** 2, axis=1))
    around = surroundings(sys, P, goal)
    f = dipolar_attractor(q, goal, sys.Kv)
    length = jnp.maximum(distance, TINY)
    reference = barrier_reference(around, length)
    floor = barrier_floor(around, reference)
    v = modulate(f, around, length)
    speed = jnp.sqrt(jnp.sum(v**2, axis=1))
    v = v * (soft_saturation(speed, sys.u_max) / jnp.where(speed > 0, speed, 1.0))[:, None]
    cos_t, sin_t = cos_sin(P[:, 2])
    heading = jnp.stack([cos_t, sin_t], axis=1)
    along_heading = v[:, 0] * cos_t + v[:, 1] * sin_t
    u = barrier_interval(along_heading, heading, around, sys.Kv, floor, reference)
    aim = heading_target(v, around, length)
    theta_v = safe_atan2(aim[:, 1], aim[:, 0])
    arrive = distance < sys.arrive_radius
    to_flow = wrap_angle(theta_v - P[:, 2])
    err = jnp.where(
        arrive, wrap_angle(goal[:, 2] - P[:, 2]), fold_to_axis(to_flow) if reverse else to_flow
    )
    omega = soft_saturation(sys.Kw * err, sys.omega_max)
    branch = jnp.where(arrive, BRANCH_ARRIVE, BRANCH_DRIVE)
    return u, omega, branch, theta_v, goal, v


def evaluate(sys: DipolarSystem, P: jax.Array, reading: str, reverse: bool = True) -> LawOutput:
    """The modulated law; (4.7)'s reading does not apply (its heading is the flow's)."""
    u, omega, branch, theta_v, goal, v = modulated_law(sys, P, reverse)
    dist_sq = jnp.sum((P[:, :2] - goal[:, :2]) ** 2, axis=1)
    zero = jnp.zeros_like(dist_sq)
    field = OwnGradient(  # what the records read as the law's field: ‖e‖ and the flow
        phi=jnp.sqrt(dist_sq),
        gamma=dist_sq,
        log_b=zero,
        bracket=jnp.concatenate([-v, zero[:, None]], axis=1),
        log_scale=zero,
        goal=goal,
    )
    return LawOutput(u=u, omega=omega, branch=branch, theta_nh=theta_v, field=field)


register_law(
    Law(
        name="modulated",
        title="modulated law (not in the thesis)",
        evaluate=evaluate,
        branches={BRANCH_DRIVE: "flow", BRANCH_ARRIVE: "arrive_flow"},
        aliases=("mod",),
        clipped=False,
        default_limits=MODULATED_LIMITS,
        equation="not in the thesis (docs/convergence.md, The modulated law)",
    )
)


def evaluate_forwards(sys: DipolarSystem, P: jax.Array, reading: str) -> LawOutput:
    """The modulated law driving forwards only (``reverse=False``)."""
    return evaluate(sys, P, reading, reverse=False)


register_law(
    Law(
        name="modulated-forward",
        title="modulated law driving forwards (not in the thesis)",
        evaluate=evaluate_forwards,
        branches={BRANCH_DRIVE: "flow", BRANCH_ARRIVE: "arrive_flow"},
        aliases=("mod-fwd",),
        clipped=False,
        default_limits=MODULATED_LIMITS,
        equation="not in the thesis (docs/convergence.md, The modulated law)",
    )
)
