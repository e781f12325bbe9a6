"""Serial chains read from a robot's own model — a URDF or an MJCF file — through MuJoCo's
compiler (``mujoco.MjSpec``), with forward kinematics and the geometric Jacobian in JAX.

MuJoCo compiles both formats into one kinematic tree: every body has a fixed pose in its
parent (``body_pos``, ``body_quat``) and at most the joints it moves on (``jnt_pos``,
``jnt_axis`` in the body's frame). The chain from a base body to a tool frame (a body or a site)
is that path: ``T(q) = Π_b F_b · J_b(q_b)`` with ``F_b`` the body's fixed pose and ``J_b`` its
hinge (a rotation about ``axis`` through ``pos``) or slide (a translation along ``axis``); a
body without a joint is fixed (URDF's fixed joints: MuJoCo keeps them as bodies when static
bodies are not fused, as here). Ball and free joints on the path are refused.

URDF's ``package://NAME/…`` mesh paths are resolved to the ancestor folder of the file named
NAME (the ROS convention; ``example-robot-data`` ships its models that way); the joints'
velocity limits, which MuJoCo does not keep, are read from the URDF's ``<limit velocity>``.

Checked against MuJoCo's own ``mj_kinematics`` / ``mj_jacBody`` / ``mj_jacSite`` and, for the
Panda, against Franka's published DH table (:func:`dualarm.robot.models.panda_arm`): the tests.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from dualarm.config import computes_in_float64
from dualarm.errors import ScenarioError
from dualarm.robot.chains import FrameCapsule, JointRanges

HINGE, SLIDE = "hinge", "slide"
DEFAULT_VELOCITY = 2.0  # rad/s (or m/s) where the model gives no velocity limit (an MJCF)


@dataclass(frozen=True)
class ModelJoint:
    """One moving joint of the chain: its name in the model, kind, axis and point (in its body's
    frame), position limits (rad or m; ±inf where the model sets none) and velocity limit (None
    where the model gives none: MJCF has no such attribute)."""

    name: str
    kind: str
    axis: tuple[float, float, float]
    point: tuple[float, float, float]
    lower: float
    upper: float
    velocity: float | None


@dataclass(frozen=True, eq=False)  # hashed by identity, as Chain: compiled code per chain
class ModelChain(JointRanges):
    """The path from ``base_body`` to ``tool`` of a compiled model: per body on it, its fixed
    pose in its parent (``fixed[k]``, 4×4) and the index of its joint in ``joints`` (−1: none).
    ``base`` is the world pose of ``base_body`` at the model's reference configuration (a
    chain's base does not move)."""

    name: str
    source: str
    base_body: str
    tool: str
    base: np.ndarray
    fixed: tuple[np.ndarray, ...]
    moves: tuple[int, ...]
    joints: tuple[ModelJoint, ...]
    tool_offset: np.ndarray  # the tool site's pose in the last body (identity for a body)
    bodies: tuple[str, ...] = ()  # the bodies on the path, in the order of ``fixed``
    # the collision model's capsules (frames: 1 … the bodies on the path, −1 the tool), fitted
    # to the model's collision geoms (dualarm.robot.model_robots); empty: none
    capsules: tuple[FrameCapsule, ...] = ()
    link_radius: float = 0.05  # m: a link's radius where one number is drawn or needed

    @property
    def velocity(self) -> np.ndarray:
        """Joint velocity limits: the model's (a URDF's ``<limit velocity>``), else
        :data:`DEFAULT_VELOCITY`."""
        return np.array([DEFAULT_VELOCITY if j.velocity is None else j.velocity
                         for j in self.joints])  # fmt: skip

    def geometry_key(self) -> tuple:
        """What its kinematics depend on (compiled code is shared by equal geometries)."""
        fixed = tuple(np.asarray(F).tobytes() for F in self.fixed)
        return (self.source, self.moves, self.joints, fixed, self.base.tobytes(),
                self.tool_offset.tobytes())  # fmt: skip

    @computes_in_float64
    def frames(self, q: jax.Array | np.ndarray) -> jnp.ndarray:
        """World poses (bodies + 2, 4, 4): the base, every body on the path, the tool."""
        q = jnp.asarray(q, dtype=float)
        T = jnp.asarray(self.base)
        out = [T]
        for F, k in zip(self.fixed, self.moves, strict=True):
            T = T @ jnp.asarray(F)
            if k >= 0:
                T = T @ joint_motion(self.joints[k], q[k])
            out.append(T)
        out.append(T @ jnp.asarray(self.tool_offset))
        return jnp.stack(out)


