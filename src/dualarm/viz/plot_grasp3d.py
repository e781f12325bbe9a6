"""Figure of a 3D grasp (`grasp3d`, `grasp3d_bar`) in the thesis's 3D style: cone segments as
blue grids, fingers in red, goals as blue crosses. Left: the world, with the end-effector paths
lifted to the hands' height, each hand's cone segment drawn at several poses along its path (the
region moves with the hand) and the object's 3D solid in grey (a sphere, or a bar lying in the
arms' plane: :mod:`dualarm.grasp.solid`). Middle: one hand's frame, where its fingers converge
while the hand moves. Right: the hands' distance to goal and every finger's
smallest margin over time."""

from __future__ import annotations

import tomllib
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from dualarm.fields.shapes.capsule import Capsule
from dualarm.fingers.model import Finger
from dualarm.grasp.solid import is_sphere, solid, solid_in_frame
from dualarm.viz.outlines import capsule_grid, equal_axes
from dualarm.viz.plot import error_curve, finish_figure, plot_finger_margins
from dualarm.viz.plot_fingers import cone_3d

HAND_COLOURS = ["black", "darkgreen", "purple", "brown"]  # red is the fingers' colour


def _sphere(ax, centre, radius, n=16):
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 2 * n), np.linspace(0, np.pi, n))
    ax.plot_wireframe(
        centre[0] + radius * np.cos(u) * np.sin(v),
        centre[1] + radius * np.sin(u) * np.sin(v),
        centre[2] + radius * np.cos(v),
        color="grey",
        lw=0.3,
        alpha=0.5,
    )


def draw_solid(ax, body: Capsule, n: int = 16) -> None:
    """The grasped object's 3D solid as a grey wireframe: a sphere, or a capsule's rings and
    meridians."""
    if is_sphere(body):
        _sphere(ax, np.asarray(body.a, float), body.radius, n)
        return
    ax.plot_wireframe(
        *capsule_grid(body.a, body.b, body.radius, n), color="grey", lw=0.3, alpha=0.5
    )


def plot_grasp3d(traj, path: str | Path | None = None, title: str | None = None):
    from dualarm.grasp.model import GraspScenario, hand_rotation

    d = traj.data
    sc = GraspScenario.model_validate(tomllib.loads(d.attrs["grasp_toml"]))
    body = solid(sc.grasped_object())  # a sphere, or a bar in the arms' plane
    fig = plt.figure(figsize=(15, 5.6))
    grid = fig.add_gridspec(2, 3, width_ratios=[1.25, 1.1, 0.9])
    world = fig.add_subplot(grid[:, 0], projection="3d")
    local = fig.add_subplot(grid[:, 1], projection="3d")
    t = d.time.values
    draw_solid(world, body)
    for h, hand in enumerate(sc.hands):
        pose = d.sel(agent=hand.agent)
        x, y, th = pose.x.values, pose.y.values, pose.theta.values
        z = np.full_like(x, hand.height)
        world.plot(x, y, z, color=HAND_COLOURS[h % len(HAND_COLOURS)], lw=1.5, label=hand.agent)
        moving = np.flatnonzero(np.hypot(np.diff(x), np.diff(y)) > 0)
        end = int(moving[-1]) + 1 if len(moving) else len(t) - 1
        for k in np.linspace(0, end, 4).astype(int):  # the cone segment travels with the hand
            R = hand_rotation(np.asarray(th[k]), hand.pitch, 3)
            for f in hand.fingers:
                cone_3d(world, np.array([x[k], y[k], z[k]]), R, f)
        for f in hand.fingers:
            p = d.finger_position.sel(finger=f"{hand.agent}.{f.name}").values
            world.plot(p[:, 0], p[:, 1], p[:, 2], color="red", lw=1)
    world.legend(fontsize=8, loc="upper left")
    xy = np.stack([d.x.values.ravel(), d.y.values.ravel()])
    lo = np.append(xy.min(axis=1) - 0.1, -0.2)
    hi = np.append(xy.max(axis=1) + 0.1, 0.2)
    equal_axes(world, lo, hi)
    world.view_init(elev=35, azim=-70)
    world.set_zticks([-0.2, 0.0, 0.2])
    world.set_xlabel("x (m)")
    world.set_ylabel("y (m)")
    world.set_zlabel("z (m)")
    s = traj.summary()
    held = "held" if s["grasp"]["held"] else "not held"
    fig.suptitle(
        title
        or f"{s['scenario']}: hands {s['reason']} at t = {s['grasp']['hands_t_final']:.3g} s, "
        f"object {held} (t = {s['t_final']:.3g} s)",
        fontsize=11,
    )
    # the first hand's frame: its cone segment, the object where it lies at the final pose
    hand = sc.hands[0]
    last = d.isel(time=-1).sel(agent=hand.agent)
    R = hand_rotation(np.asarray(float(last.theta)), hand.pitch, 3)
    q = np.array([float(last.x), float(last.y), hand.height])
    reach = max(f.region[1] for f in hand.fingers)
    draw_solid(local, solid_in_frame(body, q, R), n=24)
    for f in hand.fingers:
        f = Finger.model_validate(f.model_dump())
        cone_3d(local, np.zeros(3), np.eye(3), f)
        off = d.finger_offset.sel(finger=f"{hand.agent}.{f.name}").values
        local.plot(off[:, 0], off[:, 1], off[:, 2], color="red", lw=1.5)
        local.scatter(*off[0], color="blue", s=25)
        local.scatter(*f.goal, color="blue", marker="x", s=60)
    local.quiver(0, 0, 0, 0.03, 0, 0, color="blue", lw=2)  # the hand's axis
    equal_axes(local, -reach * np.ones(3), reach * np.ones(3))
    local.view_init(elev=12, azim=-75)
    local.set_xlabel("x, hand axis (m)")
    local.set_ylabel("y (m)")
    local.set_zlabel("z (m)")
    local.set_title(f"{hand.agent}'s hand frame: fingers close once it has arrived", fontsize=10)
    axe = fig.add_subplot(grid[0, 2])
    err = traj.position_error()
    for i, name in enumerate(traj.agents):
        values, met = error_curve(err.sel(agent=name).values)
        axe.semilogy(
            t,
            values,
            label=f"{name} (formation met at t = 0)" if met else name,
            color=HAND_COLOURS[i % len(HAND_COLOURS)],
        )
    axe.set_ylabel("hands' distance to goal (m)", fontsize=8)
    axe.legend(fontsize=7)
    axe.grid(alpha=0.3)
    plot_finger_margins(fig.add_subplot(grid[1, 2], sharex=axe), d)
    return finish_figure(fig, path)
