"""MJCF models of both arm pairs for the closed loop (:mod:`dualarm.robot.physics_loop`).

Written from the project's own kinematic rows (:mod:`dualarm.robot.models`): every chain
joint a hinge about its body's z axis with the chain's limits, joint damping and armature, and
ONE actuator per joint, a force-limited joint impedance

    τ = sat(k_p (q_c − q) + k_v (q̇_c − q̇), τ_max)    (general actuator, ctrl = q_c + (k_v/k_p) q̇_c)

so the torque limit applies to the sum, as on a real joint controller. Gravity is on; the arms'
own weight is compensated (``gravcomp``), as the Panda's FCI joint controller does; the object
and what the fingers carry are not.

* **Planar pair**: links 0.5 kg (capsules), limits ±30 N·m (a choice; kp 400, kv 20 as the
  replay's servos); the robot on a vertical slide ``lift`` (planar arms cannot raise a load).
  Fingertips hang 0.1 m below the hand, at the object's mid-height; the hand's stem ends above
  the object's top, so only fingertips can touch it.
* **Panda pair**: inertial parameters (mass, centre of mass, inertia about it, in the modified-DH
  link frames) of the identified model of Gaz, Cognetti, Oliva, Robuffo Giordano & De Luca,
  "Dynamic identification of the Franka Emika Panda robot with retrieval of feasible
  parameters using penalty-based optimization", IEEE RA-L 4(4), 2019 (Tables VIII–IX);
  torque limits 87/12 N·m (Franka "Limits for Panda"); joint gains those of Franka's
  ``joint_impedance_example`` (k_p = 600 … 50 N·m/rad, k_v = 50 … 15 N·m·s/rad). The Franka
  Hand as a 0.73 kg palm box; the fingertips on two slides in the hand's approach/finger plane
  at the TCP. The object stands on a pedestal so that its mid-height is the agents' plane;
  the arms lift it by raising the hands (the task height).

Contact classes (contype/conaffinity bits): 1 environment (floor, pedestal, object), 2
fingertips, 4 right arm, 8 left arm. Fingertips touch only the object; arm links touch the
object, the pedestal and the other arm. Every contact other than object–floor/pedestal and
fingertip–object is an unintended collision (:func:`dualarm.robot.physics_loop` checks).
Self-collision within one arm is not modelled (adjacent DH capsules overlap by construction).
"""

from __future__ import annotations

import numpy as np

from dualarm.fields.obstacles import is_circle
from dualarm.robot.chains import Chain
from dualarm.robot.models import ArmPair, dh_arms

TIMESTEP = 0.001  # s, unless the loop's settings say otherwise (physics_hz)
TIP_RADIUS = 0.008
OBJECT_HALF_HEIGHT = 0.05
OBJECT_MASS = 0.3  # kg
FRICTION = 1.0
FINGER_DROP = 0.10  # planar: fingertips this far below the hand
FINGER_KP, FINGER_KV, FINGER_FORCE = 500.0, 5.0, 5.0
FINGER_Z_KP = 2000.0  # the vertical slide carries the object's weight when lifting
FINGER_RAISE = 0.065  # m: tips this far up during the approach clear the object's top
PEDESTAL_RADIUS = 0.07

