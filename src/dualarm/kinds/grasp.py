"""The whole hand: end effectors of Chapter 4 carrying the fingers of Chapter 5 (a grasp)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from dualarm.errors import ScenarioError
from dualarm.fingers.run import CONSTRAINTS
from dualarm.grasp.approach import approach
from dualarm.grasp.model import GraspScenario
from dualarm.grasp.run import run_grasp_rows, simulate_grasp
from dualarm.grasp.trajectory import GraspTrajectory
from dualarm.run_summary import run_summary_lines
from dualarm.scenario import check_feasible_start, check_well_posed
from dualarm.scenario_kind import ScenarioKind, SweepColumns, register_kind


class Grasp(ScenarioKind):
    name = "grasp"
    model = GraspScenario
    scenario_attr = "grasp_toml"
    required_variables = ("x", "y", "theta", "V", "finger_position")
    options = ("law", "solver", "theta_nh")
    sweepable = True

    def expand(self, raw: dict[str, Any]) -> dict[str, Any]:
        return approach(raw) if "approach" in raw else raw  # the grasp made from the object

    def check(self, scenario: GraspScenario) -> None:
        try:  # the end effectors' checks name their own fields: here they sit under [arms]
            check_well_posed(scenario.arms)
            check_feasible_start(scenario.arms)
        except ScenarioError as exc:
            raise ScenarioError(f"arms.{exc.field}", exc.message) from None

    def solver(self, scenario: GraspScenario):
        return scenario.arms.solver

    def bodies(self, scenario: GraspScenario) -> tuple[int, int]:
        """The end effectors carrying their fingers, and the arms' obstacles."""
        fingers = sum(len(h.fingers) for h in scenario.hands)
        return len(scenario.arms.agents) + fingers, len(scenario.arms.obstacles)

    def summary_lines(self, summary) -> list[str]:
        return [*run_summary_lines(summary), grasp_verdict(summary["grasp"])]

    def end_effectors(self, scenario: GraspScenario) -> tuple[Any, str]:
        return scenario.arms, "arms."

    def holds_object(self, scenario: GraspScenario) -> bool:
        return True

    def simulate(self, scenario: GraspScenario, progress=None, **options: Any):
        return simulate_grasp(scenario, progress=progress, **options)

    def trajectory_class(self) -> type[GraspTrajectory]:
        return GraspTrajectory

    def sweep_rows(self, scenarios, chunk_size, law, options):
        return run_grasp_rows(scenarios, law)

    def sweep_columns(self, base: GraspScenario, column) -> SweepColumns:
        hands = [h.agent for h in base.hands]
        variables = {
            "held": (("run",), column("held", fill=False).astype(bool)),
            "fingers_closed": (("run",), column("fingers_closed", fill=False).astype(bool)),
            "hands_t_final": (("run",), column("hands_t_final")),
            "min_margin": (("run", "constraint"), column("min_margin", (len(CONSTRAINTS),))),
            "min_clearance": (("run",), column("min_clearance")),
        }
        coords = {"agent": hands, "constraint": list(CONSTRAINTS)}
        return SweepColumns("agent", hands, variables, coords)

    def owns(self, attrs) -> bool:
        return attrs.get("kind") == self.name or "grasp_toml" in attrs  # older files: no kind

    def drawing(self, traj):
        from dualarm.viz.drawings import Grasp3dDrawing, GraspDrawing

        return Grasp3dDrawing() if traj.data.sizes.get("axis") == 3 else GraspDrawing()

    def scenario_drawing(self, scenario: GraspScenario):
        from dualarm.viz.drawings import Grasp3dDrawing, GraspDrawing

        return Grasp3dDrawing() if scenario.hands[0].dim == 3 else GraspDrawing()

    # the drawing modules load matplotlib / plotly: imported when a picture is asked for
    def plot(self, traj, path: str | Path | None = None, **kwargs: Any):
        if traj.data.sizes["axis"] == 3:
            from dualarm.viz.plot_grasp3d import plot_grasp3d

            return plot_grasp3d(traj, path, **kwargs)
        from dualarm.viz.plot import plot_grasp

        return plot_grasp(traj, path, **kwargs)

    def animate(self, traj, path: str | Path, **kwargs: Any):
        from dualarm.viz.animate import animate

        return animate(traj, path, **kwargs)

    def view(self, traj, path: str | Path, **kwargs: Any):
        from dualarm.viz.view import write_view

        return write_view(traj, path, **kwargs)


def grasp_verdict(g: dict[str, Any]) -> str:
    """The grasp's verdict in words: held or not, and why."""
    held = "held" if g.get("held") else "not held"
    parts = [
        f"hands {'arrived' if g.get('hands_converged') else 'did not arrive'}",
        f"fingers {'closed' if g.get('fingers_closed') else 'did not close'}",
    ]
    if not g.get("fingers_never_inside_object", True):
        parts.append("a fingertip entered the object")
    return f"grasp: the object is {held} ({', '.join(parts)})"


register_kind(Grasp())
