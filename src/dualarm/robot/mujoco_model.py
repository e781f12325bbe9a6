"""The physics run: an MJCF model of the two planar arms, their hands and fingers, the object
and the table, generated from the same chain definitions, driven by the resolved-rate loop.

Model (``build_mjcf``): every chain joint a hinge with its limits and two servos taking the
resolved-rate command: a position servo (``kp``) to the integrated target and a velocity servo
(``kv``) to q̇ itself, so the servo does not lag by ``kv q̇ / kp``; gravity compensated on the
robot (``gravcomp``); the robot's base on a vertical slide (``lift``) so that it can raise what
it holds. Each hand hangs its fingertips (spheres on two slide joints in the hand frame, x
forward, y left) down to the object's mid-height; the links move in a plane above the object,
so only fingertips touch it.
The object is a free cylinder on the table; contacts and friction are on.

Run (``simulate_mujoco``): (1) follow the agents' time-scaled paths, the fingers following the
Chapter 5 fingertip paths in the hand frame; (2) squeeze: the fingertip targets move on towards
the object's centre so that the servos press; (3) lift the base by ``LIFT``. Every control step
the resolved-rate law runs on the *measured* joint angles and its q̇ is integrated into the
servo targets. Held = at the end the object touches fingertips of both hands, has risen with
the robot (≥ 80 % of the lift) and never penetrated a fingertip deeper than ``PENETRATION_TOL``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

# the GL backend is fixed when mujoco is first imported: offscreen EGL unless the user chose
os.environ.setdefault("MUJOCO_GL", "egl")
_GL_PROBLEM: list[str] = []  # why the chosen backend could not be loaded, if it could not


def import_mujoco():
    """``import mujoco``; if the chosen GL backend breaks the import (it raises AttributeError or
    OSError, not ImportError, where e.g. libOSMesa is missing), import it with GL disabled:
    physics needs no GL, and the figure falls back to matplotlib."""
    import sys

    try:
        import mujoco
    except (AttributeError, OSError, RuntimeError) as exc:
        _GL_PROBLEM.append(f"MUJOCO_GL={os.environ.get('MUJOCO_GL')}: {type(exc).__name__}")
        for name in [m for m in sys.modules if m.split(".")[0] in ("mujoco", "OpenGL")]:
            del sys.modules[name]
        os.environ["MUJOCO_GL"] = "disable"
        import mujoco
    return mujoco


from dualarm.errors import ScenarioError  # noqa: E402
from dualarm.fields.obstacles import is_circle  # noqa: E402
from dualarm.robot.chains import Chain  # noqa: E402
from dualarm.robot.models import dh_arms  # noqa: E402
from dualarm.robot.resolved_rate import Reference, measure, rate_step  # noqa: E402
from dualarm.robot.result import RobotPlan, RobotResult  # noqa: E402

TIMESTEP = 0.001  # s; the control period (pair.params.dt) is a multiple of it
FINGER_DROP = 0.10  # fingertips hang this far below the hand (links at z 0.15, tips at 0.05)
TIP_RADIUS = 0.008
OBJECT_HALF_HEIGHT = 0.05
OBJECT_MASS = 0.3  # kg
FRICTION = 1.0
SQUEEZE_DEPTH = 0.006  # m the fingertip targets go past first contact
SQUEEZE_TIME = 0.6
LIFT = 0.05
LIFT_TIME = 1.0
HOLD_TIME = 0.6
PENETRATION_TOL = 0.003
JOINT_KP, JOINT_KV = 400.0, 20.0
FINGER_KP, FINGER_KV, FINGER_FORCE = 500.0, 5.0, 5.0


def _pos_quat(T: np.ndarray) -> str:
    mujoco = import_mujoco()

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(T[:3, :3]).ravel())
    p = T[:3, 3]
    return (
        f'pos="{p[0]:.9g} {p[1]:.9g} {p[2]:.9g}" quat="{q[0]:.9g} {q[1]:.9g} {q[2]:.9g} {q[3]:.9g}"'
    )


def _rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    T = np.eye(4)
    T[1:3, 1:3] = [[c, -s], [s, c]]
    return T


def _tr(x=0.0, y=0.0, z=0.0) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


def _chain_xml(chain: Chain, side: str, fingers: list[str], colour: str) -> str:
    """Nested bodies: body i = frame after joint i's constant part, hinge about its z."""
    out, close = [], []
    d_prev = 0.0
    for i, j in enumerate(chain.joints):
        C = (chain.base if i == 0 else _tr(z=d_prev)) @ _rx(j.alpha) @ _tr(x=j.a) @ _rz(j.theta0)
        nxt = chain.joints[i + 1] if i + 1 < chain.n else None
        child = (
            _tr(z=j.d) @ _rx(nxt.alpha) @ _tr(x=nxt.a)
            if nxt is not None
            else _tr(z=j.d) @ chain.tool
        )[:3, 3]
        out.append(
            f'<body name="{side}_link{i + 1}" {_pos_quat(C)} gravcomp="1">'
            f'<joint name="{side}_j{i + 1}" type="hinge" axis="0 0 1" limited="true" '
            f'range="{j.lower:.9g} {j.upper:.9g}" damping="0.5" armature="0.05"/>'
            f'<geom type="capsule" fromto="0 0 0 {child[0]:.9g} {child[1]:.9g} {child[2]:.9g}" '
            f'size="{chain.link_radius}" rgba="{colour}" contype="0" conaffinity="0" mass="0.5"/>'
        )
        close.append("</body>")
        d_prev = j.d
    T_tool = _tr(z=d_prev) @ chain.tool
    hand = [
        f'<body name="{side}_hand" {_pos_quat(T_tool)} gravcomp="1">',
        f'<site name="{side}_tcp" size="0.006" rgba="1 1 0 1"/>',
        f'<geom type="cylinder" fromto="0 0 0 0 0 -{FINGER_DROP - 0.02}" size="0.006" '
        'rgba="0.3 0.3 0.3 1" contype="0" conaffinity="0" mass="0.05"/>',
    ]
    for f in fingers:
        hand.append(
            f'<body name="{f}" pos="0 0 -{FINGER_DROP}" gravcomp="1">'
            f'<joint name="{f}_x" type="slide" axis="1 0 0" range="-0.1 0.1" damping="1"/>'
            f'<joint name="{f}_y" type="slide" axis="0 1 0" range="-0.1 0.1" damping="1"/>'
            f'<geom name="{f}_tip" type="sphere" size="{TIP_RADIUS}" rgba="0.9 0.6 0.1 1" '
            f'mass="0.02" friction="{FRICTION} 0.01 0.001" condim="4" contype="2" '
            'conaffinity="0"/></body>'
        )
    hand.append("</body>")
    return "".join(out + hand + close[::-1])


