"""Swarms at scale: the Verlet list, the O(N·K) diagnostics and the per-agent clearance."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dualarm as da
from dualarm.end_effectors.analysis import clearances, diagnostics, per_agent_clearance
from dualarm.end_effectors.assemble import assemble_system, initial_poses, step_control
from dualarm.end_effectors.run import initial_neighbours, segment_runner
from dualarm.end_effectors.trajectory import Trajectory
from dualarm.fields import verlet
from dualarm.fields.dipolar import split_structure
from dualarm.solvers import REASONS, rk4_step, rk4_step_looped

build_j = jax.jit(verlet.build)
usable_j = jax.jit(verlet.usable_at)


def swarm(n=12, **overrides):
    return da.load_scenario("swarm", {"swarm.n": n, "field.cell_capacity": 16, **overrides})


def moved_poses(sc, seed=0, scale=0.08, near_goal=False):
    """Starts (or goals) pushed around so that some pairs sit in the clip's blend zone. Near
    the goals φ_i is not saturated at 1 (far from them, with the far pairs' constant in G_i,
    it is, and V̇ is ~1e-13)."""
    P = np.array([a.goal for a in sc.agents]) if near_goal else initial_poses(sc)
    rng = np.random.default_rng(seed)
    return P + rng.uniform(-scale, scale, P.shape)


def test_list_holds_every_sensed_pair_within_half_the_skin():
    sc = swarm(200, **{"swarm.jitter": 0.05})
    sensing = assemble_system(sc).sensing
    q0 = initial_poses(sc)[:, :2]
    lst = build_j(q0, sensing)
    assert not bool(lst.overflow)
    half_skin = 0.5 * float(verlet.skin(sensing))
    rng = np.random.default_rng(3)
    step = rng.normal(size=q0.shape)
    step *= rng.uniform(0, 0.999 * half_skin, (len(q0), 1)) / np.linalg.norm(step, axis=1)[:, None]
    q1 = q0 + step
    kept = usable_j(q1, lst, sensing)
    np.testing.assert_array_equal(np.asarray(kept.reference), q0)  # still the list of q0
    d = np.linalg.norm(q1[:, None] - q1[None], axis=-1)
    idx, valid = np.asarray(kept.index), np.asarray(kept.valid)
    reach = float(sensing.cell_size)
    for i in range(len(q0)):
        sensed = set(np.flatnonzero((d[i] < reach) & (np.arange(len(q0)) != i)))
        listed = idx[i][valid[i]]
        assert sensed <= set(listed) and i not in listed and len(set(listed)) == len(listed)
    # one agent past half the skin: a list built where it is now
    q2 = q0.copy()
    q2[7] += [0.51 * float(verlet.skin(sensing)), 0.0]
    np.testing.assert_array_equal(np.asarray(usable_j(q2, lst, sensing).reference), q2)


@pytest.mark.parametrize("n", [12, pytest.param(4096, marks=pytest.mark.slow)])
def test_a_placeholder_is_always_rebuilt(n):
    sc = swarm(n)
    sensing = assemble_system(sc).sensing
    q = initial_poses(sc)[:, :2]
    empty = verlet.unbuilt(n, verlet.list_slots(sensing))
    for update in (verlet.refreshed, verlet.usable_at):
        lst = jax.jit(update)(q, empty, sensing)
        np.testing.assert_array_equal(np.asarray(lst.reference), q)
        assert not bool(lst.overflow) and int(np.asarray(lst.valid).sum()) > 0


def test_list_overflow_is_reported():
    sc = swarm(60, **{"field.sensing_radius": 50.0})  # every agent within reach of all others
    assert bool(build_j(initial_poses(sc)[:, :2], assemble_system(sc).sensing).overflow)


def test_looped_rk4_step_is_bit_for_bit_rk4():
    def f(y):
        return jnp.stack([jnp.sin(y[:, 1]) * y[:, 0], jnp.cos(y[:, 0]) - y[:, 1] ** 3], axis=1)

    y = jnp.asarray(np.random.default_rng(0).normal(size=(64, 2)))
    a = jax.jit(lambda y: rk4_step(f, y, 1e-2))(y)
    b = jax.jit(lambda y: rk4_step_looped(f, y, 1e-2))(y)
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def diagnostics_of(sc, poses, law="hybrid"):
    sys = assemble_system(sc, law)
    return sys, diagnostics(sys, poses, law, "dipole")


@pytest.mark.slow  # cold: 8 s per law; the default suite's 5 minutes
@pytest.mark.parametrize("law", ["hybrid", "second"])
def test_list_diagnostics_equal_the_all_pairs_ones(law):
    radius = {"field.sensing_radius": 0.15}  # lattice neighbours (0.2 apart) sensed or not
    cells, dense = swarm(16, **radius), swarm(16, **radius, **{"field.neighbours": "dense"})
    poses = np.stack(
        [moved_poses(cells, seed=0), *(moved_poses(cells, s, 0.02, near_goal=True) for s in (1, 2))]
    )
    sys_c, fast = diagnostics_of(cells, poses, law)
    sys_d, full = diagnostics_of(dense, poses, law)
    assert per_agent_clearance(sys_c) and not per_agent_clearance(sys_d)
    for name in ("phi", "V", "V_dot", "u", "omega", "theta_nh", "goal"):
        np.testing.assert_allclose(fast[name], full[name], rtol=1e-10, atol=1e-12, err_msg=name)
    np.testing.assert_array_equal(fast["branch"], full["branch"])
    assert np.all(np.abs(full["V_dot"][1:]) > 1e-3)  # V̇ is not trivially zero there
    # the nearest sensed clearance is the row minimum of the matrix where it is below R
    matrix = full["clearance"]  # (time, agent, other)
    lowest, which = matrix.min(axis=2), matrix.argmin(axis=2)
    sensed = lowest < cells.field.sensing_radius
    assert sensed.any() and (~sensed).any()
    np.testing.assert_allclose(fast["clearance"][sensed], lowest[sensed], rtol=1e-13)
    np.testing.assert_array_equal(fast["nearest"][sensed], which[sensed])
    assert np.all(np.isinf(fast["clearance"][~sensed])) and np.all(fast["nearest"][~sensed] == -1)
    # and the matrix of the all-pairs layout agrees with the direct computation
    direct = jax.jit(clearances)(sys_d, jnp.asarray(poses[0]))
    np.testing.assert_allclose(matrix[0], np.asarray(direct), rtol=1e-14)


def run(sc, t_end, law="hybrid"):
    sys = assemble_system(sc, law)
    numbers, structure = split_structure(sys)
    runner = segment_runner(law, "dipole", "rk4", 2, structure)
    extra = () if initial_neighbours(sys) is None else (initial_neighbours(sys),)
    args = (numbers, initial_poses(sc), step_control(sc), 0.0, t_end, np.array(1e-3), 1e-2, 5e-2)
    return runner(*args, *extra)


@pytest.mark.slow  # two runners compiled: ~15 s here
def test_verlet_run_equals_the_all_pairs_run_and_keeps_clearance():
    cells, dense = run(swarm(16), 1.0), run(swarm(16, **{"field.neighbours": "dense"}), 1.0)
    assert int(cells.steps) == int(dense.steps) == 1000 and int(cells.rejected) == 0
    assert REASONS[int(cells.status)] == REASONS[int(dense.status)] == "time_limit"
    np.testing.assert_allclose(np.asarray(cells.y_final), np.asarray(dense.y_final), atol=1e-12)
    assert 0 < float(cells.monitor_min) == pytest.approx(float(dense.monitor_min), rel=1e-12)
    assert float(cells.monitor_min) < 0.3  # the agents came within the sensing radius


@pytest.mark.slow  # a runner and the diagnostics compiled: ~15 s here
def test_swarm_summary_is_per_agent_and_small(tmp_path):
    traj = da.simulate(swarm(16, **{"solver.t_max": 0.3}))
    d = traj.data
    assert d.clearance.dims == ("time", "agent") and d.nearest.dims == ("time", "agent")
    s = traj.summary()
    others = list(d.other.values)
    for i, a in enumerate(s["agents"]):
        assert len(a["min_clearance"]) <= 1
        for name, value in a["min_clearance"].items():
            column = d.clearance.isel(agent=i).values
            assert value == float(column.min()) and 0 < value < 0.3
            t = int(column.argmin())
            assert others[int(d.nearest.isel(agent=i, time=t))] == name != a["name"]
    assert s["min_clearance"] > 0
    assert len(json.dumps(s)) < 600 * len(s["agents"])  # O(N), not O(N²)
    loaded = Trajectory.load(traj.save(tmp_path / "swarm.nc"))
    assert loaded.summary() == s
