"""Damped least-squares resolved-rate control of an arm along an end-effector agent's path.

At every control step (period ``dt``) with task rows ``S`` (planar: x, y, ω_z; spatial: all six)

    e   = S [p_d − p;  e_o(R, R_d)]                       pose error to the ideal agent path
    v   = S [v_d; ω_d] + K e                               feed-forward command + feedback
    λ²  = λ_max² (1 − (w / w_0)²)  if w < w_0, else 0      adaptive damping, w = √det(J Jᵀ)
    J#  = Jᵀ (J Jᵀ + λ² I)⁻¹                               damped least squares (Nakamura 1986)
    q̇   = J# v + (I − J# J) k_0 ∇H(q),  H = −½ Σ ((q_i − q̄_i) / (q⁺_i − q⁻_i))²
    q̇  ← q̇ / max(1, max_i |q̇_i| / q̇_max,i)               velocity limits, direction kept
    q   ← clip(q + dt q̇, q⁻, q⁺)                           hard joint limits

with ``v_d = u' (cos θ, sin θ, 0)`` and ``ω_d = (0, 0, ω')`` the agent's command (u along its
heading, ω about the vertical), time-scaled by :func:`retime` so the arm can follow it. The
null-space term (Liégeois 1977) pulls redundant joints to mid-range; damping (Chiaverini 1997)
switches on only near singularities, so it costs no accuracy elsewhere.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import jax
import jax.numpy as jnp
import numpy as np

from dualarm.angles import wrap_angle
from dualarm.robot.chains import SerialArm, orientation_error, rot_z
from dualarm.robot.small_spd import spd_det, spd_solve


@dataclass(frozen=True)
class RateParams:
    gain: float = 20.0  # K (1/s), position and orientation
    damping_max: float = 0.04  # λ_max
    w0: float = 0.02  # manipulability below which damping switches on
    null_gain: float = 10.0  # k_0 (1/s)
    dt: float = 0.002  # control period (s)


# --------------------------------------------------------------------------------------------
# The agent path, time-scaled for an arm


@dataclass(frozen=True)
class Reference:
    """The ideal agent paths resampled on the control grid: ``t`` (N,), ``pose`` (N, A, 3) as
    (x, y, θ), ``command`` (N, A, 2) as (u', ω'), and ``t_agent`` (N,) the agents' own time."""

    t: np.ndarray
    pose: np.ndarray
    command: np.ndarray
    t_agent: np.ndarray


def retime(
    t: np.ndarray,
    pose: np.ndarray,
    command: np.ndarray,
    *,
    v_max: float,
    w_max: float,
    dt: float,
    settle: float = 0.5,
    accel: float = 2.0,
) -> Reference:
    """Slow the agents (pose (T, A, 3), command (T, A, 2)) down to at most ``v_max`` (m/s) and
    ``w_max`` (rad/s), keeping their paths.

    Scaling u and ω by the same factor only reparametrizes time along a unicycle's path, so
    each recorded interval is stretched to ``max(Δt, |Δq| / v_max, |Δθ| / w_max)`` (the largest
    over the agents, which share one clock) and the commands are scaled by ``Δt / duration``.
    Leaving the start, the limits grow as √(2 a s) (a = ``accel`` m/s², and 10 a rad/s² for
    turning), so the arms are not asked for a velocity step. The last poses are held
    ``settle`` seconds."""
    theta = np.unwrap(pose[..., 2], axis=0)
    dt_k = np.diff(t)
    ds = np.hypot(np.diff(pose[..., 0], axis=0), np.diff(pose[..., 1], axis=0)).max(axis=1)
    dth = np.abs(np.diff(theta, axis=0)).max(axis=1)
    # from rest the speed limits ramp up as √(2 a s): a soft start instead of a velocity step
    s_mid = np.cumsum(ds) - 0.5 * ds
    th_mid = np.cumsum(dth) - 0.5 * dth
    v_allow = np.minimum(v_max, np.sqrt(2 * accel * s_mid) + 1e-3)
    w_allow = np.minimum(w_max, np.sqrt(2 * accel * th_mid / 0.1) + 1e-3)
    dur = np.maximum.reduce([dt_k, ds / v_allow, dth / w_allow])
    tau_k = np.concatenate([[0.0], np.cumsum(dur)])
    tau = np.arange(0.0, tau_k[-1] + settle, dt)
    t_agent = np.interp(tau, tau_k, t)
    seg = np.clip(np.searchsorted(tau_k, tau, side="right") - 1, 0, len(dur) - 1)
    ratio = np.where(tau <= tau_k[-1], dt_k[seg] / dur[seg], 0.0)
    interp = lambda series: np.stack(  # noqa: E731
        [np.interp(tau, tau_k, series[:, a]) for a in range(series.shape[1])], axis=1
    )
    ref_pose = np.stack([interp(pose[..., 0]), interp(pose[..., 1]), interp(theta)], axis=2)
    # an agent that does not move over an interval (e.g. held while fingers close) commands 0
    still = (np.abs(np.diff(pose[..., :2], axis=0)).max(axis=2) == 0) & (
        np.diff(theta, axis=0) == 0
    )
    held = np.where(tau[:, None] <= tau_k[-1], still[seg], True)
    cmd = np.stack([interp(command[..., 0]), interp(command[..., 1])], axis=2)
    cmd = cmd * (ratio[:, None] * ~held)[:, :, None]
    return Reference(t=tau, pose=ref_pose, command=cmd, t_agent=t_agent)


