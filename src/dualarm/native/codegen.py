"""A jaxpr as straight-line C over a block of runs: one fused loop instead of many XLA kernels.

:mod:`dualarm.native.elementwise` already evaluates a small-array program entry by entry; here the
same interpreter runs on *symbolic* entries: every operation that is not known at trace time
appends one C statement on a vector of ``LANES`` runs (GCC vector extensions, AVX2), so the
whole program — a closed loop, its integrator, its stopping rule — becomes one C function
whose values live in registers. The equations are not written twice: the C is generated from
the jaxpr of the JAX code, the same jaxpr the other evaluations compile.

Beyond the elementwise rules this adds ``while`` (a loop that runs while any lane of the block
is active and updates only active lanes, exactly the semantics of ``vmap`` of a while loop),
``cond``, ``argmax``/``argmin``, and gathers, slices and scatters whose indices are only known
at run time (small arrays: one select per candidate index, as the records of an integration
need).

Arithmetic (+ − × ÷, √, comparisons, selects) is IEEE and contracted into nothing
(``-ffp-contract=off``), with subnormal inputs and results flushed to zero while a kernel runs
(MXCSR's DAZ and FTZ bits, as XLA's CPU backend computes), so it rounds as XLA does under the AVX
cap; exp, log, sin, cos, tan,
atan, atan2, tanh, log1p, expm1 and pow come from glibc's vector math library (libmvec, within
4 ulp), so results agree with the XLA evaluations to round-off, not bit for bit. Each lane's
value depends only on its own inputs, so a run's result does not depend on its batch.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from importlib import resources
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from dualarm.native.elementwise import (
    NotUnrollableError,
    Unroller,
    is_concrete,
)

LANES = 4  # doubles per AVX2 vector
MAX_INDEX_CASES = 512  # candidate index combinations a run-time gather/scatter may expand to


@dataclass(frozen=True, eq=False)
class Sym:
    """One entry of the program: a C variable holding ``LANES`` runs' values."""

    name: str
    kind: str  # "d" double, "l" int64, "b" boolean mask (−1 true, 0 false) stored as int64
    load: str | None = None  # for the kernel's inputs: the C expression that loads it

    @property
    def ctype(self) -> str:
        return "vd" if self.kind == "d" else "vl"


def _kind(dtype) -> str:
    dtype = np.dtype(dtype)
    if dtype == np.bool_:
        return "b"
    if dtype == np.uint64:  # its upper half would compare as negative int64
        raise NotUnrollableError("no C rule for uint64")
    if dtype.kind in "iu":
        return "l"
    if dtype == np.float64:
        return "d"
    raise NotUnrollableError(f"no C type for {dtype} (dualarm runs in float64)")


def _int_range(dtype) -> tuple[int, int]:
    info = np.iinfo(dtype if dtype is not None and np.dtype(dtype).kind in "iu" else np.int64)
    return int(info.min), int(info.max)


def _literal(value, kind: str) -> str:
    value = np.asarray(value).item()
    if kind == "d":
        value = float(value)
        if np.isnan(value):
            return "bd(NAN)"
        if np.isinf(value):
            return "bd(INFINITY)" if value > 0 else "bd(-INFINITY)"
        return f"bd({value.hex()})"
    if kind == "b":
        return "bl(-1)" if value else "bl(0)"
    return f"bl({int(value)}LL)"


# Vector functions of glibc's libmvec (AVX2 variants: 4 doubles).
_MVEC1 = {
    "exp": "exp", "log": "log", "sin": "sin", "cos": "cos", "tan": "tan", "atan": "atan",
    "tanh": "tanh", "log1p": "log1p", "expm1": "expm1",
}  # fmt: skip
_MVEC2 = {"atan2": "atan2", "pow": "pow"}
# Lane by lane through libm (rare in the fields; correct, not fast).
_SCALAR1 = {
    "acos": "acos", "asin": "asin", "cbrt": "cbrt", "cosh": "cosh", "sinh": "sinh",
    "erf": "erf", "exp2": "exp2",
}  # fmt: skip
_ARITH = {"add": "+", "sub": "-", "mul": "*", "div": "/"}
_COMPARE = {"eq": "==", "ne": "!=", "lt": "<", "le": "<=", "gt": ">", "ge": ">="}
_BITWISE = {"and": "&", "or": "|", "xor": "^"}

