"""How much a command will compute, estimated before it starts, and its limits.

The work of a simulation is counted in *body-steps*: solver steps × (agents + obstacles), the
unit that a step's cost grows with (each agent's field sums over the other agents and the
obstacles). A run takes ``min(max_steps, t_max / dt)`` steps (the fixed step of RK4; DOPRI5's
first step) and records ``t_max / record_dt`` samples of every agent. A sweep or map multiplies
by its number of runs. Past :data:`WORK_LIMIT` body-steps, :data:`RECORD_LIMIT` recorded
agent-samples or :data:`RUN_LIMIT` runs, the command line refuses unless ``--yes`` is given
(docs/scenarios.md, docs/sweeps.md).

Large systems also choose their evaluation here: the generated C unrolls every agent and
obstacle, so past :data:`AUTO_ARRAY_AGENTS` agents or :data:`AUTO_ARRAY_OBSTACLES` obstacles
``--evaluation auto`` runs the array code (XLA), which is faster there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from dualarm.errors import ScenarioError

WORK_LIMIT = 1e10  # body-steps: ≈ 17 min at the ≈ 1e7 body-steps/s of a native sweep here
RECORD_LIMIT = 2e8  # recorded agent-samples of one run: ≈ 30 variables × 8 B → ≈ 50 GB
RUN_LIMIT = 1_000_000  # rows of one sweep or map
AUTO_ARRAY_AGENTS = 20
AUTO_ARRAY_OBSTACLES = 100


@dataclass(frozen=True)
class Work:
    """The size of a command: ``runs`` runs of ``steps`` steps over ``bodies`` bodies."""

    runs: int
    steps: float
    bodies: int
    records: float  # per run, agent-samples

    @property
    def body_steps(self) -> float:
        return self.runs * self.steps * self.bodies

    def describe(self) -> str:
        return (
            f"{self.runs} run{'s' if self.runs != 1 else ''} × {self.steps:.3g} steps × "
            f"{self.bodies} bodies = {self.body_steps:.3g} body-steps"
        )


def estimate(solver: Any, bodies: tuple[int, int], runs: int = 1) -> Work:
    """The :class:`Work` of ``runs`` runs under the ``[solver]`` settings ``solver`` (``t_max``,
    ``dt``, ``record_dt``, ``max_steps``) over ``bodies = (agents, obstacles)``; each scenario
    kind says which are its own (``ScenarioKind.work``)."""
    steps = min(float(solver.max_steps), math.ceil(solver.t_max / solver.dt))
    agents, obstacles = bodies
    records = min(steps, solver.t_max / solver.record_dt) * agents
    return Work(runs, steps, agents + obstacles, records)


def check_size(work: Work, yes: bool, option: str = "work") -> None:
    """Refuse work past the limits unless ``yes``; the message says how big and how to go on."""
    if yes:
        return
    if work.runs > RUN_LIMIT:
        raise ScenarioError(
            option, f"{work.runs} runs exceed {RUN_LIMIT:g}; give --yes to run them anyway"
        )
    if work.body_steps > WORK_LIMIT:
        raise ScenarioError(
            option,
            f"{work.describe()} exceeds {WORK_LIMIT:g}; lower solver.t_max or the runs, raise "
            "solver.dt, or give --yes",
        )
    if work.records > RECORD_LIMIT:
        raise ScenarioError(
            option,
            f"one run would record {work.records:.3g} agent-samples (limit {RECORD_LIMIT:g}); "
            "raise solver.record_dt or give --yes",
        )


def choose_evaluation(bodies: tuple[int, int], requested: str) -> str:
    """``requested``, except that ``"auto"`` becomes ``"array"`` for systems of ``bodies =
    (agents, obstacles)`` so large that the generated C (every agent and obstacle unrolled) is
    slower than XLA."""
    agents, obstacles = bodies
    if requested == "auto" and (agents >= AUTO_ARRAY_AGENTS or obstacles >= AUTO_ARRAY_OBSTACLES):
        return "array"
    return requested
