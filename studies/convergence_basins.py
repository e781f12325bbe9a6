"""The basin table of docs/convergence.md: every built-in end-effector scenario, every law,
over random feasible starts (every agent, any heading), at the coarse step dt = 1e-3.

    python studies/convergence_basins.py [--starts 1000] [--seed 1] [--laws L,…] [SCENARIO ...]

Each cell is one ``dualarm sweep SCENARIO --law LAW --random-starts N --seed S --set
solver.dt=1e-3 --set solver.t_max=30`` (plus the per-scenario settings below). Writes
studies/results/convergence_basins.json and prints a Markdown table.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from dualarm.sweep import run_sweep

RESULTS = Path(__file__).resolve().parent / "results"
COMMON = ["solver.dt=1e-3", "solver.t_max=30"]
# fig4/robust are the thesis's k = 80 field; the second law is measured there and at the k = 6
# the docs use, the hybrid law at k = 6 (its recommended field).
CELLS = [
    ("fig4", "second", []),
    ("fig4", "second", ["field.k=6"]),
    ("fig4", "hybrid", ["field.k=6"]),
    ("fig4", "hybrid", []),
    ("fig5", "second", []),
    ("fig5", "hybrid", []),
    ("fig6", "second", []),
    ("fig6", "hybrid", []),
    ("fig7", "second", []),
    ("fig7", "hybrid", []),
    ("robust", "second", ["field.k=6"]),
    ("robust", "hybrid", ["field.k=6"]),
    ("ring3", "second", []),
    ("ring3", "hybrid", []),
    ("ring4", "second", []),
    ("ring4", "hybrid", []),
    ("fig4_first", "first", []),
    ("fig4_first", "first-z", []),
    ("fig4_first", "hybrid", []),
    # the modulated law (the default): law and k left to it, on every built-in and a mixed world
    *(
        (name, "modulated", [])
        for name in (
            "fig4",
            "fig5",
            "fig6",
            "fig7",
            "robust",
            "ring3",
            "ring4",
            "fig4_first",
            "arm_link",
            "cluttered",
        )
    ),  # fmt: skip
    ("arm_link", "hybrid", ["field.k=6"]),
    ("cluttered", "hybrid", []),
]


def cell(name: str, law: str, extra: list[str], starts: int, seed: int) -> dict:
    overrides = COMMON + extra
    t0 = time.perf_counter()
    result = run_sweep(name, overrides=overrides, random_start_count=starts, seed=seed, law=law)
    wall = time.perf_counter() - t0
    d = result.data
    ok = d["arrived"].values
    tf = d["t_final"].values[ok]
    causes = result.summary()["stall_causes"] if "cause" in d else {}
    sets = " ".join(f"--set {o}" for o in overrides)
    return {
        "scenario": name,
        "law": law,
        "settings": extra,
        "runs": int(d.sizes["run"]),
        "arrived": int(ok.sum()),
        "success_rate": float(ok.mean()),
        "reasons": {r: int((d["reason"].values == r).sum()) for r in set(d["reason"].values)},
        "stall_causes": causes,
        "t_median": float(np.median(tf)) if tf.size else None,
        "t_p95": float(np.percentile(tf, 95)) if tf.size else None,
        "min_clearance": float(np.nanmin(d["min_clearance"].values)),
        "wall_s": round(wall, 1),
        "command": (
            f"dualarm sweep {name} --law {law} --random-starts {starts} --seed {seed} {sets}"
        ),
    }


def markdown(rows: list[dict]) -> str:
    lines = [
        "| scenario | law | settings | arrived | t median / p95 (s) | min clearance (m) "
        "| failures |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        fails = {k: v for k, v in r["reasons"].items() if k != "converged"}
        fails.update({f"cause {k}": v for k, v in r["stall_causes"].items()})
        t = "–" if r["t_median"] is None else f"{r['t_median']:.2f} / {r['t_p95']:.2f}"
        lines.append(
            f"| {r['scenario']} | {r['law']} | {' '.join(r['settings']) or 'as built in'} | "
            f"{r['arrived']}/{r['runs']} ({100 * r['success_rate']:.1f} %) | {t} | "
            f"{r['min_clearance']:.2e} | {', '.join(f'{k} {v}' for k, v in fails.items())} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*")
    parser.add_argument("--starts", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--laws", help="only these laws' cells (comma-separated)")
    args = parser.parse_args()
    laws = args.laws.split(",") if args.laws else None
    picked = [
        c
        for c in CELLS
        if (not args.names or c[0] in args.names) and (laws is None or c[1] in laws)
    ]
    rows = [cell(name, law, extra, args.starts, args.seed) for name, law, extra in picked]
    RESULTS.mkdir(exist_ok=True)
    path = RESULTS / "convergence_basins.json"
    # a partial rerun (named scenarios) replaces those rows and keeps the others
    partial = bool(args.names or laws)
    kept = json.loads(path.read_text()) if partial and path.exists() else []
    key = lambda r: (r["scenario"], r["law"], tuple(r["settings"]))  # noqa: E731
    fresh = {key(r) for r in rows}
    rows = [r for r in kept if key(r) not in fresh] + rows
    order = {(n, law, tuple(x)): i for i, (n, law, x) in enumerate(CELLS)}
    rows.sort(key=lambda r: order.get(key(r), len(order)))
    path.write_text(json.dumps(rows, indent=1) + "\n")
    print(markdown(rows))


if __name__ == "__main__":
    main()
