"""Obstacle shapes as registered types: the (3.4) factor of any shape, its gradient by autodiff.

A shape is a *core* set ``K`` (a point for a circle, a segment for a capsule, …) grown by a
radius ``r``. For an agent of radius ``r_i`` at ``q`` its obstacle factor of (3.4) is

    β(q) = d(q, K)² − (r_i + r)²                                              (3.4)

which for a circle (``K = {c}``) is the thesis's ``‖q − c‖² − (r_i + r)²``. β > 0 outside the
grown shape, 0 on its boundary. The gradient of ``log β`` is taken by :func:`jax.grad`; only
the circle keeps its closed form (in :mod:`dualarm.fields.dipolar`, the original fast path,
which never goes through this module's arrays).

A shape is one subclass of :class:`ObstacleShape` decorated with :func:`register_shape`, in a
module of the :mod:`dualarm.fields.shapes` package (every module there is imported on the
first look-up, so a new shape is one new file). It gives:

* its TOML parameters, as pydantic fields (``shape = "<kind>"`` selects it; absent = circle);
* :meth:`ObstacleShape.parameters` (its numbers as arrays) and
  :meth:`ObstacleShape.core_distance_sq` (``d(q, K)²`` for NumPy or JAX, ``xp``);
* :meth:`ObstacleShape.outline` (a closed polygon for drawing) and
  :meth:`ObstacleShape.bounding_circle` (overlap pre-checks, plot limits).

Everything else — the factor, its log and gradient, clearance, containment — is derived here
once for every shape.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, ClassVar, Protocol, cast

import jax
import jax.numpy as jnp
import numpy as np
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    SerializeAsAny,
    ValidationError,
    WrapValidator,
)
from pydantic_core import InitErrorDetails

from dualarm.arrays import Array
from dualarm.expressions import evaluate_number
from dualarm.fields.neighbours import clipped_factor, pair_rho
from dualarm.names import Name
from dualarm.registry import Registry

DEFAULT_SHAPE = "circle"
COORDINATE_LIMIT = 1e6  # as dualarm.scenario.COORDINATE_LIMIT (fields/ sits below scenario)


def _coordinate(value: Any) -> Any:
    """The scenario's number rule (a number or a ``pi`` expression, never a boolean) with its
    coordinate bound; restated from :mod:`dualarm.scenario`, which this layer cannot import."""
    if isinstance(value, bool):
        raise ValueError("expected a number, got a boolean")
    if isinstance(value, str):
        value = evaluate_number(value)
    if isinstance(value, int | float) and abs(value) > COORDINATE_LIMIT:
        raise ValueError(f"coordinates and lengths must lie within ±{COORDINATE_LIMIT:g}")
    return value


Coordinate = Annotated[float, BeforeValidator(_coordinate), Field(allow_inf_nan=False)]
Length = Annotated[float, BeforeValidator(_coordinate), Field(gt=0, allow_inf_nan=False)]
Point = tuple[Coordinate, Coordinate]
Vector = Annotated[tuple[Coordinate, ...], Field(min_length=2, max_length=3)]


class ObstacleShape(BaseModel):
    """One obstacle of a registered shape. Subclasses set ``kind`` and implement the four
    methods below; a ``shape`` field with their kind name is added by :func:`register_shape`
    semantics (``shape = "<kind>"`` in TOML)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    kind: ClassVar[str]
    # which of its parameters (and fields) are points and which unit directions: what a rigid
    # motion moves (:func:`moved_shapes`, :func:`translated`); the rest it keeps
    points: ClassVar[tuple[str, ...]] = ()
    directions: ClassVar[tuple[str, ...]] = ()

    name: Name

    # --- what a shape defines -----------------------------------------------------------------
    def parameters(self) -> dict[str, np.ndarray]:
        """Its numbers as float arrays, one entry ``"radius"`` (the growth r) among them."""
        raise NotImplementedError

    @staticmethod
    def core_distance_sq(p: dict[str, Any], q: Any, xp: Any = np) -> Any:
        """``d(q, K)²`` for points ``q`` (..., d) and one obstacle's :meth:`parameters` ``p``,
        written with the array namespace ``xp`` (NumPy or ``jax.numpy``)."""
        raise NotImplementedError

    def outline(self, n: int = 96) -> np.ndarray:
        """A closed polygon (n', 2) of its boundary (first point repeated at the end)."""
        raise NotImplementedError

    # --- optional ---------------------------------------------------------------------------
    @staticmethod
    def reference_point(p: dict[str, Any], xp: Any = np) -> Any | None:
        """A point inside the core from which the whole shape is star-shaped (its centre),
        for one obstacle's :meth:`parameters` ``p``; None: not known. The modulated law
        (:mod:`dualarm.laws.modulated`) bends its flow around it; without one it bends
        along the nearest point's normal, which can hold an agent on a flat face."""
        return None

    def bounding_circle(self) -> tuple[np.ndarray, float]:
        """``(centre, radius)`` of a circle that contains it."""
        raise NotImplementedError

    # --- derived, the same for every shape --------------------------------------------------
    @property
    def dimension(self) -> int:
        """2 or 3: the length of its points."""
        return int(np.asarray(self.bounding_circle()[0]).shape[-1])

    def clearance(self, q: Any, agent_radius: Any = 0.0) -> np.ndarray:
        """Signed clearance ``d(q, K) − r − r_i`` of agents at ``q`` (..., d) (NumPy)."""
        p = self.parameters()
        d = np.sqrt(np.maximum(self.core_distance_sq(p, np.asarray(q, dtype=float), np), 0.0))
        return d - p["radius"] - np.asarray(agent_radius, dtype=float)

    def centre(self) -> np.ndarray:
        """Its reference point where it has one, else its bounding circle's centre."""
        ref = self.reference_point(self.parameters())
        return np.asarray(self.bounding_circle()[0] if ref is None else ref, dtype=float)

    def contains(self, q: Any, agent_radius: Any = 0.0) -> np.ndarray:
        """True where an agent of radius ``agent_radius`` at ``q`` is inside or on it (β ≤ 0)."""
        p = self.parameters()
        beta = (
            self.core_distance_sq(p, np.asarray(q, dtype=float), np)
            - (np.asarray(agent_radius, dtype=float) + p["radius"]) ** 2
        )
        return beta <= 0