def build_mjcf(plan: RobotPlan, fingers: dict[str, list[str]]) -> str:
    """The MJCF text. ``fingers``: side → finger names (MuJoCo body names)."""
    ob = next(o for o in plan.arms_scenario.obstacles if o.name == plan.grasp.object)
    if not is_circle(ob):
        raise ScenarioError(
            "object",
            f"a {ob.kind}: the physics replay grasps a circle's cylinder; the closed loop "
            "(--robot mujoco) grasps a box or capsule",
        )
    colours = {"right": "0.85 0.2 0.2 1", "left": "0.2 0.6 0.2 1"}
    chains = dh_arms(plan.pair)
    arms = "".join(_chain_xml(chains[s], s, fingers.get(s, []), colours[s]) for s in chains)
    bases = [plan.pair.arms[s].base[:3, 3] for s in plan.pair.arms]
    (x0, y0, z0), (x1, y1, _) = bases
    acts = []
    for s, chain in plan.pair.arms.items():
        for i, j in enumerate(chain.joints):
            acts.append(
                f'<position name="{s}_a{i + 1}" joint="{s}_j{i + 1}" kp="{JOINT_KP}" '
                f'ctrlrange="{j.lower:.9g} {j.upper:.9g}" ctrllimited="true"/>'
                f'<velocity name="{s}_v{i + 1}" joint="{s}_j{i + 1}" kv="{JOINT_KV}"/>'
            )
        for f in fingers.get(s, []):
            for ax in "xy":
                acts.append(
                    f'<position name="{f}_a{ax}" joint="{f}_{ax}" kp="{FINGER_KP}" '
                    f'kv="{FINGER_KV}" forcerange="-{FINGER_FORCE} {FINGER_FORCE}" '
                    'forcelimited="true"/>'
                )
    acts.append('<position name="lift" joint="lift" kp="2000" kv="200"/>')
    return f"""<mujoco model="dualarm_{plan.pair.name}">
  <compiler angle="radian"/>
  <option timestep="{TIMESTEP}" gravity="0 0 -9.81" cone="elliptic" impratio="10"/>
  <visual><global offwidth="800" offheight="600"/></visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".85 .85 .8" rgb2=".75 .75 .7"
      width="300" height="300"/>
    <material name="table" texture="grid" texrepeat="8 8"/>
  </asset>
  <worldbody>
    <light pos="0 0.3 2.5" dir="0 0 -1" diffuse="0.8 0.8 0.8"/>
    <geom name="table" type="plane" size="1.2 1.2 0.05" material="table"
      friction="{FRICTION} 0.01 0.001" contype="1" conaffinity="1"/>
    <body name="object" pos="{ob.center[0]:.9g} {ob.center[1]:.9g} {OBJECT_HALF_HEIGHT}">
      <freejoint name="object"/>
      <geom name="object" type="cylinder" size="{ob.radius:.9g} {OBJECT_HALF_HEIGHT}"
        mass="{OBJECT_MASS}" rgba="0.2 0.4 0.9 0.8" friction="{FRICTION} 0.01 0.001" condim="4"
        contype="1" conaffinity="3"/>
    </body>
    <body name="robot" gravcomp="1">
      <joint name="lift" type="slide" axis="0 0 1" range="0 0.2"/>
      <geom type="capsule" fromto="{x0:.9g} {y0:.9g} {z0:.9g} {x1:.9g} {y1:.9g} {z0:.9g}"
        size="0.03" rgba="0.5 0.5 0.5 1" contype="0" conaffinity="0" mass="2"/>
      {arms}
    </body>
  </worldbody>
  <actuator>{"".join(acts)}</actuator>
</mujoco>"""


