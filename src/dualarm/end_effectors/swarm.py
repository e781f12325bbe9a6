"""Many-agent scenarios: a ``[swarm]`` table expands into N independent leaders.

The agents start on a square lattice (``spacing`` apart, jittered by up to ``jitter`` with
``seed``), heading ``start_heading``, and each has the goal ``start + shift``: the whole lattice
translates, and every agent must avoid its neighbours (3.4) on the way. ``n`` need not be a
square: the lattice is filled row by row. Use ``--set swarm.n=1024``.

    [swarm]
    n = 64
    spacing = 0.5
    radius = 0.05
    shift = [1.0, 0.5, 0.0]     # goal = start + shift (x, y, θ)
    start_heading = "pi/2"
    jitter = 0.05
    seed = 0
"""

from __future__ import annotations

import copy
import math
from typing import Annotated, Any

import numpy as np
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationError

from dualarm.errors import ScenarioError
from dualarm.scenario import Count, as_number

Num = Annotated[float, BeforeValidator(as_number), Field(allow_inf_nan=False)]


class SwarmSpec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    n: Annotated[Count, Field(gt=0, le=65536)] = 64
    spacing: Annotated[float, BeforeValidator(as_number), Field(gt=0, allow_inf_nan=False)] = 0.5
    radius: Annotated[float, BeforeValidator(as_number), Field(ge=0, allow_inf_nan=False)] = 0.05
    shift: tuple[Num, Num, Num] = (1.0, 0.5, 0.0)
    start_heading: Num = math.pi / 2
    jitter: Annotated[float, BeforeValidator(as_number), Field(ge=0, allow_inf_nan=False)] = 0.05
    seed: Count = 0


def swarm_agents(spec: SwarmSpec) -> list[dict[str, Any]]:
    """The agent tables of a swarm (plain dicts, validated later with the scenario)."""
    side = math.ceil(math.sqrt(spec.n))
    idx = np.arange(spec.n)
    base = np.stack([idx % side, idx // side], axis=1) * spec.spacing
    rng = np.random.default_rng(spec.seed)
    start = base + rng.uniform(-spec.jitter, spec.jitter, size=base.shape)
    shift = np.array(spec.shift)
    agents = []
    for i in range(spec.n):
        s = (float(start[i, 0]), float(start[i, 1]), float(spec.start_heading))
        g = (s[0] + shift[0], s[1] + shift[1], float(spec.start_heading + shift[2]))
        agents.append({"name": f"a{i}", "start": s, "goal": g, "radius": spec.radius})
    return agents


def expand_swarm(raw: dict[str, Any]) -> dict[str, Any]:
    """Replace the ``swarm`` table of a raw scenario by its agents (errors name ``swarm.*``)."""
    raw = copy.deepcopy(raw)
    table = raw.pop("swarm")
    if not isinstance(table, dict):
        raise ScenarioError("swarm", "must be a table (n, spacing, radius, shift, ...)")
    if raw.get("agents"):
        raise ScenarioError("swarm", "a swarm scenario generates its agents: drop [[agents]]")
    try:
        spec = SwarmSpec.model_validate(table)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = ".".join(["swarm", *(str(p) for p in err["loc"])])
        raise ScenarioError(loc, err["msg"].removeprefix("Value error, ")) from None
    min_gap = spec.spacing - 2 * spec.jitter * math.sqrt(2) - 2 * spec.radius
    if min_gap <= 0:
        raise ScenarioError(
            "swarm.spacing", "agents could overlap: need spacing > 2·√2·jitter + 2·radius"
        )
    raw["agents"] = swarm_agents(spec)
    return raw
