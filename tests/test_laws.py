"""Tests of the angle helpers, θ_nh readings and the feedback laws of Chapter 4 (SPEC §1)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from systems import LEADER_GOAL, OBSTACLE_RADIUS, is_feasible, make_system, pose, poses  # noqa: F401

from dualarm.angles import safe_atan2, thesis_sign, wrap_angle
from dualarm.laws.feedback import feedback
from dualarm.laws.first import BRANCH_NONE
from dualarm.laws.heading import THETA_NH_READINGS, desired_heading
from dualarm.laws.registry import law_names
from dualarm.laws.second import BRANCH_DESCEND_THETA, BRANCH_TURN_TO_HEADING
from dualarm.laws.terms import heading_error

# the forward variant shares the modulated law's every term but the heading's fold: its runs of
# these per-law checks are in the slow set (≈ 1 s each, cold)
LAWS = [law if law != "modulated-forward" else pytest.param(law, marks=pytest.mark.slow)
        for law in law_names()]  # fmt: skip

feedback_j = jax.jit(feedback, static_argnames=("law", "reading"))
heading_error_j = jax.jit(heading_error)
desired_heading_j = jax.jit(desired_heading, static_argnames=("reading",))

SYSTEMS = {(n, k): make_system(n, k) for n in (2, 3) for k in (4.0, 80.0)}


def angle_diff(a, b):
    """Distance between angles on the circle, in [0, π]."""
    return np.abs(np.angle(np.exp(1j * (np.asarray(a) - np.asarray(b)))))


# ---------------------------------------------------------------------------------------------
# 1–2: sign and atan2 conventions
# ---------------------------------------------------------------------------------------------


def test_thesis_sign_convention():
    assert float(thesis_sign(0.0)) == 1.0
    # -0.0 >= 0 is True in IEEE arithmetic, so sgn(-0.0) = +1 as well: a zero of either sign
    # is "x ≥ 0" in (4.3).
    assert float(thesis_sign(-0.0)) == 1.0
    assert float(thesis_sign(-1e-300)) == -1.0
    assert float(thesis_sign(-3.0)) == -1.0
    assert float(thesis_sign(2.5)) == 1.0
    # (Subnormal inputs are avoided: XLA on CPU treats them as zero inside array kernels.)
    x = jnp.asarray([-2.0, -1e-300, -0.0, 0.0, 1e-300, 7.0])
    np.testing.assert_array_equal(np.asarray(thesis_sign(x)), [-1, -1, 1, 1, 1, 1])
    np.testing.assert_array_equal(np.asarray(jax.jit(thesis_sign)(x)), [-1, -1, 1, 1, 1, 1])


def test_safe_atan2_zero_cases():
    assert float(jnp.arctan2(-0.0, -0.0)) == pytest.approx(-np.pi)  # the IEEE trap
    for y in (0.0, -0.0):
        for x in (0.0, -0.0):
            assert float(safe_atan2(y, x)) == 0.0
    # Away from the origin it is atan2.
    assert float(safe_atan2(1.0, -1.0)) == pytest.approx(3 * np.pi / 4, abs=1e-15)
    assert float(safe_atan2(-0.0, -1.0)) == pytest.approx(-np.pi, abs=1e-15)
    # Its gradient is NaN-free at the origin.
    g = jax.grad(lambda v: safe_atan2(v[0], v[1]))(jnp.asarray([0.0, 0.0]))
    assert np.all(np.isfinite(np.asarray(g)))


@pytest.mark.parametrize("reading", THETA_NH_READINGS)
def test_desired_heading_zero_where_bracket_xy_vanishes(reading):
    # Agents on both sides of their goals (so s = ±1 and s·0 produces −0.0), various goal
    # headings (the "thesis" reading would otherwise add θ_d), and a nonzero θ component.
    bracket = jnp.asarray(
        [[0.0, 0.0, 1.0], [-0.0, -0.0, -2.0], [0.0, -0.0, 0.0], [-0.0, 0.0, 3.0], [1.0, 0.0, 0.0]]
    )
    P = jnp.asarray(
        [[-1.0, -1.0, 0.3], [1.0, 1.0, 0.0], [-0.5, 2.0, 1.0], [0.7, -0.2, -2.0], [-1.0, 0.0, 0.0]]
    )
    goal = jnp.asarray(
        [[0.0, 0.0, 0.7], [0.0, 0.0, -np.pi], [0.0, 0.0, np.pi], [0.0, 0.0, 2.0], [0.0, 0.0, 1.0]]
    )
    th = np.asarray(desired_heading_j(bracket, P, goal, reading=reading))
    np.testing.assert_array_equal(th[:4], 0.0)
    assert th[4] != 0.0  # sanity: a real gradient gives a real heading


# ---------------------------------------------------------------------------------------------
# 3: the two θ_nh readings
# ---------------------------------------------------------------------------------------------

finite = st.floats(-10.0, 10.0, allow_nan=False)
nonzero_offset = st.floats(-2.0, 2.0).filter(lambda v: abs(v) > 1e-6)


@settings(max_examples=50, deadline=None)
@given(
    bx=finite,
    by=finite,
    bt=finite,
    dx=nonzero_offset,
    dy=st.floats(-2.0, 2.0),
    goal_xy=st.tuples(finite, finite),
    goal_heading=st.sampled_from([0.0, np.pi, -np.pi, 2 * np.pi, -3 * np.pi]),
)
def test_readings_agree_for_axis_aligned_goal_headings(bx, by, bt, dx, dy, goal_xy, goal_heading):
    # |dx| > 1e-6: exactly on x = x_d the two sign conventions pick opposite sides when
    # θ_d = ±π (sgn(0) = +1 applied to dx vs −dx); that line is a discontinuity of both.
    assume(abs(bx) + abs(by) > 0)
    bracket = jnp.asarray([[bx, by, bt]])
    goal = jnp.asarray([[goal_xy[0], goal_xy[1], goal_heading]])
    P = jnp.asarray([[goal_xy[0] + dx, goal_xy[1] + dy, 0.1]])
    assume(float(P[0, 0] - goal[0, 0]) != 0.0)
    a = desired_heading_j(bracket, P, goal, reading="dipole")
    b = desired_heading_j(bracket, P, goal, reading="thesis")
    assert angle_diff(a, b)[0] < 1e-12


def test_readings_differ_for_other_goal_headings():
    bracket = jnp.asarray([[1.0, 0.5, 0.0], [1.0, 0.5, 0.0]])
    P = jnp.asarray([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    goal = jnp.asarray([[0.0, 0.0, np.pi / 2], [0.0, 0.0, 1.0]])
    dip = np.asarray(desired_heading_j(bracket, P, goal, reading="dipole"))
    the = np.asarray(desired_heading_j(bracket, P, goal, reading="thesis"))
    # dipole: s = sgn(1·cos θ_d) = +1 → atan2(0.5, 1); thesis: the same + θ_d.
    np.testing.assert_allclose(dip, np.arctan2(0.5, 1.0), rtol=1e-14)
    np.testing.assert_allclose(the, np.arctan2(0.5, 1.0) + np.array([np.pi / 2, 1.0]), rtol=1e-14)
    assert np.all(angle_diff(dip, the) > 0.9)


def test_readings_differ_for_moving_follower():
    """In the mirror formation the follower's goal heading −θ_1 − π is generic: readings differ."""
    sys = SYSTEMS[(2, 4.0)]
    P = jnp.asarray([[0.6, 0.5, -1.0], [-0.3, 0.7, 0.4]])
    dip = feedback_j(sys, P, law="second", reading="dipole")
    the = feedback_j(sys, P, law="second", reading="thesis")
    # The leader's goal heading is −π: both readings agree for it.
    assert angle_diff(dip.theta_nh[0], the.theta_nh[0]) < 1e-12
    assert angle_diff(dip.theta_nh[1], the.theta_nh[1]) > 1e-3
    # The field is the same in both readings.
    np.testing.assert_array_equal(np.asarray(dip.field.bracket), np.asarray(the.field.bracket))


