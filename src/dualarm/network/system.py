"""The arrays of a network scenario (:class:`~dualarm.fields.network.Network`), and the
margins and formation errors computed on them."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from dualarm.fields.network import Network, edge_margins


def network_of(sc) -> Network:
    """The arrays of :class:`Network` for a NetworkScenario (rows: agents, then the hand)."""
    names = sc.names
    edges = [e for _, e in sc.all_edges()]
    n_agents = len(sc.agents)
    R0 = sc.rotation()

    def col(key, default=0.0):
        return np.array(
            [getattr(e, key) if getattr(e, key) is not None else default for e in edges]
        )

    axes = []
    for e in edges:
        a = np.zeros(3)
        if sc.dim == 3:
            a = R0 @ (np.asarray(e.axis, float) / np.linalg.norm(e.axis))
        axes.append(a)
    sector = [a.center if sc.angles == "sector" else 0.0 for a in sc.agents]  # θ_n,i of (3.11)
    has_neighbours = {e.agent for e in edges}
    gains = [sc.field.K if name in has_neighbours else 0.0 for name in names]
    hand_heading = sc.hand.heading if sc.hand else 0.0
    net = Network(
        src=np.array([names.index(e.agent) for e in edges], dtype=np.int32),
        dst=np.array([names.index(e.neighbour) for e in edges], dtype=np.int32),
        offset=np.array([sc.offset(e) for e in edges]).reshape(len(edges), sc.dim),
        extended=np.array(sc.constraint == "extended"),
        d=col("d", 1.0),
        d_min=col("d_min"),
        d_max=col("d_max", 1.0),
        has_angle=np.array([e.span is not None for e in edges], dtype=bool),
        span=col("span"),
        center=col("center"),
        axis=np.array(axes).reshape(len(edges), 3),
        one_sided=np.array([e.one_sided for e in edges], dtype=bool),
        sector_center=np.array(sector + ([0.0] if sc.hand else [])),
        hand=np.array(n_agents if sc.hand else 0, dtype=np.int32),
        hand_heading=np.array(hand_heading),
        k=np.full(len(names), sc.field.k),
        K=np.array(gains, dtype=float),
        ref=None if sc.angles != "neighbours" else np.array(
            [names.index(e.reference or e.neighbour) for e in edges], dtype=np.int32
        ),
    )  # fmt: skip
    return jax.tree.map(jnp.asarray, net)


def start_margins(net: Network, q: np.ndarray) -> np.ndarray:
    """(E, 3) margins at the start (for validation)."""
    if net.src.shape[0] == 0:
        return np.zeros((0, 3))
    return np.asarray(margins_at(net, jnp.asarray(q)))


margins_at = jax.jit(edge_margins)


def edge_errors(net: Network, q: jax.Array) -> jax.Array:
    """‖q_i − q_j − c_ij‖ per edge: zero at the formation."""
    return jnp.linalg.norm(q[net.src] - q[net.dst] - net.offset, axis=-1)
