"""The CBF-QP baseline (:mod:`dualarm.laws.cbf_qp`): its QPs against a direct solution by
enumerating active sets, the constraints at the solution, decentralization, a short run that
stays clear of everything, and the one-line error when its extra is missing."""

from __future__ import annotations

import itertools
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from systems import make_system
from typer.testing import CliRunner

from dualarm.cli import app
from dualarm.dynamics import unicycle
from dualarm.end_effectors.analysis import clearances
from dualarm.fields.neighbours import make_sensing
from dualarm.fields.obstacles import ShapeSet, parse_obstacle
from dualarm.laws import cbf_qp
from dualarm.laws.feedback import feedback
from dualarm.laws.registry import branch_name, law_aliases


def bounded(sys_):
    """The test system with the law's default bounds (make_system leaves them infinite)."""
    return sys_._replace(
        u_max=jnp.full_like(sys_.u_max, 1.0), omega_max=jnp.full_like(sys_.omega_max, 10.0)
    )


SYS2 = bounded(make_system(2))
SYS3 = bounded(make_system(3))
LINK = parse_obstacle({"name": "link", "shape": "capsule", "a": [-0.5, 0.35], "b": [0.5, 0.35],
                       "radius": 0.06})  # fmt: skip
SYS2_LINK = SYS2._replace(shapes=ShapeSet.of([LINK]))

commands = jax.jit(cbf_qp.cbf_commands)
feedback_j = jax.jit(feedback, static_argnames=("law", "reading"))


def direct_qp(A, b, z_nom, lb, ub):
    """``min ‖z − z_nom‖² s.t. A z ≥ b, lb ≤ z ≤ ub`` in two variables, by enumeration: the
    optimum is z_nom, the projection of z_nom on one constraint line, or the meeting point of
    two. None if no candidate is feasible."""
    C = np.vstack([A, np.eye(2), -np.eye(2)])
    d = np.concatenate([b, lb, -ub])
    candidates = [z_nom]
    for c, dk in zip(C, d, strict=True):
        candidates.append(z_nom + (dk - c @ z_nom) / (c @ c) * c)
    for k, m in itertools.combinations(range(len(d)), 2):
        M = C[[k, m]]
        if abs(np.linalg.det(M)) > 1e-12 * np.linalg.norm(M[0]) * np.linalg.norm(M[1]):
            candidates.append(np.linalg.solve(M, d[[k, m]]))
    tol = 1e-10 * (1.0 + np.abs(d).max())
    feasible = [z for z in candidates if np.all(C @ z >= d - tol)]
    if not feasible:
        return None
    return min(feasible, key=lambda z: float(np.sum((z - z_nom) ** 2)))


def test_registered_with_codes_7_and_8():
    assert law_aliases()["cbf_qp"] == "cbf_qp" and law_aliases()["cbf"] == "cbf_qp"
    assert branch_name("cbf_qp", 7) == "cbf_drive" and branch_name("cbf_qp", 8) == "cbf_arrive"


unit = st.floats(-1.0, 1.0, allow_nan=False)


@settings(max_examples=80, deadline=None)
@given(
    rows=st.lists(st.tuples(unit, unit, st.floats(-1.0, 0.3)), min_size=1, max_size=6),
    z_nom=st.tuples(st.floats(-3.0, 3.0), st.floats(-3.0, 3.0)),
    box=st.tuples(st.floats(0.05, 2.0), st.floats(1e-3, 2.0)),
)
def test_the_qp_solution_is_the_direct_one(rows, z_nom, box):
    """DAQP through qpsolvers against enumeration, on drawn QPs (normalized rows, as the law's);
    infeasible ones stop (z = 0)."""
    A = np.array([r[:2] for r in rows])
    norm = np.linalg.norm(A, axis=1)
    assume(np.all(norm > 1e-3))
    A = A / norm[:, None]
    b = np.array([r[2] for r in rows])
    z_nom, ub = np.array(z_nom), np.array(box)
    lb = -ub
    # skip QPs at the edge of feasibility, where either answer is right to round-off
    tight, loose = direct_qp(A, b + 1e-7, z_nom, lb, ub), direct_qp(A, b - 1e-7, z_nom, lb, ub)
    assume((tight is None) == (loose is None))
    ref = direct_qp(A, b, z_nom, lb, ub)
    z, status = cbf_qp.solve_barrier_qps(
        A[None], b[None], np.ones((1, len(b)), bool), z_nom[None], lb[None], ub[None], [True]
    )
    if ref is None:
        assert status[0] == cbf_qp.STOPPED and np.all(z[0] == 0.0)
        return
    assert status[0] == cbf_qp.FILTERED
    # the same optimum: the objective is strictly convex, but where two rows are nearly
    # parallel the enumeration may gain 1e-15 by using its feasibility tolerance, which moves
    # its point by up to 1e-7 (rows 6e-8 rad apart: Hypothesis found one); DAQP's point must
    # be as good and feasible
    cost, best = np.sum((z[0] - z_nom) ** 2), np.sum((ref - z_nom) ** 2)
    assert cost <= best + 1e-9 * (1.0 + best)
    np.testing.assert_allclose(z[0], ref, atol=1e-6)
    assert np.all(A @ z[0] >= b - 1e-9)
    assert np.all(z[0] >= lb - 1e-12) and np.all(z[0] <= ub + 1e-12)


