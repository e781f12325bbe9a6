"""The CBF-QP baseline: go-to-goal unicycles behind a decentralized control-barrier-function QP.

Not in the thesis. The field's standard baseline (issue 23, item 5), as the Robotarium's
barrier certificates (Wang, Ames & Egerstedt 2017, "Safety barrier certificates for
collisions-free multirobot systems"; the Robotarium's ``create_unicycle_barrier_certificate``)
and the CBF-QP baselines of GCBF+ (Zhang et al. 2024) build it: a nominal go-to-goal law, made
safe by the smallest change that satisfies a barrier condition for every neighbour and
obstacle. Agent i uses its own pose, its goal (a follower's from the sensed pose of its source)
and the sensed poses of the others and the obstacles — the decentralization of Section 3.1.

**The near-identity diffeomorphism.** Agent i is steered through the point ``p̃_i = q_i + l_i
(cos θ_i, sin θ_i)`` a distance ``l_i`` ahead of its wheel axle, which is a single integrator:
``ṗ̃_i = R(θ_i) z_i`` with the body-frame velocity ``z_i = (u_i, l_i ω_i)``, so ``u = z_1``,
``ω = z_2 / l``. Here ``l_i = arrive_radius_i / 2`` (half the arrive radius of the hybrid
law's parameters): small enough that the margin it adds (below) never blocks a goal at the
thesis's 5 mm stand-off, whatever the goal heading.

**Nominal.** ``v_i = sat(K_v ‖q_di − q_i‖, u_max) · (q_di − q_i)/‖q_di − q_i‖`` toward the goal
*point* (``agent_goals``), applied to ``p̃_i``: in the body frame ``z_nom = R(θ_i)ᵀ v_i``, i.e.
``u = v·e_θ`` and ``ω = v·e_⊥ / l`` (turn toward the goal, drive along the heading). Its rest
point is the axle at the goal (``v`` is computed from ``q_i``, not ``p̃_i``), so the position
converges to any tolerance. **Arrive mode** (``‖q_i − q_di‖ < arrive_radius``, as the hybrid
law): ``ω = sat(K_ω wrap(θ_di − θ_i), ω_max)``, ``u = sat(K_v e_θ·(q_di − q_i), u_max)``: turn
to the goal heading while driving along the heading toward the goal (the nominal never moves
the axle away from it). ``sat`` is the hybrid
law's soft saturation (odd, increasing, below its bound).

**Safety filter.** Agent i solves its own QP in ``z`` (two variables)::

    min ‖z − z_nom‖²  (= ‖ṗ̃ − v_nom‖², R is a rotation)
    s.t. 2 (p̃_i − p̃_j)ᵀ R z ≥ −(γ/2) h_ij,  h_ij = ‖p̃_i − p̃_j‖² − (r_i + l_i + r_j + l_j)²
         ∇h_im(p̃_i)ᵀ R z ≥ −γ h_im,         h_im = d(p̃_i, K_m)² − (r_i + l_i + r_m)²
         |u| ≤ u_max,  |l ω| ≤ l ω_max      (box constraints: the input bounds, exactly)

over every other agent j and every obstacle m it senses (all of them without a sensing
radius; with ``sys.sensing`` those whose clearance to ``p̃_i``'s disc is below the radius,
tested on all pairs: the cell lists are not used). ``p̃_j`` is computed from j's sensed pose,
its heading included (as a follower's goal already is).
Each agent takes half of each pair's responsibility: when both hold their halves,
``ḣ_ij ≥ −γ h_ij``. The disc of radius ``r_i + l_i`` around ``p̃_i`` contains the agent's own
disc, so ``h ≥ 0`` keeps the agents themselves apart (a conservative margin of ``l``).
Circles are in closed form; other shapes (``sys.shapes``) use the registry's factor
``β = d(q, K)² − (r_i + l_i + r_m)²`` (:func:`~dualarm.fields.obstacles.shape_factors`, the
(3.4) factor, equal to the circle's formula for circles) and its gradient by :func:`jax.jacfwd`.
Every row is divided by ``‖∇h‖`` (the same constraint, in m/s). ``γ = K_v``: a clearance may
shrink no faster than ``e^{−K_v t}``, the time scale on which the nominal closes on its goal.

**Solver.** The constraint matrices are built in JAX; the QPs are solved by DAQP (a dual
active-set solver, exact on its active set) through :mod:`qpsolvers`, called with
:func:`jax.pure_callback` (``vmap_method="broadcast_all"``: one host call solves every agent of
every run of a vmapped batch). Where the nominal clipped to the box already satisfies every
barrier row it *is* the QP's solution (it solves the box-only relaxation and is feasible): no
solver is called for that agent, and in a single run no host call is made at all while no
agent needs one (under ``vmap`` the :func:`jax.lax.cond` becomes a select, so a batch calls
the host at every evaluation). The generated C cannot translate a host callback, so this law
runs as XLA code (:func:`dualarm.end_effectors.run.native_if_possible` warns once and falls back;
a batch's entry-by-entry evaluation cannot unroll the ``cond`` and runs as a plain ``vmap``).
Executables with a host callback cannot be serialized, so every process compiles it anew.

**Infeasible QP.** ``z = 0`` (stop) satisfies every row whose ``h ≥ 0`` and the box; a QP can
only be infeasible where some ``h < 0`` (a start inside a margin, or a coarse step across it).
There the agent stops (``u = ω = 0``), the safest action: it does not move deeper, and the
run's stall detector ends it if nothing else moves. :func:`cbf_commands` reports which agents
were filtered or stopped.

**Known limits** (those of every CBF-QP): it deadlocks where the nominal is parallel to ``∇h``
— an agent straight before a flat side with its goal behind it (the capsule of ``arm_link``),
two agents pressing on each other (a follower whose goal is the leader's mirror image) — and
what it keeps apart are the look-ahead discs: point agents' axles may come as close as ``l``
(0.25 mm at the default arrive radius), kept positive but no more.

Requires ``pip install "dualarm[baseline]"`` (qpsolvers and DAQP); without them, selecting the
law is a one-line error naming the extra. Branch codes: 7 drive, 8 arrive.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from dualarm.angles import cos_sin, safe_atan2, wrap_angle
from dualarm.extras import require
from dualarm.fields.dipolar import DipolarSystem, agent_goals, own_gradients
from dualarm.fields.obstacles import shape_factors, shape_radii
from dualarm.laws.hybrid import HYBRID_LIMITS, soft_saturation
from dualarm.laws.registry import Law, LawOutput, register_law

BRANCH_DRIVE, BRANCH_ARRIVE = 7, 8
QP_SOLVER = "daqp"  # the qpsolvers backend (the `baseline` extra installs it)
PRIMAL_TOL = 1e-10  # m/s: DAQP's primal feasibility tolerance on the normalized rows
BOUND = 1e30  # what stands for an infinite input bound in the solver's box

# status of an agent's command (cbf_commands)
NOMINAL, FILTERED, STOPPED = 0, 1, 2


class BarrierRows(NamedTuple):
    """Each agent's QP, in the body frame ``z = (u, l ω)``: ``A z ≥ b`` on the ``valid`` rows,
    ``lb ≤ z ≤ ub``. Rows: the N agents (its own row invalid), the M circles, the M' other
    shapes; a row is invalid (``0 ≥ −1``) for itself and for what it does not sense."""

    A: jax.Array  # (N, K, 2)
    b: jax.Array  # (N, K)
    valid: jax.Array  # (N, K) bool
    lb: jax.Array  # (N, 2)
    ub: jax.Array  # (N, 2)


class CbfCommands(NamedTuple):
    u: jax.Array  # (N,)
    omega: jax.Array  # (N,)
    branch: jax.Array  # (N,) BRANCH_DRIVE or BRANCH_ARRIVE
    theta_nh: jax.Array  # (N,) the direction the nominal asks for (the goal heading in arrive)
    z_nom: jax.Array  # (N, 2) the nominal body-frame velocity of p̃
    z: jax.Array  # (N, 2) the filtered one
    status: jax.Array  # (N,) NOMINAL, FILTERED or STOPPED (infeasible QP)
    rows: BarrierRows


def projection_distance(sys: DipolarSystem) -> jax.Array:
    """``l_i``: how far ahead of the axle the steered point sits (half the arrive radius)."""
    return 0.5 * jnp.asarray(sys.arrive_radius)


def look_ahead(sys: DipolarSystem, P: jax.Array) -> jax.Array:
    """``p̃_i = q_i + l_i (cos θ_i, sin θ_i)`` for every agent, (N, 2)."""
    c, s = cos_sin(P[:, 2])
    return P[:, :2] + projection_distance(sys)[:, None] * jnp.stack([c, s], axis=1)


def nominal(sys: DipolarSystem, P: jax.Array):
    """``(z_nom, arrive, theta_nh)``: the go-to-goal body-frame velocity of every ``p̃_i``."""
    goal = agent_goals(sys, P)
    d = goal[:, :2] - P[:, :2]
    dist = jnp.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2)
    safe = jnp.where(dist > 0, dist, 1.0)
    speed = soft_saturation(sys.Kv * dist, sys.u_max)
    v = jnp.where(dist[:, None] > 0, d * (speed / safe)[:, None], 0.0)  # world frame
    c, s = cos_sin(P[:, 2])
    drive = jnp.stack([v[:, 0] * c + v[:, 1] * s, -v[:, 0] * s + v[:, 1] * c], axis=1)
    l = projection_distance(sys)
    u_arrive = soft_saturation(sys.Kv * (d[:, 0] * c + d[:, 1] * s), sys.u_max)
    w_arrive = soft_saturation(sys.Kw * wrap_angle(goal[:, 2] - P[:, 2]), sys.omega_max)
    arrive = dist < sys.arrive_radius
    z_nom = jnp.where(arrive[:, None], jnp.stack([u_arrive, l * w_arrive], axis=1), drive)
    theta_nh = jnp.where(arrive, goal[:, 2], safe_atan2(v[:, 1], v[:, 0]))
    return z_nom, arrive, theta_nh


def _sensed(h: jax.Array, s: jax.Array, sys: DipolarSystem) -> jax.Array:
    """Whether a pair with barrier ``h = d² − s²`` is sensed: always without a sensing radius,
    else where its clearance ``d − s`` is below the radius."""
    if sys.sensing is None:
        return jnp.ones(h.shape, dtype=bool)
    d = jnp.sqrt(jnp.maximum(h + s**2, 0.0))
    return d - s < sys.sensing.radius


def barrier_rows(sys: DipolarSystem, P: jax.Array) -> BarrierRows:
    """The barrier conditions of every agent's QP (module docstring), in JAX."""
    n = P.shape[0]
    gamma = sys.Kv
    l = projection_distance(sys)
    grow = sys.radius + l  # the disc around p̃_i that holds the agent's disc
    p = look_ahead(sys, P)

    diff = p[:, None, :] - p[None, :, :]  # (N, N, 2)
    s_a = grow[:, None] + grow[None, :]
    h_a = jnp.sum(diff**2, axis=-1) - s_a**2
    grads = [2.0 * diff]
    hs = [h_a]
    gains = [0.5 * gamma[:, None] * jnp.ones_like(h_a)]  # half of each pair's responsibility
    sensed = [_sensed(h_a, s_a, sys) & ~jnp.eye(n, dtype=bool)]

    if sys.obstacle_radius.shape[-1] > 0:
        diff_o = p[:, None, :] - sys.obstacle_center[None, :, :]  # (N, M, 2)
        s_o = grow[:, None] + sys.obstacle_radius[None, :]
        h_o = jnp.sum(diff_o**2, axis=-1) - s_o**2
        grads.append(2.0 * diff_o)
        hs.append(h_o)
        gains.append(gamma[:, None] * jnp.ones_like(h_o))
        sensed.append(_sensed(h_o, s_o, sys))

    if sys.shapes is not None:
        shapes = sys.shapes

        def beta(q, r):
            return shape_factors(shapes, q, r)

        h_s = jax.vmap(beta)(p, grow)  # (N, M')
        g_s = jax.vmap(jax.jacfwd(beta))(p, grow)  # (N, M', 2)
        s_s = grow[:, None] + shape_radii(shapes)[None, :]
        grads.append(g_s)
        hs.append(h_s)
        gains.append(gamma[:, None] * jnp.ones_like(h_s))
        sensed.append(_sensed(h_s, s_s, sys))

    grad = jnp.concatenate(grads, axis=1)  # (N, K, 2) world frame
    h = jnp.concatenate(hs, axis=1)
    g = jnp.concatenate(gains, axis=1)
    valid = jnp.concatenate(sensed, axis=1)
    c, s = cos_sin(P[:, 2])
    a_u = grad[..., 0] * c[:, None] + grad[..., 1] * s[:, None]  # ∇h · e_θ
    a_w = -grad[..., 0] * s[:, None] + grad[..., 1] * c[:, None]  # ∇h · e_⊥
    norm = jnp.sqrt(a_u**2 + a_w**2)
    valid = valid & (norm > 0)
    scale = jnp.where(valid, norm, 1.0)
    A = jnp.where(valid[..., None], jnp.stack([a_u, a_w], axis=-1) / scale[..., None], 0.0)
    b = jnp.where(valid, -g * h / scale, -1.0)
    bound = jnp.stack([jnp.minimum(sys.u_max, BOUND), jnp.minimum(l * sys.omega_max, BOUND)], 1)
    return BarrierRows(A=A, b=b, valid=valid, lb=-bound, ub=bound)


