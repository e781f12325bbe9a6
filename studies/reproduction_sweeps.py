"""The parameter sweeps behind docs/reproduction.md, as vmapped batches.

    python studies/reproduction_sweeps.py [fig4 fig7 fig5_onpath first_law]

Each table is written to studies/results/<name>.csv (one row per run) and printed.
"""

from __future__ import annotations

import csv
import itertools
import sys
import time
from pathlib import Path

import numpy as np

import dualarm as da
from dualarm.batch import run_batch

RESULTS = Path(__file__).resolve().parent / "results"


def grid_rows(name, grid, fixed=None, law=None):
    keys = list(grid)
    combos = list(itertools.product(*grid.values()))
    scenarios = [
        da.load_scenario(name, {**(fixed or {}), **dict(zip(keys, c, strict=True))}) for c in combos
    ]
    rows = run_batch(scenarios, law=law)
    out = []
    for combo, row in zip(combos, rows, strict=True):
        out.append(
            {
                **dict(zip(keys, combo, strict=True)),
                "reason": row["reason"],
                "t_final": round(row["t_final"], 3),
                "max_position_error": float(np.max(row["position_error"])),
            }
        )
    return out


def path_point(base, agent, fraction):
    traj = da.simulate(da.load_scenario("fig4", {**base, "solver.t_max": 60.0}))
    d = traj.data.sel(agent=agent)
    x, y = d.x.values, d.y.values
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])
    i = int(np.searchsorted(arc, fraction * arc[-1]))
    return [round(float(x[i]), 3), round(float(y[i]), 3)]


def fig4():
    return grid_rows(
        "fig4",
        {
            "field.k": [3.0, 4.0, 6.0, 8.0, 20.0, 40.0, 80.0],
            "field.eps_nh": [1e-3, 0.1, 1.0],
            "field.Kc": [0.001, 0.1, 1.0],
        },
        {"solver.t_max": 40.0, "solver.dt": 1e-4},
    )


def fig7():
    return grid_rows(
        "fig7",
        {"field.k": [6.0, 72.0], "field.eps_nh": [1e-3, 1e-2, 0.1], "field.Kc": [0.001, 0.1, 1.0]},
        {"solver.t_max": 40.0},
    )


def first_law():
    return grid_rows(
        "fig4",
        {
            "field.k": [4.0, 6.0, 10.0, 80.0],
            "field.eps_nh": [1e-3, 1e-2, 0.1],
            "field.Kc": [0.001, 0.1],
        },
        {"solver.t_max": 30.0, "solver.dt": 1e-4},
        law="first",
    )


def fig5_onpath():
    """An obstacle of radius 0.03 centred on the leader's unobstructed fig4 path."""
    rows = []
    for k, eps, kc in [(80.0, 0.1, 0.001), (6.0, 0.01, 0.1)]:
        base = {"field.k": k, "field.eps_nh": eps, "field.Kc": kc, "solver.dt": 1e-4}
        for fraction in (0.3, 0.5, 0.7):
            centre = path_point(base, "leader", fraction)
            [row] = grid_rows(
                "fig5",
                {"field.k": [k]},
                {**base, "solver.t_max": 60.0, "obstacles.obstacle.center": centre},
            )
            rows.append(
                {
                    "arc_fraction": fraction,
                    "center": centre,
                    **row,
                    "field.eps_nh": eps,
                    "field.Kc": kc,
                }
            )
    return rows


TABLES = {"fig4": fig4, "fig7": fig7, "first_law": first_law, "fig5_onpath": fig5_onpath}


def main(names):
    RESULTS.mkdir(exist_ok=True)
    for name in names or TABLES:
        t0 = time.perf_counter()
        rows = TABLES[name]()
        with (RESULTS / f"{name}.csv").open("w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
        print(f"## {name} ({time.perf_counter() - t0:.0f} s)")
        for row in rows:
            print("  ", row)


if __name__ == "__main__":
    main(sys.argv[1:])
