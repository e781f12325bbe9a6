"""Arm pairs read from robots' published model files (extra ``models``: ``example-robot-data``):
each arm a :class:`~dualarm.robot.model_chains.ModelChain` (the model's kinematic tree, its
joint limits), its collision model capsules fitted to the model's collision geoms, the plant
the model itself (:mod:`dualarm.robot.model_plant`).

Task frames (the loop's world: the object at the origin, the agents' plane at the task height,
the agents' hands starting 0.8 m to either side; the tool's approach axis z horizontal along
the agent's heading and its x axis pointing down, as the Panda pair's):

* ``baxter``: Rethink Baxter, one dual-arm model, chains ``torso`` → ``left_gripper`` /
  ``right_gripper``. The torso stands 0.75 m behind the object (y = 0.75) facing it (−y),
  0.9 m above the floor; the agents' plane is the torso frame's z = 0 (0.13 m below the
  shoulder joints). Facing the object, Baxter's *left* arm is at x > 0: it is the loop's
  ``right`` arm (the leader's). Its own grippers (fingers on joints of their own) are left out:
  the loop's fingertips hang at ``*_gripper``, where Baxter's fingers end.
* ``ur5``: two Universal Robots UR5 arms (one model loaded twice), chains ``base_link`` →
  ``tool0``, upright on the floor at (±0.45, 0.45) — where the Panda pair stands —, each base's
  x axis pointing outwards; the agents' plane 0.30 m above the bases; the TCP 0.10 m beyond the
  flange (no gripper in the model: the fingertips hang there).
* ``panda-urdf``: the Panda pair of :func:`~dualarm.robot.models.panda_pair` from Franka's
  URDF (``panda_link0`` → ``panda_hand_tcp``): the oracle of the tests (its kinematics equal the
  DH table's).

Joint controllers: torque limits the URDF's ``<limit effort>``; stiffness 8 N·m/rad per N·m of
torque limit; damping from the model's inertia (:func:`joint_inertias`): critical
(:data:`DAMPING_RATIO` ζ = 1, k_v = 2 ζ √(k_p I)) at the largest inertia I each joint sees
within its limits — a fixed k_v / k_p (1/12 s, the ratio of the Panda's large joints in Franka's
``joint_impedance_example``) left Baxter's shoulders (I up to 4.0 kg·m², k_p 400 N·m/rad: a
1.6 Hz servo at ζ 0.44) under the resolved rate's 20 1/s hold, their coupled mode 2.6 Hz at
ζ 0.03, which shook the hands ±7 mm through the squeeze; joint damping 0.5 N·m·s/rad and armature
0.05 kg·m², the Panda pair's.
"""

from __future__ import annotations

import functools
import hashlib
from functools import cache

import numpy as np

from dualarm.errors import ScenarioError
from dualarm.grasp.robot_table import ArmMount, RobotTable
from dualarm.robot.chains import FrameCapsule, rot_z, transform
from dualarm.robot.collision_capsules import chain_capsules
from dualarm.robot.model_chains import (
    ModelChain,
    compile_model,
    example_robot_data,
    model_chain,
    urdf_limits,
)
from dualarm.robot.models import (
    PANDA_MODEL,
    PANDA_READY,
    SIDES,
    SPATIAL_BASE_X,
    SPATIAL_BASE_Y,
    SPATIAL_HEIGHT,
    SPATIAL_R0,
    ArmPair,
)
from dualarm.robot.published import Mount, PublishedModel
from dualarm.robot.resolved_rate import RateParams, Task

BAXTER_MODEL = "baxter_description/urdf/baxter.urdf"
UR5_MODEL = "ur_description/urdf/ur5_robot.urdf"
STIFFNESS_PER_TORQUE = 8.0  # 1/rad: k_p = this × τ_max
DAMPING_RATIO = 1.0  # ζ: k_v = 2 ζ √(k_p I), I the joint's largest inertia (joint_inertias)
INERTIA_SAMPLES = 64  # random configurations (and the zero one) that bound each joint's inertia
BAXTER_TORSO = (0.0, 0.82, 0.65)  # m: in the loop's world
BAXTER_HEIGHT = 0.9  # m: the agents' plane, 0.25 m above the torso frame
UR5_TCP = 0.10  # m beyond tool0
FIX_HINT = "pip install 'dualarm[models]'"


