"""A scenario kind as a user writes one, outside the package: exponential decay x' = −r x.

It is the smallest kind that runs through everything the command line asks of a kind: a
validated model, a run record with its own summary, a figure, and sweep rows. Loaded by the
tests with ``dualarm --plugin tests/plugin_examples/demo_kind.py run decay.toml …``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import Field

from dualarm.extend import (
    CONVERGED,
    TIME_LIMIT,
    RunRecord,
    ScenarioError,
    ScenarioKind,
    StrictModel,
    SweepColumns,
    register_kind,
)


class DecayScenario(StrictModel):
    kind: Literal["decay"]
    name: str = "decay"
    description: str = ""
    start: float = Field(gt=0)
    rate: float = Field(default=1.0, gt=0)
    t_max: float = Field(default=5.0, gt=0)
    tolerance: float = Field(default=1e-2, gt=0)


def decay(sc: DecayScenario) -> tuple[np.ndarray, np.ndarray, str]:
    """x(t) until it falls below the tolerance or t_max."""
    t_end = min(sc.t_max, np.log(sc.start / sc.tolerance) / sc.rate)
    reason = "converged" if t_end < sc.t_max else "time_limit"
    t = np.linspace(0.0, max(t_end, 0.0), 101)
    return t, sc.start * np.exp(-sc.rate * t), reason


class DecayRecord(RunRecord):
    def summary(self) -> dict[str, Any]:
        return {**super().summary(), "x_final": float(self.data["x"].values[-1])}


class Decay(ScenarioKind):
    name = "decay"
    model = DecayScenario
    required_variables = ("x",)
    sweepable = True

    def solver(self, scenario: DecayScenario):
        return None  # no [solver] table: nothing to estimate

    def t_max(self, scenario: DecayScenario) -> float:
        return scenario.t_max

    def simulate(self, scenario: DecayScenario, progress=None, **options: Any) -> DecayRecord:
        import xarray as xr

        t, x, reason = decay(scenario)
        toml = (
            f"kind = 'decay'\nname = '{scenario.name}'\nstart = {scenario.start}\n"
            f"rate = {scenario.rate}\nt_max = {scenario.t_max}\n"
            f"tolerance = {scenario.tolerance}\n"
        )
        data = xr.Dataset(
            {"x": ("time", x)},
            coords={"time": t},
            attrs={"kind": self.name, "scenario": scenario.name, "reason": reason,
                   "scenario_toml": toml},
        )  # fmt: skip
        if progress is not None:
            progress(float(t[-1]), scenario.t_max)
        return DecayRecord(data)

    def trajectory_class(self) -> type[DecayRecord]:
        return DecayRecord

    def summary_lines(self, summary) -> list[str]:
        return [
            f"{summary['scenario']}: {summary['reason']} at t = {summary['t_final']:.3g} s",
            f"x: {summary['x_final']:.3g}",
        ]

    def plot(self, traj: DecayRecord, path: str | Path | None = None, **kwargs: Any):
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5, 3))
        ax.semilogy(traj.data["time"], traj.data["x"])
        ax.set(xlabel="t (s)", ylabel="x", title=f"{traj.summary()['scenario']}: x' = −r x")
        fig.tight_layout()
        if path is not None:
            fig.savefig(path, dpi=80)
            plt.close(fig)
        return fig

    def check_sweep(self, law, evaluation, random_starts) -> None:
        if random_starts is not None:
            raise ScenarioError("--random-starts", "a decay has no agents to place")

    def sweep_rows(self, scenarios, chunk_size, law, options):
        runs = [decay(s) if s is not None else None for s in scenarios]
        ok = [r for r in runs if r is not None]
        fill = ok[0]
        runs = [r if r is not None else fill for r in runs]
        return {
            "status": np.array([CONVERGED if r[2] == "converged" else TIME_LIMIT for r in runs]),
            "t_final": np.array([r[0][-1] for r in runs]),
            "steps": np.array([len(r[0]) - 1 for r in runs]),
            "position_error": np.array([[r[1][-1]] for r in runs]),
        }

    def sweep_columns(self, base: DecayScenario, column) -> SweepColumns:
        return SweepColumns("state", ["x"], {}, {"state": ["x"]})


register_kind(Decay())
