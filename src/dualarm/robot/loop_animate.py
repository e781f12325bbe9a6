"""Figure and animation of a closed-loop run: MuJoCo's offscreen frames of both arms (left)
beside the agents' layers as the controller saw them (right): each hand's measured path and
heading, the pose the law was given (noisy, delayed), its goal (a follower's moves with its
source), the object where it is now, the fingertips, and the phase and clock underneath.
Where no offscreen GL loads the left panel says so and shows the top view only."""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from dualarm.errors import ScenarioError
from dualarm.robot.loop_phases import PHASES
from dualarm.robot.loop_plant import import_mujoco
from dualarm.robot.loop_settings import approach_driver
from dualarm.robot.physics_loop import ClosedLoopResult, LoopProblem
from dualarm.robot.published import PublishedModel
from dualarm.viz.animate import check_settings, write_frames
from dualarm.viz.plot import AGENT_COLOURS

WIDTH, HEIGHT = 480, 360


def _camera(mujoco, spatial: bool, published: PublishedModel | None = None):
    cam = mujoco.MjvCamera()
    if published is not None:  # the robot's own view (robot.published.PublishedModel.camera)
        cam.lookat[:], cam.distance, cam.azimuth, cam.elevation = published.camera
    elif spatial:
        cam.lookat[:] = (0.0, 0.25, 0.3)
        cam.distance, cam.azimuth, cam.elevation = 2.0, 90.0, -35.0
    else:
        cam.lookat[:] = (0.0, 0.3, 0.05)
        cam.distance, cam.azimuth, cam.elevation = 1.9, 90.0, -50.0
    return cam


def render(prob: LoopProblem, qpos: np.ndarray) -> tuple[list[np.ndarray] | None, str]:
    """Offscreen frames of the states ``qpos`` (rows), or None and why not."""
    mujoco = import_mujoco()
    backend = os.environ.get("MUJOCO_GL", "")
    model = prob.lm.model
    data = mujoco.MjData(model)
    try:
        r = mujoco.Renderer(model, HEIGHT, WIDTH)
        cam, frames = _camera(mujoco, prob.pair.kind == "spatial", prob.pair.published), []
        for q in qpos:
            data.qpos[:] = q
            mujoco.mj_forward(model, data)
            r.update_scene(data, camera=cam)
            frames.append(r.render().copy())
        r.close()
        return frames, f"MuJoCo offscreen render (MUJOCO_GL={backend})"
    except Exception as exc:  # noqa: BLE001 - any GL failure: the agents' panel alone
        return None, f"no offscreen GL (MUJOCO_GL={backend}: {type(exc).__name__})"


def _fingers_world(rec, k: int) -> np.ndarray:
    """(A, F, 2) fingertip positions in the world plane from the hands' measured poses."""
    pose, off = rec["pose"][k], rec["fingers"][k]
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    x = pose[:, None, 0] + c[:, None] * off[..., 0] - s[:, None] * off[..., 1]
    y = pose[:, None, 1] + s[:, None] * off[..., 0] + c[:, None] * off[..., 1]
    return np.stack([x, y], axis=-1)


