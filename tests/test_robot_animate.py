"""``dualarm run … --robot … --animate F.gif|F.mp4`` and ``RobotRun.animate`` (issue 6): the
file decodes with bounded frames and size, the arms move in it, bad input exits 2 early."""

from __future__ import annotations

import importlib

import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

from dualarm.cli import app

SIMULATE = importlib.import_module(
    "dualarm.simulate"
)  # the module (dualarm.simulate is the function)
LINK_GREY = np.array([64, 64, 64])  # the stick figures' links, "0.25" grey


@pytest.fixture(scope="module")
def planar_run():
    from dualarm._jax import enable_compilation_cache
    from dualarm.robot.run import plan_robot
    from dualarm.scenario import load_scenario
    from dualarm.simulate import simulate

    enable_compilation_cache()
    sc = load_scenario("grasp")
    traj = simulate(sc)
    return plan_robot(sc, "planar").drive(traj), traj


def _frames(path) -> list[np.ndarray]:
    im = Image.open(path)
    out = []
    for n in range(im.n_frames):
        im.seek(n)
        out.append(np.asarray(im.convert("RGB")).astype(int))
    return out


def _links(rgb: np.ndarray) -> np.ndarray:
    """Where the links are drawn in the left (arms) half."""
    left = rgb[:, : rgb.shape[1] // 2]
    return np.abs(left - LINK_GREY).sum(axis=2) < 30


def test_planar_gif_has_bounded_frames_and_the_arms_move(planar_run, tmp_path):
    run, _ = planar_run
    anim = run.animate(tmp_path / "arms.gif")
    frames = _frames(tmp_path / "arms.gif")
    assert (
        anim.frames == len(frames) == 120
    )  # the default bound, reached: the run has ~7900 control steps
    assert anim.size == (800, frames[0].shape[0]) and frames[0].shape[1] == 800
    assert frames[0].shape[0] <= 800
    first, mid, last = (_links(frames[i]) for i in (0, 40, -1))
    assert first.sum() > 200 and last.sum() > 200  # the links are there
    for a, b in ((first, mid), (mid, last)):  # and they are somewhere else later
        assert (a ^ b).sum() > 0.3 * a.sum()
    # the hands go from the top corners down to the object: the links' centroid goes down
    rows = [np.nonzero(m)[0].mean() for m in (first, last)]
    assert rows[1] > rows[0] + 20


def test_cli_writes_an_mp4_of_the_arms(planar_run, tmp_path, monkeypatch):
    import imageio_ffmpeg

    _, traj = planar_run
    monkeypatch.setattr(SIMULATE, "simulate", lambda sc, **kw: traj)  # simulated above
    out = tmp_path / "arms.mp4"
    res = CliRunner().invoke(app, ["run", "grasp", "--robot", "planar", "--animate", str(out)])
    assert res.exit_code == 0, res.output
    assert "animation:" in res.output and "120 frames" in res.output
    reader = imageio_ffmpeg.read_frames(str(out))
    meta = next(reader)
    assert meta["size"][0] == 800
    assert sum(1 for _ in reader) == 120


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (("grasp", "--animate", "a.gif"), "needs --robot"),
        (("grasp", "--robot", "planar", "--animate", "a.png"), "must end in .gif, .mp4"),
        (("grasp", "--robot", "spatial", "--animate", "a"), "must end in"),
        (("fig4", "--animate", "a.mp4", "--plot", "a.png"), "needs --robot"),
    ],
)
def test_bad_animate_options_exit_2_before_simulating(args, words, tmp_path, monkeypatch):
    def no_simulation(*_a, **_k):
        raise AssertionError("simulated before checking --animate")

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(SIMULATE, "simulate", no_simulation)
    res = CliRunner().invoke(app, ["run", *args])
    assert res.exit_code == 2, res.output
    assert "--animate" in res.output and words in res.output
    assert "Traceback" not in res.output
    assert not list(tmp_path.iterdir())  # nothing written
