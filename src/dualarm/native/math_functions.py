"""C rules for the floating-point functions of one entry: the prelude's vector helpers (√,
rounding, sign, fmod), glibc's vector math library (libmvec) and, lane by lane, libm.
(``integer_pow`` on floats is :mod:`~dualarm.native.arithmetic`'s rule for every kind.)"""

from __future__ import annotations

from typing import TYPE_CHECKING

from dualarm.native.rules import FLOATS, Operation, rule

if TYPE_CHECKING:
    from dualarm.native.codegen import Emitter
    from dualarm.native.symbols import Sym

# The prelude's own vector functions.
_PRELUDE1 = {
    "abs": "vabs", "sqrt": "vsqrt", "floor": "vfloor", "ceil": "vceil", "sign": "vsign",
}  # fmt: skip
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


@rule(*_PRELUDE1, kinds=FLOATS)
def prelude_function(em: Emitter, op: Operation) -> Sym:
    return em.fresh("d", f"{_PRELUDE1[op.name]}({op.refs[0]})")


@rule(*_MVEC1, kinds=FLOATS)
def mvec_function(em: Emitter, op: Operation) -> Sym:
    em.mvec.add((_MVEC1[op.name], 1))
    return em.fresh("d", f"_ZGVdN4v_{_MVEC1[op.name]}({op.refs[0]})")


@rule(*_MVEC2, kinds=FLOATS)
def mvec_function2(em: Emitter, op: Operation) -> Sym:
    em.mvec.add((_MVEC2[op.name], 2))
    return em.fresh("d", f"_ZGVdN4vv_{_MVEC2[op.name]}({op.refs[0]}, {op.refs[1]})")


@rule(*_SCALAR1, kinds=FLOATS)
def lanewise_function(em: Emitter, op: Operation) -> Sym:
    em.scalar.add(_SCALAR1[op.name])
    return em.fresh("d", f"lanewise_{_SCALAR1[op.name]}({op.refs[0]})")


@rule("rsqrt", kinds=FLOATS)
def rsqrt(em: Emitter, op: Operation) -> Sym:
    return em.fresh("d", f"bd(1.0) / vsqrt({op.refs[0]})")


@rule("square", kinds=FLOATS)
def square(em: Emitter, op: Operation) -> Sym:
    return em.fresh("d", f"{op.refs[0]} * {op.refs[0]}")


@rule("logistic", kinds=FLOATS)
def logistic(em: Emitter, op: Operation) -> Sym:
    em.mvec.add(("exp", 1))
    return em.fresh("d", f"bd(1.0) / (bd(1.0) + _ZGVdN4v_exp(-{op.refs[0]}))")


@rule("is_finite", kinds=FLOATS)
def is_finite(em: Emitter, op: Operation) -> Sym:
    return em.fresh("b", f"({op.refs[0]} - {op.refs[0]}) == bd(0.0)")


@rule("rem", kinds=FLOATS)
def rem(em: Emitter, op: Operation) -> Sym:
    return em.fresh("d", f"vfmod({op.refs[0]}, {op.refs[1]})")


@rule("round", kinds=FLOATS)
def round_(em: Emitter, op: Operation) -> Sym:
    even = int(op.params.get("rounding_method", 0)) == 1
    return em.fresh("d", f"{'vrint' if even else 'vround_away'}({op.refs[0]})")


@rule("nextafter", kinds=FLOATS)
def nextafter(em: Emitter, op: Operation) -> Sym:
    return em.fresh("d", f"vnextafter({op.refs[0]}, {op.refs[1]})")
