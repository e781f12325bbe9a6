"""One agent's navigation function over a plane at one instant, the others frozen.

End effector i: φ_i of (3.2) over (x, y) at its own heading θ_i(T), the other agents at their
simulated poses, so the picture is the slice of the field its controller descends. A finger:
φ_i of (3.8) with the constraint (5.1) over the plane of its hand (2D), or in 3D over the plane
through the hand that holds the cone's axis and the fingertip. φ is evaluated by the package's
own field functions, vmapped over the grid, and −∇φ (its direction, from the well-scaled bracket
``∇γ − (γ/k)∇ log B`` of :mod:`dualarm.fields.logspace`) gives the streamlines.

Colour: at large k, φ is 1 to machine precision away from the goal, so the picture uses
``ψ = log10(−ln φ) = log10(softplus(log B − k log γ) / k)``, computed in log space without ever
forming φ, and colours by rank (the quantile of φ over the grid): equal colour steps are equal
shares of the plane, and contours are level sets of φ.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np
from matplotlib import patheffects

from dualarm.config import apply_settings
from dualarm.errors import ScenarioError
from dualarm.fields.dipolar import agent_goals, field_parts
from dualarm.fields.holonomic import finger_parts
from dualarm.fields.network import agent_parts
from dualarm.viz.common import (
    finger_outline,
    scenario_drawing,
    sector_bounds,
    sector_outline,
)
from dualarm.viz.network import edge_regions, require_2d
from dualarm.viz.network import extent as network_extent
from dualarm.viz.network import network as network_system
from dualarm.viz.obstacle_outlines import circle_tuples, obstacle_extent, shape_outlines

SUFFIXES = (".png", ".pdf", ".svg")


@dataclass
class FieldSlice:
    """φ of one agent on a regular grid ``u`` × ``v`` of a plane, with what to draw on it."""

    agent: str
    time: float
    u: np.ndarray  # (nu,)
    v: np.ndarray  # (nv,)
    psi: np.ndarray  # (nv, nu) log10(−ln φ); NaN where φ is undefined
    descent: np.ndarray  # (nv, nu, 2) unit direction of −∇φ in the plane
    labels: tuple[str, str] = ("x (m)", "y (m)")
    position: np.ndarray | None = None  # the agent (u, v)
    heading: float | None = None
    goal: np.ndarray | None = None  # (u, v, θ) or (u, v)
    pseudo_line: np.ndarray | None = None  # (2, 2) ends of the H_nh minimum line (3.3)
    circles: list[tuple[float, float, float]] = field(default_factory=list)  # obstacles
    shapes: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)  # other obstacles
    others: list[tuple[float, float, float, str]] = field(default_factory=list)  # frozen agents
    outlines: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)  # allowed regions
    hand: tuple[float, float, float] | None = None  # a finger's hand (u, v, heading)
    note: str = ""

    def phi_rank(self) -> np.ndarray:
        """The quantile of φ over the grid, in [0, 1] (NaN outside the feasible set)."""
        return rank_of(-self.psi)


def psi_from_parts(gamma: np.ndarray, log_b: np.ndarray, k: float) -> np.ndarray:
    """``log10(−ln φ)`` for ``φ = γ/(γ^k + B)^(1/k)``, from γ and log B, NaN where undefined."""
    with np.errstate(divide="ignore", invalid="ignore"):
        z = log_b - k * np.log(gamma)
        log_softplus = np.where(
            z > 30, np.log(np.abs(z)) + np.log1p(np.exp(-np.abs(z)) / np.abs(z)), 0.0
        )
        mid = (z <= 30) & (z >= -30)
        log_softplus = np.where(mid, np.log(np.log1p(np.exp(np.clip(z, -30, 30)))), log_softplus)
        log_softplus = np.where(z < -30, z, log_softplus)
        psi = (log_softplus - np.log(k)) / np.log(10.0)
    return np.where(np.isfinite(gamma) & np.isfinite(log_b), psi, np.nan)


def rank_of(values: np.ndarray) -> np.ndarray:
    out = np.full(values.shape, np.nan)
    ok = np.isfinite(values)
    if ok.sum() > 1:
        order = np.argsort(np.argsort(values[ok]))
        out[ok] = order / (ok.sum() - 1)
    return out


# ------------------------------------------------------------------------------- grids
@jax.jit
def _dipolar_grid(sys, P, i, pts):
    theta = P[i, 2]

    def parts(xy):
        return field_parts(sys, P.at[i].set(jnp.array([xy[0], xy[1], theta])), i)

    vals = jax.vmap(parts)(pts)
    jac = jax.vmap(jax.jacfwd(parts))(pts)  # (n, 2, 2)
    bracket = jac[:, 0, :] - (vals[:, 0] / sys.k[i])[:, None] * jac[:, 1, :]
    return vals, bracket


@jax.jit
def _finger_grid(fs, j, q0, R0, origin, E, pts):
    def parts(uv):
        return finger_parts(fs, origin + uv @ E - q0, R0, j)

    vals = jax.vmap(parts)(pts)
    jac = jax.vmap(jax.jacfwd(parts))(pts)
    bracket = jac[:, 0, :] - (vals[:, 0] / fs.k[j])[:, None] * jac[:, 1, :]
    return vals, bracket


def _grid(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    U, V = np.meshgrid(u, v)
    return np.stack([U.ravel(), V.ravel()], axis=1)


def _finish(vals, bracket, k, nu, nv):
    vals, bracket = np.asarray(vals), np.asarray(bracket)
    psi = psi_from_parts(vals[:, 0], vals[:, 1], k).reshape(nv, nu)
    norm = np.linalg.norm(bracket, axis=1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        descent = -bracket / norm
    descent[~np.isfinite(psi.ravel())] = np.nan
    return psi, descent.reshape(nv, nu, 2)


# ------------------------------------------------------------------------------- networks
@jax.jit
def _network_grid(net, q, i, pts):
    def parts(xy):
        gamma, log_g = agent_parts(net, q.at[i].set(xy), q)
        return jnp.stack([gamma[i], log_g[i]])

    vals = jax.vmap(parts)(pts)
    jac = jax.vmap(jax.jacfwd(parts))(pts)
    bracket = jac[:, 0, :] - (vals[:, 0] / net.k[i])[:, None] * jac[:, 1, :]
    return vals, bracket


def network_slice(sc, q: np.ndarray, q_all: np.ndarray, agent: str, t: float, n: int = 160):
    """φ of network agent ``agent`` (3.8) over the plane, every other row of ``q`` (N, 2)
    frozen; the goal is the minimiser of its γ (3.9) given them, the mean of ``q_j + c_ij``."""
    require_2d(sc)
    net = network_system(sc)
    names = sc.names
    i = names.index(agent)
    mine = np.flatnonzero(np.asarray(net.src) == i)
    if len(mine) == 0:
        has = sorted({names[int(s)] for s in np.asarray(net.src)})
        raise ScenarioError("--agent", f"{agent!r} has no neighbours, so no φ; choose one of {has}")
    (x0, x1), (y0, y1) = network_extent(q_all, net)
    nu = n
    nv = max(8, int(round(n * (y1 - y0) / (x1 - x0))))
    u, v = np.linspace(x0, x1, nu), np.linspace(y0, y1, nv)
    vals, bracket = _network_grid(net, jnp.asarray(q), i, jnp.asarray(_grid(u, v)))
    psi, descent = _finish(vals, bracket, float(net.k[i]), nu, nv)
    offsets = np.asarray(net.offset)
    dst = np.asarray(net.dst)
    goal = np.mean([q[dst[e]] + offsets[e] for e in mine], axis=0)
    reach = 2.0 * max(x1 - x0, y1 - y0)
    outlines = [o for e in mine for o in edge_regions(net, q, int(e), reach)]
    neighbours = {int(dst[e]) for e in mine}
    hand = sc.hand.name if sc.hand else None
    others = [
        (
            float(q[j, 0]),
            float(q[j, 1]),
            float("nan"),
            f"{name}{', neighbour' if j in neighbours else ''}",
        )
        for j, name in enumerate(names)
        if j != i and name != hand
    ]
    hand_mark = None
    if sc.hand:
        h = names.index(hand)
        hand_mark = (float(q[h, 0]), float(q[h, 1]), float(sc.hand.heading))
    return FieldSlice(
        agent=agent,
        time=t,
        u=u,
        v=v,
        psi=psi,
        descent=descent,
        position=q[i].copy(),
        goal=goal,
        others=others,
        outlines=outlines,
        hand=hand_mark,
        note="the other agents frozen; blue: its edges' allowed regions; grey: φ undefined",
    )


# ------------------------------------------------------------------------------- agents
def agent_names(sc) -> list[str]:
    """Whose fields can be drawn: the scenario's drawing (its kind's) says."""
    return scenario_drawing(sc).agent_names(sc)


def check_agent(sc, agent: str) -> None:
    names = agent_names(sc)
    if agent not in names:
        raise ScenarioError("--agent", f"{agent!r} is not an agent here; choose one of {names}")


def time_index(traj, t: float) -> int:
    times = traj.data.time.values
    if not times[0] - 1e-9 <= t <= times[-1] + 1e-9:
        raise ScenarioError(
            "--time", f"{t:g} s is outside the run (0 … {times[-1]:.4g} s); pick a time inside it"
        )
    return int(np.argmin(np.abs(times - t)))


def arm_extent(sc, traj=None) -> tuple[np.ndarray, np.ndarray]:
    """A square-ish box holding the paths (or starts and goals), the obstacles and a margin."""
    xs: list | np.ndarray  # the pieces, then joined
    ys: list | np.ndarray
    if traj is not None:
        d = traj.data
        xs = [d.x.values.ravel(), d.goal_x.values.ravel()]
        ys = [d.y.values.ravel(), d.goal_y.values.ravel()]
    else:
        xs = [[a.start[0] for a in sc.agents] + [a.goal[0] for a in sc.agents if a.goal]]
        ys = [[a.start[1] for a in sc.agents] + [a.goal[1] for a in sc.agents if a.goal]]
    ox, oy = obstacle_extent(sc.obstacles)
    xs, ys = np.concatenate(xs + ox), np.concatenate(ys + oy)
    span = max(np.ptp(xs), np.ptp(ys), 1e-3)
    pad = 0.1 * span
    return np.array([xs.min() - pad, xs.max() + pad]), np.array([ys.min() - pad, ys.max() + pad])


def arm_slice(sc, P: np.ndarray, i: int, name: str, t: float, extent, n: int = 160) -> FieldSlice:
    from dualarm.end_effectors.assemble import assemble_system

    sys = assemble_system(sc)
    (x0, x1), (y0, y1) = extent
    nu = n
    nv = max(8, int(round(n * (y1 - y0) / (x1 - x0))))
    u, v = np.linspace(x0, x1, nu), np.linspace(y0, y1, nv)
    vals, bracket = _dipolar_grid(sys, jnp.asarray(P), i, jnp.asarray(_grid(u, v)))
    psi, descent = _finish(vals, bracket, float(sys.k[i]), nu, nv)
    goal = np.asarray(agent_goals(sys, jnp.asarray(P)))[i]
    along = np.array([-np.sin(goal[2]), np.cos(goal[2])])
    reach = 2.0 * max(x1 - x0, y1 - y0)
    line = np.stack([goal[:2] - reach * along, goal[:2] + reach * along])
    others = [
        (float(P[j, 0]), float(P[j, 1]), float(P[j, 2]), a.name)
        for j, a in enumerate(sc.agents)
        if j != i
    ]
    return FieldSlice(
        agent=name,
        time=t,
        u=u,
        v=v,
        psi=psi,
        descent=descent,
        position=P[i, :2].copy(),
        heading=float(P[i, 2]),
        goal=goal,
        pseudo_line=line,
        circles=[t[:3] for t in circle_tuples(sc.obstacles)],
        shapes=[(xs, ys) for xs, ys, _ in shape_outlines(sc.obstacles)],
        others=others,
        note=f"slice at the agent's heading θ = {P[i, 2]:.3f} rad; the others frozen",
    )


def finger_slice(
    fsc,
    j: int,
    name: str,
    t: float,
    q0,
    R0,
    position,
    n: int = 160,
    heading: float = 0.0,
    hand_frame: bool = False,
) -> FieldSlice:
    """φ of finger j of a hand at (q0, R0) whose tip is at world ``position``; in 2D drawn in
    world axes, or with ``hand_frame`` in the hand's (x forward), where a moving hand's
    allowed region stands still."""
    from dualarm.fingers.run import finger_system

    fs = finger_system(fsc)
    f = fsc.fingers[j]
    q0, R0, position = (np.asarray(a, float) for a in (q0, R0, position))
    reach = 1.15 * f.d_max
    if q0.shape[0] == 2 and hand_frame:
        origin, E = q0, R0.T  # rows: the hand's axes in world coordinates
        u = v = np.linspace(-reach, reach, n)
        lo, hi = sector_bounds(f)
        outline = finger_outline((0.0, 0.0), 0.0, f)
        goal = np.asarray(f.goal, float)
        labels = ("x in the hand frame, forward (m)", "y in the hand frame (m)")
        pos_uv = R0.T @ (position - q0)
        shapes = [o.outline() for o in fsc.obstacles]
        note = "in the hand frame; grey: outside the allowed region"
        heading = 0.0
    elif q0.shape[0] == 2:
        origin, E = np.zeros(2), np.eye(2)
        u = np.linspace(q0[0] - reach, q0[0] + reach, n)
        v = np.linspace(q0[1] - reach, q0[1] + reach, n)
        lo, hi = sector_bounds(f)
        outline = finger_outline(q0, heading, f)
        goal = q0 + R0 @ np.asarray(f.goal, float)
        pos_uv, labels = position, ("x (m)", "y (m)")
        shapes = [q0 + o.outline() @ R0.T for o in fsc.obstacles]
        note = "grey: outside the allowed region, where φ is undefined"
    else:  # the plane through the hand holding the cone's axis and the fingertip
        e1 = R0 @ (np.asarray(f.axis, float) / np.linalg.norm(f.axis))
        r = position - q0
        e2 = r - (r @ e1) * e1
        if np.linalg.norm(e2) < 1e-9 * max(np.linalg.norm(r), 1e-12):  # type: ignore[operator]
            e2 = np.cross(e1, [1.0, 0, 0] if abs(e1[0]) < 0.9 else [0, 1.0, 0])
        e2 /= np.linalg.norm(e2)
        origin, E = q0, np.stack([e1, e2])
        u, v = np.linspace(-0.15 * reach, reach, n), np.linspace(-reach, reach, n)
        outline = sector_outline((0.0, 0.0), 0.0, -f.span, f.span, f.d_min, f.d_max)
        g = R0 @ np.asarray(f.goal, float)
        goal, pos_uv = np.array([g @ e1, g @ e2]), np.array([r @ e1, r @ e2])
        labels = ("along the cone axis (m)", "across, towards the fingertip (m)")
        shapes = []  # the obstacles' cut by this plane is not drawn (their φ = NaN is grey)
        note = "plane through the hand holding the cone axis and the fingertip; goal projected"
    pos_hand = q0 if q0.shape[0] == 2 and not hand_frame else np.zeros(2)
    vals, bracket = _finger_grid(
        fs,
        j,
        jnp.asarray(q0),
        jnp.asarray(R0),
        jnp.asarray(origin),
        jnp.asarray(E),
        jnp.asarray(_grid(u, v)),
    )
    psi, descent = _finish(vals, bracket, float(fs.k[j]), len(u), len(v))
    return FieldSlice(
        agent=name,
        time=t,
        u=u,
        v=v,
        psi=psi,
        descent=descent,
        labels=labels,
        position=pos_uv,
        goal=goal,
        outlines=[outline],
        shapes=[(w[:, 0], w[:, 1]) for w in shapes],
        hand=(float(pos_hand[0]), float(pos_hand[1]), heading),
        note=note,
    )


def rotation_2d(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def slice_at(
    sc, traj, agent: str, t: float, n: int = 160, extent=None, hand_frame: bool = False
) -> FieldSlice:
    """The field of ``agent`` at time ``t`` (``traj`` None means t = 0, from the starts)."""
    apply_settings()
    k = time_index(traj, t) if traj is not None else None
    if traj is not None:
        t = float(traj.data.time.values[k])
    return scenario_drawing(sc).field_slice(sc, traj, k, agent, t, n, extent, hand_frame)


def finger_field_slice(sc, traj, k: int | None, agent: str, t: float, n: int) -> FieldSlice:
    """A finger of a hand (kind fingers): its field in the hand's sector."""
    j = [f.name for f in sc.fingers].index(agent)
    q0, R0 = np.asarray(sc.hand.position, float), sc.hand.rotation()
    if traj is None:
        pos = q0 + R0 @ np.asarray(sc.fingers[j].start, float)
    else:
        pos = traj.data.position.isel(time=k).sel(finger=agent).values
    return finger_slice(sc, j, agent, t, q0, R0, pos, n, heading=sc.hand.heading)


