"""``dualarm sweep grasp --robot mujoco --random-starts N``: the closed-loop grasp from random arm
starts on the command line (the study script's rows, one per start)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from dualarm.cli import app

pytest.importorskip("mujoco")

from dualarm.robot.physics_loop import LoopProblem  # noqa: E402
from dualarm.robot.sweep_command import MAX_STARTS  # noqa: E402

STUDY = Path(__file__).resolve().parents[1] / "studies" / "results"


def _sweep(*args: str, scenario: str = "grasp"):
    return CliRunner().invoke(app, ["sweep", scenario, *args])


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--robot", "mujoco"], "--random-starts: with --robot, give the number"),
        (["--robot", "mujoco", "--random-starts", "0"], "give at least 1 start"),
        (["--robot", "mujoco-replay", "--random-starts", "3"], "a sweep runs the closed loop"),
        (["--robot", "mujoco", "--random-starts", str(MAX_STARTS + 1)], "give --yes"),
        (["--robot", "mujoco", "--random-starts", "3", "--vary", "gains.Kv=1,2"],
         "--vary: not with --robot"),
        (["--robot", "mujoco", "--random-starts", "3", "--workers", "0"],
         "--workers: 0: give at least 1 process"),
        (["--robot", "mujoco", "--random-starts", "3", "--scheduler", "tcp://x:1"],
         "--scheduler: cannot reach 'tcp://x:1'"),
        (["--robot", "mujoco", "--random-starts", "3", "--loop", "noise_position=-1"],
         "--loop noise_position"),
        (["--robot", "mujoco", "--random-starts", "3", "--loop", "colour=red"], "unknown key"),
        (["--robot", "mujoco", "--random-starts", "3", "--set",
          "arms.agents.leader.start=[9,9,0]"], "outside the right planar arm's reach"),
        (["--robot", "mujoco", "--random-starts", "3", "--seed", "-1"], "--seed: -1"),
        (["--robot", "mujoco", "--random-starts", "3", "--law", "nonsense"],
         "--law: 'nonsense' is not one of"),
        (["--random-starts", "3", "--loop", "delay_ticks=2"], "--loop: needs --robot"),
    ],
)  # fmt: skip
def test_bad_sweep_options_exit_2_with_one_line_before_running(args, words, monkeypatch):
    monkeypatch.setattr("dualarm.sweep.executors.CONNECT_TIMEOUT", "0.5s")  # not 5 s a case
    res = _sweep(*args)
    assert res.exit_code == 2, res.output
    assert words in " ".join(res.output.split()) and "Traceback" not in res.output, res.output


def test_a_scenario_that_is_no_grasp_is_refused():
    res = _sweep("--robot", "mujoco", "--random-starts", "3", scenario="fig4")
    assert res.exit_code == 2 and "runs grasp scenarios" in res.output, res.output


def test_an_output_folder_that_cannot_be_written_is_refused_first(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    res = _sweep("--robot", "mujoco", "--random-starts", "2", "--out", str(blocker / "x"))
    assert res.exit_code == 2 and "--out" in res.output and "not a directory" in res.output
    res = _sweep("--robot", "mujoco", "--random-starts", "2", "--out", str(blocker))
    assert res.exit_code == 2 and "not a directory" in res.output


@pytest.mark.slow
def test_the_sweep_rows_are_the_studys_rows(tmp_path):
    """Starts 0–2 of the committed planar study (seed 1, ideal sensing): the same starts and
    the same results, bit for bit; the files and the JSON say so."""
    out = tmp_path / "sweep"
    res = _sweep("--robot", "mujoco", "--random-starts", "3", "--seed", "1", "--out", str(out),
                 "--json")  # fmt: skip
    assert res.exit_code == 0, res.output
    summary = json.loads(res.output.strip().splitlines()[-1])
    study = json.loads((STUDY / "closed_loop_grasp_planar.json").read_text())["runs"]
    rows = json.loads((out / "runs.json").read_text())
    assert len(rows) == 3 and summary["runs"] == 3 and summary["interrupted"] is False
    for row, want in zip(rows, study[:3], strict=True):
        assert row["q0"] == want["q0"]
        # every metric the study kept, but the twist errors: since 4f1cd74 they cover exactly
        # the ticks the law drove (the study's counted a retreat's last tick as the law's).
        # Counts, times and logs exactly; the physics' lengths to round-off: the object's rise
        # and the fingertips' deepest penetration have drifted by 1e-17–1e-16 m since the
        # study (this test failed on that at 39f7cfb already; contacts are now read at every
        # physics step, not once a tick)
        for k, v in want["metrics"].items():
            if k.startswith("twist_error"):
                continue
            got = row["metrics"][k]
            if isinstance(v, float) and k in ("object_rise", "object_max_penetration"):
                assert got == pytest.approx(v, rel=1e-9, abs=1e-15), k
            else:
                assert got == v, k
        assert row["reason"] == want["reason"] and row["sensing"] == "ideal"
    assert summary["table"]["success"] == sum(r["success"] for r in study[:3])
    with (out / "sweep.csv").open() as fh:
        lines = list(csv.DictReader(fh))
    assert [int(line["start"]) for line in lines] == [0, 1, 2]
    assert float(lines[1]["q0_right_1"]) == study[1]["q0"][0][0]
    assert json.loads((out / "summary.json").read_text())["table"] == summary["table"]


@pytest.mark.slow
def test_ctrl_c_keeps_the_sweeps_rows_so_far(tmp_path, monkeypatch):
    run = LoopProblem.run
    calls = []

    def second_interrupted(self, q0, *, settings=None, report=None):
        calls.append(1)
        if len(calls) == 2:

            def stop(t, _t_max):
                if t >= 0.2:
                    raise KeyboardInterrupt

            return run(self, q0, settings=settings, report=stop)
        return run(self, q0, settings=settings, report=report)

    monkeypatch.setattr(LoopProblem, "run", second_interrupted)
    out = tmp_path / "sweep"
    res = _sweep("--robot", "mujoco", "--random-starts", "4", "--seed", "1", "--out", str(out))
    assert res.exit_code == 130, res.output
    assert "interrupted: after 1 of 4 runs; the rows so far are in" in " ".join(res.output.split())
    assert len(json.loads((out / "runs.json").read_text())) == 1
    assert json.loads((out / "summary.json").read_text())["interrupted"] is True


@pytest.mark.parametrize(
    "args",
    [
        ["run", "grasp", "--robot", "mujoco"],
        ["run", "grasp", "--robot", "mujoco-panda"],
        ["sweep", "grasp", "--robot", "mujoco", "--random-starts", "2"],
    ],
)
def test_the_closed_loop_commands_keep_their_compiled_tick_on_disk(args, monkeypatch):
    """The C tick (≈ 1 min of gcc) goes to the persistent cache: a command that cannot use it
    says so before running (once it silently compiled into a temporary folder every run)."""
    import dualarm.config

    def unusable(path=None):
        raise OSError("read-only file system")

    monkeypatch.setattr(dualarm.config, "enable_compilation_cache", unusable)
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 2, res.output
    assert "DUALARM_CACHE_DIR: cannot use it as a directory" in " ".join(res.output.split())


def test_the_table_keeps_drivers_apart_and_takes_runs_without_twist_errors():
    """A baseline controller's rows (no twist errors: its twist is not the law's) are a line of
    their own beside the law's, and the table and the summary lines take them."""
    from dualarm.robot.start_sweep import table

    def row(controller, success, twist):
        return {
            "robot": "mujoco", "law": "hybrid", "controller": controller, "sensing": "ideal",
            "success": success, "failed": None if success else "hands_enclose",
            "checks": {"no_collision": True, "joint_limits": True},
            "metrics": {"time_to_grasp": 9.0 if success else None,
                        "twist_error_linear_rms": twist, "twist_error_angular_rms": twist,
                        "retreats": 1, "link_clearance_min_approach": 0.02,
                        "approach_command_us": 30.0},
            "sim_s": 10.0, "wall_s": 0.5,
        }  # fmt: skip

    lines = table([row("agents", True, 0.1), row("mink", True, None), row("mink", False, None)])
    by = {line["law"]: line for line in lines}
    assert set(by) == {"hybrid", "mink (baseline)"}
    assert by["mink (baseline)"]["runs"] == 2 and by["mink (baseline)"]["success"] == 1
    assert by["mink (baseline)"]["twist_error_linear_rms_mean"] is None
    assert by["hybrid"]["twist_error_linear_rms_mean"] == 0.1
    assert by["hybrid"]["link_clearance_min"] == 0.02