def _scene(prob: LoopProblem, result: ClosedLoopResult, idx: np.ndarray, size: int, dpi: int):
    rec = result.records
    if result.qpos is None:  # made only when recording
        raise ScenarioError("--loop record", "false keeps no states to draw: set record=true")
    frames, how = render(prob, result.qpos[idx])
    fig = plt.figure(figsize=(size / dpi, size * 0.42 / dpi), dpi=dpi)
    grid = fig.add_gridspec(1, 2, width_ratios=[1.0, 1.0])
    left, right = fig.add_subplot(grid[0]), fig.add_subplot(grid[1])
    left.set_axis_off()
    image = None
    if frames is not None:
        image = left.imshow(frames[0], animated=True)
        left.set_title(f"{prob.robot}: {how}", fontsize=7)
    else:
        left.text(0.5, 0.5, how, ha="center", va="center", fontsize=8, wrap=True)
    ob = prob.ob
    pose = rec["pose"]
    lo = np.minimum(pose[..., :2].min(axis=(0, 1)), -0.3) - 0.1
    hi = np.maximum(pose[..., :2].max(axis=(0, 1)), 0.3) + 0.1
    right.set_xlim(lo[0], hi[0])
    right.set_ylim(lo[1], hi[1])
    right.set_aspect("equal")
    right.tick_params(labelsize=7)
    right.set_xlabel("x (m, the agents' plane)", fontsize=7, labelpad=1)
    right.set_ylabel("y (m)", fontsize=7, labelpad=1)
    right.set_title("the agents as the controller sees them", fontsize=8)
    for other in prob.grasp.arms.obstacles:  # the field's other obstacles, any shape
        if other.name != ob.name:
            right.fill(*other.outline()[:, :2].T, fc=(0.2, 0.4, 0.9, 0.12), ec=(0.2, 0.4, 0.9))
    rim = ob.outline()[:, :2]  # where the grasp is planned (dashed) and the object (moving)
    right.add_patch(plt.Polygon(rim, fc="none", ec="0.6", ls="--", lw=0.8))
    obj = plt.Polygon(rim, fc=(0.2, 0.4, 0.9, 0.25), ec=(0.2, 0.4, 0.9), lw=1)
    right.add_patch(obj)
    rim_about = rim - ob.centre()
    obj.set_animated(True)
    A = pose.shape[1]
    trails, seen, goals, arrows, tips = [], [], [], [], []
    for a in range(A):
        col = AGENT_COLOURS[a % len(AGENT_COLOURS)]
        trails.append(right.plot([], [], "-", color=col, lw=1.2, animated=True,
                                 label=f"{result.agents[a]} ({result.sides[a]})")[0])  # fmt: skip
        seen.append(right.plot([], [], ".", color=col, ms=2, alpha=0.5, animated=True)[0])
        goals.append(right.plot([], [], "x", color=col, ms=7, mew=1.5, animated=True)[0])
        arrows.append(right.quiver([0], [0], [1], [0], color=col, scale=18, width=0.008,
                                   animated=True))  # fmt: skip
        tips.append(right.plot([], [], "o", color="orange", ms=3, animated=True)[0])
    right.legend(fontsize=7, loc="upper right")
    clock = fig.text(0.5, 0.01, "", ha="center", va="bottom", fontsize=8, animated=True)
    fig.tight_layout(pad=0.6, rect=(0, 0.05, 1, 1))
    t = rec["t"]
    s = result.settings

    def update(n: int) -> None:
        k = int(idx[n])
        if image is not None and frames is not None:  # both or neither (a MuJoCo render)
            image.set_data(frames[n])
        for a in range(A):
            trails[a].set_data(pose[: k + 1, a, 0], pose[: k + 1, a, 1])
            lo_k = max(0, k - 50)
            seen[a].set_data(rec["seen"][lo_k : k + 1, a, 0], rec["seen"][lo_k : k + 1, a, 1])
            goals[a].set_data([rec["goal"][k, a, 0]], [rec["goal"][k, a, 1]])
            th = pose[k, a, 2]
            arrows[a].set_offsets([pose[k, a, :2]])
            arrows[a].set_UVC([np.cos(th)], [np.sin(th)])
            w = _fingers_world(rec, k)[a]
            tips[a].set_data(w[:, 0], w[:, 1])
        obj.set_xy(rim_about + rec["object"][k, :2])
        rise = (rec["object"][k, 2] - rec["object"][0, 2]) * 1e3
        clock.set_text(
            f"t = {t[k]:.2f} s   phase: {PHASES[int(rec['phase'][k])]}   object rise {rise:.1f} mm"
            f"   ({approach_driver(result.law, s.controller)}, {s.rate_hz:g} Hz, noise "
            f"{s.noise_position * 1e3:g} mm / "
            f"{s.noise_heading:g} rad, delay {s.delay_ticks})"
        )

    return fig, update


def frame_indices(result: ClosedLoopResult, max_frames: int) -> np.ndarray:
    """Evenly spaced in time, the approach getting 60 % of the frames and the grasp the rest."""
    phase = result.records["phase"]
    n = len(phase)
    grasp = int(np.argmax(phase > 0)) if (phase > 0).any() else n
    a = max(2, int(0.6 * max_frames)) if grasp < n else max_frames
    first = np.linspace(0, max(grasp - 1, 0), a).round().astype(int)
    rest = (
        np.linspace(grasp, n - 1, max_frames - a).round().astype(int)
        if grasp < n
        else np.zeros(0, int)
    )
    return np.unique(np.concatenate([first, rest]).astype(int))


def animate_loop(prob, result, path, *, fps=20.0, max_frames=120, size=800, dpi=100):
    path = Path(path)
    check_settings(path, fps, size, dpi, option="--animate")
    idx = frame_indices(result, max_frames)
    fig, update = _scene(prob, result, idx, size, dpi)
    return write_frames(fig, lambda n: update(n), range(len(idx)), path, fps)


def plot_loop(prob, result, path, *, size=1000, dpi=100) -> Path:
    """The last state: arms (MuJoCo) beside the agents' whole paths."""
    idx = np.array([len(result.records["t"]) - 1])
    fig, update = _scene(prob, result, idx, size, dpi)
    for artist in fig.findobj(lambda a: a.get_animated()):
        artist.set_animated(False)
    update(0)
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


__all__ = ["animate_loop", "frame_indices", "plot_loop", "render"]
