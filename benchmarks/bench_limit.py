"""Benchmark 5: this machine's limit for the closed-loop right-hand side, and the fraction
achieved.

    python benchmarks/bench_limit.py [--batch 4096]

* XLA's own count: ``jax.jit(...).lower(...).compile().cost_analysis()`` of one vmapped RK4
  step of the fig4 closed loop (flops, transcendentals), divided by the agent count;
* a hand count of the operations the equations need (HAND_COUNT below, per agent and per
  right-hand side, fig4: N = 2, M = 1, E = 1);
* the cores' peak from lscpu: cores × GHz × f64 lanes × 2 (FMA) × FMA units per core (2
  assumed for this AVX-512 Xeon; lscpu does not report it), GHz = BogoMIPS / 2 when lscpu
  has no MHz line;
* the measured rate of the same step (vmapped, ``lax.fori_loop``, compilation excluded): the
  array code, entry by entry (XLA), and as generated C (``native``, where a compiler is found).

A transcendental is priced at TRANSCENDENTAL_FLOPS flop-equivalents (a vectorised f64 log or
exp polynomial). Results: results/limit.json.
"""

from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp
import numpy as np
from _common import best_of, lscpu, write

import dualarm as da
from dualarm.config import reproducible_isa
from dualarm.end_effectors.assemble import assemble_system, initial_poses
from dualarm.end_effectors.run import batchable_rate, closed_loop_rate
from dualarm.fields.dipolar import split_structure, with_structure
from dualarm.solvers import rk4_step

da.configure()  # float64 and the reproducible ISA: these use the lower layers directly

TRANSCENDENTAL_FLOPS = 25
FMA_UNITS = 2
# Per agent and right-hand side (fig4), counted from the equations as implemented:
HAND_COUNT = {
    "formation target and goal (3.5)/(3.6), edge terms and their gradients": 45,
    "own goal term γ and gradient": 13,
    "pseudo-obstacle (3.3) and its gradient": 14,
    "pair + obstacle factors (3.4), product, gradients 2Δq/β": 24,
    "log-space core: k log γ, softplus, scale exponent": 12,
    "bracket ∇γ − (γ/k)∇ℓ and ∇φ = scale · bracket": 8,
    "second law (4.4)-(4.6): S, Z, Δ, branch, ω, u": 22,
    "unicycle (3.1)": 2,
    "two polynomial sincos (θ, θ_d): reduction + 2 × degree-13/12 kernels": 60,
    "polynomial atan2 for θ_nh (4.7), wrap": 40,
}
HAND_TRANSCENDENTALS = 5  # log γ, log(H·G), log(1 + e^−|δ|), e^−|δ|, e^{scale}
RK4_COMBINE = 3 * 4 * 3  # y + a·k (3 stages) and the weighted sum, 3 coordinates


