"""The fingertips of one hand (Chapter 5): holonomic agents under the law (5.3), kept in a
distance band and an angle span of the hand (2D and 3D)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from dualarm.fingers.model import FingerScenario
from dualarm.fingers.run import CONSTRAINTS, FingerTrajectory, run_finger_rows, simulate_fingers
from dualarm.fingers.starts import random_finger_starts
from dualarm.run_summary import run_summary_lines
from dualarm.scenario_kind import ScenarioKind, SweepColumns, register_kind


class Fingers(ScenarioKind):
    name = "fingers"
    model = FingerScenario
    required_variables = ("position", "V")
    sweepable = True
    draws_starts = True

    def bodies(self, scenario: FingerScenario) -> tuple[int, int]:
        return len(scenario.fingers), len(scenario.obstacles)

    def summary_lines(self, summary) -> list[str]:
        return run_summary_lines(summary)

    def simulate(self, scenario: FingerScenario, progress=None, **options: Any):
        return simulate_fingers(scenario, progress=progress)

    def trajectory_class(self) -> type[FingerTrajectory]:
        return FingerTrajectory

    def random_starts(self, scenario: FingerScenario, count: int, seed: int) -> list[dict]:
        return random_finger_starts(scenario, count, seed)

    def sweep_rows(self, scenarios, chunk_size, law, options):
        return run_finger_rows(scenarios, chunk_size)

    def sweep_columns(self, base: FingerScenario, column) -> SweepColumns:
        names = [f.name for f in base.fingers]
        variables = {
            "min_margin": (("run", "constraint"), column("min_margin", (3,))),
            "final_margin": (("run", "constraint"), column("final_margin", (3,))),
            "final": (("run", "finger", "coord"), column("final", (len(names), base.hand.dim))),
        }
        if base.agent == "unicycle":
            variables["final_heading"] = (("run", "finger"), column("final_heading", (len(names),)))
        coords = {"finger": names, "constraint": list(CONSTRAINTS)}
        return SweepColumns("finger", names, variables, coords)

    def drawing(self, traj):
        from dualarm.viz.drawings import FingerDrawing

        return FingerDrawing()

    def scenario_drawing(self, scenario):
        return self.drawing(None)

    # the drawing modules load matplotlib / plotly: imported when a picture is asked for
    def plot(self, traj, path: str | Path | None = None, **kwargs: Any):
        from dualarm.viz.plot_fingers import plot_fingers

        return plot_fingers(traj, path, **kwargs)

    def animate(self, traj, path: str | Path, **kwargs: Any):
        from dualarm.viz.animate import animate

        return animate(traj, path, **kwargs)

    def view(self, traj, path: str | Path, **kwargs: Any):
        from dualarm.viz.view import write_view

        return write_view(traj, path, **kwargs)


register_kind(Fingers())
