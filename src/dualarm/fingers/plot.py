"""Finger figures in the thesis's style (Section 5.3).

2D: allowed regions drawn with blue lines, the hand as a blue arrow, fingers as coloured
circles along their paths, starts as blue circles, goals as blue crosses. 3D: the cone segment
as a blue grid, the finger path in red, its goal a blue cross. Beside it: the constraint
margins over time.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from dualarm.fingers.model import FingerScenario  # noqa: E402
from dualarm.plot import finish_figure  # noqa: E402

COLOURS = ["red", "green", "darkorange", "purple", "brown", "magenta"]


def draw_hand_arrow(ax, position, heading: float, length: float) -> None:
    """The hand as a blue arrow along its heading (the thesis's Figures 8–10)."""
    ax.quiver(
        position[0],
        position[1],
        length * np.cos(heading),
        length * np.sin(heading),
        color="blue",
        angles="xy",
        scale_units="xy",
        scale=1,
        width=0.006,
    )


def _scenario(traj) -> FingerScenario:
    return FingerScenario.model_validate(tomllib.loads(traj.data.attrs["scenario_toml"]))


def _sector_2d(ax, q0, theta0, f):
    lo, hi = (
        (f.center, f.center + f.span) if f.one_sided else (f.center - f.span, f.center + f.span)
    )
    angles = theta0 + np.linspace(lo, hi, 60)
    for rad in (f.d_min, f.d_max):
        ax.plot(q0[0] + rad * np.cos(angles), q0[1] + rad * np.sin(angles), "b-", lw=1)
    for a in (angles[0], angles[-1]):
        ax.plot(
            q0[0] + np.array([f.d_min, f.d_max]) * np.cos(a),
            q0[1] + np.array([f.d_min, f.d_max]) * np.sin(a),
            "b-",
            lw=1,
        )


def _cone_3d(ax, q0, R0, f):
    a = np.asarray(f.axis) / np.linalg.norm(f.axis)
    u = np.cross(a, [1.0, 0, 0] if abs(a[0]) < 0.9 else [0, 1.0, 0])
    u /= np.linalg.norm(u)
    v = np.cross(a, u)
    az = np.linspace(0, 2 * np.pi, 25)
    for rad in (f.d_min, f.d_max):  # spherical caps' rims and meridians
        for psi in np.linspace(0, f.span, 4)[1:]:
            pts = rad * (
                np.cos(psi) * a[:, None]
                + np.sin(psi) * (np.outer(u, np.cos(az)) + np.outer(v, np.sin(az)))
            )
            w = q0[:, None] + R0 @ pts
            ax.plot(w[0], w[1], w[2], "b-", lw=0.6)
    for phi in az[::3]:
        d = np.cos(f.span) * a + np.sin(f.span) * (np.cos(phi) * u + np.sin(phi) * v)
        seg = q0[:, None] + R0 @ np.outer(d, [f.d_min, f.d_max])
        ax.plot(seg[0], seg[1], seg[2], "b-", lw=0.6)


def plot_fingers(traj, path: str | Path | None = None, title: str | None = None):
    sc = _scenario(traj)
    d = traj.data
    dim = sc.hand.dim
    q0 = np.asarray(sc.hand.position, float)
    R0 = sc.hand.rotation()
    fig = plt.figure(figsize=(12, 5.2))
    grid = fig.add_gridspec(3, 2, width_ratios=[1.4, 1])
    ax = fig.add_subplot(grid[:, 0], projection="3d" if dim == 3 else None)
    for i, f in enumerate(sc.fingers):
        colour = COLOURS[i % len(COLOURS)] if dim == 2 else "red"
        p = d.position.sel(finger=f.name).values
        goal_w = q0 + R0 @ np.asarray(f.goal)
        if dim == 2:
            _sector_2d(ax, q0, sc.hand.heading, f)
            ax.plot(p[:, 0], p[:, 1], "-", color=colour, lw=1)
            idx = np.linspace(0, len(p) - 1, 8).astype(int)
            ax.plot(p[idx, 0], p[idx, 1], "o", color=colour, ms=4, label=f.name)
            ax.plot(p[0, 0], p[0, 1], "o", mfc="none", mec="blue", ms=8)
            ax.plot(goal_w[0], goal_w[1], "x", color="blue", ms=8, mew=2)
        else:
            _cone_3d(ax, q0, R0, f)
            ax.plot(p[:, 0], p[:, 1], p[:, 2], "-", color="red", lw=1.5, label=f.name)
            ax.scatter(*p[0], color="blue", s=25)
            ax.scatter(*goal_w, color="blue", marker="x", s=60)
    if dim == 2:
        scale = max(f.d_max for f in sc.fingers)
        draw_hand_arrow(ax, q0, sc.hand.heading, 0.6 * scale)
        ax.set_aspect("equal")
    else:
        ax.set_box_aspect((1, 1, 1))
        ax.set_zlabel("z")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.legend(fontsize=8, loc="upper left")
    s = traj.summary()
    ax.set_title(
        title or f"{s['scenario']}: {s['reason']} at t = {s['t_final']:.3g} s", fontsize=10
    )
    t = d.time.values
    labels = {
        "max_distance": "d_max − ρ",
        "min_distance": "ρ − d_min",
        "angle": "angle margin [rad]",
    }
    for row, c in enumerate(("max_distance", "min_distance", "angle")):
        axm = fig.add_subplot(grid[row, 1])
        for i, f in enumerate(sc.fingers):
            axm.plot(
                t,
                d.margin.sel(finger=f.name, constraint=c).values,
                color=COLOURS[i % len(COLOURS)],
                lw=1,
            )
        axm.axhline(0, color="grey", lw=0.8)
        axm.set_ylabel(labels[c], fontsize=8)
        axm.grid(alpha=0.3)
    axm.set_xlabel("t [s]")
    return finish_figure(fig, path)
