"""What a sweep varies: grid axes (``key=start:stop:count``) and random feasible starts.

A *row* of a sweep is a dict of overrides, the same dotted keys as ``dualarm run --set``, so
every row can be replayed alone. Grid axes and random starts combine as a Cartesian product.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from dualarm.errors import ScenarioError
from dualarm.expressions import evaluate_number
from dualarm.fields.obstacles import circles_of, others_of

MAX_RUNS = 10_000_000  # a row list beyond this is a typo, not a study
# Keys that choose the compiled code or the model; one sweep runs one of each.
FIXED_KEYS = ("kind", "law", "theta_nh", "solver.method", "solver.record_dt", "solver.segments")


@dataclass(frozen=True)
class Axis:
    """One varied key and the values it takes."""

    key: str
    values: tuple[Any, ...]


def parse_axis(spec: str) -> Axis:
    """``key=start:stop:count`` (linear), ``key=start:stop:count:log`` or ``key=a,b,c``.

    Numbers may be written in ``pi`` (``agents.leader.start.2=-pi:pi:9``); an index after a
    list-valued key addresses one component (``agents.leader.start.0``).
    """
    key, sep, body = spec.partition("=")
    key, body = key.strip(), body.strip()
    if not sep or not key or not body:
        raise ScenarioError("--vary", f"expected key=start:stop:count or key=a,b,c, got {spec!r}")
    if key in FIXED_KEYS or key.startswith("solver.method"):
        raise ScenarioError(
            "--vary", f"{key!r} selects the compiled model; run one sweep per value instead"
        )
    if ":" in body:
        return Axis(key, _range_values(key, body))
    try:
        values = tuple(evaluate_number(item) for item in body.split(","))
    except ValueError as exc:
        raise ScenarioError("--vary", f"{key}: {exc}") from None
    return Axis(key, values)


def _range_values(key: str, body: str) -> tuple[float, ...]:
    parts = body.split(":")
    scale = "linear"
    if len(parts) == 4:
        scale = parts.pop()
    if len(parts) != 3 or scale not in ("linear", "log"):
        raise ScenarioError("--vary", f"{key}: expected start:stop:count[:log], got {body!r}")
    try:
        start, stop = evaluate_number(parts[0]), evaluate_number(parts[1])
        count = int(parts[2])
    except ValueError as exc:
        raise ScenarioError("--vary", f"{key}: {exc}") from None
    if not 1 <= count <= MAX_RUNS:
        raise ScenarioError("--vary", f"{key}: count must be in 1..{MAX_RUNS}, got {count}")
    if scale == "log":
        if start <= 0 or stop <= 0:
            raise ScenarioError("--vary", f"{key}: a log range needs start, stop > 0")
        return tuple(float(v) for v in np.geomspace(start, stop, count))
    return tuple(float(v) for v in np.linspace(start, stop, count))


def grid_rows(axes: list[Axis], extra: list[dict[str, Any]] | None = None) -> list[dict[str, Any]]:
    """The Cartesian product of the axes (first axis slowest), times the ``extra`` rows."""
    keys = [a.key for a in axes]
    if len(set(keys)) != len(keys):
        raise ScenarioError("--vary", f"a key is varied twice: {keys}")
    total = math.prod(len(a.values) for a in axes) * max(len(extra or []), 1)
    if total > MAX_RUNS:
        raise ScenarioError("--vary", f"{total} runs exceeds the limit of {MAX_RUNS}")
    base_rows = extra or [{}]
    rows = []
    for combo in itertools.product(*(a.values for a in axes)):
        for base in base_rows:
            rows.append({**base, **dict(zip(keys, combo, strict=True))})
    return rows


def check_random_starts(count: int, seed: int) -> None:
    """Refuse a start count or seed no draw takes (any kind's)."""
    if count < 1:
        raise ScenarioError("--random-starts", f"must be ≥ 1, got {count}")
    if not 0 <= seed < 2**63:
        raise ScenarioError("--seed", f"must be a whole number from 0 to 2^63 − 1, got {seed}")
    if count > MAX_RUNS:
        raise ScenarioError("--random-starts", f"must be ≤ {MAX_RUNS}, got {count}")


def random_starts(scenario: Any, count: int, seed: int, *, margin: float = 0.01) -> list[dict]:
    """``count`` rows, each a random feasible start (x, y, θ) for every agent.

    Positions are uniform in the scenario's bounding box (starts, goals and obstacles, grown by
    a quarter of its span on each side), headings uniform in [−π, π); a draw that puts an agent
    within ``margin`` (m) of an obstacle or another agent is redrawn.
    """
    check_random_starts(count, seed)
    agents = scenario.agents
    pts: list[Any] | np.ndarray  # the box's corner points, then as one array
    pts = [a.start[:2] for a in agents] + [a.goal[:2] for a in agents if a.goal is not None]
    circles, others = circles_of(scenario.obstacles), others_of(scenario.obstacles)
    for o in circles:
        pts += [(o.center[0] - o.radius, o.center[1] - o.radius)]
        pts += [(o.center[0] + o.radius, o.center[1] + o.radius)]
    for shape in others:  # other shapes: their bounding circle's box
        (cx, cy), r = shape.bounding_circle()
        pts += [(cx - r, cy - r), (cx + r, cy + r)]
    pts = np.array(pts, dtype=float)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    grow = 0.25 * np.maximum(hi - lo, 0.1)
    lo, hi = lo - grow, hi + grow
    centers = np.array([o.center for o in circles]).reshape(-1, 2)
    reach = np.array([o.radius for o in circles])
    radii = np.array([a.radius for a in agents])
    rng = np.random.default_rng(seed)
    rows: list[dict] = []
    attempts = 0
    while len(rows) < count:
        attempts += 1
        if attempts > 100 * count + 1000:
            raise ScenarioError(
                "--random-starts", "could not draw feasible starts; the free space is too small"
            )
        xy = rng.uniform(lo, hi, size=(len(agents), 2))
        theta = rng.uniform(-np.pi, np.pi, size=len(agents))
        gap_obs = np.linalg.norm(xy[:, None, :] - centers[None], axis=-1) - reach - radii[:, None]
        gap_ag = np.linalg.norm(xy[:, None] - xy[None], axis=-1) - radii[:, None] - radii[None]
        gap_ag[np.diag_indices(len(agents))] = np.inf
        if (gap_obs.size and gap_obs.min() <= margin) or gap_ag.min() <= margin:
            continue
        if any(o.clearance(xy, radii).min() <= margin for o in others):
            continue
        rows.append(
            {
                f"agents.{a.name}.start": [float(xy[i, 0]), float(xy[i, 1]), float(theta[i])]
                for i, a in enumerate(agents)
            }
        )
    return rows
