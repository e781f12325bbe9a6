"""Why a run ended where it did: the cause of a stall, per agent, from its final state.

A stalled agent (away from its goal when the stall detector stopped the run) is given the
first cause that fits:

* ``goal_blocked`` — its goal lies inside an obstacle or within ``BOUNDARY_TOLERANCE ×
  position_tol`` of its boundary, and the agent rests within that distance of the boundary (the
  robustness case of Section 4.3: the leader's goal inside the object, and the follower's, its
  mirror image, on its boundary); *declared* when an agent of the scenario says
  ``goal_in_obstacle = true``;
* ``heading_only`` — it is at its goal position (within ``position_tol``) and only its heading
  is off: it is turning, or held from turning;
* ``mutual_deadlock`` — another agent is nearer to it than its own goal is: they block each other
  (the crossing of fig7);
* ``sliding_set`` — the second law's Δ ≥ 0 branch holds its heading while its heading is
  nearly perpendicular to ∇_q φ_i (``|S_ii| < SLIDING_ALIGNMENT |∇_q φ_i|``), or a thesis
  law's ``u = −sgn(S_ii)·…`` is large without net motion: the chattering on S = 0 of
  docs/convergence.md;
* ``drifting`` — it still moves (``|u_i| > DRIFT_RATE × its distance to the goal``) without
  getting nearer: circling its goal, or a formation running away together (k below the number
  of factors of H·G);
* ``local_minimum`` — none of these: the field's descent is balanced where it stands.

A run *arrives* when it converged, or when it stalled with every stalled agent ``goal_blocked``
as its scenario declared.
"""

from __future__ import annotations

import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from dualarm.angles import wrap_angle_np
from dualarm.fields.dipolar import DipolarSystem, Structure, with_structure
from dualarm.fields.obstacles import shape_clearances
from dualarm.laws.feedback import feedback
from dualarm.laws.registry import law_named
from dualarm.laws.second import BRANCH_DESCEND_THETA

# every threshold is relative to the scene (a tolerance, or the agent's own distance to its goal),
# so that the same scenario at another length scale gets the same causes
BOUNDARY_TOLERANCE = 3.0  # × position_tol: "at the boundary" (the thesis goals stand off 5 mm)
SLIDING_ALIGNMENT = 0.1
DRIFT_RATE = 0.25  # 1/s: |u| above this × the distance to the goal is still moving


@functools.lru_cache(maxsize=16)
def _facts_kernel(law: str, reading: str, structure: Structure):
    def facts(numbers, P):
        sys = with_structure(numbers, structure)
        out = feedback(sys, P, law, reading)
        g = out.field.bracket[:, :2]
        heading = jnp.stack([jnp.cos(P[:, 2]), jnp.sin(P[:, 2])], axis=1)
        along = jnp.abs(jnp.sum(g * heading, axis=1))
        norm = jnp.sqrt(jnp.sum(g**2, axis=1))
        return out.field.goal, out.branch, along <= SLIDING_ALIGNMENT * norm, jnp.abs(out.u)

    return jax.jit(jax.vmap(facts))


def stall_causes(
    numbers: DipolarSystem,
    structure: Structure,
    finals: np.ndarray,
    law: str,
    reading: str,
    position_tol: np.ndarray,
    heading_tol: np.ndarray,
    declared: np.ndarray,
) -> list[list[str | None]]:
    """Per run and agent, the cause of its stall (None for an agent at its goal).

    ``numbers`` carries a leading run axis (:func:`~dualarm.fields.dipolar.split_structure`
    with ``batched=True``), ``finals`` is (runs, N, 3), the tolerances are (runs,) and
    ``declared`` (runs, N) says which agents declare ``goal_in_obstacle``.
    """
    goals, branch, sliding, speed = (
        np.asarray(a) for a in _facts_kernel(law, reading, structure)(numbers, finals)
    )
    q = finals[..., :2]
    pos_err = np.hypot(*(q - goals[..., :2]).transpose(2, 0, 1))
    head_err = np.abs(wrap_angle_np(finals[..., 2] - goals[..., 2]))
    centers = np.asarray(numbers.obstacle_center)  # (runs, M, 2)
    radii = np.asarray(numbers.obstacle_radius)
    agent_r = np.asarray(numbers.radius)  # (runs, N)
    out: list[list[str | None]] = []
    for run in range(finals.shape[0]):
        causes: list[str | None] = []
        gaps = np.linalg.norm(q[run, :, None] - q[run, None], axis=-1)
        gaps = gaps - agent_r[run][:, None] - agent_r[run][None]
        np.fill_diagonal(gaps, np.inf)
        if numbers.shapes is not None:  # other obstacle shapes: their clearance, (N, M')
            shapes = jax.tree.map(lambda x, run=run: x[run], numbers.shapes)
            shape_goal_gap = np.asarray(shape_clearances(shapes, goals[run, :, :2], agent_r[run]))
            shape_own_gap = np.asarray(shape_clearances(shapes, q[run], agent_r[run]))
        for i in range(finals.shape[1]):
            if pos_err[run, i] <= position_tol[run] and head_err[run, i] <= heading_tol[run]:
                causes.append(None)
                continue
            goal_gap = np.hypot(*(goals[run, i, :2] - centers[run]).T) - radii[run]
            goal_gap = goal_gap - agent_r[run, i]
            own_gap = np.hypot(*(q[run, i] - centers[run]).T) - radii[run] - agent_r[run, i]
            if numbers.shapes is not None:
                goal_gap = np.concatenate([goal_gap, shape_goal_gap[i]])
                own_gap = np.concatenate([own_gap, shape_own_gap[i]])
            near = BOUNDARY_TOLERANCE * position_tol[run]
            drift = DRIFT_RATE * pos_err[run, i]
            holding = (goal_gap <= near) & (own_gap <= near)
            if holding.any():
                causes.append("goal_blocked" + ("" if declared[run].any() else "_undeclared"))
            elif pos_err[run, i] <= position_tol[run]:
                causes.append("heading_only")
            elif gaps[i].min(initial=np.inf) < pos_err[run, i]:
                causes.append("mutual_deadlock")
            elif law_named(law).switching and (
                (branch[run, i] == BRANCH_DESCEND_THETA and sliding[run, i])
                or speed[run, i] > drift  # u = ±Z (or ±K_u Q) switching, no net motion
            ):
                causes.append("sliding_set")
            elif speed[run, i] > drift:
                causes.append("drifting")
            else:
                causes.append("local_minimum")
        out.append(causes)
    return out


def arrived(reason: str, causes: list[str | None]) -> bool:
    """Converged, or stalled only where the scenario declared the goal blocked."""
    if reason == "converged":
        return True
    return reason == "stalled" and all(c in (None, "goal_blocked") for c in causes)


def cause_summary(reason: str, names: list[str], causes: list[str | None]) -> dict[str, Any]:
    """The ``stall`` entry of a summary: each stalled agent's cause, and whether it arrived."""
    stalled = {n: c for n, c in zip(names, causes, strict=True) if c is not None}
    return {"arrived": arrived(reason, causes), "stalled_agents": stalled if stalled else {}}
