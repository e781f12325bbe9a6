"""dualarm — decentralized navigation-function control of dual-arm manipulators.

Implements and checks K. Vizins, *Modeling and Control of Dual Arm Robotic Manipulators*
(KTH, 2011). Typical use::

    import dualarm as da
    scenario = da.load_scenario("fig4", {"field.k": 80})
    traj = da.simulate(scenario)
    traj.summary()["converged"], traj.plot("fig4.png")

What a user imports from here (each loaded on first use, so ``import dualarm`` is cheap):

* scenarios — :func:`load_scenario` (a built-in name, a TOML file or a dict, with overrides),
  :func:`builtin_names`, :class:`Scenario` (the end effectors' model), :class:`ScenarioError`
  (every refused input: its ``field`` and ``message``);
* runs — :func:`simulate` (any kind; ``law=``, ``solver=``, ``evaluation=``),
  :func:`load_run` (a saved run of any kind), :class:`Trajectory` (the end effectors' record:
  ``summary``, ``plot``, ``animate``, ``save``), :class:`RunRecord` (every kind's base);
* many runs — :func:`run_sweep` (the ``dualarm sweep`` table), :func:`run_batch` (ready
  scenarios, batched);
* registries — :func:`law_names`, :func:`shape_names`, :func:`kind_names`; to add a law, a shape
  or a kind, see :mod:`dualarm.extend`;
* :func:`configure` — float64 and the instruction-set cap (every public function applies it).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from dualarm.config import configure
    from dualarm.end_effectors.batch import run_batch
    from dualarm.end_effectors.trajectory import Trajectory
    from dualarm.errors import ScenarioError
    from dualarm.fields.obstacles import shape_names
    from dualarm.laws.registry import law_names
    from dualarm.scenario import Scenario
    from dualarm.scenario_files import builtin_names
    from dualarm.scenario_kind import kind_names, load_scenario
    from dualarm.simulation import simulate
    from dualarm.sweep.run import run_sweep
    from dualarm.trajectory import RunRecord, load_run

# name → the module that defines it
_HOMES = {
    "Scenario": "dualarm.scenario",
    "ScenarioError": "dualarm.errors",
    "RunRecord": "dualarm.trajectory",
    "Trajectory": "dualarm.end_effectors.trajectory",
    "builtin_names": "dualarm.scenario_files",
    "configure": "dualarm.config",
    "kind_names": "dualarm.scenario_kind",
    "law_names": "dualarm.laws.registry",
    "load_run": "dualarm.trajectory",
    "load_scenario": "dualarm.scenario_kind",
    "run_batch": "dualarm.end_effectors.batch",
    "run_sweep": "dualarm.sweep.run",
    "shape_names": "dualarm.fields.obstacles",
    "simulate": "dualarm.simulation",
}

__all__ = [
    "RunRecord",
    "Scenario",
    "ScenarioError",
    "Trajectory",
    "builtin_names",
    "configure",
    "kind_names",
    "law_names",
    "load_run",
    "load_scenario",
    "run_batch",
    "run_sweep",
    "shape_names",
    "simulate",
]
__version__ = "0.1.0"


def __getattr__(name: str) -> Any:
    if name not in _HOMES:
        raise AttributeError(f"module 'dualarm' has no attribute {name!r}")
    value = getattr(importlib.import_module(_HOMES[name]), name)
    globals()[name] = value  # the next lookup is a plain attribute
    return value


def __dir__() -> list[str]:
    return [*__all__, "__version__"]