SHAPES: Registry[type[ObstacleShape]] = Registry("obstacle shape", "dualarm.fields.shapes")


def register_shape(cls: type[ObstacleShape]) -> type[ObstacleShape]:
    """Class decorator: make ``cls`` the shape named ``cls.kind`` (``shape = "<kind>"``)."""
    if not isinstance(getattr(cls, "kind", None), str) or not cls.kind:
        raise TypeError(f"{cls.__name__}: a shape needs a class attribute kind = '<name>'")
    return SHAPES.register(cls.kind, cls)


def unregister_shape(kind: str) -> None:
    """Remove a registered shape (for tests that register a throwaway one)."""
    SHAPES.unregister(kind)


def shape_class(kind: str) -> type[ObstacleShape]:
    """The registered shape ``kind``; ValueError naming the known ones otherwise."""
    return SHAPES.get(kind)


def shape_names() -> list[str]:
    return list(SHAPES.names())


def parse_obstacle(value: Any) -> ObstacleShape:
    """An obstacle table (``shape`` absent: a circle) as its registered model."""
    if isinstance(value, ObstacleShape):
        return value
    if not isinstance(value, dict):
        raise ValueError(f"expected a table, got {value!r}")
    kind = value.get("shape", DEFAULT_SHAPE)
    try:
        if not isinstance(kind, str):
            raise ValueError(f"expected a shape name, got {kind!r}")
        cls = shape_class(kind)
    except ValueError as exc:  # reported at ``obstacles.<name>.shape``
        line: InitErrorDetails = {
            "type": "value_error",
            "loc": ("shape",),
            "input": kind,
            "ctx": {"error": exc},
        }
        raise ValidationError.from_exception_data("obstacle", [line]) from None
    return cls.model_validate(value)


def _validate_obstacle(value: Any, handler: Any) -> ObstacleShape:
    return parse_obstacle(value)


# the type of a scenario's ``obstacles`` items: dispatched on ``shape`` to the registered model
# at validation time (so shapes registered later are accepted), serialized as that model
AnyObstacle = Annotated[SerializeAsAny[ObstacleShape], WrapValidator(_validate_obstacle)]


