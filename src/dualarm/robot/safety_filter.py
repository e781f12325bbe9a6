"""A control-barrier safety filter on the joint velocities: the links never close in on the
other arm (or the object) faster than their clearance allows.

For each of the arm's own capsules ``i``, its clearance ``c_i(q)`` to the nearest sensed
obstacle capsule (:mod:`dualarm.robot.link_clearance`) is a barrier ``h_i = c_i − c_safe``;
the filter returns the joint velocity closest to the commanded one with

    ∇c_i · q̇ ≥ −γ (c_i − c_safe)   for every i           (Ames et al., IEEE TAC 62(8), 2017)
    q̇⁻ ≤ q̇ ≤ q̇⁺                     (the limit damper's box)

so ``h_i`` can only decay exponentially, never cross zero (forward invariance of
``{c_i ≥ c_safe}``) while the constraints are feasible. Each arm treats the other arm as
standing still; both filter, so a pair's clearance rate ``ċ = ∇_a c · q̇_a + ∇_b c · q̇_b`` is
still ``≥ −2γ h``: the decentralized pair keeps the invariance.

The quadratic program ``min ‖q̇ − q̇₀‖² s.t. G q̇ ≤ g`` is solved by Hildreth's dual
coordinate ascent (Hildreth 1957; Luenberger & Ye, *Linear and Nonlinear Programming*, §14)
for a fixed number of sweeps: a handful of rows of n ≤ 7 unknowns, branch-free arithmetic that
the generated C of the tick can hold (a general QP solver — OSQP, qpax — cannot run inside it).
Hildreth's method converges linearly, slowly
where active rows are nearly parallel; the tests bound the residual on problems shaped like the
barriers' (one or two links near obstacles).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

SWEEPS = 40  # Hildreth sweeps (tests/test_safety_filter.py: two active rows within 1 mm/s)


def project(x0, G, g, lo, hi, sweeps: int = SWEEPS):
    """``argmin ‖x − x0‖²`` s.t. ``G x ≤ g`` (m, n) and ``lo ≤ x ≤ hi`` by Hildreth's method:
    each sweep visits every barrier row, then both sides of every box coordinate (rows of the
    identity: a scalar update each). The box is part of the problem, not clipped afterwards:
    a clip would undo the barrier where a joint that moves the link away sits at its limit
    (measured: a planar link ran into the other arm at 0.5 m/s so). A final clip only removes
    the box's last round-off. The sweeps are a ``while`` loop (one compiled body, for XLA and
    the generated C alike), the rows inside it unrolled."""
    m, n = G.shape
    norms = jnp.maximum(jnp.sum(G * G, axis=1), 1e-12)

    def sweep(state):
        count, x, lam, up, down = state
        for k in range(m):
            step = jnp.maximum(-lam[k], (G[k] @ x - g[k]) / norms[k])
            lam = lam.at[k].add(step)
            x = x - step * G[k]
        step = jnp.maximum(-up, x - hi)  # the box: every coordinate's two rows at once
        up, x = up + step, x - step
        step = jnp.maximum(-down, lo - x)
        down, x = down + step, x + step
        return count + 1, x, lam, up, down

    zeros = jnp.zeros(n)
    state = (jnp.zeros((), jnp.int32), x0, jnp.zeros(m), zeros, zeros)
    _, x, *_ = jax.lax.while_loop(lambda st: st[0] < sweeps, sweep, state)
    return jnp.clip(x, lo, hi)


__all__ = ["SWEEPS", "project"]
