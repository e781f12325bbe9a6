"""One self-contained interactive page (plotly, with plotly.js inline: no server, works offline).

Left: the run played back with a time slider (agents with their headings, trails, obstacles,
fingers' allowed regions; 3D scenes rotate with the mouse). Right: the field of one agent at
the current time (precomputed at a bounded number of instants; the slider shows the nearest
one), V(t) and the constraint margins with a cursor. Below: the run's facts and the scenario.
The page records its state in ``document.body.dataset`` (``frame``, ``time``, ``fieldTime``).
"""

from __future__ import annotations

import html
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dualarm.errors import ScenarioError
from dualarm.extras import require
from dualarm.outputs import write_text_atomic
from dualarm.viz.common import (
    FINGER_COLOURS,
    agent_colour,
    check_output,
    drawing_of,
    finger_outline,
    frame_indices,
    grasp_finger_colour,
    obstacle_tables,
    obstacles,
    scenario_of,
    sector_bounds,
)
from dualarm.viz.obstacle_outlines import shape_outlines
from dualarm.viz.outlines import cone_lines

if TYPE_CHECKING:
    from dualarm.viz.field import FieldSlice

SUFFIXES = (".html", ".htm")
DIV_ID = "dualarm-plot"
TRAIL_POINTS = 300


class Page:
    """A written page; shows itself inline in Jupyter (``_repr_html_``, an iframe)."""

    def __init__(self, path: Path, frames: int, agent: str):
        self.path, self.frames, self.agent = path, frames, agent

    @property
    def size_mb(self) -> float:
        return self.path.stat().st_size / 1e6

    def _repr_html_(self) -> str:
        doc = html.escape(self.path.read_text(encoding="utf-8"), quote=True)
        return f'<iframe srcdoc="{doc}" style="width:100%;height:780px;border:0"></iframe>'

    def __repr__(self) -> str:
        return f"<Page {self.path} {self.frames} frames, field of {self.agent}>"


def _circle(cx, cy, r, n=60):
    a = np.linspace(0, 2 * np.pi, n)
    return cx + r * np.cos(a), cy + r * np.sin(a)


def _heading_deg(theta: np.ndarray) -> np.ndarray:
    """plotly's marker angle: degrees clockwise from up."""
    return 90.0 - np.degrees(theta)


def _f32(a) -> np.ndarray:
    return np.asarray(a, dtype=np.float32)


@dataclass
class PageBuilder:
    """The page's figure while it is built: ``add`` puts a trace on it, and a trace with
    ``frame_data(n, k)`` (frame n shows record k) is updated by every frame."""

    fig: Any
    idx: np.ndarray  # the record each frame shows
    sub: np.ndarray  # the records the trails are drawn through
    dynamic: list[int] = field(default_factory=list)  # trace indices the frames update
    per_frame: list[list] = field(default_factory=list)  # per frame, data dicts for `dynamic`

    def __post_init__(self) -> None:
        self.per_frame = [[] for _ in self.idx]

    def add(self, trace, row: int = 1, col: int = 1, frame_data=None) -> None:
        self.fig.add_trace(trace, row=row, col=col)
        if frame_data is not None:
            self.dynamic.append(len(self.fig.data) - 1)
            for n, k in enumerate(self.idx):
                self.per_frame[n].append({"type": trace.type, **frame_data(n, int(k))})

    def upto(self, k: int) -> np.ndarray:
        """The trail's records up to record ``k``."""
        return np.append(self.sub[self.sub < k], k)


