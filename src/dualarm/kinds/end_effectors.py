"""End-effector agents (Chapter 4): unicycles under a dipolar navigation function and a law.

The default kind (a file without ``kind``). A ``[swarm]`` table expands into agents first.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from dualarm.end_effectors.batch import run_end_effector_rows
from dualarm.end_effectors.enclosure import enclose
from dualarm.end_effectors.run import simulate_end_effectors
from dualarm.end_effectors.swarm import expand_swarm
from dualarm.end_effectors.trajectory import Trajectory
from dualarm.errors import ScenarioError
from dualarm.laws.registry import law_names
from dualarm.run_summary import run_summary_lines
from dualarm.scenario import Scenario, SolverSettings, check_feasible_start, check_well_posed
from dualarm.scenario_kind import ScenarioKind, SweepColumns, register_kind
from dualarm.work import Work, estimate


class EndEffectors(ScenarioKind):
    name = "end_effectors"
    model = Scenario
    required_variables = ("x", "y", "theta", "V")
    options = ("law", "solver", "theta_nh", "evaluation")
    sweepable = True

    def expand(self, raw: dict[str, Any]) -> dict[str, Any]:
        raw = expand_swarm(raw) if "swarm" in raw else raw
        return enclose(raw) if "enclose" in raw else raw  # a formation made from the object

    def check(self, scenario: Scenario) -> None:
        check_well_posed(scenario)
        check_feasible_start(scenario)

    def raw_work(self, raw: dict[str, Any]) -> Work | None:
        """Counted from the table's lists and its [solver] (a swarm's agents are made later)."""
        agents, obstacles = raw.get("agents"), raw.get("obstacles", [])
        if "swarm" in raw or not isinstance(agents, list) or not isinstance(obstacles, list):
            return None
        try:
            solver = SolverSettings.model_validate(raw.get("solver", {}))
        except ValueError:  # validation will name the field
            return None
        return estimate(solver, (len(agents), len(obstacles)))

    def bodies(self, scenario: Scenario) -> tuple[int, int]:
        return len(scenario.agents), len(scenario.obstacles)

    def summary_lines(self, summary) -> list[str]:
        return run_summary_lines(summary)

    def simulate(self, scenario: Scenario, progress=None, **options: Any) -> Trajectory:
        return simulate_end_effectors(scenario, progress=progress, **options)

    def trajectory_class(self) -> type[Trajectory]:
        return Trajectory

    def owns(self, attrs) -> bool:
        return attrs.get("kind", self.name) == self.name and "grasp_toml" not in attrs

    def check_sweep(self, law, evaluation, random_starts) -> None:
        if law is not None and law not in law_names():
            raise ScenarioError("law", f"{law!r} is not one of {', '.join(law_names())}")

    def sweep_rows(self, scenarios, chunk_size, law, options):
        return run_end_effector_rows(scenarios, chunk_size, law, options.get("evaluation"))

    def sweep_columns(self, base: Scenario, column) -> SweepColumns:
        names = [a.name for a in base.agents]
        heading = column("heading_error", (len(names),))
        results = column("evaluation", fill="")  # which arithmetic computed the row (replays)
        variables = {
            "min_clearance": (("run",), column("min_clearance")),
            "cause": (("run",), column("cause", fill="").astype(str)),
            "arrived": (("run",), column("arrived", fill=False).astype(bool)),
            "heading_error": (("run", "agent"), heading),
            "final": (("run", "agent", "pose"), column("final", (len(names), 3))),
            "evaluation": (("run",), np.array([str(e) for e in results])),
            "max_heading_error": (("run",), np.max(heading, axis=1)),
        }
        return SweepColumns(
            "agent", names, variables, {"agent": names, "pose": ["x", "y", "theta"]}
        )

    def end_effectors(self, scenario: Scenario) -> tuple[Scenario, str]:
        return scenario, ""

    def drawing(self, traj):
        from dualarm.viz.drawings import Drawing

        return Drawing()

    def scenario_drawing(self, scenario):
        return self.drawing(None)

    # the drawing modules load matplotlib / plotly: imported when a picture is asked for
    def plot(self, traj: Trajectory, path: str | Path | None = None, **kwargs: Any):
        from dualarm.viz.plot import plot_trajectory

        return plot_trajectory(traj, path, **kwargs)

    def animate(self, traj: Trajectory, path: str | Path, **kwargs: Any):
        from dualarm.viz.animate import animate

        return animate(traj, path, **kwargs)

    def view(self, traj: Trajectory, path: str | Path, **kwargs: Any):
        from dualarm.viz.view import write_view

        return write_view(traj, path, **kwargs)


register_kind(EndEffectors())
