"""A robot run as an animation: the arms moving (left) beside the agents' paths (right).

Left: stick figures of both arms on their base with the ideal agent paths dashed and each hand's
actual path drawn as it goes (top view for the planar pair, fixed 3D view for the Pandas); for
``--robot mujoco`` the frames of MuJoCo's offscreen renderer replayed from the recorded states,
through the squeeze and the lift, or, where no offscreen GL loads, the planar stick figures.
Right: the agents' own animation layers (:mod:`dualarm.viz.animate`) at the agents' time that
the arms are at. Frames follow the hands' path length more than time (:meth:`_Steps.frames`);
the writer is that of ``dualarm animate``.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from dualarm.errors import ScenarioError
from dualarm.fields.obstacles import is_circle
from dualarm.robot.plot import draw_stage, fingers_world, objects_of
from dualarm.robot.result import RobotResult
from dualarm.viz.animate import (
    Animation,
    arm_layer,
    check_settings,
    dynamic,
    grasp_layer,
    write_frames,
)
from dualarm.viz.common import drawing_of, frame_indices
from dualarm.viz.plot import AGENT_COLOURS


def check_animate_option(path: Path | None, robot: str | None) -> None:
    """``dualarm run --animate``: needs ``--robot`` and a .gif/.mp4 name (before simulating)."""
    if path is None:
        return
    if robot is None:
        raise ScenarioError(
            "--animate",
            "needs --robot planar|spatial|mujoco (the agents alone: dualarm animate NAME --out F)",
        )
    check_settings(path, 20.0, 800, 100, option="--animate")


def animate_robot(
    run: RobotResult,
    path: str | Path,
    *,
    fps: float = 20.0,
    max_frames: int = 120,
    size: int = 800,
    dpi: int = 100,
    progress: Callable[[int, int], None] | None = None,
) -> Animation:
    """Write ``run`` as ``path`` (.gif or .mp4): at most ``max_frames`` frames, ``size`` pixels
    wide, spaced 70 % by the hands' path length and 30 % by arm time (docs/robot.md)."""
    path = Path(path)
    check_settings(path, fps, size, dpi, option="--animate")
    steps = _Steps(run)
    idx = steps.frames(max_frames)
    spatial = run.plan.pair.kind == "spatial"
    fig = plt.figure(figsize=(size / dpi, size * (0.5 if spatial else 0.42) / dpi), dpi=dpi)
    grid = fig.add_gridspec(1, 2, width_ratios=[1.3 if spatial else 1.0, 1.0])
    left = fig.add_subplot(grid[0], projection="3d" if spatial else None)
    right = fig.add_subplot(grid[1])
    frames, how = steps.rendered(idx)
    if frames is not None:
        arms = _image_layer(left, frames, idx, how)
    else:
        arms = _arms_layer(left, run, steps, idx, spatial, how)
    shown = steps.agents_at_frames(idx)  # the agents where the arms' reference has them
    agents = [arm_layer(shown, right)]
    if drawing_of(run.traj).planar_fingers:
        agents.append(grasp_layer(shown, right, dots=False))
    right.set_title("the agents (end effectors)", fontsize=8)
    clock = dynamic(fig.text(0.5, 0.01, "", ha="center", va="bottom", fontsize=8))
    name = f"{run.traj.data.attrs.get('scenario', '')}, {run.plan.robot} arms"
    fig.tight_layout(pad=0.6, rect=(0, 0.05, 1, 1))
    if spatial:  # 3D lines are not blitted: the whole figure is redrawn per frame
        for artist in fig.findobj(lambda a: a.get_animated()):
            artist.set_animated(False)

    def update(k: int) -> None:
        arms(k)
        i = steps.agent_record(k)
        for u in agents:
            u(i)
        clock.set_text(
            f"{name}:   arm t = {steps.t[k]:.2f} s   agents' t = {steps.t_agent(k):.3g} s   "
            f"{steps.phase(k)}"
        )

    return write_frames(fig, update, idx, path, fps, progress)


