"""The laws in the physics loop (issue 14): settings validation, decentralization of the
controller on the robot, faults that end with a reason, and grasps that succeed."""

from __future__ import annotations

import os
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from dualarm.cli import app
from dualarm.errors import ScenarioError
from dualarm.robot.loop_settings import RULES, LoopSettings, parse_loop
from dualarm.scenario_files import load_raw
from dualarm.scenario_kind import load_scenario

pytest.importorskip("mujoco")

from dualarm.robot.physics_loop import CHECKS, LoopProblem, grid_view

# ------------------------------------------------------------------------------ settings


def test_defaults_parse_and_a_full_line_round_trips():
    s = parse_loop(["rate_hz=125", "noise_position=0.001", "noise_heading=0.01", "delay_ticks=2"])
    assert (s.rate_hz, s.physics_hz, s.substeps, s.delay_ticks) == (125, 500, 4, 2)
    assert s.noise_position == 0.001 and s.noise_heading == 0.01
    assert parse_loop([]) == LoopSettings()


@settings(max_examples=40, deadline=None)
@given(key=st.sampled_from(sorted(RULES)), data=st.data())
def test_values_outside_their_range_are_one_line_errors(key, data):
    lo, hi, _ = RULES[key]
    if key in ("delay_ticks", "seed"):
        bad = data.draw(st.one_of(st.integers(max_value=lo - 1, min_value=-10**6),
                                  st.integers(min_value=hi + 1, max_value=hi + 10**6)))  # fmt: skip
    else:
        lo, hi = float(lo), float(hi)
        bad = data.draw(st.one_of(
            st.floats(max_value=lo, exclude_max=True, min_value=-1e6),
            st.floats(min_value=hi, exclude_min=True, max_value=1e9),
        ))  # fmt: skip
    with pytest.raises(ScenarioError) as err:
        parse_loop([f"{key}={bad!r}"])
    assert err.value.field == f"--loop {key}"
    assert "\n" not in str(err.value)


@pytest.mark.parametrize(
    ("item", "field", "words"),
    [
        ("rate_hz=300", "--loop rate_hz", "divide"),
        ("physics_hz=10000", "--loop physics_hz", "outside"),
        ("evaluate=fast", "--loop evaluate", "one of"),
        ("delay_ticks=1.5", "--loop delay_ticks", "whole number"),
        ("noise_position=abc", "--loop noise_position", "not a number"),
        ("noise_position=nan", "--loop noise_position", "finite"),
        ("latency=2", "--loop latency", "unknown key"),
        ("rate_hz", "--loop", "KEY=VALUE"),
    ],
)
def test_malformed_items_name_the_key(item, field, words):
    with pytest.raises(ScenarioError, match=words) as err:
        parse_loop([item])
    assert err.value.field == field


def test_cli_rejects_bad_loop_values_with_exit_2_before_running():
    runner = CliRunner()
    res = runner.invoke(app, ["run", "grasp", "--robot", "mujoco", "--loop", "delay_ticks=-1"])
    assert res.exit_code == 2 and "--loop delay_ticks" in res.output
    res = runner.invoke(app, ["run", "grasp", "--loop", "rate_hz=500"])  # no closed loop
    assert res.exit_code == 2 and "needs --robot mujoco" in res.output


# ------------------------------------------------------------------------------ controller
# (slow: the first call compiles the tick, ≈ 15 s on this 2-core machine)


@pytest.fixture(scope="module")
def planar():
    return LoopProblem("mujoco", load_scenario("grasp"), "hybrid", LoopSettings())


def _tick(prob, q, noise, numbers=None):
    prob.tick.start(prob.constants(prob.settings, numbers))
    _, out = prob.tick(prob.tick_inputs(q, noise=noise))
    return out.full()


@pytest.mark.slow
def test_an_agent_command_uses_only_its_own_view(planar):
    """Decentralization on the robot: what agent 1 senses (its view of both hands) changes
    agent 1's command and never agent 0's, and the other way round."""
    q0 = planar.start_configuration()
    rng = np.random.default_rng(3)
    base = _tick(planar, q0, np.zeros((2, 2, 3)))
    for viewer in (0, 1):
        noise = np.zeros((2, 2, 3))
        noise[viewer] = rng.normal(0, [0.02, 0.02, 0.2], (2, 3))
        out = _tick(planar, q0, noise)
        other = 1 - viewer
        assert out["u"][other] == base["u"][other] and out["omega"][other] == base["omega"][other]
        assert (out["u"][viewer], out["omega"][viewer]) != (
            base["u"][viewer],
            base["omega"][viewer],
        )


@pytest.mark.slow
def test_the_follower_command_does_not_depend_on_the_leader_goal(planar):
    """The follower knows its source's sensed pose, not its goal: moving the leader's goal
    changes the leader's command only."""
    q0 = planar.start_configuration()
    goal = np.array(planar.numbers.goal)
    goal[0, :2] += 0.05
    moved = planar.numbers._replace(goal=goal)
    a, b = _tick(planar, q0, np.zeros((2, 2, 3))), _tick(planar, q0, np.zeros((2, 2, 3)), moved)
    assert a["u"][1] == b["u"][1] and a["omega"][1] == b["omega"][1]
    assert a["omega"][0] != b["omega"][0]


