"""Running a grasp: the hands to their goals, then every hand's fingers closing on the object."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, cast

import numpy as np
from pydantic import ValidationError

from dualarm.end_effectors.run import simulate_end_effectors
from dualarm.errors import ScenarioError
from dualarm.fields.obstacles import is_circle
from dualarm.fingers.model import Finger
from dualarm.fingers.run import CONSTRAINTS, FingerTrajectory, simulate_fingers
from dualarm.grasp.model import GraspScenario, HandFingers, hand_rotation
from dualarm.grasp.solid import solid
from dualarm.grasp.trajectory import GraspTrajectory
from dualarm.scenario_files import format_validation_error, scenario_to_toml
from dualarm.solvers import REASONS

if TYPE_CHECKING:
    import xarray as xr

    from dualarm.fields.obstacles import AnyObstacle, CircleObstacle


def _goal_inside(fsc, finger: Finger) -> bool:
    """Whether the finger's goal lies inside the object as placed in its hand's field (the
    circle's object factor, or the obstacle of a box's or capsule's shape)."""
    if fsc.object is not None:
        return fsc.object.gap(finger.goal) < 0
    return any(bool(o.contains(finger.goal)) for o in fsc.obstacles)


def simulate_grasp(
    scenario: GraspScenario, *, law=None, solver=None, theta_nh=None, progress=None
) -> GraspTrajectory:
    """The hands to their goals (:func:`simulate_end_effectors`), then every hand's fingers
    closing on the object, both on one time axis."""
    arms = simulate_end_effectors(
        scenario.arms, law=law, solver=solver, theta_nh=theta_nh, progress=progress
    )
    obstacle = scenario.grasped_object()
    centre, reach = obstacle.bounding_circle()
    finger_runs = _finger_runs(scenario, arms.data.isel(time=-1))
    arm_data, t_close = _hands_held(arms.data, finger_runs, scenario.finger_solver.record_dt)
    dim = scenario.hands[0].dim
    tracks = _finger_tracks(scenario.hands, finger_runs, arm_data, t_close, dim)
    data = _with_fingers(arm_data, tracks, obstacle, dim, finger_runs[0])
    data.attrs.update(
        kind="grasp",
        scenario=scenario.name,
        description=scenario.description,
        grasp_toml=scenario_to_toml(scenario),
        # where the object is and how large (a circle holding it): figures zoom on it
        object_x=float(centre[0]),
        object_y=float(centre[1]),
        object_radius=float(reach),
        grip_distance=float(scenario.grip_distance),
        finger_steps=sum(int(ft.data.attrs["steps"]) for ft in finger_runs),
        finger_rejected_steps=sum(int(ft.data.attrs["rejected_steps"]) for ft in finger_runs),
        hands_t_final=t_close,  # when the hands arrived and the fingers began to close
    )
    return GraspTrajectory(data)


def _finger_runs(scenario: GraspScenario, final: xr.Dataset) -> list[FingerTrajectory]:
    """Every hand's fingers closing from the hand's pose in ``final`` (the arms' last time)."""
    finger_runs = []
    for i, hand in enumerate(scenario.hands):
        pose = final.sel(agent=hand.agent)
        xyt = np.array([float(pose.x), float(pose.y), float(pose.theta)])
        try:
            fsc = scenario.finger_scenario(i, xyt)
        except ValidationError as exc:
            err = format_validation_error(exc)
            detail = str(err).partition(": ")[2]
            raise ScenarioError(f"hands.{i}.{err.field}", f"{detail} (object avoidance)") from None
        run = simulate_fingers(fsc)
        run.data.attrs["goal_inside"] = [int(_goal_inside(fsc, f)) for f in fsc.fingers]
        finger_runs.append(run)
    return finger_runs


def _hands_held(
    arm_data: xr.Dataset, finger_runs: list[FingerTrajectory], record_dt: float
) -> tuple[xr.Dataset, float]:
    """The arms' data extended, on the fingers' record grid, until the last finger is done,
    and the time the fingers begin to close."""
    # the fingers close once the hands have arrived (a hand turning in place near the object
    # must not sweep closed fingers through it); the hands hold their last pose meanwhile
    t_arms = arm_data.time.values
    t_close = float(t_arms[-1])
    t_fingers = t_close + max(float(ft.data.time.values[-1]) for ft in finger_runs)
    extra = np.arange(t_close, t_fingers, record_dt)[1:]
    arm_data = arm_data.reindex(time=np.concatenate([t_arms, extra, [t_fingers]]), method="ffill")
    return arm_data, t_close


@dataclass
class _FingerTracks:
    """The fingers' columns of a grasp, one entry per finger, hand by hand."""

    offsets: list[np.ndarray] = field(default_factory=list)  # (T, d): in the hand's frame
    worlds: list[np.ndarray] = field(default_factory=list)  # (T, d)
    margins: list[np.ndarray] = field(default_factory=list)  # (T, constraints)
    goals: list[np.ndarray] = field(default_factory=list)
    hands: list[str] = field(default_factory=list)
    names: list[str] = field(default_factory=list)
    inside: list[bool] = field(default_factory=list)  # the goal lies inside the object
    speeds: list[float] = field(default_factory=list)  # at the fingers' last record


def _finger_tracks(
    hands: list[HandFingers],
    finger_runs: list[FingerTrajectory],
    arm_data: xr.Dataset,
    t_close: float,
    dim: int,
) -> _FingerTracks:
    """Every finger on the arms' time axis ``arm_data.time`` (the fingers' runs start at
    ``t_close``): its offset and margins, and where it is in the world."""
    tracks = _FingerTracks()
    t = arm_data.time.values
    for hand, ft in zip(hands, finger_runs, strict=True):
        tf = ft.data.time.values
        pose = arm_data.sel(agent=hand.agent)
        for f in hand.fingers:
            off = ft.data.offset.sel(finger=f.name).values  # (Tf, d)
            off_t = np.stack([np.interp(t - t_close, tf, off[:, k]) for k in range(dim)], axis=1)
            mar = ft.data.margin.sel(finger=f.name).values
            mar_t = np.stack(
                [np.interp(t - t_close, tf, mar[:, k]) for k in range(mar.shape[1])], axis=1
            )
            tracks.offsets.append(off_t)
            tracks.worlds.append(_world_position(pose, hand, off_t, dim))
            tracks.margins.append(mar_t)
            tracks.goals.append(np.asarray(f.goal, float))
            inside = bool(np.ravel(ft.data.attrs["goal_inside"])[hand.fingers.index(f)])
            tracks.inside.append(inside)
            tracks.speeds.append(
                float(np.linalg.norm(off[-1] - off[-2]) / (tf[-1] - tf[-2])) if len(tf) > 1 else 0.0
            )
            tracks.hands.append(hand.agent)
            tracks.names.append(f"{hand.agent}.{f.name}")
    return tracks


def _world_position(
    pose: xr.Dataset, hand: HandFingers, offset: np.ndarray, dim: int
) -> np.ndarray:
    """A finger's position in the world, from its hand's ``pose`` over time and its ``offset``
    in the hand's frame."""
    base = np.stack([pose.x.values, pose.y.values, np.full(len(offset), hand.height)], 1)
    R = hand_rotation(pose.theta.values, hand.pitch, dim)
    return base[:, :dim] + np.einsum("tij,tj->ti", R, offset)


def _with_fingers(
    arm_data: xr.Dataset,
    tracks: _FingerTracks,
    obstacle: AnyObstacle,
    dim: int,
    first_run: FingerTrajectory,
) -> xr.Dataset:
    """The arms' data with the fingers' columns and coordinates (the gap: to the object)."""
    world = np.stack(tracks.worlds, axis=1)
    if is_circle(obstacle):  # a sphere about the circle's centre in 3D
        circle = cast("CircleObstacle", obstacle)
        centre = np.append(np.asarray(circle.center, float), 0.0)[:dim]
        gap = np.linalg.norm(world - centre, axis=-1) - circle.radius
    elif dim == 3:  # a capsule's 3D solid, the bar in the arms' plane
        gap = solid(obstacle).clearance(world)
    else:  # a box or capsule (planar fingers)
        gap = obstacle.clearance(world)
    return arm_data.assign(
        finger_offset=(("time", "finger", "axis"), np.stack(tracks.offsets, axis=1)),
        finger_position=(("time", "finger", "axis"), world),
        finger_margin=(("time", "finger", "constraint"), np.stack(tracks.margins, axis=1)),
        finger_gap=(("time", "finger"), gap),
        finger_goal=(("finger", "axis"), np.stack(tracks.goals)),
        finger_hand=(("finger",), np.array(tracks.hands)),
        finger_goal_inside=(("finger",), np.array(tracks.inside)),
        finger_final_speed=(("finger",), np.array(tracks.speeds)),
    ).assign_coords(
        finger=tracks.names,
        axis=["x", "y", "z"][:dim],
        constraint=list(first_run.data.constraint.values),
    )


def run_grasp_rows(scenarios: list, law: str | None = None) -> dict[str, np.ndarray]:
    """Sweep rows of grasps (None: invalid), one whole grasp at a time: the hands' run and then
    the fingers' have lengths that depend on the row, so there is no single batched form. Per
    hand the final position error; per row whether the object is held, the fingers' smallest
    margin of each constraint and the smallest clearance of the hands."""
    first = next(s for s in scenarios if s is not None)
    codes = {name: code for code, name in REASONS.items()}
    hands = [h.agent for h in first.hands]
    out: dict[str, list] = {key: [] for key in ("status", "t_final", "steps", "position_error")}
    out.update(held=[], fingers_closed=[], min_margin=[], min_clearance=[], hands_t_final=[])
    for s in scenarios:
        summary = simulate_grasp(s if s is not None else first, law=law).summary()
        if [h.agent for h in (s or first).hands] != hands:
            raise ScenarioError("--vary", "a row changes which agents carry hands")
        agents = {a["name"]: a for a in summary["agents"]}
        out["status"].append(codes[summary["reason"]])
        out["t_final"].append(summary["t_final"])
        out["steps"].append(summary["steps"] + summary["finger_steps"])
        out["position_error"].append([agents[h]["position_error"] for h in hands])
        out["held"].append(summary["grasp"]["held"])
        out["fingers_closed"].append(summary["grasp"]["fingers_closed"])
        out["hands_t_final"].append(summary["grasp"]["hands_t_final"])
        margins = summary["min_margin"]
        out["min_margin"].append([margins.get(c, np.nan) for c in CONSTRAINTS])
        out["min_clearance"].append(summary["min_clearance"])
    return {key: np.array(values) for key, values in out.items()}
