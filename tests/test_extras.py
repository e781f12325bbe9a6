"""The lean core and its extras: no extra is imported at module level, and a command that needs
a missing extra stops before simulating, with exit 2 and one line naming the extra."""

from __future__ import annotations

import ast
import sys
import tomllib
from pathlib import Path

import pytest
from typer.testing import CliRunner

from dualarm.cli import app
from dualarm.extras import EXTRAS, available

ROOT = Path(__file__).resolve().parents[1]


def test_no_extra_is_imported_at_module_level():
    for path in (ROOT / "src" / "dualarm").rglob("*.py"):
        tree = ast.parse(path.read_text())
        for node in tree.body:  # module level only: imports inside functions are guarded
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            for name in names:
                assert name.split(".")[0] not in EXTRAS and not name.startswith("dask"), (
                    path,
                    name,
                )


def test_core_dependencies_leave_the_heavy_packages_to_extras():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    core = " ".join(project["dependencies"])
    for heavy in ("mujoco", "dask", "plotly", "imageio"):
        assert heavy not in core
    extras = project["optional-dependencies"]
    assert {"robot", "cluster", "view", "video", "all", "test"} <= set(extras)
    assert "dualarm[all]" in extras["test"]  # the README's test command installs everything


def test_available_sees_a_blocked_module(monkeypatch):
    assert available("numpy")
    monkeypatch.setitem(sys.modules, "plotly", None)
    assert not available("plotly")
    assert not available("no_such_module_here")


CASES = [
    ("mujoco", "robot", ["run", "grasp", "--robot", "mujoco"]),
    ("distributed", "cluster", ["sweep", "fig4", "--vary", "field.k=2,3", "--workers", "2"]),
    ("distributed", "cluster", ["sweep", "fig4", "--vary", "field.k=2,3", "--scheduler", "x:1"]),
    ("plotly", "view", ["view", "fig4", "--out", "{tmp}/v.html"]),
    ("imageio_ffmpeg", "video", ["animate", "fig4", "--out", "{tmp}/a.mp4"]),
    ("imageio_ffmpeg", "video", ["run", "fig4", "--robot", "planar", "--animate", "{tmp}/a.mp4"]),
]


@pytest.mark.parametrize(("module", "extra", "args"), CASES)
def test_a_missing_extra_exits_2_naming_it(monkeypatch, tmp_path, module, extra, args):
    monkeypatch.setitem(sys.modules, module, None)
    import dualarm.sweep.run

    def never(*a, **k):
        raise AssertionError("simulated before checking the extra")

    monkeypatch.setattr(sys.modules["dualarm.simulation"], "simulate", never)
    monkeypatch.setattr(dualarm.sweep.run, "run_on_dask", never)
    res = CliRunner().invoke(app, [a.format(tmp=tmp_path) for a in args])
    assert res.exit_code == 2, (res.stdout, res.stderr)
    line = res.stderr.strip()
    assert len(line.splitlines()) == 1, line
    assert f'pip install "dualarm[{extra}]"' in line, line
    assert not list(tmp_path.iterdir())