def model_file(relative: str, robot: str) -> str:
    """The published model's path, or a ScenarioError on ``--robot`` naming the fix."""
    path = example_robot_data(relative)
    if path is None or not path.is_file():
        raise ScenarioError(
            "--robot", f"{robot} needs the published robot models (example-robot-data, "
            f"{relative}), which are not installed: {FIX_HINT}"
        )  # fmt: skip
    return str(path)


def fitted_capsules(chain: ModelChain, model) -> tuple[FrameCapsule, ...]:
    """The chain's link capsules, each holding its body's collision geoms and those rigidly
    attached to it (:func:`~dualarm.robot.collision_capsules.chain_capsules`), in the chain's
    frames (body k: frame k + 1)."""
    out = []
    for k, cap in enumerate(chain_capsules(model, chain, attached=True)):
        if cap is not None:
            ax, ay, az = (float(v) for v in cap.a)
            bx, by, bz = (float(v) for v in cap.b)
            out.append(FrameCapsule(k + 1, (ax, ay, az), (bx, by, bz), float(cap.radius)))
    return tuple(out)


def mounted_chain(file: str, mount: Mount, name: str) -> ModelChain:
    """The chain of ``mount`` in the loop's world: based where the placement puts the model,
    its tool at the loop's TCP, its capsules fitted to the model's collision geoms."""
    from dataclasses import replace

    chain = model_chain(file, mount.base_body, mount.tool, name=name)
    model, _ = compile_model(file)
    return replace(
        chain, base=mount.placement @ chain.base,
        tool_offset=chain.tool_offset @ transform(p=(0.0, 0.0, mount.tcp)),
        capsules=fitted_capsules(chain, model),
    )  # fmt: skip


def joint_inertias(
    model, chain: ModelChain, armature: float, samples: int = INERTIA_SAMPLES, seed: int = 0
) -> np.ndarray:  # fmt: skip
    """Per joint of ``chain``, the largest inertia it drives: the diagonal of MuJoCo's
    joint-space mass matrix of the compiled ``model`` (the rest of the robot at its zero
    configuration) plus ``armature``, the most over the zero configuration and ``samples``
    uniform random ones within the chain's limits (seeded: the same gains every build)."""
    import mujoco

    data = mujoco.MjData(model)
    qadr = np.array([model.joint(j.name).qposadr[0] for j in chain.joints])
    dadr = np.array([model.joint(j.name).dofadr[0] for j in chain.joints])
    rng = np.random.default_rng(seed)
    lo, hi = np.asarray(chain.lower, float), np.asarray(chain.upper, float)
    configurations = [np.zeros(chain.n)] + [rng.uniform(lo, hi) for _ in range(samples)]
    M = np.zeros((model.nv, model.nv))
    most = np.zeros(chain.n)
    for q in configurations:
        data.qpos[:] = model.qpos0
        data.qpos[qadr] = q
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, M)
        most = np.maximum(most, np.diag(M)[dadr])
    return most + armature


def joint_controller(
    file: str, chain: ModelChain, armature: float
) -> tuple[tuple[float, ...], ...]:  # fmt: skip
    """``(k_p, k_v, τ_max)`` of the chain's joints: τ_max the URDF's effort limits, k_p
    :data:`STIFFNESS_PER_TORQUE` × τ_max, k_v critical damping at the joint's largest inertia
    (:func:`joint_inertias`, with the loop's ``armature``)."""
    effort = urdf_limits(file, "effort")
    missing = [j.name for j in chain.joints if j.name not in effort]
    if missing:
        raise ScenarioError("robot.model", f"{file}: no <limit effort> for {', '.join(missing)}")
    torque = tuple(effort[j.name] for j in chain.joints)
    kp = tuple(STIFFNESS_PER_TORQUE * t for t in torque)
    model, _ = compile_model(file)
    inertia = joint_inertias(model, chain, armature)
    kv = tuple(
        float(2.0 * DAMPING_RATIO * np.sqrt(k * i)) for k, i in zip(kp, inertia, strict=True)
    )
    return kp, kv, torque


