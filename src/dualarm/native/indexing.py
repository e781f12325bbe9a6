"""Indices known only at run time in generated C: gathers, dynamic slices, scatters and dynamic
updates, and ``argmax``/``argmin``.

The arrays are small (the records of an integration), so a run-time index becomes one select
per candidate value: the move is evaluated for every combination of the index values (each
clamped to [−1, bound], as every index mode treats all values ≤ −1 alike and all ≥ bound
alike), and the combination that holds at run time picks each entry.
"""

from __future__ import annotations

import itertools
from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from dualarm.native.arithmetic import convert
from dualarm.native.elementwise import NotUnrollableError, is_concrete
from dualarm.native.symbols import Sym

if TYPE_CHECKING:
    from dualarm.native.codegen import Emitter

MAX_INDEX_CASES = 512  # candidate index combinations a run-time gather/scatter may expand to


def dynamic_move(em: Emitter, eqn, ins) -> np.ndarray:
    """A gather or dynamic slice whose indices are (partly) only known at run time."""
    prim, params, out_aval = eqn.primitive, eqn.params, eqn.outvars[0].aval
    syms, clamped, combos = _cases(em, ins[1:], max(ins[0].shape, default=1))
    dtypes = [v.aval.dtype for v in eqn.invars[1:]]
    results = []
    for values in combos:
        subs = _substitute(ins[1:], dtypes, syms, values)
        results.append(em.move(prim, [ins[0]] + subs, params, out_aval))
    return _combine(em, clamped, combos, results)


def dynamic_write(em: Emitter, eqn, ins) -> np.ndarray:
    """A scatter or dynamic update slice (known indices: one case), evaluated on entry
    numbers: each entry of the result is an operand's or an update's."""
    prim, params = eqn.primitive, eqn.params
    operand = ins[0]
    if prim.name == "scatter":
        index_pos, update_pos = [1], 2
    else:
        index_pos, update_pos = list(range(2, len(ins))), 1
    dtypes = [eqn.invars[i].aval.dtype for i in index_pos]
    syms, clamped, combos = _cases(em, [ins[i] for i in index_pos], max(operand.shape, default=1))
    updates = ins[update_pos]
    n_op = operand.size
    op_ids = np.arange(n_op, dtype=np.float64).reshape(operand.shape)
    up_ids = (n_op + np.arange(updates.size, dtype=np.float64)).reshape(updates.shape)
    flat_op, flat_up = operand.reshape(-1), updates.reshape(-1)
    results = []
    for values in combos:
        subs = _substitute([ins[i] for i in index_pos], dtypes, syms, values)
        known = [_concrete(s) for s in subs]
        call = [op_ids, known[0], up_ids] if prim.name == "scatter" else [op_ids, up_ids, *known]
        with jax.ensure_compile_time_eval():
            picked = np.asarray(prim.bind(*map(jnp.asarray, call), **params))
        res = np.empty(operand.shape, dtype=object)
        for idx in np.ndindex(operand.shape):
            j = int(picked[idx])
            res[idx] = flat_op[j] if j < n_op else flat_up[j - n_op]
        results.append(res)
    return _combine(em, clamped, combos, results)


def _cases(em: Emitter, index_entries: list[np.ndarray], bound: int):
    """The run-time indices, each clamped to [−1, bound] (every index mode treats all
    values ≤ −1 alike and all ≥ bound alike), and every combination of their values."""
    syms: list[Sym] = []
    for arr in index_entries:
        for e in arr.reshape(-1):
            if isinstance(e, Sym) and all(e is not s for s in syms):
                syms.append(e)
    n_cases = (bound + 2) ** len(syms)
    if n_cases > MAX_INDEX_CASES:
        raise NotUnrollableError("a run-time index with too many candidate values")
    clamped = [em.fresh("l", f"lmax(lmin({s.name}, bl({bound}LL)), bl(-1LL))") for s in syms]
    combos = list(itertools.product(range(-1, bound + 1), repeat=len(syms)))
    return syms, clamped, combos


def _substitute(arrs: list[np.ndarray], dtypes, syms, values) -> list[np.ndarray]:
    out = []
    for arr, dtype in zip(arrs, dtypes, strict=True):
        sub = np.empty(arr.shape, dtype=object)
        for idx in np.ndindex(arr.shape):
            e = arr[idx]
            sub[idx] = next(
                (np.asarray(v, dtype) for s, v in zip(syms, values, strict=True) if s is e),
                e,
            )
        out.append(sub)
    return out


def _combine(em: Emitter, syms, combos, results: list[np.ndarray]) -> np.ndarray:
    """The entry of ``results[c]`` for the combination ``c`` that holds at run time."""
    default = results[-1]
    out = default.copy()
    masks: dict[int, Sym] = {}
    for c in range(len(combos) - 1):
        for idx in np.ndindex(out.shape):
            value = results[c][idx]
            if value is default[idx] or _same_constant(value, default[idx]):
                continue
            if c not in masks:
                terms = [
                    em.operation("eq", [s, np.asarray(v, np.int64)], {})
                    for s, v in zip(syms, combos[c], strict=True)
                ]
                m = terms[0]
                for t in terms[1:]:
                    m = em.operation("and", [m, t], {})
                masks[c] = m
            out[idx] = em.apply(lax.select_n_p, [masks[c], out[idx], value], {})
    return out


def _same_constant(a, b) -> bool:
    """Known and bit for bit equal (so −0.0 differs from 0.0)."""
    if not (is_concrete(a) and is_concrete(b)):
        return False
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.tobytes() == b.tobytes()


def all_concrete(arrs: list[np.ndarray]) -> bool:
    return all(is_concrete(e) for a in arrs for e in a.reshape(-1))


def _concrete(entries: np.ndarray) -> np.ndarray:
    if entries.size == 0:
        return np.zeros(entries.shape, np.int64)
    dtype = np.asarray(entries.reshape(-1)[0]).dtype
    return np.array([np.asarray(e) for e in entries.reshape(-1)], dtype=dtype).reshape(
        entries.shape
    )


def arg_extreme(em: Emitter, name: str, operand: np.ndarray, params, out_aval) -> np.ndarray:
    """``argmax``/``argmin`` along one axis: the first index of the extreme, the first NaN
    winning among floats (as XLA)."""
    (axis,) = params["axes"]
    moved = np.moveaxis(operand, axis, -1)
    out = np.empty(out_aval.shape, dtype=object)
    better = "gt" if name == "argmax" else "lt"
    for idx in np.ndindex(out_aval.shape):
        row = list(moved[idx])
        if row and em.kind_of(row) == "b":
            row = [convert(em, x, "l") if isinstance(x, Sym) else np.asarray(int(x)) for x in row]
        best, where = row[0], np.asarray(0, np.int64)
        floats = em.kind_of(row) == "d"
        for k, x in enumerate(row[1:], start=1):
            m = em.apply(getattr(lax, f"{better}_p"), [x, best], {})
            if floats:  # as XLA: the first NaN wins
                nan_x = em.apply(lax.ne_p, [x, x], {})
                num_best = em.apply(lax.eq_p, [best, best], {})
                m = em.apply(lax.or_p, [m, em.apply(lax.and_p, [nan_x, num_best], {})], {})
            best = em.apply(lax.select_n_p, [m, best, x], {})
            where = em.apply(lax.select_n_p, [m, where, np.asarray(k, np.int64)], {})
        out[idx] = where
    return out