# ---------------------------------------------------------------------------------------------
# 4: decentralization
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("reading", THETA_NH_READINGS)
def test_leader_goal_does_not_reach_follower(law, reading):
    sys = SYSTEMS[(2, 4.0)]
    P = jnp.asarray([[0.6, 0.5, -1.0], [-0.3, 0.7, 0.4]])
    other = sys._replace(goal=sys.goal.at[0].set(jnp.asarray([0.4, 0.3, 1.0])))
    a = feedback_j(sys, P, law=law, reading=reading)
    b = feedback_j(other, P, law=law, reading=reading)
    for name in ("u", "omega", "branch", "theta_nh"):
        np.testing.assert_array_equal(
            np.asarray(getattr(a, name))[1], np.asarray(getattr(b, name))[1]
        )
    # Sanity (the test can fail): the leader itself reacts to its goal.
    assert float(a.u[0]) != float(b.u[0]) or float(a.omega[0]) != float(b.omega[0])


@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("reading", THETA_NH_READINGS)
def test_agent0_goal_does_not_reach_others_three_agents(law, reading):
    sys = SYSTEMS[(3, 4.0)]
    P = jnp.asarray([[0.5, 0.3, 0.2], [-0.4, 0.5, 2.0], [-0.2, -0.6, -1.5]])
    assert is_feasible(sys, np.asarray(P))
    other = sys._replace(goal=sys.goal.at[0].set(jnp.asarray([0.1, 0.8, -0.5])))
    a = feedback_j(sys, P, law=law, reading=reading)
    b = feedback_j(other, P, law=law, reading=reading)
    for name in ("u", "omega", "branch", "theta_nh"):
        np.testing.assert_array_equal(
            np.asarray(getattr(a, name))[1:], np.asarray(getattr(b, name))[1:]
        )
    assert float(a.u[0]) != float(b.u[0]) or float(a.omega[0]) != float(b.omega[0])