def published_pair(
    name: str, robot: str, relative: str, mounts: tuple[Mount, ...],
    home: dict[str, np.ndarray | None], height: float, camera=None,
) -> ArmPair:  # fmt: skip
    """The closed loop's arm pair of a published model: 6-D task (x, y and the yaw from the
    agent, height, tilt and roll held), the tool as the Panda pair's at heading 0."""
    from dualarm.robot.mujoco_model import import_mujoco

    import_mujoco()  # first, so that MuJoCo loads with the GL backend the animations draw with
    file = model_file(relative, robot)
    arms = {m.side: mounted_chain(file, m, f"{name}.{m.side}") for m in mounts}
    for side, chain in arms.items():  # where the start-pose IK begins: zeros if not given
        given = home.get(side)
        if given is not None and len(given) != chain.n:
            raise ScenarioError(
                f"robot.arms.{side}.home", f"{len(given)} angles for a chain of {chain.n} joints"
            )
    start_home: dict[str, np.ndarray] = {}
    for side, chain in arms.items():
        given = home.get(side)
        start_home[side] = np.zeros(chain.n) if given is None else np.asarray(given, float)
    armature = PublishedModel.armature  # the loop's, on every chain joint
    kp, kv, torque = joint_controller(file, arms[SIDES[0]], armature)
    extra = {} if camera is None else {"camera": camera}
    published = PublishedModel(relative, mounts, kp, kv, torque, armature=armature, **extra)
    shoulders = {}
    for side, chain in arms.items():
        first = next(k for k, m in enumerate(chain.moves) if m >= 0)
        shoulders[side] = np.asarray(chain.frames(np.zeros(chain.n)))[first + 1][:3, 3]
    reach = sum(float(np.linalg.norm(np.asarray(F)[:3, 3])) for F in arms[SIDES[0]].fixed)
    return ArmPair(
        name=name, kind="spatial", arms=dict(arms), home=start_home,
        task=Task(rows=(0, 1, 2, 3, 4, 5), height=height, R0=SPATIAL_R0),
        params=RateParams(w0=0.02), shoulders=shoulders, reach=reach, published=published,
    )  # fmt: skip


def table_pair(name: str, robot: str, table: RobotTable, camera=None) -> ArmPair:
    """The closed loop's pair of a ``[robot]`` table (:mod:`dualarm.grasp.robot_table`)."""
    mounts = tuple(
        Mount(a.side, a.base_body, a.tool, a.tcp, transform(rot_z(a.yaw), a.position), a.prefix)
        for a in table.arms
    )
    home: dict[str, np.ndarray | None] = {
        a.side: None if a.home is None else np.asarray(a.home, float) for a in table.arms
    }
    return published_pair(name, robot, table.model, mounts, home, table.height, camera)


def _mirrored(q: list[float]) -> list[float]:
    return [v * (-1.0 if k % 2 == 0 else 1.0) for k, v in enumerate(q)]