@pytest.mark.slow
def test_commands_are_saturated_with_the_curvature_kept(planar):
    q0 = planar.start_configuration()
    out = _tick(planar, q0, np.zeros((2, 2, 3)))
    lim = planar.limits
    assert np.all(np.abs(out["u"]) <= lim[:, 0] + 1e-12)
    assert np.all(np.abs(out["omega"]) <= lim[:, 1] + 1e-12)
    moving = np.abs(out["u_raw"]) > 1e-9
    np.testing.assert_allclose(  # one factor for u and ω: ω/u unchanged
        out["omega"][moving] / out["u"][moving], out["omega_raw"][moving] / out["u_raw"][moving]
    )


@pytest.mark.slow
def test_a_blocked_arm_ends_with_a_reason_not_a_hang(planar):
    """Actuators too weak to move the arms (a hand that cannot pass): the run stops on the
    stall detector or the approach time limit, naming where the hands stand."""
    s = replace(
        planar.settings, torque_scale=1e-3, stall_window=0.3, approach_time=0.8, record=False
    )
    res = planar.run(planar.start_configuration(), settings=s)
    assert not res.success and res.failed == "hands_enclose"
    assert res.sim_s <= s.approach_time + 0.01
    assert "from its goal" in res.reason and ("stalled" in res.reason or "within" in res.reason)
    assert list(res.checks) == list(CHECKS)


def _interrupt_at(t_stop: float):
    def report(t: float, _t_max: float) -> None:
        if t >= t_stop:
            raise KeyboardInterrupt  # what Ctrl-C raises in the loop

    return report


@pytest.mark.slow
def test_ctrl_c_ends_the_run_with_the_ticks_so_far(planar):
    res = planar.run(planar.start_configuration(), report=_interrupt_at(0.5))
    assert res.interrupted and not res.success
    assert res.reason == "interrupted at t = 0.500 s, in phase approach", res.reason
    ticks = res.metrics["ticks"]
    assert ticks == 125 and res.sim_s == pytest.approx(ticks * planar.settings.dt)
    assert {len(v) for v in res.records.values()} == {ticks} and len(res.qpos) == ticks
    assert res.summary()["interrupted"] is True


def _run_interrupted_at(t_stop: float, monkeypatch, out=None):
    """``dualarm run grasp --robot mujoco [--out out]`` with Ctrl-C at ``t_stop`` (exit 130)."""
    run = LoopProblem.run

    def interrupted(self, q0, *, settings=None, report=None):
        return run(self, q0, settings=settings, report=_interrupt_at(t_stop))

    monkeypatch.setattr(LoopProblem, "run", interrupted)
    args = ["run", "grasp", "--robot", "mujoco"] + ([] if out is None else ["--out", str(out)])
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 130 and "Traceback" not in res.output, res.output
    return " ".join(res.output.split())


class _OutputsThatStopAt(dict):
    """A tick's outputs that raise Ctrl-C's KeyboardInterrupt when ``key`` is read."""

    def __init__(self, out, key: str):
        super().__init__()
        self._out, self._key = out, key

    def __getitem__(self, key):
        if key == self._key:
            raise KeyboardInterrupt
        return self._out[key]


@pytest.mark.slow
def test_ctrl_c_in_the_middle_of_a_tick_keeps_only_whole_ticks(planar, monkeypatch):
    """Interrupted while tick 60 is being recorded (its last record, the filtered joint
    velocities): the 59 whole ticks are kept, every record the same length."""
    real, calls = planar.tick, []

    class Interrupting:
        def start(self, constants):
            real.start(constants)

        def __call__(self, x):
            buf, out = real(x)
            calls.append(1)
            return (buf, _OutputsThatStopAt(out, "qdot")) if len(calls) == 60 else (buf, out)

    monkeypatch.setattr(planar, "tick", Interrupting())
    res = planar.run(planar.start_configuration())
    assert res.interrupted and res.metrics["ticks"] == 59
    assert {len(v) for v in res.records.values()} == {59} and len(res.qpos) == 59


@pytest.mark.slow
def test_a_scenario_with_the_left_arm_first_grasps():
    """The agents listed follower (left arm) first: its joints come second in the MJCF."""
    sc = load_scenario("grasp")
    arms = sc.arms.model_copy(update={"agents": list(reversed(sc.arms.agents))})
    prob = LoopProblem("mujoco", sc.model_copy(update={"arms": arms}), "hybrid",
                       LoopSettings(record=False))  # fmt: skip
    assert prob.sides == ("left", "right")
    res = prob.run(prob.start_configuration())
    assert res.success, res.reason


@pytest.mark.slow
def test_ctrl_c_on_the_command_line_writes_the_run_so_far(tmp_path, monkeypatch):
    import xarray as xr

    out = tmp_path / "run"
    said = _run_interrupted_at(0.3, monkeypatch, out)
    assert "interrupted: at t = 0.300 s, in phase approach; the run so far is in" in said
    with xr.open_dataset(out / "robot.nc", engine="h5netcdf") as ds:
        assert ds.sizes["time"] == 75
    assert "nothing written (give --out DIR" in _run_interrupted_at(0.3, monkeypatch)


@pytest.mark.slow
def test_ctrl_c_before_the_first_tick_writes_nothing(tmp_path, monkeypatch):
    out = tmp_path / "run"
    said = _run_interrupted_at(0.0, monkeypatch, out)
    assert "before its first tick finished; nothing written" in said
    assert not (out / "robot.nc").exists()