def joint_motion(joint: ModelJoint, value: jax.Array) -> jnp.ndarray:
    """The 4×4 motion of ``joint`` at ``value``: a rotation about its axis through its point
    (Rodrigues) or a translation along its axis."""
    axis = np.asarray(joint.axis, float)
    axis = axis / np.linalg.norm(axis)
    if joint.kind == SLIDE:
        T = jnp.eye(4)
        return T.at[:3, 3].set(jnp.asarray(axis) * value)
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    R = jnp.eye(3) + jnp.sin(value) * K + (1.0 - jnp.cos(value)) * (K @ K)
    p = np.asarray(joint.point, float)
    T = jnp.eye(4).at[:3, :3].set(R)
    return T.at[:3, 3].set(p - R @ p)


def _pose(pos: np.ndarray, quat: np.ndarray) -> np.ndarray:
    import mujoco

    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(quat, float))
    T = np.eye(4)
    T[:3, :3] = R.reshape(3, 3)
    T[:3, 3] = pos
    return T


def resolve_package_uri(uri: str, model_file: Path) -> str:
    """``package://NAME/rest`` → the file ``rest`` under the nearest ancestor folder of
    ``model_file`` named NAME; any other path is returned as it is."""
    if not uri.startswith("package:"):
        return uri
    rest = uri.split(":", 1)[1].lstrip("/")
    package, _, tail = rest.partition("/")
    for folder in model_file.resolve().parents:
        if folder.name == package:
            return str(folder / tail)
    raise ScenarioError(
        "robot.model", f"{model_file}: mesh {uri!r} names package {package!r}, which is no folder "
        "above the file; keep the model inside its package"
    )  # fmt: skip


MESH_FORMATS = (".stl", ".obj", ".msh")  # what MuJoCo decodes (Collada, .dae, it does not)


def drop_undecodable_meshes(spec) -> list[str]:
    """Remove the meshes MuJoCo cannot decode (Baxter's and Kinova's Collada collision meshes)
    and the geoms that use them: kinematics does not need them; their names are returned."""
    dropped = [m.name for m in spec.meshes if Path(m.file).suffix.lower() not in MESH_FORMATS]
    for geom in list(spec.geoms):
        if geom.meshname in dropped:
            spec.delete(geom)
    for mesh in list(spec.meshes):
        if mesh.name in dropped:
            spec.delete(mesh)
    return dropped


def compile_model(path: str | Path):
    """``(MjModel, the file)``: a URDF or MJCF file compiled by MuJoCo with static bodies kept
    (a URDF's fixed tool frames stay frames), package URIs resolved and meshes it cannot decode
    left out (:func:`drop_undecodable_meshes`)."""
    import mujoco

    file = Path(path)
    if not file.is_file():
        raise ScenarioError("robot.model", f"{file}: no such file; give a URDF or MJCF path")
    try:
        spec = mujoco.MjSpec.from_file(str(file))
        spec.compiler.fusestatic = False
        for mesh in spec.meshes:
            mesh.file = resolve_package_uri(mesh.file, file)
        drop_undecodable_meshes(spec)
        model = spec.compile()
    except ValueError as exc:  # MuJoCo's parse and compile errors
        raise ScenarioError("robot.model", f"{file}: {' '.join(str(exc).split())}") from None
    return model, file


def urdf_limits(file: str | Path, attribute: str) -> dict[str, float]:
    """Joint name → the ``<limit>`` ``attribute`` (``velocity``, ``effort``) of a URDF file's
    joints, which MuJoCo does not keep (empty for an MJCF file)."""
    file = Path(file)
    if file.suffix.lower() != ".urdf":
        return {}
    out = {}
    for joint in ET.parse(file).getroot().iter("joint"):
        limit = joint.find("limit")
        if limit is not None and limit.get(attribute) is not None:
            out[joint.get("name", "")] = float(limit.get(attribute, "nan"))
    return out


