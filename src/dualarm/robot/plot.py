"""Figures of a robot run: the arms as stick figures beside the agents' ideal paths (top view
for planar arms, 3D axes for the Pandas), tracking error and manipulability over time, and the
MuJoCo render when there is one."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from dualarm.fields.obstacles import is_circle
from dualarm.robot.result import RobotResult
from dualarm.viz.plot import AGENT_COLOURS, finish_figure

SNAPSHOTS = 5


def _snapshot_indices(run: RobotResult, count: int = SNAPSHOTS) -> np.ndarray:
    """Control steps spread evenly along the arc length the hands travel (start and end kept)."""
    steps = sum(
        np.hypot(*np.diff(tr.pose[:, :2], axis=0).T) + np.abs(np.diff(tr.pose[:, 2])) * 0.1
        for tr in run.tracks.values()
    )
    arc = np.concatenate([[0.0], np.cumsum(steps)])
    return np.unique(np.searchsorted(arc, np.linspace(0, arc[-1], count) * (1 - 1e-9)))


def objects_of(run: RobotResult):
    return run.plan.arms_scenario.obstacles if run.plan.arms_scenario is not None else []


def fingers_world(run: RobotResult, side: str, k: int) -> np.ndarray | None:
    """Fingertips (F, 3) of the ``side`` hand at control step k, on the arm's actual hand."""
    d = run.traj.data
    if "finger_offset" not in d:
        return None
    agent = next(a for a, s in run.plan.sides.items() if s == side)
    names = [f for f, h in zip(d.finger.values, d.finger_hand.values, strict=True) if h == agent]
    t = run.ref.t_agent[k]
    tr = run.tracks[side]
    T = tr.T[k]
    R_hand = T[:3, :3] @ run.plan.pair.task.R0.T  # hand frame: x forward, y left, z up
    tips = []
    for f in names:
        off = d.finger_offset.sel(finger=f).values
        r = np.array([np.interp(t, d.time.values, off[:, i]) for i in range(2)] + [0.0])
        tips.append(T[:3, 3] + R_hand @ r)
    return np.array(tips)


def _draw_arms_2d(ax, run: RobotResult, k: int, alpha: float) -> None:
    for side, tr in run.tracks.items():
        chain = run.plan.pair.arms[side]
        P = np.asarray(chain.frames(tr.q[k]))[:, :2, 3]
        ax.plot(P[:, 0], P[:, 1], "-o", color="0.25", lw=2.5, ms=3.5, alpha=alpha, zorder=3)
        tips = fingers_world(run, side, k)
        if tips is not None:
            for tip in tips:
                ax.plot([P[-1, 0], tip[0]], [P[-1, 1], tip[1]], color="0.45", lw=1.2, alpha=alpha)


def _draw_arms_3d(ax, run: RobotResult, k: int, alpha: float) -> None:
    for side, tr in run.tracks.items():
        chain = run.plan.pair.arms[side]
        P = np.asarray(chain.frames(tr.q[k]))[:, :3, 3]
        ax.plot(P[:, 0], P[:, 1], P[:, 2], "-o", color="0.25", lw=2.5, ms=3, alpha=alpha)
        tips = fingers_world(run, side, k)
        if tips is not None:
            for tip in tips:
                ax.plot(*np.stack([P[-1], tip]).T, color="0.45", lw=1.2, alpha=alpha)


def draw_stage(ax, run: RobotResult) -> None:
    """What does not move: the torso and the table plane (Pandas, fixed 3D view) or the common
    base bar (planar, equal axes)."""
    spatial = run.plan.pair.kind == "spatial"
    z = run.plan.pair.task.height
    if spatial:
        for side in run.tracks:
            b = run.plan.pair.arms[side].base[:3, 3]
            ax.plot([b[0], b[0]], [b[1], b[1]], [b[2] - 0.3, b[2]], color="0.5", lw=6)
        bx = [run.plan.pair.arms[s].base[0, 3] for s in run.tracks]
        by = run.plan.pair.arms["right"].base[1, 3]
        ax.plot(bx, [by, by], [-0.3, -0.3], color="0.5", lw=6, label="torso")
        tx, ty = [-0.9, 0.9, 0.9, -0.9, -0.9], [-0.15, -0.15, 0.95, 0.95, -0.15]
        ax.plot(tx, ty, [z] * 5, color="0.6", lw=0.8, label="agents' plane (table height)")
        ax.set_zlabel("z (m)")
        ax.set_xlim(-0.9, 0.9)
        ax.set_ylim(-0.15, 0.95)
        ax.set_zlim(-0.3, 0.75)
        ax.set_box_aspect((1.8, 1.1, 1.05))
        ax.view_init(elev=22, azim=-58)
    else:
        bases = np.array([run.plan.pair.arms[s].base[:2, 3] for s in run.tracks])
        ax.plot(
            bases[:, 0],
            bases[:, 1],
            color="0.5",
            lw=6,
            solid_capstyle="butt",
            label="common base",
            zorder=1,
        )
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)


