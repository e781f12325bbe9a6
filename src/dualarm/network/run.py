"""Simulating a `kind = "network"` scenario under the law (5.2), and its trajectory."""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr

from dualarm import executables
from dualarm.driver import drive, padded_rows, record_rows, segment_plan
from dualarm.errors import ScenarioError
from dualarm.fields.network import (
    Network,
    edge_factors,
    edge_margins,
    navigation_functions,
)
from dualarm.fingers.run import margin_run_summary
from dualarm.laws.gradient import network_velocities
from dualarm.network.system import edge_errors, network_of
from dualarm.rows import pad_rows, stack_trees
from dualarm.scenario_files import scenario_to_toml
from dualarm.solvers import REASONS, StepControl, integrate
from dualarm.trajectory import RunRecord, finite_or_none

EXTENDED = ("max_distance", "min_distance", "angle")


@functools.lru_cache(maxsize=16)
def network_segment_runner(max_records: int):
    """One segment of a network's run under (5.2): ``run(net, q0, control, t0, t_end, dt0,
    position_tol)``; ``vmap`` it for a batch. A step that would leave {every edge factor > 0}
    is refused and retried shorter; the monitor is the smallest margin of each constraint."""

    def run(net, q0, control, t0, t_end, dt0, position_tol):
        return integrate(
            lambda q: network_velocities(net, q),
            q0,
            control,
            t0=t0,
            t_end=t_end,
            dt0=dt0,
            method="rk4",
            max_records=max_records,
            stop=lambda q: jnp.all(edge_errors(net, q) <= position_tol),
            feasible=lambda q: jnp.all(edge_factors(net, q, q) > 0),
            monitor=lambda q: jnp.min(edge_margins(net, q), axis=0, initial=jnp.inf),
        )

    return jax.jit(run)


@jax.jit
def _diagnostics(net: Network, states: jax.Array):
    """φ, margins and edge errors over the whole record buffer (one shape: one compile)."""

    def one(q):
        return navigation_functions(net, q, q), edge_margins(net, q), edge_errors(net, q)

    return jax.vmap(one)(states)


def simulate_network(sc, progress=None) -> NetworkTrajectory:
    """A network under (5.2), through the driver every kind shares."""
    net = network_of(sc)
    s = sc.solver
    control = StepControl.from_settings(s)
    plan = segment_plan(s, progress)
    runner = network_segment_runner(plan.max_records)
    tol = np.array(sc.stop.position_tol)

    def call(q, budget, t0, t_end, dt, context):
        return executables.call(
            "network-segment", runner, (plan.max_records,), net, q, budget, t0, t_end, dt, tol
        )

    run = drive(call, np.asarray(sc.positions(), dtype=float), control, s, plan, progress)
    n = len(run.times)
    states = padded_rows(run.states, record_rows(s))  # one diagnostics compile per shape
    phi, marg, err = (np.asarray(a)[:n] for a in _diagnostics(net, jnp.asarray(states)))
    return NetworkTrajectory.build(
        sc,
        net,
        run.times,
        run.states,
        phi,
        marg,
        err,
        "interrupted" if run.interrupted else REASONS[run.status],
        run.steps,
        run.wall_s,
        rejected=run.rejected,
    )


