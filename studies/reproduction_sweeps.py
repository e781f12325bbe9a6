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
from dualarm.end_effectors.batch import run_batch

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


def first_law_thesis_reading():
    """(4.1) with θ_nh of (4.2) taken literally (the ``thesis`` reading)."""
    return grid_rows(
        "fig4_first",
        {
            "field.k": [4.0, 5.0, 6.0, 8.0],
            "field.eps_nh": [1e-3, 1e-2, 0.1],
            "field.Kc": [0.001, 0.01, 0.1],
        },
        {"solver.t_max": 30.0, "theta_nh": "thesis"},
    )


def misc():
    """The single numbers quoted in docs/reproduction.md outside the tables."""
    rows = []
    for dt in (1e-4, 2e-4, 4e-4):
        s = da.simulate(da.load_scenario("fig4", {"solver.dt": dt})).summary()
        rows.append({"what": f"fig4 dt={dt:g}", "reason": s["reason"], "value": s["t_final"]})
    traj = da.simulate("fig4")
    v_dot = traj.data.V_dot.values
    rows.append(
        {
            "what": "fig4 share of samples with V_dot > 0",
            "reason": "",
            "value": float(np.mean(v_dot > 0)),
        }
    )
    rows.append({"what": "fig4 largest V_dot", "reason": "", "value": float(v_dot.max())})
    s = da.simulate(da.load_scenario("fig4", {"solver.t_max": 120.0}), law="first-z").summary()
    rows.append(
        {
            "what": "fig4 first-z largest error after 120 s",
            "reason": s["reason"],
            "value": max(a["position_error"] for a in s["agents"]),
        }
    )
    for name in ("fig4", "fig5", "fig7", "ring3"):
        s = da.simulate(name, theta_nh="thesis").summary()
        for a in s["agents"]:
            rows.append(
                {
                    "what": f"{name} theta_nh=thesis {a['name']} error",
                    "reason": s["reason"],
                    "value": a["position_error"],
                }
            )
    sc = da.load_scenario(
        "fig4",
        {
            "field.k": 4.0,
            "solver.method": "dopri5",
            "solver.t_max": 2.0,
            "solver.max_steps": 2_000_000,
        },
    )
    s = da.simulate(sc).summary()
    rows.append(
        {
            "what": "fig4 k=4 dopri5 steps for 2 s (rejected in reason)",
            "reason": f"{s['reason']}, t={s['t_final']:.3g}, rejected={s['rejected_steps']}",
            "value": s["steps"],
        }
    )
    return rows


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


TABLES = {
    "fig4": fig4,
    "fig7": fig7,
    "first_law": first_law,
    "first_law_thesis_reading": first_law_thesis_reading,
    "fig5_onpath": fig5_onpath,
    "misc": misc,
}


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
