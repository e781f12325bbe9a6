"""Convergence maps: outcome and time to goal over a two-axis sweep (a basin of attraction)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
from matplotlib.colors import BoundaryNorm, ListedColormap, LogNorm
from matplotlib.patches import Circle, Patch

from dualarm.errors import ScenarioError
from dualarm.plot import finish_figure, plt
from dualarm.sweep.result import SweepResult

# outcome classes, in colour order
OUTCOMES = ("converged", "stalled", "fault", "invalid")
OUTCOME_COLOURS = ("#2ca02c", "#ffbf00", "#d62728", "#d9d9d9")
_START_KEY = re.compile(r"^agents\.(?P<agent>[^.]+)\.start\.(?P<coord>[01])$")


def outcome_class(reason: str) -> int:
    if reason == "converged":
        return 0
    if reason in ("time_limit", "step_limit", "running"):
        return 1
    if reason == "invalid":
        return 3
    return 2  # numerical_fault, left_feasible_set


def grid(result: SweepResult, x_key: str, y_key: str, name: str) -> np.ndarray:
    """Column ``name`` as a (len(y), len(x)) image; the sweep's rows are x-major."""
    xs = np.unique(result.data[x_key].values)
    ys = np.unique(result.data[y_key].values)
    values = result.data[name].values
    if values.size != xs.size * ys.size:
        raise ScenarioError("map", f"{x_key} × {y_key} is not a full grid of the sweep")
    return values.reshape(xs.size, ys.size).T


def plot_map(
    result: SweepResult,
    x_key: str,
    y_key: str,
    path: str | Path | None = None,
    title: str | None = None,
):
    """Two panels: outcome per grid cell, and the time to goal of the runs that converged."""
    d = result.data
    xs, ys = np.unique(d[x_key].values), np.unique(d[y_key].values)
    outcome = np.vectorize(outcome_class)(grid(result, x_key, y_key, "reason"))
    t_goal = np.where(outcome == 0, grid(result, x_key, y_key, "t_final"), np.nan)
    extent = _extent(xs, ys)
    fig, axes = plt.subplots(1, 2, figsize=(11.5, 5.0))
    cmap = ListedColormap(OUTCOME_COLOURS)
    axes[0].imshow(
        outcome,
        origin="lower",
        extent=extent,
        aspect="auto",
        cmap=cmap,
        norm=BoundaryNorm(np.arange(-0.5, 4), cmap.N),
        interpolation="nearest",
    )
    counts = [(outcome == i).sum() for i in range(4)]
    axes[0].legend(
        handles=[
            Patch(color=c, label=f"{o} ({n})")
            for o, c, n in zip(OUTCOMES, OUTCOME_COLOURS, counts, strict=True)
            if n
        ],
        loc="upper left",
        fontsize=8,
        framealpha=0.85,
    )
    axes[0].set_title("outcome")
    finite = t_goal[np.isfinite(t_goal)]
    if finite.size:
        norm = LogNorm(max(finite.min(), 1e-3), max(finite.max(), finite.min() * 1.01))
        im = axes[1].imshow(
            t_goal,
            origin="lower",
            extent=extent,
            aspect="auto",
            cmap="viridis",
            norm=norm,
            interpolation="nearest",
        )
        fig.colorbar(im, ax=axes[1], label="time to goal (s)")
    axes[1].set_title("time to goal (converged runs)")
    for ax in axes:
        ax.set_xlabel(x_key)
        ax.set_ylabel(y_key)
        _overlay_scene(ax, result, x_key, y_key)
        ax.set_xlim(extent[0], extent[1])
        ax.set_ylim(extent[2], extent[3])
    rate = 100 * counts[0] / max(sum(counts[:3]), 1)
    fixed = ", ".join(result.fixed)
    fig.suptitle(
        title
        or f"{result.source}: {rate:.0f} % of {sum(counts[:3])} runs converge"
        + (f"  [{fixed}]" if fixed else ""),
        fontsize=11,
    )
    return finish_figure(fig, path)


def _extent(xs: np.ndarray, ys: np.ndarray) -> list[float]:
    def edges(v):
        step = (v[-1] - v[0]) / max(v.size - 1, 1) if v.size > 1 else 1.0
        return v[0] - step / 2, v[-1] + step / 2

    return [*edges(xs), *edges(ys)]


def _overlay_scene(ax, result: SweepResult, x_key: str, y_key: str) -> None:
    """Where the axes are one agent's start (x, y): its goal and the obstacles, in thesis blue."""
    mx, my = _START_KEY.match(x_key), _START_KEY.match(y_key)
    if not (mx and my and mx["agent"] == my["agent"] and mx["coord"] == "0" and my["coord"] == "1"):
        return
    from dualarm.scenario import load_scenario

    sc = load_scenario(result.source, list(result.fixed))
    for o in sc.obstacles:
        ax.add_patch(Circle(o.center, o.radius, fill=False, color="blue", lw=1.5))
    for a in sc.agents:
        if a.name == mx["agent"] and a.goal is not None:
            ax.plot(a.goal[0], a.goal[1], "x", color="blue", ms=9, mew=2, label="goal")
        elif a.name != mx["agent"]:
            ax.plot(a.start[0], a.start[1], "o", color="blue", mfc="none", ms=7)