def test_an_unreachable_goal_is_refused_before_the_loop():
    res = CliRunner().invoke(
        app, ["run", "grasp", "--robot", "mujoco", "--set", "arms.agents.0.goal=[1.6, 0, 0]"]
    )
    assert res.exit_code == 2 and "outside the right planar arm's reach" in res.output


# ------------------------------------------------------------------------------ grasps (slow)


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["mujoco", "mujoco-panda"])
def test_closed_loop_grasps_lifts_and_holds_from_the_scenario_start(robot):
    prob = LoopProblem(robot, load_scenario("grasp"), "hybrid", LoopSettings())
    res = prob.run(prob.start_configuration())
    assert res.success, res.reason
    assert all(res.checks.values())
    assert res.metrics["object_rise"] >= 0.8 * res.settings.lift
    assert res.metrics["first_collision"] is None
    assert res.metrics["joint_limit_overshoot_max"] <= 1e-3
    # the law commanded, the hand executed: twists agree to a fraction of the speed limit
    assert res.metrics["twist_error_linear_rms"] < 0.1 * prob.pair.v_max


@pytest.mark.slow
def test_the_panda_pair_with_its_published_geometry_grasps():
    """``link_geometry=meshes``: the fitted capsules collide in the plant and guard the
    controller; the grasp from the scenario's start still lifts and holds, clear of collisions."""
    s = parse_loop(["link_geometry=meshes", "record=false"])
    prob = LoopProblem("mujoco-panda", load_scenario("grasp"), "hybrid", s)
    assert prob.pair.name == "spatial-meshes"
    res = prob.run(prob.start_configuration())
    assert res.success, res.reason
    assert res.metrics["first_collision"] is None
    assert res.metrics["link_clearance_min_approach"] >= s.safety_distance


@pytest.mark.slow
def test_closed_loop_grasps_under_noise_and_delay():
    s = parse_loop(["noise_position=0.001", "noise_heading=0.01", "delay_ticks=2"])
    prob = LoopProblem("mujoco", load_scenario("grasp"), "hybrid", s)
    res = prob.run(prob.start_configuration())
    assert res.success, res.reason
    seen, true = res.records["seen"], res.records["pose"]
    assert np.std(seen[..., 0] - true[..., 0]) > 0.5e-3  # the noise reached the law


# a random start (studies/closed_loop_grasp.py, planar, seed 1, start 1) from which the law's
# Cartesian path, at 500 Hz over 1 ms physics steps, runs the right shoulder and the left wrist
# onto their limits (at the default 250 Hz it happens to pass)
STALLING_START = np.array(
    [[-1.9545, -0.4566, -1.3974, -1.1201], [1.3371, -1.0348, -0.0698, 2.2654]]
)


@pytest.mark.slow
def test_a_joint_limit_stall_is_left_by_a_retreat():
    """Without re-planning the hands stall with a joint on its limit; with it the arm that
    presses on a limit retreats to the start posture and the grasp then succeeds."""
    s = parse_loop(["rate_hz=500", "physics_hz=1000", "record=false"])
    planar = LoopProblem("mujoco", load_scenario("grasp"), "hybrid", s)
    stuck = planar.run(STALLING_START, settings=replace(s, retreats=0))
    assert not stuck.success and stuck.failed == "hands_enclose"
    assert "at its limit" in stuck.reason and stuck.metrics["retreats"] == 0
    res = planar.run(STALLING_START, settings=s)
    assert res.success, res.reason
    assert 1 <= res.metrics["retreats"] <= 2 * s.retreats
    assert all("joint" in line for line in res.metrics["retreat_log"])


@pytest.mark.slow
def test_the_tick_as_generated_c_agrees_with_xla():
    """The controller compiled to C (the default where it can run) and with XLA is one JAX
    function: the same tick outputs to round-off, and the same closed-loop run."""
    from dualarm.native import unavailable_reason

    if unavailable_reason():
        pytest.skip(unavailable_reason())
    sc = load_scenario("grasp")
    runs = {}
    for ev in ("native", "xla"):
        prob = LoopProblem("mujoco", sc, "hybrid", parse_loop([f"evaluate={ev}"]))
        assert prob.tick.evaluation == ev
        rng = np.random.default_rng(0)
        q = prob.start_configuration() + rng.normal(0, 0.05, (2, 4))
        noise = rng.normal(0, [0.01, 0.01, 0.1], (2, 2, 3))
        out = _tick(prob, q, noise)
        runs[ev] = (out, prob.run(prob.start_configuration()))
    (a, ra), (b, rb) = runs["native"], runs["xla"]
    for key in a:
        np.testing.assert_allclose(a[key], b[key], rtol=1e-9, atol=1e-12, err_msg=key)
    assert ra.success and rb.success
    assert ra.times.keys() == rb.times.keys()
    np.testing.assert_allclose(ra.records["pose"][:200], rb.records["pose"][:200], atol=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["mujoco", "mujoco-panda"])
