"""The page's scene of a 3D grasp (`grasp3d`): the object's solid (a sphere or a bar), the
hands' paths at
their height and their cone segments moving with them."""

from __future__ import annotations

import numpy as np


def grasp3d_scene(fig, add, sc, d, upto) -> None:
    import plotly.graph_objects as go

    from dualarm.grasp.model import hand_rotation
    from dualarm.grasp.solid import solid
    from dualarm.viz.outlines import capsule_lines, cone_pieces, nan_joined_f32
    from dualarm.viz.plot_grasp3d import HAND_COLOURS

    body = solid(sc.grasped_object())  # a sphere, or a bar in the arms' plane
    xs, ys, zs = nan_joined_f32(capsule_lines(body.a, body.b, body.radius))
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
            cx, cy, cz = nan_joined_f32([cone_pieces(base, R[k], f) for f in hand.fingers])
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
