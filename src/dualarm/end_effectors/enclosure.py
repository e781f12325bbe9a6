"""A formation made from the object (thesis §6.3, future work: "the way to construct the
time-varying formation … was adapted for that specific case"): N agents spaced around any
registered obstacle shape, the leader's goal and the formation edges generated.

A scenario's ``[enclose]`` table names the object (one of its ``[[obstacles]]``), the agents
(the first is the leader), the ``standoff`` of their goals from the object's surface and where
round the object the leader's goal lies (``leader_angle``, about the shape's reference point,
0 = +x). :func:`enclose` places the goals equally spaced by arc length on the object's offset
boundary — the curve at ``standoff`` plus each agent's radius from the surface, traced along
rays from the reference point (every built-in shape is star-shaped about it) — each facing the
object (heading along the inward normal). Followers hang from the leader by rotation edges
about the reference point: for a circle the thesis's ring formations exactly; for any other
shape each edge also scales the distance from the centre and turns the heading (the similarity
that carries the leader's goal onto the follower's), since a rotation alone maps a circle, not
a box, onto itself. (Constant offsets were tried first: the followers' goals then swept with
the leader across the plane, and the followers looped up to 3 m away before they arrived.)
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from dualarm.errors import ScenarioError
from dualarm.fields.obstacles import parse_obstacle

RAYS = 2048  # directions traced round the reference point
BISECTIONS = 60  # per ray: the offset boundary to round-off


class EncloseSpec(BaseModel):
    model_config = ConfigDict(extra="forbid")

    object: str
    agents: list[str] = Field(min_length=2)
    standoff: float = Field(0.005, gt=0.0)  # m from the surface to a goal (agent radius added)
    leader_angle: float = 0.0  # rad about the reference point: where the leader's goal lies


def reference_centre(shape) -> np.ndarray:
    """The point the shape is star-shaped about (its reference point, else its bounding
    circle's centre)."""
    ref = shape.reference_point(shape.parameters())
    return np.asarray(shape.bounding_circle()[0] if ref is None else ref, float)


def along_rays(shape, u: np.ndarray, distance: float) -> np.ndarray:
    """The points at clearance ``distance`` on the rays of directions ``u`` (k, 2) from the
    reference centre, by bisection."""
    centre = reference_centre(shape)
    lo = np.zeros(len(u))
    hi = np.full(len(u), shape.bounding_circle()[1] + distance + 1.0)
    for _ in range(BISECTIONS):
        mid = 0.5 * (lo + hi)
        outside = shape.clearance(centre + mid[:, None] * u) >= distance
        hi, lo = np.where(outside, mid, hi), np.where(outside, lo, mid)
    return centre + hi[:, None] * u


def offset_boundary(shape, distance: float) -> np.ndarray:
    """(RAYS + 1, 2) points at clearance ``distance`` from ``shape``, along rays from its
    reference centre (closed: the first point repeated)."""
    phi = np.linspace(0.0, 2.0 * np.pi, RAYS, endpoint=False)
    points = along_rays(shape, np.stack([np.cos(phi), np.sin(phi)], axis=1), distance)
    return np.vstack([points, points[:1]])


def inward_heading(shape, q: np.ndarray, h: float = 1e-6) -> float:
    """The heading that faces ``shape`` from ``q``: minus its clearance's gradient."""
    gx = (shape.clearance(q + [h, 0.0]) - shape.clearance(q - [h, 0.0])) / (2 * h)
    gy = (shape.clearance(q + [0.0, h]) - shape.clearance(q - [0.0, h])) / (2 * h)
    return float(np.arctan2(-gy, -gx))


def enclosing_goals(shape, count: int, distance: float, leader_angle: float) -> np.ndarray:
    """(count, 3) goals equally spaced by arc length on the offset boundary at ``distance``,
    the first on the ray at ``leader_angle``, counter-clockwise, each facing the object."""
    curve = offset_boundary(shape, distance)
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(curve, axis=0).T))])
    start = (leader_angle % (2 * np.pi)) / (2 * np.pi) * RAYS  # the ray index, fractional
    k = int(np.floor(start))
    s0 = arc[k] + (start - k) * (arc[k + 1] - arc[k])
    s = (s0 + arc[-1] * np.arange(count) / count) % arc[-1]
    xy = np.stack([np.interp(s, arc, curve[:, 0]), np.interp(s, arc, curve[:, 1])], axis=1)
    # back onto the curve along their rays (the chords between rays cut its bends)
    rays = xy - reference_centre(shape)
    xy = along_rays(shape, rays / np.hypot(*rays.T)[:, None], distance)
    return np.array([[x, y, inward_heading(shape, np.array([x, y]))] for x, y in xy])


