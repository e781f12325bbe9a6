"""A simulated run as an xarray Dataset (time × agent × …), its summary and its exports."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from dualarm.angles import wrap_angle
from dualarm.scenario import Scenario, scenario_to_toml


class Trajectory:
    """Time series of one run. ``.data`` is the :class:`xarray.Dataset`.

    Variables (dims): ``x, y, theta, goal_x, goal_y, goal_theta, phi, u, omega, branch,
    theta_nh`` (time, agent); ``V, V_dot, min_clearance`` (time); ``clearance``
    (time, agent, other) where ``other`` lists the agents then the obstacles.
    Run facts (reason, law, solver, steps, wall time, the scenario as TOML) are attributes.
    """

    def __init__(self, data: xr.Dataset):
        self.data = data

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
    ) -> Trajectory:
        agents = [a.name for a in scenario.agents]
        others = agents + [o.name for o in scenario.obstacles]
        ta = ("time", "agent")
        goal = diag["goal"]
        data = xr.Dataset(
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
                "clearance": (("time", "agent", "other"), diag["clearance"]),
                "min_clearance": ("time", np.min(diag["clearance"], axis=(1, 2))),
            },
            coords={"time": times, "agent": agents, "other": others},
            attrs={
                "scenario": scenario.name,
                "description": scenario.description,
                "law": law,
                "solver": solver,
                "theta_nh": theta_nh,
                "reason": reason,
                "steps": int(steps),
                "rejected_steps": int(rejected),
                "wall_s": float(wall_s),
                "min_clearance_all_steps": float(min_clearance_all_steps),
                "position_tol": scenario.stop.position_tol,
                "heading_tol": scenario.stop.heading_tol,
                "scenario_toml": scenario_to_toml(scenario),
                "branch_codes": "0: w=Kw(theta_nh-theta) (Delta<0); 1: w=-Kw dphi/dtheta; 2: law 1",
            },
        )
        data["time"].attrs["units"] = "s"
        return cls(data)

    @classmethod
    def load(cls, path: str | Path) -> Trajectory:
        """Read what :meth:`save` (``dualarm run --out DIR``) wrote. Called on this base class,
        it returns the kind the file holds: Trajectory, FingerTrajectory, NetworkTrajectory or
        GraspTrajectory."""
        from dualarm.errors import ScenarioError

        path = Path(path)
        if not path.is_file():
            raise ScenarioError(
                "trajectory", f"{path} is not a file (write one with dualarm run NAME --out DIR)"
            )
        try:
            with xr.open_dataset(path, engine="h5netcdf") as ds:
                data = ds.load()
        except Exception as exc:  # h5py/h5netcdf raise OSError, ValueError, KeyError …
            raise ScenarioError(
                "trajectory", f"{path} is not a readable NetCDF file ({type(exc).__name__})"
            ) from None
        if "scenario_toml" not in data.attrs or "time" not in data.dims:
            raise ScenarioError("trajectory", f"{path} was not written by dualarm run --out")
        if cls is Trajectory:
            cls = _trajectory_class(data)
        return cls(data)

    # ------------------------------------------------------------------ views
    @property
    def reason(self) -> str:
        return str(self.data.attrs["reason"])

    @property
    def converged(self) -> bool:
        return self.reason == "converged"

    @property
    def agents(self) -> list[str]:
        return [str(a) for a in self.data["agent"].values]

    def position_error(self) -> xr.DataArray:
        d = self.data
        return np.hypot(d.x - d.goal_x, d.y - d.goal_y).rename("position_error")

    def heading_error(self) -> xr.DataArray:
        d = self.data
        return xr.apply_ufunc(lambda a: np.asarray(wrap_angle(a)), d.theta - d.goal_theta)

    def summary(self) -> dict[str, Any]:
        """The run's facts as plain JSON-able values (the ``--json`` output of the CLI)."""
        d = self.data
        last = d.isel(time=-1)
        pos_err = self.position_error().isel(time=-1)
        head_err = np.abs(self.heading_error().isel(time=-1))
        clear = d.clearance.min("time")
        agents = []
        for name in self.agents:
            sel = last.sel(agent=name)
            path = d.sel(agent=name)
            seg = np.hypot(np.diff(path.x.values), np.diff(path.y.values))
            closest = {
                str(o): _num(clear.sel(agent=name, other=o)) for o in d.other.values if o != name
            }
            agents.append(
                {
                    "name": name,
                    "final": [_num(sel.x), _num(sel.y), _num(sel.theta)],
                    "goal": [_num(sel.goal_x), _num(sel.goal_y), _num(sel.goal_theta)],
                    "position_error": _num(pos_err.sel(agent=name)),
                    "heading_error": _num(head_err.sel(agent=name)),
                    "path_length": float(np.sum(seg)),
                    "min_clearance": closest,
                    "branch_share": _branch_share(path.branch.values),
                }
            )
        V = d.V.values
        increases = np.diff(V)
        return {
            "scenario": d.attrs["scenario"],
            "law": d.attrs["law"],
            "solver": d.attrs["solver"],
            "theta_nh": d.attrs["theta_nh"],
            "converged": self.converged,
            "reason": self.reason,
            "t_final": float(d.time.values[-1]),
            "steps": int(d.attrs["steps"]),
            "rejected_steps": int(d.attrs["rejected_steps"]),
            "wall_s": float(d.attrs["wall_s"]),
            "V_initial": _num(d.V.isel(time=0)),
            "V_final": _num(d.V.isel(time=-1)),
            "V_max_increase": float(max(0.0, np.max(increases))) if increases.size else 0.0,
            # over every accepted step when the solver tracked it, else over the records
            "min_clearance": _num(
                min(float(d.min_clearance.min()), d.attrs.get("min_clearance_all_steps", np.inf))
            ),
            "tolerances": {
                "position": float(d.attrs["position_tol"]),
                "heading": float(d.attrs["heading_tol"]),
            },
            "agents": agents,
        }

    # ------------------------------------------------------------------ export
    def save(self, path: str | Path) -> Path:
        """NetCDF (``.nc``) or CSV (``.csv``, one row per time × agent)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        if path.suffix == ".csv":
            cols = [
                "x",
                "y",
                "theta",
                "goal_x",
                "goal_y",
                "goal_theta",
                "phi",
                "u",
                "omega",
                "branch",
                "theta_nh",
            ]
            frame = self.data[cols].to_dataframe().reset_index()
            frame = frame.merge(self.data[["V", "min_clearance"]].to_dataframe().reset_index())
            frame.to_csv(path, index=False)
        else:
            self.data.to_netcdf(path, engine="h5netcdf")
        return path

    def write_outputs(self, out_dir: str | Path, csv: bool = False) -> dict[str, Path]:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        written = {"trajectory": self.save(out / "trajectory.nc")}
        if csv:
            written["csv"] = self.save(out / "trajectory.csv")
        summary_path = out / "summary.json"
        summary_path.write_text(json.dumps(self.summary(), indent=2) + "\n")
        written["summary"] = summary_path
        return written

    def plot(self, path: str | Path | None = None, **kwargs):
        """The thesis-style figure (paths, poses, obstacles) with V(t) and distances to goal."""
        from dualarm.plot import plot_trajectory

        return plot_trajectory(self, path, **kwargs)

    def animate(self, path: str | Path, **kwargs):
        """Write the run as a GIF or MP4 (see :func:`dualarm.viz.animate.animate`); the returned
        object shows the animation inline in a Jupyter notebook."""
        from dualarm.viz.animate import animate

        return animate(self, path, **kwargs)

    def view(self, path: str | Path, **kwargs):
        """Write the interactive HTML page (see :func:`dualarm.viz.view.write_view`); the
        returned object shows it inline in a Jupyter notebook."""
        from dualarm.viz.view import write_view

        return write_view(self, path, **kwargs)

    def __repr__(self) -> str:
        s = self.summary()
        return (
            f"<Trajectory {s['scenario']} law={s['law']} {s['reason']} t={s['t_final']:.3g}s "
            f"steps={s['steps']} agents={[a['name'] for a in s['agents']]}>"
        )


def _trajectory_class(data: xr.Dataset) -> type[Trajectory]:
    if data.attrs.get("kind") == "fingers":
        from dualarm.fingers.run import FingerTrajectory

        return FingerTrajectory
    if data.attrs.get("kind") == "network":
        from dualarm.fingers.network_run import NetworkTrajectory

        return NetworkTrajectory
    if "grasp_toml" in data.attrs:
        from dualarm.grasp import GraspTrajectory

        return GraspTrajectory
    return Trajectory


def _num(value) -> float | None:
    v = float(value)
    return v if math.isfinite(v) else None


def _branch_share(branch: np.ndarray) -> dict[str, float]:
    names = {0: "turn_to_heading", 1: "descend_theta", 2: "first_law"}
    return {names[c]: float(np.mean(branch == c)) for c in np.unique(branch)}
