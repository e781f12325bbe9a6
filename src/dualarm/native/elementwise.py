"""Run a small-array JAX function as one elementwise program over a batch.

The fields and laws are written once, on arrays with an agent axis: ``P`` is (N, 3), sums run
over agents, obstacles and edges. For a few agents that style is slow on a CPU, in both
directions: one run executes dozens of tiny XLA kernels per step, and a ``vmap``-ed batch puts
the batch on the major axis, so every kernel loops over rows of 2 or 3 numbers that do not
vectorise.

:func:`unrolled` takes such a function and evaluates its jaxpr *element by element*: every
array of the original program becomes a NumPy object array of its own shape, each entry one
JAX value of the batch shape (``()`` for one run, ``(B,)`` for a batch). Elementwise
primitives apply entry by entry; reductions, dots and scatter-adds become explicit sums;
slicing, broadcasting, gathers and reshapes only move entries (they are evaluated on an array
of entry numbers, so their semantics are JAX's own). What remains is a purely elementwise
program on batch-shaped arrays, which XLA fuses into a few kernels, each a contiguous,
vectorised loop over the batch.

Values known at trace time (constants, iota, closed-over structure such as formation edge
indices) stay concrete and are folded, so the indices of gathers must be concrete. A primitive
without a rule here (loops, sorts, data-dependent gathers) raises :class:`NotUnrollableError`;
callers fall back to the array code. The equations are unchanged: the same jaxpr, the same
primitives, only a different order of evaluation (sums are taken left to right, so results
agree with the array code to round-off).
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jax.extend import core as jcore

from dualarm.fallback import warn_fallback


class NotUnrollableError(NotImplementedError):
    """The function uses a primitive this interpreter cannot unroll."""


# Primitives that act entry by entry on operands of one shape.
_ELEMENTWISE = {
    p.name
    for p in (
        lax.abs_p, lax.acos_p, lax.add_p, lax.and_p, lax.asin_p, lax.atan2_p, lax.atan_p,
        lax.bitcast_convert_type_p, lax.cbrt_p, lax.ceil_p, lax.convert_element_type_p,
        lax.copy_p, lax.cos_p, lax.cosh_p, lax.div_p, lax.eq_p, lax.erf_p, lax.exp2_p,
        lax.exp_p, lax.expm1_p, lax.floor_p, lax.ge_p, lax.gt_p, lax.integer_pow_p,
        lax.is_finite_p, lax.le_p, lax.log1p_p, lax.log_p, lax.logistic_p, lax.lt_p,
        lax.max_p, lax.min_p, lax.mul_p, lax.ne_p, lax.neg_p, lax.nextafter_p, lax.not_p,
        lax.or_p, lax.pow_p, lax.reduce_precision_p, lax.rem_p, lax.round_p, lax.rsqrt_p,
        lax.select_n_p, lax.shift_left_p, lax.shift_right_arithmetic_p,
        lax.shift_right_logical_p, lax.sign_p, lax.sin_p, lax.sinh_p, lax.sqrt_p,
        lax.square_p, lax.sub_p, lax.tan_p, lax.tanh_p, lax.xor_p, lax.stop_gradient_p,
        lax.clamp_p,
    )
}  # fmt: skip

# Primitives that only move entries: evaluated on an array of entry numbers.
_MOVES = {
    p.name
    for p in (
        lax.broadcast_in_dim_p, lax.reshape_p, lax.squeeze_p, lax.slice_p, lax.transpose_p,
        lax.rev_p, lax.gather_p, lax.dynamic_slice_p, lax.tile_p,
    )
}  # fmt: skip

_REDUCTIONS = {
    lax.reduce_sum_p.name: lax.add_p,
    lax.reduce_prod_p.name: lax.mul_p,
    lax.reduce_max_p.name: lax.max_p,
    lax.reduce_min_p.name: lax.min_p,
    lax.reduce_and_p.name: lax.and_p,
    lax.reduce_or_p.name: lax.or_p,
}


def is_concrete(x: Any) -> bool:
    return isinstance(x, np.ndarray | np.generic)


class Unroller:
    """Evaluates one jaxpr entry by entry for one batch shape."""

    def __init__(self, batch_shape: tuple[int, ...]):
        self.batch_shape = batch_shape

    # -- one entry ------------------------------------------------------------------------
    def lift(self, x, dtype) -> jax.Array:
        if is_concrete(x):
            return jnp.broadcast_to(np.asarray(x, dtype), self.batch_shape)
        return x

    def apply(self, prim, args: list, params: dict):
        """``prim`` on one entry of each operand; folded when every operand is concrete."""
        if all(is_concrete(a) for a in args):
            folded = _fold_exactly(prim.name, args, params)
            if folded is not None:
                return folded
            with jax.ensure_compile_time_eval():
                out = prim.bind(*(jnp.asarray(a) for a in args), **params)
            return np.asarray(out)
        if prim is lax.select_n_p and is_concrete(args[0]):
            return args[1 + int(args[0])]
        shapes = {getattr(a, "shape", ()) for a in args if not is_concrete(a)}
        shape = max(shapes, key=len)
        lifted = [
            jnp.broadcast_to(np.asarray(a), shape)
            if is_concrete(a)
            else (a if a.shape == shape else jnp.broadcast_to(a, shape))
            for a in args
        ]
        return prim.bind(*lifted, **params)

    # -- whole arrays ---------------------------------------------------------------------
    def elementwise(self, prim, operands: list[np.ndarray], params, out_aval) -> np.ndarray:
        shape = out_aval.shape
        ops = [np.broadcast_to(o, shape) if o.shape != shape else o for o in operands]
        out = np.empty(shape, dtype=object)
        for idx in np.ndindex(shape):
            out[idx] = self.apply(prim, [o[idx] for o in ops], params)
        return out

    def move(self, prim, operands: list[np.ndarray], params, out_aval) -> np.ndarray:
        source = operands[0]
        moved = _move_with_numpy(prim.name, source, params)
        if moved is not None:
            return moved
        ids = np.arange(source.size, dtype=np.int64).reshape(source.shape)
        others = [_concrete_array(o, prim.name) for o in operands[1:]]
        params_fill = params.get("fill_value") if prim is lax.gather_p else None
        if prim is lax.gather_p:
            params = dict(params, fill_value=-1)
        with jax.ensure_compile_time_eval():
            picked = np.asarray(prim.bind(jnp.asarray(ids), *map(jnp.asarray, others), **params))
        flat = source.reshape(-1)
        out = np.empty(picked.shape, dtype=object)
        for idx in np.ndindex(picked.shape):
            j = int(picked[idx])
            if 0 <= j < flat.size:
                out[idx] = flat[j]
            else:  # a gather out of bounds in "fill" mode
                out[idx] = _gather_fill(params_fill, out_aval.dtype)
        return out

    def reduce(self, binop, operand: np.ndarray, axes, out_aval) -> np.ndarray:
        kept = [d for d in range(operand.ndim) if d not in axes]
        moved = np.transpose(operand, kept + list(axes))
        reduced = int(np.prod([operand.shape[d] for d in axes]))  # explicit: sizes may be 0
        moved = moved.reshape(tuple(operand.shape[d] for d in kept) + (reduced,))
        out = np.empty(out_aval.shape, dtype=object)
        init = _identity(binop, out_aval.dtype)
        for idx in np.ndindex(out_aval.shape):
            terms = moved[idx]
            if len(terms) == 1:  # XLA turns a reduction of one element into that element
                out[idx] = terms[0]
                continue
            # from the identity, left to right, as XLA does: 0 + (−0) = +0, not −0
            out[idx] = functools.reduce(lambda a, b: self.apply(binop, [a, b], {}), terms, init)
        return out

    def dot(self, lhs: np.ndarray, rhs: np.ndarray, params, out_aval) -> np.ndarray:
        (lc, rc), (lb, rb) = params["dimension_numbers"]
        lf = [d for d in range(lhs.ndim) if d not in lc and d not in lb]
        rf = [d for d in range(rhs.ndim) if d not in rc and d not in rb]
        lhs_t = np.transpose(lhs, list(lb) + lf + list(lc))
        rhs_t = np.transpose(rhs, list(rb) + rf + list(rc))
        nb, nl = len(lb), len(lf)
        out = np.empty(out_aval.shape, dtype=object)
        dtype = out_aval.dtype
        for idx in np.ndindex(out_aval.shape):
            b, i, j = idx[:nb], idx[nb : nb + nl], idx[nb + nl :]
            # with no contracted axes an entry is one scalar, not an array of terms
            a_row = np.asarray(lhs_t[b + i], dtype=object).reshape(-1)
            b_row = np.asarray(rhs_t[b + j], dtype=object).reshape(-1)
            terms = [self.apply(lax.mul_p, [x, y], {}) for x, y in zip(a_row, b_row, strict=True)]
            out[idx] = (
                functools.reduce(lambda s, t: self.apply(lax.add_p, [s, t], {}), terms)
                if terms
                else np.zeros((), dtype)
            )
        return out

    def scatter_add(self, operand, indices, updates, params, out_aval) -> np.ndarray:
        idx_c = _concrete_array(indices, "scatter-add")
        out = operand.copy()
        flat_out = out.reshape(-1)
        flat_up = updates.reshape(-1)
        targets = _scatter_add_targets(operand.shape, idx_c, updates.shape, params, out_aval.dtype)
        for j, u in targets:
            flat_out[j] = self.apply(lax.add_p, [flat_out[j], flat_up[u]], {})
        return out

    # -- a jaxpr --------------------------------------------------------------------------
    def run(self, jaxpr, consts: list, args: list[np.ndarray]) -> list[np.ndarray]:
        env: dict = {}

        def read(v):
            if isinstance(v, jcore.Literal):
                # a literal's aval is a ShapedArray (AbstractValue has no dtype)
                return _entries_of_concrete(np.asarray(v.val, dtype=v.aval.dtype))  # type: ignore[attr-defined]
            return env[v]

        for v, c in zip(jaxpr.constvars, consts, strict=True):
            env[v] = c if isinstance(c, np.ndarray) and c.dtype == object else _entries(c)
        for v, a in zip(jaxpr.invars, args, strict=True):
            env[v] = a
        for eqn in jaxpr.eqns:
            ins = [read(v) for v in eqn.invars]
            outs = self.eqn(eqn, ins)
            for v, o in zip(eqn.outvars, outs, strict=True):
                env[v] = o
        return [read(v) for v in jaxpr.outvars]

    def eqn(self, eqn, ins: list[np.ndarray]) -> list[np.ndarray]:
        prim, params = eqn.primitive, eqn.params
        name = prim.name
        out_aval = eqn.outvars[0].aval
        if name in _ELEMENTWISE:
            return [self.elementwise(prim, ins, params, out_aval)]
        if name in _MOVES:
            return [self.move(prim, ins, params, out_aval)]
        if name in _REDUCTIONS:
            return [self.reduce(_REDUCTIONS[name], ins[0], tuple(params["axes"]), out_aval)]
        if name == "add_any":  # cotangents summed by jax.grad's transpose: an add
            return [self.elementwise(lax.add_p, ins, {}, out_aval)]
        if name == "concatenate":
            return [np.concatenate(ins, axis=params["dimension"])]
        if name == "stack":
            return [np.stack(ins, axis=params.get("axis", 0))]
        if name == "unstack":  # jnp.cross: the entries along an axis, one output each
            return list(np.moveaxis(ins[0], params["axis"], 0))
        if name == "split":
            cuts = np.cumsum(params["sizes"])[:-1]
            return list(np.split(ins[0], cuts, axis=params["axis"]))
        if name == "pad":
            return [self.pad(ins[0], ins[1], params["padding_config"])]
        if name == "iota":
            shape, dim = tuple(params["shape"]), params["dimension"]
            along = np.arange(shape[dim], dtype=params["dtype"])
            value = np.broadcast_to(
                along.reshape([-1 if d == dim else 1 for d in range(len(shape))]), shape
            )
            return [_entries_of_concrete(value)]
        if name == "dot_general":
            return [self.dot(ins[0], ins[1], params, out_aval)]
        if name == "scatter-add":
            return [self.scatter_add(ins[0], ins[1], ins[2], params, out_aval)]
        if name in ("jit", "pjit", "closed_call", "core_call", "remat", "checkpoint"):
            sub = params.get("jaxpr") or params.get("call_jaxpr")
            return self.closed(sub, ins)
        if name in ("custom_jvp_call", "custom_vjp_call", "custom_vjp_call_jaxpr"):
            sub = params.get("call_jaxpr") or params.get("fun_jaxpr")
            return self.closed(sub, ins)
        raise NotUnrollableError(f"no elementwise rule for the primitive {name!r}")

    def closed(self, sub, ins):
        if isinstance(sub, jcore.ClosedJaxpr):
            return self.run(sub.jaxpr, list(sub.consts), ins)
        return self.run(sub, [], ins)

    def pad(self, operand, pad_value, config) -> np.ndarray:
        if any(interior for _, _, interior in config) or any(
            lo < 0 or hi < 0 for lo, hi, _ in config
        ):
            raise NotUnrollableError("pad with interior or negative padding")
        # an object array of entries, padded with None (the stubs want a number)
        out = np.pad(operand, [(lo, hi) for lo, hi, _ in config], constant_values=None)  # type: ignore[call-overload]
        fill = pad_value.reshape(-1)[0]
        for idx in np.ndindex(out.shape):
            if out[idx] is None:
                out[idx] = fill
        return out


# Folded with NumPy, whose results are exactly XLA's here: IEEE-exact operations only (no
# transcendentals, whose XLA approximations differ from NumPy's; no integer division).
_EXACT_FOLDS = {
    "add": np.add, "sub": np.subtract, "mul": np.multiply, "neg": np.negative,
    "eq": np.equal, "ne": np.not_equal, "lt": np.less, "le": np.less_equal,
    "gt": np.greater, "ge": np.greater_equal, "and": np.bitwise_and, "or": np.bitwise_or,
    "not": np.invert, "sqrt": np.sqrt,
}  # fmt: skip


def _fold_exactly(name: str, args: list, params: dict | None = None) -> np.ndarray | None:
    if name == "select_n":
        which = np.asarray(args[0])
        cases = [np.asarray(a) for a in args[1:]]
        if which.dtype == np.bool_ or which.dtype.kind in "iu":
            return np.asarray(cases[int(which)])
        return None
    if name == "convert_element_type" and params is not None:
        return _convert_exactly(np.asarray(args[0]), np.dtype(params["new_dtype"]))
    if name in ("max", "min"):
        a, b = (np.asarray(x) for x in args)
        if a.dtype != b.dtype or (a.dtype.kind == "f" and a == b):  # ±0 and NaN: XLA's rule
            return None
        return np.asarray(np.maximum(a, b) if name == "max" else np.minimum(a, b))
    fn = _EXACT_FOLDS.get(name)
    if fn is None and not (name == "div" and np.asarray(args[0]).dtype.kind == "f"):
        return None
    arrays = [np.asarray(a) for a in args]
    if len({a.dtype for a in arrays}) != 1 or arrays[0].dtype.kind not in "biuf":
        return None
    if name == "sqrt" and arrays[0].dtype.kind != "f":
        return None
    with np.errstate(all="ignore"):
        out = np.divide(*arrays) if fn is None else fn(*arrays)
    return np.asarray(out)


def _convert_exactly(x: np.ndarray, new: np.dtype) -> np.ndarray | None:
    """A conversion whose value is certain: widening, bool ↔ number, integers to float64
    within 2^53, finite floats to integers within range (truncated, as XLA)."""
    old = x.dtype
    if old == new:
        return x
    if old == np.bool_:
        return np.asarray(x.astype(new))
    if new == np.bool_:
        return np.asarray(x != 0)
    if old.kind in "iu" and new.kind in "iu":
        info = np.iinfo(new)
        return np.asarray(x.astype(new)) if info.min <= int(x) <= info.max else None
    if old.kind in "iu" and new == np.float64:
        return np.asarray(x.astype(new)) if abs(int(x)) <= 2**53 else None
    if old.kind == "f" and new.kind in "iu":
        if not np.isfinite(x):
            return None
        info = np.iinfo(new)
        t = int(np.trunc(x))  # exact: compared as integers, not as floats
        return np.asarray(t, new) if info.min <= t <= info.max else None
    if old.kind == "f" and new == np.float64:
        return np.asarray(x.astype(new))  # widening is exact
    return None


def _move_with_numpy(name: str, source: np.ndarray, params) -> np.ndarray | None:
    """The moves whose meaning NumPy states exactly (no eager JAX call, no compile)."""
    if name == "broadcast_in_dim":
        shape, dims = tuple(params["shape"]), tuple(params["broadcast_dimensions"])
        expanded = source.reshape([source.shape[dims.index(d)] if d in dims else 1
                                   for d in range(len(shape))])  # fmt: skip
        return np.broadcast_to(expanded, shape).copy()
    if name == "reshape" and params.get("dimensions") is None:
        return source.reshape(tuple(params["new_sizes"]))
    if name == "squeeze":
        return source.reshape(
            [n for d, n in enumerate(source.shape) if d not in params["dimensions"]]
        )
    if name == "slice":
        strides = params["strides"] or (1,) * source.ndim
        return source[
            tuple(
                slice(a, b, c)
                for a, b, c in zip(
                    params["start_indices"], params["limit_indices"], strides, strict=True
                )
            )
        ]
    if name == "transpose":
        return np.transpose(source, params["permutation"])
    if name == "rev":
        return np.flip(source, axis=tuple(params["dimensions"]))
    return None


def _scatter_add_targets(shape, indices: np.ndarray, update_shape, params, dtype) -> list:
    """``(operand entry, update entry)`` pairs of a scatter-add with known indices, in update
    order. One eager call per chunk of updates: update entry ``u`` adds ``2^u`` in the
    operand's own type, and the sums are decoded bit by bit (52 updates a chunk in float64,
    bits − 2 in an integer type)."""
    dtype = np.dtype(dtype)
    if dtype.kind == "f" and dtype.itemsize == 8:
        width = 52
    elif dtype.kind in "iu":
        width = 8 * dtype.itemsize - 2
    else:
        raise NotUnrollableError(f"scatter-add on {dtype}")
    n_up = int(np.prod(update_shape))
    chunks = [range(a, min(a + width, n_up)) for a in range(0, n_up, width)]
    pairs = []
    for chunk in chunks:
        weights = np.zeros(n_up, dtype)
        weights[list(chunk)] = (2 ** np.arange(len(chunk), dtype=np.int64)).astype(dtype)
        with jax.ensure_compile_time_eval():
            sums = lax.scatter_add_p.bind(
                jnp.zeros(shape, dtype),
                jnp.asarray(indices),
                jnp.asarray(weights.reshape(update_shape)),
                **params,
            )
        sums = np.asarray(sums).reshape(-1)
        for j in np.flatnonzero(sums):
            bits = int(sums[j])
            pairs += [(int(j), chunk[b]) for b in range(len(chunk)) if bits >> b & 1]
    return sorted(pairs, key=lambda p: p[1])


def _gather_fill(fill, dtype) -> np.ndarray:
    """What a gather in "fill" mode gives out of bounds: its fill_value, or JAX's default
    (NaN; the most negative signed, the largest unsigned integer; True)."""
    dtype = np.dtype(dtype)
    if fill is not None:
        return np.asarray(fill, dtype)
    if dtype.kind == "f":
        return np.asarray(np.nan, dtype)
    if dtype == np.bool_:
        return np.asarray(True)
    info = np.iinfo(dtype)
    return np.asarray(info.min if dtype.kind == "i" else info.max, dtype)


def _identity(binop, dtype) -> np.ndarray:
    dtype = np.dtype(dtype)
    if binop is lax.add_p or binop is lax.or_p:
        return np.zeros((), dtype)
    if binop is lax.mul_p or binop is lax.and_p:
        return np.ones((), dtype)
    if dtype.kind == "f":
        return np.asarray(-np.inf if binop is lax.max_p else np.inf, dtype)
    info = np.iinfo(dtype)
    return np.asarray(info.min if binop is lax.max_p else info.max, dtype)


def _entries_of_concrete(value: np.ndarray) -> np.ndarray:
    out = np.empty(value.shape, dtype=object)
    for idx in np.ndindex(value.shape):
        out[idx] = np.asarray(value[idx], dtype=value.dtype)
    return out


def _entries(value) -> np.ndarray:
    """A concrete constant of the jaxpr as entries."""
    return _entries_of_concrete(np.asarray(value))


def _concrete_array(entries: np.ndarray, what: str) -> np.ndarray:
    if not all(is_concrete(e) for e in entries.reshape(-1)):
        raise NotUnrollableError(f"{what} needs indices known at trace time")
    if entries.size == 0:
        return np.zeros(entries.shape)
    dtype = np.asarray(entries.reshape(-1)[0]).dtype
    return np.array([np.asarray(e) for e in entries.reshape(-1)], dtype=dtype).reshape(
        entries.shape
    )


def unrolled(fn: Callable, *, batch_ndim: int = 0) -> Callable:
    """``fn`` evaluated entry by entry (see the module docstring).

    Every array argument of the returned function has ``fn``'s shape followed by
    ``batch_ndim`` batch axes (the same batch shape for all); so do the results. Arguments
    that are not JAX or NumPy arrays are passed to ``fn`` unchanged (static). Raises
    :class:`NotUnrollableError` while tracing when ``fn`` uses a primitive without a rule.
    """

    @functools.wraps(fn)
    def wrapped(*args):
        leaves, tree = jax.tree.flatten(args)
        is_array = [isinstance(x, jax.Array | np.ndarray) for x in leaves]
        arrays = [x for x, a in zip(leaves, is_array, strict=True) if a]
        batch_shape = tuple(arrays[0].shape[arrays[0].ndim - batch_ndim :]) if arrays else ()
        logical = [jax.ShapeDtypeStruct(x.shape[: x.ndim - batch_ndim], x.dtype) for x in arrays]
        for x in arrays:
            if tuple(x.shape[x.ndim - batch_ndim :]) != batch_shape:
                raise ValueError("every array argument needs the same trailing batch shape")

        def on_logical(*logical_arrays):
            it = iter(logical_arrays)
            full = [next(it) if a else x for x, a in zip(leaves, is_array, strict=True)]
            return fn(*jax.tree.unflatten(tree, full))

        closed, out_shapes = jax.make_jaxpr(on_logical, return_shape=True)(*logical)
        unroller = Unroller(batch_shape)
        entries = [_split(x, batch_ndim) for x in arrays]
        outs = unroller.run(closed.jaxpr, list(closed.consts), entries)
        results = [_join(o, a, unroller) for o, a in zip(outs, closed.out_avals, strict=True)]
        return jax.tree.unflatten(jax.tree.structure(out_shapes), results)

    return wrapped


def _split(x, batch_ndim: int) -> np.ndarray:
    """An array as entries of batch shape."""
    logical = x.shape[: x.ndim - batch_ndim]
    out = np.empty(logical, dtype=object)
    if isinstance(x, np.ndarray):
        x = jnp.asarray(x)
    flat = x.reshape((-1,) + x.shape[x.ndim - batch_ndim :]) if logical else x[None]
    for n, idx in enumerate(itertools.product(*map(range, logical))):
        out[idx] = flat[n]
    if not logical:
        out[()] = flat[0]
    return out


def _join(entries: np.ndarray, aval, unroller: Unroller) -> jax.Array:
    batch = unroller.batch_shape
    flat = [unroller.lift(e, aval.dtype).astype(aval.dtype) for e in entries.reshape(-1)]
    if not flat:
        return jnp.zeros(aval.shape + batch, aval.dtype)
    return jnp.stack(flat).reshape(aval.shape + batch)


def batch_minor(fn: Callable) -> Callable:
    """``fn`` unchanged, except under ``jax.vmap``: there it is :func:`unrolled` with the batch
    moved to the minor axis, so a batch of small systems runs as contiguous vector loops.

    ``fn`` takes and returns pytrees of arrays. If ``fn`` cannot be unrolled (see
    :class:`NotUnrollableError`) the batch is an ordinary ``vmap`` of ``fn``.
    """

    @jax.custom_batching.custom_vmap
    def wrapped(*args):
        return fn(*args)

    @wrapped.def_vmap
    def _rule(axis_size: int, in_batched, *args):
        def minor(x, batched):
            x = jnp.asarray(x)
            if batched:
                return jnp.moveaxis(x, 0, -1)
            return jnp.broadcast_to(x[..., None], x.shape + (axis_size,))

        try:
            moved = jax.tree.map(minor, args, tuple(in_batched))
            out = unrolled(fn, batch_ndim=1)(*moved)
            out = jax.tree.map(lambda y: jnp.moveaxis(y, -1, 0), out)
        except NotUnrollableError as exc:
            warn_fallback("XLA entry by entry", "XLA under a plain vmap", str(exc))
            axes = jax.tree.map(lambda b: 0 if b else None, tuple(in_batched))
            out = jax.vmap(fn, in_axes=axes)(*args)
        return out, jax.tree.map(lambda _: True, out)

    return wrapped
