"""Many agents: the sensing radius of (3.4), cell lists, the swarm scenario."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dualarm as da
from dualarm.end_effectors.analysis import clearances, min_clearance, neighbour_overflow
from dualarm.end_effectors.assemble import assemble_system, initial_poses, step_control
from dualarm.end_effectors.run import segment_runner
from dualarm.errors import ScenarioError
from dualarm.fields.dipolar import (
    navigation_function,
    own_gradients,
    own_gradients_autodiff,
    split_structure,
)
from dualarm.fields.neighbours import candidates, clip, pair_rho
from dualarm.solvers import REASONS

own_j = jax.jit(own_gradients)
auto_j = jax.jit(own_gradients_autodiff)


def swarm(n=12, **overrides):
    """The built-in swarm; 16 slots per cell unless overridden (tests share compiled shapes)."""
    return da.load_scenario("swarm", {"swarm.n": n, "field.cell_capacity": 16, **overrides})


def without_radius(sc):
    return sc.model_copy(update={"field": sc.field.model_copy(update={"sensing_radius": None})})


def assert_same_field(a, b, rtol=1e-12):
    for name in ("gamma", "log_b", "bracket", "log_scale", "goal"):
        x, y = np.asarray(getattr(a, name)), np.asarray(getattr(b, name))
        np.testing.assert_allclose(x, y, rtol=rtol, atol=1e-12, err_msg=name)


def moved_poses(sc, seed=0, scale=0.08):
    """Starts pushed around so that some pairs sit in the clip's blend zone."""
    P = initial_poses(sc)
    rng = np.random.default_rng(seed)
    return jnp.asarray(P + rng.uniform(-scale, scale, P.shape))


@pytest.mark.parametrize("neighbours", [pytest.param("cells", marks=pytest.mark.slow), "dense"])
def test_radius_beyond_the_domain_is_all_pairs(neighbours):
    sc = swarm(12, **{"field.sensing_radius": 50.0, "field.neighbours": neighbours})
    P = moved_poses(sc)
    cut, full = assemble_system(sc), assemble_system(without_radius(sc))
    assert not bool(neighbour_overflow(cut, P))
    assert_same_field(own_j(cut, P), own_j(full, P))


def test_clip_is_c1():
    clip_j = jax.jit(clip)
    u = jnp.array([0.5, 1.0])
    below, d_below = clip_j(u - 1e-9)
    above, d_above = clip_j(u + 1e-9)
    np.testing.assert_allclose(below, above, atol=1e-8)
    np.testing.assert_allclose(d_below, d_above, atol=1e-7)
    grid = jnp.linspace(0.01, 1.5, 2001)
    c, dc = map(np.asarray, clip_j(grid))
    assert np.all(np.diff(c) >= 0) and np.all(c <= 1.0) and np.all(dc >= 0)
    fd = (np.asarray(clip_j(grid + 1e-7)[0]) - np.asarray(clip_j(grid - 1e-7)[0])) / 2e-7
    np.testing.assert_allclose(fd, dc, atol=1e-6)


@pytest.mark.parametrize("neighbours", ["cells", "dense"])
def test_cutoff_gradients_match_autodiff_and_finite_differences(neighbours):
    sc = swarm(12, **{"field.sensing_radius": 0.3, "field.neighbours": neighbours})
    sys, P = assemble_system(sc), moved_poses(sc, seed=3)
    # some pairs must lie in the blend zone ½ < β/ρ < 1, or the clip is not exercised
    q = np.asarray(P[:, :2])
    beta = np.sum((q[:, None] - q[None]) ** 2, -1) - (2 * 0.05) ** 2
    u = beta / float(pair_rho(0.3, 0.1))
    assert np.any((u > 0.5) & (u < 1.0))
    fast = own_j(sys, P)
    assert_same_field(fast, auto_j(sys, P), rtol=1e-10)
    phi_i = jax.jit(navigation_function)
    h = 1e-6
    for i in range(12):
        fd = []
        for c in range(3):
            step = jnp.zeros_like(P).at[i, c].set(h)
            fd.append((phi_i(sys, P + step, i) - phi_i(sys, P - step, i)) / (2 * h))
        np.testing.assert_allclose(np.asarray(fast.grad[i]), np.array(fd), rtol=1e-5, atol=1e-9)