def network_field_slice(sc, traj, k: int | None, agent: str, t: float, n: int) -> FieldSlice:
    """An agent of a neighbour network, the others where they are at ``k``."""
    if traj is None:
        q, q_all = sc.positions(), sc.positions()[None]
    else:
        q_all = traj.data.position.values
        q = q_all[k]
    return network_slice(sc, q, q_all, agent, t, n)


def arm_field_slice(
    sc, arms, traj, k: int | None, agent: str, t: float, n: int, extent, hand_frame: bool,
    fingers_3d: bool = False,
) -> FieldSlice:  # fmt: skip
    """An end effector of ``arms``, or (a grasp ``sc``) a finger named ``hand.finger`` — in
    the plane, or (``fingers_3d``) in its hand's frame as the run placed the object."""
    from dualarm.end_effectors.assemble import initial_poses

    if traj is None:
        P = initial_poses(arms)
    else:
        d = traj.data.isel(time=k)
        P = np.stack([d.x.values, d.y.values, d.theta.values], axis=1)
    names = [a.name for a in arms.agents]
    if agent in names:
        ext = extent if extent is not None else arm_extent(arms, traj)
        return arm_slice(arms, P, names.index(agent), agent, t, ext, n)
    hand_name, finger_name = agent.split(".", 1)
    h = [hd.agent for hd in sc.hands].index(hand_name)
    j = [f.name for f in sc.hands[h].fingers].index(finger_name)
    pose = P[names.index(hand_name)]
    if fingers_3d:  # in the hand's frame, the object placed as the run placed it
        if traj is None:
            raise ScenarioError("--time", "a grasp3d finger's field needs the run; use --time > 0")
        last = traj.data.isel(time=-1).sel(agent=hand_name)
        fsc = sc.finger_scenario(h, np.array([float(last.x), float(last.y), float(last.theta)]))
        off = traj.data.finger_offset.isel(time=k).sel(finger=agent).values
        fsl = finger_slice(fsc, j, agent, t, np.zeros(3), np.eye(3), off, n)
        fsl.note = f"{hand_name}'s hand frame: " + fsl.note
        return fsl
    final = traj.data.isel(time=-1).sel(agent=hand_name) if traj is not None else None
    fsc = sc.finger_scenario(
        h, None if final is None else np.array([float(final.x), float(final.y), float(final.theta)])
    )
    if traj is None:
        pos = pose[:2] + rotation_2d(pose[2]) @ np.asarray(fsc.fingers[j].start, float)
    else:
        pos = traj.data.finger_position.isel(time=k).sel(finger=agent).values
    R = rotation_2d(pose[2])
    return finger_slice(fsc, j, agent, t, pose[:2], R, pos, n, pose[2], hand_frame)