# Baxter (module doc): its left arm the loop's right; that arm near the built-in scenario's
# start, the other its mirror image
BAXTER_HOME = [1.65, -0.45, -0.3, 1.23, -0.87, 1.92, 2.35]
BAXTER = RobotTable(
    model=BAXTER_MODEL, height=BAXTER_HEIGHT,
    arms=[ArmMount(side=side, base_body="torso", tool=tool, position=BAXTER_TORSO,
                   yaw=-np.pi / 2, prefix="baxter_", home=home)
          for side, tool, home in (("right", "left_gripper", BAXTER_HOME),
                                   ("left", "right_gripper", _mirrored(BAXTER_HOME)))],
)  # fmt: skip
UR5_HOME = [np.pi / 2, -np.pi / 2, np.pi / 2, 0.0, np.pi / 2, 0.0]
UR5 = RobotTable(  # two UR5 arms (module doc)
    model=UR5_MODEL, height=SPATIAL_HEIGHT,
    arms=[ArmMount(side=side, base_body="base_link", tool="tool0", tcp=UR5_TCP,
                   position=(sign * SPATIAL_BASE_X, SPATIAL_BASE_Y, 0.0),
                   yaw=0.0 if sign > 0 else np.pi, prefix=f"{side}_", home=UR5_HOME)
          for side, sign in (("right", 1.0), ("left", -1.0))],
)  # fmt: skip
PANDA_URDF = RobotTable(  # Franka's URDF, mounted as models.panda_pair
    model=PANDA_MODEL, height=SPATIAL_HEIGHT,
    arms=[ArmMount(side=side, base_body="panda_link0", tool="panda_hand_tcp",
                   position=(sign * SPATIAL_BASE_X, SPATIAL_BASE_Y, 0.0),
                   yaw=0.0 if sign > 0 else np.pi, prefix=f"{side}_", home=list(PANDA_READY))
          for side, sign in (("right", 1.0), ("left", -1.0))],
)  # fmt: skip
BAXTER_CAMERA = ((0.0, 0.35, BAXTER_HEIGHT - 0.1), 2.6, 90.0, -30.0)


def baxter_pair() -> ArmPair:
    return table_pair("baxter", "mujoco-baxter", BAXTER, BAXTER_CAMERA)


def ur5_pair() -> ArmPair:
    return table_pair("ur5", "mujoco-ur5", UR5)


def panda_urdf_pair() -> ArmPair:
    return table_pair("panda-urdf", "mujoco-panda-urdf", PANDA_URDF)


MODEL_PAIRS = {"baxter": baxter_pair, "ur5": ur5_pair, "panda-urdf": panda_urdf_pair}
ROBOT_TABLES = {"mujoco-baxter": BAXTER, "mujoco-ur5": UR5, "mujoco-panda-urdf": PANDA_URDF}
TABLE_ROBOT = "mujoco-model"  # --robot: the robot the scenario's [robot] table names


def table_pair_name(table: RobotTable) -> str:
    """The pair name of a scenario's ``[robot]`` table (one per distinct table, registered in
    :data:`MODEL_PAIRS` so that :func:`model_pair` and the compiled tick find it)."""
    digest = hashlib.sha256(table.model_dump_json().encode()).hexdigest()[:12]
    name = f"model-{digest}"
    MODEL_PAIRS.setdefault(name, functools.partial(table_pair, name, TABLE_ROBOT, table))
    return name


# --robot → its pair; `dualarm list robots` says what each is
PUBLISHED_ROBOTS = {"mujoco-baxter": "baxter", "mujoco-ur5": "ur5",
                    "mujoco-panda-urdf": "panda-urdf"}  # fmt: skip
PUBLISHED_ROBOTS_DESCRIPTIONS = {
    "mujoco-baxter": "Rethink Baxter from its published URDF (example-robot-data, extra "
    "models) in MuJoCo's physics, the laws in the loop",
    "mujoco-ur5": "two UR5 arms from the published URDF (example-robot-data, extra models) in "
    "MuJoCo's physics, the laws in the loop",
    "mujoco-panda-urdf": "the Panda pair from Franka's published URDF (example-robot-data, "
    "extra models) in MuJoCo's physics, the laws in the loop",
}


@cache
def model_pair(name: str) -> ArmPair:
    """One pair object per name (its chains key the compiled code)."""
    return MODEL_PAIRS[name]()


__all__ = ["MODEL_PAIRS", "PUBLISHED_ROBOTS", "ROBOT_TABLES", "TABLE_ROBOT", "table_pair",
           "table_pair_name", "PUBLISHED_ROBOTS_DESCRIPTIONS", "baxter_pair",
           "joint_controller", "joint_inertias", "model_file", "model_pair", "panda_urdf_pair",
           "ur5_pair"]  # fmt: skip
