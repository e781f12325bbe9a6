"""The closed loop's safety filter (robot/safety_filter.py): Hildreth's projection solves the
small QP it is given, and the barriers keep a clearance from crossing its safety distance."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import minimize

from dualarm.robot.models import arm_pair
from dualarm.robot.safety_filter import project

project_jit = jax.jit(project)


def _barrier_like_problem(rng, m, n):
    """One or two rows violated by the commanded x0 (links near one or two obstacles), the
    others slack, a wide joint-speed box with one joint near its limit (the limit damper)."""
    x0 = rng.normal(0, 1, n)
    G = rng.normal(0, 1, (m, n))
    g = G @ x0 + rng.uniform(0.5, 2.0, m)
    hit = rng.choice(m, rng.integers(1, 3), replace=False)
    g[hit] = G[hit] @ x0 - rng.uniform(0.05, 0.5, len(hit))
    lo, hi = -3 * np.ones(n), 3 * np.ones(n)
    hi[rng.integers(n)] = 0.04
    return x0, G, g, lo, hi


@pytest.mark.parametrize(  # the planar and the Panda arm's rows (the Panda's: slow)
    ("m", "n"), [(4, 4), pytest.param(7, 7, marks=pytest.mark.slow)]
)
def test_the_projection_solves_the_qp_it_is_given(m, n):
    """min ‖x − x0‖² s.t. G x ≤ g, lo ≤ x ≤ hi, against SciPy's SLSQP on 60 problems shaped
    like the barriers', the feasible ones (SLSQP's answer inside every row). Hildreth's method
    converges linearly, slowly where the box and a barrier pull against each other: after its
    fixed 40 sweeps the box holds exactly, and most answers are the optimum; this measures how
    many (the filter's residual is what the closed loop's collisions count)."""
    rng = np.random.default_rng(7)
    solved, feasible = 0, 0
    for _ in range(60):
        x0, G, g, lo, hi = _barrier_like_problem(rng, m, n)
        ref = minimize(
            lambda y, x0=x0: np.sum((y - x0) ** 2), np.clip(x0, lo, hi),
            jac=lambda y, x0=x0: 2 * (y - x0), bounds=list(zip(lo, hi, strict=True)),
            method="SLSQP", options={"ftol": 1e-14, "maxiter": 500},
            constraints=[{"type": "ineq", "fun": lambda y, G=G, g=g: g - G @ y,
                          "jac": lambda y, G=G: -G}],
        )  # fmt: skip
        if not (ref.success and np.max(G @ ref.x - g) < 1e-8):
            continue
        feasible += 1
        x = np.asarray(project_jit(x0, G, g, lo, hi))
        assert np.all(x >= lo) and np.all(x <= hi)  # the box exactly, always
        if np.max(G @ x - g) < 1e-3 and np.abs(x - ref.x).max() < 1e-2:
            solved += 1
    assert feasible >= 40
    assert solved >= 0.8 * feasible, (solved, feasible)


def test_an_inactive_filter_changes_nothing():
    x0 = np.array([0.3, -0.2, 0.1, 0.05])
    G = np.array([[1.0, 0.0, 0.0, 0.0]])
    x = np.asarray(project_jit(x0, G, np.array([1.0]), -np.ones(4), np.ones(4)))
    np.testing.assert_array_equal(x, x0)


def test_the_barrier_keeps_a_link_off_an_approaching_obstacle():
    """A planar arm driven straight at a capsule in its path by a constant joint velocity: with
    the filter its nearest clearance decays toward c_safe and never crosses it; without it the
    link runs into the obstacle."""
    from dualarm.robot.link_clearance import arm_capsules, nearest_clearances

    chain = arm_pair("planar").arms["right"]
    ob_ends = jnp.array([[[0.05, 0.2, 0.15], [0.05, 0.6, 0.15]]])  # a bar left of the arm
    ob_radii = jnp.array([0.02])

    def clearances(q):
        e, r = arm_capsules(chain, q, None)
        return nearest_clearances(e, r, ob_ends, ob_radii, jnp.ones(1))

    c_safe, gamma, dt = 0.02, 5.0, 0.004

    @jax.jit
    def step(q, filtered):
        qd0 = jnp.array([1.0, 0.0, 0.0, 0.0])  # the shoulder swings the arm left
        c, jac = clearances(q), jax.jacfwd(clearances)(q)
        qd = project(qd0, -jac, gamma * (c - c_safe), -3 * jnp.ones(4), 3 * jnp.ones(4))
        qd = jnp.where(filtered, qd, qd0)
        return q + dt * qd, jnp.min(c)

    q0 = jnp.array([0.3, 0.6, 0.6, 0.3])
    for filtered, expect_hit in ((True, False), (False, True)):
        q, worst = q0, np.inf
        for _ in range(600):
            q, c = step(q, filtered)
            worst = min(worst, float(c))
        if expect_hit:
            assert worst < 0
        else:
            assert c_safe * 0.98 <= worst < 0.05  # it came close and stayed off
