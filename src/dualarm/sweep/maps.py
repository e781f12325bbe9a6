"""Convergence maps: outcome and time to goal over a two-axis sweep (a basin of attraction)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
from matplotlib.colors import BoundaryNorm, ListedColormap, LogNorm, Normalize
from matplotlib.patches import Circle, Patch
from matplotlib.ticker import (
    FixedFormatter,
    FixedLocator,
    FormatStrFormatter,
    MaxNLocator,
    NullFormatter,
    NullLocator,
)

from dualarm.errors import ScenarioError
from dualarm.sweep.result import SweepResult
from dualarm.viz.obstacle_outlines import circle_tuples, shape_outlines
from dualarm.viz.plot import finish_figure, plt

# outcome classes, in colour order ("not run": interrupted before its chunk finished)
OUTCOMES = ("converged", "stalled", "time limit", "fault", "invalid", "not run")
OUTCOME_COLOURS = ("#2ca02c", "#1f77b4", "#ffbf00", "#d62728", "#d9d9d9", "#e6dcf0")
_START_KEY = re.compile(r"^agents\.(?P<agent>[^.]+)\.start\.(?P<coord>[01])$")


def outcome_class(reason: str) -> int:
    """The index in :data:`OUTCOMES` of a run's reason."""
    if reason == "converged":
        return 0
    if reason == "stalled":
        return 1
    if reason in ("time_limit", "step_limit", "running"):
        return 2
    if reason == "invalid":
        return 4
    if reason == "interrupted":
        return 5
    return 3  # numerical_fault, left_feasible_set


def grid(result: SweepResult, x_key: str, y_key: str, name: str) -> np.ndarray:
    """Column ``name`` as a (len(y), len(x)) image; the sweep's rows are x-major."""
    xs = np.unique(result.data[x_key].values)
    ys = np.unique(result.data[y_key].values)
    values = result.data[name].values
    if values.size != xs.size * ys.size:
        raise ScenarioError("map", f"{x_key} × {y_key} is not a full grid of the sweep")
    return values.reshape(xs.size, ys.size).T


COORDINATE = re.compile(r"^(agents|obstacles)\.([^.]+)\.(start|goal|center|a|b)\.(\d)$")
NAMED_KEYS = {  # the swept keys users name most, in words (others: the key itself)
    "field.k": ("k, the field's exponent (3.2)", ""),
    "field.eps_nh": ("ε_nh of the pseudo-obstacle (3.3)", ""),
    "field.h": ("h of the pseudo-obstacle (3.3)", ""),
    "field.Kc": ("K_c, the formation term's weight in γ", ""),
    "field.lam": ("λ of the norm ‖·‖_λ", ""),
}


def axis_unit(key: str) -> str:
    """The unit of a swept key's values: ``m``, ``rad`` or ``""`` (a number)."""
    match = COORDINATE.match(key)
    if match:
        return "rad" if match.group(4) == "2" else "m"
    if key.endswith((".radius", ".d_min", ".d_max")):
        return "m"
    return NAMED_KEYS.get(key, ("", ""))[1]


