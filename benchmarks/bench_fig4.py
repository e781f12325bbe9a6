"""Benchmark: `dualarm run fig4` end to end (cold / warm compilation cache) and the simulator's
agent-steps per second. Run:  python benchmarks/bench_fig4.py  (writes benchmarks/results/).
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def end_to_end(cache_dir: Path) -> float:
    env = dict(os.environ, DUALARM_CACHE_DIR=str(cache_dir))
    t0 = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "dualarm.cli", "run", "fig4", "--json"],
        env=env,
        check=True,
        capture_output=True,
    )
    return time.perf_counter() - t0


def simulator_rate() -> dict:
    import dualarm as da

    sc = da.load_scenario("fig4")
    da.simulate(sc, law="second")  # compile
    t0 = time.perf_counter()
    traj = da.simulate(sc, law="second")
    wall = time.perf_counter() - t0
    steps = traj.summary()["steps"]
    n = len(sc.agents)
    return {
        "steps": steps,
        "agents": n,
        "wall_s": wall,
        "agent_steps_per_s": steps * n / wall,
        "rhs_evals_per_step": 4,
    }


def main() -> None:
    cache = Path(tempfile.mkdtemp(prefix="dualarm-bench-cache-"))
    try:
        cold = end_to_end(cache)
        warm = [end_to_end(cache) for _ in range(2)]
    finally:
        shutil.rmtree(cache, ignore_errors=True)
    result = {
        "command": "dualarm run fig4 --json",
        "end_to_end_cold_s": cold,
        "end_to_end_warm_s": min(warm),
        "simulator": simulator_rate(),
        "machine": {
            "cpus": os.cpu_count(),
            "platform": platform.platform(),
            "python": platform.python_version(),
        },
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    out = HERE / "results" / "fig4.json"
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
