"""The closed loop's plant: MuJoCo's model of one scenario on one arm pair (:class:`LoopModel`,
with the index arrays the loop uses) and one run's state in it (:class:`Plant`: MuJoCo's data and
views into its buffers, made once, so a tick reads and writes them without gathers).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from dualarm.robot.loop_mjcf import FINGER_RAISE, build_loop_mjcf
from dualarm.robot.models import ArmPair

COLLISION = 1 << 7  # contact codes (LoopModel.contact_code): a contact that is a collision
TIP_CODES = COLLISION - 1  # bits 0–6: a fingertip of that hand on the object


@dataclass
class LoopModel:
    """The MuJoCo model of one scenario on one arm pair, with the index arrays the loop uses."""

    pair: ArmPair
    model: Any
    sides: tuple[str, ...]  # arm of each agent (agent order)
    qadr: np.ndarray  # (A, n) qpos addresses of the arm joints
    dadr: np.ndarray  # (A, n) qvel addresses
    act: np.ndarray  # (A, n) actuator ids
    f_q: np.ndarray  # (A, F, 2) finger slide qpos addresses
    f_act: np.ndarray  # (A, F, 2)
    f_z: np.ndarray  # (A, F) qpos addresses of the fingers' vertical slides
    f_az: np.ndarray  # (A, F) their actuators
    lift_act: int | None
    contact_code: np.ndarray  # (ngeom, ngeom): 1 << a a tip of hand a on the object, COLLISION
    tip_geoms: list[set[int]]  # per agent
    object_geom: int
    object_body: int
    geom_names: list[str]


def import_mujoco():
    """mujoco, with the GL backend chosen as the replay's module does (physics needs no GL)."""
    from dualarm.robot.mujoco_model import import_mujoco as imp

    return imp()


def build_model(
    pair: ArmPair, sides: tuple[str, ...], finger_names: list[list[str]], ob, timestep: float
):
    mujoco = import_mujoco()
    names = {s: [f"{s}_{f}" for f in fs] for s, fs in zip(sides, finger_names, strict=True)}
    if pair.published is not None:  # the robot's own model file, the scene attached
        from dualarm.robot.model_plant import published_plant

        model = published_plant(pair, names, ob, timestep)
    else:  # written from the DH rows
        model = mujoco.MjModel.from_xml_string(build_loop_mjcf(pair, names, ob, timestep))
    jq = lambda n: model.joint(n).qposadr[0]  # noqa: E731
    jd = lambda n: model.joint(n).dofadr[0]  # noqa: E731
    ai = lambda n: model.actuator(n).id  # noqa: E731
    n = pair.arms[sides[0]].n
    qadr = np.array([[jq(f"{s}_j{i + 1}") for i in range(n)] for s in sides])
    dadr = np.array([[jd(f"{s}_j{i + 1}") for i in range(n)] for s in sides])
    act = np.array([[ai(f"{s}_a{i + 1}") for i in range(n)] for s in sides])
    f_q = np.array([[[jq(f"{f}_x"), jq(f"{f}_y")] for f in names[s]] for s in sides])
    f_act = np.array([[[ai(f"{f}_ax"), ai(f"{f}_ay")] for f in names[s]] for s in sides])
    f_z = np.array([[jq(f"{f}_z") for f in names[s]] for s in sides])
    f_az = np.array([[ai(f"{f}_az") for f in names[s]] for s in sides])
    lift = ai("lift") if pair.kind == "planar" else None
    obj_g = model.geom("object").id
    support = {model.geom("floor").id}
    if pair.kind == "spatial":
        support.add(model.geom("pedestal").id)
    tips = [{model.geom(f"{f}_tip").id for f in names[s]} for s in sides]
    code = np.full((model.ngeom, model.ngeom), COLLISION, np.int64)
    for g in support | set().union(*tips):
        code[g, obj_g] = code[obj_g, g] = 0
    for a, hand in enumerate(tips):
        for g in hand:
            code[g, obj_g] = code[obj_g, g] = 1 << a
    geom_names = [model.geom(i).name or f"geom{i}" for i in range(model.ngeom)]
    return LoopModel(
        pair, model, sides, qadr, dadr, act, f_q, f_act, f_z, f_az, lift, code, tips,
        obj_g, model.body("object").id, geom_names,
    )  # fmt: skip


