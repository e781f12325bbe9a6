"""Quantities along a trajectory: φ_i, V (4.8), inputs, branches, clearances, V̇ (4.9)."""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from dualarm.fields import verlet
from dualarm.fields.dipolar import (
    DipolarSystem,
    all_navigation_functions,
    lyapunov,
    own_gradients,
    split_structure,
    with_structure,
)
from dualarm.fields.neighbours import Sensing, candidates, cell_overflow
from dualarm.fields.obstacles import shape_clearances
from dualarm.laws.feedback import feedback
from dualarm.laws.registry import law_named


def clearances(sys: DipolarSystem, P: jax.Array) -> jax.Array:
    """Euclidean clearance of every agent to every agent and obstacle, (N, N + M).

    ``‖q_i − q_j‖ − (r_i + r_j)``; the diagonal (an agent to itself) is +inf.
    """
    n = P.shape[0]
    d_agents = jnp.linalg.norm(P[:, None, :2] - P[None, :, :2], axis=-1)
    d_agents = d_agents - (sys.radius[:, None] + sys.radius[None, :])
    d_agents = jnp.where(jnp.eye(n, dtype=bool), jnp.inf, d_agents)
    d_obst = jnp.linalg.norm(P[:, None, :2] - sys.obstacle_center[None, :, :], axis=-1)
    d_obst = d_obst - (sys.radius[:, None] + sys.obstacle_radius[None, :])
    if sys.shapes is not None:  # other shapes after the circles (obstacles.field_order)
        d_obst = jnp.concatenate([d_obst, shape_clearances(sys.shapes, P[:, :2], sys.radius)], 1)
    return jnp.concatenate([d_agents, d_obst], axis=1)


def min_clearance(sys: DipolarSystem, P: jax.Array) -> jax.Array:
    """``min(clearances(sys, P))``; with a cell list, over the cell-list candidates (or the
    Verlet list ``sensing.neighbours``) only (O(N) per call): exact whenever the smallest
    clearance is below the sensing radius, since every sensed pair is a candidate (without
    overflow)."""
    sensing = sys.sensing
    if sensing is None or sensing.capacity is None:
        return jnp.min(clearances(sys, P))
    q = P[:, :2]
    lowest = jnp.min(candidate_gaps(sys, q))
    d_obst = jnp.linalg.norm(q[:, None, :] - sys.obstacle_center[None, :, :], axis=-1)
    d_obst = d_obst - (sys.radius[:, None] + sys.obstacle_radius[None, :])
    if sys.shapes is not None:
        d_obst = jnp.concatenate([d_obst, shape_clearances(sys.shapes, q, sys.radius)], 1)
    return jnp.minimum(lowest, jnp.min(d_obst, initial=jnp.inf))


def _candidates_of(sys: DipolarSystem, q: jax.Array):
    sensing: Sensing = sys.sensing  # type: ignore[assignment]  # a sensed system
    if sensing.neighbours is not None:
        return sensing.neighbours
    return candidates(q, sensing.cell_size, sensing.capacity)  # type: ignore[arg-type]  # cells


def candidate_gaps(sys: DipolarSystem, q: jax.Array, cand=None) -> jax.Array:
    """Clearances ``‖q_i − q_j‖ − (r_i + r_j)`` to each agent's candidates (N, K): the Verlet
    list ``sensing.neighbours``, else the cell list; +inf in unused slots."""
    cand = _candidates_of(sys, q) if cand is None else cand
    x, y = q[:, 0], q[:, 1]
    dx = x[:, None] - jnp.take(x, cand.index, mode="clip")
    dy = y[:, None] - jnp.take(y, cand.index, mode="clip")
    s = sys.radius[:, None] + jnp.take(sys.radius, cand.index, mode="clip")
    return jnp.where(cand.valid, jnp.sqrt(dx * dx + dy * dy) - s, jnp.inf)


