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

from dualarm.fields.holonomic import ELBOW_EDGE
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


class FingerKinematics(StrictModel):
    """A planar two-link finger jointed at the hand's origin: links ``l1`` (from the base joint)
    and ``l2`` (to the tip), the base joint's range (rad, from the hand's x axis) and the middle
    joint's, which must lie inside (0, π) or (−π, 0): a straight finger is singular, and a
    range through it folds the reachable set. The finger's allowed region is then its tip's
    reachable set (:func:`dualarm.fields.holonomic.elbow_angle`)."""

    links: tuple[Distance, Distance]
    base: tuple[Number, Number]
    middle: tuple[Number, Number]

    @model_validator(mode="after")
    def _ranges(self) -> FingerKinematics:
        for key in ("base", "middle"):
            lo, hi = getattr(self, key)
            if lo >= hi:
                raise ValueError(f"{key}: the range's lower end must be below its upper end")
        lo, hi = self.base
        if hi - lo >= 2 * math.pi:
            raise ValueError("base: the range must be shorter than a full turn")
        lo, hi = self.middle
        if not (lo > 0.0 and hi < math.pi) and not (lo > -math.pi and hi < 0.0):
            raise ValueError(
                "middle: the range must lie inside (0, pi) or inside (-pi, 0) (a straight or "
                "folded finger is singular)"
            )
        return self

    def distance(self, q2: float) -> float:
        """The tip's distance from the base joint at middle angle q2."""
        l1, l2 = self.links
        return math.sqrt(l1 * l1 + l2 * l2 + 2 * l1 * l2 * math.cos(q2))

    def band(self) -> tuple[float, float]:
        """(d_min, d_max): the distance at the most and the least bent middle joint."""
        ends = sorted(self.middle, key=abs)
        return self.distance(ends[1]), self.distance(ends[0])

    def links_row(self) -> tuple[float, float, float]:
        """(l1, l2, the elbow's sign) for :class:`~dualarm.fields.holonomic.FingerSystem`."""
        return (self.links[0], self.links[1], 1.0 if self.middle[0] > 0 else -1.0)

    def tip(self, q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
        """Tip positions (…, 2) in the hand frame at joint angles q1, q2."""
        l1, l2 = self.links
        q1, q2 = np.asarray(q1, float), np.asarray(q2, float)
        return np.stack(
            [l1 * np.cos(q1) + l2 * np.cos(q1 + q2), l1 * np.sin(q1) + l2 * np.sin(q1 + q2)], -1
        )

    def elbow(self, rho: float) -> float:
        """φ(ρ): how far the tip's angle leads the base joint's (NumPy, for validation)."""
        l1, l2 = self.links
        edge = 1.0 - ELBOW_EDGE  # as the field clips it
        c = min(max((rho * rho - l1 * l1 - l2 * l2) / (2 * l1 * l2), -edge), edge)
        s = math.sqrt(1.0 - c * c) * (1.0 if self.middle[0] > 0 else -1.0)
        return math.atan2(l2 * s, l1 + l2 * c)


class Finger(StrictModel):
    name: Name
    start: Vector  # in the hand frame
    goal: Vector  # c_i0, in the hand frame
    # the region: given, or derived from ``kinematics`` (then leave them out)
    d_min: NonNegativeDistance | None = None
    d_max: Distance | None = None
    span: Positive | None = None  # dθ: half-aperture (two-sided, cone) or sector width
    center: Number | None = None  # θ_n (2D); 0 when not given
    axis: tuple[Coordinate, Coordinate, Coordinate] = (0.0, 0.0, 1.0)  # cone axis (3D)
    one_sided: Flag = False
    expect: Literal["reach", "boundary"] = "reach"
    kinematics: FingerKinematics | None = None  # a two-link finger (2D): its reachable set
    heading: Number | None = (
        None  # a unicycle fingertip's start heading θ (hand frame); 0 if left out
    )

    @field_validator("span")
    @classmethod
    def _span_below_pi(cls, v: float | None) -> float | None:
        if v is not None and v >= math.pi:
            raise ValueError("must be below pi")
        return v

    @model_validator(mode="after")
    def _band(self) -> Finger:
        if self.kinematics is not None:
            self._derive_region(self.kinematics)
        else:
            missing = [k for k in ("d_min", "d_max", "span") if getattr(self, k) is None]
            if missing:
                raise ValueError(
                    f"{missing[0]}: give d_min, d_max and span, or a two-link finger's kinematics"
                )
            if self.center is None:
                object.__setattr__(self, "center", 0.0)
        assert self.d_min is not None and self.d_max is not None
        if self.d_min >= self.d_max:
            raise ValueError("d_min must be smaller than d_max")
        if np.linalg.norm(self.axis) == 0:
            raise ValueError("axis must not be zero")
        return self

    def _derive_region(self, kin: FingerKinematics) -> None:
        """d_min, d_max, span and center from the joints (a given one must agree: what
        ``dualarm show`` prints loads again); a two-link finger is 2D and two-sided."""
        if len(self.start) != 2 or self.one_sided:
            raise ValueError("kinematics: a two-link finger is planar and two-sided (no one_sided)")
        d_min, d_max = kin.band()
        lo, hi = kin.base
        derived = {"d_min": d_min, "d_max": d_max, "span": (hi - lo) / 2, "center": (lo + hi) / 2}
        for key, value in derived.items():
            given = getattr(self, key)
            if given is not None and abs(given - value) > 1e-9 * max(1.0, abs(value)):
                raise ValueError(
                    f"{key}: derived from kinematics ({value:.12g}); leave it out or give that "
                    "value"
                )
            object.__setattr__(self, key, value)

    @property
    def region(self) -> tuple[float, float, float, float]:
        """(d_min, d_max, span, center), every one set after validation."""
        assert self.d_min is not None and self.d_max is not None and self.span is not None
        return self.d_min, self.d_max, self.span, float(self.center or 0.0)

    def factors(self, r_h: np.ndarray) -> np.ndarray:
        """β_1, β_2, β_3 of (5.1) at hand-frame offset r_h (NumPy, for validation)."""
        d_min, d_max, span, center = self.region
        rho_sq = float(np.dot(r_h, r_h))
        if len(r_h) == 2:
            if self.kinematics is not None:
                center = center + self.kinematics.elbow(math.sqrt(rho_sq))
            psi = (math.atan2(r_h[1], r_h[0]) - center + math.pi) % (2 * math.pi) - math.pi
            b3 = psi * (span - psi) if self.one_sided else span**2 - psi**2
        else:
            a = np.asarray(self.axis) / np.linalg.norm(self.axis)
            psi = math.atan2(float(np.linalg.norm(np.cross(a, r_h))), float(np.dot(a, r_h)))
            b3 = span**2 - psi**2
        return np.array([d_max**2 - rho_sq, rho_sq - d_min**2, b3])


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


class UnicycleFingers(StrictModel):
    """How a unicycle fingertip (``agent = "unicycle"``) turns; its forward speed is (5.3)'s
    velocity projected on its heading, ``v = −K ∇φ_i·h(θ)``, with ``field.K``.

    ``ω = K_omega · e · s²/(s² + still_speed²)``: ``e`` the angle from the heading to −∇φ_i
    (with ``reverse``, to the nearer end of that line, so the tip may back down φ_i), ``s`` the
    holonomic speed ``K‖∇φ_i‖`` (m/s), which fades the turning where −∇φ_i has no direction."""

    K_omega: Positive = 20.0  # rad/s per rad of heading error
    reverse: Flag = True
    still_speed: Positive = 1e-6  # m/s


class FingerScenario(StrictModel):
    kind: Literal["fingers"]
    name: Name = "fingers"
    description: str = ""
    notes: str = ""
    law: Literal["gradient"] = "gradient"
    # each fingertip a single integrator (3.7), or a planar unicycle (x, y, θ) driven by the same
    # φ_i ([unicycle]); left out of a saved scenario at its default, so holonomic files stay as
    # they were
    agent: Literal["holonomic", "unicycle"] = Field(
        "holonomic", exclude_if=lambda v: v == "holonomic"
    )
    unicycle: UnicycleFingers | None = None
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
        self._agent_is_valid(dim)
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

    @property
    def unicycle_gains(self) -> UnicycleFingers:
        """The unicycles' turning (its defaults where ``[unicycle]`` is left out)."""
        return self.unicycle or UnicycleFingers()

    def _agent_is_valid(self, dim: int) -> None:
        """A unicycle fingertip is planar; headings and [unicycle] only with unicycles."""
        if self.agent == "holonomic":
            if self.unicycle is not None:
                raise ValueError(
                    'unicycle: applies only with agent = "unicycle"; set it or drop the table'
                )
            for i, f in enumerate(self.fingers):
                if f.heading is not None:
                    raise ValueError(
                        f"fingers.{i}.heading: a holonomic fingertip has no heading; "
                        'set agent = "unicycle" or leave it out'
                    )
        elif dim != 2:
            raise ValueError(
                f"agent: a unicycle fingertip moves in its hand's plane, but the hand is {dim}D; "
                'give 2D positions or use agent = "holonomic" for 3D fingers'
            )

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
