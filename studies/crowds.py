"""Crowds: N agents on a ring swap to the antipodal points, every law over the same random starts.

    python studies/crowds.py [--agents 2,4,8,16,32,64] [--starts 64] [--seed 2]
                             [--laws modulated,hybrid,cbf_qp] [--out studies/results/crowds.json]
    python studies/crowds.py --figure docs/figures/crowd64.png [--agents 64] [--laws modulated]

The standard crossing benchmark of multi-robot collision avoidance: agent i starts near angle
2πi/N on a ring of radius R = 1 m (angle jittered by ±30 % of the spacing, radius by ±10 %,
heading uniform) and its goal is the antipodal ring point, heading outwards. Every agent is a
leader (no formation) of radius ``r`` = 0.25 · (the ring's arc spacing at N = 64) = 0.0245 m,
so the ring is crowded: at N = 64 neighbouring agents start 2.0 r apart on average (surface to
surface ≈ 2 r) and all of them meet at the centre, where their discs would cover
N r² / R² = 3.8 % of the disc of radius R. dt = 1e-3, t_max = 30 s. Each row: success,
collisions (left_feasible_set or a clearance ≤ 0), stalls, numerical faults, time to converge
(median / p95), the smallest clearance.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from dualarm.end_effectors.batch import run_batch
from dualarm.scenario_kind import load_scenario

RESULTS = Path(__file__).resolve().parent / "results"
RING = 1.0
AGENT_RADIUS = 0.25 * 2 * math.pi * RING / 64


def crowd(n: int, rng: np.random.Generator) -> dict:
    """One random start of the N-agent antipodal swap, as a raw scenario."""
    spacing = 2 * math.pi / n
    agents = []
    for i in range(n):
        nominal = spacing * i
        a = nominal + rng.uniform(-0.3, 0.3) * spacing
        r = RING * rng.uniform(0.9, 1.1)
        goal_angle = nominal + math.pi
        agents.append({
            "name": f"a{i}",
            "start": [r * math.cos(a), r * math.sin(a), float(rng.uniform(-math.pi, math.pi))],
            "goal": [RING * math.cos(goal_angle), RING * math.sin(goal_angle), goal_angle],
            "radius": AGENT_RADIUS,
        })  # fmt: skip
    return {
        "name": f"crowd{n}",
        "agents": agents,
        "solver": {"dt": 1e-3, "t_max": 30.0, "record_dt": 0.1},
    }


def feasible_crowds(n: int, count: int, seed: int) -> list:
    """``count`` validated random starts (a draw with two discs overlapping is redrawn)."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        raw = crowd(n, rng)
        q = np.array([a["start"][:2] for a in raw["agents"]])
        gaps = np.linalg.norm(q[:, None] - q[None], axis=-1) + np.eye(n) * 1e9
        if gaps.min() > 2 * AGENT_RADIUS + 0.01:
            out.append(load_scenario(raw))
    return out


def row(n: int, law: str, scenarios: list) -> dict:
    t0 = time.perf_counter()
    out = run_batch(scenarios, law=law)
    wall = time.perf_counter() - t0
    reasons = [r["reason"] for r in out]
    arrived = [r["reason"] == "converged" for r in out]
    tf = np.array([r["t_final"] for r in out])[np.array(arrived, dtype=bool)]
    clear = np.array([r["min_clearance"] for r in out])
    return {
        "agents": n,
        "law": law,
        "runs": len(out),
        "arrived": int(sum(arrived)),
        "success_rate": float(np.mean(arrived)),
        "collisions": int(sum(r == "left_feasible_set" for r in reasons) + (clear <= 0).sum()),
        "reasons": {k: reasons.count(k) for k in sorted(set(reasons))},
        "t_median": float(np.median(tf)) if tf.size else None,
        "t_p95": float(np.percentile(tf, 95)) if tf.size else None,
        "min_clearance": float(np.nanmin(clear)),
        "wall_s": round(wall, 1),
        "evaluation": out[0]["evaluation"],
    }


def markdown(rows: list[dict]) -> str:
    lines = [
        "| agents | law | arrived | collisions | other ends | t median / p95 (s) "
        "| min clearance (m) |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        other = {k: v for k, v in r["reasons"].items() if k != "converged"}
        t = "–" if r["t_median"] is None else f"{r['t_median']:.2f} / {r['t_p95']:.2f}"
        lines.append(
            f"| {r['agents']} | {r['law']} | {r['arrived']}/{r['runs']} "
            f"({100 * r['success_rate']:.1f} %) | {r['collisions']} | "
            f"{', '.join(f'{k} {v}' for k, v in other.items()) or '–'} | {t} | "
            f"{r['min_clearance']:.2e} |"
        )
    return "\n".join(lines)


def figure(n: int, law: str, seed: int, path: Path) -> None:
    """The first random start of the N-agent swap under ``law``: every path, and the agents
    at four instants (a picture of how the crowd passes the centre)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import dualarm

    traj = dualarm.simulate(feasible_crowds(n, 1, seed + n)[0], law=law)
    d = traj.data
    x, y, t = d.x.values, d.y.values, d.time.values
    moments = [int(k) for k in np.linspace(0, len(t) - 1, 4)]
    fig, axes = plt.subplots(1, 4, figsize=(16, 4.4), constrained_layout=True)
    colours = plt.cm.hsv(np.linspace(0, 1, n, endpoint=False))
    for ax, k in zip(axes, moments, strict=True):
        for i in range(n):
            ax.plot(x[: k + 1, i], y[: k + 1, i], lw=0.6, color=colours[i])
            ax.add_patch(plt.Circle((x[k, i], y[k, i]), AGENT_RADIUS, color=colours[i]))
        ax.set_aspect("equal")
        ax.set_xlim(-1.2, 1.2)
        ax.set_ylim(-1.2, 1.2)
        ax.set_title(f"t = {t[k]:.2f} s")
    fig.suptitle(
        f"{n} agents swap to the antipodal ring points, {law} law: {d.attrs['reason']} at "
        f"t = {t[-1]:.2f} s, smallest clearance {float(np.nanmin(d.min_clearance)):.1e} m"
    )
    fig.savefig(path, dpi=90)
    print(f"figure: {path}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", default="2,4,8,16,32,64")
    parser.add_argument("--starts", type=int, default=64)
    parser.add_argument("--seed", type=int, default=2)
    parser.add_argument("--laws", default="modulated,hybrid,cbf_qp")
    parser.add_argument("--out", type=Path, default=RESULTS / "crowds.json")
    parser.add_argument("--figure", type=Path, help="draw one run instead (the first N, law)")
    args = parser.parse_args()
    if args.figure is not None:
        figure(int(args.agents.split(",")[-1]), args.laws.split(",")[0], args.seed, args.figure)
        return
    rows = []
    for n in (int(x) for x in args.agents.split(",")):
        scenarios = feasible_crowds(n, args.starts, args.seed + n)
        for law in args.laws.split(","):
            rows.append(row(n, law, scenarios))
            print(markdown(rows[-1:]).splitlines()[-1], flush=True)
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(json.dumps(rows, indent=1) + "\n")
    print(markdown(rows))


if __name__ == "__main__":
    main()
