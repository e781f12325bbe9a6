"""Figures in the thesis's style (Section 4.3).

Leader red arrows, follower(s) green (further agents other colours), start and final poses
blue arrows, obstacles blue circles, equal axes, legend; beside it V(t) and the distances to
the goals.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib.pyplot as plt
import numpy as np

from dualarm.laws.registry import law_named, law_names
from dualarm.outputs import atomic_file
from dualarm.viz.obstacle_outlines import circle_tuples, shape_outlines

if TYPE_CHECKING:
    from dualarm.end_effectors.trajectory import Trajectory

AGENT_COLOURS = ["red", "green", "darkorange", "purple", "brown", "magenta", "olive", "teal"]
MAX_NAMED = 8  # beyond this many agents (a swarm) the legends name no agent individually


def law_title(law: str) -> str:
    """The law's name in words, as a title says it ("second law (4.4)")."""
    return law_named(law).title if law in law_names() else law


def error_curve(err: np.ndarray, floor: float = 1e-9) -> tuple[np.ndarray, bool]:
    """An error for a log axis: samples at exactly 0 (a follower whose formation holds at
    t = 0) are left out instead of drawn as a spike down to the axis floor. Also says whether
    the error started at 0."""
    started_met = bool(err.size and err[0] <= floor)
    return np.where(err > floor, err, np.nan), started_met


def _arrow_indices(path: np.ndarray, count: int) -> np.ndarray:
    """Indices spread evenly along the path's arc length (the thesis's arrows)."""
    seg = np.hypot(np.diff(path[:, 0]), np.diff(path[:, 1]))
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    if arc[-1] <= 0:
        return np.array([0])
    return np.unique(np.searchsorted(arc, np.linspace(0, arc[-1], count)[1:-1]))


def finish_figure(fig, path: str | Path | None):
    """Lay out ``fig``; if ``path`` is given, write it there (creating folders) and close it."""
    fig.tight_layout()
    if path is not None:
        with atomic_file(path) as tmp:  # a failed write leaves no half figure
            fig.savefig(tmp, dpi=110)
        plt.close(fig)
    else:  # returned to the caller: in Jupyter, show it inline
        from dualarm.viz.notebook import register_figure_display

        register_figure_display()
    return fig


def plot_paths(traj: Trajectory, ax, arrows: int = 14):
    d = traj.data
    span = max(float(np.ptp(d.x.values)), float(np.ptp(d.y.values)), 1e-3)
    length = 0.06 * span
    raw = _scenario_table(traj)
    scenario_obstacles = circle_tuples(raw.get("obstacles", []))
    leaders = {a["name"] for a in raw["agents"] if "goal" in a}
    for k, (cx, cy, r, _name) in enumerate(scenario_obstacles):
        label = "obstacle" if k == 0 else None
        ax.add_patch(plt.Circle((cx, cy), r, fill=False, color="blue", lw=1.5, label=label))
    for k, (xs, ys, _name) in enumerate(shape_outlines(raw.get("obstacles", []))):
        label = "obstacle" if k == 0 and not scenario_obstacles else None
        ax.plot(xs, ys, "-", color="blue", lw=1.5, label=label)
    for i, name in enumerate(traj.agents):
        colour = AGENT_COLOURS[i % len(AGENT_COLOURS)]
        a = d.sel(agent=name)
        x, y, th = a.x.values, a.y.values, a.theta.values
        role = "leader" if name in leaders else "follower"
        ax.plot(x, y, "-", color=colour, lw=1, alpha=0.6)
        idx = _arrow_indices(np.stack([x, y], 1), arrows) if arrows else np.array([], int)
        ax.quiver(
            x[idx],
            y[idx],
            length * np.cos(th[idx]),
            length * np.sin(th[idx]),
            color=colour,
            angles="xy",
            scale_units="xy",
            scale=1,
            width=0.004,
            label=_agent_label(i, name, role, len(traj.agents)),
        )
        for j, label in ((0, "start pose"), (-1, "final pose")):
            ax.quiver(
                x[j],
                y[j],
                length * np.cos(th[j]),
                length * np.sin(th[j]),
                color="blue" if j == 0 else "navy",
                alpha=1.0 if j == 0 else 0.55,
                angles="xy",
                scale_units="xy",
                scale=1,
                width=0.006,
                zorder=3,
                label=label if i == 0 else None,
            )
        # the goal on top of everything, so the final arrow does not hide it
        ax.plot(
            a.goal_x.values[-1],
            a.goal_y.values[-1],
            "x",
            color="black",
            ms=8,
            mew=1.8,
            zorder=6,
            label="goal" if i == 0 else None,
        )
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    agents_first_legend(ax, loc="clear", fontsize=8, framealpha=0.85)
    ax.grid(alpha=0.2)