def write_view(
    traj,
    path: str | Path,
    *,
    agent: str | None = None,
    frames: int = 80,
    field_times: int = 12,
    field_resolution: int = 50,
) -> Page:
    """Write the page for ``traj`` to ``path``; ``agent`` picks whose field is shown."""
    require("plotly", "view")
    from plotly.subplots import make_subplots

    from dualarm.viz.field import agent_names, check_agent

    path = Path(path)
    check_output(path, SUFFIXES)
    if not 2 <= frames <= 400:
        raise ScenarioError("--frames", "must be between 2 and 400")
    if not 1 <= field_times <= 60:
        raise ScenarioError("--field-times", "must be between 1 and 60")
    sc = scenario_of(traj)
    drawing = drawing_of(traj)
    agent = agent or agent_names(sc)[0]
    check_agent(sc, agent)
    d = traj.data
    t = d.time.values
    idx = frame_indices(t, frames)
    three_d = drawing.three_d(sc)
    drawing.check(sc)

    fig = make_subplots(
        rows=3,
        cols=2,
        column_widths=[0.56, 0.44],
        row_heights=[0.5, 0.25, 0.25],
        specs=[
            [{"type": "scene" if three_d else "xy", "rowspan": 3}, {"type": "xy"}],
            [None, {"type": "xy"}],
            [None, {"type": "xy"}],
        ],
        subplot_titles=("run", f"φ of {agent} (colour: rank of φ)", "V(t)", "margins"),
        horizontal_spacing=0.07,
        vertical_spacing=0.11,
    )
    sub = np.unique(np.linspace(0, len(t) - 1, min(TRAIL_POINTS, len(t))).astype(int))
    b = PageBuilder(fig, idx, sub)
    drawing.view_scene(b, traj, sc, d, three_d)
    field_t = _field_panel(b, traj, sc, drawing, agent, field_times, field_resolution)
    _time_panels(b, traj, drawing)
    _animation_controls(b, traj, three_d)
    times = [float(t[k]) for k in idx]
    script = _PAGE_SCRIPT.replace("TIMES", json.dumps(times)).replace(
        "FIELD_T", json.dumps(field_t)
    )
    body = fig.to_html(
        include_plotlyjs=True,
        full_html=False,
        div_id=DIV_ID,
        post_script=script,
        auto_play=False,
        config={"responsive": True},
    )
    write_text_atomic(path, _page(traj, body))
    return Page(path, len(idx), agent)


def arm_view_scene(b: PageBuilder, traj, sc, d, with_fingers: bool) -> None:
    """The end effectors (and, ``with_fingers``, a grasp's fingertips with their sectors) in
    the plane."""
    import plotly.graph_objects as go

    for cx, cy, r, name in obstacles(traj):
        xs, ys = _circle(cx, cy, r)
        b.add(go.Scatter(x=xs, y=ys, mode="lines", line={"color": "blue"}, name=name))
    for xs, ys, name in shape_outlines(obstacle_tables(traj)):
        b.add(go.Scatter(x=xs, y=ys, mode="lines", line={"color": "blue"}, name=name))
    x, y, th = d.x.values, d.y.values, d.theta.values
    for j, name in enumerate(traj.agents):
        c = agent_colour(j)
        b.add(
            go.Scatter(
                x=_f32(x[b.sub, j]),
                y=_f32(y[b.sub, j]),
                mode="lines",
                opacity=0.2,
                line={"color": c, "width": 1},
                showlegend=False,
                hoverinfo="skip",
            )
        )
        b.add(
            go.Scatter(mode="lines", line={"color": c, "width": 2}, showlegend=False),
            frame_data=lambda n, k, j=j: {"x": _f32(x[b.upto(k), j]), "y": _f32(y[b.upto(k), j])},
        )
        b.add(
            go.Scatter(
                mode="markers", name=name, marker={"symbol": "arrow", "size": 16, "color": c}
            ),
            frame_data=lambda n, k, j=j: {
                "x": [x[k, j]],
                "y": [y[k, j]],
                "marker": {"angle": [float(_heading_deg(th[k, j]))]},
            },
        )
        gx, gy = d.goal_x.values[:, j], d.goal_y.values[:, j]
        b.add(
            go.Scatter(
                mode="markers",
                marker={"symbol": "x", "color": "blue", "size": 9},
                showlegend=False,
                hoverinfo="skip",
            ),
            frame_data=lambda n, k, gx=gx, gy=gy: {"x": [gx[k]], "y": [gy[k]]},
        )
    if with_fingers:
        for h, hand in enumerate(sc.hands):
            pose = d.sel(agent=hand.agent)
            hx, hy, hth = pose.x.values, pose.y.values, pose.theta.values
            for j, f in enumerate(hand.fingers):
                c = grasp_finger_colour(h, j)
                lo, hi = sector_bounds(f)
                p = d.finger_position.sel(finger=f"{hand.agent}.{f.name}").values

                def outline(n, k, hx=hx, hy=hy, hth=hth, lo=lo, hi=hi, f=f):
                    xs, ys = finger_outline((hx[k], hy[k]), hth[k], f, 24)
                    return {"x": _f32(xs), "y": _f32(ys)}

                b.add(
                    go.Scatter(
                        mode="lines",
                        line={"color": "blue", "width": 1},
                        showlegend=False,
                        hoverinfo="skip",
                    ),
                    frame_data=outline,
                )
                b.add(
                    go.Scatter(
                        mode="markers",
                        marker={"color": c, "size": 7},
                        name=f"{hand.agent}.{f.name}",
                    ),
                    frame_data=lambda n, k, p=p: {"x": [p[k, 0]], "y": [p[k, 1]]},
                )
    b.fig.update_xaxes(title_text="x", row=1, col=1)
    b.fig.update_yaxes(title_text="y", scaleanchor="x", scaleratio=1, row=1, col=1)


