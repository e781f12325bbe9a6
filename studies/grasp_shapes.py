"""Grasping a box and a bar from random end-effector starts (issue 27, item 1, the kinematic
grasp): `grasp_box` (made from the object by its [approach] table), `grasp_bar` (a capsule on
its side, written by hand), `grasp_capsule` (a capsule grasped at its waist, [approach]), a
turned and moved box ([approach]: the formation a reflection about its symmetry line) and the
thesis's disc with the same hands ([approach]).

    python studies/grasp_shapes.py [--starts 1000] [--seed 1] [--workers 2] [--out FILE.json] \
        [--objects box bar capsule box_turned disc]

Each start draws both hands' poses as `dualarm sweep --random-starts` does for the arms'
scenario (uniform in its box, any heading, clear of the object and each other), keeps every
other key of the grasp, and runs the whole grasp: the hands to the faces under the modulated
law, then each hand's fingers onto the object. Where the scenario has an [approach] table the
grasp is made from the object for each start (the grasp axis the one closest to the line
between that start's hands: the box's faces, the capsule's waist, the disc's diameter on it).
Reported: how many are held (the summary's `grasp.held`: hands converged, every fingertip
within the grip distance of the surface and at rest, none ever inside), the least gap of a
fingertip to the object, the least finger margin. Writes studies/results/grasp_shapes.json.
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

    box, bar, capsule = load_raw("grasp_box"), load_raw("grasp_bar"), load_raw("grasp_capsule")
    disc = copy.deepcopy(box)  # the thesis's disc, under the same law
    disc["arms"]["obstacles"][0] = {"name": "object", "center": [0.0, 0.0], "radius": 0.1}
    turned = copy.deepcopy(box)  # not symmetric about either axis of the world
    turned["arms"]["obstacles"][0].update(center=[0.05, -0.02], angle=0.5)
    return {"box": box, "bar": bar, "capsule": capsule, "box_turned": turned, "disc": disc}


def one(args: tuple[dict, dict]) -> dict:
    from dualarm.config import configure
    from dualarm.scenario_files import apply_overrides
    from dualarm.scenario_kind import load_scenario
    from dualarm.simulation import simulate

    configure()
    raw, row = args
    arms = apply_overrides(copy.deepcopy(raw["arms"]), row)
    scenario = load_scenario({**raw, "arms": arms})
    s = simulate(scenario).summary()
    return {
        "held": bool(s["grasp"]["held"]),
        "hands_converged": bool(s["grasp"]["hands_converged"]),
        "fingers_closed": bool(s["grasp"]["fingers_closed"]),
        "never_inside": bool(s["grasp"]["fingers_never_inside_object"]),
        # inside only before the fingers closed: carried open by the hand in the approach
        "inside_after_closing": bool(min(f["min_margin"]["object"] for f in s["fingers"]) <= 0),
        "gap": min(f["gap_to_object"] for f in s["fingers"]),
        "margin": min(min(f["min_margin"].values()) for f in s["fingers"]),
        "row": row,
        "leader_goal": list(scenario.arms.agents[0].goal),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--starts", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=RESULTS / "grasp_shapes.json")
    parser.add_argument("--objects", nargs="+", help="only these (their rows replace the file's)")
    args = parser.parse_args()
    from dualarm.scenario_kind import load_scenario
    from dualarm.sweep.axes import random_starts

    rows_out = []
    chosen = {k: v for k, v in objects().items() if not args.objects or k in args.objects}
    for name, raw in chosen.items():
        rows = random_starts(load_scenario(raw).arms, args.starts, seed=args.seed)
        began = time.perf_counter()
        with ProcessPoolExecutor(args.workers) as pool:
            runs = list(pool.map(one, [(raw, r) for r in rows]))
        failed = [r["row"] for r in runs if not r["held"]]
        rows_out.append({
            "object": name, "runs": len(runs), "held": sum(r["held"] for r in runs),
            "hands_converged": sum(r["hands_converged"] for r in runs),
            "fingers_closed": sum(r["fingers_closed"] for r in runs),
            "never_inside": sum(r["never_inside"] for r in runs),
            "inside_after_closing": sum(r["inside_after_closing"] for r in runs),
            "least_gap": min(r["gap"] for r in runs),
            "least_finger_margin": min(r["margin"] for r in runs),
            "failed_starts": failed, "seed": args.seed,
            "wall_s": round(time.perf_counter() - began, 1),
        })  # fmt: skip
        print(json.dumps({k: v for k, v in rows_out[-1].items() if k != "failed_starts"}))
    if args.objects and args.out.exists():  # the other objects' rows stay
        kept = [r for r in json.loads(args.out.read_text()) if r["object"] not in chosen]
        order = list(objects())
        rows_out = sorted(kept + rows_out, key=lambda r: order.index(r["object"]))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(rows_out, indent=1) + "\n")


if __name__ == "__main__":
    main()