def agents_first_legend(ax, **kwargs) -> None:
    """``ax``'s legend with the agents first, then the markers (start, goal, obstacle);
    ``loc="clear"``: inside the axes where it covers nothing drawn, else below them."""
    handles, labels = ax.get_legend_handles_labels()
    agent = [lab.startswith("Agent") or "agents" in lab for lab in labels]
    order = sorted(range(len(labels)), key=lambda k: not agent[k])
    handles, labels = [handles[k] for k in order], [labels[k] for k in order]
    if kwargs.get("loc") == "clear":
        kwargs.pop("loc")
        legend_clear_of_data(ax, handles, labels, **kwargs)
    else:
        ax.legend(handles, labels, **kwargs)


LEGEND_CORNERS = ("upper right", "upper left", "lower left", "lower right", "center right",
                  "center left", "upper center", "lower center")  # fmt: skip


def drawn_points(ax) -> np.ndarray:
    """Every point drawn in ``ax``, in axes coordinates: line vertices, arrow and marker
    positions (quivers, scatters) and patch outlines (obstacles). Matplotlib's ``loc="best"``
    sees only lines and patches, so it put ring4's legend over a start arrow."""
    from matplotlib.collections import Collection
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    display: list[np.ndarray] = []
    for artist in ax.get_children():
        if isinstance(artist, Line2D):
            xy = artist.get_xydata()
            display.append(ax.transData.transform(np.asarray(xy, float)))
        elif isinstance(artist, Patch) and artist is not ax.patch:
            path = artist.get_path().interpolated(8)
            display.append(artist.get_transform().transform(path.vertices))
        elif isinstance(artist, Collection):
            offsets = np.asarray(artist.get_offsets(), float)
            if offsets.size:
                display.append(artist.get_offset_transform().transform(offsets))
    if not display:
        return np.zeros((0, 2))
    points = np.concatenate([d.reshape(-1, 2) for d in display])
    points = points[np.isfinite(points).all(axis=1)]
    return ax.transAxes.inverted().transform(points)


def legend_clear_of_data(ax, handles, labels, **kwargs) -> None:
    """The legend at the first corner of :data:`LEGEND_CORNERS` where it covers no drawn point
    (:func:`drawn_points`), else below the axes, outside them."""
    points = drawn_points(ax)
    renderer = ax.figure.canvas.get_renderer()
    for corner in LEGEND_CORNERS:
        legend = ax.legend(handles, labels, loc=corner, **kwargs)
        box = legend.get_window_extent(renderer).transformed(ax.transAxes.inverted())
        pad = 0.01
        inside = (
            (points[:, 0] >= box.x0 - pad) & (points[:, 0] <= box.x1 + pad)
            & (points[:, 1] >= box.y0 - pad) & (points[:, 1] <= box.y1 + pad)
        )  # fmt: skip
        if not inside.any():
            return
        legend.remove()
    kwargs.pop("framealpha", None)
    ax.legend(
        handles, labels, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=3,
        frameon=False, **kwargs,
    )  # fmt: skip


