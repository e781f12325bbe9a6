"""The circle: the thesis's obstacle (centre c, radius r), and the default shape.

β = ‖q − c‖² − (r_i + r)² (3.4). Scenarios' circles never reach the autodiff arrays of
:class:`~dualarm.fields.obstacles.ShapeSet`: :mod:`dualarm.fields.dipolar` keeps them in
``obstacle_center`` / ``obstacle_radius`` with the closed-form gradient (faster; see
``benchmarks/bench_shapes.py``). This model gives their TOML fields, drawing and validation.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from pydantic import Field

from dualarm.fields.obstacles import Length, ObstacleShape, Point, register_shape


@register_shape
class Circle(ObstacleShape):
    kind = "circle"
    points = ("center",)

    # excluded from dumps: a stored circle reads as before shapes existed
    shape: Literal["circle"] = Field("circle", exclude=True)
    center: Point
    radius: Length

    def parameters(self) -> dict[str, np.ndarray]:
        return {
            "center": np.asarray(self.center, dtype=float),
            "radius": np.asarray(self.radius, dtype=float),
        }

    @staticmethod
    def core_distance_sq(p: dict[str, Any], q: Any, xp: Any = np) -> Any:
        return xp.sum((q - p["center"]) ** 2, axis=-1)

    def outline(self, n: int = 96) -> np.ndarray:
        th = np.linspace(0.0, 2.0 * np.pi, n + 1)
        return np.stack([self.center[0] + self.radius * np.cos(th),
                         self.center[1] + self.radius * np.sin(th)], axis=1)  # fmt: skip

    def bounding_circle(self) -> tuple[np.ndarray, float]:
        return np.asarray(self.center, dtype=float), float(self.radius)

    def contains(self, q: Any, agent_radius: Any = 0.0) -> np.ndarray:
        """As the checks before shapes existed: ``‖q − c‖ ≤ r + r_i``."""
        q = np.asarray(q, dtype=float)
        dist = np.hypot(q[..., 0] - self.center[0], q[..., 1] - self.center[1])
        return dist <= self.radius + np.asarray(agent_radius, dtype=float)
