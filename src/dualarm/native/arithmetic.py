"""C rules for arithmetic on one entry: + − × ÷, comparisons, bitwise operations, min/max,
copies, shifts, integer-only rules, conversions and selects.

Where C and XLA differ (integer division by 0, INT_MIN / −1, shifts by the type's width or
more, narrow integer types, NaN → integer) the C does what XLA does.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from dualarm.native.elementwise import NotUnrollableError
from dualarm.native.rules import INTEGERS, Operation, entry_rule, rule
from dualarm.native.symbols import Sym, c_kind, int_range, literal

if TYPE_CHECKING:
    from dualarm.native.codegen import Emitter

_ARITH = {"add": "+", "sub": "-", "mul": "*", "div": "/"}
_COMPARE = {"eq": "==", "ne": "!=", "lt": "<", "le": "<=", "gt": ">", "ge": ">="}
_BITWISE = {"and": "&", "or": "|", "xor": "^"}


def wrapped(em: Emitter, expr: str) -> Sym:
    """An integer result in int64 lanes, wrapped to the width of the equation's type
    (int32 arithmetic overflows as int32 does in XLA)."""
    value = em.fresh("l", expr)
    dt = em.dtype
    if dt is None or dt.kind not in "iu" or dt.itemsize == 8:
        return value
    bits = 8 * dt.itemsize
    if dt.kind == "i":
        return em.fresh("l", f"({value.name} << {64 - bits}) >> {64 - bits}")
    return em.fresh("l", f"{value.name} & bl({(1 << bits) - 1}LL)")


@rule(*_ARITH)
def arithmetic(em: Emitter, op: Operation) -> Sym:
    k, r = op.kind, op.refs
    if k == "b":
        raise NotUnrollableError(f"{op.name} on booleans")
    if k == "l" and op.name == "div":  # XLA: x / 0 = −1; never trap (inactive lanes too)
        safe = f"sell(({r[1]} == 0) | ({r[1]} == -1), bl(1), {r[1]})"
        return wrapped(
            em, f"sell({r[1]} == 0, bl(-1), sell({r[1]} == -1, -{r[0]}, {r[0]} / {safe}))"
        )
    if k == "l":
        return wrapped(em, f"{r[0]} {_ARITH[op.name]} {r[1]}")
    return em.fresh(k, f"{r[0]} {_ARITH[op.name]} {r[1]}")


@rule(*_COMPARE)
def compare(em: Emitter, op: Operation) -> Sym:
    r = op.refs
    if op.kind == "b":  # −1/0 masks order the wrong way round: compare as 1/0
        r = [f"({x} & bl(1))" for x in r]
    return em.fresh("b", f"{r[0]} {_COMPARE[op.name]} {r[1]}")


@rule(*_BITWISE)
def bitwise(em: Emitter, op: Operation) -> Sym:
    return em.fresh(op.kind, f"{op.refs[0]} {_BITWISE[op.name]} {op.refs[1]}")


@rule("not")
def bitwise_not(em: Emitter, op: Operation) -> Sym:
    return em.fresh(op.kind, f"~{op.refs[0]}")


@rule("neg")
def neg(em: Emitter, op: Operation) -> Sym:
    if op.kind == "l":
        return wrapped(em, f"-{op.refs[0]}")
    return em.fresh(op.kind, f"-{op.refs[0]}")


@rule("max", "min")
def extreme(em: Emitter, op: Operation) -> Sym:
    k, r = op.kind, op.refs
    fn = {"d": "v", "l": "l"}.get(k)
    if fn is None:
        return em.fresh(k, f"{r[0]} {'|' if op.name == 'max' else '&'} {r[1]}")
    return em.fresh(k, f"{fn}{op.name}({r[0]}, {r[1]})")


@rule("clamp")
def clamp(em: Emitter, op: Operation) -> Sym:  # clamp(lo, x, hi)
    lo = em.operation("max", [op.args[1], op.args[0]], {})
    return em.operation("min", [lo, op.args[2]], {})


@rule("copy", "stop_gradient", "copy_p")
def copy(em: Emitter, op: Operation) -> Sym:
    return op.args[0] if isinstance(op.args[0], Sym) else em.fresh(op.kind, op.refs[0])


@rule("reduce_precision")
def reduce_precision(em: Emitter, op: Operation) -> Sym:
    if (op.params["exponent_bits"], op.params["mantissa_bits"]) != (11, 52):
        raise NotUnrollableError("reduce_precision below float64")
    return copy(em, op)


@rule("bitcast_convert_type")
def bitcast(em: Emitter, op: Operation) -> Sym:
    new = c_kind(op.params["new_dtype"])
    if {op.kind, new} != {"d", "l"}:
        raise NotUnrollableError("bitcast other than float64 ↔ int64")
    return em.fresh(new, f"({'vd' if new == 'd' else 'vl'}){op.refs[0]}")


@rule("shift_left", "shift_right_arithmetic", "shift_right_logical")
def shift(em: Emitter, op: Operation) -> Sym:
    """XLA's shifts: an amount outside [0, bits) gives 0 (the sign for arithmetic right
    shifts), where C's is undefined; a logical shift sees the type's own width."""
    dt = em.dtype if em.dtype is not None and em.dtype.kind in "iu" else np.dtype(np.int64)
    bits = 8 * dt.itemsize
    a, n = op.refs
    out_of_range = f"(({n} < 0) | ({n} > {bits - 1}))"
    safe = f"sell({out_of_range}, bl(0), {n})"
    if op.name == "shift_left":
        value, overflow = f"{a} << {safe}", "bl(0)"
    elif op.name == "shift_right_arithmetic":
        value, overflow = f"{a} >> {safe}", f"{a} >> 63"
    else:
        unsigned = f"({a} & bl({(1 << bits) - 1}LL))" if bits < 64 else a
        value, overflow = f"(vl)((vu){unsigned} >> (vu){safe})", "bl(0)"
    return wrapped(em, f"sell({out_of_range}, {overflow}, {value})")


@rule("abs", kinds=INTEGERS)
def integer_abs(em: Emitter, op: Operation) -> Sym:
    r = op.refs
    return em.fresh(op.kind, f"sell({r[0]} < 0, -{r[0]}, {r[0]})")


@rule("rem", kinds=INTEGERS)
def integer_rem(em: Emitter, op: Operation) -> Sym:
    """XLA: x rem 0 = x, x rem −1 = 0 (C's INT_MIN % −1 traps)."""
    r = op.refs
    safe = f"sell(({r[1]} == 0) | ({r[1]} == -1), bl(1), {r[1]})"
    return em.fresh(
        op.kind, f"sell({r[1]} == 0, {r[0]}, sell({r[1]} == -1, bl(0), {r[0]} % {safe}))"
    )


@rule("sign", kinds=INTEGERS)
def integer_sign(em: Emitter, op: Operation) -> Sym:
    r = op.refs
    return em.fresh(op.kind, f"sell({r[0]} > 0, bl(1), sell({r[0]} < 0, bl(-1), bl(0)))")


@rule("integer_pow")
def integer_pow_rule(em: Emitter, op: Operation) -> Sym:
    return integer_pow(em, op.args[0], op.params["y"], op.kind)


def integer_pow(em: Emitter, x, y: int, kind: str) -> Sym:
    if y == 0:
        return em.fresh(kind, literal(1, kind))
    base, power, result = x, abs(y), None
    while power:  # square and multiply, as XLA expands integer_pow
        if power & 1:
            result = base if result is None else em.operation("mul", [result, base], {})
        power >>= 1
        if power:
            base = em.operation("mul", [base, base], {})
    if y < 0:
        result = em.operation("div", [np.asarray(1.0), result], {})
    return result if isinstance(result, Sym) else em.fresh(kind, em.ref(result, kind))


@entry_rule("convert_element_type")
def convert_element_type(em: Emitter, args: list, params: dict) -> Sym:
    return convert(em, args[0], c_kind(params["new_dtype"]))


def convert(em: Emitter, x, new: str) -> Sym:
    """``x`` as an entry of kind ``new``, converted as XLA converts."""
    old = em.kind_of([x])
    r = em.ref(x, old)
    if old == new == "l" and em.dtype is not None and em.dtype.itemsize < 8:
        return wrapped(em, r)  # to a narrower integer type: wrap, as XLA
    if old == new:
        return x if isinstance(x, Sym) else em.fresh(new, r)
    if old == "b":
        ones = f"({r} & bl(1))"
        return em.fresh(new, ones if new == "l" else f"__builtin_convertvector({ones}, vd)")
    if new == "b":
        zero = "bd(0.0)" if old == "d" else "bl(0)"
        return em.fresh("b", f"{r} != {zero}")
    if new == "d":
        return em.fresh("d", f"__builtin_convertvector({r}, vd)")
    if old == "d":  # XLA: NaN → 0, out of range → the type's limits
        lo, hi = int_range(em.dtype)
        inside = f"({r} >= bd({float(lo).hex()})) & ({r} < bd({float(hi + 1).hex()}))"
        value = f"__builtin_convertvector({r}, vl)"
        return em.fresh(
            "l",
            f"sell({r} != {r}, bl(0), sell({inside}, {value}, "
            f"sell({r} < bd(0.0), {literal(lo, 'l')}, {literal(hi, 'l')})))",
        )
    return wrapped(em, r)  # between integer types: wrap to the new width


@entry_rule("select_n")
def select_n_rule(em: Emitter, args: list, params: dict) -> Sym:
    return select_n(em, args)


def select_n(em: Emitter, args: list) -> Sym:
    """``args[1 + which]`` for ``which = args[0]`` (a mask, or an integer: one select per case)."""
    which, cases = args[0], args[1:]
    kind = em.kind_of(list(cases))
    sel = "seld" if kind == "d" else "sell"
    if len(cases) == 1:
        return cases[0] if isinstance(cases[0], Sym) else em.fresh(kind, em.ref(cases[0], kind))
    if isinstance(which, Sym) and which.kind == "b":
        masks = [which.name]
    else:
        masks = [em.operation("eq", [which, np.asarray(i)], {}).name for i in range(1, len(cases))]
    out = em.ref(cases[0], kind)
    for m, case in zip(masks, cases[1:], strict=True):
        out = f"{sel}({m}, {em.ref(case, kind)}, {out})"
    return em.fresh(kind, out)
