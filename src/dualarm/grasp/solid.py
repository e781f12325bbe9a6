"""The grasped object as a solid, for 3D fingers (`grasp3d`, `grasp3d_bar`).

The arms live in a plane; their object is planar. 3D fingers close on its *solid*: the planar
shape lifted to 3D about the arms' plane (z = 0, the plane of the sphere's centre and the bar's
axis), as a 3D :class:`~dualarm.fields.shapes.capsule.Capsule`:

* a circle (centre c, radius r): the sphere of radius r about (c, 0) — the capsule whose ends
  coincide (its β is the sphere's to the bit);
* a capsule (ends a, b, radius r): the bar of radius r whose axis runs from (a, 0) to (b, 0),
  lying in the arms' plane, so its shadow on the plane is the planar capsule the arms avoid.

A box has no solid here (a slab would need a 3D box shape): 3D fingers refuse it and say so.
In a hand's frame (origin ``[x, y, height]``, rotation ``R`` of
:func:`dualarm.grasp.model.hand_rotation`) the solid is the same capsule with its ends moved
into the frame, ``Rᵀ(end − origin)``: the capsule's distance is invariant under rotations and
translations, so a fingertip's clearance in the frame equals its world position's.
"""

from __future__ import annotations

import numpy as np

from dualarm.fields.obstacles import ObstacleShape
from dualarm.fields.shapes.capsule import Capsule

SOLID_SHAPES = ("circle", "capsule")  # the grasped objects 3D fingers close on


def solid(obstacle: ObstacleShape) -> Capsule:
    """The planar ``obstacle`` (a circle or capsule of the arms) as its 3D solid in the world."""
    if obstacle.kind == "circle":
        centre = (*obstacle.bounding_circle()[0], 0.0)
        radius = obstacle.bounding_circle()[1]
        return Capsule(name=obstacle.name, shape="capsule", a=centre, b=centre, radius=radius)
    if isinstance(obstacle, Capsule):
        if len(obstacle.a) != 2:
            raise ValueError(f"the object {obstacle.name!r} is not a planar capsule")
        a, b = (*obstacle.a, 0.0), (*obstacle.b, 0.0)
        return Capsule(name=obstacle.name, shape="capsule", a=a, b=b, radius=obstacle.radius)
    raise ValueError(
        f"a {obstacle.kind} has no 3D solid: 3D fingers close on one of {', '.join(SOLID_SHAPES)}"
    )


def solid_in_frame(body: Capsule, origin: np.ndarray, rotation: np.ndarray) -> Capsule:
    """The 3D capsule ``body`` in the frame at ``origin`` (3,) turned by ``rotation`` (3, 3)
    (frame → world): its ends ``Rᵀ(end − origin)``."""

    def local(point: tuple[float, ...]) -> tuple[float, ...]:
        return tuple(float(v) for v in rotation.T @ (np.asarray(point, float) - origin))

    return body.model_copy(update={"a": local(body.a), "b": local(body.b)})


def is_sphere(body: Capsule) -> bool:
    """Whether the solid is a sphere (its ends coincide)."""
    return tuple(body.a) == tuple(body.b)
