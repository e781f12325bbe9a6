"""Finger figures in the thesis's style (Section 5.3).

2D: allowed regions drawn with blue lines, the hand as a blue arrow, fingers as coloured
circles along their paths, starts as blue circles, goals as blue crosses. 3D: the cone segment
as a blue grid, the finger path in red, its goal a blue cross. Beside it: the constraint
margins over time.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from dualarm.fingers.model import FingerScenario
from dualarm.viz.common import finger_outline
from dualarm.viz.plot import finish_figure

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


def draw_headings(ax, points: np.ndarray, theta: np.ndarray, length: float, colour: str) -> None:
    """Unicycle fingertips' headings: an arrow of ``length`` from each point (world axes)."""
    ax.quiver(
        points[:, 0],
        points[:, 1],
        length * np.cos(theta),
        length * np.sin(theta),
        color=colour,
        angles="xy",
        scale_units="xy",
        scale=1,
        width=0.004,
        zorder=3,
    )


def _scenario(traj) -> FingerScenario:
    return FingerScenario.model_validate(tomllib.loads(traj.data.attrs["scenario_toml"]))


def sector_2d(ax, q0, theta0, f, colour: str = "blue", label: str | None = None, **style):
    """Finger ``f``'s allowed region (5.1) about the hand at ``q0``, heading ``theta0``: the
    arcs at d_min and d_max and the span's edges (bent, for a two-link finger), as one closed
    outline (:func:`~dualarm.viz.common.finger_outline`)."""
    xs, ys = finger_outline(q0, theta0, f, 60)
    style = {"lw": 1, "ls": "-", **style}
    ax.plot(xs, ys, color=colour, label=label, **style)


def cone_3d(ax, q0, R0, f):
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


def draw_finger_obstacles(ax, sc: FingerScenario, q0: np.ndarray, R0: np.ndarray) -> None:
    """The scenario's obstacle shapes (hand frame) in world axes: filled outlines in 2D; in 3D
    the outline in the hand's plane and, for shapes with a core segment, that segment."""
    for k, o in enumerate(sc.obstacles):
        label = "obstacle" if k == 0 else None
        if sc.hand.dim == 2:
            w = q0 + o.outline() @ R0.T
            ax.fill(w[:, 0], w[:, 1], fc="0.86", ec="blue", lw=1.2, label=label, zorder=1)
            continue
        flat = o.outline()
        w = q0 + np.column_stack([flat, np.zeros(len(flat))]) @ R0.T
        ax.plot(w[:, 0], w[:, 1], w[:, 2], "-", color="blue", lw=0.8, label=label)
        ends = [np.asarray(getattr(o, e), float) for e in ("a", "b") if hasattr(o, e)]
        if ends:
            seg = q0 + np.stack(ends) @ R0.T
            ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], "-", color="blue", lw=3, alpha=0.5)


def plot_fingers(traj, path: str | Path | None = None, title: str | None = None):
    sc = _scenario(traj)
    d = traj.data
    dim = sc.hand.dim
    q0 = np.asarray(sc.hand.position, float)
    R0 = sc.hand.rotation()
    fig = plt.figure(figsize=(12, 5.2))
    grid = fig.add_gridspec(3, 2, width_ratios=[1.4, 1])
    ax: Any = fig.add_subplot(grid[:, 0], projection="3d" if dim == 3 else None)  # or 3D (untyped)
    for i, f in enumerate(sc.fingers):
        colour = COLOURS[i % len(COLOURS)] if dim == 2 else "red"
        p = d.position.sel(finger=f.name).values
        goal_w = q0 + R0 @ np.asarray(f.goal)
        first = i == 0
        if dim == 2:
            sector_2d(
                ax, q0, sc.hand.heading, f, colour=colour, label=f"{f.name}'s allowed region",
                ls="--", alpha=0.7,
            )  # fmt: skip
            ax.plot(p[:, 0], p[:, 1], "-", color=colour, lw=1)
            idx = np.linspace(0, len(p) - 1, 8).astype(int)
            ax.plot(p[idx, 0], p[idx, 1], "o", color=colour, ms=4, label=f"{f.name}'s path")
            if "heading" in d:  # a unicycle fingertip: its heading at the same instants
                theta = sc.hand.heading + d.heading.sel(finger=f.name).values[idx]
                draw_headings(ax, p[idx], theta, 0.12 * f.region[1], colour)
            ax.plot(
                p[0, 0], p[0, 1], "o", mfc="none", mec="blue", ms=9, zorder=4,
                label="start" if first else None,
            )  # fmt: skip
            ax.plot(
                goal_w[0], goal_w[1], "x", color="blue", ms=9, mew=2, zorder=5,
                label="goal" if first else None,
            )  # fmt: skip
        else:
            cone_3d(ax, q0, R0, f)
            ax.plot(p[:, 0], p[:, 1], p[:, 2], "-", color="red", lw=1.5, label=f.name)
            ax.scatter(*p[0], color="blue", s=25)
            ax.scatter(*goal_w, color="blue", marker="x", s=60)
    draw_finger_obstacles(ax, sc, q0, R0)
    if dim == 2:
        scale = max(f.region[1] for f in sc.fingers)
        draw_hand_arrow(ax, q0, sc.hand.heading, 0.6 * scale)
        ax.plot([], [], color="blue", lw=2, label="hand (heading)")
        ax.set_aspect("equal")
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0), framealpha=0.9)
    else:
        ax.set_box_aspect((1, 1, 1))
        ax.set_zlabel("z (m)")
        ax.scatter([], [], color="blue", s=25, label="start")
        ax.scatter([], [], color="blue", marker="x", s=60, label="goal")
        ax.legend(fontsize=8, loc="upper left")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    s = traj.summary()
    law = "unicycles on (5.3)'s field" if "heading" in d else "gradient law (5.3)"
    ax.set_title(
        title or f"{s['scenario']}: {law}, {s['reason']} at t = {s['t_final']:.3g} s",
        fontsize=10,
    )
    t = d.time.values
    labels = {
        "max_distance": "d_max − ρ (m)",
        "min_distance": "ρ − d_min (m)",
        "angle": "angle margin (rad)",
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
    axm.set_xlabel("t (s)")
    return finish_figure(fig, path)