def nearest_sensed(sys: DipolarSystem, P: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Per agent, the smallest clearance to another agent or an obstacle it senses (clearance
    below the sensing radius), and which: an index into agents then obstacles (the order of
    :func:`clearances`' columns); ``(inf, -1)`` where nothing is sensed. O(N·K + N·M) with the
    neighbour structure (``sensing.neighbours``, else the cell list). Exact: every sensed pair
    is a candidate (without overflow)."""
    sensing: Sensing = sys.sensing  # type: ignore[assignment]  # a sensed system
    q = P[:, :2]
    n = q.shape[0]
    cand = _candidates_of(sys, q)
    gap = candidate_gaps(sys, q, cand)
    d_obst = jnp.linalg.norm(q[:, None, :] - sys.obstacle_center[None, :, :], axis=-1)
    d_obst = d_obst - (sys.radius[:, None] + sys.obstacle_radius[None, :])
    gaps = jnp.concatenate([gap, d_obst], axis=1)
    which = jnp.concatenate(
        [cand.index, jnp.broadcast_to(n + jnp.arange(d_obst.shape[1]), d_obst.shape)], axis=1
    )
    best = jnp.argmin(gaps, axis=1)
    value = jnp.take_along_axis(gaps, best[:, None], axis=1)[:, 0]
    sensed = value < sensing.radius
    index = jnp.take_along_axis(which, best[:, None], axis=1)[:, 0]
    return jnp.where(sensed, value, jnp.inf), jnp.where(sensed, index, -1).astype(jnp.int32)


def per_agent_clearance(sys: DipolarSystem) -> bool:
    """Whether a trajectory records :func:`nearest_sensed` per agent (O(N) per record) instead
    of the N × (N + M) matrix of :func:`clearances`: with cell lists (a sensing radius and
    ``neighbours = "cells"``), the scale that wants them."""
    return sys.sensing is not None and sys.sensing.capacity is not None


def neighbour_overflow(sys: DipolarSystem, P: jax.Array) -> jax.Array:
    """True when the cell list of the sensing radius overflows (never without one)."""
    if sys.sensing is None:
        return jnp.array(False)
    return cell_overflow(P[:, :2], sys.sensing)


def lyapunov_rate(sys: DipolarSystem, P: jax.Array, law: str, reading: str) -> jax.Array:
    """V̇ along the closed loop by (4.9): Σ_i u_i (S_ii + Σ_j S_ji) + ω_i (T_ii + Σ_j T_ji)."""
    return _rate_from_inputs(sys, P, feedback(sys, P, law, reading))


def _rate_from_inputs(
    sys: DipolarSystem, P: jax.Array, out, values=all_navigation_functions
) -> jax.Array:
    # (4.9) sums u_i S_i + ω_i T_i, where S_i, T_i project Σ_j ∂φ_j/∂p_i (the cross terms
    # included) on the unicycle's directions (cos θ_i, sin θ_i, 0) and (0, 0, 1): that is
    # ∇V · f(P) with f the closed-loop velocity (3.1), so one forward-mode derivative of
    # V = Σ_j φ_j along f gives it, without forming the N × N × 3 Jacobian.
    velocity = jnp.stack(
        [out.u * jnp.cos(P[:, 2]), out.u * jnp.sin(P[:, 2]), out.omega], axis=-1
    )  # (N, 3)
    # ``values(sys, Q)``: [φ_1 … φ_N] (all pairs, or through a neighbour list)
    _, rate = jax.jvp(lambda Q: jnp.sum(values(sys, Q)), (P,), (velocity,))
    return rate


DIAGNOSTIC_ROWS = 256  # poses per call: one compiled shape for runs of every length
DIAGNOSTIC_POSE_AGENTS = 16_384  # many agents: at most this many agent-poses per block
# Diagnostics run once per run (≈ 1 ms per block): LLVM's optimisations are not worth their
# compile time here (cold fig4: 1.05 → 0.64 s of compile, 0.7 → 1.4 ms per block).
DIAGNOSTIC_COMPILE = {"xla_backend_optimization_level": 0}


def diagnostics(sys: DipolarSystem, poses, law: str, reading: str) -> dict[str, np.ndarray]:
    """Per recorded pose: φ_i, V, u, ω, branch, θ_nh, goal, clearances and V̇.

    The poses go through in blocks of DIAGNOSTIC_ROWS (the last one padded), so runs of every
    length share one compiled executable (kept on disk with the command line's cache), which
    :func:`prepare_diagnostics` can compile before the run ends.
    """
    from dualarm import executables

    poses = np.asarray(poses)
    n = poses.shape[0]
    rows = diagnostic_rows(sys)
    size = rows * max(1, math.ceil(n / rows))
    padded = np.concatenate([poses, np.repeat(poses[-1:], size - n, axis=0)])
    kernel, static, numbers = _diagnostics_call(sys, law, reading)
    blocks = [
        executables.call(
            "diagnostics",
            kernel,
            static,
            numbers,
            padded[a : a + rows],
            options=DIAGNOSTIC_COMPILE,
        )
        for a in range(0, size, rows)
    ]
    return {k: np.concatenate([np.asarray(b[k]) for b in blocks])[:n] for k in blocks[0]}


def prepare_diagnostics(sys: DipolarSystem, law: str, reading: str) -> None:
    """Compile (or load) the executable :func:`diagnostics` will use; safe in a thread."""
    from dualarm import executables

    kernel, static, numbers = _diagnostics_call(sys, law, reading)
    poses = np.zeros((diagnostic_rows(sys), *np.shape(sys.goal)))  # (rows, N, 3)
    executables.compiled("diagnostics", kernel, static, numbers, poses, options=DIAGNOSTIC_COMPILE)


def diagnostic_rows(sys: DipolarSystem) -> int:
    """Poses per diagnostics block: DIAGNOSTIC_ROWS, fewer (a power of 2, at least 8) where
    the agents are so many that a block of them would hold more than DIAGNOSTIC_POSE_AGENTS
    agent-poses (the tail of a run is padded to a whole block)."""
    n = np.shape(sys.goal)[-2]
    if n * DIAGNOSTIC_ROWS <= DIAGNOSTIC_POSE_AGENTS:
        return DIAGNOSTIC_ROWS
    return max(8, 2 ** int(math.floor(math.log2(DIAGNOSTIC_POSE_AGENTS / n))))


def _diagnostics_call(sys: DipolarSystem, law: str, reading: str):
    numbers, structure = split_structure(sys)
    kernel = jax.jit(
        functools.partial(_diagnostics_kernel, law=law, reading=reading, structure=structure)
    )
    return kernel, (law, reading, structure), numbers


def _diagnostics_kernel(numbers, poses, law: str, reading: str, structure) -> dict:
    sys = with_structure(numbers, structure)

    # a law may steer on its own slice of the field (the hybrid law: λ = 0, a weaker dipole):
    # V, V̇ of that
    steering = law_named(law).steering_field
    vsys = steering(sys) if steering is not None else sys

    if per_agent_clearance(sys):  # one pose at a time: vmapped gathers cost twice as much
        return jax.lax.map(lambda P: _diagnostics_on_list(sys, vsys, P, law, reading), poses)

    def one(P):
        out = feedback(sys, P, law, reading)
        return {
            "phi": out.field.phi,
            "V": lyapunov(vsys, P),
            "u": out.u,
            "omega": out.omega,
            "branch": out.branch,
            "theta_nh": out.theta_nh,
            "goal": out.field.goal,
            "clearance": clearances(sys, P),
            "V_dot": _rate_from_inputs(vsys, P, out),
        }

    return jax.lax.map(one, poses, batch_size=256)


def _diagnostics_on_list(sys, vsys, P, law: str, reading: str) -> dict:
    """The diagnostics of one pose in O(N·K): one neighbour list built at P serves the law,
    V (4.8) = Σ φ_i of the field the law steers on, V̇ (4.9) and the nearest sensed clearance.
    Equal to the all-pairs ones to round-off (tests)."""
    lst = verlet.build(P[:, :2], sys.sensing)
    sys, vsys = (s._replace(sensing=s.sensing.with_neighbours(lst)) for s in (sys, vsys))
    out = feedback(sys, P, law, reading)
    nearest, which = nearest_sensed(sys, P)
    values = {
        "phi": out.field.phi,
        "V": jnp.sum(out.field.phi),  # the law's field is the one V sums (4.8)
        "u": out.u,
        "omega": out.omega,
        "branch": out.branch,
        "theta_nh": out.theta_nh,
        "goal": out.field.goal,
        "clearance": nearest,
        "nearest": which,
        "V_dot": _rate_from_inputs(vsys, P, out, values=lambda s, Q: own_gradients(s, Q).phi),
    }
    # a list that could not hold every neighbour here: NaN, never a silently wrong number
    for name in ("phi", "V", "u", "omega", "theta_nh", "clearance", "V_dot"):
        values[name] = jnp.where(lst.overflow, jnp.nan, values[name])
    return values
