"""Issue "converge from anywhere": the hybrid law, the stall detector, speed bounds, goal checks."""

from __future__ import annotations

import json
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import dualarm as da
from dualarm.cli import EXIT_NOT_ARRIVED
from dualarm.end_effectors.assemble import assemble_system
from dualarm.end_effectors.batch import run_batch
from dualarm.errors import ScenarioError
from dualarm.fields.dipolar import own_gradients
from dualarm.laws.feedback import feedback
from dualarm.laws.hybrid import fold_to_axis, soft_saturation, steering_system
from dualarm.scenario_kind import load_scenario
from dualarm.sweep.axes import random_starts

COARSE = {"field.k": 6.0, "solver.dt": 1e-3, "solver.t_max": 30.0}
# a fig4 start from which the second law stalls (found by `dualarm sweep fig4 --random-starts`)
STALLING = {
    "agents.leader.start": [-0.23400408455044408, -0.19444947319214342, 1.079232346004538],
    "agents.follower.start": [1.1227873225171714, -0.03474454956956197, -1.2539976116588045],
}


def test_stall_is_detected_while_it_happens_with_its_cause():
    traj = da.simulate(load_scenario("fig4", {**COARSE, **STALLING}), law="second")
    s = traj.summary()
    assert s["reason"] == "stalled"
    assert s["t_final"] < 10.0  # long before t_max = 30 s
    assert not s["arrived"]
    assert set(s["stalled_agents"]) and all(
        c in ("local_minimum", "mutual_deadlock", "sliding_set")
        for c in s["stalled_agents"].values()
    )


@pytest.mark.slow  # cold: 5–11 s; the default suite's 5 minutes
def test_segments_do_not_change_where_a_run_stalls():
    sc = load_scenario("fig4", {**COARSE, **STALLING})
    quiet = da.simulate(sc, law="second", evaluation="array")
    ticks = []
    loud = da.simulate(sc, law="second", evaluation="array", progress=lambda t, _: ticks.append(t))
    assert len(ticks) > 2
    assert quiet.summary()["t_final"] == loud.summary()["t_final"]
    np.testing.assert_array_equal(quiet.data.x.values[-1], loud.data.x.values[-1])


def test_hybrid_arrives_from_that_start():
    s = da.simulate(load_scenario("fig4", {**COARSE, **STALLING}), law="hybrid").summary()
    assert s["converged"] and s["arrived"]