def _finger_targets(plan: RobotPlan, traj, ref: Reference, side: str) -> dict[str, np.ndarray]:
    d = traj.data
    agent = next(a for a, s in plan.sides.items() if s == side)
    out = {}
    for f, h in zip(d.finger.values, d.finger_hand.values, strict=True):
        if h == agent:
            off = d.finger_offset.sel(finger=f).values
            out[str(f)] = np.stack(
                [np.interp(ref.t_agent, d.time.values, off[:, k]) for k in range(2)], axis=1
            )
    return out


def _both_arms_step(plan: RobotPlan):
    """One jitted call for both arms: measured q per side → (q, T, w, λ², q̇) per side."""
    import jax

    pair = plan.pair
    steps = [rate_step(pair.arms[s], pair.task, pair.params) for s in pair.arms]

    @jax.jit
    def step(qs, refs):
        return [fn(q, r)[1] for fn, q, r in zip(steps, qs, refs, strict=True)]

    return step


class Replay(NamedTuple):
    """What the physics replay of a plan gives: per side the tracking, the physics summary,
    MuJoCo's model and data, and the recorded joint history for the animation."""

    tracks: dict
    physics: dict[str, Any]
    mujoco: tuple
    history: dict[str, Any]


def simulate_mujoco(plan: RobotPlan, traj, ref: Reference) -> Replay:
    """The grasp replayed in MuJoCo: the arms track the agents' reference by resolved rate,
    the fingers follow theirs, then squeeze, lift and hold; what held, how far it rose."""
    from dualarm.errors import ScenarioError

    if plan.grasp is None or "finger_offset" not in traj.data:
        raise ScenarioError("--robot", "mujoco runs grasp scenarios (kind = 'grasp')")
    m = _replay_model(plan, traj, ref)
    rec, history, max_pen = _replay_ticks(plan, ref, m)
    tracks, physics = _replay_verdict(plan, ref, m, rec, max_pen)
    history_ = {"qpos": np.array(history), "qadr": m.qadr, "n_ref": len(ref.t)}
    return Replay(tracks, physics, (m.model, m.data), history_)


