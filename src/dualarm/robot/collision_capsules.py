"""Link capsules fitted from a robot model's own collision geometry, and the link pairs of two
arms that can touch at all.

The safety filter and the agents' field see an arm as capsules (a segment and a radius per
link). For a robot read from its model (:mod:`dualarm.robot.model_chains`) they come from the
collision geoms MuJoCo compiled for each body (``contype`` or ``conaffinity`` set: URDF
``<collision>`` elements, an MJCF's collision class): every geom is reduced to *balls* whose
convex hull contains it — a mesh's vertices, a box's corners, a sphere's or capsule's centres
with their radius, a cylinder's rims as circumscribed polygons — and the capsule is fitted to
contain every ball: of least volume over six axes (the balls' principal directions and the
body frame's axes) and radii between the tightest and three times it, its segment the shortest
that then holds every ball. A capsule is convex, so containing the hull's balls is containing
the geom: the fit is conservative by construction (``tests/test_collision_capsules.py`` checks
it on the published Panda, UR5 and Baxter models, vertex by vertex).

Pairs that cannot touch: links of two arms whose reach balls (about each arm's first moving
body, radius a bound on how far the link's capsule can be from it over every configuration,
from the fixed offsets along the chain) do not overlap; links of one arm are not paired here
(self-collision is not checked by the loop).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dualarm.robot.model_chains import ModelChain

RIM_SIDES = 16  # a cylinder's rim as a circumscribed 16-gon
RADIUS_CANDIDATES = 64  # radii tried between the tightest and three times it
STATIC_TYPES = (0, 1)  # plane, height field: the world, not a link


@dataclass(frozen=True)
class LinkCapsule:
    """A capsule in the frame of ``body``: the segment from ``a`` to ``b`` (3,), ``radius``."""

    body: str
    a: np.ndarray
    b: np.ndarray
    radius: float

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.b - self.a))

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance of ``points`` (M, 3, the body's frame) from the capsule's surface."""
        return segment_distance(np.asarray(points, float), self.a, self.b) - self.radius


def segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of every point (M, 3) from the segment ``a``–``b``."""
    ab = b - a
    span = float(ab @ ab)
    t = np.zeros(len(points)) if span == 0.0 else np.clip((points - a) @ ab / span, 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=1)


def _rotation(quat: np.ndarray) -> np.ndarray:
    w, x, y, z = np.asarray(quat, float) / np.linalg.norm(quat)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip


def geom_balls(model, geom: int) -> tuple[np.ndarray, np.ndarray]:
    """``(centres (M, 3) in the geom's frame, radii (M,))``: balls whose convex hull contains
    the geom."""
    import mujoco

    kind, size = int(model.geom_type[geom]), np.asarray(model.geom_size[geom], float)
    T = mujoco.mjtGeom
    if kind == int(T.mjGEOM_SPHERE):
        return np.zeros((1, 3)), np.array([size[0]])
    if kind == int(T.mjGEOM_ELLIPSOID):
        return np.zeros((1, 3)), np.array([size.max()])
    if kind == int(T.mjGEOM_CAPSULE):
        ends = np.array([[0.0, 0.0, -size[1]], [0.0, 0.0, size[1]]])
        return ends, np.full(2, size[0])
    if kind == int(T.mjGEOM_CYLINDER):
        angle = 2 * np.pi * np.arange(RIM_SIDES) / RIM_SIDES
        rim = size[0] / np.cos(np.pi / RIM_SIDES)  # circumscribed: the polygon holds the circle
        ring = np.stack([rim * np.cos(angle), rim * np.sin(angle)], axis=1)
        pts = np.concatenate([np.c_[ring, np.full(RIM_SIDES, z)] for z in (-size[1], size[1])])
        return pts, np.zeros(len(pts))
    if kind == int(T.mjGEOM_BOX):
        corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
        return corners * size, np.zeros(8)
    if kind == int(T.mjGEOM_MESH):
        mesh = int(model.geom_dataid[geom])
        start, count = int(model.mesh_vertadr[mesh]), int(model.mesh_vertnum[mesh])
        pts = np.asarray(model.mesh_vert[start : start + count], float)
        return pts, np.zeros(len(pts))
    raise ValueError(f"geom {geom} is of type {kind}, not a link's shape")


def body_balls(model, body: int) -> tuple[np.ndarray, np.ndarray]:
    """Every collision geom of ``body`` as balls in the body's frame (empty when it has none)."""
    centres, radii = [np.zeros((0, 3))], [np.zeros(0)]
    for g in range(int(model.geom_bodyid.shape[0])):
        if int(model.geom_bodyid[g]) != body or int(model.geom_type[g]) in STATIC_TYPES:
            continue
        if not (int(model.geom_contype[g]) or int(model.geom_conaffinity[g])):
            continue  # visual only
        pts, rho = geom_balls(model, g)
        R = _rotation(model.geom_quat[g])
        centres.append(pts @ R.T + np.asarray(model.geom_pos[g], float))
        radii.append(rho)
    return np.concatenate(centres), np.concatenate(radii)


def _along(centres, radii, mean, axis):
    """The least-volume capsule along ``axis``: ``(volume, a, b, r)``, its axis through the
    middle of the balls' extent across it."""
    helper = np.eye(3)[int(np.argmin(np.abs(axis)))]
    e1 = np.cross(axis, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    for e in (e1, e2):
        side = (centres - mean) @ e
        mean = mean + 0.5 * (float(np.min(side - radii)) + float(np.max(side + radii))) * e
    spread = centres - mean
    t = spread @ axis
    d = np.linalg.norm(spread - t[:, None] * axis, axis=1)
    tightest = float(np.max(d + radii))
    best = None
    for r in np.linspace(tightest, 3 * tightest, RADIUS_CANDIDATES) if tightest > 0 else [0.0]:
        reach = np.sqrt(np.maximum((r - radii) ** 2 - d**2, 0.0))
        hi, lo = float(np.max(t - reach)), float(np.min(t + reach))
        if hi < lo:  # one ball about the axis holds every ball: a sphere
            centre = mean + 0.5 * (lo + hi) * axis
            r = float(np.max(np.linalg.norm(centres - centre, axis=1) + radii))
            candidate = (4.0 / 3.0 * np.pi * r**3, centre, centre.copy(), r)
        else:
            volume = np.pi * r * r * (hi - lo) + 4.0 / 3.0 * np.pi * r**3
            candidate = (volume, mean + lo * axis, mean + hi * axis, float(r))
        if best is None or candidate[0] < best[0]:
            best = candidate
    return best


def enclosing_capsule(centres: np.ndarray, radii: np.ndarray | None = None):
    """``(a, b, r)``: a capsule that contains every ball (centre, radius): of least volume
    among ``RADIUS_CANDIDATES`` radii along each of the balls' principal axes and the frame's
    own axes (a mesh's vertices are not spread evenly, so its principal axis need not be the
    link's)."""
    centres = np.asarray(centres, float)
    radii = np.zeros(len(centres)) if radii is None else np.asarray(radii, float)
    if len(centres) == 0:
        raise ValueError("no collision geometry to fit a capsule to")
    mean = centres.mean(axis=0)
    spread = centres - mean
    axes = [np.eye(3)]
    if len(centres) > 1 and np.abs(spread).max() > 0:
        axes.append(np.linalg.svd(spread, full_matrices=False)[2])
    fits = [_along(centres, radii, mean, axis) for rows in axes for axis in rows]
    _, a, b, r = min(fits, key=lambda fit: fit[0])
    return a, b, r


def rigid_attachments(model, chain: ModelChain) -> list[list[int]]:
    """Per body on ``chain``'s path, the ids of the bodies that move with it: itself and the
    descendants off the path that hang from it without a joint (Baxter's elbow covers, UR5's
    ``ee_link``); a descendant with a joint of its own (a gripper's finger) is not among them."""
    names = [model.body(i).name for i in range(model.nbody)]
    path = [names.index(b) for b in chain.bodies]
    owner = {b: b for b in path}
    for b in range(1, model.nbody):  # parents come before their children
        parent = int(model.body_parentid[b])
        if b not in owner and parent in owner and int(model.body_jntnum[b]) == 0:
            owner[b] = owner[parent]
    return [[b for b, o in owner.items() if o == body] for body in path]


def bodies_balls(model, bodies: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """The collision geoms of ``bodies`` as balls (:func:`body_balls`) in the frame of the
    first, the others placed by their poses at the model's reference configuration."""
    import mujoco

    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    R0, p0 = data.xmat[bodies[0]].reshape(3, 3), data.xpos[bodies[0]]
    centres, radii = [], []
    for b in bodies:
        c, r = body_balls(model, b)
        world = c @ data.xmat[b].reshape(3, 3).T + data.xpos[b]
        centres.append((world - p0) @ R0)
        radii.append(r)
    return np.concatenate(centres), np.concatenate(radii)


def chain_capsules(model, chain: ModelChain, attached: bool = False) -> list[LinkCapsule | None]:
    """One capsule per body on ``chain``'s path (None for a body without collision geometry),
    in that body's frame: the order of :meth:`ModelChain.frames` without base and tool. With
    ``attached``, each holds the geoms of the bodies rigidly attached to it too
    (:func:`rigid_attachments`)."""
    names = [model.body(i).name for i in range(model.nbody)]
    groups = rigid_attachments(model, chain) if attached else None
    out: list[LinkCapsule | None] = []
    for k, body in enumerate(chain.bodies):
        if groups is None:
            centres, radii = body_balls(model, names.index(body))
        else:
            centres, radii = bodies_balls(model, groups[k])
        if len(centres) == 0:
            out.append(None)
            continue
        a, b, r = enclosing_capsule(centres, radii)
        out.append(LinkCapsule(body, a, b, r))
    return out


def _first_moving(chain: ModelChain) -> int:
    return next((k for k, m in enumerate(chain.moves) if m >= 0), 0)


def reach_centre(chain: ModelChain) -> np.ndarray:
    """The world position of the first moving body's frame before its joint moves it (fixed
    for every configuration): the centre of :func:`reach_radii`."""
    return np.asarray(chain.frames(np.zeros(chain.n)))[_first_moving(chain) + 1][:3, 3]


def reach_radii(chain: ModelChain, capsules: list[LinkCapsule | None]) -> np.ndarray:
    """Per body on the path, a bound on how far its capsule can be from :func:`reach_centre`
    over every configuration: the fixed offsets along the chain add up, a hinge whose axis
    passes at p from its body's origin moves that origin by at most 2‖p‖, a slide by its
    range; bodies before the first joint do not move and get their exact distance."""
    first = _first_moving(chain)
    frames = np.asarray(chain.frames(np.zeros(chain.n)))
    centre = frames[first + 1][:3, 3]
    out, along = [], 0.0
    for k, cap in enumerate(capsules):
        extent = 0.0 if cap is None else max(np.linalg.norm(cap.a), np.linalg.norm(cap.b))
        radius = 0.0 if cap is None else cap.radius
        if k < first:
            points = [] if cap is None else [cap.a, cap.b]
            T = frames[k + 1]
            far = max((np.linalg.norm(T[:3, :3] @ x + T[:3, 3] - centre) for x in points),
                      default=0.0)  # fmt: skip
            out.append(far + radius)
            continue
        if k > first:
            along += float(np.linalg.norm(np.asarray(chain.fixed[k])[:3, 3]))
        m = chain.moves[k]
        if m >= 0:
            joint = chain.joints[m]
            if joint.kind == "slide":
                along += max(abs(joint.lower), abs(joint.upper))
            else:
                along += 2.0 * float(np.linalg.norm(joint.point))
        out.append(along + extent + radius)
    return np.array(out)


def pairs_that_can_touch(
    model_a, chain_a: ModelChain, model_b, chain_b: ModelChain
) -> list[tuple[int, int]]:
    """``(i, j)``: body i of ``chain_a`` and body j of ``chain_b`` (indices into
    :func:`chain_capsules`), both with a capsule, whose reach balls overlap."""
    caps_a, caps_b = chain_capsules(model_a, chain_a), chain_capsules(model_b, chain_b)
    ra, rb = reach_radii(chain_a, caps_a), reach_radii(chain_b, caps_b)
    gap = float(np.linalg.norm(reach_centre(chain_a) - reach_centre(chain_b)))
    return [
        (i, j)
        for i, ca in enumerate(caps_a)
        for j, cb in enumerate(caps_b)
        if ca is not None and cb is not None and ra[i] + rb[j] >= gap
    ]


__all__ = ["LinkCapsule", "bodies_balls", "body_balls", "chain_capsules", "enclosing_capsule",
           "geom_balls", "pairs_that_can_touch", "rigid_attachments", "reach_centre", "reach_radii",
           "segment_distance"]  # fmt: skip