# Types, selects, loads and stores, and the rounding rules every kernel starts with.
PRELUDE = resources.files("dualarm.native").joinpath("prelude.h").read_text(encoding="utf-8")


class Emitter(Unroller):
    """The elementwise interpreter with symbolic entries: collects C statements."""

    use_functions: bool
    _count: Iterator[int]

    def __init__(self, parent: Emitter | None = None, functions: bool = True):
        super().__init__(batch_shape=(LANES,))
        self.use_functions = parent.use_functions if parent else functions
        self.dtype: np.dtype | None = None  # of the equation being emitted
        self.lines: list[str] = []
        self.depth = 1
        # shared with the functions this program calls
        self._count = parent._count if parent else itertools.count()
        self.mvec: set[tuple[str, int]] = parent.mvec if parent else set()
        self.scalar: set[str] = parent.scalar if parent else set()
        self.functions: dict[tuple, tuple] = parent.functions if parent else {}
        self.definitions: list[str] = parent.definitions if parent else []

    # -- statements -----------------------------------------------------------------------
    def fresh(self, kind: str, expr: str, prefix: str = "v") -> Sym:
        sym = Sym(f"{prefix}{next(self._count)}", kind)
        self.line(f"{sym.ctype} {sym.name} = {expr};")
        return sym

    def line(self, text: str) -> None:
        self.lines.append("  " * self.depth + text)

    def ref(self, x, kind: str) -> str:
        """A C expression for an entry (a literal when it is known)."""
        if isinstance(x, Sym):
            if x.kind == kind or {x.kind, kind} == {"l", "b"}:
                return x.name
            raise NotUnrollableError(f"type mix {x.kind}/{kind}")
        return _literal(x, kind)

    # -- one entry ------------------------------------------------------------------------
    def apply(self, prim, args: list, params: dict):
        if all(is_concrete(a) for a in args):
            return super().apply(prim, args, params)  # folded at trace time
        if prim is lax.select_n_p and is_concrete(args[0]):
            return args[1 + int(args[0])]
        return self.operation(prim.name, args, params)

    def kind_of(self, args: list) -> str:
        for a in args:
            if isinstance(a, Sym):
                return a.kind
        return _kind(np.asarray(args[0]).dtype)

    def operation(self, name: str, args: list, params: dict) -> Sym:
        if name == "select_n":
            return self.select_n(args)
        if name == "convert_element_type":
            return self.convert(args[0], _kind(params["new_dtype"]))
        k = self.kind_of(args)
        r = [self.ref(a, k) for a in args]
        if name in _ARITH:
            if k == "b":
                raise NotUnrollableError(f"{name} on booleans")
            if k == "l" and name == "div":  # XLA: x / 0 = −1; never trap (inactive lanes too)
                safe = f"sell(({r[1]} == 0) | ({r[1]} == -1), bl(1), {r[1]})"
                return self.wrapped(
                    f"sell({r[1]} == 0, bl(-1), sell({r[1]} == -1, -{r[0]}, {r[0]} / {safe}))"
                )
            if k == "l":
                return self.wrapped(f"{r[0]} {_ARITH[name]} {r[1]}")
            return self.fresh(k, f"{r[0]} {_ARITH[name]} {r[1]}")
        if name in _COMPARE:
            if k == "b":  # −1/0 masks order the wrong way round: compare as 1/0
                r = [f"({x} & bl(1))" for x in r]
            return self.fresh("b", f"{r[0]} {_COMPARE[name]} {r[1]}")
        if name in _BITWISE:
            return self.fresh(k, f"{r[0]} {_BITWISE[name]} {r[1]}")
        if name == "not":
            return self.fresh(k, f"~{r[0]}")
        if name == "neg":
            return self.wrapped(f"-{r[0]}") if k == "l" else self.fresh(k, f"-{r[0]}")
        if name in ("max", "min"):
            fn = {"d": "v", "l": "l"}.get(k)
            if fn is None:
                return self.fresh(k, f"{r[0]} {'|' if name == 'max' else '&'} {r[1]}")
            return self.fresh(k, f"{fn}{name}({r[0]}, {r[1]})")
        if name == "clamp":  # clamp(lo, x, hi)
            lo = self.operation("max", [args[1], args[0]], {})
            return self.operation("min", [lo, args[2]], {})
        if name == "reduce_precision" and (params["exponent_bits"], params["mantissa_bits"]) != (
            11,
            52,
        ):
            raise NotUnrollableError("reduce_precision below float64")
        if name in ("copy", "stop_gradient", "reduce_precision", "copy_p"):
            return args[0] if isinstance(args[0], Sym) else self.fresh(k, r[0])
        if name == "bitcast_convert_type":
            new = _kind(params["new_dtype"])
            if {k, new} != {"d", "l"}:
                raise NotUnrollableError("bitcast other than float64 ↔ int64")
            return self.fresh(new, f"({'vd' if new == 'd' else 'vl'}){r[0]}")
        if name.startswith("shift_"):
            return self.shift(name, r)
        if k != "d":
            if name == "abs":
                return self.fresh(k, f"sell({r[0]} < 0, -{r[0]}, {r[0]})")
            if name == "rem":  # XLA: x rem 0 = x, x rem −1 = 0 (C's INT_MIN % −1 traps)
                safe = f"sell(({r[1]} == 0) | ({r[1]} == -1), bl(1), {r[1]})"
                return self.fresh(
                    k, f"sell({r[1]} == 0, {r[0]}, sell({r[1]} == -1, bl(0), {r[0]} % {safe}))"
                )
            if name == "sign":
                return self.fresh(k, f"sell({r[0]} > 0, bl(1), sell({r[0]} < 0, bl(-1), bl(0)))")
            if name == "integer_pow":
                return self.integer_pow(args[0], params["y"], k)
            raise NotUnrollableError(f"{name} on integers")
        return self.float_operation(name, r, args, params)

    def wrapped(self, expr: str) -> Sym:
        """An integer result in int64 lanes, wrapped to the width of the equation's type
        (int32 arithmetic overflows as int32 does in XLA)."""
        value = self.fresh("l", expr)
        dt = self.dtype
        if dt is None or dt.kind not in "iu" or dt.itemsize == 8:
            return value
        bits = 8 * dt.itemsize
        if dt.kind == "i":
            return self.fresh("l", f"({value.name} << {64 - bits}) >> {64 - bits}")
        return self.fresh("l", f"{value.name} & bl({(1 << bits) - 1}LL)")

    def shift(self, name: str, r: list[str]) -> Sym:
        """XLA's shifts: an amount outside [0, bits) gives 0 (the sign for arithmetic right
        shifts), where C's is undefined; a logical shift sees the type's own width."""
        dt = (
            self.dtype if self.dtype is not None and self.dtype.kind in "iu" else np.dtype(np.int64)
        )
        bits = 8 * dt.itemsize
        a, n = r
        out_of_range = f"(({n} < 0) | ({n} > {bits - 1}))"
        safe = f"sell({out_of_range}, bl(0), {n})"
        if name == "shift_left":
            value, overflow = f"{a} << {safe}", "bl(0)"
        elif name == "shift_right_arithmetic":
            value, overflow = f"{a} >> {safe}", f"{a} >> 63"
        else:
            unsigned = f"({a} & bl({(1 << bits) - 1}LL))" if bits < 64 else a
            value, overflow = f"(vl)((vu){unsigned} >> (vu){safe})", "bl(0)"
        return self.wrapped(f"sell({out_of_range}, {overflow}, {value})")

    def float_operation(self, name: str, r: list[str], args: list, params: dict) -> Sym:
        simple = {
            "abs": "vabs", "sqrt": "vsqrt", "floor": "vfloor", "ceil": "vceil", "sign": "vsign",
        }  # fmt: skip
        if name in simple:
            return self.fresh("d", f"{simple[name]}({r[0]})")
        if name in _MVEC1:
            self.mvec.add((_MVEC1[name], 1))
            return self.fresh("d", f"_ZGVdN4v_{_MVEC1[name]}({r[0]})")
        if name in _MVEC2:
            self.mvec.add((_MVEC2[name], 2))
            return self.fresh("d", f"_ZGVdN4vv_{_MVEC2[name]}({r[0]}, {r[1]})")
        if name in _SCALAR1:
            self.scalar.add(_SCALAR1[name])
            return self.fresh("d", f"lanewise_{_SCALAR1[name]}({r[0]})")
        if name == "rsqrt":
            return self.fresh("d", f"bd(1.0) / vsqrt({r[0]})")
        if name == "square":
            return self.fresh("d", f"{r[0]} * {r[0]}")
        if name == "integer_pow":
            return self.integer_pow(args[0], params["y"], "d")
        if name == "logistic":
            self.mvec.add(("exp", 1))
            return self.fresh("d", f"bd(1.0) / (bd(1.0) + _ZGVdN4v_exp(-{r[0]}))")
        if name == "is_finite":
            return self.fresh("b", f"({r[0]} - {r[0]}) == bd(0.0)")
        if name == "rem":
            return self.fresh("d", f"vfmod({r[0]}, {r[1]})")
        if name == "round":
            even = int(params.get("rounding_method", 0)) == 1
            return self.fresh("d", f"{'vrint' if even else 'vround_away'}({r[0]})")
        if name == "nextafter":
            return self.fresh("d", f"vnextafter({r[0]}, {r[1]})")
        raise NotUnrollableError(f"no C rule for the primitive {name!r}")

    def integer_pow(self, x, y: int, kind: str) -> Sym:
        if y == 0:
            return self.fresh(kind, _literal(1, kind))
        base, power, result = x, abs(y), None
        while power:  # square and multiply, as XLA expands integer_pow
            if power & 1:
                result = base if result is None else self.operation("mul", [result, base], {})
            power >>= 1
            if power:
                base = self.operation("mul", [base, base], {})
        if y < 0:
            result = self.operation("div", [np.asarray(1.0), result], {})
        return result if isinstance(result, Sym) else self.fresh(kind, self.ref(result, kind))

    def convert(self, x, new: str) -> Sym:
        old = self.kind_of([x])
        r = self.ref(x, old)
        if old == new == "l" and self.dtype is not None and self.dtype.itemsize < 8:
            return self.wrapped(r)  # to a narrower integer type: wrap, as XLA
        if old == new:
            return x if isinstance(x, Sym) else self.fresh(new, r)
        if old == "b":
            ones = f"({r} & bl(1))"
            return self.fresh(new, ones if new == "l" else f"__builtin_convertvector({ones}, vd)")
        if new == "b":
            zero = "bd(0.0)" if old == "d" else "bl(0)"
            return self.fresh("b", f"{r} != {zero}")
        if new == "d":
            return self.fresh("d", f"__builtin_convertvector({r}, vd)")
        if old == "d":  # XLA: NaN → 0, out of range → the type's limits
            lo, hi = _int_range(self.dtype)
            inside = f"({r} >= bd({float(lo).hex()})) & ({r} < bd({float(hi + 1).hex()}))"
            value = f"__builtin_convertvector({r}, vl)"
            return self.fresh(
                "l",
                f"sell({r} != {r}, bl(0), sell({inside}, {value}, "
                f"sell({r} < bd(0.0), {_literal(lo, 'l')}, {_literal(hi, 'l')})))",
            )
        return self.wrapped(r)  # between integer types: wrap to the new width

    def select_n(self, args: list) -> Sym:
        which, cases = args[0], args[1:]
        kind = self.kind_of(list(cases))
        sel = "seld" if kind == "d" else "sell"
        if len(cases) == 1:
            return (
                cases[0]
                if isinstance(cases[0], Sym)
                else self.fresh(kind, self.ref(cases[0], kind))
            )
        if isinstance(which, Sym) and which.kind == "b":
            masks = [which.name]
        else:
            masks = [
                self.operation("eq", [which, np.asarray(i)], {}).name for i in range(1, len(cases))
            ]
        out = self.ref(cases[0], kind)
        for m, case in zip(masks, cases[1:], strict=True):
            out = f"{sel}({m}, {self.ref(case, kind)}, {out})"
        return self.fresh(kind, out)

    # -- whole arrays ---------------------------------------------------------------------
    def eqn(self, eqn, ins: list[np.ndarray]) -> list[np.ndarray]:
        saved = self.dtype
        self.dtype = np.dtype(eqn.outvars[0].aval.dtype) if eqn.outvars else None
        try:
            return self._eqn(eqn, ins)
        finally:
            self.dtype = saved

    def _eqn(self, eqn, ins: list[np.ndarray]) -> list[np.ndarray]:
        name = eqn.primitive.name
        if name == "while":
            return self.while_loop(eqn.params, ins)
        if name == "cond":
            return self.cond(eqn.params, ins)
        if name in ("argmax", "argmin"):
            return [self.arg_extreme(name, ins[0], eqn.params, eqn.outvars[0].aval)]
        if name in ("custom_vmap_call", "jit", "pjit"):
            sub = eqn.params["call"] if name == "custom_vmap_call" else eqn.params["jaxpr"]
            if self.use_functions and _size(sub.jaxpr) >= FUNCTION_EQNS:
                return self.call_function(sub, ins)
            return self.closed(sub, ins)
        if name in ("gather", "dynamic_slice") and not _all_concrete(ins[1:]):
            return [self.dynamic_move(eqn, ins)]
        if name in ("scatter", "dynamic_update_slice"):  # known indices: one case
            return [self.dynamic_write(eqn, ins)]
        return super().eqn(eqn, ins)

    # -- a sub-program as one C function ---------------------------------------------------
    def call_function(self, sub, ins: list[np.ndarray]) -> list[np.ndarray]:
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
        key = (_text(sub.jaxpr), _consts_key(_all_consts(sub)), pattern)
        if key not in self.functions:
            self.functions[key] = self._define_function(sub, ins)
        fname, outputs = self.functions[key]
        syms = [e for e in flat if isinstance(e, Sym) and not e.load]
        call = f"c{next(self._count)}"
        doubles = [e.name for e in syms if e.kind == "d"]
        longs = [e.name for e in syms if e.kind != "d"]
        n_out_d = sum(1 for o in outputs if o[0] == "d")
        n_out_l = sum(1 for o in outputs if o[0] in "lb")
        self.line(f"vd {call}_i[{max(1, len(doubles))}] = {{{', '.join(doubles) or 'bd(0.0)'}}};")
        self.line(f"vl {call}_j[{max(1, len(longs))}] = {{{', '.join(longs) or 'bl(0)'}}};")
        self.line(f"vd {call}_o[{max(1, n_out_d)}]; vl {call}_p[{max(1, n_out_l)}];")
        self.line(f"{fname}(in, stride, b, {call}_i, {call}_j, {call}_o, {call}_p);")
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
                    arr[idx] = self.fresh(kind, f"{buf}[{where}]")
            results.append(arr)
        return results

    def _define_function(self, sub, ins: list[np.ndarray]) -> tuple[str, list]:
        body = Emitter(parent=self)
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
        outs = body.closed(sub, args)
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
        fname = f"f{next(self._count)}"
        self.definitions.append(
            f"static __attribute__((noinline)) void {fname}"
            "(void **in, long long stride, long long b,"
            " const vd *in_d, const vl *in_l, vd *out_d, vl *out_l)\n{\n"
            + "\n".join(body.lines)
            + "\n}\n"
        )
        return fname, layout

    def declare(self, entry, dtype) -> Sym:
        """A mutable loop variable, initialised with ``entry``."""
        kind = _kind(dtype)
        return self.fresh(kind, self.ref(entry, kind), prefix="c")

    def while_loop(self, params, ins: list[np.ndarray]) -> list[np.ndarray]:
        cj, bj = params["cond_jaxpr"], params["body_jaxpr"]
        cn, bn = params["cond_nconsts"], params["body_nconsts"]
        cconsts, bconsts, init = ins[:cn], ins[cn : cn + bn], ins[cn + bn :]
        idx: tuple[int, ...]  # so that an array's [idx] is one entry (NumPy's stubs: an array)
        carry = []
        for entries, aval in zip(init, bj.out_avals, strict=True):
            out = np.empty(entries.shape, dtype=object)
            for idx in np.ndindex(entries.shape):
                out[idx] = self.declare(entries[idx], aval.dtype)
            carry.append(out)
        active = self.mask(self.closed(cj, cconsts + carry)[0][()])
        flag = self.fresh("b", active, prefix="a")
        self.line(f"while (any({flag.name})) {{")
        self.depth += 1
        new = self.closed(bj, bconsts + carry)
        updates = []  # every new value first, then the assignments: a body may swap carries
        for old_arr, new_arr in zip(carry, new, strict=True):
            for idx in np.ndindex(old_arr.shape):
                old, value = old_arr[idx], new_arr[idx]
                sel = "seld" if old.kind == "d" else "sell"
                updates.append(
                    (
                        old,
                        self.fresh(
                            old.kind, f"{sel}({flag.name}, {self.ref(value, old.kind)}, {old.name})"
                        ),
                    )
                )
        for old, value in updates:
            self.line(f"{old.name} = {value.name};")
        again = self.mask(self.closed(cj, cconsts + carry)[0][()])
        self.line(f"{flag.name} = {flag.name} & {again};")
        self.depth -= 1
        self.line("}")
        return carry

    def mask(self, entry) -> str:
        return entry.name if isinstance(entry, Sym) else _literal(bool(entry), "b")

    def cond(self, params, ins: list[np.ndarray]) -> list[np.ndarray]:
        branches = params["branches"]
        index, ops = ins[0][()], ins[1:]
        if is_concrete(index):
            return self.closed(branches[int(np.clip(index, 0, len(branches) - 1))], ops)
        outs = [self.closed(b, ops) for b in branches]
        result = []
        for k, first in enumerate(outs[0]):
            arr = np.empty(first.shape, dtype=object)
            for idx in np.ndindex(first.shape):
                arr[idx] = self.select_n([index] + [o[k][idx] for o in outs])
            result.append(arr)
        return result

    def arg_extreme(self, name: str, operand: np.ndarray, params, out_aval) -> np.ndarray:
        (axis,) = params["axes"]
        moved = np.moveaxis(operand, axis, -1)
        out = np.empty(out_aval.shape, dtype=object)
        better = "gt" if name == "argmax" else "lt"
        for idx in np.ndindex(out_aval.shape):
            row = list(moved[idx])
            if row and self.kind_of(row) == "b":
                row = [
                    self.convert(x, "l") if isinstance(x, Sym) else np.asarray(int(x)) for x in row
                ]
            best, where = row[0], np.asarray(0, np.int64)
            floats = self.kind_of(row) == "d"
            for k, x in enumerate(row[1:], start=1):
                m = self.apply(getattr(lax, f"{better}_p"), [x, best], {})
                if floats:  # as XLA: the first NaN wins
                    nan_x = self.apply(lax.ne_p, [x, x], {})
                    num_best = self.apply(lax.eq_p, [best, best], {})
                    m = self.apply(lax.or_p, [m, self.apply(lax.and_p, [nan_x, num_best], {})], {})
                best = self.apply(lax.select_n_p, [m, best, x], {})
                where = self.apply(lax.select_n_p, [m, where, np.asarray(k, np.int64)], {})
            out[idx] = where
        return out

    # -- indices known only at run time ---------------------------------------------------
    def _cases(self, index_entries: list[np.ndarray], bound: int):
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
        clamped = [self.fresh("l", f"lmax(lmin({s.name}, bl({bound}LL)), bl(-1LL))") for s in syms]
        combos = list(itertools.product(range(-1, bound + 1), repeat=len(syms)))
        return syms, clamped, combos

    def _substitute(self, arrs: list[np.ndarray], dtypes, syms, values) -> list[np.ndarray]:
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

    def _combine(self, syms, combos, results: list[np.ndarray]) -> np.ndarray:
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
                        self.operation("eq", [s, np.asarray(v, np.int64)], {})
                        for s, v in zip(syms, combos[c], strict=True)
                    ]
                    m = terms[0]
                    for t in terms[1:]:
                        m = self.operation("and", [m, t], {})
                    masks[c] = m
                out[idx] = self.apply(lax.select_n_p, [masks[c], out[idx], value], {})
        return out

    def dynamic_move(self, eqn, ins) -> np.ndarray:
        prim, params, out_aval = eqn.primitive, eqn.params, eqn.outvars[0].aval
        syms, clamped, combos = self._cases(ins[1:], max(ins[0].shape, default=1))
        dtypes = [v.aval.dtype for v in eqn.invars[1:]]
        results = []
        for values in combos:
            subs = self._substitute(ins[1:], dtypes, syms, values)
            results.append(self.move(prim, [ins[0]] + subs, params, out_aval))
        return self._combine(clamped, combos, results)

    def dynamic_write(self, eqn, ins) -> np.ndarray:
        prim, params = eqn.primitive, eqn.params
        operand = ins[0]
        if prim.name == "scatter":
            index_pos, update_pos = [1], 2
        else:
            index_pos, update_pos = list(range(2, len(ins))), 1
        dtypes = [eqn.invars[i].aval.dtype for i in index_pos]
        syms, clamped, combos = self._cases(
            [ins[i] for i in index_pos], max(operand.shape, default=1)
        )
        updates = ins[update_pos]
        n_op = operand.size
        op_ids = np.arange(n_op, dtype=np.float64).reshape(operand.shape)
        up_ids = (n_op + np.arange(updates.size, dtype=np.float64)).reshape(updates.shape)
        flat_op, flat_up = operand.reshape(-1), updates.reshape(-1)
        results = []
        for values in combos:
            subs = self._substitute([ins[i] for i in index_pos], dtypes, syms, values)
            concrete = [_concrete(s) for s in subs]
            if prim.name == "scatter":
                call = [op_ids, concrete[0], up_ids]
            else:
                call = [op_ids, up_ids, *concrete]
            with jax.ensure_compile_time_eval():
                picked = np.asarray(prim.bind(*map(jnp.asarray, call), **params))
            res = np.empty(operand.shape, dtype=object)
            for idx in np.ndindex(operand.shape):
                j = int(picked[idx])
                res[idx] = flat_op[j] if j < n_op else flat_up[j - n_op]
            results.append(res)
        return self._combine(clamped, combos, results)


