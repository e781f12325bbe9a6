"""Scenario model for the fingertips of one hand (Chapter 5): `kind = "fingers"` files.

A hand (agent 0) holds still at a pose; each finger is a single integrator (3.7) with an
allowed region — the annular sector (2D) or cone segment (3D) of (5.1) — and a goal, both in
the hand frame. Validation rejects what makes φ undefined or the claim untestable: a start
outside its region, d_min ≥ d_max, a span outside (0, π), a 2D/3D mismatch, a goal outside its
region where `expect = "reach"` says it must be reached.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike
from pydantic import Field, field_validator, model_validator

from dualarm.fields.obstacles import AnyObstacle, overlap_depth
from dualarm.names import Name
from dualarm.scenario import (
    Coordinate,
    Distance,
    Exponent,
    Flag,
    NonNegativeDistance,
    Number,
    Positive,
    SolverSettings,
    StopRule,
    StrictModel,
)

Vector = list[Coordinate]


class Hand(StrictModel):
    position: Vector = Field(min_length=2, max_length=3)
    heading: Number = 0.0  # 2D: θ_0
    rotation_vector: tuple[Coordinate, Coordinate, Coordinate] = (0.0, 0.0, 0.0)  # 3D: axis · angle

    @property
    def dim(self) -> int:
        return len(self.position)

    def rotation(self) -> np.ndarray:
        if self.dim == 2:
            c, s = math.cos(self.heading), math.sin(self.heading)
            return np.array([[c, -s], [s, c]])
        w = np.asarray(self.rotation_vector, dtype=float)
        angle = float(np.linalg.norm(w))
        if angle == 0.0:
            return np.eye(3)
        k = w / angle
        K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


class Finger(StrictModel):
    name: Name
    start: Vector  # in the hand frame
    goal: Vector  # c_i0, in the hand frame
    d_min: NonNegativeDistance
    d_max: Distance
    span: Positive  # dθ: half-aperture (two-sided, cone) or sector width (one-sided)
    center: Number = 0.0  # θ_n (2D)
    axis: tuple[Coordinate, Coordinate, Coordinate] = (0.0, 0.0, 1.0)  # cone axis (3D)
    one_sided: Flag = False
    expect: Literal["reach", "boundary"] = "reach"

    @field_validator("span")
    @classmethod
    def _span_below_pi(cls, v: float) -> float:
        if v >= math.pi:
            raise ValueError("must be below pi")
        return v

    @model_validator(mode="after")
    def _band(self) -> Finger:
        if self.d_min >= self.d_max:
            raise ValueError("d_min must be smaller than d_max")
        if np.linalg.norm(self.axis) == 0:
            raise ValueError("axis must not be zero")
        return self

    def factors(self, r_h: np.ndarray) -> np.ndarray:
        """β_1, β_2, β_3 of (5.1) at hand-frame offset r_h (NumPy, for validation)."""
        rho_sq = float(np.dot(r_h, r_h))
        if len(r_h) == 2:
            psi = (math.atan2(r_h[1], r_h[0]) - self.center + math.pi) % (2 * math.pi) - math.pi
            b3 = psi * (self.span - psi) if self.one_sided else self.span**2 - psi**2
        else:
            a = np.asarray(self.axis) / np.linalg.norm(self.axis)
            psi = math.atan2(float(np.linalg.norm(np.cross(a, r_h))), float(np.dot(a, r_h)))
            b3 = self.span**2 - psi**2
        return np.array([self.d_max**2 - rho_sq, rho_sq - self.d_min**2, b3])


class FingerObject(StrictModel):
    """The grasped object, a circle (2D) or sphere (3D) in the hand frame: with it every
    fingertip's G_i gets the obstacle factor ``‖r_h − o‖² − R_o²`` and cannot enter it."""

    center: Vector = Field(min_length=2, max_length=3)
    radius: Distance

    def gap(self, r_h: ArrayLike) -> float:
        return float(np.linalg.norm(np.asarray(r_h) - np.asarray(self.center)) - self.radius)


