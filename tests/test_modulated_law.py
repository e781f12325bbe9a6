"""The modulated law (laws/modulated.py): its attractor, its modulation at a boundary, its barrier,
scale invariance, and arrival without collision from random starts in a mixed world."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dualarm.end_effectors.assemble import assemble_system, initial_poses
from dualarm.end_effectors.batch import run_batch
from dualarm.laws.feedback import feedback
from dualarm.laws.modulated import (
    MARGIN,
    STANDOFF,
    Surroundings,
    barrier_interval,
    dipolar_attractor,
    heading_target,
    modulate,
    surroundings,
)
from dualarm.scenario_kind import load_scenario
from dualarm.sweep.axes import random_starts

finite = st.floats(-5.0, 5.0, allow_nan=False)
angle = st.floats(-np.pi, np.pi, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(x=finite, y=finite, gx=finite, gy=finite, th=angle, scale=st.floats(0.01, 100.0))
def test_the_attractor_shrinks_the_distance_everywhere_and_is_homogeneous(x, y, gx, gy, th, scale):
    q = jnp.array([[x, y]])
    goal = jnp.array([[gx, gy, th]])
    gain = jnp.array([8.0])
    f = dipolar_attractor(q, goal, gain)
    e = q - goal[:, :2]
    dist = float(jnp.linalg.norm(e))
    if dist > 1e-9:
        # d‖e‖/dt = −Kv c ‖e‖ exactly (the turning part is perpendicular to e)
        np.testing.assert_allclose(float(jnp.sum(e * f)) / dist, -8.0 * 0.5 * dist, rtol=1e-9)
    scaled_q = goal[:, :2] + scale * e
    np.testing.assert_allclose(
        dipolar_attractor(scaled_q, goal, gain), scale * f, rtol=1e-9, atol=1e-12
    )


def test_the_attractor_arrives_from_behind_the_goal():
    """Integrated alone, the flow from the front of the goal swings round and arrives along +n_d."""
    goal = jnp.array([[0.0, 0.0, 0.0]])  # n_d = +x: arrival from x < 0, moving +x
    q = jnp.array([[1.0, 0.01]])
    gain = jnp.array([1.0])
    q = jax.lax.fori_loop(0, 20000, lambda _, q: q + 1e-3 * dipolar_attractor(q, goal, gain), q)
    f = dipolar_attractor(q, goal, gain)
    assert float(jnp.linalg.norm(q)) < 1e-3
    assert float(q[0, 0]) < 0 and float(f[0, 0]) > 0
    assert abs(float(f[0, 1])) < 0.05 * abs(float(f[0, 0]))


def _one_column(clearance, normal, reference, agent=False):
    return Surroundings(
        clearance=jnp.array([[clearance]]),
        normal=jnp.array([[normal]]),
        reference=jnp.array([[reference]]),
        agent=jnp.array([[agent]]),
        used=jnp.array([[True]]),
        goal_clearance=jnp.array([[1.0]]),
    )


@settings(max_examples=80, deadline=None)
@given(vx=finite, vy=finite, a=angle, tilt=st.floats(-1.1, 1.1), agent=st.booleans())
def test_at_a_boundary_the_modulated_flow_never_points_inside(vx, vy, a, tilt, agent):
    normal = np.array([np.cos(a), np.sin(a)])
    tangent = np.array([-normal[1], normal[0]])
    reference = normal + np.tan(tilt) * tangent
    reference = reference / np.linalg.norm(reference)
    s = _one_column(0.0, normal, reference, agent)
    v = modulate(jnp.array([[vx, vy]]), s, jnp.array([1.0]))
    assert float(jnp.dot(v[0], jnp.asarray(normal))) >= -1e-9 * (1 + abs(vx) + abs(vy))


@settings(max_examples=60, deadline=None)
@given(
    u=st.floats(-10, 10), th=angle, c=st.floats(0.0, 1.0), a=angle, agent=st.booleans(),
    ref=st.sampled_from([0.0, 1e-3, 0.05, 0.5, 2.0]),
)  # fmt: skip
def test_the_barrier_interval_holds_and_contains_zero(u, th, c, a, agent, ref):
    normal = np.array([np.cos(a), np.sin(a)])
    s = _one_column(c, normal, normal, agent)
    heading = jnp.array([[np.cos(th), np.sin(th)]])
    floor = jnp.array([[0.3 * c]])
    rate = jnp.array([8.0])
    reference = jnp.array([[ref]])
    out = float(barrier_interval(jnp.array([u]), heading, s, rate, floor, reference)[0])
    alpha = 8.0 * (0.5 if agent else 1.0)
    gap = 0.7 * c
    allowed = alpha * gap * (min(1.0, gap / ref) if ref > 0 else 1.0)  # γ(g) = α g min(1, g/ref)
    assert out * float(heading[0] @ normal) >= -allowed * (1 + 1e-12) - 1e-15
    assert abs(out) <= abs(u) + 1e-12 and out * u >= 0  # clipped towards 0, never reversed
    zero = barrier_interval(jnp.array([0.0]), heading, s, rate, floor, reference)
    assert float(zero[0]) == 0.0
    # below its floor no approach at all
    below = barrier_interval(jnp.array([u]), heading, s, rate, jnp.array([[2 * c]]), reference)
    assert float(below[0]) * float(heading[0] @ normal) >= -1e-12


def test_a_held_agent_keeps_a_hyperbolic_share_of_its_reference_at_coarse_steps():
    """An agent driven straight at a boundary for 30 s at dt = 1e-2 (Euler, the worst case):
    within its reference the barrier's rate is quadratic, so the clearance decays as
    ``c_ref / (1 + α t)`` — 0.4 % of the reference after 30 s at α = 8 — where the linear
    rate's ``e^{−αt}`` would reach the round-off floor (issue 23, item 4)."""
    ref, alpha, dt = 6e-3, 8.0, 1e-2
    heading = jnp.array([[0.0, -1.0]])  # straight into the boundary below
    up = np.array([0.0, 1.0])

    def held(reference):
        def step(_, c):
            s = _one_column(c, up, up)
            u = barrier_interval(jnp.array([5.0]), heading, s, jnp.array([alpha]),
                                 jnp.array([[1e-9]]), reference)  # fmt: skip
            return c - dt * u[0]

        return float(jax.jit(lambda: jax.lax.fori_loop(0, 3000, step, jnp.float64(ref)))())

    hyperbolic = ref / (1 + alpha * 30.0)
    assert 0.9 * hyperbolic <= held(jnp.array([[ref]])) < 2 * hyperbolic
    assert held(None) < 1e-8  # the linear rate: down to its floor