def _agent_label(i: int, name: str, role: str, count: int) -> str | None:
    if count > MAX_NAMED:
        return f"{count} agents, one colour each" if i == 0 else None
    return f"Agent {i + 1} − {name}" + ("" if name == role else f" ({role})")


def _scenario_table(traj: Trajectory) -> dict:
    import tomllib

    return tomllib.loads(traj.data.attrs["scenario_toml"])


def plot_trajectory(traj: Trajectory, path: str | Path | None = None, title: str | None = None):
    """Paths (thesis style) on the left; V(t) and distance to goal on the right."""
    d = traj.data
    fig = plt.figure(figsize=(12, 5.2))
    grid = fig.add_gridspec(2, 2, width_ratios=[1.6, 1])
    ax = fig.add_subplot(grid[:, 0])
    plot_paths(traj, ax)
    s = traj.summary()
    ax.set_title(
        title
        or f"{s['scenario']}: {law_title(s['law'])}, {s['reason']} at t = {s['t_final']:.3g} s",
        fontsize=10,
    )
    t = d.time.values
    axv = fig.add_subplot(grid[0, 1])
    V = d.V.values
    finite = V[np.isfinite(V)]
    if finite.size and np.ptp(finite) <= 1e-9 * np.max(np.abs(finite)):
        # V constant to round-off (a swarm's sum of φ near 1): how many have arrived instead
        _arrivals_panel(axv, traj)
    elif finite.size and finite.min() > 0 and finite.max() / finite.min() < 1.5:
        # V hardly changes (a run that cannot move): a log axis would label every tick ≈ 1
        axv.plot(t, V - V[0], color="black")
        axv.set_ylabel(f"V − V(0),  V(0) = {V[0]:.6g}")
    else:
        axv.semilogy(t, np.maximum(V, 1e-300), color="black")
        axv.set_ylabel("V = Σ φ_i (4.8)")
    if not axv.get_title():
        axv.set_title("Lyapunov function", fontsize=9)
    axv.grid(alpha=0.3)
    axe = fig.add_subplot(grid[1, 1], sharex=axv)
    plot_errors(axe, traj)
    axe.axhline(float(d.attrs["position_tol"]), color="grey", ls="--", lw=0.8, label="tolerance")
    axe.set_xlabel("t (s)")
    axe.legend(fontsize=8)
    axe.grid(alpha=0.3)
    return finish_figure(fig, path)


def _arrivals_panel(ax, traj) -> None:
    """The number of agents within the scenario's tolerances of their goals over time."""
    d = traj.data
    near = traj.position_error().values <= float(d.attrs["position_tol"])
    aligned = traj.heading_error().values <= float(d.attrs["heading_tol"])
    ax.step(d.time.values, np.sum(near & aligned, axis=1), where="post", color="black")
    ax.set_ylim(-0.5, len(traj.agents) + 0.5)
    ax.set_ylabel(f"agents at their goals (of {len(traj.agents)})")
    ax.set_title("arrivals (V = Σφ is constant to round-off here)", fontsize=9)


def plot_errors(ax, traj) -> None:
    """Each agent's distance to its goal on a log axis; an agent whose goal is met at t = 0 (a
    follower in formation from the start) says so in the legend instead of a spike."""
    t = traj.data.time.values
    err = traj.position_error()
    many = len(traj.agents) > MAX_NAMED
    for i, name in enumerate(traj.agents):
        values, met = error_curve(err.sel(agent=name).values)
        label = f"{name} (formation met at t = 0)" if met else name
        if many:
            label = f"{len(traj.agents)} agents" if i == 0 else None
        ax.semilogy(t, values, color=AGENT_COLOURS[i % len(AGENT_COLOURS)], label=label, lw=1)
    ax.set_ylabel("distance to goal ‖q_i − q_di‖ (m)", fontsize=8)