@dataclass
class ReplayModel:
    """The replay's MuJoCo model and data with the indices the ticks address."""

    mujoco: Any
    model: Any
    data: Any
    sides: list[str]
    col: dict[str, int]  # each arm's agent column in the reference
    qadr: dict[str, np.ndarray]
    arm_act: dict[str, np.ndarray]
    vel_act: dict[str, np.ndarray]
    tgt: dict[str, np.ndarray]  # finger targets (N, F, 2)
    f_a: dict[str, np.ndarray]  # the fingers' actuators (F, 2)
    lift_act: int
    hand_id: dict[str, int]
    obj_body: int
    obj_geom: int
    tip_geoms: dict[str, set]
    z_obj0: float
    ob: Any  # the object (an obstacle of the arms' scenario)
    centre: np.ndarray
    fk_mismatch: float
    jid: Any


def _replay_model(plan: RobotPlan, traj, ref: Reference) -> ReplayModel:
    """The MJCF of the plan's arms and fingers loaded, at the start configuration."""
    mujoco = import_mujoco()
    pair = plan.pair
    sides = list(pair.arms)
    agents = [str(a) for a in traj.data.agent.values]
    col = {s: agents.index(next(a for a, v in plan.sides.items() if v == s)) for s in sides}
    targets = {s: _finger_targets(plan, traj, ref, s) for s in sides}
    names = {s: [f.replace(".", "_") for f in targets[s]] for s in sides}
    model = mujoco.MjModel.from_xml_string(build_mjcf(plan, names))
    data = mujoco.MjData(model)
    jid = lambda n: model.joint(n).qposadr[0]  # noqa: E731
    aid = lambda n: model.actuator(n).id  # noqa: E731
    qadr = {s: np.array([jid(f"{s}_j{i + 1}") for i in range(pair.arms[s].n)]) for s in sides}
    arm_act = {s: np.array([aid(f"{s}_a{i + 1}") for i in range(pair.arms[s].n)]) for s in sides}
    vel_act = {s: np.array([aid(f"{s}_v{i + 1}") for i in range(pair.arms[s].n)]) for s in sides}
    # per side: finger targets (N, F, 2), their qpos and actuator indices (F, 2)
    tgt = {s: np.stack(list(targets[s].values()), axis=1) for s in sides}
    f_q = {s: np.array([[jid(f"{f}_x"), jid(f"{f}_y")] for f in names[s]]) for s in sides}
    f_a = {s: np.array([[aid(f"{f}_ax"), aid(f"{f}_ay")] for f in names[s]]) for s in sides}
    lift_act = aid("lift")
    for s in sides:
        data.qpos[qadr[s]] = plan.q0[s]
        data.ctrl[arm_act[s]] = plan.q0[s]
        data.qpos[f_q[s]] = tgt[s][0]
        data.ctrl[f_a[s]] = tgt[s][0]
    mujoco.mj_forward(model, data)
    hand_id = {s: model.body(f"{s}_hand").id for s in sides}
    fk_mismatch = max(
        float(
            np.linalg.norm(
                data.site(f"{s}_tcp").xpos - np.asarray(pair.arms[s].fk(plan.q0[s]))[:3, 3]
            )
        )
        for s in sides
    )
    obj_body = model.body("object").id
    obj_geom = model.geom("object").id
    tip_geoms = {s: {model.geom(f"{f}_tip").id for f in names[s]} for s in sides}
    z_obj0 = float(data.xpos[obj_body][2])
    ob = next(o for o in plan.arms_scenario.obstacles if o.name == plan.grasp.object)
    if not is_circle(ob):
        raise ScenarioError(
            "object",
            f"a {ob.kind}: the physics replay grasps a circle's cylinder; the closed loop "
            "(--robot mujoco) grasps a box or capsule",
        )
    centre = np.array([ob.center[0], ob.center[1], 0.0])
    return ReplayModel(
        mujoco, model, data, sides, col, qadr, arm_act, vel_act, tgt, f_a, lift_act, hand_id,
        obj_body, obj_geom, tip_geoms, z_obj0, ob, centre, fk_mismatch, jid,
    )  # fmt: skip