@settings(max_examples=60, deadline=None)
@given(vx=finite, vy=finite, a=angle, depth=st.floats(0.0, 2.0), agent=st.booleans())
def test_the_heading_turns_outwards_only_within_the_standoff(vx, vy, a, depth, agent):
    """Within STANDOFF of the margin the heading's target leans out of the boundary (so that a
    heading lagging the tangent flow cannot slide along at round-off distance); beyond, it is
    the flow itself."""
    normal = np.array([np.cos(a), np.sin(a)])
    band = STANDOFF * MARGIN * 1.0
    s = _one_column(depth * band, normal, normal, agent)
    v = jnp.array([[vx, vy]])
    aim = heading_target(v, s, jnp.array([1.0]))
    if depth >= 1.0:  # (at depth 1 exactly, the band's rounding may leave ~1e-16 of a lean)
        np.testing.assert_allclose(aim, v, rtol=1e-12, atol=1e-300)
    else:
        speed = float(jnp.linalg.norm(v))
        lean = float(jnp.dot(aim[0] - v[0], jnp.asarray(normal)))
        np.testing.assert_allclose(lean, (1.0 - depth) * speed, rtol=1e-9, atol=1e-12)


def test_the_law_is_the_default_and_needs_no_k():
    sc = load_scenario("cluttered")
    assert sc.law == "modulated"
    assert "k" not in sc.field.model_fields_set


