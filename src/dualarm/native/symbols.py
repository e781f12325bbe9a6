"""The values of generated C: symbolic entries (:class:`Sym`), the C kind of a dtype, literals."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dualarm.native.elementwise import NotUnrollableError


@dataclass(frozen=True, eq=False)
class Sym:
    """One entry of the program: a C variable holding ``LANES`` runs' values."""

    name: str
    kind: str  # "d" double, "l" int64, "b" boolean mask (−1 true, 0 false) stored as int64
    load: str | None = None  # for the kernel's inputs: the C expression that loads it

    @property
    def ctype(self) -> str:
        return "vd" if self.kind == "d" else "vl"


def c_kind(dtype) -> str:
    """The kind of C vector (see :attr:`Sym.kind`) that holds entries of ``dtype``."""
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


def int_range(dtype) -> tuple[int, int]:
    info = np.iinfo(dtype if dtype is not None and np.dtype(dtype).kind in "iu" else np.int64)
    return int(info.min), int(info.max)


def literal(value, kind: str) -> str:
    """A known value as a C vector of ``kind`` (floats in hexadecimal: exact)."""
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