def test_closed_loop_grasps_from_fixed_random_starts(robot):
    """The study's first random starts (seed 1; studies/closed_loop_grasp.py): each grasps,
    lifts and holds, with no contact but the fingertips' and no joint past its range."""
    from dualarm.robot.random_starts import random_starts

    prob = LoopProblem(robot, load_scenario("grasp"), "hybrid", LoopSettings(record=False))
    qs, poses, _ = random_starts(prob, 3, seed=1)
    for q0, pose in zip(qs, poses, strict=True):
        res = prob.run(q0)
        assert res.success, (pose.round(3).tolist(), res.reason)
        assert res.checks["no_collision"] and res.checks["joint_limits"]


# random starts (studies/closed_loop_grasp.py, seed 1) that ended in a link collision before
# the safety filter guarded every capsule pair at the integrated command, on the plant's own
# capsules: Panda #18 (the wrists, at 4.4 s) and #62 (a wrist on the other forearm, 2.5 s),
# planar #27 with noise and delay (links 2 and 3 side by side, 24.5 s)
COLLIDING_STARTS = {
    ("mujoco-panda", 18): [
        [-1.0464208375440813, 0.25704889399284325, 0.41500072596217935, -2.2072785887833906,
         0.5597231189987375, 1.0016288423366861, 1.2259062098257376],
        [-1.142398276218982, -0.19055670697793675, -0.4293435936151498, -2.7359747293276344,
         -2.576895742787486, 2.0360128101470067, 0.4185951485854316],
    ],
    ("mujoco-panda", 62): [
        [-0.474596127697136, 0.8999838981380632, -0.3991508820584692, -1.2640609884024692,
         2.025166111635178, 1.7336320403634091, 1.8244198756628036],
        [-1.4475605774429396, -0.8295592285829633, 1.9954908172835788, -1.8826024452375831,
         -1.636186912497635, 2.529140862977254, 0.25681527666116816],
    ],
    ("mujoco", 27): [
        [2.625952160159942, 1.0670009747846634, 1.7343386662048035, -2.1230076487625524],
        [0.969009706884973, -0.2830426724288757, -0.3938617134077571, 0.9813775975264227],
    ],
}  # fmt: skip


@pytest.mark.slow
@pytest.mark.parametrize(("robot", "start"), sorted(COLLIDING_STARTS))
def test_the_safety_filter_keeps_the_links_apart_where_they_once_met(robot, start, tmp_path):
    """From each start the run ends without a collision, and the links' clearance at the
    servos' set point (robot.nc's ``link_clearance``) stays above the safety distance less
    what one tick can cover."""
    from dualarm.robot.loop_command import loop_summary, write_loop_outputs

    noisy = ["noise_position=0.001", "noise_heading=0.01", "delay_ticks=2"]
    s = parse_loop(noisy if robot == "mujoco" else [])
    prob = LoopProblem(robot, load_scenario("grasp"), "hybrid", s)
    res = prob.run(np.array(COLLIDING_STARTS[robot, start]), settings=replace(s, seed=start))
    assert res.checks["no_collision"], res.reason
    assert res.checks["joint_limits"]
    written = write_loop_outputs(res, loop_summary(res, load_scenario("grasp")), tmp_path)
    import xarray as xr

    with xr.open_dataset(written["robot"], engine="h5netcdf") as ds:
        for name in ("q_command", "qdot_command", "link_clearance", "twist_executed"):
            assert name in ds
        approach = ds.phase.values == 0
        closest = float(ds.link_clearance.values[approach].min())
    assert closest < s.link_clearance  # the links came within the clearance terms' reach
    assert closest > s.safety_distance - 0.005, closest


@given(st.lists(st.integers(1, 4), min_size=1, max_size=3), st.integers(0, 5), st.data())
def test_a_grid_of_indices_is_viewed_in_place(shape, start, data):
    steps, span = [], 1  # each axis's step past the span of the axes inside it, either sign
    for n in reversed(shape):
        steps.insert(0, span * data.draw(st.integers(1, 3)))
        span = steps[0] * n
    signs = [data.draw(st.sampled_from([1, -1])) for _ in shape]
    start += sum((n - 1) * step for n, step, sign in zip(shape, steps, signs, strict=True)
                 if sign < 0)  # fmt: skip
    steps = [step * sign for step, sign in zip(steps, signs, strict=True)]
    index = start + sum(
        np.arange(n).reshape([-1 if a == ax else 1 for a in range(len(shape))]) * step
        for ax, (n, step) in enumerate(zip(shape, steps, strict=True))
    )
    base = np.arange(float(index.max() + 3))
    view = grid_view(base, index)
    np.testing.assert_array_equal(view, base[index])
    view[...] = -1.0
    assert (base[index] == -1.0).all() and (base == -1.0).sum() == index.size


def test_indices_that_are_no_grid_are_refused():
    with pytest.raises(ValueError, match="evenly spaced"):
        grid_view(np.zeros(10), np.array([[0, 1], [3, 5]]))
    with pytest.raises(ValueError, match="evenly spaced"):
        grid_view(np.zeros(10), np.array([[0, 1], [1, 2]]))  # overlapping
    with pytest.raises(ValueError, match="evenly spaced"):
        grid_view(np.zeros(10), np.array([8, 10, 12]))  # beyond the buffer
    np.testing.assert_array_equal(grid_view(np.arange(30.0), np.array([[20, 21], [7, 8]])),
                                  [[20, 21], [7, 8]])  # the left arm first  # fmt: skip


def test_a_start_sweep_takes_one_process_per_core():
    from dualarm.robot.start_processes import default_workers

    assert default_workers(1, 0.5) == 1 and default_workers(10, 0.5) == 1  # not worth a start
    assert 1 <= default_workers(1000, 0.5) <= (os.cpu_count() or 1)


