"""A run's summary as terminal lines, in the format the built-in kinds share (end effectors,
fingers, networks, grasps): the verdict, stalled agents, one aligned row per agent, V and the
smallest clearance. A kind with another summary says its own (``ScenarioKind.summary_lines``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

TABLE_AGENTS, TABLE_SHOWN = 20, 10  # more agents than this: the table shows the worst ones


def number(value: float | None, spec: str = ".4g") -> str:
    return "n/a" if value is None else format(value, spec)


def _coords(values: list, heading: bool = False) -> str:
    """``(x, y, θ)``, θ wrapped to (−π, π] where ``heading`` (a goal of 3π/2 is −π/2)."""
    if heading and values and values[-1] is not None:
        values = [*values[:-1], math.remainder(values[-1], 2 * math.pi)]
    return "(" + ", ".join(number(x, ".3f") for x in values) + ")"


def agent_rows(agents: list[dict]) -> list[str]:
    """One aligned plain line per agent (header first): columns as wide as their widest
    entry, so nothing is cut off at any terminal width. Points (fingers) have no heading."""
    poses = any(a["heading_error"] is not None for a in agents)
    dim = len(agents[0]["final"]) if agents else 3
    axes = "(x, y, θ)" if poses else ("(x, y, z)" if dim == 3 else "(x, y)")
    rows = [["agent", f"final {axes}", f"goal {axes}", "|Δq| (m)"] + (["|Δθ| (rad)"] * poses)]
    for a in agents:
        error = number(a["position_error"], ".2e")
        row = [a["name"], _coords(a["final"], poses), _coords(a["goal"], poses), error]
        rows.append(row + [number(a["heading_error"], ".2e")] * poses)
    widths = [max(len(r[c]) for r in rows) for c in range(len(rows[0]))]
    return ["  ".join(v.ljust(w) for v, w in zip(r, widths, strict=True)).rstrip() for r in rows]


def arrivals(agents: list[dict], tolerances: Mapping[str, float]) -> str:
    """``agents at their goals: 60 of 64 (within 0.01 m, 0.05 rad)``."""
    tol_q, tol_th = tolerances.get("position", math.inf), tolerances.get("heading", math.inf)
    done = sum(
        (a["position_error"] is not None and a["position_error"] <= tol_q)
        and (a["heading_error"] is None or a["heading_error"] <= tol_th)
        for a in agents
    )
    within = ", ".join(f"{v:g} {u}" for v, u in ((tol_q, "m"), (tol_th, "rad")) if v < math.inf)
    return f"agents at their goals: {done} of {len(agents)}" + (
        f" (within {within})" * bool(within)
    )


def lyapunov_change(v0: float | None, v1: float | None) -> str:
    """``V(0) → V(end)``, and the change itself where the two print the same (a swarm's V,
    a sum of many φ near 1, moves in its last digits)."""
    text = f"{number(v0)} → {number(v1)}"
    if v0 is not None and v1 is not None and number(v0) == number(v1):
        text += f" (ΔV = {v1 - v0:.2g})"
    return text


def run_summary_lines(s: Mapping[str, Any]) -> list[str]:
    """The lines of a summary in the built-in kinds' format, the verdict first."""
    lines = [
        f"{s['scenario']} law={s['law']} solver={s['solver']}: {s['reason']} at t = "
        f"{s['t_final']:.4g} s ({s['steps']} steps, {s['rejected_steps']} refused, "
        f"{s['wall_s']:.2f} s wall)"
    ]
    if s.get("stalled_agents"):
        stalled = ", ".join(f"{k}: {v}" for k, v in s["stalled_agents"].items())
        verdict = "arrived as declared" if s.get("arrived") else "did not arrive"
        lines.append(f"stalled agents ({verdict}): {stalled}")
    if s.get("rejected_steps"):  # what "refused" counts, where there are any
        lines.append(
            f"refused steps: {s['rejected_steps']} tried and taken again smaller (the step's "
            "error over tolerance, or it left the feasible set)"
        )
    agents = s["agents"]
    if len(agents) > TABLE_AGENTS:  # a swarm: the agents farthest from their goals
        agents = sorted(agents, key=lambda a: -(a["position_error"] or math.inf))[:TABLE_SHOWN]
        lines.append(
            f"{TABLE_SHOWN} of {len(s['agents'])} agents, farthest from the goal first "
            "(all of them: --json or --out DIR)"
        )
    lines += agent_rows(agents)
    if len(s["agents"]) > TABLE_AGENTS:  # a swarm: how many arrived says more than V
        lines.append(arrivals(s["agents"], s.get("tolerances", {})))
    lines.append(f"V: {lyapunov_change(s['V_initial'], s['V_final'])}; "
                 f"min clearance {number(s['min_clearance'])} m")  # fmt: skip
    return lines
