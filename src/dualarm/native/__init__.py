"""Batches of runs as generated, compiled C: the JAX program's jaxpr translated to one fused
vector loop per block of runs (:mod:`~dualarm.native.codegen`), compiled by the system's C
compiler and cached on disk (:mod:`~dualarm.native.build`). The generator is the entry-by-entry
interpreter of :mod:`~dualarm.native.elementwise` (XLA's batches run it too) on symbolic entries."""

from dualarm.native.build import (
    NativeUnavailableError,
    native,
    output_shapes,
    preferred,
    unavailable_reason,
)
from dualarm.native.codegen import LANES, c_kernel

__all__ = [
    "LANES", "NativeUnavailableError", "c_kernel", "native", "output_shapes", "preferred",
    "unavailable_reason",
]  # fmt: skip
