"""The typed scenario model of end effectors and the types every kind shares: validation and
feasibility (files, TOML and overrides: :mod:`dualarm.scenario_files`).

A scenario is data: agents with starts (and, for leaders, goals), formation edges, circular
obstacles, field parameters, gains, solver and stopping rule. Every value is checked here, and
every error names the offending field, so the command line can exit with status 2 and a
one-line message instead of a traceback.
"""

from __future__ import annotations

from collections import Counter
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    Strict,
    field_validator,
    model_validator,
)

from dualarm.errors import ScenarioError
from dualarm.expressions import evaluate_number
from dualarm.fields.obstacles import AnyObstacle, circles_of, is_circle, overlap_depth
from dualarm.fields.shapes.circle import Circle
from dualarm.laws.heading import ThetaNhReading
from dualarm.laws.registry import law_names
from dualarm.names import Name
from dualarm.solvers import SolverName


def registered_law(name: str) -> str:
    """A law's name, checked against the registry (:mod:`dualarm.laws.registry`)."""
    if name not in law_names():
        raise ValueError(f"unknown law {name!r}: use one of {', '.join(law_names())}")
    return name


def as_number(value: Any) -> Any:
    """The one number rule of every scenario field: a TOML number or a string in ``pi``
    (``"-pi/2"``), never a boolean."""
    if isinstance(value, bool):
        raise ValueError("expected a number, got a boolean")
    if isinstance(value, str):
        return evaluate_number(value)
    return value


_number = as_number


def as_integer(value: Any) -> Any:
    """Counts (``swarm.n``, ``cell_capacity``, ``max_steps``): integers, never booleans."""
    if isinstance(value, bool):
        raise ValueError("expected an integer, got a boolean")
    return value


COORDINATE_LIMIT = 1e6  # poses beyond this are typos, and the solver's divergence guard is 1e8


def _coordinate(value: Any) -> Any:
    value = _number(value)
    if isinstance(value, int | float) and abs(value) > COORDINATE_LIMIT:
        raise ValueError(f"coordinates and lengths must lie within ±{COORDINATE_LIMIT:g}")
    return value


Number = Annotated[float, BeforeValidator(_number), Field(allow_inf_nan=False)]
Positive = Annotated[float, BeforeValidator(_number), Field(gt=0, allow_inf_nan=False)]
NonNegative = Annotated[float, BeforeValidator(_number), Field(ge=0, allow_inf_nan=False)]
Coordinate = Annotated[float, BeforeValidator(_coordinate), Field(allow_inf_nan=False)]
# lengths bounded like coordinates: their squares stay finite in the validation's arithmetic
Distance = Annotated[float, BeforeValidator(_coordinate), Field(gt=0, allow_inf_nan=False)]
NonNegativeDistance = Annotated[
    float, BeforeValidator(_coordinate), Field(ge=0, allow_inf_nan=False)
]
Exponent = Annotated[float, BeforeValidator(_number), Field(gt=1, allow_inf_nan=False)]
Count = Annotated[int, BeforeValidator(as_integer)]
Flag = Annotated[bool, Strict()]  # true / false only, not 1 or "yes"
Pose = tuple[Coordinate, Coordinate, Coordinate]
Point = tuple[Coordinate, Coordinate]