# Gaz et al. 2019, links 1..7: mass (kg), centre of mass (m), inertia about it
# (Ixx, Ixy, Ixz, Iyy, Iyz, Izz) in kg m², each in its modified-DH link frame
PANDA_MASS = (4.970684, 0.646926, 3.228604, 3.587895, 1.225946, 1.666555, 0.735522)
PANDA_COM = (
    (3.875e-03, 2.081e-03, -4.762e-02),
    (-3.141e-03, -2.872e-02, 3.495e-03),
    (2.7518e-02, 3.9252e-02, -6.6502e-02),
    (-5.317e-02, 1.04419e-01, 2.7454e-02),
    (-1.1953e-02, 4.1065e-02, -3.8437e-02),
    (6.0149e-02, -1.4117e-02, -1.0517e-02),
    (1.0517e-02, -4.252e-03, 6.1597e-02),
)
PANDA_INERTIA = (
    (7.0337e-01, -1.3900e-04, 6.7720e-03, 7.0661e-01, 1.9169e-02, 9.1170e-03),
    (7.9620e-03, -3.9250e-03, 1.0254e-02, 2.8110e-02, 7.0400e-04, 2.5995e-02),
    (3.7242e-02, -4.7610e-03, -1.1396e-02, 3.6155e-02, -1.2805e-02, 1.0830e-02),
    (2.5853e-02, 7.7960e-03, -1.3320e-03, 1.9552e-02, 8.6410e-03, 2.8323e-02),
    (3.5549e-02, -2.1170e-03, -4.0370e-03, 2.9474e-02, 2.2900e-04, 8.6270e-03),
    (1.9640e-03, 1.0900e-04, -1.1580e-03, 4.3540e-03, 3.4100e-04, 5.4330e-03),
    (1.2516e-02, -4.2800e-04, -1.1960e-03, 1.0027e-02, -7.4100e-04, 4.8150e-03),
)
PANDA_TORQUE = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)  # N m
PANDA_KP = (600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0)
PANDA_KV = (50.0, 50.0, 50.0, 50.0, 30.0, 25.0, 15.0)
PANDA_HAND_MASS = 0.73
PLANAR_TORQUE, PLANAR_KP, PLANAR_KV = 30.0, 400.0, 20.0
ARM_BITS = {"right": 4, "left": 8}


def joint_gains(pair: ArmPair) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(k_p, k_v, τ_max)`` per joint of one arm of ``pair``."""
    n = next(iter(pair.arms.values())).n
    if pair.published is not None:  # the published robot's own controller
        pub = pair.published
        return np.array(pub.kp), np.array(pub.kv), np.array(pub.torque)
    if pair.kind == "spatial":
        return np.array(PANDA_KP), np.array(PANDA_KV), np.array(PANDA_TORQUE)
    return np.full(n, PLANAR_KP), np.full(n, PLANAR_KV), np.full(n, PLANAR_TORQUE)


def _quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method)."""
    t = np.trace(R)
    if t > 0:
        s = 2.0 * np.sqrt(t + 1.0)
        q = np.array(
            [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s],
            float,
        )
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        q = np.zeros(4)
        q[0] = (R[k, j] - R[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (R[j, i] + R[i, j]) / s
        q[1 + k] = (R[k, i] + R[i, k]) / s
    return q / np.linalg.norm(q)


def _pose_attr(T: np.ndarray) -> str:
    p, q = T[:3, 3], _quat(T[:3, :3])
    return (
        f'pos="{p[0]:.9g} {p[1]:.9g} {p[2]:.9g}" quat="{q[0]:.9g} {q[1]:.9g} {q[2]:.9g} {q[3]:.9g}"'
    )


def _tf(R: np.ndarray | None = None, p=(0.0, 0.0, 0.0)) -> np.ndarray:
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    T[:3, 3] = p
    return T


def _rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return _tf(np.array([[1, 0, 0], [0, c, -s], [0, s, c]]))


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return _tf(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]))


def _inertial(pair: ArmPair, i: int, child: np.ndarray) -> str:
    if pair.kind == "spatial":
        c, (xx, xy, xz, yy, yz, zz) = PANDA_COM[i], PANDA_INERTIA[i]
        return (
            f'<inertial mass="{PANDA_MASS[i]}" pos="{c[0]} {c[1]} {c[2]}" '
            f'fullinertia="{xx} {yy} {zz} {xy} {xz} {yz}"/>'
        )
    mid = 0.5 * child
    return (
        f'<inertial mass="0.5" pos="{mid[0]:.9g} {mid[1]:.9g} {mid[2]:.9g}" '
        'diaginertia="0.004 0.004 0.0004"/>'
    )