def native_rk4(numbers, structure, P: np.ndarray, n_steps: int) -> dict | None:
    """The same bare RK4 steps as generated C (dualarm.native), the numbers as inputs."""
    from dualarm.native import native, unavailable_reason

    if unavailable_reason() is not None:
        return None

    def steps(numbers, y):
        def f(z):
            return closed_loop_rate(with_structure(numbers, structure), z, "second", "dipole")

        def body(c):
            return c[0] + 1, rk4_step(f, c[1], 2e-4)

        return jax.lax.while_loop(lambda c: c[0] < n_steps, body, (0, y))[1]

    one = jax.tree.map(np.asarray, (numbers, P[0]))
    kernel = native("bench-limit-rk4", steps, (structure, n_steps), *one)
    stacked = jax.tree.map(lambda x: np.broadcast_to(x, (len(P), *np.shape(x))), one[0])
    kernel(stacked, P)
    return best_of(lambda: kernel(stacked, P), 5)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--batch", type=int, default=4096)
    ap.add_argument("--steps", type=int, default=50)
    args = ap.parse_args()
    B, n_steps = args.batch, args.steps
    sc = da.load_scenario("fig4")
    numbers, structure = split_structure(assemble_system(sc))
    sys0 = with_structure(numbers, structure)
    n = len(sc.agents)
    rng = np.random.default_rng(0)
    P = jnp.asarray(initial_poses(sc)[None] + rng.uniform(-0.05, 0.05, (B, n, 3)))
    entrywise = batchable_rate("second", "dipole", structure)

    def f(y):
        return closed_loop_rate(sys0, y, "second", "dipole")

    def f_entrywise(y):
        return entrywise(numbers, y)

    one_step = jax.jit(jax.vmap(lambda y: rk4_step(f, y, 2e-4)))
    rhs = jax.jit(jax.vmap(f))
    cost_step = one_step.lower(P).compile().cost_analysis()
    cost_rhs = rhs.lower(P).compile().cost_analysis()
    cost_step = cost_step[0] if isinstance(cost_step, list) else cost_step
    cost_rhs = cost_rhs[0] if isinstance(cost_rhs, list) else cost_rhs

    def many_of(rate):
        @jax.jit
        def many(P):
            return jax.lax.fori_loop(
                0, n_steps, lambda _, y: jax.vmap(lambda z: rk4_step(rate, z, 2e-4))(y), P
            )

        many(P).block_until_ready()
        return best_of(lambda: many(P).block_until_ready(), 5)

    agent_steps = B * n * n_steps
    timings = {"array": many_of(f), "elementwise": many_of(f_entrywise)}
    native_timing = native_rk4(numbers, structure, np.asarray(P), n_steps)
    if native_timing is not None:
        timings["native"] = native_timing
    best = "native" if "native" in timings else "elementwise"
    timing = timings[best]  # what run_batch and sweeps use
    rate_wall = agent_steps / timing["wall_s"]
    rate_cpu = agent_steps / timing["cpu_s"]

    cpu = lscpu()
    ghz = (cpu.get("mhz") or cpu["bogomips"] / 2) / 1000
    peak = cpu["cpus"] * ghz * 1e9 * cpu["f64_lanes"] * (2 if cpu["fma"] else 1) * FMA_UNITS
    # under dualarm's reproducible ISA cap (AVX: 4 f64 lanes, no FMA; one add and one multiply
    # port per core) the compiled code cannot use more than this
    peak_capped = cpu["cpus"] * ghz * 1e9 * 4 * 2 if reproducible_isa() else peak
    per_agent_rhs_xla = cost_rhs["flops"] / (B * n)
    trans_rhs_xla = cost_rhs.get("transcendentals", 0.0) / (B * n)
    per_agent_step_xla = cost_step["flops"] / (B * n)
    trans_step_xla = cost_step.get("transcendentals", 0.0) / (B * n)
    hand_rhs = sum(HAND_COUNT.values())
    hand_step = 4 * (hand_rhs + TRANSCENDENTAL_FLOPS * HAND_TRANSCENDENTALS) + RK4_COMBINE
    xla_step = per_agent_step_xla + TRANSCENDENTAL_FLOPS * trans_step_xla
    result = {
        "scenario": "fig4, second law, dipole reading, RK4",
        "batch": B,
        "xla_cost_per_agent_rhs": {"flops": per_agent_rhs_xla, "transcendentals": trans_rhs_xla},
        "xla_cost_per_agent_step": {"flops": per_agent_step_xla, "transcendentals": trans_step_xla},
        "hand_count_per_agent_rhs": {
            "flops": hand_rhs,
            "transcendentals": HAND_TRANSCENDENTALS,
            "items": HAND_COUNT,
        },
        "flop_equivalents_per_agent_step": {"hand": hand_step, "xla": xla_step},
        "transcendental_flops": TRANSCENDENTAL_FLOPS,
        "peak": {
            "ghz": ghz,
            "cores": cpu["cpus"],
            "f64_lanes": cpu["f64_lanes"],
            "fma": cpu["fma"],
            "fma_units_assumed": FMA_UNITS,
            "flops_per_s": peak,
        },
        "peak_under_isa_cap": {"reproducible_isa": reproducible_isa(), "flops_per_s": peak_capped},
        "limit_agent_steps_per_s": {"hand": peak / hand_step, "xla": peak / xla_step},
        "limit_agent_steps_per_s_isa_cap": {
            "hand": peak_capped / hand_step,
            "xla": peak_capped / xla_step,
        },
        "measured": {
            "evaluation": best,
            "elementwise_agent_steps_per_s": agent_steps / timings["elementwise"]["wall_s"],
            "timing": timing,
            "agent_steps_per_s": rate_wall,
            "agent_steps_per_cpu_s": rate_cpu,
            "array_vmap_agent_steps_per_s": agent_steps / timings["array"]["wall_s"],
            "timings": timings,
        },
        "fraction_of_peak": {
            "hand": rate_wall * hand_step / peak,
            "xla": rate_wall * xla_step / peak,
            "hand_isa_cap": rate_wall * hand_step / peak_capped,
            "hand_per_cpu_s": rate_cpu * hand_step / (peak / cpu["cpus"]),
        },
    }
    for key in ("xla_cost_per_agent_rhs", "flop_equivalents_per_agent_step", "peak"):
        print(key, result[key])
    print("limit", result["limit_agent_steps_per_s"], result["limit_agent_steps_per_s_isa_cap"])
    print(
        "measured",
        f"{rate_wall:.3g}/s {best}",
        f"elementwise {result['measured']['elementwise_agent_steps_per_s']:.3g}/s array",
        result["measured"]["array_vmap_agent_steps_per_s"],
    )
    print("fraction", result["fraction_of_peak"])
    print(write("limit", result))


if __name__ == "__main__":
    main()