class _Steps:
    """The control steps of a run: arm time, joints per side, and (MuJoCo) the full states."""

    def __init__(self, run: RobotResult):
        self.run = run
        self.n_ref = len(run.ref.t)
        self.history = run.mujoco_history
        dt = run.plan.pair.params.dt
        n = self.n_ref if self.history is None else len(self.history["qpos"])
        self.t = run.ref.t[0] + dt * np.arange(n)
        self.t[: self.n_ref] = run.ref.t
        self.times = run.traj.data.time.values
        self.shown_times = self.times

    def frames(self, max_frames: int) -> np.ndarray:
        """At most ``max_frames`` steps, first and last included, spaced 70 % by the hands' path
        length and 30 % by time (the arms move early and then hold: evenly in time, most
        frames would be still); MuJoCo's squeeze and lift get the last quarter of the frames."""
        frame_indices(self.t, max_frames)  # checks max_frames
        n = self.n_ref
        arc = sum(
            np.concatenate(
                [[0.0], np.cumsum(np.linalg.norm(np.diff(tr.pose[:, :2], axis=0), axis=1))]
            )
            for tr in self.run.tracks.values()
        )
        tt = self.t[:n] - self.t[0]
        # arc: a sum of one array per arm (never the empty sum's 0)
        prog = 0.7 * arc / max(arc[-1], 1e-12) + 0.3 * tt / max(tt[-1], 1e-12)  # type: ignore[index]
        if len(self.t) > n:  # the squeeze and lift after the reference
            extra = self.t[n:] - self.t[n - 1]
            prog = np.concatenate([0.75 * prog, 0.75 + 0.25 * extra / extra[-1]])
        targets = np.linspace(0.0, prog[-1], min(max_frames, len(prog)))
        return np.unique(np.clip(np.searchsorted(prog, targets), 0, len(prog) - 1))

    def q(self, side: str, k: int) -> np.ndarray:
        if self.history is None:
            return self.run.tracks[side].q[k]
        return self.history["qpos"][k, self.history["qadr"][side]]

    def ref_step(self, k: int) -> int:
        return min(k, self.n_ref - 1)

    def t_agent(self, k: int) -> float:
        return float(self.run.ref.t_agent[self.ref_step(k)])

    def agent_record(self, k: int) -> int:
        """The record of :meth:`agents_at_frames`'s trajectory at step ``k``'s agent time."""
        i = int(np.searchsorted(self.shown_times, self.t_agent(k)))
        return min(i, len(self.shown_times) - 1)

    def agents_at_frames(self, idx: np.ndarray):
        """The agents' trajectory with the frames' agent times added to its records, the poses
        there interpolated as the arms' reference interpolates them (:func:`retime`). A frame
        between two records then shows the agents where the hands are asked to be, not at the
        next record (which, where the agents move fast, lies centimetres ahead)."""
        d = self.run.traj.data
        extra = np.array([self.t_agent(int(k)) for k in idx])
        self.shown_times = np.union1d(self.times, extra)
        names = ["x", "y", "theta", "goal_x", "goal_y", "finger_position"]
        import xarray as xr

        shown = xr.Dataset(
            {n: _interp_time(d[n], self.shown_times) for n in names if n in d},
            attrs=d.attrs,
        )
        if "finger_hand" in d:
            shown["finger_hand"] = d["finger_hand"]
        return type(self.run.traj)(shown)

    def phase(self, k: int) -> str:
        if k < self.n_ref:
            return "following the agents" if self.history is not None else ""
        from dualarm.robot.mujoco_model import SQUEEZE_TIME

        after = self.t[k] - self.t[self.n_ref - 1]
        return "squeeze" if after <= SQUEEZE_TIME else "lift and hold"

    def rendered(self, idx: np.ndarray) -> tuple[list[np.ndarray] | None, str]:
        if self.history is None or self.run.mujoco is None:  # both or neither: a replay
            return None, ""
        from dualarm.robot.mujoco_model import render_frames

        model, _ = self.run.mujoco
        return render_frames(model, self.history["qpos"][idx])


def _interp_time(da, times: np.ndarray):
    """``da`` (time first) linearly interpolated at ``times`` (NumPy only, no SciPy)."""
    da = da.transpose("time", ...)
    flat = da.values.reshape(len(da.time), -1)
    out = np.stack([np.interp(times, da.time.values, col) for col in flat.T], axis=1)
    import xarray as xr

    coords = {k: v for k, v in da.coords.items() if "time" not in v.dims}
    data = out.reshape((len(times),) + da.shape[1:])
    return xr.DataArray(data, dims=da.dims, coords={**coords, "time": times})