def _field_panel(
    b: PageBuilder, traj, sc, drawing, agent: str, field_times: int, resolution: int
) -> list[float]:
    """φ of ``agent`` at ``field_times`` frames, coloured by rank; returns the field's time
    shown at every frame."""
    slices, ranks, nearest = _field_slices(b, traj, sc, drawing, agent, field_times, resolution)
    _field_heat(b, slices, ranks, nearest)
    _field_overlays(b, slices, nearest)
    first = slices[0]
    b.fig.update_xaxes(range=[first.u[0], first.u[-1]], title_text=first.labels[0], row=1, col=2)
    b.fig.update_yaxes(range=[first.v[0], first.v[-1]], title_text=first.labels[1], row=1, col=2)
    field_axes = b.fig.get_subplot(1, 2)
    b.fig.update_yaxes(scaleanchor=field_axes.yaxis.anchor, scaleratio=1, row=1, col=2)
    return [float(slices[m].time) for m in nearest]


def _field_slices(b: PageBuilder, traj, sc, drawing, agent: str, field_times: int, resolution: int):
    """The field at ``field_times`` of the page's frames, its ranks pooled over all of them
    (one colour scale), and the slice nearest in time to every frame."""
    from dualarm.viz.field import arm_extent, rank_of, slice_at

    t = traj.data.time.values
    keys = np.unique(
        b.idx[np.linspace(0, len(b.idx) - 1, min(field_times, len(b.idx))).astype(int)]
    )
    arms = drawing.field_arms(sc)
    extent = None
    if arms is not None and agent in [a.name for a in arms.agents]:
        extent = arm_extent(arms, traj)
    # a grasp's finger: drawn in its hand's frame
    moving_hand = drawing.fingers_in_hand_frame and extent is None
    slices = [
        slice_at(sc, traj, agent, float(t[k]), resolution, extent, hand_frame=moving_hand)
        for k in keys
    ]
    pooled = rank_of(-np.concatenate([s.psi.ravel() for s in slices]))
    sizes = np.cumsum([0] + [s.psi.size for s in slices])
    ranks = [
        pooled[lo:hi].reshape(s.psi.shape)
        for lo, hi, s in zip(sizes[:-1], sizes[1:], slices, strict=True)
    ]
    nearest = [int(np.argmin(np.abs(t[keys] - t[k]))) for k in b.idx]

    return slices, ranks, nearest


def _field_heat(
    b: PageBuilder, slices: list[FieldSlice], ranks: list[np.ndarray], nearest: list[int]
) -> None:
    """The rank of φ as a heat map that follows the frames."""
    import plotly.graph_objects as go

    def heat(n, k):
        s, z = slices[nearest[n]], ranks[nearest[n]]
        return {
            "x": _f32(s.u),
            "y": _f32(s.v),
            "z": np.where(np.isfinite(z), z, np.nan).astype(np.float32),
        }

    b.add(
        go.Heatmap(
            colorscale="Viridis",
            zmin=0,
            zmax=1,
            showscale=True,
            colorbar={"len": 0.45, "y": 0.78, "x": 1.0, "title": {"text": "rank φ"}},
        ),
        row=1,
        col=2,
        frame_data=heat,
    )


