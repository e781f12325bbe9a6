"""Serial kinematic chains from one definition: modified (Craig) Denavit–Hartenberg rows.

Joint ``i`` contributes ``T_i = Rot_x(α_{i-1}) Trans_x(a_{i-1}) Rot_z(θ_i + θ0_i) Trans_z(d_i)``,
all revolute about the local z axis. The chain's pose is ``base · T_1 ⋯ T_n · tool``.

Forward kinematics is written once, in ``jax.numpy``; the geometric Jacobian is its derivative
by ``jax.jacfwd`` (linear rows ``∂p/∂q``, angular rows ``vee(∂R/∂q_i Rᵀ)``), so the Jacobian can
never disagree with the kinematics it differentiates (tests check it against finite differences).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import jax
import jax.numpy as jnp
import numpy as np

from dualarm.config import computes_in_float64
from dualarm.robot.small_spd import spd_det


@dataclass(frozen=True)
class FrameCapsule:
    """A link capsule fixed in one of a chain's frames — ``frame`` indexes
    :meth:`JointRanges.frames` (1 … n the links' frames, −1 the tool) — from ``a`` to ``b``
    (in that frame) with ``radius``: a collision model fitted to a robot's published geometry
    (:func:`dualarm.robot.models.panda_mesh_pair`) instead of the DH rows' link segments."""

    frame: int
    a: tuple[float, float, float]
    b: tuple[float, float, float]
    radius: float


@dataclass(frozen=True)
class Joint:
    """One modified-DH row: ``a``/``alpha`` of the previous link, ``d`` and offset ``theta0``."""

    a: float
    alpha: float
    d: float
    theta0: float = 0.0
    lower: float = -np.pi
    upper: float = np.pi
    velocity: float = 2.0  # rad/s


def transform(
    R: np.ndarray | None = None, p: tuple[float, float, float] = (0.0, 0.0, 0.0)
) -> np.ndarray:
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    T[:3, 3] = p
    return T


def rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class JointRanges:
    """What every serial chain says of its ``joints`` (each with ``lower``/``upper``): their
    count and position limits (DH rows here, a model's joints in ``model_chains``)."""

    joints: tuple

    @property
    def n(self) -> int:
        return len(self.joints)

    @property
    def lower(self) -> np.ndarray:
        return np.array([j.lower for j in self.joints])

    @property
    def upper(self) -> np.ndarray:
        return np.array([j.upper for j in self.joints])

    def frames(self, q: jax.Array | np.ndarray) -> jnp.ndarray:
        """World poses (…, 4, 4): the base, the chain's frames, the tool last."""
        raise NotImplementedError

    @computes_in_float64
    def fk(self, q: jax.Array | np.ndarray) -> jnp.ndarray:
        """The tool pose (4, 4) in the world."""
        return self.frames(q)[-1]

    @computes_in_float64
    def jacobian(self, q: jax.Array | np.ndarray) -> jnp.ndarray:
        """Geometric Jacobian (6, n): ``[ṗ; ω] = J q̇``, by forward-mode autodiff of :meth:`fk`."""
        return geometric_jacobian(self.fk, jnp.asarray(q, dtype=float))


class SerialArm(Protocol):
    """What the closed loop, the resolved rate and the reachability check use of an arm: a DH
    :class:`Chain`, or a chain read from a robot's model file
    (:class:`dualarm.robot.model_chains.ModelChain`)."""

    @property
    def name(self) -> str: ...
    @property
    def joints(self) -> tuple: ...
    @property
    def n(self) -> int: ...
    @property
    def lower(self) -> np.ndarray: ...
    @property
    def upper(self) -> np.ndarray: ...
    @property
    def velocity(self) -> np.ndarray: ...
    @property
    def base(self) -> np.ndarray: ...
    @property
    def link_radius(self) -> float: ...
    @property
    def capsules(self) -> tuple[FrameCapsule, ...]: ...

    def frames(self, q: jax.Array | np.ndarray) -> jnp.ndarray: ...
    def fk(self, q: jax.Array | np.ndarray) -> jnp.ndarray: ...
    def jacobian(self, q: jax.Array | np.ndarray) -> jnp.ndarray: ...
    def geometry_key(self) -> tuple: ...


@dataclass(frozen=True, eq=False)  # hashed by identity: compiled code is cached per chain
class Chain(JointRanges):
    name: str
    joints: tuple[Joint, ...]
    base: np.ndarray = field(default_factory=lambda: np.eye(4))  # world ← joint-0 frame
    tool: np.ndarray = field(default_factory=lambda: np.eye(4))  # last frame ← tool point
    link_radius: float = 0.03  # for drawing and the MuJoCo capsules
    # the collision model's capsules; empty: one per DH link segment, of link_radius
    capsules: tuple[FrameCapsule, ...] = ()

    @property
    def velocity(self) -> np.ndarray:
        return np.array([j.velocity for j in self.joints])

    def geometry_key(self) -> tuple:
        """What its kinematics depend on (compiled code is shared by equal geometries)."""
        rows = tuple((j.a, j.alpha, j.d, j.theta0) for j in self.joints)
        return (rows, self.base.tobytes(), self.tool.tobytes())

    def _dh(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        rows = np.array([(j.a, j.alpha, j.d, j.theta0) for j in self.joints])
        return rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3]

    @computes_in_float64
    def joint_transforms(self, q: jax.Array | np.ndarray) -> list[jnp.ndarray]:
        """``T_i(q_i)`` of every joint (the modified-DH row, above)."""
        a, alpha, d, theta0 = self._dh()
        q = jnp.asarray(q, dtype=float)  # float64: a float32 q is the caller's precision only
        out = []
        for i in range(self.n):
            ca, sa = np.cos(alpha[i]), np.sin(alpha[i])
            th = q[i] + theta0[i]
            ct, st = jnp.cos(th), jnp.sin(th)
            out.append(
                jnp.array(
                    [
                        [ct, -st, 0.0, a[i]],
                        [st * ca, ct * ca, -sa, -sa * d[i]],
                        [st * sa, ct * sa, ca, ca * d[i]],
                        [0.0, 0.0, 0.0, 1.0],
                    ]
                )
            )
        return out

    @computes_in_float64
    def frames(self, q: jax.Array | np.ndarray) -> jnp.ndarray:
        """World poses (n + 2, 4, 4): base, every joint frame, then the tool point."""
        T = jnp.asarray(self.base)
        out = [T]
        for Ti in self.joint_transforms(q):
            T = T @ Ti
            out.append(T)
        out.append(T @ jnp.asarray(self.tool))
        return jnp.stack(out)


def geometric_jacobian(fk, q: jnp.ndarray) -> jnp.ndarray:
    """The geometric Jacobian (6, n) of the pose map ``fk`` (q ↦ 4×4) at ``q``: linear rows
    ``∂p/∂q``, angular rows ``vee(∂R/∂q_i Rᵀ)``, by forward-mode autodiff (any chain's)."""
    T = fk(q)
    dT = jax.jacfwd(fk)(q)  # (4, 4, n)
    Jv = dT[:3, 3, :]
    W = jnp.einsum("ijn,kj->nik", dT[:3, :3, :], T[:3, :3])  # ∂R/∂q_n Rᵀ, skew
    Jw = jnp.stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]])
    return jnp.concatenate([Jv, Jw], axis=0)


def orientation_error(R: jnp.ndarray, R_d: jnp.ndarray) -> jnp.ndarray:
    """``e_o = ½ Σ_k r_k × r_dk`` (columns of R and R_d; Siciliano et al. 2009, eq. 3.85):
    equal to ``sin(angle)·axis`` of ``R_d Rᵀ``, the rotation still to go, in the world frame."""
    return 0.5 * jnp.sum(jnp.cross(R.T, R_d.T), axis=0)


def manipulability(J: jnp.ndarray) -> jnp.ndarray:
    """Yoshikawa's measure ``w = √det(J Jᵀ)`` of the task rows ``J``."""
    return jnp.sqrt(spd_det(J @ J.T))
