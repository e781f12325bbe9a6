"""A control-barrier safety filter on the joint velocities: the links never close in on the
other arm or the object faster than their clearance allows.

For each of the arm's own capsules ``i``, its clearance ``c_i(q)`` to the nearest sensed
obstacle capsule (:mod:`dualarm.robot.link_clearance`) is a barrier ``h_i = c_i − c_safe``;
the filter returns the joint velocity closest to the commanded one with

    ∇c_i · q̇ ≥ −γ max(c_i − c_safe, 0)   for every i      (Ames et al., IEEE TAC 62(8), 2017)
    q̇⁻ ≤ q̇ ≤ q̇⁺,   q̇⁻ ≤ 0 ≤ q̇⁺         (the limit damper's box)

so ``h_i`` can only decay exponentially, never cross zero (forward invariance of
``{c_i ≥ c_safe}``). Where a clearance has already fallen below ``c_safe`` (the plant lags its
command by a few millimetres) the row asks for no further approach rather than a recovery at
rate γ: with the box holding 0 as well, ``q̇ = 0`` satisfies every row, so the problem is always
feasible (a recovery row could conflict with a joint at its limit; measured: the planar pair's
one collision in 400 runs began so). Each arm treats the other arm as standing still; both
filter, so a pair's clearance rate ``ċ = ∇_a c · q̇_a + ∇_b c · q̇_b`` is still ``≥ −2γ h``: the
decentralized pair keeps the invariance.

The quadratic program ``min ½‖q̇ − q̇₀‖² s.t. G q̇ ≤ g, lo ≤ q̇ ≤ hi`` is solved by Mehrotra's
primal–dual interior-point method (Nocedal & Wright, *Numerical Optimization*, 2nd ed., §16.6,
Algorithm 16.4) to residuals of 10⁻⁹ and a mean s·λ of 10⁻¹⁰, in at most :data:`ITERATIONS`
Newton steps, each one n × n Cholesky factorization (n ≤ 7) with the box's rows folded into its
diagonal. A general QP library cannot serve here: the filter runs inside the generated C of the
control tick, which has no rule for LAPACK calls or data-dependent Python (qpax's and OSQP's
loops); the factorization is :mod:`dualarm.robot.small_spd`'s unrolled one. Hildreth's dual
coordinate ascent, used before, converged too slowly where two barriers' rows are nearly parallel
(adjacent links near one obstacle): after 40 sweeps one planar command still closed in at
2.4 cm/s past its bound, which began a collision.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from dualarm.robot.small_spd import cholesky, cholesky_solve

ITERATIONS = 40  # Newton steps at most (tests/test_safety_filter.py: ≤ 25 on barrier problems)
TOLERANCE = 1e-9  # on the residuals (rad/s): above their round-off floor, ≈ 1e-10 where an
# active row's λ/s reaches 1e12 (stricter, the steps went on until s underflowed: NaN)
GAP = 1e-10  # on the mean complementarity s·λ
TO_BOUNDARY = 0.995  # fraction of the step to the boundary of s, λ > 0


class Rows(NamedTuple):
    """Slack and multiplier of each inequality row: the barriers, the box's upper, lower side."""

    s: jnp.ndarray
    lam: jnp.ndarray
    su: jnp.ndarray
    lu: jnp.ndarray
    sl: jnp.ndarray
    ll: jnp.ndarray