def _field_overlays(b: PageBuilder, slices: list[FieldSlice], nearest: list[int]) -> None:
    """Obstacles, the pseudo-obstacle's line, the regions' outlines, the goal and the agent."""
    import plotly.graph_objects as go

    first = slices[0]
    for cx, cy, r in first.circles:
        xs, ys = _circle(cx, cy, r)
        b.add(go.Scatter(x=xs, y=ys, mode="lines", line={"color": "blue"}, showlegend=False), 1, 2)
    for xs, ys in first.shapes:
        b.add(go.Scatter(x=xs, y=ys, mode="lines", line={"color": "blue"}, showlegend=False), 1, 2)
    if first.pseudo_line is not None:
        b.add(
            go.Scatter(
                mode="lines",
                line={"color": "black", "dash": "dash", "width": 1},
                name="H_nh minimum (3.3)",
            ),
            1,
            2,
            frame_data=lambda n, k: {
                # every slice has one where the first has
                "x": slices[nearest[n]].pseudo_line[:, 0],  # type: ignore[index]
                "y": slices[nearest[n]].pseudo_line[:, 1],  # type: ignore[index]
            },
        )
    if first.outlines:
        b.add(
            go.Scatter(mode="lines", line={"color": "blue", "width": 1.5}, showlegend=False),
            1,
            2,
            frame_data=lambda n, k: dict(
                zip("xy", _joined(slices[nearest[n]].outlines), strict=True)
            ),
        )
    b.add(
        go.Scatter(
            mode="markers", marker={"symbol": "x", "color": "blue", "size": 10}, showlegend=False
        ),
        1,
        2,
        frame_data=lambda n, k: {
            # every slice builder sets goal and position
            "x": [slices[nearest[n]].goal[0]],  # type: ignore[index]
            "y": [slices[nearest[n]].goal[1]],  # type: ignore[index]
        },
    )
    b.add(
        go.Scatter(
            mode="markers",
            marker={"color": "red", "size": 9, "line": {"color": "white", "width": 1}},
            showlegend=False,
        ),
        1,
        2,
        frame_data=lambda n, k: {
            "x": [slices[nearest[n]].position[0]],  # type: ignore[index]
            "y": [slices[nearest[n]].position[1]],  # type: ignore[index]
        },
    )


def _time_panels(b: PageBuilder, traj, drawing) -> None:
    """V(t) and the margins (clearances, finger or edge margins) with a cursor at the frame."""
    import plotly.graph_objects as go

    d = traj.data
    t = d.time.values
    b.add(
        go.Scatter(
            x=_f32(t[b.sub]),
            y=_f32(np.maximum(d.V.values[b.sub], 1e-300)),
            mode="lines",
            line={"color": "black"},
            name="V",
        ),
        2,
        2,
    )
    b.fig.update_yaxes(type="log", title_text="V = Σφ", row=2, col=2)
    vmin, vmax = float(np.nanmin(np.maximum(d.V.values, 1e-300))), float(np.nanmax(d.V.values))
    b.add(
        go.Scatter(mode="lines", line={"color": "red"}, showlegend=False),
        2,
        2,
        frame_data=lambda n, k: {"x": [t[k], t[k]], "y": [vmin, vmax]},
    )
    lo_m, hi_m = np.inf, -np.inf
    for label, series, colour in drawing.margins(traj):
        b.add(
            go.Scatter(
                x=_f32(t[b.sub]),
                y=_f32(series[b.sub]),
                mode="lines",
                name=label,
                line={"color": colour, "width": 1},
            ),
            3,
            2,
        )
        lo_m, hi_m = min(lo_m, float(np.nanmin(series))), max(hi_m, float(np.nanmax(series)))
    b.add(
        go.Scatter(mode="lines", line={"color": "red"}, showlegend=False),
        3,
        2,
        frame_data=lambda n, k: {"x": [t[k], t[k]], "y": [lo_m if lo_m > 0 else 0.0, hi_m]},
    )
    b.fig.update_xaxes(title_text="t (s)", row=3, col=2)
    if lo_m > 0:  # clearances span decades
        b.fig.update_yaxes(type="log", row=3, col=2)


