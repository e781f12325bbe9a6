"""The animation scene of a 3D grasp (`grasp3d`): the world in 3D with the hands' cone
segments moving with them, and the first hand's own frame."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from dualarm.viz.common import scenario_of


def grasp3d_scene(traj, size: int, dpi: int):
    from dualarm.grasp.model import hand_rotation
    from dualarm.grasp.solid import solid
    from dualarm.viz.frames import time_strip
    from dualarm.viz.outlines import capsule_lines, cone_pieces, equal_axes, nan_joined
    from dualarm.viz.plot_grasp3d import HAND_COLOURS

    sc = scenario_of(traj)
    d = traj.data
    body = solid(sc.grasped_object())  # a sphere, or a bar in the arms' plane
    lines = capsule_lines(body.a, body.b, body.radius)  # in the world
    fig = plt.figure(figsize=(size / dpi, size * 0.62 / dpi), dpi=dpi)
    grid = fig.add_gridspec(2, 2, height_ratios=[4, 1])
    world = fig.add_subplot(grid[0, 0], projection="3d")
    local = fig.add_subplot(grid[0, 1], projection="3d")
    world.plot(*nan_joined(lines), color="grey", lw=0.4)
    hands = []
    for h, hand in enumerate(sc.hands):
        pose = d.sel(agent=hand.agent)
        x, y, th = pose.x.values, pose.y.values, pose.theta.values
        z = np.full_like(x, hand.height)
        c = HAND_COLOURS[h % len(HAND_COLOURS)]
        world.plot(x, y, z, color=c, lw=0.8, alpha=0.3)
        R = hand_rotation(th, hand.pitch, 3)  # (T, 3, 3)
        dot = world.plot([], [], [], "o", color=c, ms=5, label=hand.agent)[0]
        cone = world.plot([], [], [], "b-", lw=0.5)[0]
        tips = [
            (
                world.plot([], [], [], "o", color="red", ms=3)[0],
                d.finger_position.sel(finger=n).values,
            )
            for n in (f"{hand.agent}.{f.name}" for f in hand.fingers)
        ]
        hands.append((hand, np.stack([x, y, z], 1), R, dot, cone, tips))
    world.legend(fontsize=7, loc="upper left")
    xy = np.stack([d.x.values.ravel(), d.y.values.ravel()])
    equal_axes(world, np.append(xy.min(axis=1) - 0.1, -0.2), np.append(xy.max(axis=1) + 0.1, 0.2))
    world.set_zticks([-0.2, 0.0, 0.2])
    world.view_init(elev=35, azim=-70)
    world.set_title("the world: hands carried by the end effectors", fontsize=8)
    # the first hand's frame: its cone segment stands still, the object comes towards it
    from dualarm.fingers.model import Finger
    from dualarm.viz.plot_fingers import cone_3d

    hand0, base0, R0, *_ = hands[0]
    for f in hand0.fingers:
        cone_3d(local, np.zeros(3), np.eye(3), Finger.model_validate(f.model_dump()))
        local.scatter(*f.goal, color="blue", marker="x", s=50)
    local.quiver(0, 0, 0, 0.03, 0, 0, color="blue", lw=2)
    object_local = local.plot([], [], [], color="grey", lw=0.5)[0]
    fingers_local = []
    for f in hand0.fingers:
        off = d.finger_offset.sel(finger=f"{hand0.agent}.{f.name}").values
        trail = local.plot([], [], [], "-", color="red", lw=1.5)[0]
        tip = local.plot([], [], [], "o", color="red", ms=5)[0]
        fingers_local.append((off, trail, tip))
    reach = max(f.d_max for f in hand0.fingers)
    equal_axes(local, -reach * np.ones(3), reach * np.ones(3))
    local.view_init(elev=12, azim=-75)
    local.set_title(f"{hand0.agent}'s hand frame (x: the hand's axis)", fontsize=8)
    for a in (world, local):
        a.tick_params(labelsize=5)
    strip = fig.add_subplot(grid[1, :])
    cursor = time_strip(traj, strip, blit=False)  # 3D axes redraw in full: no blitting
    fig.suptitle(f"{d.attrs['scenario']}: the grasp in 3D", fontsize=9)
    fig.tight_layout(pad=0.6)
    world_lines = np.stack(nan_joined(lines))  # (3, points)

    def update(i: int) -> None:
        for hand, base, R, dot, cone, tips in hands:
            dot.set_data_3d([base[i, 0]], [base[i, 1]], [base[i, 2]])
            pieces = [cone_pieces(base[i], R[i], f) for f in hand.fingers]
            cone.set_data_3d(*nan_joined(pieces))
            for tip, p in tips:
                tip.set_data_3d([p[i, 0]], [p[i, 1]], [p[i, 2]])
        moved = R0[i].T @ (world_lines - base0[i][:, None])  # the object in the hand frame
        moved[:, np.any(np.abs(moved) > reach, axis=0)] = np.nan  # 3D axes do not clip
        object_local.set_data_3d(*moved)
        for off, trail, tip in fingers_local:
            trail.set_data_3d(off[: i + 1, 0], off[: i + 1, 1], off[: i + 1, 2])
            tip.set_data_3d([off[i, 0]], [off[i, 1]], [off[i, 2]])
        cursor(i)

    return fig, update