@pytest.mark.slow  # two worker processes start (≈ 5 s each) and the planar tick loads
def test_a_start_sweep_on_two_processes_gives_the_rows_of_one(planar):
    """A run depends only on its start and noise seed: the rows on 2 processes, their starts
    drawn by the workers, equal those of one, in start order (their wall times aside)."""
    from dualarm.robot.start_processes import LoopSpec, run_starts_in_processes
    from dualarm.robot.start_sweep import StartDraws, run_starts, sensing_label

    settings = replace(planar.settings, record=False, noise_position=0.001, delay_ticks=1)
    prob = LoopProblem("mujoco", planar.grasp, planar.law, settings)
    draws = StartDraws(prob, seed=5)
    one = run_starts(prob, draws, 3).rows
    spec = LoopSpec("grasp", (), "mujoco", planar.law, settings)
    fresh = StartDraws(prob, seed=5)  # drawn by the workers this time: the same starts
    two = run_starts_in_processes(spec, fresh, 3, 2, sensing=sensing_label(settings)).rows
    assert fresh.draws == draws.draws

    def same(row):  # the wall times aside
        metrics = {k: v for k, v in row["metrics"].items() if k != "approach_command_us"}
        rest = {k: v for k, v in row.items() if k not in ("wall_s", "real_time_factor")}
        return {**rest, "metrics": metrics}

    assert [same(r) for r in one] == [same(r) for r in two]


@pytest.mark.slow  # a local Dask cluster of two processes starts, each builds the problem
def test_a_start_sweep_on_dask_gives_the_rows_of_one_process(planar):
    """``dualarm sweep … --robot … --scheduler ADDR`` (issue 25): the starts as Dask tasks, each
    worker building the problem once; the rows equal those of one process, in start order."""
    distributed = pytest.importorskip("dask.distributed")
    from dualarm.robot.start_processes import LoopSpec, run_starts_on_dask
    from dualarm.robot.start_sweep import StartDraws, run_starts, sensing_label

    settings = replace(planar.settings, record=False, noise_position=0.001)
    prob = LoopProblem("mujoco", planar.grasp, planar.law, settings)
    draws = StartDraws(prob, seed=6)
    one = run_starts(prob, draws, 3).rows
    spec = LoopSpec("grasp", (), "mujoco", planar.law, settings)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:  # fmt: skip
        fresh = StartDraws(prob, seed=6)  # drawn on the cluster: the same starts
        dask = run_starts_on_dask(spec, fresh, 3, sensing=sensing_label(settings),
                                  scheduler=cluster.scheduler_address).rows  # fmt: skip

    def same(row):  # the wall times aside
        metrics = {k: v for k, v in row["metrics"].items() if k != "approach_command_us"}
        rest = {k: v for k, v in row.items() if k not in ("wall_s", "real_time_factor")}
        return {**rest, "metrics": metrics}

    assert [same(r) for r in one] == [same(r) for r in dask]


def test_a_start_sweep_takes_workers_or_a_scheduler_not_both():
    args = ["sweep", "grasp", "--robot", "mujoco", "--random-starts", "2", "--workers", "2",
            "--scheduler", "tcp://127.0.0.1:1", "--yes"]  # fmt: skip
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 2, res.output
    assert "give either --workers or --scheduler" in " ".join(res.output.split())


def test_a_joint_past_its_range_between_two_ticks_fails_the_run():
    """The tick checks the joints it measures (after its last physics step); the inner steps'
    joints are checked as they happen (issue 25: every physics step)."""
    from dualarm.robot.loop_checks import JOINT_LIMIT_TOL, Monitors, Verdict

    lo, hi = np.full((2, 3), -1.0), np.full((2, 3), 1.0)
    monitors = Monitors(Verdict(), ("right", "left"), lo, hi, [[0]], ["g"])
    q = np.zeros((2, 3))
    monitors.between_ticks(q, 0.002)
    assert monitors.verdict.checks["joint_limits"] and monitors.limit_overshoot == 0.0
    q[1, 2] = 1.0 + JOINT_LIMIT_TOL + 1e-3
    monitors.between_ticks(q, 0.006)
    assert monitors.verdict.checks["joint_limits"] is False
    assert monitors.limit_overshoot == pytest.approx(JOINT_LIMIT_TOL + 1e-3)
    assert "0.006" in monitors.verdict.reason and "left" in monitors.verdict.reason


