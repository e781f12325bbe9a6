"""A plugin as a user writes one, outside the package: a proportional law and a square obstacle.

Loaded by the tests both ways: ``dualarm --plugin tests/plugin_examples/demo_plugin.py …`` and
as the entry point of an installed package (group ``dualarm.plugins``).
"""

from __future__ import annotations

from typing import Any, Literal

import jax.numpy as jnp
import numpy as np

from dualarm.extend import (
    Law,
    LawOutput,
    Length,
    ObstacleShape,
    Vector,
    desired_heading,
    own_gradients,
    register_law,
    register_shape,
)


def proportional(sys, P, reading):
    """Drive towards the goal: u = (goal − q)·heading, ω = sin(θ_nh − θ)."""
    f = own_gradients(sys, P)
    theta_nh = desired_heading(f.bracket, P, f.goal, reading)
    dx = f.goal[:, :2] - P[:, :2]
    heading = jnp.stack([jnp.cos(P[:, 2]), jnp.sin(P[:, 2])], axis=1)
    u = jnp.sum(dx * heading, axis=1)
    omega = jnp.sin(theta_nh - P[:, 2])
    return LawOutput(u, omega, jnp.full(P.shape[0], 61), theta_nh, f)


PROPORTIONAL = Law(
    name="demo_proportional",
    title="proportional law (a plugin)",
    evaluate=proportional,
    branches={61: "proportional"},
    aliases=("demo-p",),
)
register_law(PROPORTIONAL)


@register_shape
class Square(ObstacleShape):
    """An axis-aligned square of half side ``half`` about ``center``, corners rounded by
    ``radius`` (its core: the square of half side ``half``)."""

    kind = "demo_square"

    shape: Literal["demo_square"]
    center: Vector
    half: Length
    radius: Length = 0.0

    def parameters(self) -> dict[str, np.ndarray]:
        return {
            "center": np.asarray(self.center, dtype=float),
            "half": np.asarray(self.half, dtype=float),
            "radius": np.asarray(self.radius, dtype=float),
        }

    @staticmethod
    def core_distance_sq(p: dict[str, Any], q: Any, xp: Any = np) -> Any:
        outside = xp.maximum(xp.abs(q - p["center"]) - p["half"], 0.0)
        return xp.sum(outside**2, axis=-1)

    @staticmethod
    def reference_point(p: dict[str, Any], xp: Any = np) -> Any:
        return p["center"]

    def outline(self, n: int = 96) -> np.ndarray:
        c, h, r = np.asarray(self.center, float), self.half, self.radius
        corners = [(1, 1), (-1, 1), (-1, -1), (1, -1)]
        ring = []
        for k, (sx, sy) in enumerate(corners):
            arc = np.linspace(k * np.pi / 2, (k + 1) * np.pi / 2, max(n // 4, 2))
            ring.append(c + [sx * h, sy * h] + r * np.stack([np.cos(arc), np.sin(arc)], 1))
        ring = np.concatenate(ring)
        return np.vstack([ring, ring[:1]])

    def bounding_circle(self) -> tuple[np.ndarray, float]:
        return np.asarray(self.center, float), float(self.half * np.sqrt(2) + self.radius)