class FingerField(StrictModel):
    k: Exponent = 2.0
    K: Positive = 1e-4


class FingerScenario(StrictModel):
    kind: Literal["fingers"]
    name: Name = "fingers"
    description: str = ""
    notes: str = ""
    law: Literal["gradient"] = "gradient"
    hand: Hand
    field: FingerField = FingerField()
    fingers: list[Finger] = Field(min_length=1)
    object: FingerObject | None = None
    # obstacles of any registered shape (dualarm.fields.obstacles) in the hand frame
    obstacles: list[AnyObstacle] = []
    solver: SolverSettings = SolverSettings(dt=1e-2, t_max=20.0, record_dt=0.02, dt_max=1e-2)
    stop: StopRule = StopRule(position_tol=1e-5, heading_tol=1.0)

    @model_validator(mode="after")
    def _consistent(self) -> FingerScenario:
        dim = self.hand.dim
        if self.object is not None and len(self.object.center) != dim:
            raise ValueError(f"object.center: has {len(self.object.center)} coordinates, not {dim}")
        names = [f.name for f in self.fingers]
        if len(set(names)) != len(names):
            raise ValueError("fingers: names must be unique")
        self._obstacles_are_valid(dim)
        for i, f in enumerate(self.fingers):
            for key in ("start", "goal"):
                if len(getattr(f, key)) != dim:
                    raise ValueError(
                        f"fingers.{i}.{key}: has {len(getattr(f, key))} coordinates but the hand "
                        f"is {dim}D"
                    )
            if dim == 3 and f.one_sided:
                raise ValueError(f"fingers.{i}.one_sided: only 2D sectors can be one-sided")
            beta = f.factors(np.asarray(f.start, dtype=float))
            if np.any(beta <= 0):
                kinds = ["max distance", "min distance", "angle"]
                broken = ", ".join(k for k, b in zip(kinds, beta, strict=True) if b <= 0)
                raise ValueError(
                    f"fingers.{i}.start: finger {f.name!r} starts outside its allowed region "
                    f"({broken}); move it inside d_min < |r| < d_max and the angle span"
                )
            if self.object is not None and self.object.gap(f.start) <= 0:
                raise ValueError(
                    f"fingers.{i}.start: finger {f.name!r} starts inside the object; move it out"
                )
            for o in self.obstacles:
                if o.contains(f.start):
                    raise ValueError(
                        f"fingers.{i}.start: finger {f.name!r} starts inside or on obstacle "
                        f"obstacles.{o.name}; move it out"
                    )
                if f.expect == "reach" and o.contains(f.goal):
                    raise ValueError(
                        f"fingers.{i}.goal: lies inside obstacle obstacles.{o.name} but "
                        'expect = "reach"; move it out or set expect = "boundary"'
                    )
            goal_in_object = self.object is not None and self.object.gap(f.goal) <= 0
            if f.expect == "reach" and goal_in_object:
                raise ValueError(
                    f'fingers.{i}.goal: lies inside the object but expect = "reach"; '
                    'move it out or set expect = "boundary"'
                )
            if f.expect == "reach" and np.any(f.factors(np.asarray(f.goal, dtype=float)) <= 0):
                raise ValueError(
                    f'fingers.{i}.goal: lies outside the allowed region but expect = "reach"; '
                    'move it inside or set expect = "boundary"'
                )
        return self

    def _obstacles_are_valid(self, dim: int) -> None:
        """Obstacles of the hand's dimension, with unique names, pairwise disjoint (2D)."""
        names = [o.name for o in self.obstacles]
        if len(set(names)) != len(names):
            raise ValueError("obstacles: names must be unique")
        for j, o in enumerate(self.obstacles):
            if o.dimension != dim:
                raise ValueError(f"obstacles.{j}: has {o.dimension}D points but the hand is {dim}D")
            for other in self.obstacles[:j]:
                if dim == 2 and overlap_depth(other, o) > 0:
                    raise ValueError(f"obstacles.{j}: overlaps obstacle {other.name!r}")
