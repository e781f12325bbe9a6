"""Small symmetric positive-definite systems (n ≤ 7) by an unrolled Cholesky factorization.

The resolved rate solves ``(J Jᵀ + λ² I) X = B`` and measures ``det(J Jᵀ)`` with ``n`` = 3
(planar) or 6 (Panda) every control tick. ``jnp.linalg.solve``/``det`` lower to LAPACK calls
that the C translation of the tick (:mod:`dualarm.native`) has no rule for, and for matrices
this small XLA spends more on the call than on the arithmetic; the factorization written out
entry by entry is a few dozen multiply-adds, the same in the XLA and the C programs.
Only for the SPD matrices above: there is no pivoting (``J Jᵀ`` is semi-definite; a zero pivot
of a singular ``J Jᵀ`` gives ``det`` 0 and is floored in :func:`cholesky` so nothing divides by
zero, and with λ² > 0 the system is definite).
"""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp

PIVOT_FLOOR = 1e-300  # a pivot of a singular J Jᵀ: √ of this, never a division by zero


def cholesky(A: jnp.ndarray) -> list[list[jnp.ndarray]]:
    """Lower factor ``L`` of ``A = L Lᵀ`` as nested lists of scalars (row i, columns ≤ i)."""
    n = A.shape[0]
    L: list[list[jnp.ndarray]] = [[] for _ in range(n)]
    for i in range(n):
        for j in range(i + 1):
            s = A[i, j]
            for k in range(j):
                s = s - L[i][k] * L[j][k]
            if i == j:
                L[i].append(jnp.sqrt(jnp.maximum(s, PIVOT_FLOOR)))
            else:
                L[i].append(s / L[j][j])
    return L


def spd_solve(A: jnp.ndarray, B: Any) -> jnp.ndarray:
    """``X = A⁻¹ B`` for SPD ``A`` (n, n) and ``B`` (n, m) or (n,)."""
    return cholesky_solve(cholesky(A), B)


def cholesky_solve(L: list[list[jnp.ndarray]], B: Any) -> jnp.ndarray:
    """``X = (L Lᵀ)⁻¹ B`` from :func:`cholesky`'s factor: forward then back substitution (one
    factorization serves several right-hand sides)."""
    n = len(L)
    y: list[jnp.ndarray] = []
    for i in range(n):
        s = B[i]
        for k in range(i):
            s = s - L[i][k] * y[k]
        y.append(s / L[i][i])
    x: list[jnp.ndarray] = [y[0]] * n
    for i in reversed(range(n)):
        s = y[i]
        for k in range(i + 1, n):
            s = s - L[k][i] * x[k]
        x[i] = s / L[i][i]
    return jnp.stack(x)


def spd_det(A: jnp.ndarray) -> jnp.ndarray:
    """``det A`` of a symmetric positive semi-definite ``A``: the squared product of L's
    diagonal (≈ 1e-150 or less where ``A`` is singular: the floored pivot)."""
    L = cholesky(A)
    d = L[0][0]
    for i in range(1, A.shape[0]):
        d = d * L[i][i]
    return d * d


__all__ = ["cholesky", "cholesky_solve", "spd_det", "spd_solve"]