# ---------------------------------------------------------------------------------------------
# 5: the second law's own contribution to V̇ (Section 4.2)
# ---------------------------------------------------------------------------------------------


def _check_vdot_identity(sys, P, out, g):
    """Check u S + ω ∂φ/∂θ against Δ (branch 0) or −|S|Z − K_ω (∂φ/∂θ)² (branch 1).

    ``P`` is (N, 3) or a batch (B, N, 3) with ``out`` the matching (batched) law output; S, Z,
    Δ are recomputed here from the exact gradient ``g = out.field.grad``. Returns the branches.
    """
    g = np.asarray(g)
    goal = np.asarray(out.field.goal)
    P = np.asarray(P)
    assert np.all(np.isfinite(g))
    Ku, Kw, Kz = (np.asarray(v) for v in (sys.Ku, sys.Kw, sys.Kz))
    S = g[..., 0] * np.cos(P[..., 2]) + g[..., 1] * np.sin(P[..., 2])
    Z = Ku * (g[..., 0] ** 2 + g[..., 1] ** 2) + Kz * (
        (P[..., 0] - goal[..., 0]) ** 2 + (P[..., 1] - goal[..., 1]) ** 2
    )
    err = np.asarray(heading_error_j(out.theta_nh, P[..., 2]))
    assert np.all(err >= -np.pi) and np.all(err <= np.pi)
    delta = Kw * g[..., 2] * err - np.abs(S) * Z  # (4.5)
    u, omega, branch = (np.asarray(v) for v in (out.u, out.omega, out.branch))
    lhs = u * S + omega * g[..., 2]
    descend = -np.abs(S) * Z - Kw * g[..., 2] ** 2
    scale = np.abs(u * S) + np.abs(omega * g[..., 2]) + np.abs(S) * Z + 1e-300
    tol = 1e-11 * scale
    assert set(np.unique(branch)) <= {BRANCH_TURN_TO_HEADING, BRANCH_DESCEND_THETA}
    turn = branch == BRANCH_TURN_TO_HEADING
    assert np.all(np.abs(lhs - delta)[turn] <= tol[turn])
    assert np.all(np.abs(lhs - descend)[~turn] <= tol[~turn])
    # The switch picks the branch by the sign of Δ (evaluated on the bracket in the library).
    assert np.all(delta[turn] <= tol[turn])
    assert np.all(delta[~turn] >= -tol[~turn])
    # Hence each agent's own contribution to V̇ is ≤ 0.
    assert np.all(lhs <= tol)
    return branch


@pytest.mark.parametrize(("n", "k"), [(2, 4.0), (2, 80.0), (3, 4.0)])
@pytest.mark.parametrize("reading", THETA_NH_READINGS)
@settings(max_examples=25, deadline=None)
@given(data=st.data())
def test_second_law_own_vdot_identity(n, k, reading, data):
    sys = SYSTEMS[(n, k)]
    P = data.draw(poses(n))
    assume(is_feasible(sys, P))
    P = jnp.asarray(P)
    out = feedback_j(sys, P, law="second", reading=reading)
    _check_vdot_identity(sys, P, out, out.field.grad)