def test_a_law_not_finite_fails_only_where_it_drives_an_arm():
    """Issue 25: a run with ``--law 2`` ended on the law's NaN while both arms retreated (a
    retreat in joint space carried a hand over the object, inside its field's obstacle, where
    the thesis's φ is the log of a negative factor). Now the law's command counts only where it
    drives an arm; where it does and is not finite, the reason names the hand and the obstacle
    it is inside."""
    import dualarm as da
    from dualarm.robot.loop_checks import Monitors, Verdict

    arms = da.load_scenario("grasp").arms
    lo, hi = np.full((2, 4), -3.0), np.full((2, 4), 3.0)

    def monitors():
        return Monitors(Verdict(), ("right", "left"), lo, hi, [[0]], ["g"],
                        obstacles=tuple(arms.obstacles), agent_radii=(0.0, 0.0))  # fmt: skip

    def outputs(driven, qdot=0.0):
        return {
            "limit_excess": np.array(-1.0), "clearance_min": np.array(0.1),
            "law_finite": np.array([0.0, 1.0]), "driven": np.array(driven, float),
            "qdot": np.full((2, 4), qdot), "seen": np.array([[0.0998, 0.0, 3.1], [-0.5, 0.5, 0.0]]),
            "finite": np.array(float(not driven[0] and np.isfinite(qdot))),
        }  # fmt: skip

    retreating = monitors()
    for _ in range(3):
        assert retreating.tick_outputs(outputs([0.0, 1.0]), np.zeros((2, 4)), 1.0, True)
    assert retreating.verdict.checks["hands_enclose"] is None
    assert retreating.law_not_finite_ticks == 3
    driving = monitors()
    assert not driving.tick_outputs(outputs([1.0, 1.0], np.nan), np.zeros((2, 4)), 2.5, True)
    reason = driving.verdict.reason
    assert driving.verdict.checks["hands_enclose"] is False
    assert "the law's command for the right hand is not finite" in reason
    assert "0.2 mm inside obstacle 'object'" in reason and "t = 2.500 s" in reason


def test_hands_at_their_goals_enclose_the_object_or_the_check_says_why():
    """hands_enclose once meant "at their goals": goals 24 cm from the object passed it. Each
    hand must see the object ahead, its surface within the fingers' reach, not aside."""
    from types import SimpleNamespace

    from dualarm.robot.loop_mjcf import TIP_RADIUS
    from dualarm.robot.loop_phases import Supervisor

    hands = SimpleNamespace(grasped=SimpleNamespace(radius=0.1), agents=["leader", "follower"],
                            finger_reach=np.array([0.03, 0.03]))  # fmt: skip

    def why(*centres):
        return Supervisor.not_enclosing(hands, {"object_in_hand": np.array(centres)})

    assert why([0.105, 0.0], [0.106, 0.001]) == ""  # the built-in grasp's goals
    assert "leader's palm is 240 mm" in why([0.34, 0.0], [0.105, 0.0])  # 24 cm away
    assert "follower" in why([0.105, 0.0], [0.105, 0.15])  # beside the object, not at it
    assert "follower" in why([0.105, 0.0], [-0.105, 0.0])  # the object behind the hand
    # another shape: the tick's gaps in each hand's frame (to the tip-grown object) decide
    box = SimpleNamespace(**{**vars(hands), "grasped": SimpleNamespace(
        bounding_circle=lambda: (np.zeros(2), 0.117))})  # fmt: skip

    def why_box(palm, axis):
        tip = TIP_RADIUS
        out = {"object_in_hand": np.array([[0.11, 0.0], [0.11, 0.0]]),
               "palm_gap": np.array(palm) - tip, "axis_gap": np.array(axis) - tip}  # fmt: skip
        return Supervisor.not_enclosing(box, out)

    assert why_box([0.01, 0.01], [-0.05, -0.05]) == ""
    assert "leader's palm is 40 mm" in why_box([0.04, 0.01], [-0.05, -0.05])
    assert "follower" in why_box([0.01, 0.01], [-0.05, 0.002])  # its axis misses the box


def test_the_grasp_moves_with_the_object_it_senses():
    """moved_scenario translates the object, the leader's goal and the mirror axis; the watch
    ignores 1 mm of noise, re-plans once a 30 mm move has settled, and counts its re-plans."""
    from dualarm.robot.loop_object import FOLLOW_TOL, SETTLE, ObjectWatch, moved_scenario

    sc = load_scenario("grasp")
    moved = moved_scenario(sc.arms, sc.object, np.array([0.03, -0.02]))
    ob = next(o for o in moved.obstacles if o.name == sc.object)
    assert ob.center == pytest.approx((0.03, -0.02))
    assert moved.agents[0].goal == pytest.approx((0.135, -0.02, sc.arms.agents[0].goal[2]))
    assert moved.formation[0].axis_x == pytest.approx(0.03)
    turned = load_raw("grasp_capsule")  # a capsule (no centre) and a reflection edge move too
    turned["arms"]["obstacles"][0].update(a=[-0.03, -0.05], b=[0.03, 0.05])
    sc2 = load_scenario(turned)
    moved2 = moved_scenario(sc2.arms, sc2.object, np.array([0.03, -0.02]))
    bar = next(o for o in moved2.obstacles if o.name == sc2.object)
    assert (bar.a, bar.b) == (pytest.approx((0.0, -0.07)), pytest.approx((0.06, 0.03)))
    assert moved2.formation[0].kind == "reflection"
    assert moved2.formation[0].center == pytest.approx((0.03, -0.02))
    watch = ObjectWatch(np.zeros(2), noise=0.001, dt=0.004, seed=0)
    assert all(watch.sense(np.zeros(2), 0.004 * k) is None for k in range(2000))  # 8 s of noise
    plans = [watch.sense(np.array([0.03, 0.0]), 8 + 0.004 * k) for k in range(400)]
    when = [k for k, p in enumerate(plans) if p is not None]
    assert len(when) == 1 and watch.moves == 1 and when[0] * 0.004 >= SETTLE
    assert abs(plans[when[0]][0] - 0.03) < FOLLOW_TOL / 5


