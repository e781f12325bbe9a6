"""The whole hand (the system of the thesis's title): end effectors of Chapter 4 carrying the
fingers of Chapter 5.

A `kind = "grasp"` scenario holds an end-effector scenario (`[arms]`, the same keys as `fig4`)
and, per end effector, fingers in its hand frame (x forward along the heading). The fingers obey
the hand-relative law (5.3), so their motion in the hand frame does not depend on the hand's;
their world positions are ``q_hand + R(θ_hand) r_h``, and the constraint set {G_i > 0} holds in
the hand frame whatever the hand does. The run ends in a grasp when both hands reach their goals
and every fingertip reaches its goal outside the object within `grip_distance` of its surface.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field, ValidationError, model_validator

from dualarm.fields.obstacles import AnyObstacle, CircleObstacle, circles_of, is_circle
from dualarm.fields.shapes.box import Box
from dualarm.fields.shapes.capsule import Capsule
from dualarm.fingers.model import Finger, FingerField, FingerScenario
from dualarm.grasp.robot_table import RobotTable
from dualarm.grasp.solid import SOLID_SHAPES, solid, solid_in_frame
from dualarm.names import Name
from dualarm.scenario import Flag, Number, Positive, Scenario, SolverSettings, StrictModel
from dualarm.scenario_files import format_validation_error


class HandFingers(StrictModel):
    """The fingers of the hand on end effector ``agent``. With 3D fingers the planar end
    effector is lifted to 3D: the hand sits at ``height`` above the arms' plane and its frame is
    ``R_z(θ) R_y(−pitch)`` (x forward along the heading, tilted up by ``pitch``; z up), so a
    cone segment about the hand's x axis turns and moves with the end effector."""

    agent: str
    field: FingerField = FingerField()
    fingers: list[Finger] = Field(min_length=1)
    height: Number = 0.0
    pitch: Number = 0.0

    @property
    def dim(self) -> int:
        return len(self.fingers[0].start)


def hand_rotation(theta: np.ndarray, pitch: float, dim: int) -> np.ndarray:
    """(T, d, d) hand-frame → world rotations: ``R(θ)`` in 2D, ``R_z(θ) R_y(−pitch)`` in 3D."""
    c, s = np.cos(theta), np.sin(theta)
    if dim == 2:
        return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)
    cp, sp = np.cos(pitch), np.sin(pitch)
    zero, one = np.zeros_like(c), np.ones_like(c)
    rz = np.stack(
        [np.stack([c, -s, zero], -1), np.stack([s, c, zero], -1), np.stack([zero, zero, one], -1)],
        -2,
    )
    ry = np.array([[cp, 0.0, -sp], [0.0, 1.0, 0.0], [sp, 0.0, cp]])  # R_y(−pitch)
    return rz @ ry


GRASPABLE = ("circle", "box", "capsule")  # the shapes a grasp's object may have


