"""The closed-loop grasp from random arm starts (issue 14): success rate, time to grasp, tracking
error (commanded vs executed hand twist), real-time factor, per arm pair × law × sensing.

    python studies/closed_loop_grasp.py --random-starts 200 [--budget-s 300] \
        [--scenario grasp] [--robots mujoco mujoco-panda] [--laws hybrid second] \
        [--sensing ideal noisy] \
        [--controllers agents mink] [--loop KEY=VALUE …] [--out FILE.json]

``--controllers``: ``agents`` (each law of ``--laws``) and/or ``mink``, the baseline
(:mod:`dualarm.robot.mink_baseline`: mink's differential IK drives the approach, on the same
starts, with the same checks).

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
from dataclasses import replace
from pathlib import Path

from dualarm.config import configure
from dualarm.robot.loop_settings import LoopSettings, parse_loop
from dualarm.robot.physics_loop import LoopProblem
from dualarm.robot.start_sweep import StartDraws, run_starts, table
from dualarm.scenario_kind import load_scenario

SENSING = {
    "ideal": {},
    "noisy": {"noise_position": 0.001, "noise_heading": 0.01, "delay_ticks": 2},
}
OUT = Path(__file__).resolve().parent / "results" / "closed_loop_grasp.json"


def markdown(paths: list[Path]) -> str:
    """The docs' table from result files (``python studies/closed_loop_grasp.py --markdown F…``)."""
    lines = [
        "| arm pair | law | sensing | runs | success | first failure (count) | collisions | "
        "joint limits | with a retreat (successes) | time to grasp median / max (s) | "
        "twist error RMS, successes (mm/s, rad/s) | link clearance min / median (mm) | "
        "command per tick (µs) | RTF |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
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
            if "(baseline)" in r["law"]:  # its rows' recorded twist is the law's, not executed
                twist = "n/a"
            lo, mid = r.get("link_clearance_min"), r.get("link_clearance_median")
            clear = f"{lo * 1e3:.1f} / {mid * 1e3:.1f}" if lo is not None else "—"
            cost = r.get("approach_command_us_median")
            cost = f"{cost:.0f}" if cost is not None else "—"
            lines.append(
                f"| {r['robot']} | {r['law']} | {r['sensing']} | {r['runs']} | "
                f"{r['success']} ({100 * r['success_rate']:.0f} %) | {fails} | {r['collisions']} | "
                f"{r['joint_limit_violations']} | "
                f"{r['runs_with_retreat']} ({r['successes_with_retreat']}) | {grasp} | {twist} | "
                f"{clear} | {cost} | {r['real_time_factor']:.2f} |"
            )
    return "\n".join(lines)


def driver_of(law: str, controller: str) -> str:
    return law if controller == "agents" else f"{controller} (baseline)"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--random-starts", type=int, default=200)
    ap.add_argument("--scenario", default="grasp", help="the grasp (built-in name or file)")
    ap.add_argument("--budget-s", type=float, default=None, help="wall seconds per configuration")
    ap.add_argument("--robots", nargs="+", default=["mujoco", "mujoco-panda"])
    ap.add_argument("--laws", nargs="+", default=["hybrid", "second"])
    ap.add_argument("--sensing", nargs="+", default=list(SENSING))
    ap.add_argument("--controllers", nargs="+", default=["agents"], choices=["agents", "mink"])
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--markdown", type=Path, nargs="+", help="print the table of result files")
    ap.add_argument("--loop", action="append", default=[], metavar="KEY=VALUE",
                    help="closed-loop settings for every run, as dualarm run's --loop")  # fmt: skip
    args = ap.parse_args()
    if args.markdown:
        print(markdown(args.markdown))
        return
    configure(compilation_cache=True)  # float64 and the caches, as the command line does
    sc = load_scenario(args.scenario)
    rows: list[dict] = []
    meta = {
        "command": "python studies/closed_loop_grasp.py "
        + " ".join(
            f"--scenario {args.scenario} --random-starts {args.random_starts}".split()
            + ([f"--budget-s {args.budget_s:g}"] if args.budget_s else [])
            + [f"--loop {item}" for item in args.loop]
            + ["--robots", *args.robots, "--laws", *args.laws, "--sensing", *args.sensing]
            + ["--controllers", *args.controllers]
        ),
        "cpu_count": os.cpu_count(),
        "load_average_start": os.getloadavg(),
        "random_starts": args.random_starts,
        "budget_s_per_configuration": args.budget_s,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    for robot in args.robots:
        drawn: StartDraws | None = None  # once per arm pair, shared by its laws and sensings
        drivers = [(law, "agents") for law in args.laws] if "agents" in args.controllers else []
        if "mink" in args.controllers:  # the baseline (the tick's law only senses and holds)
            drivers.append((args.laws[0], "mink"))
        for law, controller in drivers:
            for sensing in args.sensing:
                base = parse_loop(args.loop, LoopSettings(record=False, controller=controller))
                settings = replace(base, **SENSING[sensing])
                prob = LoopProblem(robot, sc, law, settings)
                draws = drawn = drawn or StartDraws(prob, seed=1)

                def on_row(
                    row: dict, draws: StartDraws = draws, law: str = driver_of(law, controller)
                ) -> None:
                    meta[f"{row['robot']}_start_draws"] = draws.draws
                    meta["load_average_end"] = os.getloadavg()
                    rows.append(row)
                    print(f"{row['robot']} {law} {row['sensing']} #{row['start']}: "
                          f"{'ok' if row['success'] else row['failed']} ({row['reason'][:90]}) "
                          f"{row['sim_s']:.1f} s sim, {row['wall_s']:.1f} s wall",
                          flush=True)  # fmt: skip
                    args.out.write_text(
                        json.dumps({"meta": meta, "table": table(rows), "runs": rows}, indent=1)
                    )

                done = run_starts(
                    prob, draws, args.random_starts, settings=settings, sensing=sensing,
                    budget_s=args.budget_s, on_row=on_row,
                )  # fmt: skip
                if done.interrupted:  # Ctrl-C: the rows so far are in args.out already
                    raise SystemExit(f"interrupted at {robot} {law} {controller} {sensing}")
    for line in table(rows):
        print(json.dumps(line))


if __name__ == "__main__":
    main()