def _finger_bodies(pair: ArmPair, fingers: list[str]) -> str:
    """Fingertip bodies in the hand frame: planar hangs them below the hand (slides x, y of the
    hand frame); the Panda puts them at the TCP, slides along the approach axis (tool z, the
    hand frame's x) and the finger axis (tool y). A third slide (``_z``, up) raises each tip
    above the object's top while the hand approaches (:data:`FINGER_RAISE`)."""
    out = []
    for f in fingers:
        if pair.kind == "spatial":
            pos, ax_x, ax_y, ax_z, rod = "0 0 0", "0 0 1", "0 1 0", "-1 0 0", "-0.04 0 0"
        else:
            pos, ax_x, ax_y, ax_z, rod = (
                f"0 0 -{FINGER_DROP}",
                "1 0 0",
                "0 1 0",
                "0 0 1",
                "0 0 0.05",
            )
        rod_from = "0 0 0"
        out.append(
            f'<body name="{f}" pos="{pos}" gravcomp="1">'
            f'<joint name="{f}_x" type="slide" axis="{ax_x}" range="-0.1 0.1" damping="1"/>'
            f'<joint name="{f}_y" type="slide" axis="{ax_y}" range="-0.1 0.1" damping="1"/>'
            f'<joint name="{f}_z" type="slide" axis="{ax_z}" range="-0.01 0.1" damping="2"/>'
            f'<geom name="{f}_tip" type="sphere" size="{TIP_RADIUS}" rgba="0.9 0.6 0.1 1" '
            f'mass="0.02" friction="{FRICTION} 0.01 0.001" condim="4" contype="2" '
            'conaffinity="0"/>'
            f'<geom type="capsule" fromto="{rod_from} {rod}" size="0.003" rgba="0.6 0.6 0.6 1" '
            'contype="0" conaffinity="0" mass="0.001"/></body>'
        )
    return "".join(out)


def _hand(pair: ArmPair, side: str, fingers: list[str], bits: str, fitted: bool = False) -> str:
    """The palm and the fingertips; with ``fitted`` capsules the palm box only carries the
    hand's mass (the fitted hand capsule, :func:`_fitted_geoms`, is what collides)."""
    hand = pair.hand
    if hand.palm_half is not None:  # Franka Hand: palm box behind the TCP, across the finger axis
        half = " ".join(f"{h:.9g}" for h in hand.palm_half)
        name, touch = (f"{side}_palm_mass", 'contype="0" conaffinity="0"') if fitted else (
            f"{side}_palm", bits)  # fmt: skip
        palm = (
            f'<geom name="{name}" type="box" pos="0 0 {-hand.palm_offset:.9g}" '
            f'size="{half}" rgba="0.9 0.9 0.9 1" mass="{PANDA_HAND_MASS}" {touch}/>'
        )
    else:  # a stem from the hand down to just above the object's top (z = 0.1)
        palm = (
            f'<geom name="{side}_palm" type="capsule" fromto="0 0 0 0 0 -0.035" size="0.006" '
            f'rgba="0.3 0.3 0.3 1" mass="0.05" {bits}/>'
        )
    return palm + _finger_bodies(pair, fingers)


def _link_geom(name: str, child: np.ndarray, radius: float, colour: str, bits: str) -> str:
    """A capsule from the body's origin to its child's (a sphere where they coincide)."""
    if np.linalg.norm(child) < 1e-6:
        shape = f'type="sphere" size="{radius}"'
    else:
        shape = (
            f'type="capsule" fromto="0 0 0 {child[0]:.9g} {child[1]:.9g} {child[2]:.9g}" '
            f'size="{radius}"'
        )
    return f'<geom name="{name}" {shape} rgba="{colour}" {bits} mass="0"/>'


def _fitted_geoms(
    chain: Chain, frame: int, name: str, shift: np.ndarray, colour: str, bits: str
) -> str:
    """The chain's fitted capsules in ``frame`` (:class:`~dualarm.robot.chains.FrameCapsule`),
    moved by ``shift`` into the body's coordinates; the first is called ``name``."""
    out = []
    for k, c in enumerate(cap for cap in chain.capsules if cap.frame == frame):
        a, b = np.asarray(c.a) + shift, np.asarray(c.b) + shift
        ends = " ".join(f"{v:.9g}" for v in (*a, *b))
        label = name if k == 0 else f"{name}_{k}"
        out.append(
            f'<geom name="{label}" type="capsule" fromto="{ends}" size="{c.radius:.9g}" '
            f'rgba="{colour}" {bits} mass="0"/>'
        )
    return "".join(out)


