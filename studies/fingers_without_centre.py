"""Angles without a central unit: random starts of `fingers_relative` (three fingers, each
keeping its distance band to the others and the angle at itself between its two neighbours,
from relative positions only; issue 27, item 3).

    python studies/fingers_without_centre.py [--starts 1000] [--seed 1] [--out FILE.json]

Each start puts the three fingers uniformly in a 60 mm square and keeps the draw if it
satisfies every constraint (every pair 8–35 mm apart, every interior angle of the oriented
triangle within 60° ± 30°: the scenario's validation), then runs the law (5.2) in batches.
Reported: how many converge (every edge's formation error ≤ 1e-5 m) and the least margin of
each constraint over every step of every run — the claim is that none is ever ≤ 0. Writes
studies/results/fingers_without_centre.json.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter
from pathlib import Path

import numpy as np

from dualarm.config import configure
from dualarm.errors import ScenarioError
from dualarm.network.run import run_network_rows
from dualarm.scenario_files import load_raw
from dualarm.scenario_kind import load_scenario

RESULTS = Path(__file__).resolve().parent / "results"
BOX = 0.03  # m: starts uniform in [−BOX, BOX]²
CHUNK = 250
MARGINS = ("max_distance", "min_distance", "angle")


def feasible_starts(raw: dict, count: int, rng: np.random.Generator) -> tuple[list, int]:
    """``count`` scenarios with random feasible starts, and how many draws it took."""
    out, draws = [], 0
    while len(out) < count:
        draws += 1
        starts = rng.uniform(-BOX, BOX, size=(len(raw["agents"]), 2))
        agents = [{**a, "start": s.tolist()} for a, s in zip(raw["agents"], starts, strict=True)]
        try:
            out.append(load_scenario({**raw, "agents": agents}))
        except ScenarioError:
            continue
    return out, draws


def study(raw: dict, starts: int, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    scenarios, draws = feasible_starts(raw, starts, rng)
    began = time.perf_counter()
    status, margins, errors = [], [], []
    for k in range(0, starts, CHUNK):
        chunk = scenarios[k : k + CHUNK]
        out = run_network_rows(chunk, CHUNK)
        n = len(chunk)
        status.append(out["status"][:n])
        margins.append(out["min_margin"][:n])
        errors.append(out["position_error"][:n].max(axis=1))
    margin_all = np.concatenate(margins)
    tol = scenarios[0].stop.position_tol
    least = margin_all.reshape(starts, -1, len(MARGINS)).min(axis=(0, 1))
    return {
        "scenario": raw.get("name", "fingers_relative"),
        "runs": starts,
        "draws": draws,
        "arrived": int(np.sum(np.concatenate(errors) <= tol)),
        "statuses": dict(Counter(int(s) for s in np.concatenate(status))),
        "least_margin": dict(zip(MARGINS, map(float, least), strict=True)),
        "violations": int(np.sum(margin_all <= 0)),
        "seed": seed,
        "wall_s": round(time.perf_counter() - began, 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--starts", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", type=Path, default=RESULTS / "fingers_without_centre.json")
    args = parser.parse_args()
    configure()  # float64, as every public entry point does
    row = study(load_raw("fingers_relative"), args.starts, args.seed)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps([row], indent=1) + "\n")
    print(json.dumps(row))


if __name__ == "__main__":
    main()
