"""Readable output: summaries are plain Python (equal to their JSON), and what the command line
prints at 80 columns is never cut off, holds no Python reprs, and has pasteable replay lines."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

import dualarm as da
from dualarm.cli import app

PLAIN = (str, int, float, bool, type(None))


def _plain(x, path="summary"):
    if isinstance(x, dict):
        for k, v in x.items():
            assert type(k) is str, f"{path}: key {k!r} is {type(k).__name__}"
            _plain(v, f"{path}.{k}")
    elif isinstance(x, list):
        for i, v in enumerate(x):
            _plain(v, f"{path}[{i}]")
    else:
        assert type(x) in PLAIN, f"{path}: {type(x).__name__} {x!r}"


SHORT = {
    "ring3": {"solver.t_max": 0.3},
    "fig8": {"solver.t_max": 0.3},
    "consensus": {"solver.t_max": 0.3},
    "grasp": {"arms.solver.t_max": 0.3, "finger_solver.t_max": 0.3},
}


@pytest.mark.parametrize("name", sorted(SHORT))
def test_summary_is_plain_python_and_equal_to_its_json(name):
    s = da.simulate(da.load_scenario(name, SHORT[name])).summary()
    _plain(s)
    assert s == json.loads(json.dumps(s))


def test_sweep_summary_is_plain_python():
    from dualarm.sweep import run_sweep

    s = run_sweep("fig9", vary=["field.K=1e-3,1e-2"], overrides=["solver.t_max=0.2"]).summary()
    _plain(s)


def _invoke(args):
    res = CliRunner().invoke(app, args, env={"COLUMNS": "80"})
    assert res.exit_code == 0, res.stderr
    return res.stdout


def test_run_output_at_80_columns_is_complete():
    out = _invoke(["run", "ring3", "--allow-unconverged", "--set", "solver.t_max=0.3"])
    assert "…" not in out
    for name in ("leader", "follower_a", "follower_b"):
        assert any(line.startswith(name + " ") for line in out.splitlines()), out


def test_sweep_output_has_no_reprs_and_replay_lines_paste():
    out = _invoke(["sweep", "fig4", "--vary", "field.k=4,6", "--set", "solver.t_max=0.3"])
    assert "…" not in out and "{'" not in out and "np." not in out, out
    commands = [line.strip() for line in out.splitlines() if line.strip().startswith("dualarm ")]
    assert len(commands) == 2
    for c in commands:  # the whole command on one line, ready to paste
        assert c.startswith("dualarm run fig4 --set solver.t_max=0.3 --set field.k=")