def _check_agent_qps(out, sys_):
    """Every agent's filtered z against the direct solution of its QP, constraints included."""
    A, b, valid = (np.asarray(x) for x in (out.rows.A, out.rows.b, out.rows.valid))
    lb, ub = np.asarray(out.rows.lb), np.asarray(out.rows.ub)
    z, z_nom, status = np.asarray(out.z), np.asarray(out.z_nom), np.asarray(out.status)
    for i in range(z.shape[0]):
        ref = direct_qp(A[i, valid[i]], b[i, valid[i]], z_nom[i], lb[i], ub[i])
        assert ref is not None and status[i] != cbf_qp.STOPPED  # h ≥ 0: z = 0 is feasible
        np.testing.assert_allclose(z[i], ref, atol=1e-8)
        assert np.all(A[i, valid[i]] @ z[i] >= b[i, valid[i]] - 1e-9)
    l = 0.5 * np.asarray(sys_.arrive_radius)
    np.testing.assert_array_equal(np.asarray(out.u), z[:, 0])
    np.testing.assert_allclose(np.asarray(out.omega), z[:, 1] / l, rtol=1e-13)
    assert np.all(np.abs(np.asarray(out.u)) <= np.asarray(sys_.u_max) + 1e-12)
    assert np.all(np.abs(np.asarray(out.omega)) <= np.asarray(sys_.omega_max))
    return status


@settings(max_examples=40, deadline=None)
@given(
    gap=st.floats(1e-3, 0.05),
    angle=st.floats(-np.pi, np.pi),
    heading=st.floats(-np.pi, np.pi),
    follower=st.tuples(st.floats(-0.9, 0.9), st.floats(-0.9, 0.9), st.floats(-np.pi, np.pi)),
)
def test_each_agents_command_solves_its_qp(gap, angle, heading, follower):
    """Drawn states with the leader just outside the object (its barrier often active) and
    the link in the world: every agent's command is its QP's solution."""
    r = 0.1 + gap
    P = np.array([[r * np.cos(angle), r * np.sin(angle), heading], follower])
    assume(np.all(np.asarray(clearances(SYS2_LINK, jnp.asarray(P))) > 2e-3))
    out = commands(SYS2_LINK, jnp.asarray(P))
    _check_agent_qps(out, SYS2_LINK)


def test_a_blocked_nominal_is_filtered():
    """Sanity (the tests above can fail): the leader behind the object, heading for its goal
    through it, is slowed by its barrier."""
    P = jnp.asarray([[-0.101, 0.0, 0.0], [-0.6, 0.6, 0.0]])
    out = commands(SYS2, P)
    status = _check_agent_qps(out, SYS2)
    assert status[0] == cbf_qp.FILTERED
    assert float(out.u[0]) < 0.1 * float(out.z_nom[0, 0])


def test_far_agents_do_not_reach_a_sensing_agent():
    """With a sensing radius, agent 0's command (here filtered by an obstacle) is bit for bit
    the same wherever an agent beyond the radius is; moved within it, it changes."""
    sensing = make_sensing(0.2, np.zeros(3), np.asarray(SYS3.obstacle_radius), None)
    sys_ = SYS3._replace(sensing=sensing)
    at = np.array([0.6, 0.5]) + 0.0805 * np.array([np.cos(0.8), np.sin(0.8)])
    base = np.array([[at[0], at[1], 0.8 + np.pi], [-0.5, 0.6, 0.3], [-0.6, -0.7, 1.0]])
    outs = []
    for far in ([-0.6, -0.7, 1.0], [-0.2, -0.8, -2.0], [0.9, -0.9, 0.0]):
        P = base.copy()
        P[2] = far
        outs.append(feedback_j(sys_, jnp.asarray(P), law="cbf_qp", reading="dipole"))
        assert int(commands(sys_, jnp.asarray(P)).status[0]) == cbf_qp.FILTERED
    for other in outs[1:]:
        for name in ("u", "omega", "branch", "theta_nh"):
            assert np.asarray(getattr(other, name))[0] == np.asarray(getattr(outs[0], name))[0]
    # sanity (the test can fail): an agent within the radius, ahead of agent 0, slows it
    free = np.array([[0.5, 0.1, np.pi + 0.46], [-0.5, 0.6, 0.3], [-0.6, -0.7, 1.0]])
    alone = feedback_j(sys_, jnp.asarray(free), law="cbf_qp", reading="dipole")
    free[2] = [0.5 - 0.004 * np.cos(0.46), 0.1 - 0.004 * np.sin(0.46), 0.0]
    blocked = feedback_j(sys_, jnp.asarray(free), law="cbf_qp", reading="dipole")
    assert float(blocked.u[0]) < 0.5 * float(alone.u[0])