def test_commands_are_scale_free():
    """Every length ×10: the same ω, ten times the u (no bound on u by default)."""
    sc = load_scenario("cluttered", {"agents.leader.start": [0.3, 0.2, 1.0]})
    sys1 = jax.tree.map(jnp.asarray, assemble_system(sc))
    P = jnp.asarray(initial_poses(sc))
    scale = 10.0

    def scaled(x):
        return x * scale

    sys10 = sys1._replace(
        goal=sys1.goal.at[:, :2].multiply(scale),
        obstacle_center=scaled(sys1.obstacle_center),
        obstacle_radius=scaled(sys1.obstacle_radius),
        edge_b=scaled(sys1.edge_b),
        shapes=jax.tree.map(scaled, sys1.shapes),  # every shape parameter is a length here
    )
    # the box's rotation (cos, sin of its angle) is not a length: restore it
    groups = dict(sys10.shapes.groups)
    groups["box"] = {**groups["box"], "rotation": sys1.shapes.groups["box"]["rotation"]}
    sys10 = sys10._replace(shapes=type(sys1.shapes)(groups))
    law = jax.jit(lambda sys, P: feedback(sys, P, "modulated", "dipole"))
    out1 = law(sys1, P)
    out10 = law(sys10, P.at[:, :2].multiply(scale))
    np.testing.assert_allclose(out10.u, scale * out1.u, rtol=1e-9)
    np.testing.assert_allclose(out10.omega, out1.omega, rtol=1e-9, atol=1e-12)


def test_surroundings_see_every_shape_with_unit_normals():
    sc = load_scenario("cluttered")
    sys = jax.tree.map(jnp.asarray, assemble_system(sc))
    P = jnp.asarray(initial_poses(sc))
    s = jax.jit(surroundings)(sys, P, jnp.asarray([[0.105, 0.0, -np.pi], [-0.105, 0.0, 0.0]]))
    assert s.clearance.shape == (2, 2 + len(sc.obstacles))
    norms = jnp.linalg.norm(s.normal, axis=-1)
    np.testing.assert_allclose(jnp.where(s.used, norms, 1.0), 1.0, rtol=1e-12)
    assert bool(jnp.all(jnp.sum(s.normal * s.reference, axis=-1)[s.used] > 0))


