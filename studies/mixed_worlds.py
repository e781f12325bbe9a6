"""Random worlds of 3–6 mixed circles, capsules and boxes: random starts of a law in each.

    python studies/mixed_worlds.py [--worlds 32] [--starts 32] [--seed 4] [--law modulated]
                                   [--scales 1,10,0.1] [--base fig4|ring3|off_centre5]
                                   [--out studies/results/mixed_worlds.json]

Each world is the base scenario (fig4: two agents in a mirror formation around the object at the
origin; ring3: three around it 120° apart; off_centre5: five around an object at (0.3, −0.2) with
a rotation formation) plus 3–6 obstacles drawn at random — shape uniform among circle, capsule
and box, size 0.03–0.15 m, position uniform in [−1, 1]², any angle, boxes rounded or not —
redrawn until every obstacle keeps 0.06 m from the object and from every goal and the obstacles
do not overlap. The law and k are left out (the scenario's default law, unless --law). Every
world is then run from ``--starts`` random feasible starts (``dualarm sweep --random-starts``'s
draw), at every length scale of ``--scales`` (every length ×s, nothing else changed).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from dualarm.end_effectors.batch import run_batch
from dualarm.errors import ScenarioError
from dualarm.scenario_files import load_raw
from dualarm.scenario_kind import load_scenario
from dualarm.sweep.axes import random_starts

RESULTS = Path(__file__).resolve().parent / "results"
GAP = 0.06  # m: every drawn obstacle keeps this from the object and from every goal


def off_centre5() -> dict:
    """Five agents around an off-centre object, a rotation formation from the leader."""
    centre = (0.3, -0.2)
    agents = [{"name": "leader", "start": [1.0, 0.8, 0.0], "goal": [0.405, -0.2, -math.pi]}]
    edges = []
    for k in range(1, 5):
        agents.append({"name": f"f{k}", "start": [-1.0 + 0.4 * k, 1.0, 0.0]})
        edges.append({
            "source": "leader", "target": f"f{k}", "kind": "rotation",
            "angle": 2 * math.pi * k / 5, "center": list(centre),
        })  # fmt: skip
    return {
        "agents": agents,
        "formation": edges,
        "obstacles": [{"name": "object", "center": list(centre), "radius": 0.1}],
    }


def base_raw(name: str) -> dict:
    if name == "off_centre5":
        raw = off_centre5()
    else:
        raw = load_raw(name)
        raw = {k: raw[k] for k in ("agents", "formation", "obstacles") if k in raw}
        for a in raw["agents"]:
            a.pop("goal_in_obstacle", None)
    raw["solver"] = {"dt": 1e-3, "t_max": 30.0, "record_dt": 0.01}
    return raw


def random_obstacle(rng: np.random.Generator, i: int) -> dict:
    kind = rng.choice(["circle", "capsule", "box"])
    c = rng.uniform(-1.0, 1.0, 2)
    size = rng.uniform(0.03, 0.15)
    if kind == "circle":
        return {"name": f"o{i}", "center": c.tolist(), "radius": size}
    angle = rng.uniform(0, math.pi)
    axis = np.array([math.cos(angle), math.sin(angle)])
    if kind == "capsule":
        half = rng.uniform(0.05, 0.3)
        return {
            "name": f"o{i}", "shape": "capsule", "a": (c - half * axis).tolist(),
            "b": (c + half * axis).tolist(), "radius": size / 2,
        }  # fmt: skip
    w, h = 2 * size, rng.uniform(0.03, 2 * size)
    rounded = float(rng.uniform(0, min(w, h) / 2)) if rng.random() < 0.5 else 0.0
    return {
        "name": f"o{i}", "shape": "box", "center": c.tolist(), "size": [w, h],
        "angle": angle, "radius": rounded,
    }  # fmt: skip


def random_world(base: dict, rng: np.random.Generator) -> dict:
    """``base`` plus 3–6 random obstacles that keep GAP from the object and every goal."""
    base_scenario = load_scenario(base)
    goals = [base_scenario.agents[0].goal]
    count = int(rng.integers(3, 7))
    while True:
        extra = [random_obstacle(rng, i) for i in range(count)]
        raw = {**base, "obstacles": base["obstacles"] + extra}
        try:
            sc = load_scenario(raw)  # rejects overlapping obstacles, starts inside one
        except ScenarioError:
            continue
        leader_goal = np.array(goals[0][:2])
        points = [leader_goal] + [np.array(o["center"]) for o in base["obstacles"]]
        # the followers' goals at the formation's rest: every agent's rest point around the object
        points += _formation_rest_points(sc)
        if all(
            float(np.min(o.clearance(np.array(points)))) > GAP
            for o in sc.obstacles[len(base["obstacles"]) :]
        ):
            return raw


def _formation_rest_points(sc) -> list[np.ndarray]:
    from dualarm.end_effectors.assemble import edge_map

    leader = np.array(sc.agents[0].goal)
    out = []
    for e in sc.formation:
        m = edge_map(e)
        out.append(np.asarray(m.A) @ leader[:2] + np.asarray(m.b))
    return out


def scaled(raw: dict, s: float) -> dict:
    """Every length ×s (positions, radii, sizes, formation centres and axes) of a raw scenario
    (numbers, not ``pi`` expressions, in its positions)."""
    out = json.loads(json.dumps(raw))
    for a in out["agents"]:
        for key in ("start", "goal"):
            if a.get(key) is not None:
                a[key] = [a[key][0] * s, a[key][1] * s, a[key][2]]
        if "radius" in a:
            a["radius"] = a["radius"] * s
    for o in out["obstacles"]:
        for key in ("center", "a", "b", "size"):
            if key in o:
                o[key] = [x * s for x in o[key]]
        o["radius"] = o.get("radius", 0.0) * s
    for e in out.get("formation", []):
        if "center" in e:
            e["center"] = [x * s for x in e["center"]]
        if "axis_x" in e:
            e["axis_x"] = e["axis_x"] * s
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worlds", type=int, default=32)
    parser.add_argument("--starts", type=int, default=32)
    parser.add_argument("--seed", type=int, default=4)
    parser.add_argument("--law", default=None)
    parser.add_argument("--scales", default="1,10,0.1")
    parser.add_argument("--base", default="fig4")
    parser.add_argument("--out", type=Path, default=RESULTS / "mixed_worlds.json")
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    base = base_raw(args.base)
    rows = []
    for w in range(args.worlds):
        world = random_world(base, rng)
        for s in (float(x) for x in args.scales.split(",")):
            raw = scaled(world, s)
            sc = load_scenario(raw)
            starts = random_starts(sc, args.starts, seed=args.seed * 1000 + w, margin=0.01 * s)
            t0 = time.perf_counter()
            out = run_batch([load_scenario(raw, r) for r in starts], law=args.law)
            reasons = [r["reason"] for r in out]
            rows.append({
                "world": w, "scale": s, "obstacles": len(world["obstacles"]) - 1,
                "law": args.law or sc.law, "runs": len(out),
                "arrived": reasons.count("converged"),
                "collisions": sum(r in ("left_feasible_set",) for r in reasons)
                + sum(r["min_clearance"] <= 0 for r in out),
                "numerical_faults": reasons.count("numerical_fault"),
                "reasons": {k: reasons.count(k) for k in sorted(set(reasons))},
                "min_clearance": float(min(r["min_clearance"] for r in out)),
                "wall_s": round(time.perf_counter() - t0, 1),
            })  # fmt: skip
            r = rows[-1]
            print(f"world {w} ×{s:g}: {r['arrived']}/{r['runs']} arrived, "
                  f"{r['collisions']} collisions, min clearance {r['min_clearance']:.2e} m",
                  flush=True)  # fmt: skip
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(json.dumps(rows, indent=1) + "\n")
    for s in sorted({r["scale"] for r in rows}):
        sel = [r for r in rows if r["scale"] == s]
        runs = sum(r["runs"] for r in sel)
        arrived = sum(r["arrived"] for r in sel)
        print(f"×{s:g}: {arrived}/{runs} arrived ({100 * arrived / runs:.1f} %), "
              f"{sum(r['collisions'] for r in sel)} collisions, "
              f"{sum(r['numerical_faults'] for r in sel)} numerical faults, min clearance "
              f"{min(r['min_clearance'] for r in sel):.2e} m over {len(sel)} worlds")  # fmt: skip


if __name__ == "__main__":
    main()
