"""Agents with general neighbour sets under the law (5.2): the consensus and connectivity
examples of Chapter 5, in 2D or 3D."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from dualarm.network.model import NetworkScenario
from dualarm.network.run import (
    EXTENDED,
    NetworkTrajectory,
    run_network_rows,
    simulate_network,
)
from dualarm.run_summary import run_summary_lines
from dualarm.scenario_kind import ScenarioKind, SweepColumns, register_kind


class Network(ScenarioKind):
    name = "network"
    model = NetworkScenario
    required_variables = ("position", "V")
    sweepable = True

    def bodies(self, scenario: NetworkScenario) -> tuple[int, int]:
        return len(scenario.agents), 0

    def summary_lines(self, summary) -> list[str]:
        return run_summary_lines(summary)

    def simulate(self, scenario: NetworkScenario, progress=None, **options: Any):
        return simulate_network(scenario, progress=progress)

    def trajectory_class(self) -> type[NetworkTrajectory]:
        return NetworkTrajectory

    def sweep_rows(self, scenarios, chunk_size, law, options):
        return run_network_rows(scenarios, chunk_size)

    def sweep_columns(self, base: NetworkScenario, column) -> SweepColumns:
        edges = [f"{e.agent}->{e.neighbour}" for _, e in base.all_edges()]
        kinds = list(EXTENDED) if base.constraint == "extended" else ["distance"]
        agents = base.names
        margin = column("min_margin", (3,))[:, : len(kinds)]
        variables = {
            "min_margin": (("run", "constraint"), margin),
            "final": (("run", "agent", "axis"), column("final", (len(agents), base.dim))),
        }
        coords = {"edge": edges, "constraint": kinds, "agent": agents}
        coords["axis"] = ["x", "y", "z"][: base.dim]
        return SweepColumns("edge", edges, variables, coords)

    def check_drawable(self, scenario: NetworkScenario) -> None:
        from dualarm.viz.network import require_2d

        require_2d(scenario)

    def drawing(self, traj):
        from dualarm.viz.drawings import NetworkDrawing

        return NetworkDrawing()

    def scenario_drawing(self, scenario):
        return self.drawing(None)

    # the drawing modules load matplotlib / plotly: imported when a picture is asked for
    def plot(self, traj, path: str | Path | None = None, **kwargs: Any):
        from dualarm.viz.plot_network import plot_network

        return plot_network(traj, path, **kwargs)

    def animate(self, traj, path: str | Path, **kwargs: Any):
        from dualarm.viz.animate import animate

        return animate(traj, path, **kwargs)

    def view(self, traj, path: str | Path, **kwargs: Any):
        from dualarm.viz.view import write_view

        return write_view(traj, path, **kwargs)


register_kind(Network())
