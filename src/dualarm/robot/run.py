"""``dualarm run … --robot planar|spatial|mujoco``: the agents' run drives two arms.

:func:`plan_robot` checks, before any simulation, that the scenario has one agent per arm and
that every start and goal is reachable within the joint limits (ScenarioError → exit 2), and
solves the start configurations. :func:`drive` then takes the agents' trajectory,
slows it to the arms' speed (:func:`~dualarm.robot.resolved_rate.retime`) and runs the
resolved-rate loop per arm (kinematics) or the MuJoCo model (physics).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from dualarm.config import apply_settings, computes_in_float64
from dualarm.end_effectors.assemble import edge_map
from dualarm.errors import ScenarioError
from dualarm.extras import require
from dualarm.robot.model_robots import (
    MODEL_PAIRS,
    PUBLISHED_ROBOTS,
    PUBLISHED_ROBOTS_DESCRIPTIONS,
    TABLE_ROBOT,
    model_pair,
    table_pair_name,
)
from dualarm.robot.models import arm_pair
from dualarm.robot.reach import check_pose
from dualarm.robot.resolved_rate import retime, track
from dualarm.robot.result import RobotPlan, RobotResult
from dualarm.scenario_kind import kind_of

ROBOTS = ("planar", "spatial", "mujoco", "mujoco-panda", *PUBLISHED_ROBOTS, TABLE_ROBOT,
          "mujoco-replay")  # fmt: skip
ROBOT_DESCRIPTIONS = {  # `dualarm list robots`: what each --robot drives, and how
    "planar": "two planar 4R arms on a base bar; kinematics, replaying the agents' path",
    "spatial": "two Franka Panda arms on a torso; kinematics, replaying the agents' path",
    "mujoco": "the planar pair in MuJoCo's physics, the laws in the loop",
    "mujoco-panda": (
        "the Panda pair in MuJoCo's physics, the laws in the loop (--loop link_geometry=meshes: "
        "link capsules fitted to the published Panda's collision meshes)"
    ),
    **PUBLISHED_ROBOTS_DESCRIPTIONS,
    TABLE_ROBOT: (
        "the robot a grasp scenario's [robot] table names (its URDF or MJCF, two chains, their "
        "mounts) in MuJoCo's physics, the laws in the loop (`dualarm show mujoco-ur5` prints one)"
    ),
    "mujoco-replay": "the planar pair in MuJoCo's physics, replaying the agents' path",
}
# the laws in MuJoCo's physics loop (dualarm.robot.physics_loop), arm pair of each
CLOSED_LOOP = {"mujoco": "planar", "mujoco-panda": "spatial", **PUBLISHED_ROBOTS,
               TABLE_ROBOT: "the scenario's [robot]"}  # fmt: skip
PHYSICS = ("mujoco", "mujoco-panda", *PUBLISHED_ROBOTS, TABLE_ROBOT, "mujoco-replay")


def _sources(scenario) -> tuple[Any, str]:
    arms = kind_of(scenario).end_effectors(scenario)
    if arms is None:
        raise ScenarioError(
            "--robot", "needs an end-effector or grasp scenario (not fingers alone)"
        )
    return arms


def plan_robot(scenario, robot: str) -> RobotPlan:
    """Validate reachability and solve the start configurations (before any simulation)."""
    apply_settings()
    if robot not in ROBOTS:
        raise ScenarioError("--robot", f"{robot!r} is not one of {', '.join(ROBOTS)}")
    sc, prefix = _sources(scenario)
    holds = kind_of(scenario).holds_object(scenario)
    if robot in PHYSICS and not holds:
        raise ScenarioError(
            "--robot", f"{robot} runs grasp scenarios (kind = 'grasp'): the fingers"
        )
    if robot in PHYSICS:
        require("mujoco", f"--robot {robot}")
    if robot == TABLE_ROBOT:
        if getattr(scenario, "robot", None) is None:
            raise ScenarioError(
                "robot",
                f"--robot {TABLE_ROBOT} drives the robot the scenario's [robot] table names, and "
                "it has none: add one (`dualarm show mujoco-ur5` prints one to start from)",
            )
        name = table_pair_name(scenario.robot)
    else:
        name = CLOSED_LOOP.get(robot, "planar" if robot == "mujoco-replay" else robot)
    pair = model_pair(name) if name in MODEL_PAIRS else arm_pair(name)
    if len(sc.agents) != 2:
        raise ScenarioError(f"{prefix}agents", "the robot has two arms: give exactly two agents")
    sides = {a.name: ("right" if a.start[0] >= 0 else "left") for a in sc.agents}
    if len(set(sides.values())) != 2:
        raise ScenarioError(
            f"{prefix}agents",
            "one agent per arm: the starts must lie on either side of x = 0 (right arm x ≥ 0)",
        )
    q0: dict[str, np.ndarray] = {}
    goals: dict[str, tuple[np.ndarray, str]] = {}
    for a in sc.agents:
        side = sides[a.name]
        where = f"{prefix}agents.{a.name}.start"
        q0[side] = check_pose(pair, side, a.start, pair.home[side], where)
        if a.goal is not None:
            goals[a.name] = (np.asarray(a.goal, float), f"{prefix}agents.{a.name}.goal")
    for k, edge in enumerate(sc.formation):  # a follower's goal is the image of its source's
        if edge.source in goals and edge.target not in goals:
            goals[edge.target] = (
                edge_map(edge).apply(goals[edge.source][0]),
                f"{prefix}formation.{k} (the goal it gives {edge.target!r})",
            )
    for name, (goal, field) in goals.items():
        side = sides[name]
        check_pose(pair, side, goal, q0[side], field)
    grasp = scenario if holds else None
    return RobotPlan(robot, pair, sides, q0, grasp, sc)


def summary_lines(r: dict[str, Any]) -> list[str]:
    """The robot section in a few human-readable lines (the command line's summary)."""
    ts = r["time_scaling"]
    lines = [
        f"robot {r['robot']} ({r['arms_model']} arms): agent path slowed to ≤ {ts['v_max']} m/s, "
        f"≤ {ts['w_max']} rad/s: {ts['agent_duration_s']:.3g} s → {ts['arm_duration_s']:.3g} s"
    ]
    for side, a in r["arms"].items():
        lines.append(
            f"  {side} arm ({a['agent']}): tracking max {a['position_error_max'] * 1e3:.3g} mm, "
            f"RMS {a['position_error_rms'] * 1e3:.3g} mm, orientation max "
            f"{a['orientation_error_max']:.2g} rad; closest to a joint limit "
            f"{a['joint_limit_margin_min']:.3g} rad (joint {a['joint_limit_margin_joint']}); "
            f"min manipulability {a['manipulability_min']:.3g}"
        )
    if "physics" in r:
        p = r["physics"]
        lines.append(
            f"  {p['engine']}: object {'HELD' if p['held'] else 'NOT held'} (touches fingers "
            f"{p['object_touches_fingers']}, rose {p['object_rise'] * 1e3:.1f} of "
            f"{p['lift_commanded'] * 1e3:.0f} mm, max penetration "
            f"{p['object_max_penetration'] * 1e3:.2f} mm); {p.get('render', '')}"
        )
    return lines


@computes_in_float64
def drive(plan: RobotPlan, traj) -> RobotRun:
    """Slow the agents' trajectory to the arms' speed and run the arms on it (kinematics, or
    the MuJoCo replay)."""
    d = traj.data
    agents = list(d.agent.values)
    pose = np.stack([d.x.values, d.y.values, d.theta.values], axis=2)
    cmd = np.stack([d.u.values, d.omega.values], axis=2)
    ref = retime(
        d.time.values,
        pose,
        cmd,
        v_max=plan.pair.v_max,
        w_max=plan.pair.w_max,
        dt=plan.pair.params.dt,
    )
    if plan.robot == "mujoco-replay":
        from dualarm.robot.mujoco_model import simulate_mujoco

        replay = simulate_mujoco(plan, traj, ref)
        return RobotRun(
            plan,
            traj,
            ref,
            replay.tracks,
            physics=replay.physics,
            mujoco=replay.mujoco,
            mujoco_history=replay.history,
        )
    tracks = {}
    for a, name in enumerate(agents):
        side = plan.sides[str(name)]
        tracks[side] = track(
            plan.pair.arms[side],
            plan.pair.task,
            plan.pair.params,
            plan.q0[side],
            ref.pose[:, a],
            ref.command[:, a],
        )
    return RobotRun(plan, traj, ref, tracks)


class RobotRun(RobotResult):
    """A robot run with its pictures."""

    def plot(self, path: str | Path | None = None):
        from dualarm.robot.plot import plot_robot

        if self.physics is not None and self.frame is None and self.mujoco is not None:
            from dualarm.robot.mujoco_model import attach_render

            attach_render(self)

        return plot_robot(self, path)

    def animate(self, path: str | Path, **options):
        """The arms moving beside the agents' paths, as ``path`` (.gif or .mp4); ``options``:
        ``fps``, ``max_frames`` (120), ``size`` (800 px wide), ``dpi``, ``progress``. See
        :func:`dualarm.robot.animate.animate_robot`."""
        from dualarm.robot.animate import animate_robot

        return animate_robot(self, path, **options)
