"""One entry point for every kind of scenario: ``simulate(scenario) -> Trajectory``.

The scenario's kind (:mod:`dualarm.kinds`) runs it: end effectors in closed loop
(:mod:`dualarm.end_effectors.run`), the fingers of a hand, a neighbour network, a grasp.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from dualarm.config import computes_in_float64
from dualarm.end_effectors.trajectory import Trajectory
from dualarm.laws.registry import Law, law_name_of
from dualarm.scenario_kind import ProgressCallback, kind_of, load_scenario


@computes_in_float64
def simulate(
    scenario: Any | str | Path | dict[str, Any],
    *,
    law: str | Law | None = None,
    solver: str | None = None,
    theta_nh: str | None = None,
    evaluation: str = "auto",
    progress: ProgressCallback | None = None,
) -> Trajectory:
    """Simulate a scenario until convergence, the time limit or a fault.

    ``scenario``: a validated scenario of any kind, a built-in name (``"fig4"``), a TOML path
    or a raw dict. ``law``: a name or a :class:`~dualarm.laws.registry.Law` (registered on
    first use). ``law``, ``solver``, ``theta_nh``, ``evaluation``: see
    :func:`dualarm.end_effectors.run.simulate_end_effectors` (kinds that take none of them refuse
    them with a clear error). ``progress`` is called as ``progress(t, t_max)``.
    """
    if isinstance(scenario, str | Path | dict):
        scenario = load_scenario(scenario)
    kind = kind_of(scenario)
    options = {
        "law": law_name_of(law),
        "solver": solver,
        "theta_nh": theta_nh,
        "evaluation": evaluation,
    }
    kind.check_options(options)
    taken = {k: v for k, v in options.items() if k in kind.options}
    return kind.simulate(scenario, progress=progress, **taken)
