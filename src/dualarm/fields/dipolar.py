"""The decentralized dipolar navigation field of Chapter 3, for N unicycle agents.

Equations (thesis numbering):

* λ-norm ``‖p‖²_λ = x² + y² + λθ²``;
* (3.2) ``φ_i = γ_i / (γ_i^k + H_nh,i G_i)^(1/k)`` — evaluated by :mod:`dualarm.fields.logspace`;
* (3.3) pseudo-obstacle ``H_nh,i = ε_nh,i + h_i ((x_i − x_di) cos θ_di + (y_i − y_di) sin θ_di)²``;
* (3.4) ``G_i = Π_j (‖q_i − q_j‖² − (r_i + r_j)²)`` over the other agents and the obstacles;
* (3.5)/(3.6) leader–follower goal functions, generalised to any set of formation edges
  (see :mod:`dualarm.formation`): an edge ``a → b`` with map ``T`` adds
  ``w_b ‖p_b − T(p_a)‖²_λ`` to the target's γ_b (3.6) and ``K_c ‖T(p_a) − p_b‖²_λ`` to the
  source's γ_a (3.5), differentiated *through* ``T(p_a)`` (SPEC §1, [R]).

An agent's goal ``p_di`` is its fixed goal if it has one (a leader), else the weighted mean of
``T(p_a)`` over its incoming edges (a follower: ``p_d2 = p_1 + c_21``).

Everything is a pure function of ``(system, P)`` with ``P`` the (N, 3) array of poses, so it can
be ``jit``-ed, differentiated and ``vmap``-ed over batches of systems.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from dualarm.fields.logspace import gradient_scale_log, navigation_value


class DipolarSystem(NamedTuple):
    """All numbers the dipolar field and the laws need, as arrays (a JAX pytree).

    Shapes: N agents, M circular obstacles, E formation edges. Parameters travel as arrays so
    that changing a value never recompiles; only N, M and E fix the compiled shapes.
    """

    has_goal: jax.Array  # (N,) bool — leaders know their goal
    goal: jax.Array  # (N, 3) fixed goals (ignored where has_goal is False)
    k: jax.Array  # (N,) exponent of (3.2), k > 1
    lam: jax.Array  # (N,) λ of the norm
    eps_nh: jax.Array  # (N,) ε_nh of (3.3)
    h: jax.Array  # (N,) h of (3.3)
    Ku: jax.Array  # (N,) K_u
    Kw: jax.Array  # (N,) K_ω
    Kz: jax.Array  # (N,) K_z
    radius: jax.Array  # (N,) agent radii (0 for the thesis's point agents)
    obstacle_center: jax.Array  # (M, 2)
    obstacle_radius: jax.Array  # (M,)
    edge_source: jax.Array  # (E,) int
    edge_target: jax.Array  # (E,) int
    edge_A: jax.Array  # (E, 2, 2)
    edge_b: jax.Array  # (E, 2)
    edge_sigma: jax.Array  # (E,)
    edge_c: jax.Array  # (E,)
    edge_kc: jax.Array  # (E,) K_c: weight of the edge in the source's γ (3.5)
    edge_kf: jax.Array  # (E,) weight of the edge in the target's γ (3.6; 1 in the thesis)

    @property
    def n_agents(self) -> int:
        return self.goal.shape[-2]


def lambda_norm_sq(d: jax.Array, lam: jax.Array) -> jax.Array:
    """``‖d‖²_λ = dx² + dy² + λ dθ²`` (Section 3.2). The angle is *not* wrapped (SPEC §1.2)."""
    return d[..., 0] ** 2 + d[..., 1] ** 2 + lam * d[..., 2] ** 2


def formation_targets(sys: DipolarSystem, P: jax.Array) -> jax.Array:
    """``T_e(p_source)`` for every edge, (E, 3): where each edge wants its target agent."""
    src = P[sys.edge_source]
    q = jnp.einsum("eij,ej->ei", sys.edge_A, src[:, :2]) + sys.edge_b
    th = sys.edge_sigma * src[:, 2] + sys.edge_c
    return jnp.concatenate([q, th[:, None]], axis=1)


def agent_goals(sys: DipolarSystem, P: jax.Array) -> jax.Array:
    """``p_di`` for every agent, (N, 3): fixed for leaders, ``p_a + c_ia`` for followers."""
    n = sys.goal.shape[0]
    targets = formation_targets(sys, P)
    weight = jax.ops.segment_sum(sys.edge_kf, sys.edge_target, num_segments=n)
    summed = jax.ops.segment_sum(sys.edge_kf[:, None] * targets, sys.edge_target, num_segments=n)
    follower_goal = summed / jnp.where(weight > 0, weight, 1.0)[:, None]
    return jnp.where(sys.has_goal[:, None], sys.goal, follower_goal)


def goal_function(sys: DipolarSystem, P: jax.Array, i: jax.Array) -> jax.Array:
    """γ_i of (3.5)/(3.6) for agent ``i``, a function of all poses P."""
    lam = sys.lam[i]
    own = jnp.where(sys.has_goal[i], lambda_norm_sq(P[i] - sys.goal[i], lam), 0.0)
    err = P[sys.edge_target] - formation_targets(sys, P)  # (E, 3)
    err_sq = lambda_norm_sq(err, lam)
    as_target = jnp.sum(jnp.where(sys.edge_target == i, sys.edge_kf * err_sq, 0.0))
    as_source = jnp.sum(jnp.where(sys.edge_source == i, sys.edge_kc * err_sq, 0.0))
    return own + as_target + as_source


def pseudo_obstacle(sys: DipolarSystem, p_i: jax.Array, goal_i: jax.Array, i) -> jax.Array:
    """``H_nh,i`` of (3.3): smallest on the line through the goal perpendicular to its heading."""
    along = (p_i[0] - goal_i[0]) * jnp.cos(goal_i[2]) + (p_i[1] - goal_i[1]) * jnp.sin(goal_i[2])
    return sys.eps_nh[i] + sys.h[i] * along**2


def clearance_factors(sys: DipolarSystem, P: jax.Array, i) -> tuple[jax.Array, jax.Array]:
    """The factors of G_i in (3.4): ``‖q_i − q_j‖² − (r_i + r_j)²``.

    Returns ``(agents, obstacles)`` of shapes (N,) and (M,); the entry for j = i is +1 (its log
    is 0), so the product over the vector is G_i.
    """
    n = P.shape[0]
    d_agents = jnp.sum((P[i, :2] - P[:, :2]) ** 2, axis=1) - (sys.radius[i] + sys.radius) ** 2
    d_agents = jnp.where(jnp.arange(n) == i, 1.0, d_agents)
    d_obst = jnp.sum((P[i, :2] - sys.obstacle_center) ** 2, axis=1)
    d_obst = d_obst - (sys.radius[i] + sys.obstacle_radius) ** 2
    return d_agents, d_obst


def log_obstacle_term(sys: DipolarSystem, P: jax.Array, i) -> jax.Array:
    """``log(H_nh,i · G_i)``; NaN/−inf outside the feasible set (reported by the simulator)."""
    goal_i = agent_goals(sys, P)[i]
    d_agents, d_obst = clearance_factors(sys, P, i)
    log_g = jnp.sum(jnp.log(d_agents)) + jnp.sum(jnp.log(d_obst))
    return jnp.log(pseudo_obstacle(sys, P[i], goal_i, i)) + log_g


def field_parts(sys: DipolarSystem, P: jax.Array, i) -> jax.Array:
    """``[γ_i, log(H_nh,i G_i)]`` — the two ingredients of φ_i."""
    return jnp.stack([goal_function(sys, P, i), log_obstacle_term(sys, P, i)])


def navigation_function(sys: DipolarSystem, P: jax.Array, i) -> jax.Array:
    """φ_i of (3.2) for agent ``i``."""
    gamma, log_b = field_parts(sys, P, i)
    return navigation_value(gamma, log_b, sys.k[i])


def all_navigation_functions(sys: DipolarSystem, P: jax.Array) -> jax.Array:
    """``[φ_1, …, φ_N]``."""
    return jax.vmap(lambda i: navigation_function(sys, P, i))(jnp.arange(P.shape[0]))


def lyapunov(sys: DipolarSystem, P: jax.Array) -> jax.Array:
    """V = Σ_i φ_i (4.8)."""
    return jnp.sum(all_navigation_functions(sys, P))


class OwnGradient(NamedTuple):
    """Agent i's field and its gradient with respect to its own pose ``p_i``.

    ``bracket`` is ``∇γ − (γ/k)∇ log(HG)``: the direction of ∇φ, well scaled where φ is flat.
    ``grad = exp(log_scale) · bracket`` is the exact ∇_{p_i} φ_i.
    """

    phi: jax.Array  # (N,)
    gamma: jax.Array  # (N,)
    log_b: jax.Array  # (N,)
    bracket: jax.Array  # (N, 3)
    log_scale: jax.Array  # (N,)
    goal: jax.Array  # (N, 3)

    @property
    def grad(self) -> jax.Array:
        return jnp.exp(self.log_scale)[..., None] * self.bracket


def own_gradients(sys: DipolarSystem, P: jax.Array) -> OwnGradient:
    """φ_i and ∂φ_i/∂p_i for every agent: what agent i's controller is allowed to compute."""

    def one(i):
        def parts_of_own_pose(p_i):
            return field_parts(sys, P.at[i].set(p_i), i)

        vals = parts_of_own_pose(P[i])
        jac = jax.jacfwd(parts_of_own_pose)(P[i])  # (2, 3)
        return vals, jac

    vals, jac = jax.vmap(one)(jnp.arange(P.shape[0]))
    gamma, log_b = vals[:, 0], vals[:, 1]
    bracket = jac[:, 0, :] - (gamma / sys.k)[:, None] * jac[:, 1, :]
    return OwnGradient(
        phi=navigation_value(gamma, log_b, sys.k),
        gamma=gamma,
        log_b=log_b,
        bracket=bracket,
        log_scale=gradient_scale_log(gamma, log_b, sys.k),
        goal=agent_goals(sys, P),
    )