def grid_view(base: np.ndarray, index: np.ndarray) -> np.ndarray:
    """``base[index]`` as a view, read and written in place, for a 1-D ``base`` and an index
    array that is an evenly spaced grid (every arm's joints, actuators and fingers are laid out
    alike in the MJCF): a tick then reads the joints without a gather."""
    index = np.asarray(index)
    if not index.size:
        raise ValueError("no indices to view")
    start = int(index.flat[0])
    steps = [int(np.take(index, 1, axis=ax).flat[0]) - start if n > 1 else 0
             for ax, n in enumerate(index.shape)]  # fmt: skip
    grid = start + sum(
        np.arange(n).reshape([-1 if a == ax else 1 for a in range(index.ndim)]) * step
        for ax, (n, step) in enumerate(zip(index.shape, steps, strict=True))
    )
    inside = index.min() >= 0 and index.max() < base.size
    distinct = np.unique(index).size == index.size
    if base.ndim != 1 or not inside or not distinct or not np.array_equal(grid, index):
        raise ValueError(f"indices {index.tolist()} are not an evenly spaced grid")
    # steps may be negative (a scenario whose first agent is the left arm: its joints come
    # second in the MJCF); every entry the view reaches is one of base's, checked above
    return np.lib.stride_tricks.as_strided(
        base[start:], shape=index.shape, strides=[step * base.strides[0] for step in steps]
    )


@dataclass
class Plant:
    """One run's MuJoCo state (:meth:`start`) and views into its buffers, made once: a tick
    reads and writes them without gathers."""

    lm: LoopModel
    mujoco: Any  # the module (mj_step)
    data: Any  # its MjData
    substeps: int  # MuJoCo steps per control tick
    q: np.ndarray  # (A, n) the arms' joint angles (a view of qpos)
    fingers: np.ndarray  # (A, F, 2) the fingertips' offsets in their hand's frame (qpos)
    arm_ctrl: np.ndarray  # (A, n) the arms' actuator targets (a view of ctrl)
    finger_ctrl: np.ndarray  # (A, F, 2) the fingers' (ctrl)
    object_pos: np.ndarray  # (3,) the object's position (a view of xpos)
    object_start: np.ndarray  # (3,) where it stood at the start (a copy)

    @classmethod
    def start(
        cls, lm: LoopModel, q0: np.ndarray, finger_start: np.ndarray, tau: np.ndarray,
        torque_scale: float, substeps: int, noslip: int = 0,
    ) -> Plant:  # fmt: skip
        """The arms at ``q0`` (A, n), fingers open at ``finger_start`` and raised, actuator
        torques ``tau`` × ``torque_scale``, MuJoCo's no-slip iterations ``noslip``, its forward
        pass done."""
        mujoco = import_mujoco()
        model = lm.model
        model.opt.noslip_iterations = noslip  # every run: the model serves many
        data = mujoco.MjData(model)
        # every run: a run with weaker actuators must not leave them weak
        for a in range(len(lm.sides)):
            model.actuator_forcerange[lm.act[a]] = np.stack([-tau, tau], 1) * torque_scale
        data.qpos[lm.qadr] = q0
        data.qpos[lm.f_q] = finger_start
        data.ctrl[lm.act] = q0
        data.ctrl[lm.f_act] = finger_start
        data.qpos[lm.f_z] = FINGER_RAISE
        data.ctrl[lm.f_az] = FINGER_RAISE
        mujoco.mj_forward(model, data)
        object_pos = data.xpos[lm.object_body]
        return cls(
            lm, mujoco, data, substeps, grid_view(data.qpos, lm.qadr),
            grid_view(data.qpos, lm.f_q), grid_view(data.ctrl, lm.act),
            grid_view(data.ctrl, lm.f_act), object_pos, object_pos.copy(),
        )  # fmt: skip

    def move_object(self, dx: float, dy: float) -> None:
        """Put the object ``(dx, dy)`` m away, at rest (a disturbance: someone moved it)."""
        model, data = self.lm.model, self.data
        joint = int(model.body_jntadr[self.lm.object_body])
        adr, dof = int(model.jnt_qposadr[joint]), int(model.jnt_dofadr[joint])
        data.qpos[adr : adr + 2] += (dx, dy)
        data.qvel[dof : dof + 6] = 0.0
        self.mujoco.mj_forward(model, data)

    def push_object(self, fx: float, fy: float) -> None:
        """A force (N) on the object at its centre of mass from now on (0, 0: none)."""
        self.data.xfrc_applied[self.lm.object_body, :3] = (fx, fy, 0.0)

    def step(self, after_each: Callable[[int], None] | None = None) -> None:
        """MuJoCo's steps of one control tick; ``after_each(i)`` after step ``i`` (the checks
        of every physics step)."""
        for i in range(self.substeps):
            self.mujoco.mj_step(self.lm.model, self.data)
            if after_each is not None:
                after_each(i)


__all__ = [
    "COLLISION",
    "TIP_CODES",
    "LoopModel",
    "Plant",
    "build_model",
    "grid_view",
    "import_mujoco",
]