def _spec(raw: dict[str, Any]) -> EncloseSpec:
    try:
        return EncloseSpec.model_validate(raw["enclose"])
    except ValidationError as exc:
        err = exc.errors()[0]
        where = ".".join(["enclose", *(str(p) for p in err["loc"])])
        raise ScenarioError(where, err["msg"].removeprefix("Value error, ")) from None


def enclose(raw: dict[str, Any]) -> dict[str, Any]:
    """The raw scenario with its ``[enclose]`` table replaced by the leader's goal and the
    formation edges it implies (every error names ``enclose.*``)."""
    raw = copy.deepcopy(raw)
    spec = _spec(raw)
    raw.pop("enclose")
    obstacles = {o.get("name"): o for o in raw.get("obstacles", []) if isinstance(o, dict)}
    if spec.object not in obstacles:
        raise ScenarioError(
            "enclose.object",
            f"{spec.object!r} is not one of [[obstacles]] ({sorted(map(str, obstacles))})",
        )
    try:
        shape = parse_obstacle(obstacles[spec.object])
    except (ValueError, TypeError):  # the obstacle's own validation names its fields
        return raw
    agents = {a.get("name"): a for a in raw.get("agents", []) if isinstance(a, dict)}
    for i, name in enumerate(spec.agents):
        if name not in agents:
            raise ScenarioError(f"enclose.agents.{i}", f"{name!r} is not one of [[agents]]")
        if i and agents[name].get("goal") is not None:
            raise ScenarioError(
                f"enclose.agents.{i}", f"{name!r} has a goal: a follower's comes from the leader"
            )
    if len(set(spec.agents)) != len(spec.agents):
        raise ScenarioError("enclose.agents", "each agent once")
    radius = max(float(agents[n].get("radius", 0.0)) for n in spec.agents)
    goals = enclosing_goals(shape, len(spec.agents), spec.standoff + radius, spec.leader_angle)
    leader = agents[spec.agents[0]]
    leader["goal"] = goals[0].tolist()
    edges = raw.setdefault("formation", [])
    circle = shape.kind == "circle"
    centre = reference_centre(shape)
    g0 = goals[0, :2] - centre
    for i, name in enumerate(spec.agents[1:], start=1):
        edge = {"source": spec.agents[0], "target": name, "kind": "rotation",
                "center": centre.tolist()}  # fmt: skip
        if circle:
            edge["angle"] = 2.0 * np.pi * i / len(spec.agents)
        else:  # the similarity about the reference point carrying the leader's goal to this one
            gi = goals[i, :2] - centre
            angle = float(np.arctan2(gi[1], gi[0]) - np.arctan2(g0[1], g0[0]))
            turn = goals[i, 2] - (goals[0, 2] + angle)
            edge.update(angle=angle, scale=float(np.hypot(*gi) / np.hypot(*g0)),
                        turn=float((turn + np.pi) % (2 * np.pi) - np.pi))  # fmt: skip
        edges.append(edge)
    return raw


__all__ = ["EncloseSpec", "along_rays", "enclose", "enclosing_goals", "inward_heading",
           "offset_boundary", "reference_centre"]  # fmt: skip