def solve_barrier_qps(A, b, valid, z_nom, lb, ub, need=None) -> tuple[np.ndarray, np.ndarray]:
    """Host side: ``min ‖z − z_nom‖² s.t. A z ≥ b (valid rows), lb ≤ z ≤ ub`` for every agent
    (any leading axes) by DAQP through qpsolvers. Returns ``(z, status)``; ``z = 0`` and
    STOPPED where infeasible. ``need`` (bool, one per agent): which agents' box-clipped
    nominal violates a row (computed here when None); the others keep it, it is their
    solution."""
    import qpsolvers  # the `baseline` extra (checked when the law is traced)

    A, b, z_nom, lb, ub = (np.asarray(x, dtype=np.float64) for x in (A, b, z_nom, lb, ub))
    valid = np.asarray(valid, dtype=bool)
    lead = z_nom.shape[:-1]
    A = A.reshape(-1, *A.shape[-2:])
    b = b.reshape(-1, b.shape[-1])
    valid = valid.reshape(-1, valid.shape[-1])
    z_nom, lb, ub = (x.reshape(-1, 2) for x in (z_nom, lb, ub))
    z = np.clip(z_nom, lb, ub)  # the box-only solution
    if need is None:
        slack = A[..., 0] * z[:, None, 0] + A[..., 1] * z[:, None, 1] - b
        need = np.any(valid & (slack < 0), axis=1)
    status = np.zeros(z.shape[0], dtype=np.int32)
    eye = np.eye(2)
    for a in np.flatnonzero(np.asarray(need).reshape(-1)):
        rows = valid[a]
        x = qpsolvers.solve_qp(
            eye,
            -z_nom[a],
            -A[a, rows],
            -b[a, rows],
            lb=lb[a],
            ub=ub[a],
            solver=QP_SOLVER,
            primal_tol=PRIMAL_TOL,
        )
        if x is None:  # infeasible (some h < 0): stop
            z[a], status[a] = 0.0, STOPPED
        else:
            z[a], status[a] = x, FILTERED
    return z.reshape(*lead, 2), status.reshape(lead)


