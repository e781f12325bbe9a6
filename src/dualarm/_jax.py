"""JAX configuration shared by every module: float64 and the persistent compilation cache."""

from __future__ import annotations

import os
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)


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