class CircleObstacle(Protocol):
    """What the circles' fast path reads of a circle (the registered ``"circle"``,
    :class:`dualarm.fields.shapes.circle.Circle`, which this layer does not import)."""

    @property
    def name(self) -> str: ...
    @property
    def center(self) -> tuple[float, float]: ...
    @property
    def radius(self) -> float: ...


def is_circle(obstacle: ObstacleShape) -> bool:
    return obstacle.kind == DEFAULT_SHAPE


def circles_of(obstacles: list[ObstacleShape]) -> list[CircleObstacle]:
    """The circles, in scenario order: the fast path's ``obstacle_center``/``obstacle_radius``."""
    # the kind "circle" is registered by the Circle model, which has these fields; the
    # checker cannot follow the registry from a kind name to its class
    return [cast(CircleObstacle, o) for o in obstacles if is_circle(o)]


def others_of(obstacles: list[ObstacleShape]) -> list[ObstacleShape]:
    """The other shapes in the order of their :class:`ShapeSet` (by shape name, then scenario
    order)."""
    rest = [o for o in obstacles if not is_circle(o)]
    return sorted(rest, key=lambda o: o.kind)  # stable: scenario order within a shape


def field_order(obstacles: list[ObstacleShape]) -> list[ObstacleShape]:
    """The obstacles in the order the field and its monitors list them: circles, then the
    others (:func:`others_of`). The scenario order when all are circles."""
    return [o for o in obstacles if is_circle(o)] + others_of(obstacles)


# --------------------------------------------------------------------------------------------
# The arrays: non-circle obstacles grouped by shape


@jax.tree_util.register_pytree_node_class
class ShapeSet:
    """The non-circle obstacles of a system, a JAX pytree: per shape name (static), that
    shape's :meth:`~ObstacleShape.parameters` stacked on a leading obstacle axis."""

    def __init__(self, groups: dict[str, dict[str, Any]]):
        self.groups = dict(sorted(groups.items()))

    def tree_flatten(self):
        kinds = tuple(self.groups)
        return tuple(self.groups[k] for k in kinds), kinds

    @classmethod
    def tree_unflatten(cls, kinds, children):
        return cls(dict(zip(kinds, children, strict=True)))

    @classmethod
    def of(cls, obstacles: list[ObstacleShape], *, circles: bool = False) -> ShapeSet | None:
        """The set of the non-circle ``obstacles`` (with ``circles``, of all of them: where
        no closed form is kept, as for fingertips); None when there are none."""
        rest = sorted(obstacles, key=lambda o: o.kind) if circles else others_of(obstacles)
        if not rest:
            return None
        groups: dict[str, dict[str, np.ndarray]] = {}
        for kind in sorted({o.kind for o in rest}):
            params = [o.parameters() for o in rest if o.kind == kind]
            groups[kind] = {k: np.stack([p[k] for p in params]) for k in params[0]}
        return cls(groups)

    def __len__(self) -> int:
        return sum(int(np.shape(g["radius"])[-1]) for g in self.groups.values())


def shape_factors(shapes: ShapeSet, q: jax.Array, agent_radius: jax.Array) -> jax.Array:
    """β of (3.4) of one agent at ``q`` (d,) to every obstacle of ``shapes``, (M',)."""
    out = []
    for kind, p in shapes.groups.items():
        cls = shape_class(kind)
        d_sq = jax.vmap(lambda one, cls=cls: cls.core_distance_sq(one, q, jnp))(p)
        out.append(d_sq - (agent_radius + p["radius"]) ** 2)
    return jnp.concatenate(out)


def moved_shapes(shapes: ShapeSet, R: Array, t: Array) -> ShapeSet:
    """The same obstacles described in a frame where each point ``q`` is ``R q + t`` (R a
    rotation, (d, d)): their points moved, their directions turned, the rest kept."""
    groups = {}
    for kind, p in shapes.groups.items():
        cls = shape_class(kind)
        moved = dict(p)
        for key in cls.points:
            moved[key] = p[key] @ R.T + t
        for key in cls.directions:
            moved[key] = p[key] @ R.T
        groups[kind] = moved
    return ShapeSet(groups)