def plot_robot(run: RobotResult, path: str | Path | None = None):
    """The arms at snapshots over the agents' paths, the tracking errors and manipulability,
    and (MuJoCo) a rendered frame; the grasp's verdict in the title."""
    spatial = run.plan.pair.kind == "spatial"
    has_frame = run.frame is not None
    ncols = 3 if has_frame else 2
    fig = plt.figure(figsize=(6.2 * ncols, 6.0))
    ax = fig.add_subplot(1, ncols, 1, projection="3d" if spatial else None)
    _arms_panel(ax, run, spatial)
    _tracking_panel(fig.add_subplot(1, ncols, 2), run)
    if has_frame:
        ax3 = fig.add_subplot(1, ncols, 3)
        ax3.imshow(run.frame)  # type: ignore[arg-type]  # has_frame
        ax3.set_axis_off()
        ax3.set_title(run.physics.get("render", "MuJoCo") if run.physics else "MuJoCo")
    title = f"{run.traj.data.attrs.get('scenario', '')}: agents driving {run.plan.robot} arms"
    if run.physics is not None:
        p = run.physics
        title += (
            f" — object {'HELD' if p['held'] else 'NOT held'} after a "
            f"{p['lift_commanded'] * 1e3:.0f} mm lift (rose {p['object_rise'] * 1e3:.1f} mm)"
        )
    fig.suptitle(title)
    return finish_figure(fig, path)


def _arms_panel(ax, run: RobotResult, spatial: bool) -> None:
    """The arms at :data:`SNAPSHOTS` instants (dark = late), the ideal and the actual paths,
    the objects, the stage."""
    idx = _snapshot_indices(run)
    z = run.plan.pair.task.height
    agents = [str(a) for a in run.traj.data.agent.values]
    for k_i, k in enumerate(idx):
        alpha = 0.25 + 0.75 * k_i / max(len(idx) - 1, 1)
        (_draw_arms_3d if spatial else _draw_arms_2d)(ax, run, k, alpha)
    for side, tr in run.tracks.items():
        a = run.agent_index(side)
        colour = AGENT_COLOURS[a % len(AGENT_COLOURS)]
        ideal = run.ref.pose[:, a]
        lift = ((z,), (tr.T[:, 2, 3],)) if spatial else ((), ())  # 3D axes take a z too
        ax.plot(
            ideal[:, 0],
            ideal[:, 1],
            *lift[0],
            "--",
            color="k",
            lw=1,
            label="ideal agent path" if a == 0 else None,
        )
        ax.plot(
            tr.pose[:, 0],
            tr.pose[:, 1],
            *lift[1],
            color=colour,
            lw=1.8,
            label=f"{agents[a]} ({side} arm)",
        )
    for ob in objects_of(run):
        th = np.linspace(0, 2 * np.pi, 80)
        if is_circle(ob):
            cx, cy = ob.center[0] + ob.radius * np.cos(th), ob.center[1] + ob.radius * np.sin(th)
        else:  # other shapes: their outline
            cx, cy = ob.outline(80).T
        if spatial:
            ax.plot(cx, cy, np.full_like(cx, z), color="tab:blue")
        else:
            ax.fill(cx, cy, color="tab:blue", alpha=0.25)
            ax.plot(cx, cy, color="tab:blue")
    draw_stage(ax, run)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="upper center", fontsize=8)
    ax.set_title(f"{run.plan.robot} arms: {SNAPSHOTS} snapshots, dark = late")


def _tracking_panel(ax2, run: RobotResult) -> None:
    """Each arm's position and orientation error and its manipulability over arm time."""
    for side, tr in run.tracks.items():
        colour = AGENT_COLOURS[run.agent_index(side) % len(AGENT_COLOURS)]
        ax2.semilogy(
            run.ref.t,
            np.maximum(tr.position_error, 1e-9),
            color=colour,
            label=f"{side}: |p − p_agent| (m)",
        )
        ax2.semilogy(
            run.ref.t,
            np.maximum(tr.orientation_error, 1e-9),
            ":",
            color=colour,
            label=f"{side}: orientation error (rad)",
        )
        ax2.semilogy(
            run.ref.t,
            tr.manipulability,
            "-.",
            color=colour,
            alpha=0.6,
            label=f"{side}: manipulability √det(JJᵀ)",
        )
    ax2.set_xlabel("arm time (s) (agent path slowed to the arm's speed limits)")
    ax2.grid(alpha=0.3, which="both")
    ax2.legend(fontsize=8)
    ax2.set_title("tracking error and manipulability")
