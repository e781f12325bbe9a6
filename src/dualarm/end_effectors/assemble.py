"""From a validated :class:`~dualarm.scenario.Scenario` to the arrays the compiled code uses.

Plain NumPy arrays: building them eagerly with ``jax.numpy`` would dispatch (and compile) one
tiny XLA computation per operation; ``jit`` converts them on the way in.
"""

from __future__ import annotations

import functools

import numpy as np

from dualarm.fields.dipolar import DipolarSystem
from dualarm.fields.neighbours import make_sensing
from dualarm.fields.obstacles import ShapeSet, circles_of
from dualarm.formation import (
    AffinePoseMap,
    mirror_map,
    offset_map,
    reflection_map,
    rotation_map,
)
from dualarm.laws.registry import law_named
from dualarm.scenario import FormationEdge, Scenario
from dualarm.solvers import StepControl


def edge_map(edge: FormationEdge) -> AffinePoseMap:
    """The edge's pose map; one per distinct edge, read-only (a batch of 1024 variants of one
    scenario shares it instead of building 1024)."""
    center, offset = tuple(edge.center), tuple(edge.offset)
    return _pose_map(edge.kind, edge.axis_x, edge.angle, center, edge.scale, edge.turn, offset)


@functools.lru_cache(maxsize=1024)
def _pose_map(kind, axis_x, angle, center, scale, turn, offset) -> AffinePoseMap:
    if kind == "mirror":
        m = mirror_map(axis_x)
    elif kind == "reflection":
        m = reflection_map(angle, center)
    elif kind == "rotation":
        m = rotation_map(angle, center, scale, turn)
    else:
        m = offset_map(offset)
    m.A.flags.writeable = m.b.flags.writeable = False
    return m


AGENT_COLUMNS = ("k", "lam", "eps_nh", "h", "Ku", "Kw", "Kz", "radius", "u_max", "omega_max",
                 "Kv", "dipole", "arrive_radius")  # fmt: skip


def command_limits(scenario: Scenario, law: str) -> tuple[list[float], list[float]]:
    """Every agent's ``(u_max, ω_max)``: its own, else ``[limits]``, else the law's default
    (unbounded for the thesis's laws, the hybrid law's ``HYBRID_LIMITS``)."""
    default = law_named(law).default_limits
    lim = scenario.limits
    u = [a.u_max or lim.u_max or default[0] for a in scenario.agents]
    w = [a.omega_max or lim.omega_max or default[1] for a in scenario.agents]
    return u, w


# dtype and per-run shape of every array field of DipolarSystem (N agents, M obstacles,
# E edges); the values come from _columns
def _layout(n: int, m: int, e: int) -> dict[str, tuple[type, tuple[int, ...]]]:
    f8 = np.float64
    agent = {k: (f8, (n,)) for k in AGENT_COLUMNS}
    edge = {k: (f8, (e,)) for k in ("edge_sigma", "edge_c", "edge_kc", "edge_kf")}
    return {
        "has_goal": (np.bool_, (n,)),
        "goal": (f8, (n, 3)),
        **agent,
        "obstacle_center": (f8, (m, 2)),
        "obstacle_radius": (f8, (m,)),
        "edge_source": (np.int32, (e,)),
        "edge_target": (np.int32, (e,)),
        "edge_A": (f8, (e, 2, 2)),
        "edge_b": (f8, (e, 2)),
        **edge,
    }