def _link_geoms(chain: Chain, i: int, side: str, child: np.ndarray, colour: str, bits: str) -> str:
    """Link i's collision geoms in its body (DH frame i + 1 less its offset d_i along z): the
    fitted capsules of that frame, or one capsule to the child body's origin."""
    if chain.capsules:
        shift = np.array([0.0, 0.0, chain.joints[i].d])
        return _fitted_geoms(chain, i + 1, f"{side}_g{i + 1}", shift, colour, bits)
    return _link_geom(f"{side}_g{i + 1}", child, chain.link_radius, colour, bits)


def _chain_xml(pair: ArmPair, chain: Chain, side: str, fingers: list[str], colour: str) -> str:
    """Nested bodies: body i = the DH frame i (after joint i's constant part), hinge about z."""
    own, other = ARM_BITS[side], ARM_BITS["left" if side == "right" else "right"]
    bits = f'contype="{own}" conaffinity="{other}"'
    out, close = [], []
    d_prev = 0.0
    for i, j in enumerate(chain.joints):
        C = (chain.base if i == 0 else _tf(p=(0, 0, d_prev))) @ _rx(j.alpha) @ _tf(p=(j.a, 0, 0))
        C = C @ _rz(j.theta0)
        nxt = chain.joints[i + 1] if i + 1 < chain.n else None
        child = (
            _tf(p=(0, 0, j.d)) @ _rx(nxt.alpha) @ _tf(p=(nxt.a, 0, 0))
            if nxt is not None
            else _tf(p=(0, 0, j.d)) @ chain.tool @ _tf(p=(0, 0, -pair.hand.reach))
        )[:3, 3]
        out.append(
            f'<body name="{side}_link{i + 1}" {_pose_attr(C)} gravcomp="1">'
            f"{_inertial(pair, i, child)}"
            f'<joint name="{side}_j{i + 1}" type="hinge" axis="0 0 1" limited="true" '
            f'range="{j.lower:.9g} {j.upper:.9g}" damping="0.5" armature="0.05"/>'
            f"{_link_geoms(chain, i, side, child, colour, bits)}"
        )
        close.append("</body>")
        d_prev = j.d
    T_tool = _tf(p=(0, 0, d_prev)) @ chain.tool
    hand = (
        f'<body name="{side}_hand" {_pose_attr(T_tool)} gravcomp="1">'
        f'<site name="{side}_tcp" size="0.006" rgba="1 1 0 1"/>'
        f"{_hand(pair, side, fingers, bits, fitted=bool(chain.capsules))}"
        f"{_fitted_geoms(chain, -1, f'{side}_palm', np.zeros(3), colour, bits)}</body>"
    )
    return "".join(out) + hand + "".join(close[::-1])


def object_height(pair: ArmPair) -> float:
    """Height of the object's centre: its mid-height at the fingertips."""
    if pair.kind == "spatial":
        return pair.task.height
    return pair.task.height - FINGER_DROP


def object_geom(ob) -> tuple[str, str]:
    """The grasped object's geom (named ``object``, about its body at ``ob.centre()``) and the
    asset it needs: a circle's cylinder, or for another planar shape the upright prism on its
    outline, a convex mesh (MuJoCo takes the hull of its vertices: exact for the convex box and
    capsule, to the outline's 96 points); the object's mid-height is the fingertips'."""
    common = (
        f'mass="{OBJECT_MASS}" rgba="0.2 0.4 0.9 0.8" friction="{FRICTION} 0.01 0.001" '
        'condim="4" contype="1" conaffinity="15"'
    )
    if is_circle(ob):
        size = f'size="{ob.radius:.9g} {OBJECT_HALF_HEIGHT}"'
        return f'<geom name="object" type="cylinder" {size} {common}/>', ""
    rim = ob.outline(96)[:-1, :2] - ob.centre()
    vertices = " ".join(
        f"{x:.9g} {y:.9g} {z:.9g}"
        for z in (-OBJECT_HALF_HEIGHT, OBJECT_HALF_HEIGHT)
        for x, y in rim
    )
    asset = f'<mesh name="object" vertex="{vertices}"/>'
    return f'<geom name="object" type="mesh" mesh="object" {common}/>', asset


