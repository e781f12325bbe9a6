"""Where an arm pair's plant comes from when it is a robot's own published model: the model
file, how each arm's chain is mounted in the loop's world (the task frame) and the joint
controller that drives it. :mod:`dualarm.robot.model_robots` makes the pairs,
:mod:`dualarm.robot.model_plant` the MuJoCo model.

The loop's world is the scenario's: the object at the origin, the agents' plane at the task
height, the "right" arm the one at x > 0. A model is placed in it by ``placement`` (world ←
the model's own world frame); one dual-arm model is placed once with both chains in it, one
arm's model is placed once per arm, each copy with its own name ``prefix``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class Mount:
    """One arm of a published model: the loop's ``side``, the chain from ``base_body`` to
    ``tool`` (a body or site of the model), the loop's TCP ``tcp`` m beyond the tool along its
    z axis (the approach axis: the fingertips hang there), and the copy it belongs to:
    ``placement`` (4×4, world ← model) and ``prefix`` (the names of that copy in the plant;
    the same for both arms of one dual-arm model)."""

    side: str
    base_body: str
    tool: str
    tcp: float
    placement: np.ndarray
    prefix: str = ""


@dataclass(frozen=True, eq=False)
class PublishedModel:
    """A robot's model file (relative to ``example-robot-data``'s robots folder, or a path),
    its two arms, and each arm's joint controller: stiffness ``kp`` (N·m/rad), damping ``kv``
    (N·m·s/rad), torque limit ``torque`` (N·m) per joint, with ``joint_damping`` and
    ``armature`` on every chain joint. ``camera``: the animation's view, (look-at point,
    distance, azimuth, elevation)."""

    file: str
    mounts: tuple[Mount, ...]
    kp: tuple[float, ...]
    kv: tuple[float, ...]
    torque: tuple[float, ...]
    joint_damping: float = 0.5
    armature: float = 0.05
    camera: tuple[tuple[float, float, float], float, float, float] = ((0.0, 0.25, 0.3), 2.0,
                                                                      90.0, -35.0)  # fmt: skip

    def copies(self) -> list[tuple[str, np.ndarray, list[Mount]]]:
        """``(prefix, placement, its mounts)`` per copy of the model in the plant."""
        out: list[tuple[str, np.ndarray, list[Mount]]] = []
        for m in self.mounts:
            same = next((c for c in out if c[0] == m.prefix), None)
            if same is None:
                out.append((m.prefix, m.placement, [m]))
            else:
                same[2].append(m)
        return out


__all__ = ["Mount", "PublishedModel"]
