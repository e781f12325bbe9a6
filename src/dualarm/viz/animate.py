"""A run as an animation (GIF through Pillow, MP4 through the pip-installed ffmpeg of
``imageio-ffmpeg``), drawn in the thesis's colours (Sections 4.3 and 5.3).

End effectors: obstacles as blue circles, each agent a coloured trail with a heading arrow, its
goal a blue cross (a follower's goal moves with its leader). Fingers: allowed regions in blue, a
trail and a dot per fingertip, the hand as a blue arrow; in 3D the cone segment as a blue grid
seen from a slowly turning camera. Grasp: the whole scene and a zoom on the object, the
fingers' sectors moving with their hands. Under the scene V(t) (or the finger margins) with a
cursor; a clock in the corner.
"""

from __future__ import annotations

import base64
import contextlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from dualarm.errors import ScenarioError
from dualarm.extras import require
from dualarm.outputs import atomic_file
from dualarm.viz.common import (
    FINGER_COLOURS,
    agent_colour,
    check_output,
    drawing_of,
    finger_outline,
    frame_indices,
    grasp_finger_colour,
    leaders,
    motion_progress,
    obstacle_tables,
    obstacles,
    scenario_of,
    sector_bounds,
)
from dualarm.viz.frames import Updater, dynamic, dynamic_artists, time_strip
from dualarm.viz.obstacle_outlines import shape_outlines
from dualarm.viz.plot_fingers import draw_finger_obstacles, draw_hand_arrow

SUFFIXES = (".gif", ".mp4")


class Animation:
    """A written animation; shows itself inline in Jupyter (``_repr_html_``)."""

    def __init__(self, path: Path, frames: int, size: tuple[int, int], fps: float):
        self.path, self.frames, self.size, self.fps = path, frames, size, fps

    def _repr_html_(self) -> str:
        data = base64.b64encode(self.path.read_bytes()).decode()
        if self.path.suffix.lower() == ".mp4":
            return f'<video controls loop autoplay muted src="data:video/mp4;base64,{data}">'
        return f'<img src="data:image/gif;base64,{data}">'

    def __repr__(self) -> str:
        w, h = self.size
        return f"<Animation {self.path} {self.frames} frames {w}×{h} px at {self.fps:g} fps>"


def animate(
    traj,
    path: str | Path,
    *,
    fps: float = 20.0,
    max_frames: int = 120,
    size: int = 800,
    dpi: int = 100,
    progress: Callable[[int, int], None] | None = None,
) -> Animation:
    """Write ``traj`` as ``path`` (``.gif`` or ``.mp4``), at most ``max_frames`` frames spaced
    70 % by motion and 30 % by time (:func:`motion_progress`), ``size`` pixels wide.
    ``progress(done, total)`` is called per frame."""
    path = Path(path)
    check_settings(path, fps, size, dpi, max_frames=max_frames)
    times = traj.data.time.values
    idx = frame_indices(times, max_frames, motion_progress(traj))
    fig, update = build_scene(traj, size=size, dpi=dpi)
    return write_frames(fig, update, idx, path, fps, progress)


