"""The robot (issue 6): Jacobians, resolved-rate tracking, joint limits, reachability errors,
and the MuJoCo grasp."""

from __future__ import annotations

import json
from dataclasses import replace

import jax
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from dualarm.cli import app
from dualarm.errors import ScenarioError
from dualarm.robot.chains import Chain, orientation_error
from dualarm.robot.models import ArmPair, panda_pair, planar_pair
from dualarm.robot.reach import check_pose
from dualarm.robot.resolved_rate import track

PLANAR, SPATIAL = planar_pair(), panda_pair()
CHAINS = {"planar": PLANAR.arms["right"], "spatial": SPATIAL.arms["left"]}
_FK = {k: jax.jit(c.fk) for k, c in CHAINS.items()}
_JAC = {k: jax.jit(c.jacobian) for k, c in CHAINS.items()}


def _fd_jacobian(key: str, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Central differences of the FK: linear rows from p, angular rows from R(q+) R(q-)ᵀ."""
    cols = []
    for i in range(len(q)):
        dq = np.zeros_like(q)
        dq[i] = h
        Tp, Tm = np.asarray(_FK[key](q + dq)), np.asarray(_FK[key](q - dq))
        v = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
        W = Tp[:3, :3] @ Tm[:3, :3].T  # ≈ I + [ω]× 2h
        w = np.array([W[2, 1] - W[1, 2], W[0, 2] - W[2, 0], W[1, 0] - W[0, 1]]) / (4 * h)
        cols.append(np.concatenate([v, w]))
    return np.stack(cols, axis=1)


def _configs(chain: Chain):
    lo, hi = np.maximum(chain.lower, -3.0), np.minimum(chain.upper, 3.0)
    return st.lists(st.floats(0.0, 1.0), min_size=chain.n, max_size=chain.n).map(
        lambda u: lo + (hi - lo) * np.array(u)
    )


@pytest.mark.parametrize("key", ["planar", "spatial"])
def test_jacobian_matches_finite_differences(key):
    @settings(max_examples=25, deadline=None)
    @given(_configs(CHAINS[key]))
    def check(q):
        J = np.asarray(_JAC[key](q))
        np.testing.assert_allclose(J, _fd_jacobian(key, q), atol=1e-7)

    check()


def test_planar_jacobian_has_no_out_of_plane_rows():
    J = np.asarray(_JAC["planar"](np.array([0.3, -0.7, 1.1, 0.2])))
    np.testing.assert_allclose(J[[2, 3, 4]], 0.0, atol=1e-12)
    np.testing.assert_allclose(J[5], 1.0)  # every joint turns the hand about z at rate 1


def test_orientation_error_is_the_rotation_to_go():
    a = 0.3
    Rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1.0]])
    e = np.asarray(orientation_error(np.eye(3), Rz))
    np.testing.assert_allclose(e, [0, 0, np.sin(a)], atol=1e-12)


def _circle(n: int, dt: float, radius: float, centre, speed: float, phi0: float, turn: int):
    """An arc from polar angle ``phi0`` at ``speed``, counter-clockwise (turn = +1) or clockwise
    (−1), the heading along the tangent; and the unicycle command (u, ω) that drives it."""
    t = np.arange(n) * dt
    phi = phi0 + turn * speed / radius * t
    pose = np.stack(
        [
            centre[0] + radius * np.cos(phi),
            centre[1] + radius * np.sin(phi),
            phi + turn * np.pi / 2,
        ],
        axis=1,
    )
    command = np.stack([np.full(n, speed), np.full(n, turn * speed / radius)], axis=1)
    return pose, command


CIRCLE_TOL = 1e-4  # m: the stated tracking error along an arc of radius 0.12 m at 0.2 m/s
# arcs inside each arm's comfortable workspace: planar 3/4 turn clockwise (heading 0 → −3π/2
# would hit the wrist limits, so the hand turns 3π/2 in total), Panda half a turn
ARCS = {"planar": ((0.5, 0.3), np.pi / 2, -1, 1.5), "spatial": ((0.45, 0.1), -np.pi / 2, 1, 1.0)}


@pytest.mark.parametrize("pair", [PLANAR, SPATIAL], ids=["planar", "spatial"])
def test_resolved_rate_tracks_a_circle(pair: ArmPair):
    centre, phi0, turn, turns_pi = ARCS[pair.name]
    dt, radius, speed = pair.params.dt, 0.12, 0.2
    n = int(turns_pi * np.pi * radius / speed / dt)
    pose, command = _circle(n, dt, radius, centre, speed, phi0, turn)
    q0 = check_pose(pair, "right", pose[0], pair.home["right"], "start")
    tr = track(pair.arms["right"], pair.task, pair.params, q0, pose, command)
    assert tr.position_error.max() < CIRCLE_TOL
    assert tr.orientation_error.max() < 1e-3
    chain = pair.arms["right"]
    assert np.all(tr.q > chain.lower) and np.all(tr.q < chain.upper)
    # without the feedback term the error is an order of magnitude larger (the loop is closed)
    open_loop = track(chain, pair.task, replace(pair.params, gain=0.0), q0, pose, command)
    assert open_loop.position_error.max() > 10 * tr.position_error.max()


def test_joint_limits_hold_on_an_arc_that_drives_into_them():
    pair = PLANAR
    chain = pair.arms["right"]
    pose, command = _circle(2800, pair.params.dt, 0.12, (0.5, 0.3), 0.2, np.pi / 2, -1)
    q0 = check_pose(pair, "right", pose[0], pair.home["right"], "start")
    tr = track(chain, pair.task, pair.params, q0, pose, command)
    margin = np.minimum(tr.q - chain.lower, chain.upper - tr.q)
    assert margin.min() >= 0.0 and margin.min() < 1e-3  # the arc (1.5 turns) reaches a limit
    assert np.all(np.abs(tr.qdot) <= chain.velocity + 1e-9)


def test_the_null_space_moves_joints_off_a_limit_without_moving_the_hand():
    pair = PLANAR
    chain = pair.arms["right"]
    q_start = np.array([-0.3, -0.4, -1.0, -2.5])  # joint 4 within 0.12 rad of its limit
    T = np.asarray(chain.fk(q_start))
    hold = np.tile([T[0, 3], T[1, 3], np.arctan2(T[1, 0], T[0, 0])], (1000, 1))
    still = np.zeros((1000, 2))
    moved = track(chain, pair.task, pair.params, q_start, hold, still)
    frozen = track(chain, pair.task, replace(pair.params, null_gain=0.0), q_start, hold, still)

    def criterion(q):  # H of the resolved_rate docstring, which the null space climbs
        return -0.5 * np.sum(
            ((q - 0.5 * (chain.lower + chain.upper)) / (chain.upper - chain.lower)) ** 2, axis=-1
        )

    def margin(tr):
        return np.minimum(tr.q - chain.lower, chain.upper - tr.q).min(axis=1)

    assert np.all(np.diff(criterion(moved.q)) >= -1e-12)
    assert criterion(moved.q[-1]) > criterion(q_start) + 1e-4
    assert margin(moved)[-1] > margin(moved)[0] + 0.005  # off the limit, as far as it can go
    np.testing.assert_allclose(frozen.q[-1], q_start, atol=1e-9)  # no null-space term: stays
    assert moved.position_error.max() < 1e-6 and moved.orientation_error.max() < 1e-6


def test_damping_switches_on_near_a_singularity():
    """A target at full stretch: manipulability falls, damping rises, joint rates stay bounded."""
    pair = PLANAR
    chain = pair.arms["right"]
    base = chain.base[:2, 3]
    reach = 0.85
    n = 1500
    goal = np.array([base[0] + reach + 0.05, base[1], 0.0])  # just beyond reach, heading out
    pose = np.tile(goal, (n, 1))
    q0 = check_pose(pair, "right", (base[0] + 0.5, base[1], 0.0), pair.home["right"], "s")
    tr = track(chain, pair.task, pair.params, q0, pose, np.zeros((n, 2)))
    assert tr.manipulability.min() < pair.params.w0
    assert tr.damping.max() > 0.5 * pair.params.damping_max
    assert np.all(np.isfinite(tr.q))


def _run(*args: str):
    return CliRunner().invoke(app, ["run", "--allow-unconverged", *args])


@pytest.mark.parametrize(
    ("override", "field", "words"),
    [
        ("arms.agents.0.goal=[1.6, 0.0, 0.0]", "arms.agents.leader.goal", "outside"),
        ("arms.agents.1.start=[-0.35, 1.5, 0.0]", "arms.agents.follower.start", "outside"),
        ("arms.agents.0.start=[0.35, -0.395, '-pi/2']", "arms.agents.leader.start", "beyond"),
    ],
)
def test_unreachable_poses_exit_2_naming_the_field(override, field, words):
    res = _run("grasp", "--robot", "planar", "--json", "--set", override)
    assert res.exit_code == 2, res.output
    assert field in res.output and words in res.output


@pytest.mark.parametrize(
    ("args", "words"),
    [(("grasp", "--robot", "humanoid"), "not one of"), (("fig4", "--robot", "mujoco"), "grasp")],
)
def test_a_robot_that_does_not_fit_exits_2_before_simulating(args, words):
    res = _run(*args)
    assert res.exit_code == 2 and "--robot" in res.output and words in res.output


def test_beyond_limits_is_told_apart_from_out_of_reach():
    pair = PLANAR
    tight = replace(
        pair.arms["right"],
        joints=tuple(replace(j, lower=-0.3, upper=0.3) for j in pair.arms["right"].joints),
    )
    folded = replace(pair, arms={"right": tight})
    with pytest.raises(ScenarioError, match="beyond the right planar arm's limits"):
        check_pose(folded, "right", (0.8, 0.8, -np.pi / 2), pair.home["right"], "agents.0.start")


@pytest.fixture(scope="module")
def grasp_run():
    from dualarm.robot.run import plan_robot
    from dualarm.scenario_kind import load_scenario
    from dualarm.simulation import simulate

    sc = load_scenario("grasp")
    return plan_robot(sc, "mujoco-replay"), simulate(sc)


def test_mujoco_grasp_holds(grasp_run, tmp_path):
    plan, traj = grasp_run
    from dualarm.robot.run import drive

    run = drive(plan, traj)
    s = run.summary()
    phys = s["robot"]["physics"]
    assert phys["mjcf_vs_fk_tool_mismatch"] < 1e-9  # the MJCF is the chain it came from
    assert phys["held"]
    assert all(phys["object_touches_fingers"].values())
    assert phys["object_rise"] > 0.8 * phys["lift_commanded"]
    assert phys["object_max_penetration"] < phys["penetration_tol"]
    for arm in s["robot"]["arms"].values():
        assert arm["position_error_final"] < 1e-4
        assert arm["position_error_max"] < 0.01
        assert arm["joint_limit_margin_min"] > 0
    run.write_outputs(tmp_path)
    assert (tmp_path / "robot.nc").exists()
    assert json.loads((tmp_path / "summary.json").read_text())["robot"]["physics"]["held"]


@pytest.mark.slow  # cold: 5–11 s; the default suite's 5 minutes
def test_mujoco_fingers_that_stop_short_do_not_hold(grasp_run, monkeypatch):
    from dualarm.robot import mujoco_model

    monkeypatch.setattr(mujoco_model, "SQUEEZE_DEPTH", -0.01)  # stop 1 cm before the surface
    plan, traj = grasp_run
    from dualarm.robot.run import drive

    phys = drive(plan, traj).physics
    assert not phys["held"]
    assert not any(phys["object_touches_fingers"].values())
    assert phys["object_rise"] < 0.005  # the robot rose, the object stayed on the table


def test_the_text_summary_reports_the_arms():
    res = _run("grasp", "--robot", "planar")
    assert res.exit_code == 0, res.output
    assert "right arm (leader): tracking max" in res.output
    assert "closest to a joint limit" in res.output