@settings(max_examples=3, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_hybrid_converges_without_collision_from_random_starts(seed):
    """32 random feasible starts (every agent, any heading) per draw, in fig7's geometry (the
    crossing; 1000 of 1000 starts arrive in docs/convergence.md, so a second failure among 32
    would be a regression, not chance: fig5's 99.4 % would make that a few per cent)."""
    base = load_scenario("fig7", COARSE)
    rows = random_starts(base, 32, seed=seed)
    scenarios = [load_scenario("fig7", {**COARSE, **r}) for r in rows]
    out = run_batch(scenarios, law="hybrid")
    reasons = [r["reason"] for r in out]
    assert reasons.count("converged") >= 31, reasons  # the measured basin is ≥ 99 %
    assert all(r not in ("numerical_fault", "left_feasible_set") for r in reasons)
    assert min(r["min_clearance"] for r in out) > 0


def test_hybrid_commands_respect_their_bounds_and_descend_the_field():
    sc = load_scenario("ring4", {"limits.u_max": 0.5, "limits.omega_max": 4.0})
    traj = da.simulate(sc)
    d = traj.data
    assert traj.summary()["converged"]
    assert float(np.abs(d.u).max()) < 0.5 and float(np.abs(d.omega).max()) < 4.0
    # own motion never climbs the steered field: S_ii u_i ≤ 0 at every recorded pose
    sys = assemble_system(sc, "hybrid")
    poses = np.stack([d.x.values, d.y.values, d.theta.values], axis=-1)[::20]
    own = jax.jit(jax.vmap(lambda P: own_gradients(steering_system(sys), P).bracket))(poses)
    heading = np.stack([np.cos(poses[..., 2]), np.sin(poses[..., 2])], axis=-1)
    s_ii = np.sum(np.asarray(own)[..., :2] * heading, axis=-1)
    u = d.u.values[::20]
    assert np.all(s_ii * u <= 1e-12)


def test_lone_agent_steered_field_never_increases():
    """One leader, two obstacles: φ (λ = 0) depends on the position only, so φ̇ = S u ≤ 0."""
    raw = {
        "agents": [{"name": "hand", "start": [0.8, 0.6, 2.0], "goal": [0.105, 0.0, -np.pi]}],
        "obstacles": [
            {"name": "object", "center": [0.0, 0.0], "radius": 0.1},
            {"name": "post", "center": [0.45, 0.3], "radius": 0.05},
        ],
        "law": "hybrid",
        "field": {"k": 6.0},
        "solver": {"dt": 1e-3, "t_max": 20.0},
    }
    traj = da.simulate(raw)
    assert traj.summary()["law"] == "hybrid" and traj.summary()["converged"]
    phi = traj.data.phi.values[:, 0]
    assert np.all(np.diff(phi) <= 1e-9 * np.maximum(1.0, phi[:-1]))
    assert phi[-1] < 1e-3 * phi[0]


@pytest.mark.slow  # cold: 5–8 s; the default suite's 5 minutes
def test_thesis_law_is_clipped_only_when_asked():
    P = jnp.asarray([[0.8, 0.8, -np.pi / 2], [-0.8, 0.8, -np.pi / 2]])
    unbounded = feedback(assemble_system(load_scenario("fig4")), P, "second")
    bounded = feedback(assemble_system(load_scenario("fig4", {"limits.u_max": 0.5})), P, "second")
    assert float(jnp.max(jnp.abs(unbounded.u))) > 0.5
    assert float(jnp.max(jnp.abs(bounded.u))) <= 0.5


def test_soft_saturation_and_axis_fold():
    x = jnp.linspace(-50, 50, 101)
    y = soft_saturation(x, jnp.asarray(2.0))
    assert jnp.all(jnp.abs(y) < 2.0) and jnp.all(jnp.diff(y) > 0)
    np.testing.assert_array_equal(soft_saturation(x, jnp.asarray(jnp.inf)), x)
    e = jnp.linspace(-np.pi + 1e-9, np.pi, 201)
    f = fold_to_axis(e)
    assert jnp.all((f > -np.pi / 2) & (f <= np.pi / 2))
    np.testing.assert_allclose(np.cos(2 * f), np.cos(2 * e), atol=1e-12)


def test_a_state_beyond_the_stated_bound_is_never_taken():
    """The starts lie at |x| = |y| = 0.8: every first step leaves a bound of 0.79, so the run
    stops at once as a fault, keeping the last good state (the start)."""
    traj = da.simulate(load_scenario("fig4", {**COARSE, "solver.state_bound": 0.79}), law="second")
    s = traj.summary()
    assert s["reason"] == "numerical_fault" and s["steps"] == 0
    assert s["agents"][0]["final"][:2] == [0.8, 0.8]


def test_goal_inside_an_obstacle_is_rejected_unless_declared():
    with pytest.raises(ScenarioError, match=r"agents\.leader\.goal lies inside or on obstacle"):
        load_scenario("fig4", {"agents.leader.goal": [0.05, 0.0, 0.0]})
    sc = load_scenario(
        "fig4", {"agents.leader.goal": [0.05, 0.0, 0.0], "agents.leader.goal_in_obstacle": True}
    )
    assert sc.agents[0].goal_in_obstacle
    with pytest.raises(ScenarioError, match="lies in no obstacle"):
        load_scenario("fig4", {"agents.leader.goal_in_obstacle": True})


def test_robust_arrives_as_declared():
    s = da.simulate("robust", law="hybrid").summary()
    assert s["reason"] == "stalled" and s["arrived"]
    assert s["stalled_agents"] == {"leader": "goal_blocked"}


def test_cli_exit_status_says_whether_the_run_arrived():
    """Through a real process (the status the shell sees; an in-process CLI run would also
    switch on JAX's persistent cache for the rest of the test session)."""

    def dualarm(*args: str) -> subprocess.CompletedProcess:
        cmd = [sys.executable, "-m", "dualarm.cli", *args]
        return subprocess.run(cmd, capture_output=True, text=True, timeout=300)

    sets = [f"--set={k}={v}" for k, v in {**COARSE, **STALLING}.items()]
    stalled = dualarm("run", "fig4", "--law", "2", "--json", *sets)
    assert stalled.returncode == EXIT_NOT_ARRIVED, stalled.stderr
    assert json.loads(stalled.stdout)["reason"] == "stalled"
    allowed = dualarm("run", "fig4", "--law", "2", "--json", "--allow-unconverged", *sets)
    assert allowed.returncode == 0, allowed.stderr
    bad = dualarm("run", "fig4", "--set", "agents.leader.goal=[0, 0, 0]")
    assert bad.returncode == 2 and "agents.leader.goal" in bad.stderr