def axis_label(key: str) -> str:
    """A map axis's label: the key in words with its unit, the key itself after it."""
    match = COORDINATE.match(key)
    if match:
        table, name, what, index = match.groups()
        axis = "xyθ"[int(index)] if index in "012" else index
        words = f"{name}'s {what} {axis}"
    else:
        words = NAMED_KEYS.get(key, (key.rsplit(".", 1)[-1].replace("_", " "), ""))[0]
    unit = axis_unit(key)
    return f"{words}" + (f" ({unit})" if unit else "") + f"  [{key}]"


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
    (xe, x_log), (ye, y_log) = _edges(xs), _edges(ys)
    fig, axes = plt.subplots(1, 2, figsize=(11.5, 5.4))
    cmap = ListedColormap(OUTCOME_COLOURS)
    classes = len(OUTCOMES)
    axes[0].pcolormesh(
        xe, ye, outcome, cmap=cmap, norm=BoundaryNorm(np.arange(-0.5, classes), cmap.N)
    )
    counts = [(outcome == i).sum() for i in range(classes)]
    axes[0].legend(
        handles=[
            Patch(color=c, label=f"{o} ({n})")
            for o, c, n in zip(OUTCOMES, OUTCOME_COLOURS, counts, strict=True)
            if n
        ],
        loc="upper center",
        bbox_to_anchor=(0.5, -0.13),
        ncol=classes,
        fontsize=8,
        frameon=False,
    )
    axes[0].set_title("outcome")
    finite = t_goal[np.isfinite(t_goal)]
    if finite.size:
        lo, hi = max(finite.min(), 1e-3), max(finite.max(), finite.min() * 1.01)
        # a log scale only where the times span a decade; its ticks written plainly
        norm = LogNorm(lo, hi) if hi / lo > 10 else Normalize(lo, hi)
        im = axes[1].pcolormesh(xe, ye, t_goal, cmap="viridis", norm=norm)
        bar = fig.colorbar(im, ax=axes[1], label="time to goal (s)")
        # as many decimals as tell the ticks apart (one converged run: a range of ~1 %)
        decimals = max(0, int(np.ceil(-np.log10(max(hi - lo, 1e-12) / 5))))
        bar.ax.yaxis.set_major_locator(MaxNLocator(6))
        bar.ax.yaxis.set_major_formatter(FormatStrFormatter(f"%.{decimals}f"))
        bar.ax.yaxis.set_minor_formatter(NullFormatter())
    axes[1].set_title("time to goal (converged runs)")
    lengths = axis_unit(x_key) == axis_unit(y_key) == "m"
    for ax in axes:
        ax.set_xlabel(axis_label(x_key))
        ax.set_ylabel(axis_label(y_key))
        if lengths and not (x_log or y_log):  # a plane of positions: drawn to scale
            ax.set_aspect("equal")
        for axis, values, log in ((ax.xaxis, xs, x_log), (ax.yaxis, ys, y_log)):
            if log:  # ticks on the swept values, plainly written
                (ax.set_xscale if axis is ax.xaxis else ax.set_yscale)("log")
                ticks = values[:: max(1, int(np.ceil(values.size / 7)))]
                axis.set_major_locator(FixedLocator(ticks))  # type: ignore[arg-type]  # an array
                axis.set_major_formatter(FixedFormatter([f"{v:.3g}" for v in ticks]))
                axis.set_minor_locator(NullLocator())
        _overlay_scene(ax, result, x_key, y_key)
        ax.set_xlim(xe[0], xe[-1])
        ax.set_ylim(ye[0], ye[-1])
    ran = sum(counts[:4])  # invalid and not-run cells are no outcome of the law
    rate = 100 * counts[0] / max(ran, 1)
    fixed = ", ".join(result.fixed)
    unfinished = f", interrupted: {counts[5]} not run" if counts[5] else ""
    fig.suptitle(
        title
        or f"{result.source}: {rate:.0f} % of {ran} runs converge{unfinished}"
        + (f"  [{fixed}]" if fixed else ""),
        fontsize=11,
    )
    return finish_figure(fig, path)


def _edges(values: np.ndarray) -> tuple[np.ndarray, bool]:
    """Cell edges around sorted axis values, and whether the axis is log-spaced."""
    if values.size == 1:
        return np.array([values[0] - 0.5, values[0] + 0.5]), False
    log = bool(np.all(values > 0) and values.size > 2)
    if log:
        steps = np.diff(np.log(values))
        log = bool(np.allclose(steps, steps[0], rtol=1e-6) and steps[0] > 0)
        log = log and not np.allclose(np.diff(values), np.diff(values)[0], rtol=1e-6)
    v = np.log(values) if log else values
    mid = (v[1:] + v[:-1]) / 2
    edges = np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])
    return (np.exp(edges) if log else edges), log


def _overlay_scene(ax, result: SweepResult, x_key: str, y_key: str) -> None:
    """Where the axes are one agent's start (x, y): its goal and the obstacles, in thesis blue."""
    mx, my = _START_KEY.match(x_key), _START_KEY.match(y_key)
    if not (mx and my and mx["agent"] == my["agent"] and mx["coord"] == "0" and my["coord"] == "1"):
        return
    from dualarm.scenario_kind import load_scenario

    sc = load_scenario(result.source, list(result.fixed))
    for cx, cy, r, _ in circle_tuples(sc.obstacles):
        ax.add_patch(Circle((cx, cy), r, fill=False, color="blue", lw=1.5))
    for xs, ys, _ in shape_outlines(sc.obstacles):
        ax.plot(xs, ys, "-", color="blue", lw=1.5)
    for a in sc.agents:
        if a.name == mx["agent"] and a.goal is not None:
            ax.plot(a.goal[0], a.goal[1], "x", color="blue", ms=9, mew=2, label="goal")
        elif a.name != mx["agent"]:
            ax.plot(a.start[0], a.start[1], "o", color="blue", mfc="none", ms=7)
