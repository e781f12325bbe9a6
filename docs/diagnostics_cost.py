"""What the recorded diagnostics cost per record for a swarm of N agents (docs/scale.md):
the feedback law (cell lists), the clearance matrix, V (4.8) and V̇ (4.9), each compiled alone.

    python docs/diagnostics_cost.py [N]      # default N = 1024
"""

from __future__ import annotations

import sys
import time

import jax
import jax.numpy as jnp

import dualarm as da
from dualarm.end_effectors.analysis import clearances, lyapunov_rate
from dualarm.end_effectors.assemble import assemble_system, initial_poses
from dualarm.fields.dipolar import lyapunov, split_structure, with_structure
from dualarm.laws.feedback import feedback

da.configure()  # float64 and the reproducible ISA: these use the lower layers directly


def per_pose_ms(fn, numbers, structure, P, repeats: int = 5) -> float:
    compiled = jax.jit(lambda nums, Q: fn(with_structure(nums, structure), Q))
    jax.block_until_ready(compiled(numbers, P))
    t0 = time.perf_counter()
    for _ in range(repeats):
        jax.block_until_ready(compiled(numbers, P))
    return (time.perf_counter() - t0) / repeats * 1e3


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 1024
    sc = da.load_scenario("swarm", {"swarm.n": n})
    numbers, structure = split_structure(assemble_system(sc))
    P = jnp.asarray(initial_poses(sc))
    parts = {
        "feedback (u, ω; cell lists)": lambda s, Q: feedback(s, Q, "second", "dipole").u,
        "clearance matrix N × (N + M)": clearances,
        "V (4.8)": lyapunov,
        "V̇ (4.9)": lambda s, Q: lyapunov_rate(s, Q, "second", "dipole"),
    }
    print(f"N = {n}: ms per recorded pose")
    for name, fn in parts.items():
        print(f"  {name}: {per_pose_ms(fn, numbers, structure, P):.1f}")


if __name__ == "__main__":
    main()