def _replay_ticks(plan: RobotPlan, ref: Reference, m: ReplayModel):
    """Every control step (physics sub-steps inside): ``(each arm's step outputs, qpos after
    every step, the deepest penetration of the object)``."""
    import jax

    mujoco, model, data, sides, col = m.mujoco, m.model, m.data, m.sides, m.col
    qadr, arm_act, vel_act, tgt, f_a = m.qadr, m.arm_act, m.vel_act, m.tgt, m.f_a
    lift_act, hand_id, obj_geom, ob, centre = m.lift_act, m.hand_id, m.obj_geom, m.ob, m.centre
    pair, task = plan.pair, plan.pair.task
    step = _both_arms_step(plan)
    p_d, R_d, v_ff = {}, {}, {}
    for s in sides:
        p_d[s], R_d[s] = task.target(ref.pose[:, col[s]])
        v_ff[s] = task.twist(ref.pose[:, col[s]], ref.command[:, col[s]])
    dt = pair.params.dt
    n_sub = max(1, round(dt / TIMESTEP))
    n_ref = len(ref.t)
    n_extra = round((SQUEEZE_TIME + LIFT_TIME + HOLD_TIME) / dt)
    q_cmd = {s: plan.q0[s].copy() for s in sides}
    lo = {s: pair.arms[s].lower for s in sides}
    hi = {s: pair.arms[s].upper for s in sides}
    rec: dict[str, list] = {s: [] for s in sides}
    max_pen = 0.0
    squeeze: dict[str, tuple[np.ndarray, np.ndarray]] = {}  # side → (unit (F, 2), travel (F,))
    zero = np.zeros(6)
    history = []  # qpos after every control step: what an animation replays
    for k in range(n_ref + n_extra):
        kk = min(k, n_ref - 1)
        after = (k - n_ref) * dt  # time since the reference ended
        refs = [(p_d[s][kk], R_d[s][kk], v_ff[s][kk] if k < n_ref else zero) for s in sides]
        outs = jax.device_get(step([data.qpos[qadr[s]] for s in sides], refs))
        for s, out in zip(sides, outs, strict=True):
            rec[s].append(out)
            q_cmd[s] = np.clip(q_cmd[s] + dt * out[4], lo[s], hi[s])
            data.ctrl[arm_act[s]] = q_cmd[s]
            data.ctrl[vel_act[s]] = out[4]
            r = tgt[s][kk]
            if k >= n_ref:  # squeeze: on towards the object centre, past first contact
                if s not in squeeze:
                    R_h = data.xmat[hand_id[s]].reshape(3, 3)
                    c_h = (R_h.T @ (centre - data.xpos[hand_id[s]]))[:2]
                    to_c = c_h - r
                    dist = np.linalg.norm(to_c, axis=1)
                    squeeze[s] = (to_c / dist[:, None], dist - ob.radius - TIP_RADIUS)
                unit, gap = squeeze[s]
                ramp = min(1.0, after / (0.7 * SQUEEZE_TIME))
                r = r + unit * (ramp * (gap + SQUEEZE_DEPTH))[:, None]
            data.ctrl[f_a[s]] = r
        if k >= n_ref:
            data.ctrl[lift_act] = LIFT * float(np.clip((after - SQUEEZE_TIME) / LIFT_TIME, 0, 1))
        for _ in range(n_sub):
            mujoco.mj_step(model, data)
        history.append(data.qpos.copy())
        if data.ncon:
            con = data.contact
            on_obj = ((con.geom1 == obj_geom) | (con.geom2 == obj_geom))[: data.ncon]
            not_table = ((model.geom_bodyid[con.geom1] != 0) & (model.geom_bodyid[con.geom2] != 0))[
                : data.ncon
            ]
            sel = on_obj & not_table
            if sel.any():
                max_pen = max(max_pen, float(-con.dist[: data.ncon][sel].min()))
    return rec, history, max_pen


