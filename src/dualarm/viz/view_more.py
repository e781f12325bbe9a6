"""The page's scene for the kinds that came after the first three: a `network` run (2D: agents,
the hand, neighbour edges and allowed regions) and a 3D grasp (`grasp3d`: a 3D scene with the
object's sphere, the hands' paths at their height and their cone segments moving with them)."""

from __future__ import annotations

import numpy as np

from dualarm.viz.common import agent_colour


def _joined(pieces) -> list[np.ndarray]:
    """Polylines (tuples of coordinate arrays) as one, NaN between them."""
    dims = len(pieces[0])
    return [
        np.concatenate([np.append(np.asarray(p[a], float), np.nan) for p in pieces]).astype(
            np.float32
        )
        for a in range(dims)
    ]


def network_scene(fig, add, sc, d, upto) -> None:
    import plotly.graph_objects as go

    from dualarm.viz.network import edge_regions, extent, network

    net = network(sc)
    q = d.position.values
    names = list(d.agent.values)
    n_agents = len(sc.agents)
    src, dst = np.asarray(net.src), np.asarray(net.dst)
    hand = int(net.hand) if sc.hand else None
    (x0, x1), (y0, y1) = extent(q, net)
    reach = 2.0 * max(x1 - x0, y1 - y0)
    still = [e for e in range(len(src)) if hand is not None and dst[e] == hand]
    if still:
        xs, ys = _joined([o for e in still for o in edge_regions(net, q[0], e, reach)])
        add(go.Scatter(x=xs, y=ys, mode="lines", line={"color": "blue"}, name="bound to the hand"))
    if hand is not None:
        h = q[0, hand]
        length = 0.08 * max(x1 - x0, y1 - y0)
        tip = h + length * np.array([np.cos(sc.hand.heading), np.sin(sc.hand.heading)])
        add(
            go.Scatter(
                x=[h[0], tip[0]],
                y=[h[1], tip[1]],
                mode="lines+markers",
                line={"color": "blue", "width": 3},
                marker={"size": [6, 0], "color": "blue"},
                name=names[hand],
            )
        )

    def pairs(n, k):
        qi = q[k]
        xs, ys = _joined([(qi[[a, b], 0], qi[[a, b], 1]) for a, b in zip(src, dst, strict=True)])
        return {"x": xs, "y": ys}

    add(
        go.Scatter(mode="lines", line={"color": "grey", "width": 1}, name="neighbour edges"),
        frame_data=pairs,
    )
    for j in range(n_agents):
        c = agent_colour(j)
        mine = [e for e in range(len(src)) if src[e] == j and e not in still]
        if mine:

            def regions(n, k, mine=mine):
                pieces = [o for e in mine for o in edge_regions(net, q[k], e, reach)]
                xs, ys = _joined(pieces)
                return {"x": xs, "y": ys}

            add(
                go.Scatter(
                    mode="lines",
                    line={"color": c, "width": 1},
                    opacity=0.45,
                    showlegend=False,
                    hoverinfo="skip",
                ),
                frame_data=regions,
            )
        add(
            go.Scatter(mode="lines", line={"color": c, "width": 2}, showlegend=False),
            frame_data=lambda n, k, j=j: {"x": q[upto(k), j, 0], "y": q[upto(k), j, 1]},
        )
        add(
            go.Scatter(mode="markers", marker={"color": c, "size": 10}, name=names[j]),
            frame_data=lambda n, k, j=j: {"x": [q[k, j, 0]], "y": [q[k, j, 1]]},
        )
    fig.update_xaxes(range=[x0, x1], title_text="x", row=1, col=1)
    fig.update_yaxes(range=[y0, y1], title_text="y", scaleanchor="x", scaleratio=1, row=1, col=1)


def grasp3d_scene(fig, add, sc, d, upto) -> None:
    import plotly.graph_objects as go

    from dualarm.fingers.plot3d import HAND_COLOURS
    from dualarm.grasp import hand_rotation
    from dualarm.viz.animate_more import _cone_pieces, _sphere_lines

    obstacle = next(o for o in sc.arms.obstacles if o.name == sc.object)
    centre = np.array([*obstacle.center, 0.0])
    xs, ys, zs = _joined(_sphere_lines(centre, obstacle.radius))
    add(
        go.Scatter3d(
            x=xs, y=ys, z=zs, mode="lines", line={"color": "grey", "width": 1}, name=sc.object
        )
    )
    for h, hand in enumerate(sc.hands):
        pose = d.sel(agent=hand.agent)
        x, y, th = pose.x.values, pose.y.values, pose.theta.values
        z = np.full_like(x, hand.height)
        R = hand_rotation(th, hand.pitch, 3)
        c = HAND_COLOURS[h % len(HAND_COLOURS)]
        add(
            go.Scatter3d(mode="lines", line={"color": c, "width": 3}, showlegend=False),
            frame_data=lambda n, k, x=x, y=y, z=z: {
                "x": x[upto(k)],
                "y": y[upto(k)],
                "z": z[upto(k)],
            },
        )
        add(
            go.Scatter3d(mode="markers", marker={"color": c, "size": 4}, name=hand.agent),
            frame_data=lambda n, k, x=x, y=y, z=z: {"x": [x[k]], "y": [y[k]], "z": [z[k]]},
        )

        def cone(n, k, x=x, y=y, z=z, R=R, hand=hand):
            base = np.array([x[k], y[k], z[k]])
            cx, cy, cz = _joined([_cone_pieces(base, R[k], f) for f in hand.fingers])
            return {"x": cx, "y": cy, "z": cz}

        add(
            go.Scatter3d(
                mode="lines",
                line={"color": "blue", "width": 1},
                showlegend=h == 0,
                name="allowed regions",
                hoverinfo="skip",
            ),
            frame_data=cone,
        )
        for f in hand.fingers:
            name = f"{hand.agent}.{f.name}"
            p = d.finger_position.sel(finger=name).values
            add(
                go.Scatter3d(mode="lines", line={"color": "red", "width": 3}, showlegend=False),
                frame_data=lambda n, k, p=p: {
                    "x": p[upto(k), 0],
                    "y": p[upto(k), 1],
                    "z": p[upto(k), 2],
                },
            )
            add(
                go.Scatter3d(mode="markers", marker={"color": "red", "size": 3}, name=name),
                frame_data=lambda n, k, p=p: {"x": [p[k, 0]], "y": [p[k, 1]], "z": [p[k, 2]]},
            )
