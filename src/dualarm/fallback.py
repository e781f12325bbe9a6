"""Saying so when an evaluation cannot run here and a slower one computes instead.

The evaluations fall back in one direction: generated C (:mod:`dualarm.native`) → XLA entry by
entry (:mod:`dualarm.native.elementwise`) → XLA under a plain ``vmap``. Each step down is
correct (the same equations, agreeing to round-off) but slower, so it is never silent: the first
time a process takes a given step for a given reason it emits an
:class:`EvaluationFallbackWarning` (Python ``warnings``; filter it like any other) naming both
evaluations and the reason. The same step for the same reason warns once per process, not once
per run or sweep chunk.

Not a fallback, so not warned: choices made on purpose (``--evaluation array``, the array code
for large systems, XLA when JAX computes on an accelerator).
"""

from __future__ import annotations

import threading
import warnings


class EvaluationFallbackWarning(RuntimeWarning):
    """A faster evaluation could not run here; a slower one computed the result."""


_warned: set[tuple[str, str, str]] = set()
_lock = threading.Lock()


def warn_fallback(wanted: str, used: str, reason: str) -> None:
    """Warn (once per process for this ``wanted → used`` step and ``reason``) that ``used``
    computes because ``wanted`` cannot run: ``reason`` says why (one line)."""
    reason = " ".join(str(reason).split())[:300] or "no reason given"
    key = (wanted, used, reason)
    with _lock:
        if key in _warned:
            return
        _warned.add(key)
    warnings.warn(
        f"dualarm: {wanted} cannot run here ({reason}); computing with {used} instead "
        "(same equations, slower)",
        EvaluationFallbackWarning,
        stacklevel=3,
    )


def reset() -> None:
    """Forget which fallbacks were warned about (tests)."""
    with _lock:
        _warned.clear()
