"""The box: a rectangle of outer ``size = [width, height]`` about ``center``, turned by
``angle`` (radians, counter-clockwise), its corners rounded by ``radius`` (a crate, a table top,
a wall), in the plane.

Its core K is the rectangle of half-extents ``h = size/2 − radius`` (the same centre and
angle), grown by ``radius``, so the outer size is ``size`` whatever the rounding: ``radius = 0``
is the sharp rectangle, ``radius = min(size)/2`` a stadium (a circle for a square). In the
box's frame, ``(x, y) = Rᵀ(q − center)``,

    e = (max(|x| − h_x, 0), max(|y| − h_y, 0)),   d(q, K)² = e_x² + e_y²,
    β = d(q, K)² − (r_i + r)²                                                 (3.4)

``d²`` is 0 in K (β ≤ 0: an agent there is infeasible), and C¹ but not C² outside: its
Hessian jumps on the four lines through K's sides (the identity beside a corner, the projection
onto the side's normal beside a side), as the capsule's does on its two planes, so φ built from
it is a C¹ navigation function (docs/scenarios.md, "Obstacle shapes"). It is written with
``abs`` and ``maximum`` alone (no division, no square root), so its autodiff gradient is finite
everywhere, 0 in K, and the generated C evaluates it.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BeforeValidator, Field, ValidationInfo, field_validator

from dualarm.fields.obstacles import (
    Coordinate,
    Length,
    ObstacleShape,
    Point,
    register_shape,
)


def _width_height(value: Any) -> Any:
    """Two numbers, or a message that says so (pydantic's own says "field missing")."""
    if not isinstance(value, list | tuple):
        raise ValueError(f"expected [width, height], got {value!r}")
    if len(value) != 2:
        raise ValueError(f"expected [width, height], got [{', '.join(map(str, value))}]")
    return value


# the outer size, both > 0; the rounding: a length that may be 0 (a capsule's radius may not)
Size = Annotated[tuple[Length, Length], BeforeValidator(_width_height)]
Rounding = Annotated[Coordinate, Field(ge=0)]


@register_shape
class Box(ObstacleShape):
    kind = "box"
    points = ("center",)
    directions = ("rotation",)

    shape: Literal["box"]
    center: Point
    size: Size
    angle: Coordinate = 0.0
    radius: Rounding = 0.0

    @field_validator("radius")
    @classmethod
    def _fits(cls, radius: float, info: ValidationInfo) -> float:
        size = info.data.get("size")  # absent when the size itself was refused
        if size is not None and radius > min(size) / 2.0:
            raise ValueError(
                f"the corner radius {radius:g} is more than half the smaller side of size "
                f"{list(size)}: give radius ≤ {min(size) / 2.0:g} (a stadium) or a larger size"
            )
        return radius

    def parameters(self) -> dict[str, np.ndarray]:
        return {
            "center": np.asarray(self.center, dtype=float),
            "half": np.asarray(self.size, dtype=float) / 2.0 - self.radius,
            "rotation": np.array([np.cos(self.angle), np.sin(self.angle)]),
            "radius": np.asarray(self.radius, dtype=float),
        }

    @staticmethod
    def _local(p: dict[str, Any], q: Any) -> tuple[Any, Any]:
        """``Rᵀ(q − center)``: q (..., 2) in the box's frame, as its two coordinates."""
        c, s = p["rotation"][0], p["rotation"][1]
        dx, dy = q[..., 0] - p["center"][0], q[..., 1] - p["center"][1]
        return c * dx + s * dy, c * dy - s * dx

    @staticmethod
    def core_distance_sq(p: dict[str, Any], q: Any, xp: Any = np) -> Any:
        x, y = Box._local(p, q)
        ex = xp.maximum(xp.abs(x) - p["half"][0], 0.0)
        ey = xp.maximum(xp.abs(y) - p["half"][1], 0.0)
        return ex**2 + ey**2

    @staticmethod
    def reference_point(p: dict[str, Any], xp: Any = np) -> Any:
        return p["center"]  # convex: star-shaped from its centre

    def clearance(self, q: Any, agent_radius: Any = 0.0) -> np.ndarray:
        """Signed clearance ``d(q, K) − r − r_i``, and inside K minus the distance to K's
        boundary as well (the base class stops at ``−r − r_i`` there): a sharp box's
        clearance is then negative inside it, so overlap checks see one box in another."""
        p = self.parameters()
        x, y = self._local(p, np.asarray(q, dtype=float))
        ax, ay = np.abs(x) - p["half"][0], np.abs(y) - p["half"][1]
        signed = np.hypot(np.maximum(ax, 0.0), np.maximum(ay, 0.0)) + np.minimum(
            np.maximum(ax, ay), 0.0
        )
        return signed - p["radius"] - np.asarray(agent_radius, dtype=float)

    def outline(self, n: int = 96) -> np.ndarray:
        """The rounded rectangle in the plane: its four sides, the corners quarter circles of
        ``radius`` (``n // 4`` points each; none when sharp), counter-clockwise."""
        hx, hy = np.asarray(self.size, dtype=float) / 2.0 - self.radius
        corners = [(hx, hy), (-hx, hy), (-hx, -hy), (hx, -hy)]
        if self.radius > 0:
            arc = np.linspace(0.0, np.pi / 2, max(n // 4, 4))
            ring = np.concatenate([
                np.asarray(corner) + self.radius * np.stack(
                    [np.cos(arc + k * np.pi / 2), np.sin(arc + k * np.pi / 2)], axis=1
                )
                for k, corner in enumerate(corners)
            ])  # fmt: skip
        else:
            ring = np.asarray(corners, dtype=float)
        ring = np.vstack([ring, ring[:1]])
        step = np.linalg.norm(np.diff(ring, axis=0), axis=1)
        keep = np.concatenate([[True], step > 1e-12 * max(self.size)])
        ring = ring[keep]  # a stadium's arcs meet: no point twice in a row
        ring[-1] = ring[0]  # closed exactly, if the closing point was the one dropped
        c, s = np.cos(self.angle), np.sin(self.angle)
        return np.asarray(self.center, dtype=float) + ring @ np.array([[c, s], [-s, c]])

    def bounding_circle(self) -> tuple[np.ndarray, float]:
        hx, hy = np.asarray(self.size, dtype=float) / 2.0 - self.radius
        return np.asarray(self.center, dtype=float), float(np.hypot(hx, hy) + self.radius)
