"""Benchmark 2: `dualarm run fig4` end to end (cold / warm compilation cache) and the
simulator's agent-steps per second, for the default evaluation (``auto``: generated C where a
compiler is found) and for ``--evaluation array`` (XLA). Run:  python benchmarks/bench_fig4.py
(writes benchmarks/results/fig4.json; the load average is recorded with every timing).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import write

HERE = Path(__file__).resolve().parent


def end_to_end(cache_dir: Path, evaluation: str) -> dict:
    env = dict(os.environ, DUALARM_CACHE_DIR=str(cache_dir))
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-m", "dualarm.cli", "run", "fig4", "--json", "--evaluation", evaluation],
        env=env,
        check=True,
        capture_output=True,
        text=True,
    )
    summary = json.loads(done.stdout)
    return {
        "wall_s": time.perf_counter() - t0,
        "loadavg_1min": load,
        "evaluation": summary["evaluation"],
        "simulation_wall_s": summary["wall_s"],
    }


def simulator_rate(evaluation: str) -> dict:
    import dualarm as da

    sc = da.load_scenario("fig4")
    da.simulate(sc, law="second", evaluation=evaluation)  # compile
    walls, loads = [], []
    for _ in range(3):
        loads.append(os.getloadavg()[0])
        t0 = time.perf_counter()
        traj = da.simulate(sc, law="second", evaluation=evaluation)
        walls.append(time.perf_counter() - t0)
    wall = min(walls)
    steps = traj.summary()["steps"]
    n = len(sc.agents)
    return {
        "steps": steps,
        "agents": n,
        "wall_s": wall,
        "walls_s": walls,
        "loadavg_1min": loads,
        "agent_steps_per_s": steps * n / wall,
        "rhs_evals_per_step": 4,
        "evaluation": traj.summary()["evaluation"],
    }


def main() -> None:
    result: dict = {"run": "dualarm run fig4 --json --evaluation E"}
    for evaluation in ("auto", "array"):
        cache = Path(tempfile.mkdtemp(prefix="dualarm-bench-cache-"))
        try:
            cold = [end_to_end(cache, evaluation)]
            warm = [end_to_end(cache, evaluation) for _ in range(3)]
        finally:
            shutil.rmtree(cache, ignore_errors=True)
        result[evaluation] = {
            "end_to_end_cold_s": cold[0]["wall_s"],
            "end_to_end_warm_s": min(w["wall_s"] for w in warm),
            "cold": cold,
            "warm": warm,
            "simulator": simulator_rate(evaluation),
        }
    # the default, at the top level (what earlier results files held)
    result.update({k: result["auto"][k] for k in ("end_to_end_cold_s", "end_to_end_warm_s")})
    print(json.dumps(result, indent=2))
    print(write("fig4", result))


if __name__ == "__main__":
    main()
