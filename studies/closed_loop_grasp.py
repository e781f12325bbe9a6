"""The closed-loop grasp from random arm starts (issue 14): success rate, time to grasp, tracking
error (commanded vs executed hand twist), real-time factor, per arm pair × law × sensing.

    python studies/closed_loop_grasp.py --random-starts 200 [--budget-s 300] \
        [--robots mujoco mujoco-panda] [--laws hybrid second] [--sensing ideal noisy] \
        [--loop KEY=VALUE …] [--out FILE.json]

Sensing configurations: ``ideal`` (no noise, no delay) and ``noisy`` (1 mm / 0.01 rad Gaussian
noise on every sensed pose, 2 control ticks of delay). The same random starts (seed 1) serve
every law and sensing configuration of one arm pair. ``--budget-s`` caps each configuration's
wall time: a configuration that runs out stops there and the table says how many starts it ran.
One process, one run at a time; results are written after every run (a stopped study keeps its
rows). Raw results: studies/results/closed_loop_grasp_*.json (docs/robot.md has the commands).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from dualarm.config import configure
from dualarm.robot.closed_loop import CHECKS, LoopProblem
from dualarm.robot.loop_settings import LoopSettings, parse_loop
from dualarm.robot.random_starts import iter_starts
from dualarm.scenario_kind import load_scenario

SENSING = {
    "ideal": {},
    "noisy": {"noise_position": 0.001, "noise_heading": 0.01, "delay_ticks": 2},
}
OUT = Path(__file__).resolve().parent / "results" / "closed_loop_grasp.json"


def table(rows: list[dict]) -> list[dict]:
    """One line per (robot, law, sensing): the aggregate numbers."""
    out = []
    keys = sorted({(r["robot"], r["law"], r["sensing"]) for r in rows}, key=str)
    for robot, law, sensing in keys:
        rs = [r for r in rows if (r["robot"], r["law"], r["sensing"]) == (robot, law, sensing)]
        ok = [r for r in rs if r["success"]]
        fails = {c: sum(r["failed"] == c for r in rs) for c in CHECKS}
        grasp = [r["metrics"]["time_to_grasp"] for r in ok]
        lin = [r["metrics"]["twist_error_linear_rms"] for r in ok]
        lin_all = [
            r["metrics"]["twist_error_linear_rms"]
            for r in rs
            if r["metrics"]["twist_error_linear_rms"] is not None
        ]
        ang = [r["metrics"]["twist_error_angular_rms"] for r in ok]
        out.append({
            "robot": robot, "law": law, "sensing": sensing, "runs": len(rs),
            "success": len(ok), "success_rate": len(ok) / len(rs) if rs else None,
            "failed_first": {k: v for k, v in fails.items() if v},
            "collisions": sum(r["checks"]["no_collision"] is False for r in rs),
            "joint_limit_violations": sum(r["checks"]["joint_limits"] is False for r in rs),
            "time_to_grasp_median_s": float(np.median(grasp)) if grasp else None,
            "time_to_grasp_max_s": float(np.max(grasp)) if grasp else None,
            # over the successful runs: a stalled arm cannot execute what the law commands
            "twist_error_linear_rms_mean": float(np.mean(lin)) if lin else None,
            "twist_error_angular_rms_mean": float(np.mean(ang)) if ang else None,
            "twist_error_linear_rms_all_median": float(np.median(lin_all)) if lin_all else None,
            "real_time_factor": sum(r["sim_s"] for r in rs) / sum(r["wall_s"] for r in rs),
            "runs_with_retreat": sum(bool(r["metrics"].get("retreats")) for r in rs),
            "successes_with_retreat": sum(bool(r["metrics"].get("retreats")) for r in ok),
        })  # fmt: skip
    return out


def markdown(paths: list[Path]) -> str:
    """The docs' table from result files (``python studies/closed_loop_grasp.py --markdown F…``)."""
    lines = [
        "| arm pair | law | sensing | runs | success | first failure (count) | collisions | "
        "joint limits | with a retreat (successes) | time to grasp median / max (s) | "
        "twist error RMS, successes (mm/s, rad/s) | RTF |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    runs = [row for path in paths for row in json.loads(Path(path).read_text())["runs"]]
    for r in table(runs):
        if r["runs"]:
            fails = ", ".join(f"{k} {v}" for k, v in r["failed_first"].items()) or "—"
            grasp = (
                f"{r['time_to_grasp_median_s']:.2f} / {r['time_to_grasp_max_s']:.2f}"
                if r["time_to_grasp_median_s"] is not None
                else "—"
            )
            lin, ang = r["twist_error_linear_rms_mean"], r["twist_error_angular_rms_mean"]
            twist = f"{lin * 1e3:.0f}, {ang:.3f}" if lin is not None else "—"
            lines.append(
                f"| {r['robot']} | {r['law']} | {r['sensing']} | {r['runs']} | "
                f"{r['success']} ({100 * r['success_rate']:.0f} %) | {fails} | {r['collisions']} | "
                f"{r['joint_limit_violations']} | "
                f"{r['runs_with_retreat']} ({r['successes_with_retreat']}) | {grasp} | {twist} | "
                f"{r['real_time_factor']:.2f} |"
            )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--random-starts", type=int, default=200)
    ap.add_argument("--budget-s", type=float, default=None, help="wall seconds per configuration")
    ap.add_argument("--robots", nargs="+", default=["mujoco", "mujoco-panda"])
    ap.add_argument("--laws", nargs="+", default=["hybrid", "second"])
    ap.add_argument("--sensing", nargs="+", default=list(SENSING))
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--markdown", type=Path, nargs="+", help="print the table of result files")
    ap.add_argument("--loop", action="append", default=[], metavar="KEY=VALUE",
                    help="closed-loop settings for every run, as dualarm run's --loop")  # fmt: skip
    args = ap.parse_args()
    if args.markdown:
        print(markdown(args.markdown))
        return
    configure(compilation_cache=True)  # float64 and the caches, as the command line does
    sc = load_scenario("grasp")
    rows: list[dict] = []
    meta = {
        "command": "python studies/closed_loop_grasp.py "
        + " ".join(
            f"--random-starts {args.random_starts}".split()
            + ([f"--budget-s {args.budget_s:g}"] if args.budget_s else [])
            + [f"--loop {item}" for item in args.loop]
        ),
        "cpu_count": os.cpu_count(),
        "load_average_start": os.getloadavg(),
        "random_starts": args.random_starts,
        "budget_s_per_configuration": args.budget_s,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    for robot in args.robots:
        starts: list = []  # drawn once per arm pair, shared by its laws and sensing settings
        stream = None
        for law in args.laws:
            for sensing in args.sensing:
                base = parse_loop(args.loop, LoopSettings(record=False))
                settings = replace(base, **SENSING[sensing])
                prob = LoopProblem(robot, sc, law, settings)
                if stream is None:
                    stream = iter_starts(prob, seed=1)
                t_cfg = time.perf_counter()
                for i in range(args.random_starts):
                    if args.budget_s and time.perf_counter() - t_cfg > args.budget_s:
                        break
                    if i == len(starts):
                        q_new, pose_new, draws = next(stream)
                        starts.append((q_new, pose_new))
                        meta[f"{robot}_start_draws"] = draws
                    q0, pose0 = starts[i]
                    res = prob.run(q0, settings=replace(settings, seed=i))
                    row = res.summary()
                    row.pop("settings")
                    row.update(sensing=sensing, start=i, q0=q0.tolist(), pose0=pose0.tolist())
                    rows.append(row)
                    print(f"{robot} {law} {sensing} #{i}: {'ok' if res.success else res.failed} "
                          f"({res.reason[:90]}) {res.sim_s:.1f} s sim, {res.wall_s:.1f} s wall",
                          flush=True)  # fmt: skip
                    meta["load_average_end"] = os.getloadavg()
                    args.out.write_text(
                        json.dumps({"meta": meta, "table": table(rows), "runs": rows}, indent=1)
                    )
    for line in table(rows):
        print(json.dumps(line))


if __name__ == "__main__":
    main()
