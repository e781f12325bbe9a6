"""The hybrid law: the thesis's dipolar field, followed so that the agents arrive from anywhere.

Not in the thesis. Designed from where the second law (4.4) stalls from random starts
(docs/convergence.md): chattering of ``u = −sgn(S) Z`` on the sliding set ``S_ii = 0``, the
Δ switch holding θ near θ_d while ∇_q φ is not zero, spurious critical points of ∇_q φ made by
the heading term ``λ (θ − θ_d)²`` of γ (an agent that has turned a full circle carries
``λ (2π)²`` in γ, which inflates the repulsion), and the ridge of the pseudo-obstacle (3.3),
where θ_nh flips by π.

For agent i, from its own pose, its goal (a follower's from the sensed pose of its source) and
the sensed positions of the others and the obstacles — the decentralization of Section 3.1:

* **The field it steers on** is φ_i of (3.2)–(3.6) with ``λ = 0`` (its position slice: the heading
  is steered by the law itself) and the dipole weight ``h`` scaled by ``dipole``
  (:func:`steering_system`). Its direction is the bracket ``∇γ − (γ/k) ∇ log(H G)``.
* **Speed**: the projection of the descent direction on the heading,
  ``u_i = −v_i ĝ_i·(cos θ_i, sin θ_i)`` with ``ĝ = ∇_q φ_i / |∇_q φ_i|`` and
  ``v_i = sat(K_v ‖q_i − q_di‖, u_max)``: smooth in the heading (no ±Z chattering on
  ``S = 0``), bounded, and ``S_ii u_i ≤ 0`` always (own motion never climbs φ_i).
* **Heading**, drive mode: ``ω_i = sat(K_ω e_i, ω_max)`` with ``e_i`` the heading error to the
  *axis* of θ_nh (4.7), folded into (−π/2, π/2]: the agent drives along the field line forwards
  or backwards, whichever is nearer, so the flip of θ_nh on the dipole's ridge does not move
  its target. Arrive mode (``‖q_i − q_di‖ < arrive_radius``): ``e_i = wrap(θ_di − θ_i)``.

``sat(x, m) = x / √(1 + (x/m)²)`` is odd, increasing, |sat| < m, and exactly ``x`` for
``m = inf`` (the bounds off).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from dualarm.angles import cos_sin, wrap_angle
from dualarm.arrays import Array
from dualarm.fields.dipolar import DipolarSystem, OwnGradient, own_gradients
from dualarm.laws.heading import desired_heading
from dualarm.laws.registry import Law, LawOutput, register_law

HYBRID_LIMITS = (1.0, 10.0)  # default (u_max m/s, ω_max rad/s) of the hybrid law
BRANCH_DRIVE, BRANCH_ARRIVE = 3, 4


def soft_saturation(x: Array, bound: Array) -> jax.Array:
    """``x / √(1 + (x/bound)²)``: odd, increasing, below ``bound`` in magnitude, = x at inf."""
    # NumPy x / jax.Array is a jax.Array (JAX takes the operator); NumPy's stubs say ndarray
    return x / jnp.sqrt(1.0 + (x / bound) ** 2)  # type: ignore[return-value]


def fold_to_axis(err: jax.Array) -> jax.Array:
    """A heading error in (−π, π] folded into (−π/2, π/2]: the error to a line, not a ray."""
    half = jnp.pi / 2
    return jnp.where(err > half, err - jnp.pi, jnp.where(err <= -half, err + jnp.pi, err))


def steering_system(sys: DipolarSystem) -> DipolarSystem:
    """The field the hybrid law steers on: φ_i with λ = 0 and the dipole weight h · dipole."""
    return sys._replace(lam=jnp.zeros_like(sys.lam), h=sys.h * sys.dipole)


def hybrid_law(sys: DipolarSystem, P: jax.Array):
    """``(u, ω, branch, θ_nh, field)`` of every agent under the hybrid law."""
    f: OwnGradient = own_gradients(steering_system(sys), P)
    theta_nh = desired_heading(f.bracket, P, f.goal, "dipole")
    g = f.bracket[:, :2]
    norm = jnp.sqrt(g[:, 0] ** 2 + g[:, 1] ** 2)
    cos_t, sin_t = cos_sin(P[:, 2])
    safe = jnp.where(norm > 0, norm, 1.0)
    along = jnp.where(norm > 0, (g[:, 0] * cos_t + g[:, 1] * sin_t) / safe, 0.0)
    distance = jnp.sqrt((P[:, 0] - f.goal[:, 0]) ** 2 + (P[:, 1] - f.goal[:, 1]) ** 2)
    u = -soft_saturation(sys.Kv * distance, sys.u_max) * along
    arrive = distance < sys.arrive_radius
    err = jnp.where(
        arrive,
        wrap_angle(f.goal[:, 2] - P[:, 2]),
        fold_to_axis(wrap_angle(theta_nh - P[:, 2])),
    )
    omega = soft_saturation(sys.Kw * err, sys.omega_max)
    branch = jnp.where(arrive, BRANCH_ARRIVE, BRANCH_DRIVE)
    return u, omega, branch, theta_nh, f


def evaluate(sys: DipolarSystem, P: jax.Array, reading: str) -> LawOutput:
    """The hybrid law; it reads (4.7) as the dipole heading whatever ``reading`` says."""
    u, omega, branch, theta_nh, f = hybrid_law(sys, P)
    return LawOutput(u=u, omega=omega, branch=branch, theta_nh=theta_nh, field=f)


register_law(
    Law(
        name="hybrid",
        title="hybrid law (not in the thesis)",
        evaluate=evaluate,
        branches={BRANCH_DRIVE: "drive", BRANCH_ARRIVE: "arrive"},
        clipped=False,
        default_limits=HYBRID_LIMITS,
        equation="not in the thesis (docs/convergence.md)",
        steering_field=steering_system,  # λ = 0, a weaker dipole: V and V̇ of that field
    )
)
