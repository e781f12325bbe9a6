"""Benchmark 4: time per step against the number of agents N, with and without the cutoff.

    python benchmarks/bench_scale_n.py [--sizes 2,8,32,128,512,1024,2048,4096] [--law hybrid]

The built-in ``swarm`` scenario at each N, one full RK4 step of the simulator's compiled loop
(4 closed-loop right-hand sides, the feasibility check, the clearance monitor, the stopping
rule and, with cells, the overflow check), in three modes:

* ``all_pairs``: no sensing radius (the thesis: every pair, O(N²));
* ``dense_cutoff``: sensing radius 0.3, clip evaluated on all N² pairs (still O(N²));
* ``cells_cutoff``: sensing radius 0.3, cell lists kept as a Verlet list
  (:mod:`dualarm.fields.verlet`: 4 × 8 slots, rebuilt when an agent has moved a quarter of
  the skin; O(N log N) per rebuild, O(N·K) per step).

``--law``: the swarm's own (hybrid) by default; ``second`` is the law of the earlier table.
Compilation is excluded. Results: results/scale_n.json.
"""

from __future__ import annotations

import argparse
import os

import jax.numpy as jnp
from _common import best_of, write

import dualarm as da
from dualarm.end_effectors.assemble import assemble_system, initial_poses, step_control
from dualarm.end_effectors.run import initial_neighbours, segment_runner
from dualarm.fields.dipolar import split_structure

da.configure()  # float64 and the reproducible ISA: these use the lower layers directly

MODES = {
    "all_pairs": {"field.sensing_radius": None},
    "dense_cutoff": {"field.neighbours": "dense"},
    "cells_cutoff": {"field.neighbours": "cells"},
}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="2,8,32,128,512,1024,2048,4096")
    ap.add_argument("--law", default="hybrid")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--dense-max", type=int, default=1024, help="largest N for the O(N²) modes")
    args = ap.parse_args()
    rows = []
    for n in map(int, args.sizes.split(",")):
        for mode, overrides in MODES.items():
            if mode != "cells_cutoff" and n > args.dense_max:
                continue
            raw = {**overrides, "swarm.n": n}
            if overrides.get("field.sensing_radius", 0) is None:
                sc = da.load_scenario("swarm", {"swarm.n": n})
                sc = sc.model_copy(
                    update={"field": sc.field.model_copy(update={"sensing_radius": None})}
                )
            else:
                sc = da.load_scenario("swarm", raw)
            system = assemble_system(sc, args.law)
            numbers, structure = split_structure(system)
            runner = segment_runner(args.law, "dipole", "rk4", 2, structure)
            carried = initial_neighbours(system)  # cells: the Verlet list, as simulate() runs
            P0, control = initial_poses(sc), step_control(sc)
            # cells: enough steps that the list's rebuilds (the first one included) count as
            # often as in a run
            steps = 200 if mode == "cells_cutoff" else max(3, min(400, 10_000 // n))
            dt = sc.solver.dt
            call = (numbers, P0, control, 0.0, steps * dt, jnp.asarray(dt), 1e-2, 5e-2)
            call = call if carried is None else (*call, carried)
            out = runner(*call)  # compile
            taken = int(out.steps)
            timing = best_of(
                lambda call=call, run=runner: run(*call).y_final.block_until_ready(), args.repeats
            )
            row = {
                "n": n,
                "mode": mode,
                "steps": taken,
                "status": int(out.status),
                "min_clearance": float(out.monitor_min),
                "timing": timing,
                "s_per_step": timing["wall_s"] / taken,
                "cpu_s_per_step": timing["cpu_s"] / taken,
                "s_per_agent_step": timing["wall_s"] / taken / n,
            }
            rows.append(row)
            print(
                f"N={n:5d} {mode:13s} {row['s_per_step'] * 1e3:9.3f} ms/step "
                f"{row['s_per_agent_step'] * 1e6:8.3f} us/agent-step "
                f"load {os.getloadavg()[0]:.1f}",
                flush=True,
            )
    result = {"scenario": "swarm", "law": args.law, "dense_max": args.dense_max, "rows": rows}
    print(write("scale_n", result))


if __name__ == "__main__":
    main()