def plot_grasp(traj, path: str | Path | None = None, title: str | None = None):
    """End-effector paths (thesis style) with each hand's fingers: their allowed sectors at the
    final pose (blue lines), fingertip paths and final positions (coloured circles)."""
    import tomllib

    d = traj.data
    fig = plt.figure(figsize=(13, 5.6))
    grid = fig.add_gridspec(2, 2, width_ratios=[1.5, 1])
    ax = fig.add_subplot(grid[:, 0])
    plot_paths(traj, ax)
    grasp = tomllib.loads(d.attrs["grasp_toml"])
    last = d.isel(time=-1)
    for h, hand in enumerate(grasp["hands"]):
        pose = last.sel(agent=hand["agent"])
        x0, y0, th = float(pose.x), float(pose.y), float(pose.theta)
        for j, f in enumerate(hand["fingers"]):
            colour = AGENT_COLOURS[(2 * h + j + 2) % len(AGENT_COLOURS)]
            span, centre = _num(f["span"]), _num(f.get("center", 0.0))
            angles = th + np.linspace(centre - span, centre + span, 40)
            for rad in (_num(f["d_min"]), _num(f["d_max"])):
                ax.plot(x0 + rad * np.cos(angles), y0 + rad * np.sin(angles), "b-", lw=0.6)
            name = f"{hand['agent']}.{f['name']}"
            p = d.finger_position.sel(finger=name).values
            ax.plot(p[:, 0], p[:, 1], "-", color=colour, lw=0.6, alpha=0.5)
            ax.plot([x0, p[-1, 0]], [y0, p[-1, 1]], "-", color=colour, lw=1)
            ax.plot(p[-1, 0], p[-1, 1], "o", color=colour, ms=5)
    s = traj.summary()
    held = "held" if s["grasp"]["held"] else "not held"
    ax.set_title(
        title
        or f"{s['scenario']}: hands {s['reason']} at t = {s['grasp']['hands_t_final']:.3g} s, "
        f"fingers closed by {s['t_final']:.3g} s; object {held}",
        fontsize=10,
    )
    # the legend below the axes: the inset takes the top
    agents_first_legend(
        ax, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=4, fontsize=8, frameon=False
    )
    inset = ax.inset_axes((0.36, 0.52, 0.28, 0.4))
    plot_paths(traj, inset, arrows=0)
    for name in d.finger.values:
        p = d.finger_position.sel(finger=name).values
        inset.plot(p[:, 0], p[:, 1], "-", lw=0.8)
        inset.plot(p[-1, 0], p[-1, 1], "o", ms=4)
    r = float(d.attrs["object_radius"])
    inset.set_xlim(-1.6 * r, 1.6 * r)
    inset.set_ylim(-0.8 * r, 0.8 * r)
    inset.get_legend().remove()  # type: ignore[union-attr]  # plot_paths made one
    inset.set_xlabel("")
    inset.set_ylabel("")
    inset.tick_params(labelsize=6)
    axe = fig.add_subplot(grid[0, 1])
    plot_errors(axe, traj)
    axe.legend(fontsize=7)
    axe.grid(alpha=0.3)
    plot_finger_margins(fig.add_subplot(grid[1, 1], sharex=axe), d)
    return finish_figure(fig, path)


def plot_finger_margins(ax, d) -> None:
    """Each finger's smallest constraint margin over time (> 0: every β of (5.1) held)."""
    for name in d.finger.values:
        ax.plot(
            d.time.values,
            d.finger_margin.sel(finger=name).min("constraint").values,
            lw=0.8,
            label=str(name),
        )
    ax.axhline(0, color="grey", lw=0.8)
    ax.set_ylabel("smallest finger margin (m or rad)", fontsize=8)
    ax.set_xlabel("t (s)")
    ax.legend(fontsize=6, ncol=2)
    ax.grid(alpha=0.3)


def _num(value) -> float:
    from dualarm.expressions import evaluate_number

    return evaluate_number(value) if isinstance(value, str) else float(value)