# ------------------------------------------------------------------------------- picture
def _phi_label(psi: float) -> str:
    """A colour-bar tick: φ itself, ``1−1e-05`` close to 1, ``≈ 1`` within round-off of it
    (a tick reading ``1−3.9e-27`` told the reader nothing the picture needs)."""
    x = 10.0**psi  # −ln φ
    phi = np.exp(-x)
    if phi < 0.99:
        return f"{phi:.3g}"
    gap = -np.expm1(-x)
    return "≈ 1" if gap < 1e-12 else f"1−{gap:.0e}"


def plot_field(fsl: FieldSlice, path: str | Path | None = None, title: str | None = None):
    """φ of one agent over a plane (:class:`FieldSlice`), drawn; written to ``path``."""
    fig, ax = _field_background(fsl)
    _field_obstacles(ax, fsl)
    _field_others(ax, fsl)
    _field_marks(ax, fsl)
    _field_frame(ax, fsl, title)
    from dualarm.viz.plot import finish_figure

    return finish_figure(fig, path)


def _field_background(fsl: FieldSlice):
    """The figure: φ's rank as colours, its level lines, −∇φ streamlines, the colour bar."""
    rank = fsl.phi_rank()
    ratio = np.ptp(fsl.v) / max(np.ptp(fsl.u), 1e-12)
    fig, ax = plt.subplots(figsize=(7.6, float(np.clip(1.3 + 5.6 * ratio, 3.6, 8.0))))
    ax.set_facecolor("0.86")
    mesh = ax.pcolormesh(fsl.u, fsl.v, rank, cmap="viridis", shading="auto", vmin=0, vmax=1)
    if np.isfinite(rank).sum() > 16:
        ax.contour(
            fsl.u,
            fsl.v,
            rank,
            levels=np.linspace(0.05, 0.95, 10),
            colors="white",
            linewidths=0.4,
            alpha=0.7,
        )
        du = np.ma.masked_invalid(fsl.descent[..., 0])
        dv = np.ma.masked_invalid(fsl.descent[..., 1])
        density = float(np.clip(len(fsl.u) / 100, 0.5, 1.2))  # a coarse grid: fewer lines
        ax.streamplot(
            fsl.u, fsl.v, du, dv, color="0.95", density=density, linewidth=0.6, arrowsize=0.7
        )
    ok = np.sort(fsl.psi[np.isfinite(fsl.psi)])[::-1]  # increasing φ
    from mpl_toolkits.axes_grid1 import make_axes_locatable

    bar = fig.colorbar(mesh, cax=make_axes_locatable(ax).append_axes("right", "4%", pad=0.12))
    if ok.size:
        qs = np.array([0, 0.25, 0.5, 0.75, 1.0])
        bar.set_ticks(qs)  # type: ignore[arg-type]  # any array of floats; the stubs say Sequence
        bar.set_ticklabels([_phi_label(ok[int(q * (ok.size - 1))]) for q in qs])
    bar.set_label(f"φ_{fsl.agent} (colour = its rank over the picture)", fontsize=8)
    return fig, ax