def test_a_batch_solves_each_run_as_alone():
    """Under vmap one host call serves the batch; each run gets its own solution."""
    P = jnp.asarray(
        [
            [[-0.101, 0.0, 0.0], [-0.6, 0.6, 0.0]],
            [[0.6, 0.5, -1.0], [-0.3, 0.7, 0.4]],
            [[0.0, 0.2, -1.6], [0.5, 0.28, 3.0]],
        ]
    )
    batched = jax.jit(jax.vmap(lambda Q: cbf_qp.cbf_commands(SYS2_LINK, Q)))(P)
    for run in range(P.shape[0]):
        alone = commands(SYS2_LINK, P[run])
        np.testing.assert_allclose(np.asarray(batched.z[run]), np.asarray(alone.z), atol=1e-12)
        np.testing.assert_array_equal(np.asarray(batched.status[run]), np.asarray(alone.status))


def _rk4_runs(sys_, starts, steps, dt):
    def rate(P):
        out = feedback(sys_, P, "cbf_qp")
        return unicycle(P, out.u, out.omega)

    def step(P, _):
        k1 = rate(P)
        k2 = rate(P + 0.5 * dt * k1)
        k3 = rate(P + 0.5 * dt * k2)
        k4 = rate(P + dt * k3)
        P = P + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        return P, jnp.min(clearances(sys_, P))

    def run(P0):
        return jax.lax.scan(step, P0, None, length=steps)

    return jax.jit(jax.vmap(run))(starts)


@pytest.mark.slow  # 6 s cold; the QP's rows and their solutions are checked in the default run
def test_a_short_batch_of_runs_keeps_every_clearance_positive():
    """Four random starts around the object and the link, RK4 at dt = 1e-3 for 1.5 s:
    the real clearance (agent to agent, to the circle, to the capsule) stays positive."""
    rng = np.random.default_rng(7)
    starts = [np.array([[0.6, -0.2, np.pi], [-0.6, -0.2, 0.0]])]  # one that arrives in time
    while len(starts) < 4:
        P = np.column_stack([rng.uniform(-0.9, 0.9, (2, 2)), rng.uniform(-np.pi, np.pi, 2)])
        if np.min(np.asarray(clearances(SYS2_LINK, jnp.asarray(P)))) > 0.02:
            starts.append(P)
    finals, lowest = _rk4_runs(SYS2_LINK, jnp.asarray(np.stack(starts)), 1500, 1e-3)
    assert np.all(np.isfinite(np.asarray(finals)))
    assert float(jnp.min(lowest)) > 0.0
    # and they do go somewhere: every leader ends nearer its goal, the first at it (those that
    # start above the link rest on it, straight above the goal: the CBF-QP's deadlock on a
    # flat side; those behind the object are still on their way)
    goal = np.asarray(SYS2.goal[0, :2])
    before = np.hypot(*(np.stack(starts)[:, 0, :2] - goal).T)
    after = np.hypot(*(np.asarray(finals)[:, 0, :2] - goal).T)
    assert np.all(after < before) and after[0] < 1e-3


def test_a_missing_extra_is_one_line_naming_it(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "qpsolvers", None)
    res = CliRunner().invoke(app, ["run", "fig4", "--law", "cbf_qp", "--out", str(tmp_path / "o")])
    assert res.exit_code == 2, (res.stdout, res.stderr)
    line = res.stderr.strip()
    assert len(line.splitlines()) == 1, line
    assert 'pip install "dualarm[baseline]"' in line, line
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("module", ["qpsolvers", "daqp"])
def test_tracing_without_the_solver_names_the_extra(monkeypatch, module):
    monkeypatch.setitem(sys.modules, module, None)
    fresh = jax.jit(lambda P: cbf_qp.cbf_commands(SYS2, P).u)  # a new trace
    with pytest.raises(ValueError, match=r'pip install "dualarm\[baseline\]"'):
        fresh(jnp.zeros((2, 3)) + jnp.asarray([[0.5, 0.5, 0.0], [-0.5, 0.5, 0.0]]))
