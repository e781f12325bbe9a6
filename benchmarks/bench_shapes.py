"""Benchmark 6: the cost of obstacle shapes (dualarm.fields.obstacles). Per call of the jitted
``own_gradients`` (φ and ∇φ of every agent, what each RK4 stage evaluates) for fig4's two
agents and one obstacle as (a) the circle's closed form (the path every circle scenario takes),
(b) the same circle through the shape registry's autodiff gradient, (c) a capsule — one call
at a time (dispatch included) and over a batch of 4096 poses in one call (the arithmetic); and
the
simulator alone on fig4 (``--evaluation array`` and the default), to compare with a checkout
without shapes (run this file with ``PYTHONPATH`` at that checkout's ``src``: it then times
only the simulator). Run:  python benchmarks/bench_shapes.py  (writes results/shapes.json).
"""

from __future__ import annotations

import os
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
from _common import best_of, write

import dualarm as da
from dualarm.config import configure
from dualarm.end_effectors.assemble import assemble_system
from dualarm.fields.dipolar import own_gradients

configure()  # float64 and the reproducible ISA: this uses the lower layers directly

CALLS = 20000
BATCH = 4096  # poses per call of the batched evaluation: compute, not dispatch


def per_call(sys, P) -> dict:
    fn = jax.jit(own_gradients)
    fn(sys, P).bracket.block_until_ready()

    def loop():
        for _ in range(CALLS):
            out = fn(sys, P)
        out.bracket.block_until_ready()

    timing = best_of(loop, repeats=3)
    batched = jax.jit(jax.vmap(own_gradients, in_axes=(None, 0)))
    many = P[None] + 0.01 * jax.random.normal(jax.random.PRNGKey(0), (BATCH, *P.shape))
    batched(sys, many).bracket.block_until_ready()
    per_batch = best_of(lambda: batched(sys, many).bracket.block_until_ready(), repeats=5)
    return {
        "us_per_call": 1e6 * timing["wall_s"] / CALLS,
        "ns_per_pose_batched": 1e9 * per_batch["wall_s"] / BATCH,
        "single": timing,
        "batched": per_batch,
    }


def field_costs() -> dict:
    from dualarm.fields.obstacles import ShapeSet  # absent in a checkout without shapes

    sc = da.load_scenario("fig4")
    sys = jax.tree.map(jnp.asarray, assemble_system(sc))
    P = jnp.asarray([[0.3, 0.5, 0.2], [-0.2, 0.7, -1.0]])
    circle_group = {"center": np.zeros((1, 2)), "radius": np.array([0.1])}
    via_registry = sys._replace(
        obstacle_center=jnp.zeros((0, 2)),
        obstacle_radius=jnp.zeros(0),
        shapes=jax.tree.map(jnp.asarray, ShapeSet({"circle": circle_group})),
    )
    capsule_group = {
        "a": np.array([[-0.1, 0.0]]),
        "b": np.array([[0.1, 0.0]]),
        "radius": np.array([0.1]),
    }
    capsule = via_registry._replace(
        shapes=jax.tree.map(jnp.asarray, ShapeSet({"capsule": capsule_group}))
    )
    return {
        "circle_closed_form": per_call(sys, P),
        "circle_by_registry_autodiff": per_call(via_registry, P),
        "capsule_by_registry_autodiff": per_call(capsule, P),
    }


def simulator(evaluation: str) -> dict:
    sc = da.load_scenario("fig4")
    da.simulate(sc, evaluation=evaluation)  # compile / build once

    def run():
        return da.simulate(sc, evaluation=evaluation)

    return best_of(run, repeats=3)


def main() -> None:
    result: dict = {"source": os.path.dirname(da.__file__), "calls": CALLS}
    try:
        result["own_gradients"] = field_costs()
    except ImportError:
        result["own_gradients"] = None  # a checkout without shapes
    t0 = time.perf_counter()
    result["simulate_fig4"] = {e: simulator(e) for e in ("array", "auto")}
    result["total_s"] = time.perf_counter() - t0
    name = sys.argv[1] if len(sys.argv) > 1 else "shapes"
    print(write(name, result))


if __name__ == "__main__":
    main()
