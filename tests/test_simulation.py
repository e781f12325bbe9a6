"""Whole runs: the thesis's scenarios converge, V̇ (4.9) matches V along a run, faults are kept."""

from __future__ import annotations

import numpy as np
import pytest

import dualarm as da
from dualarm.end_effectors.trajectory import Trajectory


def assert_reached(traj: Trajectory, pos_tol=1e-3, head_tol=1e-2):
    s = traj.summary()
    assert s["converged"], s["reason"]
    for agent in s["agents"]:
        assert agent["position_error"] <= pos_tol, agent
        assert agent["heading_error"] <= head_tol, agent
    # never touching the object, the extra obstacles or each other, at any recorded instant
    assert float(traj.data.min_clearance.min()) > 0
    return s


@pytest.mark.parametrize(
    "name", ["fig4", "fig5", "fig6", "fig7", pytest.param("ring3", marks=pytest.mark.slow)]
)
def test_thesis_scenario_converges_with_the_second_law(name):
    # ring3 runs the hybrid law at dt = 1e-3; the second law needs the step it was tuned at
    overrides = {"solver.dt": 1e-4} if name == "ring3" else {}
    traj = da.simulate(da.load_scenario(name, overrides), law="second")
    assert_reached(traj)


@pytest.mark.parametrize("name", ["ring3", pytest.param("ring4", marks=pytest.mark.slow)])
def test_hybrid_scenario_converges_at_the_coarse_step(name):
    assert da.load_scenario(name).law == "hybrid"
    assert_reached(da.simulate(name))


def test_v_dot_identity_integrates_to_the_change_of_v():
    """∫ V̇ dt by (4.9) equals V(t1) − V(t0) along a simulated trajectory."""
    sc = da.load_scenario(
        "fig4",
        {"solver.t_max": 0.4, "solver.record_dt": 1e-4, "solver.segments": 1, "field.k": 4.0},
    )
    traj = da.simulate(sc)
    t = traj.data.time.values
    V = traj.data.V.values
    Vdot = traj.data.V_dot.values
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (Vdot[1:] + Vdot[:-1]) * np.diff(t))])
    scale = abs(V[0] - V[-1])
    assert scale > 1e-3
    np.testing.assert_allclose(V - V[0], integral, atol=2e-3 * scale)
    # V falls overall, but not monotonically: the cross terms Σ_{j≠i} ∂φ_j/∂p_i of (4.9) are not
    # sign-definite, so V̇ > 0 at some instants (docs/reproduction.md).
    assert V[-1] < 0.5 * V[0]


def test_trajectory_round_trips_through_netcdf(tmp_path):
    traj = da.simulate(da.load_scenario("fig4", {"solver.t_max": 2.0}), theta_nh="thesis")
    path = traj.save(tmp_path / "t.nc")
    back = Trajectory.load(path)
    assert back.summary() == traj.summary()
    assert back.data.attrs["theta_nh"] == "thesis"
    again = da.load_scenario(_scenario_file(tmp_path, back))
    assert again.field == traj_scenario_field(traj)


def _scenario_file(tmp_path, traj):
    p = tmp_path / "back.toml"
    p.write_text(traj.data.attrs["scenario_toml"])
    return p


def traj_scenario_field(traj):
    import tomllib

    return da.Scenario.model_validate(tomllib.loads(traj.data.attrs["scenario_toml"])).field


def test_numerical_fault_is_reported_and_the_trajectory_kept():
    # an absurd step, with subdivision disabled (dt_min = dt), jumps into the object
    sc = da.load_scenario(
        "fig4",
        {"solver.dt": 0.05, "solver.dt_min": 0.05, "solver.dt_max": 0.05, "solver.t_max": 5.0},
    )
    traj = da.simulate(sc)
    s = traj.summary()
    assert s["reason"] in ("numerical_fault", "left_feasible_set")
    assert not s["converged"]
    assert traj.data.sizes["time"] >= 2
    assert np.all(np.isfinite(traj.data.x.values))


def test_underestimated_object_radius_stops_agents_at_the_boundary():
    """Section 4.3: with the goal inside the object, the agents stop at its boundary."""
    traj = da.simulate("robust")
    d = traj.data
    clearance_to_object = d.clearance.sel(other="object")
    assert float(clearance_to_object.min()) > 0  # never enters
    final = clearance_to_object.isel(time=-1).values
    assert np.all(final < 0.01), final  # ends at the boundary (object radius 0.1)