def _solve_packed(packed: np.ndarray) -> np.ndarray:
    """:func:`solve_barrier_qps` on one packed array (..., N, 4K + 7) → (..., N, 3) ``(z,
    status)``: each argument of a host callback costs ~50 µs, more than a QP."""
    packed = np.asarray(packed)
    k = (packed.shape[-1] - 7) // 4
    A = packed[..., : 2 * k].reshape(*packed.shape[:-1], k, 2)
    b = packed[..., 2 * k : 3 * k]
    valid = packed[..., 3 * k : 4 * k] > 0.5
    z_nom, lb, ub = (packed[..., 4 * k + 2 * c : 4 * k + 2 * c + 2] for c in range(3))
    need = packed[..., -1] > 0.5
    z, status = solve_barrier_qps(A, b, valid, z_nom, lb, ub, need)
    return np.concatenate([z, status[..., None]], axis=-1).astype(packed.dtype)


def filtered(rows: BarrierRows, z_nom: jax.Array) -> tuple[jax.Array, jax.Array]:
    """``(z, status)`` of every agent's QP. Where the box-clipped nominal satisfies every row
    it is kept (the QP's solution); the others are solved on the host
    (:func:`solve_barrier_qps`), and where no agent needs a QP the host is not called (a single
    run; under ``vmap`` the call is made for the batch)."""
    require("qpsolvers", "law")
    require("daqp", "law")
    n = z_nom.shape[0]
    z_box = jnp.clip(z_nom, rows.lb, rows.ub)
    slack = rows.A[..., 0] * z_box[:, None, 0] + rows.A[..., 1] * z_box[:, None, 1] - rows.b
    need = jnp.any(rows.valid & (slack < 0), axis=1)
    dtype = z_nom.dtype
    packed = jnp.concatenate(
        [
            rows.A.reshape(n, -1),
            rows.b,
            rows.valid.astype(dtype),
            z_nom,
            rows.lb,
            rows.ub,
            need.astype(dtype)[:, None],
        ],
        axis=1,
    )

    def solve(packed):
        return jax.pure_callback(
            _solve_packed,
            jax.ShapeDtypeStruct((n, 3), dtype),
            packed,
            vmap_method="broadcast_all",
        )

    def keep(packed):
        return jnp.concatenate([z_box, jnp.zeros((n, 1), dtype)], axis=1)

    out = jax.lax.cond(jnp.any(need), solve, keep, packed)
    return out[:, :2], out[:, 2].astype(jnp.int32)


