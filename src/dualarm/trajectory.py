"""A simulated run as an xarray Dataset (time × agent × …), its summary and its exports.

xarray (with pandas and dask, ~0.5 s to import) is loaded only when ``.data`` is first used:
a fresh run keeps its NumPy arrays, and ``summary()`` (``dualarm run --json``) reads them.
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple, TypeVar

import numpy as np

from dualarm.angles import wrap_angle_np
from dualarm.errors import ScenarioError
from dualarm.fields.obstacles import field_order
from dualarm.laws.registry import branch_legend, branch_name
from dualarm.netcdf_files import check_checksum, write_netcdf
from dualarm.outcome import cause_summary
from dualarm.output_sets import output_set, published
from dualarm.outputs import atomic_file, write_text_atomic
from dualarm.scenario import Scenario
from dualarm.scenario_files import parse_toml, scenario_to_toml
from dualarm.scenario_kind import build_scenario, kind_of_data

if TYPE_CHECKING:
    import xarray as xr


class Columns(NamedTuple):
    """The pieces of a :class:`Trajectory`'s Dataset, held until ``.data`` is asked for."""

    variables: dict[str, tuple[str | tuple[str, ...], np.ndarray]]  # name: (dims, values)
    coords: dict[str, Any]
    attrs: dict[str, Any]

    def to_dataset(self) -> xr.Dataset:
        import xarray as xr

        data = xr.Dataset(dict(self.variables), coords=dict(self.coords), attrs=dict(self.attrs))
        data["time"].attrs["units"] = "s"
        return data


RecordT = TypeVar("RecordT", bound="RunRecord")


class RunRecord:
    """One run of any scenario kind, kind-neutral: its Dataset (``.data``: a ``time``
    dimension, the run's facts as attributes — ``kind``, ``reason``, the scenario as TOML),
    the reason it ended, its final time, a summary, save/load and the pictures (each kind
    draws its own). Every kind's trajectory derives from it; the end effectors' is
    :class:`Trajectory`. A kind's own record overrides :meth:`summary` (what ``--json``
    prints and ``summary.json`` holds) and, for ``--csv``, :meth:`_write`.
    """

    _data: xr.Dataset | None  # exactly one of the two is set
    _columns: Columns | None

    def __init__(self, data: xr.Dataset | Columns):
        self._data, self._columns = (None, data) if isinstance(data, Columns) else (data, None)

    @property
    def data(self) -> xr.Dataset:
        if self._data is None:
            self._data, self._columns = self._columns.to_dataset(), None  # type: ignore[union-attr]
        return self._data

    @data.setter
    def data(self, value: xr.Dataset) -> None:
        self._data, self._columns = value, None

    def _values(self, name: str) -> np.ndarray:
        """One variable or coordinate as NumPy, without building the Dataset."""
        if self._columns is None:
            da = self._data[name]  # type: ignore[index]  # in the order summary() indexes, however the file had it
            return da.transpose(*(d for d in ("time", "agent", "other") if d in da.dims)).values
        c = self._columns
        return np.asarray(c.coords[name] if name in c.coords else c.variables[name][1])

    def _has(self, name: str) -> bool:
        if self._columns is None:
            return name in self._data.variables  # type: ignore[union-attr]
        return name in self._columns.variables or name in self._columns.coords

    @property
    def _attrs(self) -> dict[str, Any]:
        return self._data.attrs if self._columns is None else self._columns.attrs  # type: ignore[union-attr]

    @classmethod
    def load(cls: type[RecordT], path: str | Path, trust_unchecked: bool = False) -> RecordT:
        """Read what :meth:`save` (``dualarm run --out DIR``) wrote. Called on this base class,
        it returns the kind the file holds: Trajectory, FingerTrajectory, NetworkTrajectory,
        GraspTrajectory or a plugin kind's record. A file without a checksum is refused unless
        ``trust_unchecked`` (:mod:`dualarm.netcdf_files`)."""
        import xarray as xr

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
            _collect_quietly()  # a half-opened h5netcdf File complains when collected
            raise ScenarioError(
                "trajectory", f"{path} is not a readable NetCDF file ({type(exc).__name__})"
            ) from None
        if "scenario_toml" not in data.attrs or "time" not in data.dims:
            raise ScenarioError("trajectory", f"{path} was not written by dualarm run --out")
        check_loaded(data, path, trust_unchecked)
        if cls in (RunRecord, Trajectory):
            return kind_of_data(data.attrs).trajectory_class()(data)
        return cls(data)

    # ------------------------------------------------------------------ views
    @property
    def reason(self) -> str:
        return str(self._attrs["reason"])

    @property
    def converged(self) -> bool:
        return self.reason == "converged"

    @property
    def t_final(self) -> float:
        return float(self._values("time")[-1])

    def summary(self) -> dict[str, Any]:
        """The run's facts as plain JSON-able values: kind, scenario, reason, final time."""
        return {
            "kind": str(self._attrs.get("kind", "")),
            "scenario": str(self._attrs.get("scenario", self._attrs.get("kind", ""))),
            "reason": self.reason,
            "converged": self.converged,
            "t_final": self.t_final,
        }

    # ------------------------------------------------------------------ export
    def save(self, path: str | Path) -> Path:
        """NetCDF (``.nc``) or CSV (``.csv``, one row per time × agent)."""
        path = Path(path)
        if path.suffix != ".csv":
            return write_netcdf(self.data, path)
        with atomic_file(path) as tmp:
            self.write_csv(tmp)
        return path

    def write_csv(self, path: Path) -> None:
        """The run as one CSV row per time (× item) at ``path``."""
        raise ScenarioError("--csv", "runs of this kind have no CSV form; use the .nc file")

    def write_outputs(self, out_dir: str | Path, csv: bool = False) -> dict[str, Path]:
        """``trajectory.nc``, ``summary.json`` (and ``trajectory.csv``) into ``out_dir`` as one
        set (:func:`~dualarm.output_sets.output_set`: all of them, or none)."""
        with output_set(Path(out_dir)) as staging:
            written = self.write_files(staging, csv=csv)
        return published(written, staging, Path(out_dir))

    def write_files(self, folder: Path, csv: bool = False) -> dict[str, Path]:
        """The run's files written into an existing ``folder`` (each atomic; no set)."""
        written = {"trajectory": self.save(folder / "trajectory.nc")}
        if csv:
            written["csv"] = self.save(folder / "trajectory.csv")
        summary_path = folder / "summary.json"
        write_text_atomic(summary_path, json.dumps(self.summary(), indent=2) + "\n")
        written["summary"] = summary_path
        return written

    # the pictures: each kind draws its own runs (dualarm.kinds)
    def plot(self, path: str | Path | None = None, **kwargs):
        """The thesis-style figure of the run (for end effectors: paths, poses, obstacles with
        V(t) and distances to goal)."""
        return kind_of_data(self._attrs).plot(self, path, **kwargs)

    def animate(self, path: str | Path, **kwargs):
        """Write the run as a GIF or MP4 (see :func:`dualarm.viz.animate.animate`); the returned
        object shows the animation inline in a Jupyter notebook."""
        return kind_of_data(self._attrs).animate(self, path, **kwargs)

    def view(self, path: str | Path, **kwargs):
        """Write the interactive HTML page (see :func:`dualarm.viz.view.write_view`); the
        returned object shows it inline in a Jupyter notebook."""
        return kind_of_data(self._attrs).view(self, path, **kwargs)

    def scenario(self) -> Any:
        """The validated scenario stored with the run (for a grasp, the grasp scenario)."""
        kind = kind_of_data(self._attrs)
        return build_scenario(parse_toml(self._attrs[kind.scenario_attr], kind.scenario_attr))

    def __repr__(self) -> str:
        s = self.summary()
        return f"<{type(self).__name__} {s['scenario']} {s['reason']} t={s['t_final']:.3g}s>"


