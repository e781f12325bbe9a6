"""The capsule: the points within ``radius`` of the segment ``a``–``b`` (an arm link, a table
edge), in 2D (end effectors) or 3D.

With ``t*(q) = clamp(((q − a)·(b − a)) / ‖b − a‖², 0, 1)`` the nearest point of the segment,

    d(q, ab)² = ‖q − a − t*(q)(b − a)‖²,       β = d(q, ab)² − (r_i + r)²       (3.4)

``a = b`` is a circle of centre a (t* = 0, the same β to the bit). ``d²`` is C¹ but not C²:
its Hessian jumps where ``t*`` reaches 0 or 1 (the planes through a and b normal to the
segment): it is the identity on the cap side and the projection onto the segment's normal
along the side. So φ built from it is a C¹ navigation function, not C² (docs/scenarios.md,
"Obstacle shapes").
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from pydantic import model_validator

from dualarm.fields.obstacles import Length, ObstacleShape, Vector, register_shape


@register_shape
class Capsule(ObstacleShape):
    kind = "capsule"
    points = ("a", "b")

    shape: Literal["capsule"]
    a: Vector
    b: Vector
    radius: Length

    @model_validator(mode="after")
    def _same_dimension(self) -> Capsule:
        if len(self.a) != len(self.b):
            raise ValueError(f"b: has {len(self.b)} coordinates but a has {len(self.a)}")
        return self

    def parameters(self) -> dict[str, np.ndarray]:
        return {
            "a": np.asarray(self.a, dtype=float),
            "b": np.asarray(self.b, dtype=float),
            "radius": np.asarray(self.radius, dtype=float),
        }

    @staticmethod
    def core_distance_sq(p: dict[str, Any], q: Any, xp: Any = np) -> Any:
        a, ab = p["a"], p["b"] - p["a"]
        length_sq = xp.sum(ab**2, axis=-1)
        along = xp.sum((q - a) * ab, axis=-1)
        safe = xp.where(length_sq > 0, length_sq, 1.0)
        t = xp.where(length_sq > 0, xp.clip(along / safe, 0.0, 1.0), 0.0)
        return xp.sum((q - (a + t[..., None] * ab)) ** 2, axis=-1)

    @staticmethod
    def reference_point(p: dict[str, Any], xp: Any = np) -> Any:
        return (p["a"] + p["b"]) / 2.0

    def outline(self, n: int = 96) -> np.ndarray:
        """The stadium in the plane (x, y): two half circles joined by the sides."""
        a, b = np.asarray(self.a[:2], float), np.asarray(self.b[:2], float)
        axis = np.arctan2(*(b - a)[::-1]) if np.any(a != b) else 0.0
        half = max(n // 2, 8)
        cap_b = axis + np.linspace(-np.pi / 2, np.pi / 2, half)
        cap_a = cap_b + np.pi
        ring = np.concatenate([
            b + self.radius * np.stack([np.cos(cap_b), np.sin(cap_b)], axis=1),
            a + self.radius * np.stack([np.cos(cap_a), np.sin(cap_a)], axis=1),
        ])  # fmt: skip
        return np.vstack([ring, ring[:1]])

    def bounding_circle(self) -> tuple[np.ndarray, float]:
        a, b = np.asarray(self.a, float), np.asarray(self.b, float)
        return (a + b) / 2.0, float(np.linalg.norm(b - a) / 2.0 + self.radius)
