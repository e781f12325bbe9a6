"""The two arm pairs: planar 4R arms on a common base, and two Franka Panda arms on a torso.

Both are :class:`~dualarm.robot.chains.Chain` s (modified DH). The world frame is the scenario's:
the object at the origin, the agents' plane z = ``task.height``, x to the right, z up.

* ``planar``: two 4R arms whose joint axes are vertical, shoulders on one base bar at
  (±0.35, 0.45); links 0.30 / 0.25 / 0.20 / 0.10 m (the last link is the hand: joint 4 is a
  wrist that sets the heading). 4 joints for the 3 task coordinates (x, y, θ) leave one
  redundant joint for joint-limit avoidance in the null space.
* ``spatial``: two Franka Emika Panda arms (7 R), kinematics from Franka's published modified
  DH table and joint position/velocity limits (docs/robot.md cites the source), upright on a
  torso with their bases at (±0.45, 0.45, 0); the agents' plane is 0.30 m above the bases (near
  Panda's shoulder height, 0.333 m, where its horizontal reach is largest); the tool point is
  Franka Hand's TCP, 0.1034 m beyond the flange. The hand's approach axis (tool z) points along
  the agent's heading and its finger axis (tool y) lies horizontal: 6 task coordinates, one
  redundant joint.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from dualarm.robot.chains import Chain, FrameCapsule, Joint, SerialArm, rot_z, transform
from dualarm.robot.published import PublishedModel
from dualarm.robot.resolved_rate import RateParams, Task

SIDES = ("right", "left")  # right arm: x > 0 (the thesis's leader starts at x = +0.8)


@dataclass(frozen=True)
class Hand:
    """What an arm carries beyond its last link, as the collision models see it: the TCP lies
    ``reach`` beyond the last link's end (the flange) along the tool's z axis, and the palm is a
    box centred ``palm_offset`` behind the TCP (along −z_tool) with half sizes ``palm_half``
    along the tool's x, y, z (``None``: no palm beyond the last link)."""

    reach: float = 0.0
    palm_offset: float = 0.0
    palm_half: tuple[float, float, float] | None = None


@dataclass(frozen=True, eq=False)
class ArmPair:
    name: str
    kind: str  # "planar" | "spatial"
    arms: Mapping[str, SerialArm]  # DH chains, or a published model's chains
    home: dict[str, np.ndarray]  # where the start-pose IK begins
    task: Task
    params: RateParams = RateParams()
    v_max: float = 0.5  # m/s: the agent path is slowed to this (resolved_rate.retime)
    w_max: float = 1.5  # rad/s
    shoulders: dict[str, np.ndarray] = field(default_factory=dict)  # for reach messages
    reach: float = 1.0  # m from the shoulder, in the task plane (a necessary condition)
    hand: Hand = Hand()
    # the plant from the robot's own model file (None: the MJCF written from the DH rows)
    published: PublishedModel | None = None


# --------------------------------------------------------------------------------------------
# Planar

PLANAR_LINKS = (0.30, 0.25, 0.20, 0.10)
PLANAR_BASE_Y = 0.45
PLANAR_BASE_X = 0.35
PLANAR_HEIGHT = 0.15  # the links move in the plane z = 0.15, above the object (0.1 tall)
PLANAR_LIMITS = np.deg2rad([170.0, 150.0, 150.0, 150.0])


def planar_arm(side: str) -> Chain:
    sign = 1.0 if side == "right" else -1.0
    L = PLANAR_LINKS
    a = (0.0, L[0], L[1], L[2])
    joints = tuple(
        Joint(a=a[i], alpha=0.0, d=0.0, lower=-lim, upper=lim, velocity=3.0)
        for i, lim in enumerate(PLANAR_LIMITS)
    )
    # joint 1 at zero points the upper arm along +y (away from the object), mirrored per side
    base = transform(rot_z(np.pi / 2), (sign * PLANAR_BASE_X, PLANAR_BASE_Y, PLANAR_HEIGHT))
    return Chain(f"planar.{side}", joints, base, transform(p=(L[3], 0.0, 0.0)), 0.02)


def planar_pair() -> ArmPair:
    arms = {s: planar_arm(s) for s in SIDES}
    home = {"right": np.array([-0.6, -1.2, -1.0, 0.0]), "left": np.array([0.6, 1.2, 1.0, 0.0])}
    return ArmPair(
        name="planar",
        kind="planar",
        arms=arms,
        home=home,
        task=Task(rows=(0, 1, 5), height=PLANAR_HEIGHT, R0=np.eye(3)),
        params=RateParams(w0=0.01),
        shoulders={s: arms[s].base[:3, 3] for s in SIDES},
        reach=sum(PLANAR_LINKS),
    )


# --------------------------------------------------------------------------------------------
# Spatial: Franka Emika Panda, modified DH (a_{i-1}, d_i, alpha_{i-1}), limits in rad, rad/s

