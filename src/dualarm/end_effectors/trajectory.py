"""The end effectors' run (Chapter 4) as an xarray Dataset (time × agent × …): poses, goals,
inputs, branches, V and V̇, clearances, the stall diagnosis; its summary and its CSV.

xarray (with pandas and dask, ~0.5 s to import) is loaded only when ``.data`` is first used:
a fresh run keeps its NumPy arrays, and ``summary()`` (``dualarm run --json``) reads them.
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from dualarm.angles import wrap_angle_np
from dualarm.end_effectors.outcome import cause_summary
from dualarm.fields.obstacles import field_order
from dualarm.laws.registry import branch_legend, branch_name
from dualarm.scenario import Scenario
from dualarm.scenario_files import scenario_to_toml
from dualarm.trajectory import Columns, RunRecord, finite_or_none

if TYPE_CHECKING:
    import xarray as xr


class Trajectory(RunRecord):
    """Time series of one run. ``.data`` is the :class:`xarray.Dataset`.

    Variables (dims): ``x, y, theta, goal_x, goal_y, goal_theta, phi, u, omega, branch,
    theta_nh`` (time, agent); ``V, V_dot, min_clearance`` (time); ``clearance``
    (time, agent, other) where ``other`` lists the agents then the obstacles. With cell lists
    (a sensing radius, ``neighbours = "cells"``: many agents) ``clearance`` is (time, agent),
    the nearest sensed agent or obstacle, and ``nearest`` (time, agent) says which (an index
    into ``other``; -1 and an infinite clearance where nothing is within the sensing radius).
    Run facts (reason, law, solver, steps, wall time, the scenario as TOML) are attributes.
    ``Trajectory.load(path)`` reads a saved run of any kind, as its kind's record.
    """

    loads_any_kind: ClassVar[bool] = True

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_run(
        cls,
        *,
        scenario: Scenario,
        law: str,
        solver: str,
        theta_nh: str,
        times: np.ndarray,
        poses: np.ndarray,
        diag: dict[str, np.ndarray],
        reason: str,
        steps: int,
        rejected: int,
        wall_s: float,
        min_clearance_all_steps: float = math.nan,
        evaluation: str = "array",
        stall_causes: list | None = None,
    ) -> Trajectory:
        agents = [a.name for a in scenario.agents]
        others = agents + [o.name for o in field_order(scenario.obstacles)]
        ta = ("time", "agent")
        goal = diag["goal"]
        clearance: dict[str, tuple[str | tuple[str, ...], np.ndarray]]
        if "nearest" in diag:  # per agent (analysis.per_agent_clearance): O(N) per record
            clearance = {
                "clearance": (ta, diag["clearance"]),
                "nearest": (ta, diag["nearest"]),
                "min_clearance": ("time", np.min(diag["clearance"], axis=1)),
            }
        else:
            clearance = {
                "clearance": (("time", "agent", "other"), diag["clearance"]),
                "min_clearance": ("time", np.min(diag["clearance"], axis=(1, 2))),
            }
        columns = Columns(
            {
                "x": (ta, poses[:, :, 0]),
                "y": (ta, poses[:, :, 1]),
                "theta": (ta, poses[:, :, 2]),
                "goal_x": (ta, goal[:, :, 0]),
                "goal_y": (ta, goal[:, :, 1]),
                "goal_theta": (ta, goal[:, :, 2]),
                "phi": (ta, diag["phi"]),
                "u": (ta, diag["u"]),
                "omega": (ta, diag["omega"]),
                "branch": (ta, diag["branch"].astype(np.int8)),
                "theta_nh": (ta, diag["theta_nh"]),
                "V": ("time", diag["V"]),
                "V_dot": ("time", diag["V_dot"]),
                **clearance,
            },
            {"time": times, "agent": agents, "other": others},
            {
                "kind": "end_effectors",
                "scenario": scenario.name,
                "description": scenario.description,
                "law": law,
                "solver": solver,
                "theta_nh": theta_nh,
                "evaluation": evaluation,
                "reason": reason,
                "stall_causes": json.dumps(stall_causes or [None] * len(agents)),
                "steps": int(steps),
                "rejected_steps": int(rejected),
                "wall_s": float(wall_s),
                "min_clearance_all_steps": float(min_clearance_all_steps),
                "position_tol": scenario.stop.position_tol,
                "heading_tol": scenario.stop.heading_tol,
                "scenario_toml": scenario_to_toml(scenario),
                "branch_codes": branch_legend(law),
            },
        )
        return cls(columns)

    # ------------------------------------------------------------------ views
    def _stall_report(self) -> dict[str, Any]:
        """``arrived`` and ``stalled_agents`` (name → cause) of
        :mod:`dualarm.end_effectors.outcome`."""
        text = self._attrs.get("stall_causes")  # older files: none recorded
        causes = json.loads(text) if text else [None] * len(self.agents)
        return cause_summary(self.reason, self.agents, causes)

    @property
    def agents(self) -> list[str]:
        return [str(a) for a in self._values("agent")]

    def position_error(self) -> xr.DataArray:
        d = self.data
        return np.hypot(d.x - d.goal_x, d.y - d.goal_y).rename("position_error")

    def heading_error(self) -> xr.DataArray:
        import xarray as xr

        d = self.data
        return xr.apply_ufunc(wrap_angle_np, d.theta - d.goal_theta)

    def summary(self) -> dict[str, Any]:
        """The run's facts as plain JSON-able values (the ``--json`` output of the CLI)."""
        v, attrs = self._values, self._attrs
        x, y, theta = v("x"), v("y"), v("theta")
        goal_x, goal_y, goal_theta = v("goal_x"), v("goal_y"), v("goal_theta")
        pos_err = np.hypot(x - goal_x, y - goal_y)[-1]
        head_err = np.abs(wrap_angle_np(theta - goal_theta))[-1]
        others = [str(o) for o in v("other")]
        closest_of = _closest_others(v("clearance"), v("nearest") if self._has("nearest") else None)
        branch = v("branch")
        agents = []
        for i, name in enumerate(self.agents):
            seg = np.hypot(np.diff(x[:, i]), np.diff(y[:, i]))
            closest = {others[j]: c for j, c in closest_of(i) if others[j] != name}
            agents.append(
                {
                    "name": name,
                    "final": [
                        finite_or_none(x[-1, i]),
                        finite_or_none(y[-1, i]),
                        finite_or_none(theta[-1, i]),
                    ],
                    "goal": [
                        finite_or_none(goal_x[-1, i]),
                        finite_or_none(goal_y[-1, i]),
                        finite_or_none(goal_theta[-1, i]),
                    ],
                    "position_error": finite_or_none(pos_err[i]),
                    "heading_error": finite_or_none(head_err[i]),
                    "path_length": float(np.sum(seg)),
                    "min_clearance": closest,
                    "branch_share": _branch_share(attrs["law"], branch[:, i]),
                }
            )
        V = v("V")
        increases = np.diff(V)
        return {
            "scenario": attrs["scenario"],
            "law": attrs["law"],
            "solver": attrs["solver"],
            "theta_nh": attrs["theta_nh"],
            "evaluation": attrs.get("evaluation", "array"),  # older files: the array code
            "converged": self.converged,
            **self._stall_report(),
            "reason": self.reason,
            "t_final": float(v("time")[-1]),
            "steps": int(attrs["steps"]),
            "rejected_steps": int(attrs["rejected_steps"]),
            "wall_s": float(attrs["wall_s"]),
            "V_initial": finite_or_none(V[0]),
            "V_final": finite_or_none(V[-1]),
            "V_max_increase": float(max(0.0, np.max(increases))) if increases.size else 0.0,
            # over every accepted step when the solver tracked it, else over the records
            "min_clearance": finite_or_none(
                min(
                    float(_nanmin(v("min_clearance"))), attrs.get("min_clearance_all_steps", np.inf)
                )
            ),
            "tolerances": {
                "position": float(attrs["position_tol"]),
                "heading": float(attrs["heading_tol"]),
            },
            "agents": agents,
        }

    def write_csv(self, path: Path) -> None:
        cols = ["x", "y", "theta", "goal_x", "goal_y", "goal_theta", "phi", "u", "omega"]
        frame = self.data[[*cols, "branch", "theta_nh"]].to_dataframe().reset_index()
        frame = frame.merge(self.data[["V", "min_clearance"]].to_dataframe().reset_index())
        frame.to_csv(path, index=False)

    def __repr__(self) -> str:
        s = self.summary()
        return (
            f"<Trajectory {s['scenario']} law={s['law']} {s['reason']} t={s['t_final']:.3g}s "
            f"steps={s['steps']} agents={[a['name'] for a in s['agents']]}>"
        )


def _nanmin(a: np.ndarray, axis: int | None = None) -> np.ndarray:
    with warnings.catch_warnings():  # an all-NaN slice gives NaN (-> null), as in xarray
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmin(a, axis=axis)


def _closest_others(clearance: np.ndarray, nearest: np.ndarray | None):
    """``closest(i)``: agent i's ``[(index into other, smallest clearance over the run)]``:
    every other from the (time, agent, other) matrix, or the nearest sensed one at the
    record where it came closest (per-agent layout; none if nothing was ever sensed)."""
    if nearest is None:
        clear = _nanmin(clearance, axis=0)  # (agent, other), NaN skipped as xarray does
        return lambda i: [(j, finite_or_none(c)) for j, c in enumerate(clear[i])]
    when = np.argmin(np.where(np.isnan(clearance), np.inf, clearance), axis=0)  # (agent,)

    def closest(i):
        j, c = int(nearest[when[i], i]), clearance[when[i], i]
        return [(j, finite_or_none(c))] if j >= 0 and np.isfinite(c) else []

    return closest


def _branch_share(law: str, branch: np.ndarray) -> dict[str, float]:
    return {branch_name(law, int(c)): float(np.mean(branch == c)) for c in np.unique(branch)}
