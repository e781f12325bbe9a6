"""From a validated :class:`~dualarm.scenario.Scenario` to the arrays the compiled code uses.

Plain NumPy arrays: building them eagerly with ``jax.numpy`` would dispatch (and compile) one
tiny XLA computation per operation; ``jit`` converts them on the way in.
"""

from __future__ import annotations

import numpy as np

from dualarm.fields.dipolar import DipolarSystem
from dualarm.fields.neighbours import make_sensing
from dualarm.formation import AffinePoseMap, mirror_map, offset_map, rotation_map
from dualarm.scenario import FormationEdge, Scenario
from dualarm.solvers import StepControl


def edge_map(edge: FormationEdge) -> AffinePoseMap:
    if edge.kind == "mirror":
        return mirror_map(edge.axis_x)
    if edge.kind == "rotation":
        return rotation_map(edge.angle, edge.center)
    return offset_map(edge.offset)


def assemble_system(scenario: Scenario) -> DipolarSystem:
    n = len(scenario.agents)
    per_agent = lambda v: np.full(n, float(v))  # noqa: E731
    f, g = scenario.field, scenario.gains
    maps = [edge_map(e) for e in scenario.formation]
    index = {a.name: i for i, a in enumerate(scenario.agents)}
    obstacles = scenario.obstacles
    radius = np.array([a.radius for a in scenario.agents])
    obstacle_radius = np.array([o.radius for o in obstacles]).reshape(-1)
    sensing = None
    if f.sensing_radius is not None:
        capacity = f.cell_capacity if f.neighbours == "cells" else None
        sensing = make_sensing(f.sensing_radius, radius, obstacle_radius, capacity)
    return DipolarSystem(
        has_goal=np.array([a.goal is not None for a in scenario.agents]),
        goal=np.array([a.goal if a.goal is not None else (0.0, 0.0, 0.0) for a in scenario.agents]),
        k=per_agent(f.k),
        lam=per_agent(f.lam),
        eps_nh=per_agent(f.eps_nh),
        h=per_agent(f.h),
        Ku=per_agent(g.Ku),
        Kw=per_agent(g.Kw),
        Kz=per_agent(g.Kz),
        radius=radius,
        obstacle_center=np.array([o.center for o in obstacles]).reshape(-1, 2),
        obstacle_radius=obstacle_radius,
        edge_source=np.array([index[e.source] for e in scenario.formation], dtype=np.int32),
        edge_target=np.array([index[e.target] for e in scenario.formation], dtype=np.int32),
        edge_A=np.array(np.array([m.A for m in maps]).reshape(-1, 2, 2)),
        edge_b=np.array(np.array([m.b for m in maps]).reshape(-1, 2)),
        edge_sigma=np.array([m.sigma for m in maps]).reshape(-1),
        edge_c=np.array([m.c for m in maps]).reshape(-1),
        edge_kc=np.array([f.Kc if e.Kc is None else e.Kc for e in scenario.formation]).reshape(-1),
        edge_kf=np.array([e.weight for e in scenario.formation]).reshape(-1),
        sensing=sensing,
    )


def initial_poses(scenario: Scenario) -> np.ndarray:
    return np.array([a.start for a in scenario.agents], dtype=np.float64)


def step_control(scenario: Scenario) -> StepControl:
    return StepControl.from_settings(scenario.solver)
