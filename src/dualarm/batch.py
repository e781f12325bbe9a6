"""Many runs of one scenario shape as a single ``vmap``-batched computation.

Every variant must share the number of agents, obstacles and formation edges (the compiled
shapes); values may differ freely. Only the final state is kept per run.
"""

from __future__ import annotations

import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from dualarm.assemble import assemble_system, initial_poses, step_control
from dualarm.fields.dipolar import agent_goals
from dualarm.scenario import Scenario
from dualarm.simulate import segment_runner
from dualarm.solvers import REASONS


def _stack(trees):
    return jax.tree.map(lambda *xs: jnp.stack(xs), *trees)


def run_batch(scenarios: list[Scenario], *, law: str | None = None) -> list[dict[str, Any]]:
    """Final outcome of each scenario: reason, t_final, steps, per-agent final errors."""
    first = scenarios[0]
    law = law or first.law
    for s in scenarios[1:]:  # these choose the compiled code, so they must agree
        if (s.theta_nh, s.solver.method) != (first.theta_nh, first.solver.method):
            raise ValueError("all scenarios of a batch need the same theta_nh and solver.method")
    runner = segment_runner(law, first.theta_nh, first.solver.method, 2)
    systems = [assemble_system(s) for s in scenarios]
    controls = [step_control(s) for s in scenarios]
    t0 = time.perf_counter()
    out = jax.vmap(runner)(
        _stack(systems),
        jnp.stack([initial_poses(s) for s in scenarios]),
        _stack(controls),
        jnp.zeros(len(scenarios)),
        jnp.array([s.solver.t_max for s in scenarios]),
        jnp.array([s.solver.dt for s in scenarios]),
        jnp.array([s.stop.position_tol for s in scenarios]),
        jnp.array([s.stop.heading_tol for s in scenarios]),
    )
    jax.block_until_ready(out.y_final)
    wall = time.perf_counter() - t0
    rows = []
    for j, sys in enumerate(systems):
        P = out.y_final[j]
        goal = np.asarray(agent_goals(sys, P))
        P = np.asarray(P)
        rows.append(
            {
                "reason": REASONS[int(out.status[j])],
                "t_final": float(out.t_final[j]),
                "steps": int(out.steps[j]),
                "position_error": np.hypot(P[:, 0] - goal[:, 0], P[:, 1] - goal[:, 1]).tolist(),
                "final": P.tolist(),
                "batch_wall_s": wall,
            }
        )
    return rows