PANDA_DH = (  # a, d, alpha
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -np.pi / 2),
    (0.0, 0.316, np.pi / 2),
    (0.0825, 0.0, np.pi / 2),
    (-0.0825, 0.384, -np.pi / 2),
    (0.0, 0.0, np.pi / 2),
    (0.088, 0.0, np.pi / 2),
)
PANDA_FLANGE = 0.107
PANDA_TCP = 0.1034  # Franka Hand
# the Franka Hand's palm as a box behind the TCP (the closed loop's MJCF and collision model)
PANDA_HAND = Hand(reach=PANDA_TCP, palm_offset=0.073, palm_half=(0.03, 0.09, 0.03))
PANDA_LOWER = (-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973)
PANDA_UPPER = (2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973)
PANDA_VELOCITY = (2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100)
PANDA_READY = np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])
SPATIAL_BASE_X = 0.45
SPATIAL_BASE_Y = 0.45
SPATIAL_HEIGHT = 0.30  # agents' plane above the bases
# tool frame at heading 0: approach (tool z) along world x, fingers (tool y) along world y
SPATIAL_R0 = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])


def panda_arm(side: str) -> Chain:
    sign = 1.0 if side == "right" else -1.0
    joints = tuple(
        Joint(a=a, alpha=al, d=d, lower=lo, upper=hi, velocity=v)
        for (a, d, al), lo, hi, v in zip(
            PANDA_DH, PANDA_LOWER, PANDA_UPPER, PANDA_VELOCITY, strict=True
        )
    )
    # base x axis points away from the torso centre (outwards), as mounted on a torso
    base = transform(
        rot_z(0.0 if side == "right" else np.pi), (sign * SPATIAL_BASE_X, SPATIAL_BASE_Y, 0.0)
    )
    tool = transform(rot_z(-np.pi / 4), (0.0, 0.0, PANDA_FLANGE + PANDA_TCP))
    return Chain(f"panda.{side}", joints, base, tool, 0.05)


def panda_pair() -> ArmPair:
    arms = {s: panda_arm(s) for s in SIDES}
    return ArmPair(
        name="spatial",
        kind="spatial",
        arms=arms,
        home={s: PANDA_READY.copy() for s in SIDES},
        task=Task(rows=(0, 1, 2, 3, 4, 5), height=SPATIAL_HEIGHT, R0=SPATIAL_R0),
        params=RateParams(w0=0.02),
        shoulders={s: arms[s].base[:3, 3] + np.array([0.0, 0.0, 0.333]) for s in SIDES},
        reach=0.316 + 0.384 + 0.0825 + 0.088 + PANDA_FLANGE + PANDA_TCP,
        hand=PANDA_HAND,
    )


PANDA_MODEL = "panda_description/urdf/panda.urdf"  # in example-robot-data (extra `models`)


def panda_mesh_capsules() -> tuple[FrameCapsule, ...]:
    """The Panda's link capsules fitted to its published collision meshes
    (:mod:`dualarm.robot.collision_capsules`), in the DH chain's frames: the URDF's link i is
    the modified-DH frame i (the chains agree to 1e-15, tests/test_model_chains.py), and the
    hand, rigid beyond the last joint, goes to the tool frame."""
    from dualarm.errors import ScenarioError
    from dualarm.robot.collision_capsules import chain_capsules
    from dualarm.robot.model_chains import compile_model, example_robot_data, model_chain

    path = example_robot_data(PANDA_MODEL)
    if path is None:
        raise ScenarioError(
            "--loop link_geometry",
            "meshes needs the published Panda model: pip install 'dualarm[models]'",
        )
    model, _ = compile_model(path)
    chain = model_chain(path, "panda_link0", "panda_hand_tcp")
    frames = np.asarray(chain.frames(np.zeros(chain.n)))
    to_tool = np.linalg.inv(frames[-1])
    out = []
    for k, cap in enumerate(chain_capsules(model, chain)):
        if cap is None:
            continue
        moving = chain.moves[k]
        if moving >= 0:  # the joint's body: DH frame moving + 1
            frame, a, b = moving + 1, cap.a, cap.b
        else:  # rigid after the last joint: in the tool frame
            T = to_tool @ frames[k + 1]
            frame, a, b = -1, T[:3, :3] @ cap.a + T[:3, 3], T[:3, :3] @ cap.b + T[:3, 3]
        ax, ay, az = (float(v) for v in a)
        bx, by, bz = (float(v) for v in b)
        out.append(FrameCapsule(frame, (ax, ay, az), (bx, by, bz), cap.radius))
    return tuple(out)


def panda_mesh_pair() -> ArmPair:
    """The Panda pair with link capsules fitted to the published Panda's collision meshes
    (``--loop link_geometry=meshes``): the DH rows' 5 cm capsules leave up to 80 mm of those
    meshes outside (``python studies/panda_capsules.py``)."""
    base = panda_pair()
    capsules = panda_mesh_capsules()
    arms = {
        s: replace(c, name=f"{c.name}.meshes", capsules=capsules) for s, c in dh_arms(base).items()
    }
    return replace(base, name="spatial-meshes", arms=arms)


def dh_arms(pair: ArmPair) -> dict[str, Chain]:
    """The pair's arms as DH chains (what the MJCF written from the rows is made of)."""
    arms = {s: c for s, c in pair.arms.items() if isinstance(c, Chain)}
    if len(arms) != len(pair.arms):
        raise TypeError(f"the {pair.name} pair's arms are not DH chains")
    return arms


PAIRS = {"planar": planar_pair, "spatial": panda_pair, "spatial-meshes": panda_mesh_pair}


def arm_pair(name: str) -> ArmPair:
    return PAIRS[name]()