def in_hand_frame(obstacle: AnyObstacle, pose: np.ndarray) -> AnyObstacle:
    """A planar box or capsule as it lies in the frame of a hand at ``pose`` (x, y, θ)."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    R = np.array([[c, -s], [s, c]])

    def local(point) -> tuple[float, ...]:
        return tuple(float(v) for v in R.T @ (np.asarray(point, float) - pose[:2]))

    if isinstance(obstacle, Box):
        return obstacle.model_copy(
            update={"center": local(obstacle.center), "angle": obstacle.angle - float(pose[2])}
        )
    if isinstance(obstacle, Capsule):
        return obstacle.model_copy(update={"a": local(obstacle.a), "b": local(obstacle.b)})
    raise ValueError(f"a {obstacle.kind} is not a grasped object's shape")


class GraspScenario(StrictModel):
    kind: Literal["grasp"]
    name: Name = "grasp"
    description: str = ""
    notes: str = ""
    arms: Scenario
    hands: list[HandFingers] = Field(min_length=1)
    object: str = "object"  # the obstacle the fingers close around
    # fingertip fields include the object (as it lies in each hand's frame at the hand's final
    # pose) as an obstacle factor, so a goal may lie inside it: the fingertip stops on it
    avoid_object: Flag = False
    grip_distance: Positive = 0.015
    finger_solver: SolverSettings = SolverSettings(dt=1e-2, t_max=20.0, record_dt=0.02)
    robot: RobotTable | None = None  # the robot --robot mujoco-model drives (robot_table)

    @model_validator(mode="after")
    def _consistent(self) -> GraspScenario:
        agents = {a.name for a in self.arms.agents}
        for i, hand in enumerate(self.hands):
            if hand.agent not in agents:
                raise ValueError(f"hands.{i}.agent: {hand.agent!r} is not an agent of [arms]")
            if hand.dim != self.hands[0].dim:
                raise ValueError(f"hands.{i}.fingers: every hand's fingers must be 2D or all 3D")
            if hand.dim == 2 and (hand.pitch != 0 or hand.height != 0):
                raise ValueError(f"hands.{i}.pitch: pitch and height need 3D fingers")
        if self.object not in {o.name for o in self.arms.obstacles}:
            raise ValueError(f"object: {self.object!r} is not an obstacle of [arms]")
        grasped = next(o for o in self.arms.obstacles if o.name == self.object)
        if grasped.kind not in GRASPABLE:
            raise ValueError(
                f"object: {self.object!r} is a {grasped.kind}; the grasped object must be one "
                f"of {', '.join(GRASPABLE)} (other shapes may be further obstacles of [arms])"
            )
        if grasped.kind not in SOLID_SHAPES and self.hands[0].dim == 3:
            raise ValueError(
                f"object: {self.object!r} is a {grasped.kind}; 3D fingers close on a circle's "
                "sphere or a capsule (a bar in the arms' plane) only: give the object shape = "
                '"capsule" or a circle, or give the hands 2D fingers'
            )
        for i in range(len(self.hands)):
            try:
                self.finger_scenario(i)
            except ValidationError as exc:
                err = format_validation_error(exc)
                raise ValueError(f"hands.{i}.{err}") from None
        return self

    @property
    def solver(self) -> SolverSettings:
        """The arms' solver (the command line's progress bar runs on its t_max)."""
        return self.arms.solver

    def grasped_object(self) -> AnyObstacle:
        """The obstacle of [arms] the fingers close around (a circle, box or capsule)."""
        return next(o for o in self.arms.obstacles if o.name == self.object)

    def grasped_circle(self) -> CircleObstacle:
        """The grasped object of 3D fingers (a circle, their sphere: checked on validation)."""
        return next(o for o in circles_of(self.arms.obstacles) if o.name == self.object)

    def finger_scenario(self, i: int, pose: np.ndarray | None = None) -> FingerScenario:
        """Hand i's fingers in its frame; with ``avoid_object`` and the hand's final ``pose``
        (x, y, θ) the object joins their fields, placed where it lies in that frame: a circle
        as (5.1)'s object factor, a box or capsule as an obstacle of its shape (3D fingers: a
        capsule's 3D solid, :mod:`dualarm.grasp.solid`)."""
        hand = self.hands[i]
        obj, obstacles = None, list[AnyObstacle]()
        if self.avoid_object and pose is not None:
            o = self.grasped_object()
            R = hand_rotation(np.asarray(pose[2]), hand.pitch, hand.dim)
            if is_circle(o):
                circle = self.grasped_circle()
                rel = np.append(np.asarray(circle.center, float) - np.asarray(pose[:2], float),
                                -hand.height)  # fmt: skip
                rel = rel[: hand.dim]  # a circle in 2D, a sphere about its centre in 3D
                obj = {"center": (R.T @ rel).tolist(), "radius": circle.radius}
            elif hand.dim == 3:  # a capsule's solid: the bar in the arms' plane (grasp.solid)
                origin = np.array([float(pose[0]), float(pose[1]), hand.height])
                obstacles = [solid_in_frame(solid(o), origin, R)]
            else:
                obstacles = [in_hand_frame(o, np.asarray(pose, float))]
        return FingerScenario(
            kind="fingers",
            name=f"{self.name}:{hand.agent}",
            hand={"position": [0.0] * hand.dim},
            field=hand.field,
            fingers=hand.fingers,
            object=obj,
            obstacles=obstacles,
            solver=self.finger_solver,
        )