def cbf_commands(sys: DipolarSystem, P: jax.Array) -> CbfCommands:
    """Every agent's nominal, its QP and the filtered inputs (module docstring)."""
    z_nom, arrive, theta_nh = nominal(sys, P)
    rows = barrier_rows(sys, P)
    z, status = filtered(rows, z_nom)
    l = projection_distance(sys)
    return CbfCommands(
        u=z[:, 0],
        omega=jnp.clip(z[:, 1] / l, -sys.omega_max, sys.omega_max),  # |z_2| ≤ l ω_max, to round-off
        branch=jnp.where(arrive, BRANCH_ARRIVE, BRANCH_DRIVE),
        theta_nh=theta_nh,
        z_nom=z_nom,
        z=z,
        status=status,
        rows=rows,
    )


def evaluate(sys: DipolarSystem, P: jax.Array, reading: str) -> LawOutput:
    """The CBF-QP baseline; ``reading`` (of (4.7)) does not apply. Its ``field`` is the
    thesis's (3.2) at P, recorded for comparison: the law does not steer on it."""
    out = cbf_commands(sys, P)
    return LawOutput(
        u=out.u,
        omega=out.omega,
        branch=out.branch,
        theta_nh=out.theta_nh,
        field=own_gradients(sys, P),
    )


register_law(
    Law(
        name="cbf_qp",
        title="CBF-QP baseline (not in the thesis)",
        evaluate=evaluate,
        branches={BRANCH_DRIVE: "cbf_drive", BRANCH_ARRIVE: "cbf_arrive"},
        aliases=("cbf",),
        clipped=False,
        default_limits=HYBRID_LIMITS,
        equation="not in the thesis (Wang, Ames & Egerstedt 2017)",
    )
)