@pytest.mark.slow  # its own batch kernel (≈ 14 s cold); the 1000-start study is committed
@settings(max_examples=1, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_arrives_without_collision_from_random_starts_in_a_mixed_world(seed):
    """32 random feasible starts per draw in `cluttered` (circles, capsules, boxes; the law and k
    left out): 512 of 512 arrive in docs/convergence.md, so a second failure would be a
    regression."""
    base = load_scenario("cluttered")
    rows = random_starts(base, 32, seed=seed)
    out = run_batch([load_scenario("cluttered", r) for r in rows])
    reasons = [r["reason"] for r in out]
    assert reasons.count("converged") >= 31, reasons
    assert all(r not in ("numerical_fault", "left_feasible_set") for r in reasons)
    assert min(r["min_clearance"] for r in out) > 0


def _causes(scenario, finals):
    from dualarm.end_effectors.outcome import stall_causes
    from dualarm.fields.dipolar import split_structure

    sys = assemble_system(scenario)
    numbers, structure = split_structure(
        jax.tree.map(lambda x: np.asarray(x)[None], sys), batched=True
    )
    n = len(scenario.agents)
    return stall_causes(
        numbers, structure, np.asarray(finals)[None], scenario.law, scenario.theta_nh,
        np.array([scenario.stop.position_tol]), np.array([scenario.stop.heading_tol]),
        np.zeros((1, n), dtype=bool),
    )[0]  # fmt: skip


def test_an_agent_at_its_goal_position_is_not_a_local_minimum():
    sc = load_scenario("fig4", {"law": "modulated"})
    # the leader on its goal's position with the heading off; the follower at its goal
    finals = [[0.105, 0.0, -np.pi + 0.5], [-0.105, 0.0, np.pi - 0.5 - np.pi]]
    causes = _causes(sc, finals)
    assert causes[0] == "heading_only"


def test_stall_causes_do_not_depend_on_the_length_scale():
    """The same stalled state with every length ×10: the same causes (thresholds are relative)."""
    finals = np.array([[-0.3, 0.02, 0.0], [-0.31, 0.03, np.pi]])
    small = load_scenario("fig4", {"law": "modulated"})
    big = load_scenario(
        "fig4",
        {
            "law": "modulated",
            "agents.leader.goal": [1.05, 0.0, -np.pi],
            "obstacles.object.radius": 1.0,
            "stop.position_tol": 1e-2,
        },
    )
    big_finals = finals.copy()
    big_finals[:, :2] *= 10
    assert _causes(small, finals) == _causes(big, big_finals)
    assert _causes(small, finals)[0] == "mutual_deadlock"


def test_the_stall_measure_counts_a_reversed_heading_as_on_the_goals_axis():
    """An agent at its goal position facing backwards (the modulated and hybrid laws arrive
    so, then turn round) adds nothing to the stall detector's measure; a quarter turn off adds
    π/2 in heading tolerances; a position error adds in position tolerances. (The follower
    stands at its goal, the mirror image of wherever the leader is.)"""
    from dualarm.end_effectors.run import goal_distance

    sc = load_scenario("fig4", {"law": "modulated"})
    sys = assemble_system(sc)
    leader_goal = np.asarray(sc.agents[0].goal, float)

    def measure(leader):
        follower_goal = [-leader[0], leader[1], np.pi - leader[2]]  # fig4's mirror formation
        return float(goal_distance(sys, jnp.asarray([leader, follower_goal]), 1e-3, 1e-2))

    assert measure(leader_goal + [0, 0, np.pi]) < 1e-9
    assert measure(leader_goal + [0, 0, np.pi / 2]) == pytest.approx(np.pi / 2 / 1e-2, rel=1e-9)
    assert measure(leader_goal + [0.02, 0, 0]) == pytest.approx(20.0, rel=1e-9)


@pytest.mark.slow  # ≈ 40 s cold (a 4-agent C kernel); the rate itself is in the default run
@pytest.mark.parametrize("name", ["ring4", "arm_link"])
def test_coarse_steps_keep_a_ten_thousandth_of_the_scene(name):
    """At dt = 1e-2 from random starts (seed 3, the first 64 of docs/convergence.md's 256): every
    run arrives and none comes within 1e-4 of the scene (≈ 1 m: starts within 1.4 m of the
    object) of a collision; with the linear barrier rate ring4 reached 1.7e-5 m, arm_link
    4.5e-5 m (issue 23, item 4)."""
    base = load_scenario(name, {"law": "modulated"})
    rows = random_starts(base, 64, seed=3)
    settings_ = {"law": "modulated", "solver.dt": 1e-2, "solver.t_max": 30.0}
    out = run_batch([load_scenario(name, {**r, **settings_}) for r in rows])
    assert [r["reason"] for r in out].count("converged") == 64
    assert min(r["min_clearance"] for r in out) >= 1e-4


def test_the_forward_variant_turns_to_the_flow_not_its_axis():
    """`modulated-forward`: an agent facing away from its flow turns round (the modulated law
    drives backwards instead: ω ≈ 0 and u < 0); facing along it, both laws agree."""
    goal_left = {"agents.leader.start": [0.6, 0.6, -np.pi / 4]}  # the flow points towards −x
    sc = load_scenario("fig4", goal_left)
    sys = jax.tree.map(jnp.asarray, assemble_system(sc, "modulated"))
    P = jnp.asarray(initial_poses(sc))
    law = jax.jit(feedback, static_argnums=(2, 3))
    both = {name: law(sys, P, name, "dipole") for name in ("modulated", "modulated-forward")}
    flow = float(both["modulated"].theta_nh[0])
    away = P.at[0, 2].set(flow + np.pi)  # the leader's back to its flow
    back = law(sys, away, "modulated", "dipole")
    fwd = law(sys, away, "modulated-forward", "dipole")
    assert abs(float(back.omega[0])) < 1e-6 and float(back.u[0]) < 0
    assert abs(float(fwd.omega[0])) > 1.0
    along = P.at[:, 2].set(both["modulated"].theta_nh)  # every agent facing along its flow
    np.testing.assert_allclose(
        law(sys, along, "modulated-forward", "dipole").omega,
        law(sys, along, "modulated", "dipole").omega,
        atol=1e-12,
    )


@pytest.mark.parametrize("heading", [1.0, -np.pi])
def test_an_agent_sensed_inside_a_shape_is_led_out_not_given_nan(heading):
    """A hand sensed over a box (the planar arms pass above the object: inside its core, where
    ∇d² is zero) gets a finite command whose motion leads away from the box's centre."""
    sc = load_scenario("grasp_box").arms
    sys = jax.tree.map(jnp.asarray, assemble_system(sc, "modulated"))
    for x, y in ((0.09, 0.02), (0.05, -0.03)):
        P = jnp.asarray(initial_poses(sc)).at[0].set(jnp.array([x, y, heading]))
        out = jax.jit(feedback, static_argnums=(2, 3))(sys, P, "modulated", "dipole")
        assert np.all(np.isfinite(np.asarray(out.u))) and np.all(np.isfinite(out.omega))
        step = float(out.u[0]) * np.array([np.cos(heading), np.sin(heading)])
        assert step @ np.array([x, y]) >= 0  # not further in
