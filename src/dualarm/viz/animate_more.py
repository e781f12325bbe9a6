"""The animation scenes of the kinds that came after the first three: a `network` run (agents,
the hand, neighbour edges and their allowed regions) and a 3D grasp (`grasp3d`: the world in
3D with the hands' cone segments moving with them, and the first hand's own frame)."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from dualarm.viz.common import agent_colour, scenario_of


def _nan_joined(pieces: list[tuple[np.ndarray, ...]]) -> tuple[np.ndarray, ...]:
    """Polylines joined into one, NaN between them (one artist per region set)."""
    if not pieces:
        return (np.array([]), np.array([]))
    dims = len(pieces[0])
    return tuple(
        np.concatenate([np.append(np.asarray(p[a], float), np.nan) for p in pieces])
        for a in range(dims)
    )


# ------------------------------------------------------------------------------- network
def network_scene(traj, size: int, dpi: int):
    from dualarm.viz.animate import _dyn, _strip
    from dualarm.viz.network import edge_regions, extent, network, require_2d

    sc = scenario_of(traj)
    require_2d(sc)
    net = network(sc)
    d = traj.data
    q = d.position.values  # (T, N, 2), agents then the hand
    names = list(d.agent.values)
    n_agents = len(sc.agents)
    src, dst = np.asarray(net.src), np.asarray(net.dst)
    hand = int(net.hand) if sc.hand else None
    fig = plt.figure(figsize=(size / dpi, size * 0.78 / dpi), dpi=dpi)
    grid = fig.add_gridspec(2, 1, height_ratios=[4, 1])
    ax = fig.add_subplot(grid[0])
    (x0, x1), (y0, y1) = extent(q, net)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal", adjustable="box")
    reach = 2.0 * max(x1 - x0, y1 - y0)
    # regions bound to the hand stand still (it holds still); the others move with the agents
    still = [e for e in range(len(src)) if hand is not None and dst[e] == hand]
    moving = [e for e in range(len(src)) if e not in still]
    for e in still:
        for xs, ys in edge_regions(net, q[0], e, reach):
            ax.plot(xs, ys, "b-", lw=1.0)
    regions = []
    for j in range(n_agents):
        mine = [e for e in moving if src[e] == j]
        if mine:
            line = ax.plot([], [], "-", color=agent_colour(j), lw=0.7, alpha=0.45)[0]
            regions.append((_dyn(line), mine))
    if hand is not None:
        scale = 0.08 * max(x1 - x0, y1 - y0)
        ax.quiver(
            *q[0, hand],
            scale * np.cos(sc.hand.heading),
            scale * np.sin(sc.hand.heading),
            color="blue",
            angles="xy",
            scale_units="xy",
            scale=1,
            width=0.006,
            label=f"{names[hand]} (holds still)",
        )
    edges = _dyn(ax.plot([], [], "-", color="0.45", lw=0.9, label="neighbour edges")[0])
    trails, dots, goals = [], [], []
    for j in range(n_agents):
        c = agent_colour(j)
        ax.plot(q[:, j, 0], q[:, j, 1], "-", color=c, lw=0.8, alpha=0.15)
        ax.plot(*q[0, j], "o", mfc="none", mec=c, ms=7)
        trails.append(_dyn(ax.plot([], [], "-", color=c, lw=1.5)[0]))
        dots.append(_dyn(ax.plot([], [], "o", color=c, ms=6, label=names[j], zorder=4)[0]))
        goals.append(_dyn(ax.plot([], [], "x", color=c, ms=7, mew=1.8)[0]))
    ax.legend(fontsize=7, loc="upper right", ncol=2)
    ax.tick_params(labelsize=7)
    law = d.attrs.get("law", "(5.2)")
    ax.set_title(f"{d.attrs['scenario']}: {law}; ×: each agent's current (3.9) target", fontsize=9)
    strip = fig.add_subplot(grid[1])
    cursor = _strip(traj, strip)
    fig.tight_layout(pad=0.6)
    offsets = np.asarray(net.offset)

    def update(i: int) -> None:
        qi = q[i]
        for line, mine in regions:
            pieces = [p for e in mine for p in edge_regions(net, qi, e, reach)]
            line.set_data(*_nan_joined(pieces))
        pairs = [(qi[a], qi[b]) for a, b in zip(src, dst, strict=True)]
        edges.set_data(
            *_nan_joined([(np.array([a[0], b[0]]), np.array([a[1], b[1]])) for a, b in pairs])
        )
        for j in range(n_agents):
            trails[j].set_data(q[: i + 1, j, 0], q[: i + 1, j, 1])
            dots[j].set_data([qi[j, 0]], [qi[j, 1]])
            mine = np.flatnonzero(src == j)
            if len(mine):
                g = np.mean([qi[dst[e]] + offsets[e] for e in mine], axis=0)
                goals[j].set_data([g[0]], [g[1]])
        cursor(i)

    return fig, update


# ------------------------------------------------------------------------------- grasp3d
def _sphere_lines(centre, radius, n: int = 10):
    """Meridians and parallels of a sphere as 3D polylines."""
    a = np.linspace(0, 2 * np.pi, 40)
    pieces = []
    for lat in np.linspace(-np.pi / 2, np.pi / 2, n)[1:-1]:
        pieces.append(
            (
                centre[0] + radius * np.cos(lat) * np.cos(a),
                centre[1] + radius * np.cos(lat) * np.sin(a),
                centre[2] + radius * np.sin(lat) * np.ones_like(a),
            )
        )
    b = np.linspace(-np.pi / 2, np.pi / 2, 20)
    for lon in np.linspace(0, np.pi, n // 2, endpoint=False):
        for s in (1, -1):
            pieces.append(
                (
                    centre[0] + s * radius * np.cos(b) * np.cos(lon),
                    centre[1] + s * radius * np.cos(b) * np.sin(lon),
                    centre[2] + radius * np.sin(b),
                )
            )
    return pieces


def _cone_pieces(q0, R, f):
    from dualarm.viz.view import _cone_lines

    xs, ys, zs = (np.array([np.nan if v is None else v for v in c]) for c in _cone_lines(q0, R, f))
    return xs, ys, zs


def grasp3d_scene(traj, size: int, dpi: int):
    from dualarm.fingers.plot3d import HAND_COLOURS, _equal
    from dualarm.grasp import hand_rotation
    from dualarm.viz.animate import _strip

    sc = scenario_of(traj)
    d = traj.data
    obstacle = next(o for o in sc.arms.obstacles if o.name == sc.object)
    centre = np.array([*obstacle.center, 0.0])
    fig = plt.figure(figsize=(size / dpi, size * 0.62 / dpi), dpi=dpi)
    grid = fig.add_gridspec(2, 2, height_ratios=[4, 1])
    world = fig.add_subplot(grid[0, 0], projection="3d")
    local = fig.add_subplot(grid[0, 1], projection="3d")
    world.plot(*_nan_joined(_sphere_lines(centre, obstacle.radius)), color="grey", lw=0.4)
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
    _equal(world, np.append(xy.min(axis=1) - 0.1, -0.2), np.append(xy.max(axis=1) + 0.1, 0.2))
    world.set_zticks([-0.2, 0.0, 0.2])
    world.view_init(elev=35, azim=-70)
    world.set_title("the world: hands carried by the end effectors", fontsize=8)
    # the first hand's frame: its cone segment stands still, the object comes towards it
    from dualarm.fingers.model import Finger
    from dualarm.fingers.plot import cone_3d

    hand0, base0, R0, *_ = hands[0]
    for f in hand0.fingers:
        cone_3d(local, np.zeros(3), np.eye(3), Finger.model_validate(f.model_dump()))
        local.scatter(*f.goal, color="blue", marker="x", s=50)
    local.quiver(0, 0, 0, 0.03, 0, 0, color="blue", lw=2)
    sphere_local = local.plot([], [], [], color="grey", lw=0.5)[0]
    fingers_local = []
    for f in hand0.fingers:
        off = d.finger_offset.sel(finger=f"{hand0.agent}.{f.name}").values
        trail = local.plot([], [], [], "-", color="red", lw=1.5)[0]
        tip = local.plot([], [], [], "o", color="red", ms=5)[0]
        fingers_local.append((off, trail, tip))
    reach = max(f.d_max for f in hand0.fingers)
    _equal(local, -reach * np.ones(3), reach * np.ones(3))
    local.view_init(elev=12, azim=-75)
    local.set_title(f"{hand0.agent}'s hand frame (x: the hand's axis)", fontsize=8)
    for a in (world, local):
        a.tick_params(labelsize=5)
    strip = fig.add_subplot(grid[1, :])
    cursor = _strip(traj, strip, blit=False)  # 3D axes redraw in full: no blitting
    fig.suptitle(f"{d.attrs['scenario']}: the grasp in 3D", fontsize=9)
    fig.tight_layout(pad=0.6)
    lines = _sphere_lines(np.zeros(3), obstacle.radius)

    def update(i: int) -> None:
        for hand, base, R, dot, cone, tips in hands:
            dot.set_data_3d([base[i, 0]], [base[i, 1]], [base[i, 2]])
            pieces = [_cone_pieces(base[i], R[i], f) for f in hand.fingers]
            cone.set_data_3d(*_nan_joined(pieces))
            for tip, p in tips:
                tip.set_data_3d([p[i, 0]], [p[i, 1]], [p[i, 2]])
        rel = R0[i].T @ (centre - base0[i])  # the object's centre in the hand frame
        moved = np.stack(_nan_joined([tuple(R0[i].T @ np.stack(p) + rel[:, None]) for p in lines]))
        moved[:, np.any(np.abs(moved) > reach, axis=0)] = np.nan  # 3D axes do not clip
        sphere_local.set_data_3d(*moved)
        for off, trail, tip in fingers_local:
            trail.set_data_3d(off[: i + 1, 0], off[: i + 1, 1], off[: i + 1, 2])
            tip.set_data_3d([off[i, 0]], [off[i, 1]], [off[i, 2]])
        cursor(i)

    return fig, update