def _field_obstacles(ax, fsl: FieldSlice) -> None:
    """Obstacles drawn over the field (φ is undefined inside them)."""
    for k, (cx, cy, r) in enumerate(fsl.circles):
        label = "obstacle (inside: φ undefined)" if k == 0 else None
        ax.add_patch(plt.Circle((cx, cy), r, fc="0.86", ec="blue", lw=1.5, label=label, zorder=2))
    for k, (xs, ys) in enumerate(fsl.shapes):
        label = "obstacle (inside: φ undefined)" if k == 0 and not fsl.circles else None
        ax.fill(xs, ys, fc="0.86", ec="blue", lw=1.5, label=label, zorder=2)


def _field_others(ax, fsl: FieldSlice) -> None:
    """The other agents, frozen where they are, with their headings; the regions' outlines."""
    for x, y, th, name in fsl.others:
        ax.plot(x, y, "o", color="darkorange", ms=6)
        if np.isfinite(th):
            ax.quiver(
                x,
                y,
                np.cos(th),
                np.sin(th),
                color="darkorange",
                angles="xy",
                scale_units="xy",
                scale=1 / (0.05 * max(np.ptp(fsl.u), np.ptp(fsl.v))),
                width=0.004,
            )
        ax.annotate(
            f"{name} (frozen)",
            (x, y),
            fontsize=7,
            xytext=(-10, -14),
            ha="right",
            textcoords="offset points",
            color="darkorange",
            # a dark outline: legible on the dark and the light parts of the field alike
            path_effects=[patheffects.withStroke(linewidth=2.0, foreground="black")],
        )
    for xs, ys in fsl.outlines:
        ax.plot(xs, ys, "b-", lw=1.2)


