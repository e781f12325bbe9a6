"""A simulated run as an xarray Dataset (time × agent × …), its summary and its exports.

xarray (with pandas and dask, ~0.5 s to import) is loaded only when ``.data`` is first used:
a fresh run keeps its NumPy arrays, and ``summary()`` (``dualarm run --json``) reads them.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, NamedTuple, TypeVar

import numpy as np

from dualarm.errors import ScenarioError
from dualarm.netcdf_files import check_checksum, write_netcdf
from dualarm.output_sets import output_set, published
from dualarm.outputs import atomic_file, write_text_atomic
from dualarm.scenario_files import parse_toml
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
    :class:`dualarm.end_effectors.trajectory.Trajectory`. A kind's own record overrides
    :meth:`summary` (what ``--json`` prints and ``summary.json`` holds) and, for ``--csv``,
    :meth:`write_csv`.
    """

    # a class that sets this itself loads any kind's file as that kind's record (``load``)
    loads_any_kind: ClassVar[bool] = True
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
        if cls.__dict__.get("loads_any_kind", False):
            return kind_of_data(data.attrs).trajectory_class()(data)
        return cls(data)

    # ------------------------------------------------------------------ views
    @property
    def agents(self) -> list[str]:
        """The names along the run's ``agent`` dimension (none if it has none)."""
        return [str(a) for a in self._values("agent")] if self._has("agent") else []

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


def load_run(path: str | Path, trust_unchecked: bool = False) -> RunRecord:
    """A saved run of any kind (``dualarm run … --out DIR``'s ``trajectory.nc``), as its kind's
    record: :meth:`RunRecord.load`."""
    return RunRecord.load(path, trust_unchecked)


def finite_or_none(value) -> float | None:
    """A float, or None (JSON null) where it is NaN or infinite."""
    v = float(value)
    return v if math.isfinite(v) else None