class Trajectory(RunRecord):
    """Time series of one run. ``.data`` is the :class:`xarray.Dataset`.

    Variables (dims): ``x, y, theta, goal_x, goal_y, goal_theta, phi, u, omega, branch,
    theta_nh`` (time, agent); ``V, V_dot, min_clearance`` (time); ``clearance``
    (time, agent, other) where ``other`` lists the agents then the obstacles. With cell lists
    (a sensing radius, ``neighbours = "cells"``: many agents) ``clearance`` is (time, agent),
    the nearest sensed agent or obstacle, and ``nearest`` (time, agent) says which (an index
    into ``other``; -1 and an infinite clearance where nothing is within the sensing radius).
    Run facts (reason, law, solver, steps, wall time, the scenario as TOML) are attributes.
    """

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
        """``arrived`` and ``stalled_agents`` (name → cause) of :mod:`dualarm.outcome`."""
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


def _collect_quietly() -> None:
    """Collect garbage with the unraisable-exception hook silenced (one error line, not two)."""
    import gc
    import sys

    hook, sys.unraisablehook = sys.unraisablehook, lambda _: None
    try:
        gc.collect()
    finally:
        sys.unraisablehook = hook


def check_loaded(data: xr.Dataset, path: Path, trust_unchecked: bool = False) -> None:
    """Refuse a saved run that cannot be drawn: a checksum that does not match (flipped bytes)
    or is missing (unless ``trust_unchecked``), no samples, a missing variable, a stored
    scenario that does not load."""

    def damaged(why: str) -> ScenarioError:
        return ScenarioError("trajectory", f"{path} is damaged: {why}; rerun with --out")

    check_checksum(data, path, trust_unchecked)
    if data.sizes.get("time", 0) == 0:
        raise damaged("it holds no samples")
    try:
        kind = kind_of_data(data.attrs)
    except ScenarioError as exc:
        raise damaged(f"its kind is not one dualarm knows ({exc.message})") from None
    missing = [v for v in kind.required_variables if v not in data.variables]
    if missing:
        raise damaged(f"variables {sorted(set(missing))} are missing")
    key = kind.scenario_attr
    text = data.attrs.get(key)
    if not isinstance(text, str):
        raise damaged(f"its {key} attribute is not text")
    try:
        build_scenario(parse_toml(text, key))
    except ScenarioError as exc:
        raise damaged(f"its stored scenario does not load ({exc})") from None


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


def load_run(path: str | Path) -> RunRecord:
    """A saved run of any kind (``dualarm run … --out DIR``'s ``trajectory.nc``), as its kind's
    record: :meth:`RunRecord.load`."""
    return RunRecord.load(path)


def finite_or_none(value) -> float | None:
    """A float, or None (JSON null) where it is NaN or infinite."""
    v = float(value)
    return v if math.isfinite(v) else None


def _branch_share(law: str, branch: np.ndarray) -> dict[str, float]:
    return {branch_name(law, int(c)): float(np.mean(branch == c)) for c in np.unique(branch)}