def grown_shapes(shapes: ShapeSet, by: float) -> ShapeSet:
    """Every obstacle of ``shapes`` grown by ``by`` (its Minkowski sum with a ball)."""
    return ShapeSet({k: {**p, "radius": p["radius"] + by} for k, p in shapes.groups.items()})


def translated(obstacle: ObstacleShape, delta: Any) -> ObstacleShape:
    """The obstacle moved by ``delta`` (its points shifted)."""
    d = np.asarray(delta, dtype=float)
    update = {k: tuple(float(v) for v in np.asarray(getattr(obstacle, k)) + d)
              for k in obstacle.points}  # fmt: skip
    return obstacle.model_copy(update=update)


def shape_radii(shapes: ShapeSet) -> jax.Array:
    """The growth radius r of every obstacle of ``shapes``, (M',)."""
    return jnp.concatenate([p["radius"] for p in shapes.groups.values()])


def sensed_factors(beta: jax.Array, clearance_sum: jax.Array, sensing_radius) -> jax.Array:
    """β itself, or with a sensing radius R the clipped factor ``ρ c(β/ρ)``,
    ``ρ = R (R + 2s)`` of :mod:`dualarm.fields.neighbours` (s = r_i + r)."""
    if sensing_radius is None:
        return beta
    return clipped_factor(beta, pair_rho(sensing_radius, clearance_sum))


def shape_log_term(
    shapes: ShapeSet, q: jax.Array, agent_radius: jax.Array, sensing_radius=None
) -> jax.Array:
    """``Σ_m log β_m`` over the obstacles of ``shapes`` for one agent at ``q``: their part
    of ``log G_i`` (3.4); NaN/−inf inside one."""
    beta = shape_factors(shapes, q, agent_radius)
    s = agent_radius + shape_radii(shapes)
    return jnp.sum(jnp.log(sensed_factors(beta, s, sensing_radius)))


def shape_log_and_grad(
    shapes: ShapeSet, Q: Array, agent_radius: Array, sensing_radius=None
) -> tuple[jax.Array, jax.Array]:
    """:func:`shape_log_term` and its gradient in q (by :func:`jax.grad`) for every agent:
    (N,) and (N, d)."""
    term = jax.value_and_grad(shape_log_term, argnums=1)
    return jax.vmap(lambda q, r: term(shapes, q, r, sensing_radius))(Q, agent_radius)


def shape_clearances(shapes: ShapeSet, Q: Array, agent_radius: Array) -> jax.Array:
    """Signed clearance ``d(q_i, K_m) − r_m − r_i`` of every agent to every obstacle of
    ``shapes``, (N, M'): positive outside, ≤ 0 touching or inside."""

    def one(q, r):
        beta_core = shape_factors(shapes, q, jnp.zeros_like(r)) + shape_radii(shapes) ** 2
        return jnp.sqrt(jnp.maximum(beta_core, 0.0)) - shape_radii(shapes) - r

    return jax.vmap(one)(Q, agent_radius)


# --------------------------------------------------------------------------------------------
# Geometry for validation: overlap of two obstacles


def overlap_depth(a: ObstacleShape, b: ObstacleShape, samples: int = 256) -> float:
    """How deep ``a`` and ``b`` overlap (m; ≤ 0: apart). Exact when either is a circle
    (``b``'s clearance at the circle's centre); between two other shapes, the deepest
    boundary sample of one inside the other (to the outline's resolution)."""
    for one, other in ((a, b), (b, a)):
        if is_circle(one):
            centre, radius = one.bounding_circle()
            return float(-other.clearance(centre, radius))
    (ca, ra), (cb, rb) = a.bounding_circle(), b.bounding_circle()
    if math.dist(ca, cb) > ra + rb:
        return -1.0
    return max(
        float(np.max(-other.clearance(evenly_spaced(one.outline(), samples))))
        for one, other in ((a, b), (b, a))
    )


def evenly_spaced(polygon: np.ndarray, n: int) -> np.ndarray:
    """``n`` points evenly spaced by arc length along a closed polygon (its straight sides
    sampled too, not only its vertices)."""
    step = np.linalg.norm(np.diff(polygon, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(step)])
    at = np.linspace(0.0, arc[-1], n, endpoint=False)
    return np.stack([np.interp(at, arc, polygon[:, k]) for k in range(polygon.shape[1])], 1)
