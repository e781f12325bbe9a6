"""The command-line contract: names, JSON summary keys, outputs, and exit status 2 on bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import xarray as xr
from typer.testing import CliRunner

from dualarm.cli import app

SHORT = ["--set", "solver.t_max=0.05", "--set", "solver.segments=1"]


def dualarm(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "dualarm.cli", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=300,
    )


def test_list_names_every_builtin_with_a_description():
    res = dualarm("list")
    assert res.returncode == 0
    for name in ("fig4", "fig5", "fig6", "fig7"):
        line = next(line for line in res.stdout.splitlines() if line.strip().startswith(name))
        assert len(line.split()) > 2, line


def test_run_json_summary_has_the_contract_keys(tmp_path):
    res = dualarm(
        "run", "--allow-unconverged", "fig4", *SHORT, "--json", "--out", str(tmp_path / "o")
    )
    assert res.returncode == 0, res.stderr
    summary = json.loads(res.stdout)
    for key in (
        "scenario",
        "law",
        "converged",
        "reason",
        "t_final",
        "steps",
        "wall_s",
        "V_initial",
        "V_final",
        "min_clearance",
        "agents",
    ):
        assert key in summary
    assert summary["reason"] == "time_limit" and summary["converged"] is False
    for agent in summary["agents"]:
        assert set(agent) >= {"name", "final", "goal", "position_error", "heading_error"}
    ds = xr.open_dataset(tmp_path / "o" / "trajectory.nc", engine="h5netcdf")
    assert ds.sizes["agent"] == 2 and ds.sizes["time"] >= 2
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["steps"] == summary["steps"]


@pytest.mark.slow  # cold: 6 s; the default suite's 5 minutes (--plot: test_viz_kinds)
def test_run_law_one_and_plot(tmp_path):
    png = tmp_path / "f.png"
    res = dualarm("run", "--allow-unconverged", "fig4", "--law", "1", *SHORT, "--plot", str(png))
    assert res.returncode == 0, res.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_run_from_a_toml_file_with_csv(tmp_path):
    from dualarm.scenario_files import builtin_path

    scenario = tmp_path / "mine.toml"
    scenario.write_text(builtin_path("fig4").read_text())
    res = dualarm(
        "run",
        "--allow-unconverged",
        str(scenario),
        *SHORT,
        "--out",
        str(tmp_path / "o"),
        "--csv",
        "--json",
    )
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["scenario"] == "mine"
    header = (tmp_path / "o" / "trajectory.csv").read_text().splitlines()[0]
    assert "x" in header.split(",") and "agent" in header.split(",")


@pytest.mark.parametrize(
    ("args", "field"),
    [
        (["nosuchscenario"], "scenario"),
        (["fig4", "--set", "field.kk=3"], "field.kk"),
        (["fig4", "--set", "field.k=1"], "field.k"),
        (["fig4", "--set", "field.k=0.5"], "field.k"),
        (["fig4", "--set", "gains.Ku=-1"], "gains.Ku"),
        (["fig4", "--set", "gains.Kz=nan"], "gains.Kz"),
        (["fig4", "--set", "agents.leader.start=[0.0, 0.05, 0.0]"], "agents.leader.start"),
        (["fig4", "--set", "agents.follower.start=[0.8, 0.8, 0.0]"], "agents.follower.start"),
        (["fig4", "--set", "agents.nobody.start=[1, 1, 0]"], "agents.nobody"),
        (["fig4", "--set", "novalue"], "--set"),
        (["fig4", "--law", "3"], "--law"),
        (["fig4", "--solver", "euler"], "solver"),
        (["fig4", "--set", "solver.dt=0"], "solver.dt"),
        (["fig4", "--set", "field.k=1/0"], "field.k"),
        (["fig4", "--set", "field.k=10**10**10"], "field.k"),
        (["fig4", "--set", "solver.t_max.x=1"], "solver.t_max"),
        (["fig4", "--set", "gains.Ku=true"], "gains.Ku"),
        (["fig4", "--set", "solver.record_dt=1e-300"], "solver"),
        (["fig4", "--set", "obstacles.object.name=leader"], "obstacles"),
        (["fig4", "--set", "agents.leader.goal=[1e200, 0, 0]"], "agents.leader.goal"),
        (
            ["fig4", "--set", 'formation.0.source="follower"', "--set", "agents.leader.goal=[]"],
            "agents.leader.goal",
        ),
        (["fig4", "--plot", "figure.txt"], "--plot"),
        (["fig4", "--csv"], "--csv"),
        (["fig4", "--out", "pyproject.toml"], "--out"),
        (["fig4", "--evaluation", "scalar"], "evaluation"),
        (["fig8", "--evaluation", "elementwise"], "evaluation"),
        (["grasp", "--evaluation", "elementwise"], "evaluation"),
        (["fig8", "--evaluation", "native"], "evaluation"),
    ],
)
def test_bad_input_exits_2_with_one_line_naming_the_field(args, field):
    res = CliRunner().invoke(app, ["run", "--allow-unconverged", *args])
    assert res.exit_code == 2, (res.stdout, res.stderr)
    message = res.stderr.strip()
    assert "Traceback" not in res.stderr
    assert field in message, message
    assert len(message.splitlines()) == 1, message


def test_malformed_toml_file_exits_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[field\nk = 3")
    res = dualarm(
        "run", "--allow-unconverged", str(bad)
    )  # through a real process: the exit status the shell sees
    assert res.returncode == 2 and "not valid TOML" in res.stderr


def test_followers_must_hang_from_a_leader(tmp_path):
    """Mutual mirror edges without any goal define nothing: rejected, not 'converged'."""
    from dualarm.scenario_files import builtin_path

    text = builtin_path("fig4").read_text().replace('goal = [0.105, 0.0, "-pi"]\n', "")
    text += '\n[[formation]]\nsource = "follower"\ntarget = "leader"\nkind = "mirror"\n'
    path = tmp_path / "noleader.toml"
    path.write_text(text)
    res = CliRunner().invoke(app, ["run", "--allow-unconverged", str(path)])
    assert res.exit_code == 2 and "agents" in res.stderr and "goal" in res.stderr


def test_list_prints_one_line_per_scenario():
    from dualarm.scenario_files import builtin_names

    res = CliRunner().invoke(app, ["list"])
    assert res.exit_code == 0
    assert len(res.stdout.strip().splitlines()) == len(builtin_names())


def test_set_accepts_an_unquoted_pi_list():
    import math

    from dualarm.scenario_kind import load_scenario

    sc = load_scenario("fig4", ["agents.leader.start=[0.6, 0.9, -pi/2]"])
    assert sc.agents[0].start == (0.6, 0.9, -math.pi / 2)


def test_help_short_option_and_version():
    from dualarm import __version__

    for args in (["-h"], ["run", "-h"], ["map", "-h"]):
        res = CliRunner().invoke(app, args)
        assert res.exit_code == 0 and "Usage" in res.stdout, args
    res = CliRunner().invoke(app, ["--version"])
    assert res.exit_code == 0 and res.stdout.strip() == f"dualarm {__version__}"


def test_flags_are_shown_as_flags_and_map_documents_log():
    out = CliRunner().invoke(app, ["run", "--help"], env={"COLUMNS": "120"}).stdout
    assert "<bool>" not in out and "--no-csv" not in out
    assert "--json" in out and "--csv" in out
    assert ":log" in CliRunner().invoke(app, ["map", "--help"], env={"COLUMNS": "120"}).stdout


def test_show_prints_a_builtin_that_loads_back(tmp_path):
    import dualarm as da

    res = CliRunner().invoke(app, ["show", "fig5"])
    assert res.exit_code == 0
    mine = tmp_path / "mine.toml"
    mine.write_text(res.stdout)
    a, b = da.load_scenario(mine), da.load_scenario("fig5")
    assert a.model_dump(exclude={"name"}) == b.model_dump(exclude={"name"})
    res = CliRunner().invoke(app, ["show", "nope"])
    assert res.exit_code == 2 and "nope" in res.stderr


@pytest.mark.parametrize(
    ("override", "expected"),
    [
        ("obstacles.post_a.radius=-1", "obstacles.post_a.radius: "),
        ("obstacles.2.radius=-1", "obstacles.post_b.radius: "),
        ("agents.leader.start=[1, 2]", "agents.leader.start: expected [x, y, θ], got [1, 2]"),
        ("agents.follower_a.start=[1, 2, 3, 4]", "agents.follower_a.start: expected [x, y, θ]"),
        ("field.k=nan", "field.k: is NaN"),
        ("gains.Ku=nan", "gains.Ku: is NaN"),
    ],
)
def test_messages_name_items_by_name_and_say_nan(override, expected):
    res = CliRunner().invoke(app, ["run", "ring3", "--set", override])
    assert res.exit_code == 2
    assert expected in res.stderr, res.stderr


@pytest.mark.parametrize(
    ("args", "option"),
    [
        (["--x", "field.k=2:8:3", "--y", "field.Kx=1:2:2"], "--y"),
        (["--x", "field.kk=2:8:3", "--y", "field.Kc=1:2:2"], "--x"),
        (["--x", "field.k=2:8:3", "--y", "field.Kc=1:2"], "--y"),
        (["--x", "field.k=2:8", "--y", "field.Kc=1:2:2"], "--x"),
    ],
)
def test_map_errors_name_the_axis_option(args, option, tmp_path):
    res = CliRunner().invoke(app, ["map", "fig4", *args, "--out", str(tmp_path / "m.png")])
    assert res.exit_code == 2
    assert res.stderr.strip().startswith(f"error: {option}: "), res.stderr
