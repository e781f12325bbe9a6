"""Control flow in generated C: ``while`` over a block of runs, ``cond``, and large sub-programs
(``jit``/``pjit``, ``custom_vmap_call``) as C functions of their own.

A ``while`` loop runs while any lane of the block is active and updates only the active lanes:
exactly the semantics of ``vmap`` of a while loop. A ``cond`` whose index is only known at run
time evaluates every branch and selects per lane.
"""

from __future__ import annotations

import weakref
from typing import TYPE_CHECKING, Any

import numpy as np

from dualarm.native.arithmetic import select_n
from dualarm.native.elementwise import is_concrete
from dualarm.native.symbols import Sym, c_kind, literal

if TYPE_CHECKING:
    from dualarm.native.codegen import Emitter


class ProgramCache:
    """What generating one kernel learns about its jaxprs, kept while they live: sizes and
    printed texts, keyed by the jaxpr objects themselves (weakly)."""

    def __init__(self) -> None:
        self.sizes: weakref.WeakKeyDictionary[Any, int] = weakref.WeakKeyDictionary()
        self.texts: weakref.WeakKeyDictionary[Any, str] = weakref.WeakKeyDictionary()

    def text(self, jaxpr) -> str:
        """The printed jaxpr (structurally equal programs print alike)."""
        text = self.texts.get(jaxpr)
        if text is None:
            text = self.texts[jaxpr] = str(jaxpr)
        return text

    def size(self, jaxpr) -> int:
        """Equations of a jaxpr, its sub-jaxprs included."""
        n = self.sizes.get(jaxpr)
        if n is None:
            n = self.sizes[jaxpr] = self._count_eqns(jaxpr)
        return n

    def _count_eqns(self, jaxpr) -> int:
        n = 0
        for eqn in jaxpr.eqns:
            n += 1
            for value in eqn.params.values():
                for sub in value if isinstance(value, tuple | list) else (value,):
                    inner = getattr(sub, "jaxpr", sub)
                    if hasattr(inner, "eqns"):
                        n += self.size(inner)
        return n


# -- while and cond -----------------------------------------------------------------------
def while_loop(em: Emitter, params, ins: list[np.ndarray]) -> list[np.ndarray]:
    cj, bj = params["cond_jaxpr"], params["body_jaxpr"]
    cn, bn = params["cond_nconsts"], params["body_nconsts"]
    cconsts, bconsts, init = ins[:cn], ins[cn : cn + bn], ins[cn + bn :]
    idx: tuple[int, ...]  # so that an array's [idx] is one entry (NumPy's stubs: an array)
    carry = []
    for entries, aval in zip(init, bj.out_avals, strict=True):
        out = np.empty(entries.shape, dtype=object)
        for idx in np.ndindex(entries.shape):
            out[idx] = _declare(em, entries[idx], aval.dtype)
        carry.append(out)
    active = _mask(em.closed(cj, cconsts + carry)[0][()])
    flag = em.fresh("b", active, prefix="a")
    em.line(f"while (any({flag.name})) {{")
    em.depth += 1
    new = em.closed(bj, bconsts + carry)
    updates = []  # every new value first, then the assignments: a body may swap carries
    for old_arr, new_arr in zip(carry, new, strict=True):
        for idx in np.ndindex(old_arr.shape):
            old, value = old_arr[idx], new_arr[idx]
            sel = "seld" if old.kind == "d" else "sell"
            updates.append(
                (
                    old,
                    em.fresh(
                        old.kind, f"{sel}({flag.name}, {em.ref(value, old.kind)}, {old.name})"
                    ),
                )
            )
    for old, value in updates:
        em.line(f"{old.name} = {value.name};")
    again = _mask(em.closed(cj, cconsts + carry)[0][()])
    em.line(f"{flag.name} = {flag.name} & {again};")
    em.depth -= 1
    em.line("}")
    return carry


def _declare(em: Emitter, entry, dtype) -> Sym:
    """A mutable loop variable, initialised with ``entry``."""
    kind = c_kind(dtype)
    return em.fresh(kind, em.ref(entry, kind), prefix="c")


def _mask(entry) -> str:
    return entry.name if isinstance(entry, Sym) else literal(bool(entry), "b")


def cond(em: Emitter, params, ins: list[np.ndarray]) -> list[np.ndarray]:
    branches = params["branches"]
    index, ops = ins[0][()], ins[1:]
    if is_concrete(index):
        return em.closed(branches[int(np.clip(index, 0, len(branches) - 1))], ops)
    outs = [em.closed(b, ops) for b in branches]
    result = []
    for k, first in enumerate(outs[0]):
        arr = np.empty(first.shape, dtype=object)
        for idx in np.ndindex(first.shape):
            arr[idx] = select_n(em, [index] + [o[k][idx] for o in outs])
        result.append(arr)
    return result


