"""Obstacles for drawing: a scenario's obstacle tables as the registered shape models, the
circles as ``(cx, cy, r, name)`` (drawn as circle patches, as always) and every other shape as
its polygon outline (:meth:`~dualarm.fields.obstacles.ObstacleShape.outline`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from dualarm.fields.obstacles import ObstacleShape, circles_of, others_of, parse_obstacle


def obstacle_models(tables: list[Any]) -> list[ObstacleShape]:
    """Obstacle tables (a stored scenario's TOML) or models, as models."""
    return [parse_obstacle(t) for t in tables]


def circle_tuples(obstacles: list[Any]) -> list[tuple[float, float, float, str]]:
    """``(cx, cy, r, name)`` of the circles."""
    return [
        (o.center[0], o.center[1], o.radius, o.name) for o in circles_of(obstacle_models(obstacles))
    ]


def shape_outlines(obstacles: list[Any], n: int = 96) -> list[tuple[np.ndarray, np.ndarray, str]]:
    """``(xs, ys, name)``: the closed outline of every obstacle that is not a circle."""
    polygons = [(o.outline(n), o.name) for o in others_of(obstacle_models(obstacles))]
    return [(poly[:, 0], poly[:, 1], name) for poly, name in polygons]


def obstacle_extent(obstacles: list[Any]) -> tuple[list[list[float]], list[list[float]]]:
    """``(xs, ys)``: for every obstacle the x and y range of its bounding circle (plot limits)."""
    xs, ys = [], []
    for o in obstacle_models(obstacles):
        (cx, cy, *_), r = o.bounding_circle()
        xs.append([cx - r, cx + r])
        ys.append([cy - r, cy + r])
    return xs, ys