def _columns(scenario: Scenario, law: str | None = None) -> dict[str, list]:
    """Every array field of the system as plain Python values, before any array is made."""
    n = len(scenario.agents)
    f, g, hy = scenario.field, scenario.gains, scenario.hybrid
    u_max, omega_max = command_limits(scenario, law or scenario.law)
    maps = [edge_map(e) for e in scenario.formation]
    index = {a.name: i for i, a in enumerate(scenario.agents)}
    agents, edges = scenario.agents, scenario.formation
    obstacles = circles_of(scenario.obstacles)  # the other shapes: ShapeSet.of
    return {
        "has_goal": [a.goal is not None for a in agents],
        "goal": [a.goal if a.goal is not None else (0.0, 0.0, 0.0) for a in agents],
        **{k: [float(v)] * n for k, v in (("k", f.k), ("lam", f.lam), ("eps_nh", f.eps_nh),
                                          ("h", f.h), ("Ku", g.Ku), ("Kw", g.Kw), ("Kz", g.Kz))},
        "radius": [a.radius for a in agents],
        "u_max": u_max,
        "omega_max": omega_max,
        **{k: [float(v)] * n for k, v in (("Kv", hy.Kv), ("dipole", hy.dipole),
                                          ("arrive_radius", hy.arrive_radius))},
        "obstacle_center": [o.center for o in obstacles],
        "obstacle_radius": [o.radius for o in obstacles],
        "edge_source": [index[e.source] for e in edges],
        "edge_target": [index[e.target] for e in edges],
        "edge_A": [m.A for m in maps],
        "edge_b": [m.b for m in maps],
        "edge_sigma": [m.sigma for m in maps],
        "edge_c": [m.c for m in maps],
        "edge_kc": [f.Kc if e.Kc is None else e.Kc for e in edges],
        "edge_kf": [e.weight for e in edges],
    }  # fmt: skip


def _sensing(scenario: Scenario):
    f = scenario.field
    if f.sensing_radius is None:
        return None
    capacity = f.cell_capacity if f.neighbours == "cells" else None
    radius = np.array([a.radius for a in scenario.agents], dtype=np.float64)
    circles = circles_of(scenario.obstacles)
    obstacle_radius = np.array([o.radius for o in circles], dtype=np.float64)
    return make_sensing(f.sensing_radius, radius, obstacle_radius, capacity)


def _sizes(scenario: Scenario) -> tuple[int, int, int]:
    return len(scenario.agents), len(circles_of(scenario.obstacles)), len(scenario.formation)


def assemble_system(scenario: Scenario, law: str | None = None) -> DipolarSystem:
    """The arrays of one run; ``law`` (default: the scenario's) picks the default limits."""
    columns = _columns(scenario, law)
    arrays: dict[str, np.ndarray] = {
        k: np.array(columns[k], dtype=dtype).reshape(shape)
        for k, (dtype, shape) in _layout(*_sizes(scenario)).items()
    }
    shapes = ShapeSet.of(scenario.obstacles)
    return DipolarSystem(**arrays, sensing=_sensing(scenario), shapes=shapes)


def assemble_systems(scenarios: list[Scenario], law: str | None = None) -> DipolarSystem:
    """The systems of many runs of one shape, stacked on a leading run axis: the same
    arrays as stacking :func:`assemble_system` of each, one array per field instead of one
    per field and run (a sweep chunk or a batch spends its set-up here)."""
    sizes = {_sizes(s) for s in scenarios}
    if len(sizes) != 1 or any(
        s.field.sensing_radius is not None or ShapeSet.of(s.obstacles) for s in scenarios
    ):
        import jax

        return jax.tree.map(lambda *xs: np.stack(xs), *[assemble_system(s, law) for s in scenarios])
    columns = [_columns(s, law) for s in scenarios]
    arrays: dict[str, np.ndarray] = {
        k: np.array([c[k] for c in columns], dtype=dtype).reshape((len(scenarios), *shape))
        for k, (dtype, shape) in _layout(*sizes.pop()).items()
    }
    return DipolarSystem(**arrays, sensing=None, shapes=None)  # shapes: the path above


def initial_poses(scenario: Scenario) -> np.ndarray:
    return np.array([a.start for a in scenario.agents], dtype=np.float64)


def step_control(scenario: Scenario) -> StepControl:
    return StepControl.from_settings(scenario.solver, scenario.stop)