def _animation_controls(b: PageBuilder, traj, three_d: bool) -> None:
    """The frames, the time slider and the play / pause buttons."""
    import plotly.graph_objects as go

    d = traj.data
    t = d.time.values
    b.fig.frames = [
        go.Frame(name=str(n), data=b.per_frame[n], traces=b.dynamic) for n in range(len(b.idx))
    ]
    for trace_index, data in zip(b.dynamic, b.per_frame[0], strict=True):
        b.fig.data[trace_index].update(data)
    anim = {
        "mode": "immediate",
        "frame": {"duration": 0, "redraw": True},
        "transition": {"duration": 0},
    }
    b.fig.update_layout(
        height=860,
        margin={"l": 50, "r": 30, "t": 60, "b": 150},
        title=f"{d.attrs['scenario']}: {traj.reason} at t = {t[-1]:.4g} s",
        legend={"orientation": "h", "y": -0.22, "font": {"size": 10}},
        sliders=[
            {
                "active": 0,
                "currentvalue": {"prefix": "t = ", "suffix": " s"},
                "pad": {"t": 40},
                "steps": [
                    {
                        "label": f"{t[k]:.3f}",
                        "method": "animate",
                        "value": str(n),
                        "args": [[str(n)], anim],
                    }
                    for n, k in enumerate(b.idx)
                ],
            }
        ],
        updatemenus=[
            {
                "type": "buttons",
                "direction": "left",
                "x": 0.0,
                "y": -0.02,
                "xanchor": "right",
                "buttons": [
                    {
                        "label": "▶",
                        "method": "animate",
                        "args": [
                            None,
                            {
                                **anim,
                                "frame": {"duration": 80, "redraw": True},
                                "fromcurrent": True,
                            },
                        ],
                    },
                    {"label": "❚❚", "method": "animate", "args": [[None], anim]},
                ],
            }
        ],
    )
    if three_d:
        b.fig.update_scenes(aspectmode="data", row=1, col=1)


def finger_view_scene(fig, add, sc, d, upto, three_d: bool) -> None:
    import plotly.graph_objects as go

    q0 = np.asarray(sc.hand.position, float)
    R0 = sc.hand.rotation()
    pos = d.position.values
    for o in sc.obstacles:  # obstacle shapes, hand frame → world (3D: in the hand's plane)
        flat = o.outline()
        w = q0 + (flat if not three_d else np.column_stack([flat, np.zeros(len(flat))])) @ R0.T
        line = {"color": "blue"}
        if three_d:
            add(go.Scatter3d(x=w[:, 0], y=w[:, 1], z=w[:, 2], mode="lines", line=line, name=o.name))
        else:
            add(go.Scatter(x=w[:, 0], y=w[:, 1], mode="lines", line=line, name=o.name))
    for j, f in enumerate(sc.fingers):
        c = FINGER_COLOURS[j % len(FINGER_COLOURS)]
        goal = q0 + R0 @ np.asarray(f.goal, float)
        if three_d:
            xs, ys, zs = cone_lines(q0, R0, f)
            add(
                go.Scatter3d(
                    x=xs,
                    y=ys,
                    z=zs,
                    mode="lines",
                    line={"color": "blue", "width": 2},
                    name="allowed region",
                    hoverinfo="skip",
                )
            )
            add(
                go.Scatter3d(
                    x=[goal[0]],
                    y=[goal[1]],
                    z=[goal[2]],
                    mode="markers",
                    marker={"symbol": "x", "color": "blue", "size": 5},
                    name="goal",
                )
            )
            add(
                go.Scatter3d(mode="lines", line={"color": c, "width": 5}, name=f.name),
                frame_data=lambda n, k, j=j: {
                    "x": pos[upto(k), j, 0],
                    "y": pos[upto(k), j, 1],
                    "z": pos[upto(k), j, 2],
                },
            )
            add(
                go.Scatter3d(mode="markers", marker={"color": c, "size": 5}, showlegend=False),
                frame_data=lambda n, k, j=j: {
                    "x": [pos[k, j, 0]],
                    "y": [pos[k, j, 1]],
                    "z": [pos[k, j, 2]],
                },
            )
        else:
            lo, hi = sector_bounds(f)
            xs, ys = finger_outline(q0, sc.hand.heading, f)
            add(go.Scatter(x=xs, y=ys, mode="lines", line={"color": "blue"}, showlegend=False))
            add(
                go.Scatter(
                    x=[goal[0]],
                    y=[goal[1]],
                    mode="markers",
                    showlegend=False,
                    marker={"symbol": "x", "color": "blue", "size": 10},
                )
            )
            add(
                go.Scatter(mode="lines", line={"color": c, "width": 2}, showlegend=False),
                frame_data=lambda n, k, j=j: {"x": pos[upto(k), j, 0], "y": pos[upto(k), j, 1]},
            )
            add(
                go.Scatter(mode="markers", marker={"color": c, "size": 10}, name=f.name),
                frame_data=lambda n, k, j=j: {"x": [pos[k, j, 0]], "y": [pos[k, j, 1]]},
            )
    if not three_d:
        fig.update_yaxes(scaleanchor="x", scaleratio=1, row=1, col=1)


