"""Sweeps: many runs of one scenario as chunked, ``vmap``-batched computations, in one table.

>>> from dualarm.sweep import run_sweep
>>> result = run_sweep("fig5", ["field.k=4:8:3"])   # doctest: +SKIP
>>> result.summary()["success_rate"]                 # doctest: +SKIP
"""

from dualarm.sweep.axes import Axis, parse_axis
from dualarm.sweep.result import SweepResult
from dualarm.sweep.run import run_sweep

__all__ = ["Axis", "SweepResult", "parse_axis", "run_sweep"]
