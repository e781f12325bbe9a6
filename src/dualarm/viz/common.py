"""What the animation, the field picture and the page share: getting a trajectory (from a
scenario or a saved ``trajectory.nc``), rebuilding its scenario, the kind of run, output-path
checks, sector outlines and the frame times."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from dualarm.end_effectors.trajectory import Trajectory
from dualarm.errors import ScenarioError
from dualarm.outputs import check_file
from dualarm.scenario_kind import kind_of as scenario_kind_of
from dualarm.scenario_kind import kind_of_data
from dualarm.viz.obstacle_outlines import circle_tuples
from dualarm.viz.plot import AGENT_COLOURS

FINGER_COLOURS = ["red", "green", "darkorange", "purple", "brown", "magenta"]


def drawing_of(traj: Trajectory) -> Any:
    """How the pictures draw a run: its kind's :class:`~dualarm.viz.drawings.Drawing`."""
    return kind_of_data(traj.data.attrs).drawing(traj)


def scenario_of(traj: Trajectory):
    """The validated scenario stored with the run (the grasp scenario for a grasp)."""
    return traj.scenario()


def scenario_drawing(sc: Any) -> Any:
    """:func:`drawing_of` for a scenario, before it runs."""
    return scenario_kind_of(sc).scenario_drawing(sc)


def check_drawable(sc: Any) -> None:
    """Refuse, before any simulation, what the pictures do not draw (a 3D network)."""
    scenario_kind_of(sc).check_drawable(sc)


def is_trajectory_file(source: str | Path) -> bool:
    return str(source).lower().endswith((".nc", ".nc4", ".netcdf"))


def check_output(path: Path, suffixes: tuple[str, ...], option: str = "--out") -> None:
    """Reject an output path before any simulation time is spent."""
    if path.suffix.lower() not in suffixes:
        raise ScenarioError(option, f"file name must end in {', '.join(suffixes)}, not {path.name}")
    check_file(path, option)


def frame_indices(
    times: np.ndarray, max_frames: int, progress: np.ndarray | None = None
) -> np.ndarray:
    """At most ``max_frames`` record indices, first and last included, evenly spaced in time
    or, given a nondecreasing ``progress`` per record, evenly spaced in it."""
    if max_frames < 2:
        raise ScenarioError("--max-frames", "must be at least 2")
    axis = times if progress is None else progress
    n = min(max_frames, len(times))
    targets = np.linspace(axis[0], axis[-1], n)
    idx = np.clip(np.searchsorted(axis, targets), 0, len(times) - 1)
    return np.unique(idx)


MOTION_SHARE = 0.7  # frames spaced 70 % by how far things moved, 30 % by time


def motion_progress(traj: Trajectory) -> np.ndarray:
    """Per record: 70 % the path length travelled so far by every agent and fingertip, 30 %
    the time, each as a fraction of its total. Frames evenly spaced in it follow the motion
    (a grasp's hands arrive in a tenth of the run; evenly in time, most frames would be still)
    and still advance where nothing moves."""
    d = traj.data
    t = d.time.values
    paths = []
    if "x" in d and "y" in d:
        paths.append(np.stack([d.x.values, d.y.values], axis=-1))
    for name in ("finger_position", "position"):
        if name in d and d[name].dims[0] == "time":
            paths.append(d[name].values)
    arc = np.zeros(len(t))
    for p in paths:
        step = np.linalg.norm(np.diff(p, axis=0), axis=-1).reshape(len(t) - 1, -1).sum(axis=1)
        arc[1:] += np.cumsum(np.nan_to_num(step))
    span = max(float(t[-1] - t[0]), 1e-300)
    moved = arc / arc[-1] if arc[-1] > 0 else np.zeros_like(arc)
    return MOTION_SHARE * moved + (1 - MOTION_SHARE) * (t - t[0]) / span


def sector_bounds(f) -> tuple[float, float]:
    """The hand-frame angles of a 2D finger's allowed sector (5.1)."""
    if f.one_sided:
        return f.center, f.center + f.span
    return f.center - f.span, f.center + f.span


def sector_outline(q0, heading: float, lo: float, hi: float, d_min: float, d_max: float, n=48):
    """Closed outline (x, y) of the annular sector ``d_min ≤ ρ ≤ d_max``, ``lo ≤ ψ ≤ hi``."""
    a = heading + np.linspace(lo, hi, n)
    xs = np.concatenate([d_max * np.cos(a), d_min * np.cos(a[::-1]), [d_max * np.cos(a[0])]])
    ys = np.concatenate([d_max * np.sin(a), d_min * np.sin(a[::-1]), [d_max * np.sin(a[0])]])
    return q0[0] + xs, q0[1] + ys


def finger_outline(q0, heading: float, f, n: int = 48):
    """Closed outline (x, y) of a 2D finger's allowed region at hand pose (q0, heading): its
    sector (5.1) or, for a two-link finger, the image of its joint limits' box under the
    finger's kinematics (a diffeomorphism there: the box's edges are the region's)."""
    kin = getattr(f, "kinematics", None)
    if kin is None:
        lo, hi = sector_bounds(f)
        return sector_outline(q0, heading, lo, hi, f.d_min, f.d_max, n)
    (a, b), (c, d) = kin.base, kin.middle
    line_a, line_m = np.linspace(a, b, n), np.linspace(c, d, n)
    q1 = np.concatenate([line_a, np.full(n, b), line_a[::-1], np.full(n, a)])
    q2 = np.concatenate([np.full(n, c), line_m, np.full(n, d), line_m[::-1]])
    tip = kin.tip(q1 + heading, q2)
    tip = np.concatenate([tip, tip[:1]])
    return q0[0] + tip[:, 0], q0[1] + tip[:, 1]


def agent_colour(i: int) -> str:
    return AGENT_COLOURS[i % len(AGENT_COLOURS)]


def grasp_finger_colour(hand: int, finger: int) -> str:
    """The colours of :func:`dualarm.viz.plot.plot_grasp`."""
    return AGENT_COLOURS[(2 * hand + finger + 2) % len(AGENT_COLOURS)]


def leaders(traj: Trajectory) -> set[str]:
    raw = tomllib.loads(traj.data.attrs["scenario_toml"])
    return {a["name"] for a in raw.get("agents", []) if "goal" in a}


def obstacles(traj: Trajectory) -> list[tuple[float, float, float, str]]:
    """The circles ``(cx, cy, r, name)``; the other shapes: :func:`obstacle_tables`."""
    return circle_tuples(obstacle_tables(traj))


def obstacle_tables(traj: Trajectory) -> list[dict[str, Any]]:
    """The run's obstacle tables (every shape), for :mod:`dualarm.viz.obstacle_outlines`."""
    return tomllib.loads(traj.data.attrs["scenario_toml"]).get("obstacles", [])
