"""Scenario model for agents with general neighbour sets under the law (5.2): `kind = "network"`.

Agents are single integrators (3.7); each listed edge ``agent → neighbour`` puts the neighbour
in the agent's set N_i with a formation vector ``offset`` (c_ij of (3.9); zero: consensus) and
a constraint: the distance-only (3.10) of Dimarogonas & Johansson (``constraint = "distance"``,
bound ``d``) or the extended (5.1) (``constraint = "extended"``: ``d_min``, ``d_max`` and an
optional angle span). Angles are measured about the hand, which holds still (it has no
neighbours); ``angles`` picks (3.11) ``"sector"`` or (3.12) ``"relative"`` — or
``"neighbours"``: the angle at the agent between the edge's neighbour and a second one
(``reference``), relative positions only, no hand needed. With
``neighbour_radius`` the edges are those of (3.10): every pair closer than it at t = 0.

Validation rejects unknown names, self or repeated edges, keys of the other constraint kind, a
start outside any edge's constraint, and a disconnected graph where ``connected = true``.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field, model_validator

from dualarm.fingers.model import FingerField, Hand, Vector
from dualarm.names import Name
from dualarm.network.system import network_of, start_margins
from dualarm.scenario import (
    Coordinate,
    Distance,
    Flag,
    NonNegativeDistance,
    Number,
    Positive,
    SolverSettings,
    StopRule,
    StrictModel,
)

KINDS = ("max distance", "min distance", "angle")


class NetworkHand(Hand):
    name: Name = "hand"


class NetworkAgent(StrictModel):
    name: Name
    start: Vector = Field(min_length=2, max_length=3)
    center: Number = 0.0  # θ_n,i of (3.11), relative to the hand's heading (2D)


class NetworkEdge(StrictModel):
    agent: str
    neighbour: str
    offset: Vector | None = None  # c_ij, hand frame (world without a hand); default zero
    d: Distance | None = None  # (3.10)
    d_min: NonNegativeDistance = 0.0  # (5.1)
    d_max: Distance | None = None  # (5.1)
    span: Positive | None = None  # (5.1) angle factor; none: no angle constraint
    center: Number = 0.0  # θ_e: the span's centre (2D)
    axis: tuple[Coordinate, Coordinate, Coordinate] = (1.0, 0.0, 0.0)  # 3D: cone axis
    one_sided: Flag = False
    mutual: Flag = False  # also the edge neighbour → agent, with −offset
    # angles = "neighbours": the second neighbour k of the angle at `agent` between
    # `neighbour` and k (relative positions only)
    reference: str | None = None

    def reverse(self) -> NetworkEdge:
        """The edge neighbour → agent bounding the same relative position and angle (an angle
        at the agent between two neighbours is shared already: the reverse edge has none)."""
        offset = None if self.offset is None else [-c for c in self.offset]
        if self.reference is not None:
            update = {"agent": self.neighbour, "neighbour": self.agent, "offset": offset}
            return self.model_copy(update=update | {"mutual": False, "span": None,
                                                    "reference": None})  # fmt: skip
        # |θ_j − θ_i + θ_e| = |θ_i − θ_j − θ_e|; one-sided 0 ≤ θ_i − θ_j − θ_e ≤ dθ becomes
        # 0 ≤ θ_j − θ_i − (−θ_e − dθ) ≤ dθ
        center = -self.center - (self.span or 0.0) if self.one_sided else -self.center
        update = {"agent": self.neighbour, "neighbour": self.agent, "offset": offset}
        return self.model_copy(update=update | {"mutual": False, "center": center})


class NetworkScenario(StrictModel):
    kind: Literal["network"]
    name: Name = "network"
    description: str = ""
    notes: str = ""
    law: Literal["gradient"] = "gradient"
    constraint: Literal["distance", "extended"] = "extended"
    angles: Literal["sector", "relative", "neighbours"] = "sector"
    connected: Flag = False
    neighbour_radius: Positive | None = None
    hand: NetworkHand | None = None
    field: FingerField = FingerField()
    agents: list[NetworkAgent] = Field(min_length=1)
    edges: list[NetworkEdge] = []
    solver: SolverSettings = SolverSettings(dt=1e-2, t_max=20.0, record_dt=0.02, dt_max=1e-2)
    stop: StopRule = StopRule(position_tol=1e-5, heading_tol=1.0)

    # ---- derived ----------------------------------------------------------------------------
    @property
    def dim(self) -> int:
        return self.hand.dim if self.hand else len(self.agents[0].start)

    @property
    def names(self) -> list[str]:
        """Agents then, if any, the hand (the state's row order)."""
        return [a.name for a in self.agents] + ([self.hand.name] if self.hand else [])

    def rotation(self) -> np.ndarray:
        return self.hand.rotation() if self.hand else np.eye(self.dim)

    def positions(self) -> np.ndarray:
        rows = [a.start for a in self.agents] + ([self.hand.position] if self.hand else [])
        return np.array(rows, dtype=float)

    def all_edges(self) -> list[tuple[int, NetworkEdge]]:
        """(index of the listed edge, edge) for every directed edge, generated ones included."""
        if self.neighbour_radius is not None:
            q = self.positions()
            out = []
            for i, a in enumerate(self.agents):
                for j, b in enumerate(self.agents):
                    if i != j and np.linalg.norm(q[i] - q[j]) < self.neighbour_radius:
                        e = NetworkEdge(agent=a.name, neighbour=b.name, d=self.neighbour_radius)
                        out.append((-1, e))
            return out
        out = []
        for n, e in enumerate(self.edges):
            out.append((n, e))
            if e.mutual:
                out.append((n, e.reverse()))
        return out

    def offset(self, e: NetworkEdge) -> np.ndarray:
        c = np.zeros(self.dim) if e.offset is None else np.asarray(e.offset, float)
        return self.rotation() @ c

    # ---- validation -------------------------------------------------------------------------
    @model_validator(mode="after")
    def _consistent(self) -> NetworkScenario:
        dim = self.dim
        for i, a in enumerate(self.agents):
            if len(a.start) != dim:
                raise ValueError(f"agents.{i}.start: has {len(a.start)} coordinates, not {dim}")
        names = self.names
        if len(set(names)) != len(names):
            raise ValueError("agents: names (and the hand's) must be unique")
        if self.neighbour_radius is not None:
            if self.edges:
                raise ValueError("edges: give either edges or neighbour_radius, not both")
            if self.constraint != "distance":
                raise ValueError(
                    'neighbour_radius: is the (3.10) rule; set constraint = "distance"'
                )
        if not self.all_edges():
            where = "neighbour_radius" if self.neighbour_radius is not None else "edges"
            raise ValueError(f"{where}: no agent has a neighbour; nothing would move")
        seen: set[tuple[str, str]] = set()
        for n, e in self.all_edges():
            self._check_edge(n, e, names, seen)
        if self.connected:
            self._check_connected()
        self._check_starts()
        return self

    def _check_edge(self, n: int, e: NetworkEdge, names: list[str], seen: set) -> None:
        where = f"edges.{n}"
        for key in ("agent", "neighbour"):
            if getattr(e, key) not in names:
                raise ValueError(f"{where}.{key}: {getattr(e, key)!r} is not one of {names}")
        hand = self.hand.name if self.hand else None
        if e.agent == hand:
            raise ValueError(f"{where}.agent: the hand has no neighbours (it holds still)")
        if e.agent == e.neighbour:
            raise ValueError(f"{where}.neighbour: an agent is not its own neighbour")
        if (e.agent, e.neighbour) in seen:
            raise ValueError(f"{where}: the edge {e.agent} → {e.neighbour} is given twice")
        seen.add((e.agent, e.neighbour))
        if e.offset is not None and len(e.offset) != self.dim:
            raise ValueError(f"{where}.offset: has {len(e.offset)} coordinates, not {self.dim}")
        c = float(np.linalg.norm(self.offset(e)))
        if self.constraint == "distance":
            for key in ("d_max", "span"):
                if getattr(e, key) is not None:
                    raise ValueError(f'{where}.{key}: belongs to constraint = "extended"')
            if e.d is None:
                raise ValueError(f'{where}.d: required by constraint = "distance" (3.10)')
            if e.d <= c:
                raise ValueError(f"{where}.d: must exceed the offset's length {c:.3g} (3.10)")
            return
        if e.d is not None:
            raise ValueError(f'{where}.d: belongs to constraint = "distance"')
        if e.d_max is None:
            raise ValueError(f'{where}.d_max: required by constraint = "extended" (5.1)')
        if e.d_min >= e.d_max:
            raise ValueError(f"{where}.d_min: must be smaller than d_max")
        self._check_reference(where, e, names)
        if e.span is not None:
            if e.span >= math.pi:
                raise ValueError(f"{where}.span: must be below pi")
            if self.hand is None and self.angles != "neighbours":
                raise ValueError(
                    f"{where}.span: angles are measured about the hand; add [hand], or "
                    'set angles = "neighbours" and give the edge a reference neighbour'
                )
            if self.dim == 3 and e.one_sided:
                raise ValueError(f"{where}.one_sided: only 2D spans can be one-sided")
            if self.dim == 3 and np.linalg.norm(e.axis) == 0:
                raise ValueError(f"{where}.axis: must not be zero")

    def _check_reference(self, where: str, e: NetworkEdge, names: list[str]) -> None:
        """Under angles = "neighbours" an angled edge names the angle's second neighbour."""
        if self.angles != "neighbours":
            if e.reference is not None:
                raise ValueError(f'{where}.reference: belongs to angles = "neighbours"')
            return
        if e.span is None:
            if e.reference is not None:
                raise ValueError(f"{where}.reference: needs a span (the angle it bounds)")
            return
        if e.reference is None:
            raise ValueError(
                f"{where}.reference: an angle at {e.agent!r} needs its second neighbour "
                '(angles = "neighbours": the angle between neighbour and reference)'
            )
        if e.reference not in names:
            raise ValueError(f"{where}.reference: {e.reference!r} is not one of {names}")
        if e.reference in (e.agent, e.neighbour):
            raise ValueError(f"{where}.reference: must differ from the edge's agent and neighbour")

    def _check_connected(self) -> None:
        names = [a.name for a in self.agents]
        edges = [(e.agent, e.neighbour) for _, e in self.all_edges()]
        if self.hand and any(self.hand.name in pair for pair in edges):
            names.append(self.hand.name)
        parent = {n: n for n in names}

        def root(n):
            while parent[n] != n:
                n = parent[n]
            return n

        for a, b in edges:
            parent[root(a)] = root(b)
        groups: dict[str, list[str]] = {}
        for n in names:
            groups.setdefault(root(n), []).append(n)
        if len(groups) > 1:
            parts = " | ".join("{" + ", ".join(g) + "}" for g in groups.values())
            raise ValueError(
                f"edges: connected = true but the neighbour graph falls apart into {parts}; "
                "add edges between the groups or set connected = false"
            )

    def _check_starts(self) -> None:
        margins = start_margins(network_of(self), self.positions())
        for (n, e), m in zip(self.all_edges(), margins, strict=True):
            bad = [k for k, v in zip(KINDS, m, strict=True) if not v > 0]
            if self.constraint == "distance":
                bad = ["distance"] if bad else []
            if bad:
                raise ValueError(
                    f"edges.{n}: agent {e.agent!r} starts outside its constraint with "
                    f"{e.neighbour!r} ({', '.join(bad)}); move the start or relax the bound"
                )