def _field_marks(ax, fsl: FieldSlice) -> None:
    """The hand, the pseudo-obstacle's line, the goal and the agent itself."""
    span = max(np.ptp(fsl.u), np.ptp(fsl.v))
    if fsl.hand is not None:
        hx, hy, hth = fsl.hand
        ax.quiver(
            hx,
            hy,
            np.cos(hth),
            np.sin(hth),
            color="blue",
            angles="xy",
            scale_units="xy",
            scale=1 / (0.15 * span),
            width=0.006,
            label="hand",
        )
    if fsl.pseudo_line is not None:
        ax.plot(*fsl.pseudo_line.T, "k--", lw=1, label="pseudo-obstacle H_nh minimum (3.3)")
    if fsl.goal is not None:
        ax.plot(fsl.goal[0], fsl.goal[1], "x", color="blue", ms=10, mew=2.5, label="goal")
        if len(fsl.goal) == 3:
            ax.quiver(
                fsl.goal[0],
                fsl.goal[1],
                np.cos(fsl.goal[2]),
                np.sin(fsl.goal[2]),
                color="blue",
                angles="xy",
                scale_units="xy",
                scale=1 / (0.06 * span),
                width=0.005,
            )
    if fsl.position is not None:
        ax.plot(*fsl.position, "o", color="red", ms=7, mec="white", label=fsl.agent)
        if fsl.heading is not None:
            ax.quiver(
                fsl.position[0],
                fsl.position[1],
                np.cos(fsl.heading),
                np.sin(fsl.heading),
                color="red",
                angles="xy",
                scale_units="xy",
                scale=1 / (0.07 * span),
                width=0.006,
            )


def _field_frame(ax, fsl: FieldSlice, title: str | None) -> None:
    """Limits, equal aspect, axis labels, the legend below the picture, the title."""
    ax.set_xlim(fsl.u[0], fsl.u[-1])
    ax.set_ylim(fsl.v[0], fsl.v[-1])
    ax.set_aspect("equal")
    ax.set_xlabel(fsl.labels[0])
    ax.set_ylabel(fsl.labels[1])
    if not fsl.circles:  # grey where φ is undefined: outside the allowed region
        ax.add_patch(plt.Rectangle((0, 0), 0, 0, fc="0.86", ec="none", label="φ undefined"))
    # the legend beside the picture, so it hides no label or region
    ax.legend(loc="upper left", bbox_to_anchor=(0.0, -0.13), fontsize=7, ncol=3, frameon=False)
    ax.set_title(
        (title or f"φ of {fsl.agent} at t = {fsl.time:.3g} s, with −∇φ streamlines")
        + f"\n{fsl.note}",
        fontsize=10,
    )


__all__ = ["FieldSlice", "plot_field", "slice_at"]