FUNCTION_EQNS = 200  # sub-jaxprs at least this large become C functions


_SIZES: dict[int, tuple[Any, int]] = {}
_TEXTS: dict[int, tuple[Any, str]] = {}


def _text(jaxpr) -> str:
    """The printed jaxpr (structurally equal programs print alike), cached per object."""
    hit = _TEXTS.get(id(jaxpr))
    if hit is None or hit[0] is not jaxpr:
        hit = _TEXTS[id(jaxpr)] = (jaxpr, str(jaxpr))
    return hit[1]


def _size(jaxpr) -> int:
    """Equations of a jaxpr, its sub-jaxprs included (cached per object)."""
    hit = _SIZES.get(id(jaxpr))
    if hit is not None and hit[0] is jaxpr:
        return hit[1]
    n = _count_eqns(jaxpr)
    _SIZES[id(jaxpr)] = (jaxpr, n)
    return n


def _count_eqns(jaxpr) -> int:
    n = 0
    for eqn in jaxpr.eqns:
        n += 1
        for value in eqn.params.values():
            for sub in value if isinstance(value, tuple | list) else (value,):
                inner = getattr(sub, "jaxpr", sub)
                if hasattr(inner, "eqns"):
                    n += _size(inner)
    return n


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


def _same_constant(a, b) -> bool:
    """Known and bit for bit equal (so −0.0 differs from 0.0)."""
    if not (is_concrete(a) and is_concrete(b)):
        return False
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.tobytes() == b.tobytes()


