"""``dualarm run … --robot … --animate F.gif|F.mp4`` and ``RobotRun.animate`` (issue 6): the
file decodes with bounded frames and size, the arms move in it, bad input exits 2 early."""

from __future__ import annotations

import importlib

import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

from dualarm.cli import app

SIMULATE = importlib.import_module("dualarm.simulation")  # the module of dualarm.simulate
LINK_GREY = np.array([64, 64, 64])  # the stick figures' links, "0.25" grey


@pytest.fixture(scope="module")
def planar_run():
    from dualarm.config import enable_compilation_cache
    from dualarm.robot.run import drive, plan_robot
    from dualarm.scenario_kind import load_scenario
    from dualarm.simulation import simulate

    enable_compilation_cache()
    sc = load_scenario("grasp")
    traj = simulate(sc)
    return drive(plan_robot(sc, "planar"), traj), traj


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


@pytest.mark.slow  # cold: 5–11 s; the default suite's 5 minutes
def test_planar_gif_has_bounded_frames_and_the_arms_move(planar_run, tmp_path):
    run, _ = planar_run
    anim = run.animate(tmp_path / "arms.gif")  # the defaults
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


@pytest.mark.slow  # 12 s cold; the arms' GIF test above covers the animation in the default run
def test_cli_writes_an_mp4_of_the_arms(planar_run, tmp_path, monkeypatch):
    import imageio_ffmpeg

    _, traj = planar_run
    monkeypatch.setattr(SIMULATE, "simulate", lambda sc, **kw: traj)  # simulated above
    out = tmp_path / "arms.mp4"
    res = CliRunner().invoke(
        app, ["run", "--allow-unconverged", "grasp", "--robot", "planar", "--animate", str(out)]
    )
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
    res = CliRunner().invoke(app, ["run", "--allow-unconverged", *args])
    assert res.exit_code == 2, res.output
    assert "--animate" in res.output and words in res.output
    assert "Traceback" not in res.output
    assert not list(tmp_path.iterdir())  # nothing written


def test_without_offscreen_gl_a_physics_run_falls_back_to_stick_figures(
    planar_run, tmp_path, monkeypatch
):
    """A MuJoCo-like run (recorded joint states, extra squeeze/lift steps) whose renderer is
    unavailable: matplotlib stick figures, the reason in the panel title, all steps covered."""
    import copy

    from dualarm.robot import mujoco_model
    from dualarm.robot.animate import _Steps

    run = copy.copy(planar_run[0])
    q = {s: tr.q for s, tr in run.tracks.items()}
    n, n_extra = len(run.ref.t), 500
    qpos = np.concatenate([q["right"], q["left"]], axis=1)
    qpos = np.concatenate([qpos, np.repeat(qpos[-1:], n_extra, axis=0)])
    run.mujoco_history = {"qpos": qpos, "qadr": {"right": np.arange(4), "left": np.arange(4, 8)}}
    run.mujoco = (None, None)
    why = "no offscreen GL (test): matplotlib stick figures"
    monkeypatch.setattr(mujoco_model, "render_frames", lambda model, qp: (None, why))
    steps = _Steps(run)
    idx = steps.frames(40)
    assert idx[0] == 0 and idx[-1] == n + n_extra - 1
    assert (idx >= n).sum() >= 8  # the squeeze and lift get their share of frames
    assert steps.phase(n + n_extra - 1) == "lift and hold"
    anim = run.animate(tmp_path / "fallback.gif", max_frames=40, size=480)
    frames = _frames(tmp_path / "fallback.gif")
    assert anim.frames == len(frames) == len(idx) and frames[0].shape[1] == 480
    assert (_links(frames[0]) ^ _links(frames[-1])).sum() > 50


def test_agent_markers_sit_on_the_hands_in_every_frame(planar_run):
    """The agents' panel shows each agent where the arms' reference has it at that frame (the
    hand tracks it to < 1 mm), not at the next record, which early on lies centimetres ahead."""
    from dualarm.robot.animate import _Steps

    run, _ = planar_run
    steps = _Steps(run)
    idx = steps.frames(120)
    shown = steps.agents_at_frames(idx).data
    worst = 0.0
    for k in idx:
        i = steps.agent_record(int(k))
        for side, track in run.tracks.items():
            name = run.traj.agents[run.agent_index(side)]
            marker = [float(shown[v].isel(time=i).sel(agent=name)) for v in ("x", "y")]
            worst = max(worst, float(np.linalg.norm(np.asarray(marker) - track.T[k, :2, 3])))
    assert worst < 2e-3, worst