def example_robot_data(relative: str = "") -> Path | None:
    """The robots folder of the installed ``example-robot-data`` wheel (published URDFs of
    Panda, UR5, SO-101, Baxter, Kinova …, extra ``models``), or a file below it; None when
    the wheel is not installed. cmeel wheels install under ``site-packages/cmeel.prefix``."""
    import site
    import sysconfig

    for folder in {sysconfig.get_paths()["purelib"], *site.getsitepackages()}:
        robots = Path(folder) / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
        if robots.is_dir():
            return robots / relative if relative else robots
    return None


def model_chain(path: str | Path, base_body: str, tool: str, name: str | None = None) -> ModelChain:
    """The chain of the model in ``path`` from the body ``base_body`` to ``tool`` (a body or a
    site), every error a :class:`ScenarioError` naming what to give instead."""
    import mujoco

    model, file = compile_model(path)
    bodies = [model.body(i).name for i in range(model.nbody)]
    if base_body not in bodies:
        raise ScenarioError("robot.base_body", f"{base_body!r} is not a body of {file.name} "
                            f"(bodies: {', '.join(bodies[1:])})")  # fmt: skip
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, tool)
    if site >= 0:
        last, offset = (
            int(model.site_bodyid[site]),
            _pose(model.site_pos[site], model.site_quat[site]),
        )
    elif tool in bodies:
        last, offset = bodies.index(tool), np.eye(4)
    else:
        raise ScenarioError("robot.tool", f"{tool!r} is neither a body nor a site of {file.name}")
    base_id = bodies.index(base_body)
    path_ids = []
    b = last
    while b != base_id:
        if b == 0:
            raise ScenarioError("robot.tool", f"{tool!r} does not hang below {base_body!r}")
        path_ids.append(b)
        b = int(model.body_parentid[b])
    path_ids.reverse()
    velocities = urdf_limits(file, "velocity")
    fixed, moves, joints = [], [], []
    for b in path_ids:
        fixed.append(_pose(model.body_pos[b], model.body_quat[b]))
        count = int(model.body_jntnum[b])
        if count == 0:
            moves.append(-1)
            continue
        j = int(model.body_jntadr[b])
        kind = {int(mujoco.mjtJoint.mjJNT_HINGE): HINGE, int(mujoco.mjtJoint.mjJNT_SLIDE): SLIDE}
        if count > 1 or int(model.jnt_type[j]) not in kind:
            raise ScenarioError(
                "robot.tool",
                f"body {bodies[b]!r} moves on a ball, free or multiple joint: a "
                "chain takes one hinge or slide per body",
            )
        limited = bool(model.jnt_limited[j])
        joint_name = model.joint(j).name
        joints.append(ModelJoint(
            name=joint_name, kind=kind[int(model.jnt_type[j])],
            axis=tuple(model.jnt_axis[j]), point=tuple(model.jnt_pos[j]),
            lower=float(model.jnt_range[j, 0]) if limited else -np.inf,
            upper=float(model.jnt_range[j, 1]) if limited else np.inf,
            velocity=velocities.get(joint_name),
        ))  # fmt: skip
        moves.append(len(joints) - 1)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    base = np.eye(4)
    base[:3, :3] = data.xmat[base_id].reshape(3, 3)
    base[:3, 3] = data.xpos[base_id]
    return ModelChain(
        name=name or f"{file.stem}:{base_body}->{tool}", source=str(file), base_body=base_body,
        tool=tool, base=base, fixed=tuple(fixed), moves=tuple(moves), joints=tuple(joints),
        tool_offset=offset, bodies=tuple(bodies[b] for b in path_ids),
    )  # fmt: skip


__all__ = ["ModelChain", "ModelJoint", "compile_model", "drop_undecodable_meshes",
           "example_robot_data", "joint_motion", "model_chain", "resolve_package_uri",
           "urdf_limits"]  # fmt: skip
