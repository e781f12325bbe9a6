"""Pieces every animation shares: artists redrawn per frame (blitting) and the time strip
under the scene (V(t), or the smallest margin per finger or per network edge)."""

from __future__ import annotations

from collections.abc import Callable

import matplotlib
import matplotlib.legend
import numpy as np

from dualarm.viz.common import FINGER_COLOURS, agent_colour

Updater = Callable[[int], None]  # draws frame i


def dynamic(artist, animated: bool = True):
    """Mark an artist that changes per frame: drawn over a cached background (blitting)."""
    artist.set_animated(animated)
    return artist


def dynamic_artists(fig) -> list:
    """The animated artists, in drawing order; legends' copies of them stay static."""
    for legend in fig.findobj(matplotlib.legend.Legend):
        for handle in legend.legend_handles:
            if handle is not None:
                handle.set_animated(False)
    found = fig.findobj(lambda a: a.get_animated())
    return sorted(found, key=lambda a: a.get_zorder())


def time_strip(traj, ax, blit: bool = True) -> Updater:
    """V(t) for end effectors; the smallest constraint margin per finger or per network edge
    otherwise."""
    d = traj.data
    t = d.time.values
    if "edge" in d.dims:  # a network: per edge, in its agent's colour
        names = list(d.agent.values)
        for e in range(d.sizes["edge"]):
            m = d.margin.isel(edge=e).min("constraint").values
            j = names.index(str(d.edge_agent.values[e]))
            ax.plot(t, m, color=agent_colour(j), lw=1)
        ax.axhline(0, color="grey", lw=0.8)
        ax.set_ylabel("edge margin", fontsize=7)
    elif "margin" in d:  # fingers
        for j, name in enumerate(traj.agents):
            m = d.margin.sel(finger=name).min("constraint").values
            ax.plot(t, m, color=FINGER_COLOURS[j % len(FINGER_COLOURS)], lw=1)
        ax.axhline(0, color="grey", lw=0.8)
        ax.set_ylabel("margin", fontsize=7)
    else:
        ax.semilogy(t, np.maximum(d.V.values, 1e-300), color="black", lw=1)
        ax.set_ylabel("V = Σφ", fontsize=7)
    ax.set_xlim(t[0], t[-1])
    ax.tick_params(labelsize=7)
    ax.grid(alpha=0.3)
    ax.set_xlabel("t (s)", fontsize=7, labelpad=1)
    cursor = dynamic(ax.axvline(t[0], color="red", lw=1), blit)
    clock = dynamic(
        ax.text(
            0.995,
            0.9,
            "",
            transform=ax.transAxes,
            ha="right",
            va="top",
            fontsize=9,
            bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.8},
        ),
        blit,
    )

    def update(i: int) -> None:
        cursor.set_xdata([t[i], t[i]])
        clock.set_text(f"t = {t[i]:.2f} s")

    return update
