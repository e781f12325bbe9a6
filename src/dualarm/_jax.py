"""JAX configuration shared by every module: float64, reproducible CPU arithmetic, and the
persistent compilation cache.

Reproducible arithmetic: XLA's CPU compiler contracts ``a·b + c`` into fused multiply-adds
wherever the instruction set has them, and *where* it does depends on the vector width and the
fusion it chose, so the same run computed in a batch of 4 and in a batch of 64 rounds
differently. The first law's switching amplifies one rounding to 1e-3 m within 3000 steps
(measured, fig4_first). Capping the instruction set at AVX (no FMA) makes every lane of every
batch size round identically: a sweep row then does not depend on its chunk, its worker or its
padding, and ``dualarm run --evaluation elementwise`` replays it bit for bit. Measured cost on
this project's 2-core AVX-512 machine: +3 % per single-run step, none measurable for batches
(docs/scale.md). ``DUALARM_NATIVE_ISA=1``, or an ``xla_cpu_max_isa`` of your own in
``XLA_FLAGS``, keeps XLA's default. The flag only acts if it is set before JAX starts its CPU
backend, i.e. when dualarm is imported before any JAX computation runs.
"""

from __future__ import annotations

import os
from pathlib import Path

REPRODUCIBLE_ISA_FLAG = "--xla_cpu_max_isa=AVX"
if os.environ.get("DUALARM_NATIVE_ISA") != "1" and "xla_cpu_max_isa" not in os.environ.get(
    "XLA_FLAGS", ""
):
    os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {REPRODUCIBLE_ISA_FLAG}".strip()

import jax  # noqa: E402  (after XLA_FLAGS)

jax.config.update("jax_enable_x64", True)


def reproducible_isa() -> bool:
    """Whether this process's XLA CPU backend runs with the reproducible instruction set."""
    return REPRODUCIBLE_ISA_FLAG in os.environ.get("XLA_FLAGS", "").split()


def enable_compilation_cache(path: str | os.PathLike[str] | None = None) -> Path:
    """Turn on JAX's persistent compilation cache (used by the command line).

    The cache lives in ``$DUALARM_CACHE_DIR`` or ``~/.cache/dualarm/jax`` unless ``path`` is given.
    """
    target = Path(path or os.environ.get("DUALARM_CACHE_DIR", Path.home() / ".cache/dualarm/jax"))
    target.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(target))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)
    return target
