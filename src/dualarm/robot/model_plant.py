"""The closed loop's MuJoCo model of a published robot (:class:`~dualarm.robot.published.
PublishedModel`), built with MuJoCo's ``MjSpec``: the scene of :func:`~dualarm.robot.loop_mjcf.
build_loop_mjcf` (floor, pedestal, object; no arms) with the robot's model file attached —
once for a dual-arm model, once per arm (each copy under its prefix) for one arm's model — at
its placement in the loop's world.

What the loop needs of it, and what changes in the model:

* its kinematics, inertias, joint ranges and collision geometry (meshes as MuJoCo loads them,
  ``package://`` paths resolved as :mod:`dualarm.robot.model_chains` does) are the model's;
* the chains' joints are renamed ``{side}_j{i}`` and get the loop's joint controller, one
  force-limited impedance actuator ``{side}_a{i}`` each (as :mod:`~dualarm.robot.loop_mjcf`'s),
  with the model's damping and armature replaced by the controller's; the robot's own weight is
  compensated (``gravcomp``);
* bodies that move on joints of no chain (a gripper's fingers, a head) are left out, with what
  hangs from them: the loop's fingertips (three slides each in the tool frame at the TCP, as
  the Panda pair's) replace a gripper's fingers;
* contact classes as the loop expects: the collision geoms of each chain's bodies and of the
  bodies rigidly attached to them are that arm's (they touch the object, the pedestal and the
  other arm); the robot's other geoms (torso, pedestal) are drawn but do not collide
  (self-collision is not modelled, as for the DH pairs).
"""

from __future__ import annotations

import numpy as np

from dualarm.robot.collision_capsules import rigid_attachments
from dualarm.robot.loop_mjcf import (
    ARM_BITS,
    FINGER_FORCE,
    FINGER_KP,
    FINGER_KV,
    FINGER_Z_KP,
    FRICTION,
    TIP_RADIUS,
    build_loop_mjcf,
)
from dualarm.robot.model_chains import (
    ModelChain,
    compile_model,
    drop_undecodable_meshes,
    resolve_package_uri,
)
from dualarm.robot.models import ArmPair
from dualarm.robot.published import Mount, PublishedModel

COLOURS = {"right": (0.85, 0.2, 0.2, 1.0), "left": (0.2, 0.6, 0.2, 1.0)}


def _quat(R: np.ndarray) -> np.ndarray:
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, float).ravel())
    return q


def robot_spec(file: str):
    """The model file as an ``MjSpec``: static bodies kept, package URIs resolved, meshes
    MuJoCo cannot decode left out (as :func:`~dualarm.robot.model_chains.compile_model`)."""
    from pathlib import Path

    import mujoco

    spec = mujoco.MjSpec.from_file(file)
    spec.compiler.fusestatic = False
    for mesh in spec.meshes:
        mesh.file = resolve_package_uri(mesh.file, Path(file))
    drop_undecodable_meshes(spec)
    return spec


def arm_bodies(file: str, chains: list[ModelChain]) -> list[set[str]]:
    """Per chain, the names of the bodies whose collision geoms are that arm's: its path's
    bodies and those rigidly attached to them."""
    model, _ = compile_model(file)
    out = []
    for chain in chains:
        groups = rigid_attachments(model, chain)
        out.append({model.body(b).name for group in groups for b in group})
    return out


def prune(spec, keep_joints: set[str]) -> None:
    """Leave out every body that moves on a joint not in ``keep_joints``, with its subtree."""
    doomed = [j.parent for j in spec.joints if j.name not in keep_joints]
    for body in doomed:
        spec.delete(body)


def add_fingertips(mujoco, hand, names: list[str]) -> None:
    """The loop's fingertips in the hand (TCP) body: slides along the approach axis (tool z),
    the finger axis (tool y) and up (tool −x), a tip sphere and a drawn rod each (the Panda
    pair's, :func:`~dualarm.robot.loop_mjcf.build_loop_mjcf`)."""
    slide = mujoco.mjtJoint.mjJNT_SLIDE
    limited = mujoco.mjtLimited.mjLIMITED_TRUE
    for f in names:
        body = hand.add_body(name=f, gravcomp=1.0)
        for suffix, axis, lo, damping in (("x", (0, 0, 1), -0.1, 1.0), ("y", (0, 1, 0), -0.1, 1.0),
                                          ("z", (-1, 0, 0), -0.01, 2.0)):  # fmt: skip
            body.add_joint(name=f"{f}_{suffix}", type=slide, axis=axis, range=[lo, 0.1],
                           limited=limited, damping=damping)  # fmt: skip
        body.add_geom(
            name=f"{f}_tip", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[TIP_RADIUS, 0, 0],
            rgba=[0.9, 0.6, 0.1, 1.0], mass=0.02, friction=[FRICTION, 0.01, 0.001], condim=4,
            contype=2, conaffinity=0,
        )  # fmt: skip
        body.add_geom(
            type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[0, 0, 0, -0.04, 0, 0],
            size=[0.003, 0, 0], rgba=[0.6, 0.6, 0.6, 1.0], contype=0, conaffinity=0, mass=0.001,
        )  # fmt: skip


