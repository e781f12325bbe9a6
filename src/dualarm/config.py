"""dualarm's process-wide JAX settings, applied by one explicit, idempotent call: :func:`configure`.

Importing dualarm changes nothing in the process. The command line calls :func:`configure`
first; every public entry point that computes applies the same settings silently before it
runs (:func:`apply_settings`, or the decorator :func:`computes_in_float64`):
:func:`dualarm.simulate`, the sweeps (:func:`dualarm.sweep.run.run_sweep`, a Dask worker's
chunk), :func:`dualarm.end_effectors.batch.run_batch`, the field pictures, the robots' kinematics
(``Chain``) and the closed loop (``LoopProblem``, ``plan_robot``, ``drive``, the random arm
starts), so each computes in float64 whatever the caller did first. The test suite calls
:func:`configure` in ``tests/conftest.py``. A program that uses the lower layers directly
(fields, laws, solvers) calls ``dualarm.configure()`` first.

What it sets, for the whole process (JAX has no narrower scope for these):

* **float64** (``jax_enable_x64``): the thesis's fields at large k need it.
* **Reproducible arithmetic**: XLA's CPU compiler contracts ``a·b + c`` into fused
  multiply-adds wherever the instruction set has them, and *where* it does depends on the vector
  width and the fusion it chose, so the same run computed in a batch of 4 and in a batch of 64
  rounds differently. The first law's switching amplifies one rounding to 1e-3 m within 3000
  steps (measured, fig4_first). Capping the instruction set at AVX (no FMA) makes every lane of
  every batch size round identically: a sweep row then does not depend on its chunk, its worker
  or its padding, and ``dualarm run --evaluation elementwise`` replays it bit for bit. Measured
  cost on this project's 2-core AVX-512 machine: +3 % per single-run step, none measurable for
  batches (docs/scale.md). ``DUALARM_NATIVE_ISA=1``, or an ``xla_cpu_max_isa`` of your own in
  ``XLA_FLAGS``, keeps XLA's default. XLA reads ``XLA_FLAGS`` when JAX starts its CPU backend
  (the first computation, not ``import jax``): configure() adds the cap only before that, and
  warns (once) when called too late; :func:`reproducible_isa` then says False.
* **The persistent compilation caches** (``compilation_cache=True`` or a path; the command line
  asks for them): JAX's, and beside it dualarm's executables and generated C.
"""

from __future__ import annotations

import functools
import os
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import ParamSpec, TypeVar

import jax

# JAX 0.10 has no public query for "has a backend started"; pinned in pyproject (<0.11)
from jax._src import xla_bridge

REPRODUCIBLE_ISA_FLAG = "--xla_cpu_max_isa=AVX"

_isa_decided = False
P = ParamSpec("P")
R = TypeVar("R")


def configure(*, compilation_cache: bool | str | os.PathLike[str] = False) -> Path | None:
    """Apply dualarm's JAX settings to this process (idempotent; cheap after the first call).

    Warns when JAX's CPU backend started before the first call (the instruction-set cap can no
    longer apply; float64 still does). ``compilation_cache``: also turn on the persistent
    caches, in the given directory or (``True``) in ``$DUALARM_CACHE_DIR`` or
    ``~/.cache/dualarm/jax``; returns that directory (``None`` when not asked). Raises
    ``OSError`` when the directory cannot be made.
    """
    apply_settings(warn=True)
    if compilation_cache is False:
        return None
    return enable_compilation_cache(None if compilation_cache is True else compilation_cache)


def apply_settings(*, warn: bool = False) -> None:
    """float64 on (again, if the caller turned it off since), and the instruction-set cap the
    first time, while it can still apply; ``warn``: say so when it no longer can."""
    global _isa_decided
    if not _isa_decided:
        _cap_isa(warn)
        _isa_decided = True
    if not jax.config.read("jax_enable_x64"):
        jax.config.update("jax_enable_x64", True)


def computes_in_float64(fn: Callable[P, R]) -> Callable[P, R]:
    """Decorator of every public entry point that computes: :func:`apply_settings` first, so
    the result is float64 whatever the caller did before (imported JAX, computed with it,
    turned x64 off), with no warning (a too-late instruction-set cap shows in
    :func:`reproducible_isa`)."""

    @functools.wraps(fn)
    def in_float64(*args: P.args, **kwargs: P.kwargs) -> R:
        apply_settings()
        return fn(*args, **kwargs)

    return in_float64


def _cap_isa(warn: bool) -> None:
    flags = os.environ.get("XLA_FLAGS", "")
    if os.environ.get("DUALARM_NATIVE_ISA") == "1" or "xla_cpu_max_isa" in flags:
        return
    if xla_bridge.backends_are_initialized():  # too late: XLA has read its flags
        if warn:
            warnings.warn(
                "dualarm.configure() ran after JAX started its CPU backend: XLA keeps its "
                "default instruction set, so batched and single runs may round differently "
                "(call dualarm.configure() before any JAX computation)",
                RuntimeWarning,
                stacklevel=4,
            )
        return
    os.environ["XLA_FLAGS"] = f"{flags} {REPRODUCIBLE_ISA_FLAG}".strip()


def reproducible_isa() -> bool:
    """Whether this process's XLA CPU backend runs with the reproducible instruction set."""
    return REPRODUCIBLE_ISA_FLAG in os.environ.get("XLA_FLAGS", "").split()


def cache_directory(path: str | os.PathLike[str] | None = None) -> Path:
    """Where the persistent caches live: ``path``, ``$DUALARM_CACHE_DIR`` or
    ``~/.cache/dualarm/jax``."""
    default: str | Path = os.environ.get("DUALARM_CACHE_DIR", Path.home() / ".cache/dualarm/jax")
    return Path(path or default)


def enable_compilation_cache(path: str | os.PathLike[str] | None = None) -> Path:
    """Turn on JAX's persistent compilation cache (and so dualarm's, which live beside it).

    The cache lives in ``$DUALARM_CACHE_DIR`` or ``~/.cache/dualarm/jax`` unless ``path`` is given.
    """
    target = cache_directory(path)
    target.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(target))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)
    return target