class NetworkTrajectory(RunRecord):
    """``position`` over (time, agent, axis), ``phi`` (time, agent), per edge ``margin``
    (time, edge, constraint) and ``edge_error`` (time, edge)."""

    def position_error(self) -> xr.DataArray:
        """(time, edge): each edge's formation error ``‖q_i − q_j − c_ij‖`` (zero at the
        formation; a network's agents have no fixed goals)."""
        return self.data.edge_error.rename("position_error")

    def heading_error(self) -> xr.DataArray:
        raise ScenarioError("heading_error", "network agents are holonomic points: no heading")

    @classmethod
    def build(
        cls, sc, net, times, q, phi, marg, err, reason, steps, wall, rejected: int = 0
    ) -> NetworkTrajectory:
        edges = [e for _, e in sc.all_edges()]
        kinds = list(EXTENDED) if sc.constraint == "extended" else ["distance"]
        data = xr.Dataset(
            {
                "position": (("time", "agent", "axis"), q),
                "phi": (("time", "agent"), phi),
                "V": ("time", phi.sum(axis=1)),
                "margin": (("time", "edge", "constraint"), marg[..., : len(kinds)]),
                "edge_error": (("time", "edge"), err),
                "edge_agent": (("edge",), np.array([e.agent for e in edges])),
                "edge_neighbour": (("edge",), np.array([e.neighbour for e in edges])),
                "edge_offset": (("edge", "axis"), np.asarray(net.offset)),
            },
            coords={
                "time": times,
                "agent": sc.names,
                "axis": ["x", "y", "z"][: q.shape[-1]],
                "edge": [f"{e.agent}->{e.neighbour}" for e in edges],
                "constraint": kinds,
            },
            attrs={
                "scenario": sc.name,
                "description": sc.description,
                "kind": "network",
                "law": f"gradient (5.2), {'(5.1)' if kinds != ['distance'] else '(3.10)'}",
                "angles": sc.angles,
                "solver": "rk4",
                "reason": reason,
                "steps": steps,
                "rejected_steps": rejected,
                "wall_s": wall,
                "position_tol": sc.stop.position_tol,
                "hand": sc.hand.name if sc.hand else "",
                "scenario_toml": scenario_to_toml(sc),
            },
        )
        return cls(data)

    def goals(self) -> np.ndarray:
        """Each agent's (3.9) minimiser given its neighbours' final positions: the mean of
        ``q_j + c_ij`` over its edges (its own position where it has none)."""
        d = self.data
        last = d.position.isel(time=-1)
        goal = last.values.copy()
        names = list(d.agent.values)
        for i, name in enumerate(names):
            mine = np.flatnonzero(d.edge_agent.values == name)
            if len(mine):
                targets = [
                    last.sel(agent=str(d.edge_neighbour.values[e])).values + d.edge_offset.values[e]
                    for e in mine
                ]
                goal[i] = np.mean(targets, axis=0)
        return goal

    def summary(self) -> dict[str, Any]:
        d = self.data
        last = d.isel(time=-1)
        goal = self.goals()
        agents = []
        for i, name in enumerate(self.agents):
            final = last.position.sel(agent=name).values
            agents.append(
                {
                    "name": name,
                    "final": final.tolist(),
                    "goal": goal[i].tolist(),
                    "position_error": float(np.linalg.norm(final - goal[i])),
                    "heading_error": None,
                }
            )
        kinds = [str(c) for c in d.constraint.values]
        low = d.margin.min("time")
        edges = [
            {
                "agent": str(d.edge_agent.values[e]),
                "neighbour": str(d.edge_neighbour.values[e]),
                "final_error": float(last.edge_error.values[e]),
                "min_margin": {
                    c: finite_or_none(low.isel(edge=e).sel(constraint=c)) for c in kinds
                },
            }
            for e in range(d.sizes["edge"])
        ]
        return {
            **margin_run_summary(self, "network"),
            "angles": d.attrs["angles"],
            "max_edge_error": float(last.edge_error.max()) if d.sizes["edge"] else 0.0,
            "agents": agents,
            "edges": edges,
        }

    def write_csv(self, path: Path) -> None:
        self.data[["position"]].to_dataframe().reset_index().to_csv(path, index=False)


@functools.lru_cache(maxsize=8)
def batched_network_runner():
    """A network's segment of a single run (:func:`network_segment_runner`), ``vmap``-ped over
    runs, final state only."""
    return jax.jit(jax.vmap(network_segment_runner(2)))


def run_network_rows(scenarios: list, chunk_size: int) -> dict[str, np.ndarray]:
    """A sweep chunk of network rows (None: invalid) as one batch, padded to ``chunk_size``:
    per edge the final formation error ``‖q_i − q_j − c_ij‖``, per constraint the smallest
    margin over the run."""
    first = next(s for s in scenarios if s is not None)

    def shape(sc) -> tuple:
        edges = [(e.agent, e.neighbour) for _, e in sc.all_edges()]
        return (sc.names, edges, sc.dim, sc.constraint)

    for i, s in enumerate(scenarios):
        if s is not None and shape(s) != shape(first):
            raise ScenarioError("--vary", f"row {i} changes the agents, edges or dimension")
    padded = pad_rows(scenarios, chunk_size)
    nets = stack_trees([network_of(s) for s in padded])
    q0 = np.stack([np.asarray(s.positions(), dtype=float) for s in padded])
    control = StepControl.stacked([(s.solver, None) for s in padded])
    tol = np.array([s.stop.position_tol for s in padded])
    zero = np.zeros(len(padded))
    out = batched_network_runner()(nets, q0, control, zero, control.t_max, control.dt, tol)
    errors = np.asarray(jax.vmap(edge_errors)(nets, out.y_final))
    return {
        "status": np.asarray(out.status),
        "t_final": np.asarray(out.t_final),
        "steps": np.asarray(out.steps),
        "position_error": errors,  # (runs, edges)
        "min_margin": np.asarray(out.monitor_min),  # (runs, 3) over the whole run
        "final": np.asarray(out.y_final),
    }
