"""Benchmark 1: batched throughput, agent-steps per second against batch size.

    python benchmarks/bench_throughput.py [--sizes 1,16,256,1024] [--t-end 0.2] [--law LAW]

``--law`` (default: fig4's own, the second law) measures another law on the same runs and
writes results/throughput_<law>.json.

Two measurements per batch size B, on fig4 variants (leader start jittered, fixed-step RK4,
dt = 2e-4, every run still running at ``t_end`` so no lane idles):

* ``run_batch``: the public :func:`dualarm.end_effectors.batch.run_batch` (the closed loop with the
  feasibility check, clearance monitor and stopping rule on every step), end to end (assembly,
  the batched loop, results) and the batched loop alone (``loop``, its ``batch_wall_s``), for
  both batch evaluations: ``native`` (generated C, :mod:`dualarm.native`, the default where a
  C compiler is found) and ``elementwise`` (XLA, entry by entry);
* ``rk4_only``: the vmapped closed-loop right-hand side under bare RK4 steps
  (``lax.fori_loop``), the upper bound for the integrator's per-step bookkeeping, twice: the
  array code under a plain ``vmap`` (``array``) and entry by entry with the runs on the minor
  axis (``elementwise``, :mod:`dualarm.native.elementwise`, what ``run_batch`` and sweeps use).

Compilation is excluded (one warm-up call per size). Results: results/throughput.json.
"""

from __future__ import annotations

import argparse
import functools
import os

import jax
import jax.numpy as jnp
import numpy as np
from _common import best_of, write

import dualarm as da
from dualarm.end_effectors.assemble import assemble_system, initial_poses
from dualarm.end_effectors.batch import run_batch
from dualarm.end_effectors.run import batchable_rate, closed_loop_rate
from dualarm.fields.dipolar import split_structure, with_structure
from dualarm.solvers import rk4_step

da.configure()  # float64 and the reproducible ISA: these use the lower layers directly


def variants(b: int, t_end: float) -> list:
    rng = np.random.default_rng(0)
    return [
        da.load_scenario(
            "fig4",
            {
                "solver.t_max": t_end,
                "agents.leader.start": [float(0.8 + 0.1 * rng.random()), 0.8, -np.pi / 2],
            },
        )
        for _ in range(b)
    ]


@functools.partial(jax.jit, static_argnames=("structure", "elementwise", "law"))
def _rk4_only(numbers, P, dt, n, structure, elementwise, law="second"):
    """Bare vmapped RK4 of the closed loop: the array code, or entry by entry (batch_minor)."""
    array_rate = functools.partial(closed_loop_rate, law=law, reading="dipole")
    rate = batchable_rate(law, "dipole", structure) if elementwise else None

    def one(P):
        def f(y):
            if elementwise:
                return rate(numbers, y)
            return array_rate(with_structure(numbers, structure), y)

        return jax.lax.fori_loop(0, n, lambda _, y: rk4_step(f, y, dt), P)

    return jax.vmap(one)(P)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="1,16,256,1024,4096")
    ap.add_argument("--t-end", type=float, default=0.2)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--law", default="second")
    args = ap.parse_args()
    rows = []
    for b in map(int, args.sizes.split(",")):
        scs = variants(b, args.t_end)
        agent_steps, per_evaluation = 0, {}
        for evaluation in ("native", "elementwise"):
            # compile + count the real steps
            rows_out = run_batch(scs, evaluation=evaluation, law=args.law)
            agent_steps = sum(r["steps"] for r in rows_out) * len(scs[0].agents)
            loop_walls: list[float] = []
            timing = best_of(
                lambda scs=scs, w=loop_walls, e=evaluation: w.append(
                    run_batch(scs, evaluation=e, law=args.law)[0]["batch_wall_s"]
                ),
                args.repeats,
            )
            per_evaluation[evaluation] = {
                "run_batch": timing,
                "run_batch_agent_steps_per_s": agent_steps / timing["wall_s"],
                "run_batch_agent_steps_per_cpu_s": agent_steps / timing["cpu_s"],
                "loop_wall_s": min(loop_walls),
                "loop_agent_steps_per_s": agent_steps / min(loop_walls),
            }
        numbers, structure = split_structure(assemble_system(scs[0], args.law))
        P = jnp.asarray(np.stack([initial_poses(s) for s in scs]))
        n = int(round(args.t_end / scs[0].solver.dt))
        raw = {}
        for mode in ("array", "elementwise"):
            bare = functools.partial(
                _rk4_only, structure=structure, elementwise=mode == "elementwise", law=args.law
            )
            bare(numbers, P, 2e-4, n).block_until_ready()
            raw[mode] = best_of(
                lambda f=bare, P=P, n=n, c=numbers: f(c, P, 2e-4, n).block_until_ready(),
                args.repeats,
            )
        raw_agent_steps = b * n * len(scs[0].agents)
        native_row = per_evaluation["native"]
        row = {
            "batch": b,
            "agent_steps": agent_steps,
            **{f"{k}": v for k, v in native_row.items()},  # the default ("auto") evaluation
            "elementwise": per_evaluation["elementwise"],
            "rk4_only": raw,
            **{
                f"rk4_only_{mode}_agent_steps_per_s": raw_agent_steps / t["wall_s"]
                for mode, t in raw.items()
            },
        }
        rows.append(row)
        print(
            f"B={b:5d}  run_batch native {row['run_batch_agent_steps_per_s']:.3g}/s "
            f"({row['run_batch_agent_steps_per_cpu_s']:.3g}/cpu-s)  "
            f"loop {row['loop_agent_steps_per_s']:.3g}/s  elementwise "
            f"{row['elementwise']['run_batch_agent_steps_per_s']:.3g}/s  rk4_only array "
            f"{row['rk4_only_array_agent_steps_per_s']:.3g}/s elementwise "
            f"{row['rk4_only_elementwise_agent_steps_per_s']:.3g}/s  load {os.getloadavg()[0]:.1f}",
            flush=True,
        )
    name = "throughput" if args.law == "second" else f"throughput_{args.law}"
    result = {"scenario": "fig4", "law": args.law, "t_end": args.t_end, "rows": rows}
    path = write(name, result)
    print(path)


if __name__ == "__main__":
    main()
