"""Real-time factor of one closed-loop grasp (issue 14) and the cost of one control tick.

    python benchmarks/bench_closed_loop.py [--repeats 5]   # → benchmarks/results/closed_loop.json

For each arm pair (hybrid law, default settings: 250 Hz control over 2 ms MuJoCo steps,
recording off): the whole grasp-and-lift from the scenario's start, best of ``--repeats``
(simulated seconds / wall seconds), after one run that compiles; then, separately, the median
wall time of the controller's tick alone (sense, the law for both agents, saturation, DLS
resolved rate, links' clearance and safety filter, limit damper, fingers' law: one call, the
outputs back on the host) as generated C and, for comparison, with XLA, and of MuJoCo's steps
of one tick. The C tick is compiled once per arm pair and cached on disk (``compile_s`` is the
first run's time including it when the cache was cold); the XLA tick is traced once
(``xla_tick_traces``).
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import replace

import numpy as np
from _common import best_of, write

from dualarm.config import configure
from dualarm.robot.loop_settings import LoopSettings
from dualarm.robot.physics_loop import LoopProblem, import_mujoco
from dualarm.scenario_kind import load_scenario


def _median_us(fn, n: int = 3000) -> float:
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times) * 1e6)


def _tick_us(prob: LoopProblem) -> float:
    q0 = prob.start_configuration()
    prob.tick.start(prob.constants(prob.settings))
    x = prob.tick_inputs(q0)
    return _median_us(lambda: prob.tick(x))


def bench(robot: str, repeats: int) -> dict:
    sc = load_scenario("grasp")
    settings = LoopSettings(record=False)
    prob = LoopProblem(robot, sc, "hybrid", settings)
    q0 = prob.start_configuration()
    t0 = time.perf_counter()
    first = prob.run(q0)  # compiles (or loads) the C tick, warms MuJoCo
    compile_and_first = time.perf_counter() - t0
    results = []
    timing = best_of(lambda: results.append(prob.run(q0)), repeats=repeats)
    sim_s = results[-1].sim_s
    ticks = results[-1].metrics["ticks"]
    tick_us = _tick_us(prob)
    xla = LoopProblem(robot, sc, "hybrid", replace(settings, evaluate="xla"))
    xla_tick_us = _tick_us(xla)
    mujoco = import_mujoco()
    data = mujoco.MjData(prob.lm.model)
    data.qpos[prob.lm.qadr] = q0
    n_sub = settings.substeps

    def physics():
        for _ in range(n_sub):
            mujoco.mj_step(prob.lm.model, data)

    physics_us = _median_us(physics)
    return {
        "robot": robot,
        "evaluation": prob.tick.evaluation,
        "success": all(r.success for r in results) and first.success,
        "sim_s": sim_s,
        "ticks": ticks,
        "wall_s_best": timing["wall_s"],
        "walls_s": timing["walls_s"],
        "loadavg_1min": timing["loadavg_1min"],
        "real_time_factor_best": sim_s / timing["wall_s"],
        "cpu_s_best": timing["cpu_s"],
        "real_time_factor_cpu": sim_s / timing["cpu_s"],
        "us_per_tick_best": timing["wall_s"] / ticks * 1e6,
        "compile_and_first_run_s": compile_and_first,
        "tick_us_median": tick_us,
        "xla_tick_us_median": xla_tick_us,
        "xla_tick_traces": xla.tick.trace_count(),
        "physics_us_per_tick_median": physics_us,
        "loop_us_per_tick": timing["wall_s"] / ticks * 1e6 - tick_us - physics_us,
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    configure(compilation_cache=True)
    runs = [bench(robot, args.repeats) for robot in ("mujoco", "mujoco-panda")]
    path = write(
        "closed_loop",
        {
            "cpu_count": os.cpu_count(),
            "settings": LoopSettings().__dict__ | {"record": False},
            "runs": runs,
        },
    )
    for r in runs:
        print({k: (round(v, 2) if isinstance(v, float) else v) for k, v in r.items()})
    print(path)


if __name__ == "__main__":
    main()