# --------------------------------------------------------------------------------------------
# The task of one arm: where the planar pose (x, y, θ) puts the tool


@dataclass(frozen=True)
class Task:
    """Rows of the 6-D twist that are controlled, the task plane's height and the tool
    orientation at heading 0 (``R_d = R_z(θ) R0``)."""

    rows: tuple[int, ...]
    height: float
    R0: np.ndarray

    def target(self, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions (N, 3) and orientations (N, 3, 3) for planar poses (N, 3)."""
        p = np.stack([pose[:, 0], pose[:, 1], np.full(len(pose), self.height)], axis=1)
        R = np.stack([rot_z(th) @ self.R0 for th in pose[:, 2]])
        return p, R

    def twist(self, pose: np.ndarray, command: np.ndarray) -> np.ndarray:
        """The agent's command as a world twist (N, 6): ``[u cos θ, u sin θ, 0, 0, 0, ω]``."""
        c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
        z = np.zeros(len(pose))
        return np.stack([command[:, 0] * c, command[:, 0] * s, z, z, z, command[:, 1]], axis=1)


CHUNK = 500  # the loop is compiled for chunks of this many steps (one compile per geometry)


def _params_vector(chain: SerialArm, params: RateParams) -> tuple[np.ndarray, ...]:
    gains = np.array([params.gain, params.damping_max, params.w0, params.null_gain, params.dt])
    return gains, chain.lower, chain.upper, chain.velocity


@cache
def _step_fn(key: tuple, task_rows: tuple[int, ...]):
    """The control step for one chain geometry; gains and limits are runtime arguments, so
    changing them (or the reference length) never recompiles."""
    chain = _GEOMETRY[key]
    rows = np.array(task_rows)
    eye_t, eye_n = np.eye(len(rows)), np.eye(chain.n)

    def resolve(q, ref, pv):
        """``(T, J, J#, w, λ², q̇)``: the pose, the task rows of the Jacobian, their damped
        pseudo-inverse, manipulability, damping and the (speed-scaled) joint rates."""
        (gain, lam_max, w0, k0, _), lo, hi, vmax = pv
        p_d, R_d, v_ff = ref
        T = chain.fk(q)
        J6 = chain.jacobian(q)
        e6 = jnp.concatenate([p_d - T[:3, 3], orientation_error(T[:3, :3], R_d)])
        J, e = J6[rows], e6[rows]
        v = v_ff[rows] + gain * e
        JJt = J @ J.T
        w = jnp.sqrt(spd_det(JJt))  # manipulability(J), sharing the product
        lam2 = jnp.where(w < w0, lam_max**2 * (1 - (w / w0) ** 2), 0.0)
        Jd = J.T @ spd_solve(JJt + lam2 * eye_t, eye_t)
        grad_H = -(q - 0.5 * (lo + hi)) / (hi - lo) ** 2
        qdot = Jd @ v + (eye_n - Jd @ J) @ (k0 * grad_H)
        qdot = qdot / jnp.maximum(1.0, jnp.max(jnp.abs(qdot) / vmax))
        return T, J, Jd, w, lam2, qdot

    def step(q, ref, pv):
        T, _, _, w, lam2, qdot = resolve(q, ref, pv)
        (*_, dt), lo, hi, _ = pv
        q_next = jnp.clip(q + dt * qdot, lo, hi)
        return q_next, (q, T, w, lam2, qdot)

    return step, resolve


_GEOMETRY: dict[tuple, SerialArm] = {}


def _key(chain: SerialArm) -> tuple:
    k = chain.geometry_key()
    _GEOMETRY.setdefault(k, chain)
    return k


@cache
def _chunk_runner(key: tuple, task_rows: tuple[int, ...]):
    step, _ = _step_fn(key, task_rows)

    @jax.jit
    def run(q0, p_d, R_d, v_ff, pv):
        return jax.lax.scan(lambda q, ref: step(q, ref, pv), q0, (p_d, R_d, v_ff))

    return run


def rate_step(chain: SerialArm, task: Task, params: RateParams):
    """One control step ``(q, (p_d, R_d, twist)) → (q_next, (q, T, w, λ², q̇))`` (jittable)."""
    step, _ = _step_fn(_key(chain), task.rows)
    pv = _params_vector(chain, params)
    return lambda q, ref: step(q, ref, pv)


def rate_terms(chain: SerialArm, task: Task, params: RateParams):
    """The resolved rate without the integration, ``(q, (p_d, R_d, twist)) → (T, J, J#, w, λ²,
    q̇)`` (jittable): for a loop that also needs the Jacobian and its pseudo-inverse."""
    _, resolve = _step_fn(_key(chain), task.rows)
    pv = _params_vector(chain, params)
    return lambda q, ref: resolve(q, ref, pv)


def _run_loop(chain: SerialArm, task: Task, params: RateParams, q0, p_d, R_d, v_ff):
    run = _chunk_runner(_key(chain), task.rows)
    pv = _params_vector(chain, params)
    n = len(p_d)
    pad = (-n) % CHUNK
    if pad:  # hold the last reference; the padded steps are dropped
        p_d, R_d = (
            np.concatenate([p_d, p_d[-1:].repeat(pad, 0)]),
            np.concatenate([R_d, R_d[-1:].repeat(pad, 0)]),
        )
        v_ff = np.concatenate([v_ff, np.zeros((pad, 6))])
    outs, q = [], np.asarray(q0, float)
    for c in range(0, n + pad, CHUNK):
        sl = slice(c, c + CHUNK)
        q, out = run(q, p_d[sl], R_d[sl], v_ff[sl], pv)
        outs.append(jax.device_get(out))
    return tuple(np.concatenate([o[i] for o in outs])[:n] for i in range(5))


@dataclass(frozen=True)
class Tracking:
    """One arm along one reference: joints (N, n), tool poses (N, 4, 4), the actual planar
    pose (N, 3), errors to the ideal path, manipulability and damping (N,)."""

    q: np.ndarray
    T: np.ndarray
    pose: np.ndarray
    position_error: np.ndarray
    orientation_error: np.ndarray
    manipulability: np.ndarray
    damping: np.ndarray
    qdot: np.ndarray


def track(
    chain: SerialArm,
    task: Task,
    params: RateParams,
    q0: np.ndarray,
    pose: np.ndarray,
    command: np.ndarray,
) -> Tracking:
    """Run the resolved-rate loop from ``q0`` along one agent's ``pose`` (N, 3) and
    ``command`` (N, 2) (a column of a :class:`Reference`)."""
    p_d, R_d = task.target(pose)
    v_ff = task.twist(pose, command)
    q, T, w, lam2, qdot = _run_loop(chain, task, params, q0, p_d, R_d, v_ff)
    return measure(task, pose, q, T, w, lam2, qdot)


def measure(task, ideal, q, T, w, lam2, qdot) -> Tracking:
    heading_axis = task.R0.T @ np.array([1.0, 0.0, 0.0])  # tool axis that points along θ
    fwd = T[:, :3, :3] @ heading_axis
    pose = np.stack([T[:, 0, 3], T[:, 1, 3], np.arctan2(fwd[:, 1], fwd[:, 0])], axis=1)
    p_d, R_d = task.target(ideal)
    pos_err = np.linalg.norm(T[:, :3, 3] - p_d, axis=1)
    E = np.einsum("nij,nkj->nik", R_d, T[:, :3, :3])  # R_d Rᵀ: the rotation still to go
    sin_ang = 0.5 * np.linalg.norm(
        np.stack([E[:, 2, 1] - E[:, 1, 2], E[:, 0, 2] - E[:, 2, 0], E[:, 1, 0] - E[:, 0, 1]]),
        axis=0,
    )
    ori_err = np.arctan2(sin_ang, (np.trace(E, axis1=1, axis2=2) - 1) / 2)
    if task.rows == (0, 1, 5):  # planar: the heading error is the whole orientation error
        ori_err = np.abs(wrap_angle(ideal[:, 2] - pose[:, 2]))
    return Tracking(q, T, pose, pos_err, np.asarray(ori_err), w, np.sqrt(lam2), qdot)