@pytest.mark.parametrize("reading", THETA_NH_READINGS)
def test_second_law_identity_batch_covers_both_branches(reading):
    sys = SYSTEMS[(2, 4.0)]
    rng = np.random.default_rng(20110101)
    P = np.concatenate(
        [rng.uniform(-1, 1, (3000, 2, 2)), rng.uniform(-2 * np.pi, 2 * np.pi, (3000, 2, 1))],
        axis=-1,
    )
    P = P[[is_feasible(sys, p) for p in P]][:1000]
    assert len(P) >= 500

    def law_and_grad(p):
        out = feedback(sys, p, "second", reading)
        return out, out.field.grad

    out, g = jax.jit(jax.vmap(law_and_grad))(jnp.asarray(P))
    branch = _check_vdot_identity(sys, P, out, g)
    # Both branches of (4.4b) are exercised, so the identity was checked for each.
    assert np.any(branch == BRANCH_TURN_TO_HEADING)
    assert np.any(branch == BRANCH_DESCEND_THETA)


@pytest.mark.parametrize("law", ["first", "first-z"])
def test_first_law_has_no_branch_and_descends_in_speed(law):
    sys = SYSTEMS[(2, 4.0)]
    P = jnp.asarray([[0.6, 0.5, -1.0], [-0.3, 0.7, 0.4]])
    out = feedback_j(sys, P, law=law, reading="dipole")
    np.testing.assert_array_equal(np.asarray(out.branch), BRANCH_NONE)
    g = np.asarray(out.field.grad)
    S = g[:, 0] * np.cos(P[:, 2]) + g[:, 1] * np.sin(P[:, 2])
    # u = −K_u sgn(S) Q (or −sgn(S) Z): the forward part u·S of V̇ is ≤ 0.
    assert np.all(np.asarray(out.u) * np.asarray(S) <= 0.0)
    # ω opposes ∂φ/∂θ: the turning part ω ∂φ/∂θ is ≤ 0.
    assert np.all(np.asarray(out.omega) * g[:, 2] <= 0.0)
    if law == "first":
        Q = g[:, 0] ** 2 + g[:, 1] ** 2
        np.testing.assert_allclose(np.abs(np.asarray(out.u)), 10.0 * Q, rtol=1e-14)


# ---------------------------------------------------------------------------------------------
# 6: wrapped heading error
# ---------------------------------------------------------------------------------------------

wide = st.floats(-1e6, 1e6, allow_nan=False)


@settings(max_examples=50, deadline=None)
@given(theta_nh=wide, theta=wide)
def test_heading_error_range_and_congruence(theta_nh, theta):
    e = float(heading_error_j(theta_nh, theta))
    # Closed interval here: see test_wrap_angle_just_above_pi for the one-ulp endpoint issue.
    assert -np.pi <= e <= np.pi
    diff = theta_nh - theta
    # e ≡ θ_nh − θ (mod 2π), up to the rounding of a ~1e6 argument.
    assert angle_diff(e, diff) < 1e-9 * max(1.0, abs(diff))


@pytest.mark.parametrize(
    ("a", "expected"),
    [
        (np.pi, np.pi),
        (-np.pi, np.pi),
        (3 * np.pi, np.pi),
        (0.0, 0.0),
        (np.pi / 2, np.pi / 2),
        (-np.pi / 2, -np.pi / 2),
        (2 * np.pi + 1.0, 1.0),
        (-2 * np.pi - 1.0, -1.0),
    ],
)
def test_wrap_angle_values(a, expected):
    assert float(wrap_angle(a)) == pytest.approx(expected, abs=1e-14)
    assert -np.pi < float(wrap_angle(a)) <= np.pi


def test_wrap_angle_just_above_pi():
    a = np.nextafter(np.pi, 4.0)
    assert float(wrap_angle(a)) > -np.pi


# ---------------------------------------------------------------------------------------------
# 7: bad names
# ---------------------------------------------------------------------------------------------


def test_unknown_law_or_reading_raises():
    sys = SYSTEMS[(2, 4.0)]
    P = jnp.asarray([[0.6, 0.5, -1.0], [-0.3, 0.7, 0.4]])
    with pytest.raises(ValueError, match="law"):
        feedback_j(sys, P, law="third")
    with pytest.raises(ValueError, match="reading"):
        feedback_j(sys, P, law="second", reading="polar")
    with pytest.raises(ValueError, match="reading"):
        desired_heading(jnp.ones((2, 3)), P, P, reading="Dipole")