def prepare_copy(mujoco, pub: PublishedModel, file: str, mounts: list[Mount], chains, fingers):
    """One copy of the model, edited for the loop (module doc)."""
    spec = robot_spec(file)
    prune(spec, {j.name for c in chains for j in c.joints})
    owners = arm_bodies(file, chains)
    for body in spec.bodies:
        body.gravcomp = 1.0
    for geom in spec.geoms:
        side = next((m.side for m, names in zip(mounts, owners, strict=True)
                     if geom.parent.name in names), None)  # fmt: skip
        colliding = geom.contype or geom.conaffinity
        if side is None or not colliding:
            geom.contype = geom.conaffinity = 0
            continue
        other = "left" if side == "right" else "right"
        geom.contype, geom.conaffinity = ARM_BITS[side], ARM_BITS[other]
        geom.rgba = COLOURS[side]
    for m, chain in zip(mounts, chains, strict=True):
        for i, joint in enumerate(chain.joints):
            j = spec.joint(joint.name)
            j.name = f"{m.side}_j{i + 1}"
            j.damping[0] = pub.joint_damping  # one entry per degree of freedom: a hinge's
            j.armature = pub.armature
            j.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        site = spec.site(m.tool) if spec.site(m.tool) is not None else None
        last = site.parent if site is not None else spec.body(m.tool)
        offset = chain.tool_offset  # the TCP in the last body
        hand = last.add_body(name=f"{m.side}_hand", pos=offset[:3, 3], quat=_quat(offset[:3, :3]))
        hand.add_site(name=f"{m.side}_tcp", size=[0.006, 0, 0], rgba=[1, 1, 0, 1])
        add_fingertips(mujoco, hand, fingers.get(m.side, []))
    return spec


def add_actuators(mujoco, spec, pair: ArmPair, pub: PublishedModel, fingers) -> None:
    """The arms' joint controllers and the fingertips' servos, in the DH pairs' order."""
    joint = mujoco.mjtTrn.mjTRN_JOINT
    affine, fixed = mujoco.mjtBias.mjBIAS_AFFINE, mujoco.mjtGain.mjGAIN_FIXED
    limited = mujoco.mjtLimited.mjLIMITED_TRUE

    def prm(*values: float) -> list[float]:
        return [*values] + [0.0] * (10 - len(values))

    def impedance(name: str, target: str, kp: float, kv: float, force: float) -> None:
        spec.add_actuator(
            name=name, target=target, trntype=joint, gaintype=fixed, gainprm=prm(kp),
            biastype=affine, biasprm=prm(0.0, -kp, -kv), forcelimited=limited,
            forcerange=[-force, force],
        )  # fmt: skip

    for side, chain in pair.arms.items():
        for i in range(chain.n):
            impedance(f"{side}_a{i + 1}", f"{side}_j{i + 1}", pub.kp[i], pub.kv[i], pub.torque[i])
        for f in fingers.get(side, []):
            for ax in "xy":
                impedance(f"{f}_a{ax}", f"{f}_{ax}", FINGER_KP, FINGER_KV, FINGER_FORCE)
            impedance(f"{f}_az", f"{f}_z", FINGER_Z_KP, 20.0, 20.0)


def published_plant_spec(pair: ArmPair, fingers: dict[str, list[str]], ob, timestep: float):
    """The ``MjSpec`` of the loop's plant for ``pair`` (its ``published`` model), fingertips
    ``fingers`` (side → names), the object ``ob``; MuJoCo steps ``timestep`` seconds."""
    import mujoco

    from dualarm.robot.model_robots import model_file

    pub = pair.published
    if pub is None:
        raise ValueError(f"the {pair.name} pair has no published model")
    file = model_file(pub.file, pair.name)
    scene = mujoco.MjSpec.from_string(build_loop_mjcf(pair, {}, ob, timestep, arms=False))
    for prefix, placement, mounts in pub.copies():
        chains = [pair.arms[m.side] for m in mounts]
        copy = prepare_copy(mujoco, pub, file, mounts, chains, fingers)
        frame = scene.worldbody.add_frame(pos=placement[:3, 3], quat=_quat(placement[:3, :3]))
        scene.attach(copy, prefix=prefix, frame=frame)
    for prefix, _, mounts in pub.copies():  # the attached names carry the copy's prefix
        for m in mounts:
            for i in range(pair.arms[m.side].n):
                scene.joint(f"{prefix}{m.side}_j{i + 1}").name = f"{m.side}_j{i + 1}"
            scene.body(f"{prefix}{m.side}_hand").name = f"{m.side}_hand"
            scene.site(f"{prefix}{m.side}_tcp").name = f"{m.side}_tcp"
            for f in fingers.get(m.side, []):
                scene.body(f"{prefix}{f}").name = f
                for suffix in "xyz":
                    scene.joint(f"{prefix}{f}_{suffix}").name = f"{f}_{suffix}"
                scene.geom(f"{prefix}{f}_tip").name = f"{f}_tip"
    add_actuators(mujoco, scene, pair, pub, fingers)
    return scene


def published_plant(pair: ArmPair, fingers: dict[str, list[str]], ob, timestep: float):
    """The compiled ``MjModel`` of :func:`published_plant_spec`."""
    return published_plant_spec(pair, fingers, ob, timestep).compile()


__all__ = ["published_plant", "published_plant_spec", "robot_spec"]
