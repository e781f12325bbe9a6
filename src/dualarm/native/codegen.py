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

Here: the emitter's core (statements, the dispatch of primitives and equations) and
:func:`c_kernel`. The rules are beside it: one entry of a primitive in
:mod:`~dualarm.native.arithmetic` and :mod:`~dualarm.native.math_functions` (a table,
:mod:`~dualarm.native.rules`), loops, branches and C functions in
:mod:`~dualarm.native.control_flow`, run-time indices in :mod:`~dualarm.native.indexing`;
the C every kernel starts with in ``prelude.h``.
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

# the rules' modules fill the table when imported
from dualarm.native import arithmetic, math_functions  # noqa: F401
from dualarm.native.control_flow import ProgramCache, call_function, cond, while_loop
from dualarm.native.elementwise import NotUnrollableError, Unroller, is_concrete
from dualarm.native.indexing import all_concrete, arg_extreme, dynamic_move, dynamic_write
from dualarm.native.rules import ENTRY_RULES, RULES, Operation
from dualarm.native.symbols import Sym, c_kind, literal

LANES = 4  # doubles per AVX2 vector
FUNCTION_EQNS = 200  # sub-jaxprs at least this large become C functions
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
        self.programs: ProgramCache = parent.programs if parent else ProgramCache()

    def child(self) -> Emitter:
        """An emitter for the body of a C function this program calls (names, declarations
        and functions shared with this one)."""
        return Emitter(parent=self)

    # -- statements -----------------------------------------------------------------------
    def number(self) -> int:
        """A number no other C name of this kernel has."""
        return next(self._count)

    def fresh(self, kind: str, expr: str, prefix: str = "v") -> Sym:
        sym = Sym(f"{prefix}{self.number()}", kind)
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
        return literal(x, kind)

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
        return c_kind(np.asarray(args[0]).dtype)

    def operation(self, name: str, args: list, params: dict) -> Sym:
        """One C statement for ``name`` on one entry of each operand, by the rules' table."""
        on_entries = ENTRY_RULES.get(name)
        if on_entries is not None:
            return on_entries(self, args, params)
        k = self.kind_of(args)
        r = [self.ref(a, k) for a in args]
        emit = RULES.get((name, k))
        if emit is None:
            if k != "d":
                raise NotUnrollableError(f"{name} on integers")
            raise NotUnrollableError(f"no C rule for the primitive {name!r}")
        return emit(self, Operation(name, args, r, k, params))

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
            return while_loop(self, eqn.params, ins)
        if name == "cond":
            return cond(self, eqn.params, ins)
        if name in ("argmax", "argmin"):
            return [arg_extreme(self, name, ins[0], eqn.params, eqn.outvars[0].aval)]
        if name in ("custom_vmap_call", "jit", "pjit"):
            sub = eqn.params["call"] if name == "custom_vmap_call" else eqn.params["jaxpr"]
            if self.use_functions and self.programs.size(sub.jaxpr) >= FUNCTION_EQNS:
                return call_function(self, sub, ins)
            return self.closed(sub, ins)
        if name in ("gather", "dynamic_slice") and not all_concrete(ins[1:]):
            return [dynamic_move(self, eqn, ins)]
        if name in ("scatter", "dynamic_update_slice"):  # known indices: one case
            return [dynamic_write(self, eqn, ins)]
        return super().eqn(eqn, ins)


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
    outs = em.run(closed.jaxpr, list(closed.consts), _load_inputs(em, avals))
    _store_outputs(em, outs, closed.out_avals)
    return Kernel(
        source=_source(em),
        inputs=tuple((tuple(a.shape), np.dtype(a.dtype).str) for a in avals),
        outputs=tuple((tuple(a.shape), np.dtype(a.dtype).str) for a in closed.out_avals),
        in_tree=in_tree,
        out_tree=jax.tree.structure(out_shape),
    )


def _load_inputs(em: Emitter, avals) -> list[np.ndarray]:
    """The kernel's inputs as entries, each loaded once for the block of runs."""
    args = []
    for k, aval in enumerate(avals):
        kind = c_kind(aval.dtype)
        load = "ldd((const double *)" if kind == "d" else "ldl((const long long *)"
        arr = np.empty(aval.shape, dtype=object)
        for e, idx in enumerate(np.ndindex(aval.shape)):
            expr = f"{load}in[{k}] + {e} * stride + b)"
            arr[idx] = Sym(em.fresh(kind, expr, prefix=f"i{k}_").name, kind, expr)
        args.append(arr)
    return args


def _store_outputs(em: Emitter, outs: list[np.ndarray], out_avals) -> None:
    for k, (arr, aval) in enumerate(zip(outs, out_avals, strict=True)):
        kind = c_kind(aval.dtype)
        store, ctype = ("std_", "double") if kind == "d" else ("stl", "long long")
        for e, idx in enumerate(np.ndindex(aval.shape)):
            value = em.ref(arr[idx], kind)
            if kind == "b":
                value = f"({value} & bl(1))"
            em.line(f"{store}(({ctype} *)out[{k}] + {e} * stride + b, {value});")


def _source(em: Emitter) -> str:
    """The whole C file: the prelude, the vector math used, the functions, the kernel."""
    decls = [f"vd _ZGVdN4{'v' * n}_{f}({', '.join(['vd'] * n)});" for f, n in sorted(em.mvec)]
    decls += [f"LANEWISE1(lanewise_{f}, {f})" for f in sorted(em.scalar)]
    body = "\n".join(em.lines)
    return (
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


__all__ = ["LANES", "Kernel", "NotUnrollableError", "c_kernel"]