def _image_layer(ax, frames: list[np.ndarray], idx: np.ndarray, how: str):
    image = dynamic(ax.imshow(frames[0]))
    ax.set_axis_off()
    ax.set_title(how, fontsize=8)
    where = {int(k): j for j, k in enumerate(idx)}

    def update(k: int) -> None:
        image.set_data(frames[where[k]])

    return update


def _arms_layer(ax, run: RobotResult, steps: _Steps, idx: np.ndarray, spatial: bool, why: str):
    """Stick figures (links, joints, fingers) and each hand's path so far."""
    draw_stage(ax, run)
    z = run.plan.pair.task.height
    sides = list(run.tracks)
    P = {  # joint positions at the frame steps: (frames, joints + 1, 3)
        s: np.array(
            [np.asarray(run.plan.pair.arms[s].frames(steps.q(s, int(k))))[:, :3, 3] for k in idx]
        )
        for s in sides
    }
    where = {int(k): j for j, k in enumerate(idx)}
    dims = 3 if spatial else 2
    plot = ax.plot
    links, fingers, trails = {}, {}, {}
    for s in sides:
        a = run.agent_index(s)
        colour = AGENT_COLOURS[a % len(AGENT_COLOURS)]
        ideal = run.ref.pose[:, a]
        ideal_xyz = [ideal[:, 0], ideal[:, 1]] + ([np.full(len(ideal), z)] if spatial else [])
        plot(*ideal_xyz, "--", color="k", lw=0.8, label="ideal agent path" if a == 0 else None)
        empty: list[list[float]] = [[]] * dims
        trails[s] = dynamic(plot(*empty, color=colour, lw=1.6, label=f"{s} hand")[0])
        links[s] = dynamic(plot(*empty, "-o", color="0.25", lw=2.5, ms=3)[0])
        n_tips = len(fingers_world(run, s, 0)) if "finger_offset" in run.traj.data else 0  # type: ignore[arg-type]
        fingers[s] = [dynamic(plot(*empty, color="0.45", lw=1.2)[0]) for _ in range(n_tips)]
    for ob in objects_of(run):
        th = np.linspace(0, 2 * np.pi, 80)
        if is_circle(ob):
            cx, cy = ob.center[0] + ob.radius * np.cos(th), ob.center[1] + ob.radius * np.sin(th)
        else:  # other shapes: their outline
            cx, cy = ob.outline(80).T
        if spatial:
            plot(cx, cy, np.full_like(cx, z), color="tab:blue")
        else:
            ax.fill(cx, cy, color="tab:blue", alpha=0.25)
    if not spatial:
        pts = np.concatenate(
            [P[s].reshape(-1, 3)[:, :2] for s in sides] + [run.ref.pose[:, :, :2].reshape(-1, 2)]
        )
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        pad = 0.06 * (hi - lo).max()
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.tick_params(labelsize=6)
    if spatial:
        ax.set_zlabel("")
        ax.legend(loc="upper left", fontsize=6, ncol=2, framealpha=0.6)
    else:
        ax.legend(loc="upper center", fontsize=6, ncol=2)
    ax.set_title(why or f"{run.plan.pair.name} arms", fontsize=8)
    hand = {s: tr.T[:, :3, 3] for s, tr in run.tracks.items()}  # every control step

    def set_line(line, xyz: np.ndarray) -> None:  # xyz (n, 3)
        if spatial:
            line.set_data_3d(xyz[:, 0], xyz[:, 1], xyz[:, 2])
        else:
            line.set_data(xyz[:, 0], xyz[:, 1])

    def update(k: int) -> None:
        j = where[k]
        for s in sides:
            set_line(links[s], P[s][j])
            set_line(trails[s], hand[s][: steps.ref_step(k) + 1])
            if fingers[s]:
                tips = fingers_world(run, s, steps.ref_step(k))
                # fingers[s] is empty without finger_offset, so tips is an array here
                for line, tip in zip(fingers[s], tips, strict=True):  # type: ignore[arg-type]
                    set_line(line, np.stack([P[s][j, -1], tip]))

    return update


def animate_with_progress(run: RobotResult, path: Path, quiet: bool = False) -> Animation:
    """:func:`animate_robot` with a rich progress bar on stderr (none when ``quiet``)."""
    if quiet:
        return animate_robot(run, path)
    from dualarm.console import progress_bar

    with progress_bar("m/n") as bar:
        task = bar.add_task("animate", total=None)
        return animate_robot(
            run, path, progress=lambda n, total: bar.update(task, completed=n, total=total)
        )