@pytest.mark.slow  # the planar problem: its C tick compiles on a cold cache (a minute)
def test_an_object_moved_before_the_fingers_close_is_grasped_where_it_went(planar):
    q0 = planar.start_configuration()
    res = planar.run(q0, settings=replace(planar.settings, record=False, move_object_x=0.03,
                                          move_object_y=0.02))  # fmt: skip
    assert res.success, res.reason
    assert res.metrics["regrasps"] == 1 and "to (0.030, 0.020) m" in res.metrics["regrasp_log"][0]


@pytest.mark.slow  # the planar problem (as above) and 3 × 36 s simulated
def test_a_thirty_second_hold_and_a_side_push_keep_the_object(planar):
    """MuJoCo's soft friction lets the held object creep ≈ 2 mm/s (it slipped 3.1 s into a
    30 s hold); its no-slip iterations hold it, on by default ("auto") for a hold longer than
    1 s, through a 5 N side push for 1 s as well (issue 25); with them off it slips."""
    q0 = planar.start_configuration()

    def run(**changes):
        return planar.run(q0, settings=replace(planar.settings, record=False, hold=30.0, **changes))

    held = run()
    assert held.success, held.reason
    assert held.metrics["object_rise"] > 0.045
    pushed = run(push_object_y=5.0, push_object_at=5.0)
    assert pushed.success, pushed.reason
    assert 0.0 < pushed.metrics["push_displacement"] < 0.01  # it gave, by a few mm
    slipped = run(noslip=0)
    assert not slipped.success and "slipped" in slipped.reason


def test_no_slip_iterations_auto_keep_the_studies_runs_and_hold_long_ones():
    """ "auto": none for the studies' 1 s hold (their physics unchanged), NOSLIP_LONG for a longer
    hold or a push; a number is taken as given; ``--loop noslip=auto`` parses."""
    from dualarm.robot.loop_settings import NOSLIP_LONG, LoopSettings, parse_loop

    assert LoopSettings().noslip_iterations == 0
    assert LoopSettings(hold=30.0).noslip_iterations == NOSLIP_LONG
    assert LoopSettings(push_object_x=-5.0).noslip_iterations == NOSLIP_LONG
    assert LoopSettings(hold=30.0, noslip=0).noslip_iterations == 0
    assert parse_loop(["noslip=auto", "hold=5"]).noslip_iterations == NOSLIP_LONG
    assert parse_loop(["noslip=2"]).noslip_iterations == 2


@pytest.mark.slow  # the planar problem (its C tick) and a grasp driven by mink's QP
def test_the_mink_baseline_drives_the_approach_and_the_loop_does_the_rest(planar):
    """``--loop controller=mink`` (issue 25): mink's differential IK, not the agents' law, moves
    the arms in the approach; from the scenario's start the hands reach their grasp goals, the
    loop lowers, closes, lifts and holds, the links keep the safety distance, and the cost of a
    tick's command is reported."""
    pytest.importorskip("mink")
    settings = replace(planar.settings, record=False, controller="mink")
    res = planar.run(planar.start_configuration(), settings=settings)
    assert res.success, res.reason
    assert res.summary()["controller"] == "mink"
    m = res.metrics
    assert m["link_clearance_min_approach"] >= planar.settings.safety_distance
    assert m["approach_command_us"] > 0


def test_the_controller_is_named_or_refused():
    from dualarm.errors import ScenarioError
    from dualarm.robot.loop_settings import parse_loop

    assert parse_loop(["controller=mink"]).controller == "mink"
    assert parse_loop([]).controller == "agents"
    with pytest.raises(ScenarioError, match="one of agents, mink"):
        parse_loop(["controller=pinocchio"])


def test_the_link_geometry_is_named_or_refused():
    from dualarm.errors import ScenarioError
    from dualarm.robot.physics_loop import loop_pair_name

    meshes = parse_loop(["link_geometry=meshes"])
    assert loop_pair_name("mujoco-panda", meshes) == "spatial-meshes"
    assert loop_pair_name("mujoco-panda", LoopSettings()) == "spatial"
    with pytest.raises(ScenarioError, match="only the Panda pair") as err:
        loop_pair_name("mujoco", meshes)
    assert err.value.field == "--loop link_geometry"
    with pytest.raises(ScenarioError, match="one of rows, meshes"):
        parse_loop(["link_geometry=stl"])


@pytest.mark.slow  # ≈ 4 s cold (two MJCF compiles); the slow loop runs grasp both
def test_a_box_or_capsule_object_is_one_convex_prism_geom():
    """The plant's object is the prism on the shape's outline (a circle: the cylinder), one
    geom named ``object``, its footprint the shape's to the outline's resolution."""
    import mujoco

    from dualarm.fields.obstacles import parse_obstacle
    from dualarm.robot.loop_mjcf import OBJECT_HALF_HEIGHT, build_loop_mjcf
    from dualarm.robot.models import arm_pair

    pair = arm_pair("planar")
    shapes = {
        "box": {
            "shape": "box",
            "center": [0.02, -0.01],
            "size": [0.2, 0.12],
            "angle": 0.3,
            "radius": 0.01,
        },  # fmt: skip
        "capsule": {"shape": "capsule", "a": [0.0, -0.05], "b": [0.0, 0.05], "radius": 0.07},
    }
    for kind, table in shapes.items():
        ob = parse_obstacle({"name": "object", **table})
        model = mujoco.MjModel.from_xml_string(build_loop_mjcf(pair, {}, ob))
        geom = model.geom("object")
        assert geom.type[0] == mujoco.mjtGeom.mjGEOM_MESH, kind
        mesh = model.mesh_vertadr[geom.dataid[0]], model.mesh_vertnum[geom.dataid[0]]
        verts = model.mesh_vert[mesh[0] : mesh[0] + mesh[1]]
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        g, body = geom.id, model.body("object").id  # (MuJoCo re-centres a mesh on its geom)
        world = verts @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g]
        np.testing.assert_allclose(
            np.abs(world[:, 2] - data.xpos[body][2]), OBJECT_HALF_HEIGHT, atol=1e-9
        )
        # every hull vertex on the shape's boundary (the outline's points), none outside
        assert np.max(np.abs(ob.clearance(world[:, :2]))) < 1e-6, kind