def solve_qp(x0, G, g, lo, hi, iterations: int = ITERATIONS, metric=None):
    """``(x, Newton steps taken)``, x = ``argmin ½ (x − x0)ᵀ M (x − x0)`` s.t. ``G x ≤ g``
    (m, n) and ``lo ≤ x ≤ hi``, M = ``metric`` (symmetric positive definite, n × n; the
    identity when None): the solution of a feasible problem within :data:`TOLERANCE` (x0 itself,
    exactly, where it is feasible); for an infeasible one (not the filter's: the box holds 0
    and ``g ≥ 0``) the last iterate, clipped into the box. The Newton steps are a ``while``
    loop (one compiled body for XLA and the generated C alike)."""
    m, n = G.shape
    count = m + 2 * n
    M = jnp.eye(n) if metric is None else metric

    def residuals(x, r: Rows):
        dual = M @ (x - x0) + G.T @ r.lam + r.lu - r.ll
        return dual, G @ x + r.s - g, x + r.su - hi, lo - x + r.sl

    def mean_gap(r: Rows):
        return (r.s @ r.lam + r.su @ r.lu + r.sl @ r.ll) / count

    def direction(L, r: Rows, res, comp):
        """The Newton step for complementarity targets ``comp`` (s∘λ − target, per row set):
        (M + Gᵀ W G + W_u + W_l) dx = −r_d + Aᵀ S⁻¹ (comp − Λ r_p), the slacks and multipliers
        recovered row by row."""
        rd, rg, ru, rl = res
        cg, cu, cl = comp
        rhs = (
            -rd
            + G.T @ ((cg - r.lam * rg) / r.s)
            + (cu - r.lu * ru) / r.su
            - (cl - r.ll * rl) / r.sl
        )
        dx = cholesky_solve(L, rhs)
        ds, dsu, dsl = -rg - G @ dx, -ru - dx, -rl + dx
        dlam = (-cg - r.lam * ds) / r.s
        dlu = (-cu - r.lu * dsu) / r.su
        dll = (-cl - r.ll * dsl) / r.sl
        return dx, Rows(ds, dlam, dsu, dlu, dsl, dll)

    def longest(r: Rows, d: Rows):
        """The largest α ≤ 1 keeping every slack and multiplier non-negative."""
        ratios = [
            jnp.where(dv < 0, -v / jnp.minimum(dv, -1e-300), 1e300)
            for v, dv in zip(r, d, strict=True)
        ]
        return jnp.minimum(1.0, jnp.min(jnp.concatenate(ratios)))

    def moved(x, r: Rows, dx, d: Rows, alpha):
        return x + alpha * dx, Rows(*(v + alpha * dv for v, dv in zip(r, d, strict=True)))

    # most ticks command a motion inside every row: it is the answer, no step taken
    inside = jnp.all(G @ x0 <= g) & jnp.all(x0 >= lo) & jnp.all(x0 <= hi)

    def not_done(state):
        k, x, r, stuck = state
        res = residuals(x, r)
        worst = jnp.max(jnp.concatenate([jnp.abs(v) for v in res]))
        converged = (worst <= TOLERANCE) & (mean_gap(r) <= GAP)
        return (k < iterations) & ~inside & ~converged & ~stuck

    def newton(state):
        k, x_prev, r_prev, _ = state
        x, r = x_prev, r_prev
        res = residuals(x, r)
        H = M + G.T @ ((r.lam / r.s)[:, None] * G) + jnp.diag(r.lu / r.su + r.ll / r.sl)
        L = cholesky(H)
        mu = mean_gap(r)
        # predictor: the affine-scaling step (targets 0)
        plain = (r.s * r.lam, r.su * r.lu, r.sl * r.ll)
        dx_a, d_a = direction(L, r, res, plain)
        alpha_a = longest(r, d_a)
        mu_a = mean_gap(moved(x, r, dx_a, d_a, alpha_a)[1])
        sigma = (mu_a / jnp.maximum(mu, 1e-300)) ** 3
        # corrector: centring σμ and the predictor's second-order term
        comp = (
            plain[0] + d_a.s * d_a.lam - sigma * mu,
            plain[1] + d_a.su * d_a.lu - sigma * mu,
            plain[2] + d_a.sl * d_a.ll - sigma * mu,
        )
        dx, d = direction(L, r, res, comp)
        alpha = jnp.minimum(1.0, TO_BOUNDARY * longest(r, d))
        x, r = moved(x, r, dx, d, alpha)
        # a step that overflows keeps the last iterate (the generated C once stepped on past
        # the round-off floor until a slack underflowed)
        finite = jnp.all(jnp.isfinite(x)) & jnp.all(jnp.isfinite(jnp.concatenate(list(r))))
        x = jnp.where(finite, x, x_prev)
        r = Rows(*(jnp.where(finite, v, v0) for v, v0 in zip(r, r_prev, strict=True)))
        return k + 1, x, r, ~finite

    # start: x0 in the box, every slack at least 1 (an infeasible start: the residuals r_p
    # go to zero with the steps), every multiplier 1
    x = jnp.clip(x0, lo, hi)
    ones_m, ones_n = jnp.ones(m), jnp.ones(n)
    start = Rows(
        jnp.maximum(g - G @ x, 1.0), ones_m,
        jnp.maximum(hi - x, 1.0), ones_n,
        jnp.maximum(x - lo, 1.0), ones_n,
    )  # fmt: skip
    state = (jnp.zeros((), jnp.int32), x, start, jnp.zeros((), bool))
    k, x, _, _ = jax.lax.while_loop(not_done, newton, state)
    return jnp.where(inside, x0, jnp.clip(x, lo, hi)), k


def project(x0, G, g, lo, hi, iterations: int = ITERATIONS, metric=None):
    """The filter's answer: :func:`solve_qp`'s x."""
    return solve_qp(x0, G, g, lo, hi, iterations, metric)[0]


__all__ = ["GAP", "ITERATIONS", "TOLERANCE", "project", "solve_qp"]
