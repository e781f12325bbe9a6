"""The two feedback laws of Chapter 4 for unicycle agents, and a named variant of the first.

Each law maps the poses P (N, 3) to inputs ``(u, ω)`` and a branch code, computing agent i's
input only from ∂φ_i/∂p_i, its own goal and the others' poses (the decentralization of
Section 3.1). Signs and Δ are evaluated on the well-scaled bracket (same sign as ∇φ).

Branch codes (recorded in trajectories):
    0 — (4.4b) first branch, ``ω = K_ω (θ_nh − θ)`` (Δ < 0)
    1 — (4.4b) second branch, ``ω = −K_ω ∂φ/∂θ`` (Δ ≥ 0)
    2 — first law (4.1), which has no branch
    3, 4 — the hybrid law (:mod:`dualarm.laws.hybrid`): drive along the field, arrive (turn to θ_d)
"""

from __future__ import annotations

from typing import Literal, NamedTuple, get_args

import jax
import jax.numpy as jnp

from dualarm.angles import cos_sin, thesis_sign, wrap_angle
from dualarm.fields.dipolar import DipolarSystem, OwnGradient, own_gradients
from dualarm.laws.heading import ThetaNhReading, desired_heading
from dualarm.laws.hybrid import BRANCH_ARRIVE, BRANCH_DRIVE, hybrid_law

LawName = Literal["first", "first-z", "second", "hybrid"]
LAWS: tuple[str, ...] = get_args(LawName)
BRANCH_TURN_TO_HEADING, BRANCH_DESCEND_THETA, BRANCH_NONE = 0, 1, 2
BRANCH_NAMES = {
    BRANCH_TURN_TO_HEADING: "turn_to_heading",
    BRANCH_DESCEND_THETA: "descend_theta",
    BRANCH_NONE: "first_law",
    BRANCH_DRIVE: "drive",
    BRANCH_ARRIVE: "arrive",
}


class LawOutput(NamedTuple):
    u: jax.Array  # (N,) forward speed
    omega: jax.Array  # (N,) turn rate
    branch: jax.Array  # (N,) int branch code
    theta_nh: jax.Array  # (N,) desired heading
    field: OwnGradient


def heading_error(theta_nh: jax.Array, theta: jax.Array) -> jax.Array:
    """``wrap(θ_nh − θ) ∈ (−π, π]``: the wrapped heading error used in (4.1b), (4.4b), (4.5)."""
    return wrap_angle(theta_nh - theta)


def first_law(sys: DipolarSystem, f: OwnGradient, P: jax.Array, theta_nh, with_z: bool):
    """(4.1): ``u = −K_u sgn(S_ii) Q_i``, ``ω = −K_ω sgn(∂φ_i/∂θ_i) |θ_nh − (θ_i − θ_di)|``.

    θ_nh here is absolute (see :func:`desired_heading`), so the relative heading error of (4.1b)
    is ``wrap(θ_nh − θ_i)``. ``with_z=True`` is the variant ``first-z``: the speed magnitude
    ``K_u Q_i`` is replaced by ``Z_i`` of (4.6), which keeps the agent moving where φ is flat.
    """
    g = f.grad
    cos_t, sin_t = cos_sin(P[:, 2])
    s_sign = thesis_sign(f.bracket[:, 0] * cos_t + f.bracket[:, 1] * sin_t)
    speed = speed_magnitude(sys, g, P, f.goal) if with_z else sys.Ku * (g[:, 0] ** 2 + g[:, 1] ** 2)
    u = -s_sign * speed
    omega = -sys.Kw * thesis_sign(f.bracket[:, 2]) * jnp.abs(heading_error(theta_nh, P[:, 2]))
    return u, omega, jnp.full(P.shape[0], BRANCH_NONE)


def speed_magnitude(sys: DipolarSystem, g: jax.Array, P: jax.Array, goal: jax.Array):
    """``Z_i = K_u ((∂φ/∂x)² + (∂φ/∂y)²) + K_z ((x − x_d)² + (y − y_d)²)`` (4.6)."""
    dist_sq = (P[:, 0] - goal[:, 0]) ** 2 + (P[:, 1] - goal[:, 1]) ** 2
    return sys.Ku * (g[:, 0] ** 2 + g[:, 1] ** 2) + sys.Kz * dist_sq


def second_law(sys: DipolarSystem, f: OwnGradient, P: jax.Array, theta_nh):
    """(4.4)–(4.6): ``u = −sgn(S_ii) Z_i``; ω switches on the sign of Δ_i.

    ``Δ_i = K_ω (∂φ_i/∂θ_i)(θ_nh − θ_i) − |S_ii| Z_i`` (4.5) is a positive multiple of the same
    expression on the bracket, so its sign is taken there.
    """
    g = f.grad
    cos_t, sin_t = cos_sin(P[:, 2])
    s_bracket = f.bracket[:, 0] * cos_t + f.bracket[:, 1] * sin_t
    z = speed_magnitude(sys, g, P, f.goal)
    err = heading_error(theta_nh, P[:, 2])
    delta_bracket = sys.Kw * f.bracket[:, 2] * err - jnp.abs(s_bracket) * z
    turn = delta_bracket < 0
    omega = jnp.where(turn, sys.Kw * err, -sys.Kw * g[:, 2])
    u = -thesis_sign(s_bracket) * z
    branch = jnp.where(turn, BRANCH_TURN_TO_HEADING, BRANCH_DESCEND_THETA)
    return u, omega, branch


def feedback(
    sys: DipolarSystem, P: jax.Array, law: LawName = "second", reading: ThetaNhReading = "dipole"
) -> LawOutput:
    """Inputs of every agent under ``law`` ("first", "first-z", "second" or "hybrid").

    The thesis's laws are clipped to ``|u| ≤ u_max``, ``|ω| ≤ ω_max`` (a no-op at the default
    inf, so the reproduction is unchanged); the hybrid law saturates smoothly itself. For the
    hybrid law ``field`` is the field it steers on (:func:`~dualarm.laws.hybrid.steering_system`).
    """
    if law == "hybrid":
        u, omega, branch, theta_nh, f = hybrid_law(sys, P)
        return LawOutput(u=u, omega=omega, branch=branch, theta_nh=theta_nh, field=f)
    f = own_gradients(sys, P)
    theta_nh = desired_heading(f.bracket, P, f.goal, reading)
    if law == "second":
        u, omega, branch = second_law(sys, f, P, theta_nh)
    elif law in ("first", "first-z"):
        u, omega, branch = first_law(sys, f, P, theta_nh, with_z=law == "first-z")
    else:
        raise ValueError(f"law must be one of {LAWS}, got {law!r}")
    u = jnp.clip(u, -sys.u_max, sys.u_max)
    omega = jnp.clip(omega, -sys.omega_max, sys.omega_max)
    return LawOutput(u=u, omega=omega, branch=branch, theta_nh=theta_nh, field=f)