def test_cell_candidates_hold_every_sensed_pair():
    rng = np.random.default_rng(7)
    q = jnp.asarray(rng.uniform(-2, 2, (300, 2)))
    cell = 0.4
    cand = jax.jit(candidates, static_argnums=2)(q, jnp.asarray(cell), 16)
    assert not bool(cand.overflow)
    d = np.linalg.norm(np.asarray(q)[:, None] - np.asarray(q)[None], axis=-1)
    idx, valid = np.asarray(cand.index), np.asarray(cand.valid)
    for i in range(300):
        near = set(np.flatnonzero((d[i] < cell) & (np.arange(300) != i)))
        got = set(idx[i][valid[i]])
        assert near <= got
        assert i not in got and len(got) == valid[i].sum()  # no duplicates, never itself


def test_min_clearance_with_cells_is_exact():
    sc = swarm(12, **{"field.sensing_radius": 0.3})
    sys, P = assemble_system(sc), moved_poses(sc, seed=1)
    exact = float(jax.jit(lambda s, P: jnp.min(clearances(s, P)))(sys, P))
    assert float(jax.jit(min_clearance)(sys, P)) == pytest.approx(exact, rel=1e-14)


def run_swarm(sc, t_end):
    numbers, structure = split_structure(assemble_system(sc))
    runner = segment_runner("second", "dipole", "rk4", 2, structure)
    P0, control = initial_poses(sc), step_control(sc)
    return runner(numbers, P0, control, 0.0, t_end, jnp.asarray(sc.solver.dt), 1e-2, 5e-2)


# the two runs below share one compiled runner: 20 agents, 6 slots per cell
RUN_SWARM = {"field.cell_capacity": 6}


@pytest.mark.slow  # cold: 5–11 s; the default suite's 5 minutes
def test_overflow_is_reported_not_silent():
    # 20 agents in one column of 3 cells × 6 slots
    sc = swarm(20, **RUN_SWARM, **{"field.sensing_radius": 50.0})
    assert bool(jax.jit(neighbour_overflow)(assemble_system(sc), jnp.asarray(initial_poses(sc))))
    out = run_swarm(sc, 0.1)
    assert REASONS[int(out.status)] == "neighbour_overflow"
    assert int(out.steps) == 0


def test_swarm_keeps_clearance_and_senses_neighbours():
    sc = swarm(20, **RUN_SWARM)
    out = run_swarm(sc, 3.0)
    assert REASONS[int(out.status)] == "time_limit" and int(out.steps) >= 3000
    # the agents met inside the sensing radius, and never touched
    assert 0 < float(out.monitor_min) < sc.field.sensing_radius
    P0, P = initial_poses(sc), np.asarray(out.y_final)
    assert np.all(np.hypot(*(P - P0)[:, :2].T) > 0.2)  # they travelled towards their goals


@pytest.mark.parametrize(
    ("override", "field"),
    [
        ({"field.sensing_radius": 0.0}, "field.sensing_radius"),
        ({"field.sensing_radius": -1.0}, "field.sensing_radius"),
        ({"field.cell_capacity": 0}, "field.cell_capacity"),
        ({"field.neighbours": "kd"}, "field.neighbours"),
        ({"swarm.n": 0}, "swarm.n"),
        ({"swarm.spacing": 0.05}, "swarm.spacing"),
        ({"swarm.bogus": 1}, "swarm.bogus"),
    ],
)
def test_bad_scale_input_names_the_field(override, field):
    with pytest.raises(ScenarioError) as exc:
        da.load_scenario("swarm", override)
    assert exc.value.field == field


@pytest.mark.slow
def test_swarm_1024_keeps_clearance():
    sc = swarm(1024)
    out = run_swarm(sc, 1.0)  # dt = 1e-3
    assert int(out.steps) == 1000
    assert 0 < float(out.monitor_min) < 0.3