def _consts_key(consts) -> tuple:
    return tuple((np.asarray(c).dtype.str, np.shape(c), np.asarray(c).tobytes()) for c in consts)


def _all_concrete(arrs: list[np.ndarray]) -> bool:
    return all(is_concrete(e) for a in arrs for e in a.reshape(-1))


def _concrete(entries: np.ndarray) -> np.ndarray:
    if entries.size == 0:
        return np.zeros(entries.shape, np.int64)
    dtype = np.asarray(entries.reshape(-1)[0]).dtype
    return np.array([np.asarray(e) for e in entries.reshape(-1)], dtype=dtype).reshape(
        entries.shape
    )


@dataclass(frozen=True)
class Kernel:
    """The C source of one program and the layout of its arguments and results."""

    source: str
    inputs: tuple[tuple[tuple[int, ...], str], ...]  # (shape, dtype) per flat input
    outputs: tuple[tuple[tuple[int, ...], str], ...]
    in_tree: Any
    out_tree: Any
    name: str = "kernel"


def c_kernel(fn: Callable, *example_args, functions: bool = True) -> Kernel:
    """``fn`` (one run, pytrees of arrays) as a C function over blocks of ``LANES`` runs.

    The C signature is ``void kernel(long long begin, long long end, long long stride,
    void **in, void **out)``: input/output ``k`` entry ``e`` of run ``b`` is at
    ``((T *) in[k])[e * stride + b]``, ``T`` being ``double`` or ``long long``; runs
    ``begin ≤ b < end`` are computed, ``begin`` and ``end`` multiples of ``LANES``.
    ``functions``: large sub-programs called several times (an RK4 step's four right-hand
    sides) become one C function each: half the code and half the compile time, ≈ 4 % slower
    per step; inlined (``False``) for batches, where throughput counts. Both round the same.
    Raises :class:`NotUnrollableError` while tracing when a primitive has no C rule.
    """
    leaves, in_tree = jax.tree.flatten(example_args)
    avals = [jax.ShapeDtypeStruct(np.shape(x), jnp.result_type(x)) for x in leaves]
    closed, out_shape = jax.make_jaxpr(
        lambda *xs: fn(*jax.tree.unflatten(in_tree, xs)), return_shape=True
    )(*avals)
    em = Emitter(functions=functions)
    try:
        return _emit_kernel(em, closed, out_shape, avals, in_tree)
    finally:  # the caches hold the traced program: let it go
        _SIZES.clear()
        _TEXTS.clear()


