"""The table of a sweep: one row per run, as an xarray Dataset, with a summary and replay."""

from __future__ import annotations

import json
import shlex
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from dualarm.driver import INTERRUPTED
from dualarm.netcdf_files import check_checksum, write_netcdf
from dualarm.output_sets import output_set, published
from dualarm.outputs import atomic_file, write_text_atomic
from dualarm.solvers import REASONS
from dualarm.sweep.chunks import INVALID

REASON_NAMES = {INVALID: "invalid", INTERRUPTED: "interrupted", **REASONS}


@dataclass
class SweepResult:
    """``data``: Dataset over ``run`` (and ``agent``/``finger``, ``constraint``, ``pose``)."""

    data: xr.Dataset
    rows: list[dict[str, Any]]
    source: str  # the scenario as given on the command line (built-in name or path)
    law: str | None = None
    fixed: tuple[str, ...] = ()  # the sweep's --set overrides, applied to every row

    @property
    def converged(self) -> np.ndarray:
        return self.data["converged"].values

    def command(self, run: int) -> str:
        """The ``dualarm run`` command that replays row ``run`` alone."""
        plugins = json.loads(self.data.attrs.get("plugins", "[]"))  # the files it loaded
        parts = ["dualarm", *(x for f in plugins for x in ("--plugin", f)), "run", self.source]
        if self.law:
            parts += ["--law", self.law]
        for item in self.fixed:
            parts += ["--set", item]
        for key, value in self.rows[run].items():
            parts += ["--set", f"{key}={_format(value)}"]
        if "evaluation" in self.data:  # end effectors: the arithmetic that computed the row
            parts += ["--evaluation", str(self.data["evaluation"].values[run]) or "elementwise"]
        return shlex.join(parts)

    def summary(self, worst: int = 5) -> dict[str, Any]:
        d = self.data
        reasons = d["reason"].values.astype(str)
        valid = (reasons != "invalid") & (reasons != "interrupted")
        n_valid = int(valid.sum())
        ok = d["converged"].values
        if "arrived" in d:  # converged, or stopped where the scenario declared it must
            ok = d["arrived"].values
        out: dict[str, Any] = {
            "scenario": self.source,
            "runs": int(d.sizes["run"]),
            "valid": n_valid,
            "converged": int(d["converged"].values.sum()),
            "arrived": int(ok.sum()),
            "success_rate": float(ok.sum() / n_valid) if n_valid else 0.0,
            "reasons": {str(r): int((reasons == r).sum()) for r in sorted(set(reasons))},
            "wall_s": float(d.attrs.get("wall_s", float("nan"))),
            "interrupted": int((reasons == "interrupted").sum()),
        }
        if "cause" in d:
            causes = [c.split(": ", 1)[1] for row in d["cause"].values.astype(str)
                      for c in row.split(", ") if c]  # fmt: skip
            out["stall_causes"] = {c: causes.count(c) for c in sorted(set(causes))}
        if "min_clearance" in d and n_valid:
            out["min_clearance"] = float(np.nanmin(d["min_clearance"].values))
        if "min_margin" in d and n_valid:
            mm = np.nanmin(d["min_margin"].values, axis=0)
            out["min_margin"] = dict(zip(d["constraint"].values.tolist(), mm.tolist(), strict=True))
        if n_valid:
            tf = d["t_final"].values
            conv_t = tf[ok]
            if conv_t.size:
                out["t_final_converged"] = {
                    "min": float(conv_t.min()),
                    "median": float(np.median(conv_t)),
                    "max": float(conv_t.max()),
                }
        out["worst"] = [self._row_report(i) for i in self._worst(worst)]
        invalid = np.flatnonzero(~valid)
        if invalid.size:
            out["invalid_example"] = self._row_report(int(invalid[0]))
        return out

    def _worst(self, count: int) -> list[int]:
        """Failed runs with the largest final error first; if none failed, the slowest."""
        d = self.data
        reasons = d["reason"].values.astype(str)
        err = np.nan_to_num(d["max_position_error"].values, nan=-1.0)
        failed = np.flatnonzero(
            (reasons != "converged") & (reasons != "invalid") & (reasons != "interrupted")
        )
        if failed.size:
            return failed[np.argsort(-err[failed], kind="stable")][:count].tolist()
        ok = np.flatnonzero(reasons == "converged")
        tf = d["t_final"].values
        return ok[np.argsort(-tf[ok], kind="stable")][:count].tolist()

    def _row_report(self, i: int) -> dict[str, Any]:
        d = self.data.isel(run=i)
        report = {
            "run": i,
            "reason": str(d["reason"].values),
            "values": {k: _plain(v) for k, v in self.rows[i].items()},
            "command": self.command(i),
        }
        for key in ("t_final", "max_position_error", "min_clearance"):
            if key in d:
                report[key] = float(d[key].values)
        if "cause" in d and str(d["cause"].values):
            report["cause"] = str(d["cause"].values)
        if str(d["message"].values):
            report["message"] = str(d["message"].values)
        return report

    @classmethod
    def load(cls, path: str | Path, trust_unchecked: bool = False) -> SweepResult:
        """Read back what :meth:`save` wrote (the folder or its ``sweep.nc``); its checksum
        must match, and a file without one is refused unless ``trust_unchecked``."""
        nc = Path(path) / "sweep.nc" if Path(path).is_dir() else Path(path)
        with xr.open_dataset(nc, engine="h5netcdf") as ds:
            ds = ds.load()
        check_checksum(ds, nc, trust_unchecked, field="sweep")
        rows = json.loads(ds.attrs.pop("rows"))
        fixed = tuple(json.loads(ds.attrs.pop("fixed", "[]")))
        law = ds.attrs.pop("law_option", "") or None
        ds["converged"] = ds["converged"].astype(bool)
        return cls(ds, rows, str(ds.attrs["scenario"]), law, fixed)

    def save(self, out_dir: str | Path) -> dict[str, Path]:
        """``sweep.nc`` (the whole table), ``sweep.csv`` (scalar columns), ``summary.json``."""
        with output_set(Path(out_dir)) as staging:  # all three, or none
            written = self._write(staging)
        return published(written, staging, Path(out_dir))

    def _write(self, out: Path) -> dict[str, Path]:
        paths = {
            "netcdf": out / "sweep.nc",
            "csv": out / "sweep.csv",
            "summary": out / "summary.json",
        }
        ds = self.data.copy()
        ds.attrs["rows"] = json.dumps(self.rows)
        ds.attrs["fixed"] = json.dumps(list(self.fixed))
        ds.attrs["law_option"] = self.law or ""
        for name in ds.data_vars:  # NetCDF-4 has no boolean type
            if ds[name].dtype == bool:
                ds[name] = ds[name].astype(np.int8)
        write_netcdf(ds, paths["netcdf"])
        scalar = [v for v in ds.data_vars if ds[v].dims == ("run",)]
        with atomic_file(paths["csv"]) as tmp:
            ds[scalar].to_dataframe().to_csv(tmp)
        write_text_atomic(paths["summary"], json.dumps(self.summary(), indent=2))
        return paths


def _plain(value: Any) -> Any:
    if isinstance(value, list | tuple):
        return [float(v) for v in value]
    return float(value) if isinstance(value, int | float | np.floating) else value


def _format(value: Any) -> str:
    """A value as ``--set`` parses it back exactly (``repr`` of a float round-trips)."""
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_format(v) for v in value) + "]"
    if isinstance(value, float | np.floating):
        return repr(float(value))
    return str(value)
