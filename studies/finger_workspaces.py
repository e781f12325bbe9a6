"""Fingers in their kinematic workspaces: random starts of `fingers_kinematic` (two planar
two-link fingers, each allowed only its tip's reachable set), and the figure of those regions
beside the thesis's annular sectors of the same band and span (issue 27, item 4).

    python studies/finger_workspaces.py [--starts 1000] [--seed 1] [--out FILE.json]
    python studies/finger_workspaces.py --figure docs/figures/finger_workspaces.png

Each start draws every finger's tip uniformly in its joints' box (q1, q2 within the limits,
1 % in from each end), keeps the scenario's goals, and runs the law (5.3) in batches.
Reported: how many converge, and the least margin of each constraint over every step of every
run (the distances in m, the angle in rad) — the claim is that none is ever ≤ 0. Writes
studies/results/finger_workspaces.json.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from dualarm.config import configure
from dualarm.fingers.run import CONSTRAINTS, run_finger_rows
from dualarm.scenario_files import load_raw
from dualarm.scenario_kind import load_scenario

RESULTS = Path(__file__).resolve().parent / "results"
INSET = 0.01  # starts keep this fraction of each range from its ends
CHUNK = 250


def sector_of(f) -> SimpleNamespace:
    """The thesis's annular sector a designer would draw for a two-link finger ``f``: its band
    and span, centred where the tip's angle lies at mid-band (the base range's centre plus the
    elbow's lead there)."""
    d_min, d_max, span, center = f.region
    center += f.kinematics.elbow(0.5 * (d_min + d_max))
    return SimpleNamespace(name=f.name, d_min=d_min, d_max=d_max, span=span, center=center,
                           one_sided=False, kinematics=None)  # fmt: skip


def draw_starts(sc, rng: np.random.Generator) -> list[list[float]]:
    """One start per finger, uniform in its joints' box (kinematic) or in its sector."""
    out = []
    for f in sc.fingers:
        u = INSET + (1 - 2 * INSET) * rng.random(2)
        if f.kinematics is not None:
            (a, b), (c, d) = f.kinematics.base, f.kinematics.middle
            out.append(f.kinematics.tip(a + u[0] * (b - a), c + u[1] * (d - c)).tolist())
        else:
            d_min, d_max, span, center = f.region
            rho, psi = d_min + u[0] * (d_max - d_min), center - span + u[1] * 2 * span
            out.append([rho * np.cos(psi), rho * np.sin(psi)])
    return out


def study(raw: dict, starts: int, seed: int) -> dict:
    base = load_scenario(raw)
    rng = np.random.default_rng(seed)
    scenarios = []
    for _ in range(starts):
        rows = draw_starts(base, rng)
        fingers = [{**spec, "start": r} for spec, r in zip(raw["fingers"], rows, strict=True)]
        scenarios.append(load_scenario({**raw, "fingers": fingers}))
    began = time.perf_counter()
    status, margins, errors = [], [], []
    for k in range(0, starts, CHUNK):
        chunk = scenarios[k : k + CHUNK]
        out = run_finger_rows(chunk, CHUNK)
        n = len(chunk)
        status.append(out["status"][:n])
        margins.append(out["min_margin"][:n])
        errors.append(out["position_error"][:n].max(axis=1))
    status_all, margin_all = np.concatenate(status), np.concatenate(margins)
    tol = base.stop.position_tol
    arrived = int(np.sum(np.concatenate(errors) <= tol))
    least = margin_all.reshape(starts, -1, len(CONSTRAINTS)).min(axis=(0, 1))
    return {
        "scenario": raw.get("name", "fingers"),
        "region": "kinematic" if any(f.kinematics for f in base.fingers) else "sector",
        "runs": starts,
        "arrived": arrived,
        "statuses": dict(Counter(int(s) for s in status_all)),
        "least_margin": dict(zip(CONSTRAINTS, map(float, least), strict=True)),
        "violations": int(np.sum(margin_all <= 0)),
        "seed": seed,
        "wall_s": round(time.perf_counter() - began, 1),
    }


def figure(raw: dict, path: Path) -> None:
    """The thesis's sectors and the kinematic regions side by side, each with the scenario's
    run and, faint, tips sampled over the joints' box (they fill exactly the bent region)."""
    import matplotlib.pyplot as plt

    from dualarm.simulation import simulate
    from dualarm.viz.plot_fingers import sector_2d

    fig, axes = plt.subplots(1, 2, figsize=(10, 5), sharex=True, sharey=True)
    rng = np.random.default_rng(0)
    sc = load_scenario(raw)
    traj = simulate(sc)
    titles = ("the thesis's annular sectors (5.1), same band and span",
              "the tips' reachable sets (two-link kinematics)")  # fmt: skip
    for k, (ax, title) in enumerate(zip(axes, titles, strict=True)):
        for i, f in enumerate(sc.fingers):
            colour = ("tab:red", "tab:green")[i % 2]
            kin = f.kinematics
            assert kin is not None
            (a, b), (c, d) = kin.base, kin.middle
            q = rng.random((1500, 2))
            tips = kin.tip(a + q[:, 0] * (b - a), c + q[:, 1] * (d - c))
            ax.plot(tips[:, 0], tips[:, 1], ".", color=colour, ms=1, alpha=0.3)
            region = sector_of(f) if k == 0 else f
            sector_2d(ax, np.zeros(2), 0.0, region, colour=colour, ls="--",
                      label=f"{f.name}'s region")  # fmt: skip
            if k == 1:
                p = traj.data.position.sel(finger=f.name).values
                ax.plot(p[:, 0], p[:, 1], "-", color=colour, lw=1.5)
                ax.plot(*p[0], "o", mfc="none", mec="blue", ms=8)
                ax.plot(*f.goal, "x", color="blue", ms=8, mew=2)
        if k == 1:
            status = "converged" if traj.converged else traj.reason
            title = f"{title}\n{status} at t = {traj.t_final:.1f} s"
        ax.set_title(title, fontsize=9)
        ax.set_aspect("equal")
        ax.set_xlabel("x in the hand frame (m)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("y (m)")
    axes[0].legend(fontsize=8, loc="upper left")
    fig.suptitle("fingers_kinematic: dots are tips sampled over the joints' limits; "
                 "circle: start, cross: goal", fontsize=9)  # fmt: skip
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    print(f"wrote {path}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--starts", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", type=Path, default=RESULTS / "finger_workspaces.json")
    parser.add_argument("--figure", type=Path, help="draw the side-by-side figure instead")
    args = parser.parse_args()
    configure()  # float64, as every public entry point does
    raw = load_raw("fingers_kinematic")
    if args.figure:
        figure(raw, args.figure)
        return
    rows = [study(raw, args.starts, args.seed)]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(rows, indent=1) + "\n")
    for r in rows:
        print(json.dumps(r))


if __name__ == "__main__":
    main()