def _replay_verdict(plan: RobotPlan, ref: Reference, m: ReplayModel, rec, max_pen: float):
    """The arms' tracking over the reference and the physics' verdict (held, rise …)."""
    mujoco, data, sides, col, jid = m.mujoco, m.data, m.sides, m.col, m.jid
    obj_body, obj_geom, tip_geoms, z_obj0 = m.obj_body, m.obj_geom, m.tip_geoms, m.z_obj0
    task, n_ref, fk_mismatch = plan.pair.task, len(ref.t), m.fk_mismatch
    touching = {s: False for s in sides}
    for c in data.contact[: data.ncon]:
        pair_g = {c.geom1, c.geom2}
        if obj_geom in pair_g:
            for s in sides:
                touching[s] = touching[s] or bool(pair_g & tip_geoms[s])
    rise = float(data.xpos[obj_body][2]) - z_obj0
    held = all(touching.values()) and rise >= 0.8 * LIFT and max_pen <= PENETRATION_TOL
    tracks = {}
    for s in sides:  # over the reference (the arm's pose vs the ideal agent path)
        q, T, w, lam2, qd = (np.array([r[i] for r in rec[s][:n_ref]]) for i in range(5))
        tracks[s] = measure(task, ref.pose[:, col[s]], q, T, w, lam2, qd)
    physics = {
        "engine": f"MuJoCo {mujoco.__version__}",
        "held": bool(held),
        "object_touches_fingers": touching,
        "object_rise": rise,
        "lift_commanded": LIFT,
        "lift_actual": float(data.qpos[jid("lift")]),
        "object_max_penetration": max_pen,
        "penetration_tol": PENETRATION_TOL,
        "object_xy_final": [float(v) for v in data.xpos[obj_body][:2]],
        "mjcf_vs_fk_tool_mismatch": fk_mismatch,
        "timestep": TIMESTEP,
        "simulated_s": float(data.time),
    }
    return tracks, physics


def render(model, data, width: int = 640, height: int = 480) -> tuple[np.ndarray | None, str]:
    """An offscreen frame (H, W, 3) and how it was made, or None and why not."""
    mujoco = import_mujoco()
    if _GL_PROBLEM:
        return None, f"no offscreen GL ({_GL_PROBLEM[0]}): matplotlib only"
    backend = os.environ.get("MUJOCO_GL", "")
    try:
        r = mujoco.Renderer(model, height, width)
        r.update_scene(data, camera=_camera(mujoco))
        frame = r.render().copy()
        r.close()
        return frame, f"MuJoCo offscreen render (MUJOCO_GL={backend})"
    except Exception as exc:  # noqa: BLE001 - any GL failure means: fall back to matplotlib
        return None, f"no offscreen GL (MUJOCO_GL={backend}: {type(exc).__name__}): matplotlib only"


def _camera(mujoco, wide: bool = False):
    """The object close up, or (``wide``, for animations) the arms' whole workspace."""
    cam = mujoco.MjvCamera()
    cam.lookat[:] = (0.0, 0.3, 0.05) if wide else (0.0, 0.12, 0.08)
    cam.distance, cam.azimuth, cam.elevation = (1.9, 90.0, -50.0) if wide else (1.1, 90.0, -28.0)
    return cam


def render_frames(
    model, qpos: np.ndarray, width: int = 480, height: int = 360
) -> tuple[list[np.ndarray] | None, str]:
    """Offscreen frames (H, W, 3), one per row of ``qpos``, and how they were made; or None and
    why not (the caller falls back to matplotlib)."""
    mujoco = import_mujoco()
    if _GL_PROBLEM:
        return None, f"no offscreen GL ({_GL_PROBLEM[0]}): matplotlib stick figures"
    backend = os.environ.get("MUJOCO_GL", "")
    data = mujoco.MjData(model)
    try:
        r = mujoco.Renderer(model, height, width)
        cam, frames = _camera(mujoco, wide=True), []
        for q in qpos:
            data.qpos[:] = q
            mujoco.mj_forward(model, data)
            r.update_scene(data, camera=cam)
            frames.append(r.render().copy())
        r.close()
        return frames, f"MuJoCo offscreen render (MUJOCO_GL={backend})"
    except Exception as exc:  # noqa: BLE001 - any GL failure means: fall back to matplotlib
        why = f"no offscreen GL (MUJOCO_GL={backend}: {type(exc).__name__})"
        return None, f"{why}: matplotlib stick figures"


def attach_render(run: RobotResult) -> dict[str, Any]:
    if run.mujoco is None or run.physics is None:  # both made by the physics run
        raise ValueError("attach_render needs a MuJoCo run (run.mujoco and run.physics)")
    model, data = run.mujoco
    frame, how = render(model, data)
    run.frame = frame
    run.physics["render"] = how
    return run.physics
