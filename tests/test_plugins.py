"""Plugins from outside the package (dualarm.extend): a law and an obstacle shape
(tests/plugin_examples/demo_plugin.py) and a scenario kind (demo_kind.py) defined in a user's
files, loaded with ``--plugin`` and as an installed package's entry points, through ``run``,
``sweep``, ``--out`` and ``--plot``; the Python API taking a Law instance; bad plugins refused
with exit status 2."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import jax.numpy as jnp
import pytest
from typer.testing import CliRunner

import dualarm as da
from dualarm.cli import app
from dualarm.end_effectors.trajectory import Trajectory
from dualarm.extend import Law, LawOutput, desired_heading, own_gradients, unregister_law
from dualarm.fields.obstacles import shape_names, unregister_shape
from dualarm.laws.registry import law_name_of, law_named, law_names
from dualarm.plugins import unload_plugin_files
from dualarm.scenario_kind import registered_kinds, unregister_kind

PLUGIN = Path(__file__).parent / "plugin_examples" / "demo_plugin.py"
KIND = Path(__file__).parent / "plugin_examples" / "demo_kind.py"
DECAY = "kind = 'decay'\nname = 'half-life'\nstart = 2.0\nrate = 1.5\n"
CRATE = """
description = "one agent past a plugin's square crate"
[[agents]]
name = "a"
start = [-1.0, 0.05, 0.0]
goal = [1.0, 0.0, 0.0]
[[obstacles]]
name = "crate"
shape = "demo_square"
center = [0.0, 0.0]
half = 0.2
radius = 0.05
[solver]
dt = 1e-3
t_max = 10.0
"""


@pytest.fixture(autouse=True)
def registries_as_before():
    """What a test's plugins register leaves with it: the other tests of this worker see the
    built-in registries only (and a later plugin test loads its files afresh)."""
    laws, shapes, kinds = set(law_names()), set(shape_names()), set(registered_kinds())
    yield
    for name in set(law_names()) - laws:
        unregister_law(name)
    for name in set(shape_names()) - shapes:
        unregister_shape(name)
    for name in set(registered_kinds()) - kinds:
        unregister_kind(name)
    unload_plugin_files()


def _last_json(text: str) -> dict:
    return json.loads(text.strip().splitlines()[-1])


def test_a_plugin_file_adds_a_shape_and_a_law_to_run_sweep_out_and_plot(tmp_path):
    scenario = tmp_path / "crate.toml"
    scenario.write_text(CRATE)
    cli = CliRunner()
    out, picture = tmp_path / "run", tmp_path / "run.png"
    res = cli.invoke(app, ["--plugin", str(PLUGIN), "run", str(scenario), "--out", str(out),
                           "--plot", str(picture), "--json"])  # fmt: skip
    assert res.exit_code == 0, res.output
    summary = _last_json(res.stdout)
    assert summary["reason"] == "converged" and summary["min_clearance"] > 0  # round the crate
    assert picture.stat().st_size > 10_000
    assert Trajectory.load(out / "trajectory.nc").summary()["reason"] == "converged"
    # the plugin's law by its alias: it ignores obstacles, and the run says where it ended
    res = cli.invoke(app, ["--plugin", str(PLUGIN), "run", str(scenario), "--law", "demo-p",
                           "--json", "--allow-unconverged"])  # fmt: skip
    assert res.exit_code == 0, res.output
    summary = _last_json(res.stdout)
    assert summary["law"] == "demo_proportional" and summary["reason"] == "left_feasible_set"
    sweep = tmp_path / "sweep"
    res = cli.invoke(app, ["--plugin", str(PLUGIN), "sweep", str(scenario), "--random-starts",
                           "4", "--seed", "1", "--out", str(sweep), "--json"])  # fmt: skip
    assert res.exit_code == 0, res.output
    assert _last_json(res.stdout)["converged"] == 4
    assert (sweep / "sweep.nc").exists()


def test_a_plugin_kind_runs_through_run_out_plot_and_sweep(tmp_path):
    """A kind the command line never saw: its own model, record, summary lines, figure and
    sweep rows; no [solver] table, no agents."""
    scenario = tmp_path / "decay.toml"
    scenario.write_text(DECAY)
    cli = CliRunner()
    out, picture = tmp_path / "run", tmp_path / "decay.png"
    res = cli.invoke(app, ["--plugin", str(KIND), "run", str(scenario), "--out", str(out),
                           "--plot", str(picture)])  # fmt: skip
    assert res.exit_code == 0, res.output
    assert "half-life: converged at t = 3.53 s" in res.output and "x: 0.01" in res.output
    assert picture.stat().st_size > 5_000
    saved = json.loads((out / "summary.json").read_text())
    assert saved["kind"] == "decay" and abs(saved["x_final"] - 0.01) < 1e-12
    assert Trajectory.load(out / "trajectory.nc").summary() == saved
    res = cli.invoke(app, ["--plugin", str(KIND), "run", str(scenario), "--csv", "--out",
                           str(tmp_path / "csv")])  # fmt: skip
    assert res.exit_code == 2 and "--csv" in res.output  # no CSV form: said, not a traceback
    res = cli.invoke(app, ["--plugin", str(KIND), "sweep", str(scenario), "--vary",
                           "rate=0.5:2:4", "--out", str(tmp_path / "sweep"), "--json"])  # fmt: skip
    assert res.exit_code == 0, res.output
    summary = _last_json(res.stdout)
    assert summary["runs"] == 4 and summary["converged"] == 2  # rate 0.5 and 1 reach t_max
    assert all(str(KIND) in w["command"] for w in summary["worst"])  # replayable


def test_installed_packages_entry_points_are_loaded_without_an_option(tmp_path):
    site = tmp_path / "site"
    info = site / "dualarm_demo-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: dualarm-demo\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(
        "[dualarm.plugins]\ndemo = demo_plugin\ndecay = demo_kind\n"
    )
    shutil.copy(PLUGIN, site / "demo_plugin.py")
    shutil.copy(KIND, site / "demo_kind.py")
    (tmp_path / "crate.toml").write_text(CRATE)
    (tmp_path / "decay.toml").write_text(DECAY)
    env = {**os.environ, "PYTHONPATH": str(site)}
    for args, key, value in [
        (["crate.toml", "--law", "demo-p", "--allow-unconverged", "--set", "solver.t_max=0.2",
          "--evaluation", "array"], "law", "demo_proportional"),
        (["decay.toml"], "kind", "decay"),
    ]:  # fmt: skip
        res = subprocess.run(
            [sys.executable, "-m", "dualarm", "run", *args, "--json"],
            capture_output=True, text=True, env=env, timeout=300, cwd=tmp_path,
        )  # fmt: skip
        assert res.returncode == 0, res.stderr[-2000:]
        assert _last_json(res.stdout)[key] == value


def test_bad_plugins_are_refused_with_status_2(tmp_path):
    cli = CliRunner()
    res = cli.invoke(app, ["--plugin", str(tmp_path / "missing.py"), "list"])
    assert res.exit_code == 2 and "--plugin" in res.output and "no such file" in res.output
    (tmp_path / "notes.txt").write_text("x")
    res = cli.invoke(app, ["--plugin", str(tmp_path / "notes.txt"), "list"])
    assert res.exit_code == 2 and "not a Python file" in res.output
    broken = tmp_path / "broken.py"
    broken.write_text("raise RuntimeError('half written')\n")
    res = cli.invoke(app, ["--plugin", str(broken), "list"])
    assert res.exit_code == 2 and "RuntimeError: half written" in res.output


def test_the_python_api_takes_a_law_instance(request):
    """Registered on first use, once; then simulated by it (a one-agent scenario of 20 steps)."""

    def evaluate(sys, P, reading):
        f = own_gradients(sys, P)
        theta_nh = desired_heading(f.bracket, P, f.goal, reading)
        return LawOutput(0.0 * P[:, 0], jnp.sin(theta_nh - P[:, 2]), jnp.full(P.shape[0], 62),
                         theta_nh, f)  # fmt: skip

    law = Law(name="turn_only", title="turn only (test)", evaluate=evaluate, branches={62: "turn"})
    request.addfinalizer(lambda: unregister_law("turn_only"))
    assert law_name_of(law) == "turn_only" and law_named("turn_only") is law
    assert law_name_of(law) == "turn_only"  # a second use does not register it again
    one = {"agents": [{"name": "a", "start": [-1.0, 0.0, 1.0], "goal": [1.0, 0.0, 0.0]}],
           "solver": {"t_max": 0.02, "dt": 1e-3, "record_dt": 1e-3}}  # fmt: skip
    traj = da.simulate(one, law=law, evaluation="array")
    assert traj.summary()["law"] == "turn_only"
    assert set(traj.summary()["agents"][0]["branch_share"]) == {"turn"}


def test_list_reads_the_registries_plugins_included():
    cli = CliRunner()
    laws = cli.invoke(app, ["--plugin", str(PLUGIN), "list", "laws"])
    assert laws.exit_code == 0, laws.output
    names = [line.split()[0] for line in laws.stdout.splitlines()]
    assert {"second", "modulated", "cbf_qp", "demo_proportional"} <= set(names)
    assert "(also demo-p)" in laws.stdout
    shapes = cli.invoke(app, ["--plugin", str(PLUGIN), "list", "shapes"])
    assert [line.split()[0] for line in shapes.stdout.splitlines()] == [
        "box", "capsule", "circle", "demo_square"
    ]  # fmt: skip
    kinds = cli.invoke(app, ["--plugin", str(KIND), "list", "kinds"])
    assert {"end_effectors", "fingers", "grasp", "network", "decay"} <= {
        line.split()[0] for line in kinds.stdout.splitlines()
    }
    refused = cli.invoke(app, ["list", "arms"])
    assert refused.exit_code == 2 and "not one of scenarios, laws, shapes, kinds" in refused.output


def test_list_robots_names_every_robot_and_whether_it_runs_the_closed_loop():
    from dualarm.robot.run import CLOSED_LOOP, ROBOTS

    res = CliRunner().invoke(app, ["list", "robots"])
    assert res.exit_code == 0, res.output
    rows = {line.split()[0]: line for line in res.stdout.splitlines()}
    assert list(rows) == list(ROBOTS)
    for name, line in rows.items():
        assert (line.split()[1] == "closed") == (name in CLOSED_LOOP), line