def write_frames(
    fig,
    update: Updater,
    indices,
    path: Path,
    fps: float,
    progress: Callable[[int, int], None] | None = None,
) -> Animation:
    """Render ``fig`` after ``update(i)`` for each ``i`` in ``indices`` into ``path`` (.gif or
    .mp4), blitting the animated artists over a background drawn once; closes ``fig``."""
    writer = _writer(path, fps)
    shape = None
    try:
        dynamic = dynamic_artists(fig)
        fig.canvas.draw()  # everything that does not move, once
        background = fig.canvas.copy_from_bbox(fig.bbox) if dynamic else None
        for n, i in enumerate(indices):
            update(int(i))
            if background is None:
                fig.canvas.draw()
            else:
                fig.canvas.restore_region(background)
                for artist in dynamic:
                    fig.draw_artist(artist)
            rgb = np.asarray(fig.canvas.buffer_rgba())[..., :3]
            rgb = rgb[: rgb.shape[0] // 2 * 2, : rgb.shape[1] // 2 * 2]  # even, for yuv420p
            shape = rgb.shape
            writer.add(rgb)
            if progress is not None:
                progress(n + 1, len(indices))
    finally:
        plt.close(fig)
    writer.close()
    return Animation(path, len(indices), (shape[1], shape[0]), fps)  # type: ignore[index]  # ≥ 1 frame


MAX_FRAMES = 5000  # a GIF of more frames is minutes of rendering and hundreds of MB


def check_settings(
    path: Path, fps: float, size: int, dpi: int, option: str = "--out", max_frames: int = 120
) -> None:
    """Reject an unusable file name or frame settings before any rendering (and, from the
    command line, before any simulation)."""
    check_output(path, SUFFIXES, option)
    if not 2 <= max_frames <= MAX_FRAMES:
        raise ScenarioError("--max-frames", f"must be between 2 and {MAX_FRAMES}")
    if path.suffix.lower() == ".mp4":
        require("imageio_ffmpeg", option)
    if not 0 < fps <= 60:
        raise ScenarioError("--fps", "must be in (0, 60]")
    if not 160 <= size <= 1920:
        raise ScenarioError("--size", "must be between 160 and 1920 pixels")
    if not 30 <= dpi <= 300:
        raise ScenarioError("--dpi", "must be between 30 and 300")


# ------------------------------------------------------------------------------- writers
class _GifWriter:
    frames: list[Any]  # PIL images

    def __init__(self, path: Path, fps: float):
        self.path, self.fps, self.frames = path, fps, []

    def add(self, rgb: np.ndarray) -> None:
        from PIL import Image

        self.frames.append(
            Image.fromarray(rgb).quantize(colors=128, method=Image.Quantize.FASTOCTREE)
        )

    def close(self) -> None:
        with atomic_file(self.path) as tmp:
            self.frames[0].save(
                tmp,
                save_all=True,
                append_images=self.frames[1:],
                duration=round(1000 / self.fps),
                loop=0,
                optimize=True,
            )


class _Mp4Writer:
    gen: Any  # imageio_ffmpeg's frame writer (untyped), None until the first frame

    def __init__(self, path: Path, fps: float):
        require("imageio_ffmpeg", "--out")
        import imageio_ffmpeg

        self.path, self.fps, self.gen, self.ffmpeg = path, fps, None, imageio_ffmpeg
        self.enter = contextlib.ExitStack()  # the temporary file, renamed on close

    def add(self, rgb: np.ndarray) -> None:
        if self.gen is None:
            self.tmp = self.enter.enter_context(atomic_file(self.path))
            self.gen = self.ffmpeg.write_frames(
                str(self.tmp),
                (rgb.shape[1], rgb.shape[0]),
                fps=self.fps,
                codec="libx264",
                pix_fmt_out="yuv420p",
                macro_block_size=2,
                quality=7,
            )
            self.gen.send(None)
        self.gen.send(np.ascontiguousarray(rgb))

    def close(self) -> None:
        if self.gen is not None:
            self.gen.close()
            self.enter.close()


def _writer(path: Path, fps: float):
    return _Mp4Writer(path, fps) if path.suffix.lower() == ".mp4" else _GifWriter(path, fps)


# ------------------------------------------------------------------------------- scenes


def build_scene(traj, size: int = 800, dpi: int = 100):
    """The figure and ``update(record_index)`` that moves it to that record (the run's
    drawing, :class:`~dualarm.viz.drawings.Drawing`, chooses the scene)."""
    return drawing_of(traj).animation_scene(traj, size, dpi)


def arm_scene(traj, size: int, dpi: int, wide: bool):
    """End effectors in the plane with the time strip; ``wide``: a grasp, with the object
    closer beside."""
    aspect = 0.5 if wide else 0.78
    fig = plt.figure(figsize=(size / dpi, size * aspect / dpi), dpi=dpi)
    grid = fig.add_gridspec(2, 2 if wide else 1, height_ratios=[4, 1], width_ratios=None)
    ax = fig.add_subplot(grid[0, 0])
    updates = [arm_layer(traj, ax)]
    if wide:
        zoom = fig.add_subplot(grid[0, 1])
        updates.append(arm_layer(traj, zoom, arrows=False))
        updates += [grasp_layer(traj, ax, dots=False), grasp_layer(traj, zoom, dots=True)]
        r = float(traj.data.attrs["object_radius"])
        ox, oy = float(traj.data.attrs["object_x"]), float(traj.data.attrs["object_y"])
        zoom.set_xlim(ox - 1.9 * r, ox + 1.9 * r)
        zoom.set_ylim(oy - 1.1 * r, oy + 1.1 * r)
        zoom.set_title("the object, closer", fontsize=8)
    strip = fig.add_subplot(grid[1, :])
    updates.append(time_strip(traj, strip))
    fig.tight_layout(pad=0.6)
    return fig, lambda i: [u(i) for u in updates]


def _limits(ax, xs: np.ndarray, ys: np.ndarray, pad: float = 0.08) -> float:
    x0, x1, y0, y1 = np.nanmin(xs), np.nanmax(xs), np.nanmin(ys), np.nanmax(ys)
    span = max(x1 - x0, y1 - y0, 1e-3)
    ax.set_xlim(x0 - pad * span, x1 + pad * span)
    ax.set_ylim(y0 - pad * span, y1 + pad * span)
    ax.set_aspect("equal", adjustable="box")
    return span


def arm_layer(traj, ax, arrows: bool = True) -> Updater:
    d = traj.data
    x, y, th = d.x.values, d.y.values, d.theta.values  # (T, N)
    gx, gy = d.goal_x.values, d.goal_y.values
    obs = obstacles(traj)
    xs = np.concatenate([x.ravel(), gx.ravel()] + [[cx - r, cx + r] for cx, _, r, _ in obs])
    ys = np.concatenate([y.ravel(), gy.ravel()] + [[cy - r, cy + r] for _, cy, r, _ in obs])
    shapes = shape_outlines(obstacle_tables(traj))
    xs = np.concatenate([xs, *(o[0] for o in shapes)])
    ys = np.concatenate([ys, *(o[1] for o in shapes)])
    span = _limits(ax, xs, ys)
    for cx, cy, r, _ in obs:
        ax.add_patch(plt.Circle((cx, cy), r, fill=False, color="blue", lw=1.5))
    for sx, sy, _ in shapes:
        ax.plot(sx, sy, "-", color="blue", lw=1.5)
    lead = leaders(traj)
    trails, dots, goals = [], [], []
    for j, name in enumerate(traj.agents):
        c = agent_colour(j)
        role = "" if name in ("leader", "follower") else (" (leader)" if name in lead else "")
        ax.plot(x[:, j], y[:, j], "-", color=c, lw=0.8, alpha=0.15)
        trails.append(dynamic(ax.plot([], [], "-", color=c, lw=1.6)[0]))
        label = f"Agent {j + 1} − {name}{role}"
        dots.append(dynamic(ax.plot([], [], "o", color=c, ms=4, label=label)[0]))
        goals.append(dynamic(ax.plot([], [], "x", color="blue", ms=7, mew=2)[0]))
    length = 0.07 * span
    quiv = None
    if arrows:
        quiv = dynamic(
            ax.quiver(
                x[0],
                y[0],
                np.cos(th[0]),
                np.sin(th[0]),
                color=[agent_colour(j) for j in range(x.shape[1])],
                angles="xy",
                scale_units="xy",
                scale=1 / length,
                width=0.006,
                zorder=5,
            )
        )
        ax.legend(loc="upper center", fontsize=7, ncol=min(4, x.shape[1]))
    ax.tick_params(labelsize=7)
    ax.set_xlabel("x (m)", fontsize=7, labelpad=1)
    ax.set_ylabel("y (m)", fontsize=7, labelpad=1)

    def update(i: int) -> None:
        for j in range(x.shape[1]):
            trails[j].set_data(x[: i + 1, j], y[: i + 1, j])
            dots[j].set_data([x[i, j]], [y[i, j]])
            goals[j].set_data([gx[i, j]], [gy[i, j]])
        if quiv is not None:
            quiv.set_offsets(np.stack([x[i], y[i]], axis=1))
            quiv.set_UVC(np.cos(th[i]), np.sin(th[i]))

    return update


def grasp_layer(traj, ax, dots: bool) -> Updater:
    """Each hand's finger sectors (moving with the hand), fingertip trails and positions."""
    d = traj.data
    sc = scenario_of(traj)
    outlines, trails, tips, links = [], [], [], []
    for h, hand in enumerate(sc.hands):
        pose = d.sel(agent=hand.agent)
        hx, hy, hth = pose.x.values, pose.y.values, pose.theta.values
        for j, f in enumerate(hand.fingers):
            c = grasp_finger_colour(h, j)
            lo, hi = sector_bounds(f)
            p = d.finger_position.sel(finger=f"{hand.agent}.{f.name}").values
            outlines.append((dynamic(ax.plot([], [], "b-", lw=0.7)[0]), hx, hy, hth, f))
            trails.append((dynamic(ax.plot([], [], "-", color=c, lw=0.8, alpha=0.7)[0]), p))
            tips.append((dynamic(ax.plot([], [], "o", color=c, ms=5 if dots else 2.5)[0]), p))
            links.append((dynamic(ax.plot([], [], "-", color=c, lw=0.8)[0]), p, hx, hy))

    def update(i: int) -> None:
        for line, hx, hy, hth, f in outlines:
            line.set_data(*finger_outline((hx[i], hy[i]), hth[i], f))
        for line, p in trails:
            line.set_data(p[: i + 1, 0], p[: i + 1, 1])
        for line, p in tips:
            line.set_data([p[i, 0]], [p[i, 1]])
        for line, p, hx, hy in links:
            line.set_data([hx[i], p[i, 0]], [hy[i], p[i, 1]])

    return update


def finger_scene(traj, size: int, dpi: int):
    from dualarm.viz.plot_fingers import cone_3d, sector_2d

    sc = scenario_of(traj)
    d = traj.data
    dim = sc.hand.dim
    q0 = np.asarray(sc.hand.position, float)
    R0 = sc.hand.rotation()
    fig = plt.figure(figsize=(size / dpi, size * 0.78 / dpi), dpi=dpi)
    grid = fig.add_gridspec(2, 1, height_ratios=[4, 1])
    ax: Any = fig.add_subplot(grid[0], projection="3d" if dim == 3 else None)  # or 3D (untyped)
    pos = d.position.values  # (T, F, dim)
    trails, tips, links = [], [], []
    for j, f in enumerate(sc.fingers):
        c = FINGER_COLOURS[j % len(FINGER_COLOURS)] if dim == 2 else "red"
        goal = q0 + R0 @ np.asarray(f.goal, float)
        if dim == 2:
            sector_2d(ax, q0, sc.hand.heading, f)
            ax.plot(*pos[0, j], "o", mfc="none", mec="blue", ms=8)
            ax.plot(*goal, "x", color="blue", ms=8, mew=2)
            trails.append(dynamic(ax.plot([], [], "-", color=c, lw=1.2)[0]))
            tips.append(dynamic(ax.plot([], [], "o", color=c, ms=6, label=f.name)[0]))
            links.append(dynamic(ax.plot([], [], "-", color=c, lw=0.6, alpha=0.6)[0]))
        else:
            cone_3d(ax, q0, R0, f)
            ax.scatter(*pos[0, j], color="blue", s=25)
            ax.scatter(*goal, color="blue", marker="x", s=60)
            trails.append(ax.plot([], [], [], "-", color=c, lw=1.8)[0])
            tips.append(ax.plot([], [], [], "o", color=c, ms=6, label=f.name)[0])
    draw_finger_obstacles(ax, sc, q0, R0)
    if dim == 2:
        scale = max(f.d_max for f in sc.fingers)
        draw_hand_arrow(ax, q0, sc.hand.heading, 0.6 * scale)
        ax.set_aspect("equal")
    else:
        ax.set_box_aspect((1, 1, 1))
        ax.tick_params(labelsize=6)
    ax.legend(fontsize=7, loc="upper right")
    ax.set_title(f"{d.attrs['scenario']}: fingers under (5.3)", fontsize=9)
    strip = fig.add_subplot(grid[1])
    cursor = time_strip(traj, strip, blit=dim == 2)
    fig.tight_layout(pad=0.6)
    t = d.time.values
    azim0 = ax.azim if dim == 3 else 0.0

    def update(i: int) -> None:
        for j in range(pos.shape[1]):
            p = pos[: i + 1, j]
            if dim == 2:
                trails[j].set_data(p[:, 0], p[:, 1])
                tips[j].set_data([p[-1, 0]], [p[-1, 1]])
                links[j].set_data([q0[0], p[-1, 0]], [q0[1], p[-1, 1]])
            else:
                trails[j].set_data_3d(p[:, 0], p[:, 1], p[:, 2])
                tips[j].set_data_3d([p[-1, 0]], [p[-1, 1]], [p[-1, 2]])
        if dim == 3:  # a slow turn shows the cone's depth
            ax.view_init(elev=25, azim=azim0 + 40 * (t[i] - t[0]) / max(t[-1] - t[0], 1e-9))
        cursor(i)

    return fig, update