class StrictModel(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class FieldParams(StrictModel):
    """Parameters of the dipolar navigation function (3.2)–(3.6)."""

    k: Exponent = 80.0
    lam: Positive = 0.01
    eps_nh: Positive = 0.1
    h: Positive = 1.0
    Kc: NonNegative = 0.001
    # sensing radius of (3.4): a clearance (m); None = every pair, as in the thesis.
    # See dualarm.fields.neighbours and docs/scale.md.
    sensing_radius: Positive | None = None
    neighbours: Literal["cells", "dense"] = "cells"  # how the cut-off sum is evaluated
    cell_capacity: Annotated[Count, Field(gt=0, le=4096)] = 16  # agents per cell (cells only)


class Gains(StrictModel):
    """Gains of the feedback laws (4.1), (4.4)."""

    Ku: Positive = 10.0
    Kw: Positive = 100.0
    Kz: NonNegative = 50.0


class Limits(StrictModel):
    """Bounds on the commands ``|u| ≤ u_max`` (m/s), ``|ω| ≤ omega_max`` (rad/s), for every
    agent (an agent's own ``u_max``/``omega_max`` override them). Unset: the thesis's laws run
    unbounded, as printed; the hybrid law uses its defaults (``HYBRID_LIMITS``)."""

    u_max: Positive | None = None
    omega_max: Positive | None = None


class HybridParams(StrictModel):
    """Parameters of the hybrid law (:mod:`dualarm.laws.hybrid`, docs/convergence.md)."""

    Kv: Positive = 8.0  # 1/s: speed gain, u ≈ Kv · distance to the goal below saturation
    dipole: NonNegative = 0.1  # fraction of the field's h (3.3) the law steers on
    arrive_radius: Positive = 5e-4  # m: inside it the heading turns to the goal heading


class Agent(StrictModel):
    name: Name
    start: Pose
    goal: Pose | None = None
    radius: NonNegative = 0.0
    u_max: Positive | None = None
    omega_max: Positive | None = None
    # the goal lies inside or on an obstacle on purpose (the robustness case of Section 4.3):
    # the agent is expected to rest at that obstacle's boundary, which counts as its outcome
    goal_in_obstacle: bool = False


# the default obstacle shape; any registered shape (dualarm.fields.obstacles) may be listed
Obstacle = Circle


EDGE_KEYS_BY_KIND = {
    "mirror": ("axis_x",), "reflection": ("angle", "center"),
    "rotation": ("angle", "center", "scale", "turn"), "offset": ("offset",),
}  # fmt: skip
EDGE_KEYS = ("axis_x", "angle", "center", "scale", "turn", "offset")


class FormationEdge(StrictModel):
    """``target`` should sit at ``T(p_source)``; see :mod:`dualarm.formation`."""

    source: str
    target: str
    kind: Literal["mirror", "reflection", "rotation", "offset"]
    axis_x: Number = 0.0
    angle: Number = 0.0
    center: Point = (0.0, 0.0)
    scale: Positive = 1.0  # a rotation edge's stretch of the distance from its centre
    turn: Number = 0.0  # and what it adds to the heading (a similarity, for non-circles)
    offset: Pose = (0.0, 0.0, 0.0)
    weight: Positive = 1.0
    Kc: NonNegative | None = None

    @model_validator(mode="after")
    def _keys_fit_the_kind(self) -> FormationEdge:
        used = set(EDGE_KEYS_BY_KIND[self.kind])
        foreign = (self.model_fields_set & set(EDGE_KEYS)) - used
        if foreign:
            raise ValueError(f"a {self.kind} edge takes {sorted(used)}, not {sorted(foreign)}")
        return self


MAX_RECORDS_PER_SEGMENT = 1e6
MAX_STEPS_PER_RUN = 1e15  # far beyond any run; keeps step counts finite integers


class SolverSettings(StrictModel):
    method: SolverName = "rk4"
    dt: Positive = 1e-4
    t_max: Positive = 60.0
    record_dt: Positive = 0.01
    rtol: Positive = 1e-6
    atol: Positive = 1e-9
    dt_min: Positive = 1e-6
    dt_max: Positive = 1e-2
    max_steps: Annotated[Count, Field(gt=0, le=10**12)] = 20_000_000
    segments: Annotated[Count, Field(gt=0, le=10_000)] = 20
    # a state component beyond this (m, or rad for an unwrapped heading) is a blow-up: the run
    # stops with `numerical_fault` at the first such step, keeping the last good state
    state_bound: Annotated[float, BeforeValidator(_number), Field(gt=0, le=1e8)] = 1e4

    @model_validator(mode="after")
    def _steps_are_ordered(self) -> SolverSettings:
        if self.dt_min > self.dt_max:
            raise ValueError("dt_min must not exceed dt_max")
        if self.dt_min > self.dt:
            raise ValueError("dt_min must not exceed dt")
        if self.t_max / self.dt > MAX_STEPS_PER_RUN:
            raise ValueError(f"t_max / dt must be at most {MAX_STEPS_PER_RUN:g} steps")
        if self.dt > self.t_max / self.segments:
            raise ValueError("dt must not exceed t_max / segments")
        if self.t_max / (self.segments * self.record_dt) > MAX_RECORDS_PER_SEGMENT:
            raise ValueError(
                f"t_max / (segments · record_dt) must be at most {MAX_RECORDS_PER_SEGMENT:g} "
                "samples per segment: raise record_dt or segments"
            )
        return self


class StopRule(StrictModel):
    """Converged when every agent is within these tolerances of its (possibly moving) goal."""

    position_tol: Positive = 1e-3
    heading_tol: Positive = 1e-2
    # Stall detector: every `stall_window` simulated seconds the run's distance to its goals
    # (Σ_i pos_err_i/position_tol + axis_err_i/heading_tol, the heading up to a half turn:
    # end_effectors.run.goal_distance) must have shrunk by the fraction
    # `stall_progress`, or the run ends as `stalled`. None switches it off.
    stall_window: Positive | None = 3.0
    stall_progress: Annotated[float, BeforeValidator(_number), Field(ge=0, lt=1)] = 0.01


class Scenario(StrictModel):
    kind: Literal["end_effectors"] = "end_effectors"
    name: Name = "scenario"
    description: str = ""
    law: Annotated[str, AfterValidator(registered_law)] = "modulated"
    theta_nh: ThetaNhReading = "dipole"
    field: FieldParams = FieldParams()
    gains: Gains = Gains()
    limits: Limits = Limits()
    hybrid: HybridParams = HybridParams()
    agents: list[Agent] = Field(min_length=1)
    obstacles: list[AnyObstacle] = []
    formation: list[FormationEdge] = []
    solver: SolverSettings = SolverSettings()
    stop: StopRule = StopRule()
    notes: str = ""

    @field_validator("agents")
    @classmethod
    def _unique_names(cls, agents: list[Agent]) -> list[Agent]:
        counts = Counter(a.name for a in agents)  # list.count per name: 1.4 s for 10 000
        dup = {n for n, c in counts.items() if c > 1}
        if dup:
            raise ValueError(f"agent names must be unique, repeated: {sorted(dup)}")
        return agents

    @model_validator(mode="after")
    def _graph_is_consistent(self) -> Scenario:
        names = {a.name for a in self.agents}
        for idx, edge in enumerate(self.formation):
            for end in ("source", "target"):
                if getattr(edge, end) not in names:
                    raise ValueError(
                        f"formation.{idx}.{end} = {getattr(edge, end)!r} is not an agent "
                        f"(agents: {sorted(names)})"
                    )
            if edge.source == edge.target:
                raise ValueError(f"formation.{idx}: source and target must differ")
        targets = {e.target for e in self.formation}
        for i, agent in enumerate(self.agents):
            if agent.goal is None and agent.name not in targets:
                raise ValueError(
                    f"agents.{i} ({agent.name!r}) has neither a goal nor an incoming formation "
                    "edge: give it `goal = [x, y, theta]` or make it a formation target"
                )
        # every follower must hang, through formation edges, from an agent that knows its goal
        anchored = {a.name for a in self.agents if a.goal is not None}
        if not anchored:
            raise ValueError("agents: at least one agent (a leader) needs a `goal`")
        grew = True
        while grew:
            new = {e.target for e in self.formation if e.source in anchored} - anchored
            anchored |= new
            grew = bool(new)
        for i, agent in enumerate(self.agents):
            if agent.name not in anchored:
                raise ValueError(
                    f"agents.{i} ({agent.name!r}) is not connected by formation edges to any "
                    "agent with a goal, so its goal is undefined"
                )
        for idx, o in enumerate(self.obstacles):
            if o.dimension != 2:
                raise ValueError(f"obstacles.{idx}: end-effector obstacles are 2D, give [x, y]")
        counts = Counter(o.name for o in self.obstacles)  # list.count: 200 s for 100 000
        clash = sorted({n for n, c in counts.items() if c > 1} | (names & set(counts)))
        if clash:
            raise ValueError(
                f"obstacles: names must be unique and differ from agent names: {clash}"
            )
        self._goals_are_free()
        return self

    def _goals_are_free(self) -> None:
        """A leader's goal inside or on an obstacle cannot be reached: rejected unless the
        agent declares ``goal_in_obstacle = true`` (and then it must be inside one)."""
        for agent in self.agents:
            if agent.goal is None:
                continue
            inside = [o.name for o in self.obstacles if o.contains(agent.goal[:2], agent.radius)]
            if inside and not agent.goal_in_obstacle:
                raise ValueError(
                    f"agents.{agent.name}.goal lies inside or on obstacle {inside[0]!r}, so it "
                    "cannot be reached: move the goal out of it, or set "
                    f"agents.{agent.name}.goal_in_obstacle = true if that is meant"
                )
            if agent.goal_in_obstacle and not inside:
                raise ValueError(
                    f"agents.{agent.name}.goal_in_obstacle is true but its goal lies in no "
                    "obstacle: drop the flag"
                )


# --------------------------------------------------------------------------------------------
# Loading


# what a fixed-length list holds, for messages about its length or type


def check_well_posed(scenario: Scenario) -> None:
    """Refuse what validation accepts but the laws do not define: a formation cycle (a goal
    that depends on itself) and overlapping obstacles (the sphere world of (3.4) needs
    disjoint obstacles; two that overlap leave a pocket where φ has a spurious minimum)."""
    cycle = formation_cycle(scenario.formation)
    if cycle:
        raise ScenarioError(
            "formation",
            f"edges form a cycle {' → '.join(cycle)}; a follower's goal must come from agents "
            "nearer a leader, so edges may not lead back (drop one of them)",
        )
    obs = circles_of(scenario.obstacles)
    check_shapes_apart(scenario.obstacles)
    if len(obs) < 2 or len(obs) > 2000:  # beyond 2000: O(M²) memory; the field still runs
        return
    centers = np.array([o.center for o in obs], dtype=float)
    radii = np.array([o.radius for o in obs], dtype=float)
    gaps = np.linalg.norm(centers[:, None] - centers[None], axis=-1) - (radii[:, None] + radii)
    bad = np.argwhere(np.triu(gaps < 0, k=1))
    if len(bad):
        i, j = bad[0]
        raise ScenarioError(
            f"obstacles.{obs[j].name}",
            f"overlaps obstacle {obs[i].name!r} (by {-gaps[i, j]:.3g} m); the navigation "
            "function needs disjoint obstacles: move them apart or use one enclosing circle",
        )


def check_shapes_apart(obstacles: list) -> None:
    """Overlap of every pair with a non-circle obstacle (circle pairs: :func:`check_well_posed`),
    by :func:`~dualarm.fields.obstacles.overlap_depth`."""
    others = [j for j, o in enumerate(obstacles) if not is_circle(o)]
    pairs = {tuple(sorted((i, j))) for j in others for i in range(len(obstacles)) if i != j}
    for i, j in sorted(pairs):  # O(M · others): nothing to do for circle-only scenarios
        a, b = obstacles[i], obstacles[j]
        if (depth := overlap_depth(a, b)) > 0:
            raise ScenarioError(
                f"obstacles.{b.name}",
                f"overlaps obstacle {a.name!r} (by {depth:.3g} m); the navigation "
                "function needs disjoint obstacles: move them apart",
            )


def formation_cycle(edges: list[FormationEdge]) -> list[str]:
    """One cycle of the formation graph (source → target) as agent names, ``[]`` if none."""
    succ: dict[str, list[str]] = {}
    for e in edges:
        succ.setdefault(e.source, []).append(e.target)
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    for root in succ:
        if state.get(root):
            continue
        path, stack = [root], [iter(succ.get(root, []))]
        state[root] = 1
        while stack:
            nxt = next(stack[-1], None)
            if nxt is None:
                state[path.pop()] = 2
                stack.pop()
            elif state.get(nxt) == 1:
                return path[path.index(nxt) :] + [nxt]
            elif not state.get(nxt):
                state[nxt] = 1
                path.append(nxt)
                stack.append(iter(succ.get(nxt, [])))
    return []


DENSE_PAIRS = 250_000  # up to this many pairs a distance matrix, beyond it a KD-tree


def overlapping_pairs(
    a: np.ndarray, ra: np.ndarray, b: np.ndarray | None = None, rb: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(i, j, gap)`` of every pair of discs (centres ``a`` radii ``ra``, and ``b``/``rb``; or
    ``a`` with itself, ``i < j``) whose surfaces meet or cross (gap ≤ 0), sorted by (i, j).

    Beyond :data:`DENSE_PAIRS` pairs SciPy's KD-tree finds the candidates within the largest
    sum of radii: a dense distance matrix of 10 000 agents took 4 s and 0.8 GB, of 100 000
    obstacles it would not fit (and below it, importing scipy.spatial costs more than the
    matrix: 0.5 s)."""
    same = b is None or rb is None
    if b is None or rb is None:
        b, rb = a, ra
    if len(a) == 0 or len(b) == 0:
        return np.zeros(0, int), np.zeros(0, int), np.zeros(0)
    if len(a) * len(b) <= DENSE_PAIRS:
        gaps = np.linalg.norm(a[:, None] - b[None], axis=-1) - (ra[:, None] + rb[None])
        hit = gaps <= 0
        if same:
            hit = np.triu(hit, k=1)
        i, j = np.nonzero(hit)  # row-major: sorted by (i, j)
        return i, j, gaps[i, j]
    from scipy.spatial import cKDTree

    reach = float(ra.max() + rb.max())
    tree_a = cKDTree(a)
    if same:
        pairs = tree_a.query_pairs(reach, output_type="ndarray")
    else:
        near = tree_a.sparse_distance_matrix(cKDTree(b), reach, output_type="ndarray")
        pairs = np.stack([near["i"], near["j"]], axis=-1) if len(near) else np.zeros((0, 2), int)
    if len(pairs) == 0:
        return np.zeros(0, int), np.zeros(0, int), np.zeros(0)
    i, j = pairs[:, 0].astype(int), pairs[:, 1].astype(int)
    gap = np.linalg.norm(a[i] - b[j], axis=-1) - (ra[i] + rb[j])
    hit = gap <= 0
    i, j, gap = i[hit], j[hit], gap[hit]
    order = np.lexsort((j, i))
    return i[order], j[order], gap[order]


def check_feasible_start(scenario: Scenario) -> None:
    """Reject starts where φ is undefined: inside/on an obstacle, or on another agent (3.4)."""
    agents = scenario.agents
    q = np.array([a.start[:2] for a in agents], dtype=float)
    r = np.array([a.radius for a in agents], dtype=float)
    circles = circles_of(scenario.obstacles)
    if circles:  # swarms have thousands of agents, cells thousands of posts
        centers = np.array([o.center for o in circles], dtype=float)
        radii = np.array([o.radius for o in circles], dtype=float)
        inside, where, gaps = overlapping_pairs(q, r, centers, radii)
        if len(inside):
            i, m = int(inside[0]), int(where[0])
            a, post = agents[i], circles[m]
            raise ScenarioError(
                f"agents.{i}.start",
                f"agent {a.name!r} starts inside or on obstacle {post.name!r} "
                f"(clearance {gaps[0]:.3g}); move it outside radius {post.radius + a.radius:g} "
                f"of {tuple(post.center)}",
            )
    for obs in scenario.obstacles:
        if is_circle(obs):
            continue
        inside = np.flatnonzero(obs.contains(q, r))
        if len(inside):
            i = int(inside[0])
            raise ScenarioError(
                f"agents.{i}.start",
                f"agent {agents[i].name!r} starts inside or on obstacle {obs.name!r} "
                f"(clearance {float(obs.clearance(q[i], r[i])):.3g}); move it outside "
                f"obstacles.{obs.name}",
            )
    first, second, gaps = overlapping_pairs(q, r)
    if len(first):
        i, j = int(first[0]), int(second[0])
        a, b = agents[i], agents[j]
        raise ScenarioError(
            f"agents.{j}.start",
            f"agent {b.name!r} starts on agent {a.name!r} (clearance {gaps[0]:.3g}); "
            "agents must start apart",
        )
