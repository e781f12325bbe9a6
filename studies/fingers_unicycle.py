"""Unicycle fingertips: random starts of `fingers_unicycle` (fig8's two fingers, each a planar
unicycle descending the same φ_i), beside the holonomic fingers of the same scenario from the
same start positions, and two variants of the unicycles' turning (issue 27, item 5).

    python studies/fingers_unicycle.py [--starts 1000] [--seed 1] [--out FILE.json]

The starts are those `dualarm sweep fingers_unicycle --random-starts N --seed S` draws
(`dualarm.fingers.starts`): each fingertip uniform by area over its sector, 1 % in from each
edge, its heading uniform in [−π, π). The variants: the scenario's K_omega = 3 rad/s/rad;
the default K_omega = 20; reverse = false (always turn to face −∇φ_i); holonomic fingertips
(the law (5.3)) from the same positions. Reported per variant: how many runs converge (every
fingertip within `stop.position_tol` of its goal), the time to converge, and the least margin
of each constraint over every step of every run (distances in m, the angle in rad) — the claim
is that none is ever ≤ 0. Writes studies/results/fingers_unicycle.json.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter
from pathlib import Path

import numpy as np

from dualarm.config import configure
from dualarm.fingers.run import CONSTRAINTS, run_finger_rows
from dualarm.fingers.starts import random_finger_starts
from dualarm.scenario_files import apply_overrides, load_raw
from dualarm.scenario_kind import load_scenario

RESULTS = Path(__file__).resolve().parent / "results"
CHUNK = 250


def holonomic(raw: dict) -> dict:
    """The same scenario with holonomic fingertips (no headings, no [unicycle])."""
    fingers = [{k: v for k, v in f.items() if k != "heading"} for f in raw["fingers"]]
    out = {k: v for k, v in raw.items() if k not in ("agent", "unicycle")}
    return {**out, "fingers": fingers}


def start_margins(sc) -> np.ndarray:
    """(3,): the least margin of each constraint at the start (2D two-sided sectors)."""
    out = []
    for f in sc.fingers:
        d_min, d_max, span, center = f.region
        rho = float(np.hypot(*f.start))
        psi = (np.arctan2(f.start[1], f.start[0]) - center + np.pi) % (2 * np.pi) - np.pi
        out.append([d_max - rho, rho - d_min, span - abs(psi)])
    return np.min(out, axis=0)


def study(raw: dict, rows: list[dict], agent: str) -> dict:
    """Run every row of overrides in batches and tabulate the outcome."""
    scenarios = [load_scenario(apply_overrides(raw, row)) for row in rows]
    began = time.perf_counter()
    parts: dict[str, list[np.ndarray]] = {"status": [], "min_margin": [], "error": [], "t": []}
    for k in range(0, len(scenarios), CHUNK):
        chunk = scenarios[k : k + CHUNK]
        out = run_finger_rows(chunk, CHUNK)
        n = len(chunk)
        parts["status"].append(out["status"][:n])
        parts["min_margin"].append(out["min_margin"][:n])
        parts["error"].append(out["position_error"][:n].max(axis=1))
        parts["t"].append(out["t_final"][:n])
    status, margin = np.concatenate(parts["status"]), np.concatenate(parts["min_margin"])
    error, t_final = np.concatenate(parts["error"]), np.concatenate(parts["t"])
    arrived = error <= scenarios[0].stop.position_tol
    least = margin.reshape(len(rows), -1, len(CONSTRAINTS)).min(axis=(0, 1))
    at_start = np.min([start_margins(s) for s in scenarios], axis=0)
    return {
        "scenario": raw.get("name", "fingers"),
        "agent": agent,
        "runs": len(rows),
        "arrived": int(arrived.sum()),
        "statuses": dict(Counter(int(s) for s in status)),
        "least_margin": dict(zip(CONSTRAINTS, map(float, least), strict=True)),
        "least_start_margin": dict(zip(CONSTRAINTS, map(float, at_start), strict=True)),
        "violations": int(np.sum(margin <= 0)),
        "t_converge": {
            "median": float(np.median(t_final[arrived])),
            "p99": float(np.percentile(t_final[arrived], 99)),
            "max": float(t_final[arrived].max()),
        },
        "wall_s": round(time.perf_counter() - began, 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--starts", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", type=Path, default=RESULTS / "fingers_unicycle.json")
    args = parser.parse_args()
    configure()  # float64, as every public entry point does
    raw = {**load_raw("fingers_unicycle"), "name": "fingers_unicycle"}
    rows = random_finger_starts(load_scenario(raw), args.starts, args.seed)
    positions = [{k: v for k, v in r.items() if k.endswith(".start")} for r in rows]
    variants = [  # (label, scenario, rows): the scenario's gains, the defaults', no reversing
        ("unicycle", raw, rows),
        ("unicycle K_omega=20", {**raw, "unicycle": {**raw["unicycle"], "K_omega": 20.0}}, rows),
        ("unicycle reverse=false", {**raw, "unicycle": {**raw["unicycle"], "reverse": False}},
         rows),
        ("holonomic", holonomic(raw), positions),
    ]  # fmt: skip
    results = [{**study(r, rs, label), "seed": args.seed} for label, r, rs in variants]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=1) + "\n")
    for r in results:
        print(json.dumps(r))


if __name__ == "__main__":
    main()