def _emit_kernel(em: Emitter, closed, out_shape, avals, in_tree) -> Kernel:
    args = []
    for k, aval in enumerate(avals):
        kind = _kind(aval.dtype)
        load = "ldd((const double *)" if kind == "d" else "ldl((const long long *)"
        arr = np.empty(aval.shape, dtype=object)
        for e, idx in enumerate(np.ndindex(aval.shape)):
            expr = f"{load}in[{k}] + {e} * stride + b)"
            arr[idx] = Sym(em.fresh(kind, expr, prefix=f"i{k}_").name, kind, expr)
        args.append(arr)
    outs = em.run(closed.jaxpr, list(closed.consts), args)
    for k, (arr, aval) in enumerate(zip(outs, closed.out_avals, strict=True)):
        kind = _kind(aval.dtype)
        store, ctype = ("std_", "double") if kind == "d" else ("stl", "long long")
        for e, idx in enumerate(np.ndindex(aval.shape)):
            value = em.ref(arr[idx], kind)
            if kind == "b":
                value = f"({value} & bl(1))"
            em.line(f"{store}(({ctype} *)out[{k}] + {e} * stride + b, {value});")
    decls = [f"vd _ZGVdN4{'v' * n}_{f}({', '.join(['vd'] * n)});" for f, n in sorted(em.mvec)]
    decls += [f"LANEWISE1(lanewise_{f}, {f})" for f in sorted(em.scalar)]
    body = "\n".join(em.lines)
    source = (
        "\n"
        + PRELUDE
        + "\n".join(decls)
        + "\n"
        + "\n".join(em.definitions)
        + "\nvoid kernel(long long begin, long long end, long long stride, void **in, void **out)"
        + "\n{\n unsigned int csr = __builtin_ia32_stmxcsr();"
        + "\n __builtin_ia32_ldmxcsr(csr | FLUSH_SUBNORMALS);"
        + "\n for (long long b = begin; b < end; b += LANES) {\n"
        + body
        + "\n }\n __builtin_ia32_ldmxcsr(csr);\n}\n"
    )
    return Kernel(
        source=source,
        inputs=tuple((tuple(a.shape), np.dtype(a.dtype).str) for a in avals),
        outputs=tuple((tuple(a.shape), np.dtype(a.dtype).str) for a in closed.out_avals),
        in_tree=in_tree,
        out_tree=jax.tree.structure(out_shape),
    )


__all__ = ["LANES", "Kernel", "NotUnrollableError", "c_kernel"]