def _joined(outlines) -> tuple[np.ndarray, np.ndarray]:
    """Outlines as one polyline, NaN (a gap for plotly) between them."""
    xs = np.concatenate([np.append(np.asarray(o[0], float), np.nan) for o in outlines])
    ys = np.concatenate([np.append(np.asarray(o[1], float), np.nan) for o in outlines])
    return _f32(xs), _f32(ys)


def finger_margins(traj):
    """Each finger's smallest constraint margin over time (kind fingers)."""
    d = traj.data
    for j, name in enumerate(traj.agents):
        yield name, d.margin.sel(finger=name).min("constraint").values, FINGER_COLOURS[j % 6]


def edge_margins(traj):
    """Each neighbour edge's smallest margin over time (a network)."""
    d = traj.data
    names = list(d.agent.values)
    for e, edge in enumerate(d.edge.values):
        j = names.index(str(d.edge_agent.values[e]))
        yield str(edge), d.margin.isel(edge=e).min("constraint").values, agent_colour(j)


def clearance_margins(traj, with_fingers: bool):
    """The end effectors' smallest clearance, and (``with_fingers``) a grasp's fingers'
    margins."""
    d = traj.data
    yield "min clearance", d.min_clearance.values, "black"
    if with_fingers:
        for j, name in enumerate(d.finger.values):
            yield (
                str(name),
                d.finger_margin.sel(finger=name).min("constraint").values,
                FINGER_COLOURS[j % 6],
            )


_PAGE_SCRIPT = """
(function () {
  const gd = document.getElementById('{plot_id}');
  const times = TIMES, fieldTimes = FIELD_T;
  const readout = document.getElementById('readout');
  function show(name) {
    const k = Number(name);
    if (!Number.isInteger(k) || k < 0 || k >= times.length) return;
    document.body.dataset.frame = String(k);
    document.body.dataset.time = String(times[k]);
    document.body.dataset.fieldTime = String(fieldTimes[k]);
    readout.textContent = 'frame ' + k + ' of ' + times.length + ': t = ' + times[k].toFixed(3) +
      ' s; field drawn at t = ' + fieldTimes[k].toFixed(3) + ' s';
  }
  gd.on('plotly_sliderchange', function (e) { show(e.step.value); });
  gd.on('plotly_animatingframe', function (e) { show(e.name); });
  show(0);
  document.body.dataset.ready = '1';
})();
"""


def _page(traj, body: str) -> str:
    d = traj.data
    s = traj.summary()
    facts = {
        k: s[k]
        for k in (
            "scenario",
            "kind",
            "law",
            "solver",
            "reason",
            "t_final",
            "steps",
            "V_initial",
            "V_final",
            "min_clearance",
        )
        if k in s
    }
    rows = "".join(
        f"<tr><th>{html.escape(str(k))}</th><td>{html.escape(_fmt(v))}</td></tr>"
        for k, v in facts.items()
    )
    toml = d.attrs.get("grasp_toml", d.attrs["scenario_toml"])
    title = html.escape(f"dualarm: {d.attrs['scenario']}")
    desc = html.escape(str(d.attrs.get("description", "")))
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{title}</title>
<style>
body {{ font-family: sans-serif; margin: 12px 20px; }}
#readout {{ font-family: monospace; margin: 4px 0 10px; }}
table {{ border-collapse: collapse; margin-right: 30px; }}
th, td {{ text-align: left; padding: 2px 8px; border-bottom: 1px solid #ddd; font-size: 13px; }}
pre {{ background: #f6f6f6; padding: 8px; font-size: 12px; max-height: 420px; overflow: auto; }}
.row {{ display: flex; flex-wrap: wrap; align-items: flex-start; gap: 20px; }}
</style></head>
<body>
<h2>{title}</h2><p>{desc}</p>
<div id="readout"></div>
{body}
<div class="row">
<div><h3>The run</h3><table>{rows}</table></div>
<div style="flex:1;min-width:320px"><h3>The scenario (parameters)</h3>
<pre>{html.escape(toml)}</pre></div>
</div>
</body></html>
"""


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)