def build_loop_mjcf(
    pair: ArmPair, fingers: dict[str, list[str]], ob, timestep: float = TIMESTEP,
    arms: bool = True,
) -> str:  # fmt: skip
    """The MJCF text: both arms of ``pair``, fingertips ``fingers`` (side → body names), the
    object ``ob`` (a planar shape: :func:`object_geom`) and what it stands on; MuJoCo steps
    ``timestep`` seconds. Without ``arms``, the scene alone (a published robot's model is
    attached to it: :mod:`dualarm.robot.model_plant`)."""
    centre = ob.centre()
    geom, mesh = object_geom(ob)
    colours = {"right": "0.85 0.2 0.2 1", "left": "0.2 0.6 0.2 1"}
    chains = dh_arms(pair) if arms else {}
    arms_xml = "".join(
        _chain_xml(pair, chains[s], s, fingers.get(s, []), colours[s]) for s in chains
    )
    kp, kv, tau = joint_gains(pair)
    acts = []
    for s, chain in chains.items():
        for i in range(chain.n):
            acts.append(
                f'<general name="{s}_a{i + 1}" joint="{s}_j{i + 1}" biastype="affine" '
                f'gainprm="{kp[i]}" '
                f'biasprm="0 {-kp[i]} {-kv[i]}" forcerange="{-tau[i]} {tau[i]}" '
                'forcelimited="true"/>'
            )
        for f in fingers.get(s, []):
            for ax in "xy":
                acts.append(
                    f'<general name="{f}_a{ax}" joint="{f}_{ax}" biastype="affine" '
                    f'gainprm="{FINGER_KP}" '
                    f'biasprm="0 {-FINGER_KP} {-FINGER_KV}" '
                    f'forcerange="-{FINGER_FORCE} {FINGER_FORCE}" forcelimited="true"/>'
                )
            acts.append(
                f'<position name="{f}_az" joint="{f}_z" kp="{FINGER_Z_KP}" kv="20" '
                'forcerange="-20 20" forcelimited="true"/>'
            )
    z_obj = object_height(pair)
    stand = ""
    if pair.kind == "spatial":
        top = z_obj - OBJECT_HALF_HEIGHT
        stand = (
            f'<geom name="pedestal" type="cylinder" pos="{centre[0]:.9g} {centre[1]:.9g} '
            f'{top / 2:.9g}" size="{PEDESTAL_RADIUS} {top / 2:.9g}" rgba="0.5 0.45 0.4 1" '
            'contype="1" conaffinity="13"/>'
        )
        robot_open, robot_close = '<body name="robot">', "</body>"
    else:
        (x0, y0, z0), (x1, y1, _) = (pair.arms[s].base[:3, 3] for s in pair.arms)
        robot_open = (
            '<body name="robot" gravcomp="1"><joint name="lift" type="slide" axis="0 0 1" '
            'range="0 0.2"/><geom type="capsule" fromto='
            f'"{x0:.9g} {y0:.9g} {z0:.9g} {x1:.9g} {y1:.9g} {z0:.9g}" size="0.03" '
            'rgba="0.5 0.5 0.5 1" contype="0" conaffinity="0" mass="2"/>'
        )
        robot_close = "</body>"
        acts.append('<position name="lift" joint="lift" kp="2000" kv="200"/>')
    return f"""<mujoco model="dualarm_loop_{pair.name}">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{timestep:.9g}" gravity="0 0 -9.81" cone="elliptic" impratio="10"/>
  <visual><global offwidth="800" offheight="600"/></visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".85 .85 .8" rgb2=".75 .75 .7"
      width="300" height="300"/>
    <material name="floor" texture="grid" texrepeat="8 8"/>
    {mesh}
  </asset>
  <worldbody>
    <light pos="0 0.3 2.5" dir="0 0 -1" diffuse="0.8 0.8 0.8"/>
    <geom name="floor" type="plane" size="1.5 1.5 0.05" material="floor"
      friction="{FRICTION} 0.01 0.001" contype="1" conaffinity="1"/>
    {stand}
    <body name="object" pos="{centre[0]:.9g} {centre[1]:.9g} {z_obj:.9g}">
      <freejoint name="object"/>
      {geom}
    </body>
    {robot_open}{arms_xml}{robot_close}
  </worldbody>
  <actuator>{"".join(acts)}</actuator>
</mujoco>"""


__all__ = [
    "ARM_BITS", "FINGER_RAISE", "TIMESTEP", "TIP_RADIUS", "build_loop_mjcf", "joint_gains",
    "object_height",
]  # fmt: skip