def test_the_fingers_see_a_box_moved_into_their_hand_frame():
    """shape_fingers: the gaps are the box's clearance (tip-grown) of the fingertips' world
    positions, the normals point into it, the palm and axis gaps are the hand's."""
    import jax
    import jax.numpy as jnp

    from dualarm.fields.obstacles import ShapeSet, grown_shapes, parse_obstacle, translated
    from dualarm.fingers.run import finger_system
    from dualarm.robot.loop_controller import shape_fingers

    box = parse_obstacle({"name": "object", "shape": "box", "center": [0.05, -0.02],
                          "size": [0.2, 0.12], "angle": 0.4, "radius": 0.01})  # fmt: skip
    sc = load_scenario("grasp_box")
    fs = finger_system(sc.finger_scenario(0))
    about = ShapeSet.of([translated(box, -box.centre())], circles=True)
    fs = fs._replace(shapes=grown_shapes(about, 0.004))
    pose = np.array([0.25, 0.1, 2.7])
    r_h = np.array([[0.03, 0.02], [0.02, -0.03]])
    vel, gap, views = jax.jit(shape_fingers)(  # (jit: eagerly it dispatches op by op)
        fs, jnp.asarray(r_h), jnp.asarray(pose), jnp.asarray(box.centre())
    )
    c, s = np.cos(pose[2]), np.sin(pose[2])
    world = pose[:2] + r_h @ np.array([[c, s], [-s, c]])
    np.testing.assert_allclose(gap, box.clearance(world) - 0.004, atol=1e-12)
    np.testing.assert_allclose(views["palm_gap"], box.clearance(pose[:2]) - 0.004, atol=1e-12)
    eps = 1e-6
    for k, n in enumerate(np.asarray(views["finger_normal"])):  # a step along it closes in
        step = pose[:2] + (r_h[k] + eps * n) @ np.array([[c, s], [-s, c]])
        assert box.clearance(step) < box.clearance(world[k]) - 0.9 * eps
    assert np.all(np.isfinite(np.asarray(vel)))


@pytest.mark.slow  # two loop runs of their own tick (≈ 60 s cold)
@pytest.mark.parametrize("scenario", ["grasp_box", "grasp_capsule"])
def test_a_box_and_a_capsule_are_grasped_lifted_and_held_in_the_loop(scenario):
    prob = LoopProblem("mujoco", load_scenario(scenario), "modulated", LoopSettings(record=False))
    res = prob.run(prob.start_configuration())
    assert res.success, res.reason
    assert res.metrics["object_rise"] > 0.04


@settings(max_examples=8, deadline=None)
@given(
    size=st.tuples(st.floats(0.06, 0.3), st.floats(0.06, 0.3)),
    angle=st.floats(-np.pi, np.pi),
    rounding=st.floats(0.0, 0.5),
)
def test_the_link_filter_covers_a_box_or_capsule_object(size, angle, rounding):
    """The Panda's link-clearance filter sees a box or capsule object as vertical capsules
    whose union holds the prism's side: every outline point is inside one, none reaches more
    than 3 cm beyond it (a sharp corner's; a flat face's ≈ 4 mm), and the pedestal is last."""
    from dualarm.fields.obstacles import parse_obstacle
    from dualarm.robot.loop_mjcf import PEDESTAL_RADIUS
    from dualarm.robot.physics_loop import object_capsules

    r = rounding * min(size) / 2
    shapes = [
        {"shape": "box", "center": [0.05, -0.02], "size": list(size), "angle": angle, "radius": r},
        {
            "shape": "capsule",
            "a": [0.0, 0.0],
            "b": [size[0] * np.cos(angle), size[0] * np.sin(angle)],
            "radius": size[1] / 2,
        },  # fmt: skip
    ]
    for table in shapes:
        ob = parse_obstacle({"name": "object", **table})
        ends, radii = object_capsules(ob, ob.centre(), 0.35)
        rim = ob.outline(2000)[:, :2]
        centres = ends[:-1, 0, :2]
        gaps = np.hypot(*(rim[:, None, :] - centres[None]).transpose(2, 0, 1)) - radii[None, :-1]
        assert np.all(np.min(gaps, axis=1) <= 1e-9), table  # every outline point covered
        assert np.all(radii[:-1] - (-ob.clearance(centres)) < 0.03)  # reach beyond it
        assert radii[-1] == PEDESTAL_RADIUS and np.all(ends[:, 1, 2] <= 0.35)
