"""Sweeps: many runs of one scenario as chunked, ``vmap``-batched computations, in one table.

>>> from dualarm.sweep import run_sweep
>>> result = run_sweep("fig5", ["field.k=4:8:3"])   # doctest: +SKIP
>>> result.summary()["success_rate"]                 # doctest: +SKIP
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from dualarm.sweep.axes import Axis, parse_axis
    from dualarm.sweep.result import SweepResult
    from dualarm.sweep.run import run_sweep

__all__ = ["Axis", "SweepResult", "parse_axis", "run_sweep"]
# loaded on first use, so that `dualarm run` (which imports dualarm.cli.sweep) skips xarray
_HOMES = {"Axis": "axes", "parse_axis": "axes", "SweepResult": "result", "run_sweep": "run"}


def __getattr__(name: str):
    if name not in _HOMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{_HOMES[name]}"), name)