def test_first_law_as_printed_does_not_move_where_phi_is_flat():
    """Evidence for docs/reproduction.md: with k = 80, γ > 1 at the start of fig4, so
    |∇φ|² ≈ 0 and u = −K_u sgn(S) |∇φ|² leaves the leader where it is."""
    traj = da.simulate(da.load_scenario("fig4", {"solver.t_max": 2.0}), law="first")
    d = traj.data.sel(agent="leader")
    moved = np.hypot(d.x - d.x[0], d.y - d.y[0]).max()
    assert float(moved) < 1e-3
    assert traj.summary()["V_final"] > 0.99


def test_first_law_converges_on_fig4_with_the_dipole_active():
    """The thesis could not make (4.1) work; with k = 6, ε_nh = 0.01 it converges."""
    traj = da.simulate("fig4_first")
    assert traj.data.attrs["law"] == "first"
    assert_reached(traj)


def test_reported_k_stalls_in_the_crossing_case():
    """Evidence for docs/reproduction.md: fig7 with the thesis's k = 72 stops short."""
    sc = da.load_scenario("fig7", {"field.k": 72.0, "field.eps_nh": 0.1, "solver.t_max": 10.0})
    s = da.simulate(sc).summary()
    assert not s["converged"]
    assert max(a["position_error"] for a in s["agents"]) > 0.05


def test_first_z_variant_moves_the_agents_to_the_object():
    traj = da.simulate(da.load_scenario("fig4", {"solver.t_max": 10.0}), law="first-z")
    s = traj.summary()
    assert all(a["position_error"] < 0.02 for a in s["agents"]), s["agents"]
    assert s["min_clearance"] > 0


def test_obstacles_on_the_way_are_avoided_with_clearance():
    """fig5/fig6 put an obstacle on the unobstructed path; the agent must go round it."""
    for name, agent in (("fig5", "leader"), ("fig6", "follower")):
        traj = da.simulate(name)
        c = traj.data.clearance.sel(agent=agent, other="obstacle")
        assert float(c.min()) > 0
        free = da.simulate(
            da.load_scenario(
                name, {"obstacles": [o for o in _raw(name)["obstacles"] if o["name"] == "object"]}
            )
        )
        d = free.data.sel(agent=agent)
        cx, cy = _raw(name)["obstacles"][1]["center"]
        # without the obstacle the same agent would have driven through it
        assert float(np.hypot(d.x - cx, d.y - cy).min()) < _raw(name)["obstacles"][1]["radius"]


def _raw(name):
    from dualarm.scenario_files import load_raw

    return load_raw(name)


def test_thesis_reading_of_theta_nh_leaves_the_follower_short():
    """Evidence for the default reading of (4.7): with (4.2) + θ_d the follower, whose goal
    heading turns with the leader, stalls in fig7 where the dipole reading converges."""
    sc = da.load_scenario("fig7", {"solver.t_max": 10.0})
    s = da.simulate(sc, theta_nh="thesis").summary()
    assert not s["converged"]
    follower = next(a for a in s["agents"] if a["name"] == "follower")
    assert follower["position_error"] > 5e-3


def test_segments_do_not_change_the_steps():
    """A run cut into segments (for progress) takes exactly the steps of an uncut run, even
    after subdivided steps have moved it off the dt grid (fig4_first, coarse dt, stalls)."""
    base = ["solver.dt=1e-3", "solver.t_max=3.0", "field.k=4.0"]
    finals, reported = [], []
    for segments in (1, 4):
        sc = da.load_scenario("fig4_first", [*base, f"solver.segments={segments}"])
        # with a progress callback the run is cut as asked; without one, as few cuts as fit
        s = da.simulate(sc, progress=lambda t, _: reported.append(t)).summary()
        finals.append((s["steps"], [a["final"] for a in s["agents"]]))
    quiet = da.simulate(sc).summary()
    assert len(reported) == 1 + 4
    assert finals[0] == finals[1] == (quiet["steps"], [a["final"] for a in quiet["agents"]])


@pytest.mark.parametrize(
    "extra",
    [
        pytest.param(["solver.dt=1e-3", "solver.record_dt=1e-3"], marks=pytest.mark.slow),
        ["solver.segments=7", "solver.record_dt=2e-3"],  # segment ends, the slack at once
    ],
)
def test_samples_fall_on_the_record_grid(extra):
    """Every recorded sample is on t0 + n·record_dt (the last may be where the run stopped):
    no sample skipped where round-off left t a hair short, none shifted by a segment's end."""
    sc = da.load_scenario("fig7", ["solver.t_max=1.5", *extra])
    t = da.simulate(sc).data.time.values
    grid = t[:-1] / sc.solver.record_dt
    np.testing.assert_allclose(grid, np.round(grid), atol=1e-6)
    np.testing.assert_allclose(np.diff(t[:-1]), sc.solver.record_dt, rtol=1e-9)
