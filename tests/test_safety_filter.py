"""The closed loop's safety filter (robot/safety_filter.py): the interior-point projection
solves the small QP it is given, and the barriers keep a clearance from crossing its safety
distance."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from numpy.linalg import norm
from scipy.optimize import minimize, nnls

from dualarm.robot.models import Hand, arm_pair
from dualarm.robot.safety_filter import GAP, project, solve_qp

project_jit = jax.jit(project)
solve_jit = jax.jit(solve_qp)


def _barrier_like_problem(rng, m, n):
    """Shaped like the filter's: one or two rows violated by the commanded x0 (links near one
    or two obstacles), half the time one of them nearly parallel to another (adjacent links
    near one obstacle: what slowed Hildreth's method), the others slack, g ≥ 0 (no recovery
    rows), a joint-speed box holding 0 with one joint stopped at its limit."""
    x0 = rng.normal(0, 1, n)
    G = rng.normal(0, 1, (m, n))
    g = G @ x0 + rng.uniform(0.5, 2.0, m)
    hit = rng.choice(m, rng.integers(1, 3), replace=False)
    g[hit] = G[hit] @ x0 - rng.uniform(0.05, 0.5, len(hit))
    if rng.random() < 0.5:
        k = (hit[0] + 1) % m
        G[hit[0]] = G[k] + rng.normal(0, 1e-3, n)
        g[hit[0]] = G[hit[0]] @ x0 - 0.1
    g = np.maximum(g, 0.0)
    lo, hi = -3 * np.ones(n), 3 * np.ones(n)
    hi[rng.integers(n)] = 0.0
    return x0, G, g, lo, hi


@pytest.mark.parametrize(("m", "n"), [(4, 4), (7, 7)])  # the planar arm's rows, the Panda's
def test_the_qp_is_solved_to_the_optimum(m, n):
    """min ½‖x − x0‖² s.t. G x ≤ g, lo ≤ x ≤ hi on 100 problems shaped like the filter's:
    every answer optimal (its KKT conditions to 1e-6) and within 1e-6 of SciPy's SLSQP (run
    to 1e-15) where SLSQP succeeds, no row violated by more than 1e-9, in at most 25 Newton
    steps."""
    rng = np.random.default_rng(7)
    steps, solved = [], 0
    for _ in range(100):
        x0, G, g, lo, hi = _barrier_like_problem(rng, m, n)
        ref = minimize(
            lambda y, x0=x0: 0.5 * np.sum((y - x0) ** 2), np.zeros(n),
            jac=lambda y, x0=x0: y - x0, bounds=list(zip(lo, hi, strict=True)),
            method="SLSQP", options={"ftol": 1e-15, "maxiter": 1000},
            constraints=[{"type": "ineq", "fun": lambda y, G=G, g=g: g - G @ y,
                          "jac": lambda y, G=G: -G}],
        )  # fmt: skip
        x, k = (np.asarray(v) for v in solve_jit(x0, G, g, lo, hi))
        steps.append(int(k))
        assert np.all(x >= lo) and np.all(x <= hi)
        assert np.max(G @ x - g) < 1e-9
        # optimality (KKT): x0 − x is a non-negative combination of the active rows' normals
        A = np.vstack([G, np.eye(n), -np.eye(n)])
        b = np.concatenate([g, hi, -lo])
        active = A @ x - b > -1e-7
        _, residual = nnls(A[active].T, x0 - x) if active.any() else (None, norm(x0 - x))
        assert residual < 1e-6
        if ref.success:  # SLSQP gives up on a few (two nearly parallel rows)
            solved += 1
            np.testing.assert_allclose(x, ref.x, atol=1e-6)
    assert max(steps) <= 25, max(steps)
    assert solved >= 90


@pytest.mark.parametrize(("m", "n"), [(4, 4), (7, 7), (12, 7)])
def test_the_qp_agrees_with_daqp_through_qpsolvers(m, n):
    """The interior-point answer against DAQP (an exact dual active-set solver, through
    qpsolvers) on 200 problems shaped like the filter's, half of them in a random metric M
    (min ½ (x − x0)ᵀ M (x − x0)): DAQP solves every one; the interior point's answer is as
    feasible (rows to 1e-9), its cost above DAQP's by no more than its stopping rule allows
    (the mean s·λ ≤ GAP over m + 2n rows bounds the duality gap by (m + 2n)·GAP), and so within
    1e-5 of DAQP's x (measured: ≤ 2.3e-6, where the cost is flat along an active row)."""
    qpsolvers = pytest.importorskip("qpsolvers")
    if "daqp" not in qpsolvers.available_solvers:
        pytest.skip("DAQP is not installed (extra: baseline)")
    rng = np.random.default_rng(11)
    for trial in range(200):
        x0, G, g, lo, hi = _barrier_like_problem(rng, m, n)
        M = None
        if trial % 2:
            A = rng.normal(0, 1, (n, n))
            M = A @ A.T + 0.5 * np.eye(n)
        P = np.eye(n) if M is None else M
        ref = qpsolvers.solve_qp(P, -P @ x0, G, g, lb=lo, ub=hi, solver="daqp")
        assert ref is not None, f"DAQP found no solution of problem {trial}"
        x, _ = (np.asarray(v) for v in solve_jit(x0, G, g, lo, hi, metric=M))
        cost = lambda y, x0=x0, P=P: 0.5 * (y - x0) @ P @ (y - x0)  # noqa: E731
        assert np.max(G @ x - g) < 1e-9 and np.all(x >= lo) and np.all(x <= hi)
        assert cost(x) - cost(ref) <= (m + 2 * n) * GAP, f"problem {trial}"
        np.testing.assert_allclose(x, ref, atol=1e-5, err_msg=f"problem {trial}")


def test_an_infeasible_problem_still_answers_inside_the_box():
    """Rows that no x in the box satisfies (not the filter's: its problems hold x = 0): a
    finite answer in the box, never NaN."""
    G = np.array([[1.0, 0.0], [-1.0, 0.0]])
    g = np.array([-1.0, -1.0])  # x₁ ≤ −1 and x₁ ≥ 1
    x = np.asarray(project_jit(np.array([0.5, 0.2]), G, g, -np.ones(2), np.ones(2)))
    assert np.all(np.isfinite(x)) and np.all(np.abs(x) <= 1.0)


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
        e, r = arm_capsules(chain, q, Hand())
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
