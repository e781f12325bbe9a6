"""Grasping a bar and a sphere with 3D fingers from random end-effector starts (issue 27, item 1,
the 3D part): `grasp3d_bar` (a capsule bar lying in the arms' plane, three fingers per hand in
cone segments closing onto its round ends), the same hands on the thesis's object lifted to a
sphere (radius 0.1 about the origin), and the built-in `grasp3d` (its open fingers and the
hybrid law) for comparison.

    python studies/grasp3d_shapes.py [--starts 1000] [--seed 1] [--workers 2] [--out FILE.json]
        [--objects bar,sphere,grasp3d]

Each start draws both hands' poses as `dualarm sweep --random-starts` does for the arms'
scenario (uniform in its box, any heading, clear of the object and each other), keeps every
other key of the grasp, and runs the whole grasp: the hands to their goals, then each hand's
fingers onto the object's 3D solid (`dualarm.grasp.solid`). Reported: how many are held (the
summary's `grasp.held`: hands converged, every fingertip within the grip distance of the
surface and at rest, none ever inside), the least gap of a fingertip to the solid over every
recorded time of every run, the least finger margin (every constraint, the object's included).
Writes studies/results/grasp3d_shapes.json.
"""

from __future__ import annotations

import argparse
import copy
import json
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def objects() -> dict[str, dict]:
    from dualarm.scenario_files import load_raw

    bar = load_raw("grasp3d_bar")
    sphere = copy.deepcopy(bar)  # the thesis's disc, lifted to a sphere, with the same hands
    sphere["arms"]["obstacles"][0] = {"name": "object", "center": [0.0, 0.0], "radius": 0.1}
    return {"bar": bar, "sphere": sphere, "grasp3d": load_raw("grasp3d")}


def one(args: tuple[dict, dict]) -> dict:
    from dualarm.config import configure
    from dualarm.scenario_files import apply_overrides
    from dualarm.scenario_kind import load_scenario
    from dualarm.simulation import simulate

    configure()
    raw, row = args
    arms = apply_overrides(copy.deepcopy(raw["arms"]), row)
    scenario = load_scenario({**raw, "arms": arms})
    traj = simulate(scenario)
    s = traj.summary()
    d = traj.data
    closing = d.time.values >= s["grasp"]["hands_t_final"]  # the fingers' own stage
    return {
        "held": bool(s["grasp"]["held"]),
        "hands_converged": bool(s["grasp"]["hands_converged"]),
        "fingers_closed": bool(s["grasp"]["fingers_closed"]),
        "never_inside": bool(s["grasp"]["fingers_never_inside_object"]),
        "gap": float(d.finger_gap.min()),  # over the whole run, the approach included
        "gap_closing": float(d.finger_gap.values[closing].min()),
        "final_gap": max(f["gap_to_object"] for f in s["fingers"]),
        "margin": min(min(f["min_margin"].values()) for f in s["fingers"]),
        "margins": {c: float(v) for c, v in s["min_margin"].items()},
        "row": row,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--starts", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--objects", default="bar,sphere,grasp3d")
    parser.add_argument("--out", type=Path, default=RESULTS / "grasp3d_shapes.json")
    args = parser.parse_args()
    from dualarm.scenario_kind import load_scenario
    from dualarm.sweep.axes import random_starts

    wanted = args.objects.split(",")
    rows_out = []
    for name, raw in objects().items():
        if name not in wanted:
            continue
        rows = random_starts(load_scenario(raw).arms, args.starts, seed=args.seed)
        began = time.perf_counter()
        with ProcessPoolExecutor(args.workers) as pool:
            runs = list(pool.map(one, [(raw, r) for r in rows], chunksize=8))
        failed = [r for r in runs if not r["held"]]
        constraints = runs[0]["margins"]
        rows_out.append({
            "object": name, "runs": len(runs), "held": sum(r["held"] for r in runs),
            "hands_converged": sum(r["hands_converged"] for r in runs),
            "fingers_closed": sum(r["fingers_closed"] for r in runs),
            "never_inside": sum(r["never_inside"] for r in runs),
            "least_gap": min(r["gap"] for r in runs),
            "least_gap_while_closing": min(r["gap_closing"] for r in runs),
            "largest_final_gap": max(r["final_gap"] for r in runs),
            "least_finger_margin": min(r["margin"] for r in runs),
            "least_margin": {c: min(r["margins"][c] for r in runs) for c in constraints},
            "failed": [
                {k: r[k] for k in ("row", "hands_converged", "fingers_closed", "never_inside",
                                   "gap")}
                for r in failed
            ],
            "seed": args.seed, "wall_s": round(time.perf_counter() - began, 1),
        })  # fmt: skip
        print(json.dumps({k: v for k, v in rows_out[-1].items() if k != "failed"}), flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(rows_out, indent=1) + "\n")


if __name__ == "__main__":
    main()