# -- a sub-program as one C function ------------------------------------------------------
def call_function(em: Emitter, sub, ins: list[np.ndarray]) -> list[np.ndarray]:
    """A large sub-jaxpr (a right-hand side, a clearance) as a C function, emitted once per
    distinct program and pattern of known inputs, and called: an RK4 step evaluates its
    right-hand side four times, and the C compiler's time grows with the code's size."""
    flat = [e for arr in ins for e in arr.reshape(-1)]
    pattern = tuple(
        ("C", np.asarray(e).dtype.str, np.asarray(e).tobytes())
        if not isinstance(e, Sym)
        else ("I", e.load)  # a kernel input: the function loads it from memory itself
        if e.load
        else ("S", e.kind)
        for e in flat
    )
    key = (em.programs.text(sub.jaxpr), _consts_key(_all_consts(sub)), pattern)
    if key not in em.functions:
        em.functions[key] = _define_function(em, sub, ins)
    fname, outputs = em.functions[key]
    syms = [e for e in flat if isinstance(e, Sym) and not e.load]
    call = f"c{em.number()}"
    doubles = [e.name for e in syms if e.kind == "d"]
    longs = [e.name for e in syms if e.kind != "d"]
    n_out_d = sum(1 for o in outputs if o[0] == "d")
    n_out_l = sum(1 for o in outputs if o[0] in "lb")
    em.line(f"vd {call}_i[{max(1, len(doubles))}] = {{{', '.join(doubles) or 'bd(0.0)'}}};")
    em.line(f"vl {call}_j[{max(1, len(longs))}] = {{{', '.join(longs) or 'bl(0)'}}};")
    em.line(f"vd {call}_o[{max(1, n_out_d)}]; vl {call}_p[{max(1, n_out_l)}];")
    em.line(f"{fname}(in, stride, b, {call}_i, {call}_j, {call}_o, {call}_p);")
    results, k = [], 0
    for aval in sub.out_avals:
        arr = np.empty(aval.shape, dtype=object)
        for idx in np.ndindex(aval.shape):
            kind, where = outputs[k]
            k += 1
            if kind == "C":
                arr[idx] = where
            else:
                buf = f"{call}_o" if kind == "d" else f"{call}_p"
                arr[idx] = em.fresh(kind, f"{buf}[{where}]")
        results.append(arr)
    return results


def _define_function(em: Emitter, sub, ins: list[np.ndarray]) -> tuple[str, list]:
    """The C function of ``sub`` for inputs like ``ins``: its name and its outputs' layout,
    ``("C", value)`` for a known output, else the kind and its index in ``out_d``/``out_l``."""
    body = em.child()
    outs = body.closed(sub, _parameters(body, ins))
    layout, o_d, o_l = [], 0, 0
    for arr in outs:
        for e in arr.reshape(-1):
            if not isinstance(e, Sym):
                layout.append(("C", e))
            elif e.kind == "d":
                body.line(f"out_d[{o_d}] = {e.name};")
                layout.append(("d", o_d))
                o_d += 1
            else:
                body.line(f"out_l[{o_l}] = {e.name};")
                layout.append((e.kind, o_l))
                o_l += 1
    fname = f"f{em.number()}"
    em.definitions.append(
        f"static __attribute__((noinline)) void {fname}"
        "(void **in, long long stride, long long b,"
        " const vd *in_d, const vl *in_l, vd *out_d, vl *out_l)\n{\n"
        + "\n".join(body.lines)
        + "\n}\n"
    )
    return fname, layout


def _parameters(body: Emitter, ins: list[np.ndarray]) -> list[np.ndarray]:
    """The function's view of its inputs: kernel inputs loaded from memory again, other
    symbols read from ``in_d``/``in_l`` in order, known entries as they are."""
    n_d = n_l = 0
    args = []
    for arr in ins:
        params = np.empty(arr.shape, dtype=object)
        for idx in np.ndindex(arr.shape):
            e = arr[idx]
            if isinstance(e, Sym) and e.load:
                loaded = body.fresh(e.kind, e.load, prefix="p")
                params[idx] = Sym(loaded.name, e.kind, e.load)
            elif isinstance(e, Sym):
                if e.kind == "d":
                    params[idx] = body.fresh("d", f"in_d[{n_d}]", prefix="p")
                    n_d += 1
                else:
                    params[idx] = body.fresh(e.kind, f"in_l[{n_l}]", prefix="p")
                    n_l += 1
            else:
                params[idx] = e
        args.append(params)
    return args


def _all_consts(closed) -> list:
    """The constants of a closed jaxpr and of every closed jaxpr inside it (printing a jaxpr
    shows its constants' names, not their values)."""
    out = list(closed.consts)
    for eqn in closed.jaxpr.eqns:
        for value in eqn.params.values():
            for sub in value if isinstance(value, tuple | list) else (value,):
                if hasattr(sub, "consts") and hasattr(sub, "jaxpr"):
                    out += _all_consts(sub)
    return out


def _consts_key(consts) -> tuple:
    return tuple((np.asarray(c).dtype.str, np.shape(c), np.asarray(c).tobytes()) for c in consts)
