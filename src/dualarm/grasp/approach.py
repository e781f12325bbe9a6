"""The grasp made from the object (thesis §6.3, future work): a grasp scenario's ``[approach]``
table derives the two hands' grasp points, the leader's goal, the formation and the fingers'
goals from the object's geometry, where a scenario would otherwise write them by hand.

The derivation (docs/fingers.md, "A grasp made from the object"):

1. **The grasp axis** ``n`` (unit, from the object's centre towards the leader's grasp point) is
   the candidate closest to the direction the hands come from — ``toward`` (rad) if given, else
   the line from the follower's start to the leader's (the arms sit on either side of it):
   * a box: its four face normals (antipodal faces: the hands squeeze across a pair of parallel
     faces, the pair whose normal the hands' line is closest to);
   * a capsule: the two normals of its axis at the waist (the middle of the core segment: the
     hands close across the bar, where it is widest and the grasp is balanced);
   * a circle: the stated choice, that direction itself (every diameter is antipodal).
2. **The hands' goals**: the leader's on the ray from the centre along ``n`` at ``standoff``
   plus its radius from the surface, facing the object (heading along ``−n``); the follower's
   comes from the formation, the reflection about the object's symmetry line through its centre
   perpendicular to ``n`` (the thesis's mirror of §4.3 when ``n`` is ±x), which carries the
   leader's grasp point onto the antipodal one for every shape above (each is symmetric about
   that line).
3. **The fingers' goals** (a finger that leaves out ``goal``), in the hand frame: on the contact
   face's side of the object, ``finger_depth`` beyond the face (inside the object, so that the
   fingertip, with the object a factor of its field, stops on the face), and across the face at
   ``spread`` × the face's flat half-width (box: the half side less the corner radius; capsule:
   half the core; circle: the radius) on the side the finger starts on (0 for a finger that
   starts on the hand's axis). The fingers' sectors are in the hand frame, so they turn with
   the hand onto the face.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError

from dualarm.end_effectors.enclosure import along_rays, reference_centre
from dualarm.errors import ScenarioError
from dualarm.fields.obstacles import parse_obstacle
from dualarm.fingers.model import Finger, Vector
from dualarm.scenario import Pose

GRASPED_SHAPES = ("circle", "box", "capsule")


class ApproachSpec(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    standoff: float = Field(0.004, gt=0.0)  # m: the hand agent's surface to the object's
    toward: float | None = None  # rad: the hands' side of the object (default: their starts)
    finger_depth: float = Field(0.02, gt=0.0)  # m beyond the face: where fingertips aim
    spread: float = Field(0.7, gt=0.0, lt=1.0)  # of the face's flat half-width, across it


def grasp_candidates(shape) -> tuple[np.ndarray | None, np.ndarray]:
    """(k, 2) candidate grasp axes and (k,) the flat half-width of the face each meets; a
    circle: ``None`` (any direction) and its radius."""
    if shape.kind == "circle":
        return None, np.array([float(shape.radius)])
    if shape.kind == "box":
        c, s = np.cos(shape.angle), np.sin(shape.angle)
        x, y = np.array([c, s]), np.array([-s, c])
        half = np.asarray(shape.size, float) / 2.0 - shape.radius
        return np.array([x, -x, y, -y]), np.array([half[1], half[1], half[0], half[0]])
    core = np.asarray(shape.b, float) - np.asarray(shape.a, float)
    length = float(np.hypot(*core))
    if length == 0.0:  # a capsule shrunk to a disc: every direction, as a circle
        return None, np.array([float(shape.radius)])
    normal = np.array([-core[1], core[0]]) / length
    return np.array([normal, -normal]), np.full(2, length / 2.0)


def grasp_axis(shape, preferred: np.ndarray) -> tuple[np.ndarray, float]:
    """The grasp axis closest to ``preferred`` (unit) and its face's flat half-width."""
    axes, half = grasp_candidates(shape)
    if axes is None:
        return preferred, float(half[0])
    best = int(np.argmax(axes @ preferred))
    return axes[best], float(half[best])


def symmetry_edge(leader: str, follower: str, centre: np.ndarray, n: np.ndarray) -> dict:
    """The formation edge reflecting the leader about the line through ``centre`` normal to
    ``n``: the thesis's mirror edge where that line is vertical."""
    if abs(n[1]) < 1e-12:
        return {"source": leader, "target": follower, "kind": "mirror",
                "axis_x": float(centre[0])}  # fmt: skip
    line = float(np.arctan2(n[1], n[0]) + np.pi / 2)  # the symmetry line's direction
    return {"source": leader, "target": follower, "kind": "reflection", "angle": line,
            "center": centre.tolist()}  # fmt: skip


def _is_table(value: Any) -> bool:
    return isinstance(value, dict)


def _spec(raw: dict[str, Any]) -> ApproachSpec:
    try:
        return ApproachSpec.model_validate(raw["approach"])
    except ValidationError as exc:
        err = exc.errors()[0]
        where = ".".join(["approach", *(str(p) for p in err["loc"])])
        raise ScenarioError(where, err["msg"].removeprefix("Value error, ")) from None


def _planar_start(agent: dict[str, Any]) -> np.ndarray | None:
    try:
        return np.asarray(TypeAdapter(Pose).validate_python(agent.get("start"))[:2], float)
    except ValidationError:  # reported, with its field, by the scenario's validation
        return None


