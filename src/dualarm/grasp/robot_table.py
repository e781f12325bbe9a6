"""A grasp scenario's ``[robot]`` table: the robot its closed loop drives, named by its own
published model file (issue 25) — `dualarm run SCENARIO --robot mujoco-model`.

The table says which model file, which two chains of it are the loop's arms (base body → tool)
and where each is mounted in the loop's world (the object at the origin, the agents' plane at
``height``, the "right" arm the one at x > 0)::

    [robot]
    model = "ur_description/urdf/ur5_robot.urdf"  # in example-robot-data's robots, or a path
    height = 0.3                                  # m: the agents' plane

    [[robot.arms]]
    side = "right"
    base_body = "base_link"
    tool = "tool0"
    tcp = 0.1                 # m beyond the tool along its z axis: where the fingertips hang
    position = [0.45, 0.45, 0.0]
    yaw = 0.0                 # rad: the copy's placement in the loop's world
    prefix = "right_"         # one arm's model loaded once per arm: a name prefix per copy
    home = [1.5708, -1.5708, 1.5708, 0.0, 1.5708, 0.0]  # where the start-pose IK begins

One dual-arm model (Baxter) is loaded once: both arms name the same ``prefix`` (and so the same
placement). `dualarm show mujoco-ur5` prints the table of a built-in robot.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from dualarm.scenario import NonNegative, Number, Positive, StrictModel

SIDES = ("right", "left")


class ArmMount(StrictModel):
    """One arm: the chain ``base_body`` → ``tool`` of the model copy named ``prefix`` (both
    arms of one dual-arm model: the same), placed at ``position`` turned by ``yaw`` about z."""

    side: Literal["right", "left"]
    base_body: str = Field(min_length=1)
    tool: str = Field(min_length=1)
    tcp: NonNegative = 0.0
    position: tuple[Number, Number, Number] = (0.0, 0.0, 0.0)
    yaw: Number = 0.0
    prefix: str = (
        ""  # this arm's copy of the model in the plant (both arms of one dual-arm model: the same)
    )
    home: list[Number] | None = None


class RobotTable(StrictModel):
    """The ``[robot]`` table (module doc)."""

    model: str = Field(min_length=1)
    height: Positive
    arms: list[ArmMount] = Field(min_length=2, max_length=2)

    @model_validator(mode="after")
    def _one_arm_a_side(self) -> RobotTable:
        if sorted(a.side for a in self.arms) != sorted(SIDES):
            raise ValueError('arms: one arm with side = "right" and one with side = "left"')
        first, second = self.arms
        placed = (first.position, first.yaw) == (second.position, second.yaw)
        if first.prefix == second.prefix and not placed:
            raise ValueError(
                f"arms: both arms are of the copy {first.prefix!r} (one dual-arm model, placed "
                "once): give them the same position and yaw, or each its own prefix"
            )
        return self

    def arm(self, side: str) -> ArmMount:
        return next(a for a in self.arms if a.side == side)


__all__ = ["ArmMount", "RobotTable", "SIDES"]