def _preferred_direction(spec: ApproachSpec, leader: np.ndarray, follower: np.ndarray):
    if spec.toward is not None:
        return np.array([np.cos(spec.toward), np.sin(spec.toward)])
    line = leader - follower
    if np.hypot(*line) == 0.0:
        raise ScenarioError(
            "approach.toward", "the two hands start at one point: give the hands' side (rad)"
        )
    return line / np.hypot(*line)


def face_goal(finger: dict[str, Any], depth: float, across: float, where: str) -> list[float]:
    """``[depth, across]``, moved towards the hand's axis (a fifth of ``across`` at a time)
    until it lies in the finger's region, where the law can take the fingertip."""
    try:
        model = Finger.model_validate({**finger, "goal": [depth, across]})
    except ValidationError:
        return [depth, across]  # the finger's own validation names what is wrong with it
    for shrink in np.linspace(1.0, 0.0, 6):
        goal = [depth, float(shrink * across)]
        if np.all(model.factors(np.asarray(goal)) > 0):
            return goal
    raise ScenarioError(
        f"{where}.goal",
        f"no point {depth:g} m ahead of the hand, on the face, lies in this finger's region: "
        "give the finger's goal, lower approach.finger_depth or widen the region",
    )


def _derive_finger_goals(raw: dict[str, Any], face: float, half_width: float,
                         spec: ApproachSpec) -> bool:  # fmt: skip
    """Fill in the goals the hands' fingers leave out; True when any was."""
    derived = False
    for i, hand in enumerate(raw.get("hands", [])):
        for j, finger in enumerate(hand.get("fingers", []) if isinstance(hand, dict) else []):
            if not isinstance(finger, dict) or "goal" in finger:
                continue
            try:
                start = np.asarray(TypeAdapter(Vector).validate_python(finger.get("start")))
            except ValidationError:
                continue  # the finger's own validation names it
            if len(start) != 2:
                raise ScenarioError(
                    f"hands.{i}.fingers.{j}.goal",
                    "[approach] derives planar fingers' goals: give a 3D finger's goal",
                )
            side = float(np.sign(start[1]))
            across = side * spec.spread * half_width
            finger["goal"] = face_goal(finger, face + spec.finger_depth, across,
                                       f"hands.{i}.fingers.{j}")  # fmt: skip
            derived = True
    return derived


def approach(raw: dict[str, Any]) -> dict[str, Any]:
    """The raw grasp scenario with its ``[approach]`` table replaced by the leader's goal, the
    formation edge and the fingers' goals it implies (errors name the field to change)."""
    raw = copy.deepcopy(raw)
    spec = _spec(raw)
    raw.pop("approach")
    arms = raw.get("arms")
    if not isinstance(arms, dict):
        return raw  # the scenario's validation reports the missing [arms]
    agents = arms.get("agents", [])
    if not isinstance(agents, list) or len(agents) != 2 or not all(map(_is_table, agents)):
        raise ScenarioError(
            "arms.agents", "[approach] grasps with two hands: give two agents, the leader first"
        )
    for i, agent in enumerate(agents):
        if agent.get("goal") is not None:
            raise ScenarioError(
                f"arms.agents.{i}.goal", "[approach] derives it: leave it out (or drop [approach])"
            )
    if arms.get("formation"):
        raise ScenarioError(
            "arms.formation", "[approach] derives the formation: leave it out (or drop [approach])"
        )
    name = raw.get("object", "object")
    obstacles = {o.get("name"): o for o in arms.get("obstacles", []) if isinstance(o, dict)}
    if name not in obstacles:
        return raw  # the scenario's validation names the missing object
    try:
        shape = parse_obstacle(obstacles[name])
    except (ValueError, TypeError):  # the obstacle's own validation names its fields
        return raw
    if shape.kind not in GRASPED_SHAPES:
        return raw  # refused, with the shapes a grasp takes, by the scenario's validation
    starts = [_planar_start(a) for a in agents]
    if starts[0] is None or starts[1] is None:
        return raw
    n, half_width = grasp_axis(shape, _preferred_direction(spec, starts[0], starts[1]))
    leader_radius = float(agents[0].get("radius", 0.0))
    face = spec.standoff + leader_radius  # the hand's centre to the face, along its heading
    goal = along_rays(shape, n[None, :], face)[0]
    heading = (float(np.arctan2(-n[1], -n[0])) + np.pi) % (2 * np.pi) - np.pi  # in [−π, π)
    agents[0]["goal"] = [float(goal[0]), float(goal[1]), heading]
    centre = reference_centre(shape)
    arms["formation"] = [symmetry_edge(agents[0].get("name"), agents[1].get("name"), centre, n)]
    if _derive_finger_goals(raw, face, half_width, spec):
        if raw.get("avoid_object") is False:
            raise ScenarioError(
                "avoid_object",
                "[approach] puts the fingers' goals inside the object, where they stop on its "
                "face: set avoid_object = true or give the fingers' goals",
            )
        raw["avoid_object"] = True
    return raw


__all__ = ["ApproachSpec", "approach", "grasp_axis", "grasp_candidates", "symmetry_edge"]
