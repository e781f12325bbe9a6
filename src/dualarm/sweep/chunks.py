"""One chunk of a sweep: validate its rows, run them as one ``vmap``-batched computation.

A chunk is the unit of work of every executor (in-process or a Dask task), so
:func:`run_chunk` takes and returns plain, picklable data. Chunks are padded to a fixed size
with copies of a valid row: every chunk then has the same shapes and the batched code compiles
once per sweep (and once per machine with the persistent cache).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dualarm.config import apply_settings, enable_compilation_cache
from dualarm.driver import BatchInterrupted
from dualarm.errors import ScenarioError
from dualarm.plugins import load_plugin_file
from dualarm.scenario_kind import DEFAULT_KIND, kind_named, load_scenario

INVALID = -1  # status of a row whose scenario failed validation (it is not run)


@dataclass(frozen=True)
class ChunkTask:
    """Everything a worker needs: the base scenario (raw TOML dict) and this chunk's rows."""

    base: dict[str, Any]
    rows: list[dict[str, Any]]
    law: str | None = None
    chunk_size: int = 64
    index: int = 0  # position of the chunk in the sweep
    options: dict[str, Any] = field(default_factory=dict)


def _validate(task: ChunkTask):
    scenarios, messages = [], []
    for row in task.rows:
        try:
            scenarios.append(load_scenario(task.base, row))
            messages.append("")
        except ScenarioError as exc:
            scenarios.append(None)
            messages.append(str(exc))
    return scenarios, messages


def run_chunk(task: ChunkTask) -> dict[str, Any]:
    """Outcome of every row of the chunk (invalid rows get status −1 and their message)."""
    # a Dask worker's entry point; it shares the caller's compilation cache
    apply_settings()
    for plugin in task.options.get("plugins", ()):
        load_plugin_file(plugin)
    if task.options.get("cache_dir"):
        enable_compilation_cache(task.options["cache_dir"])
    scenarios, messages = _validate(task)
    kind = task.base.get("kind", DEFAULT_KIND)
    n = len(task.rows)
    if all(s is None for s in scenarios):
        return {"status": np.full(n, INVALID), "message": messages, "kind": kind}
    if len(task.rows) > task.chunk_size:
        raise ValueError("a chunk holds more rows than its chunk_size")
    try:
        out = kind_named(kind).sweep_rows(scenarios, task.chunk_size, task.law, task.options)
    except BatchInterrupted as stop:  # some rows ended before the interrupt: keep them
        raise BatchInterrupted(_chunk_result(stop.result, scenarios, messages, kind)) from None
    return _chunk_result(out, scenarios, messages, kind)


def _chunk_result(out: dict, scenarios: list, messages: list[str], kind: str) -> dict[str, Any]:
    """The kind's rows of a chunk, cut to its own rows (no padding), invalid rows marked."""
    n = len(scenarios)
    valid = np.array([s is not None for s in scenarios])
    result: dict[str, Any] = {"kind": kind, "message": messages}
    for key, value in out.items():
        value = np.asarray(value)[:n]
        if key == "status":
            value = np.where(valid, value, INVALID)
        elif np.issubdtype(value.dtype, np.floating):
            value = np.where(valid.reshape((-1,) + (1,) * (value.ndim - 1)), value, np.nan)
        elif value.dtype == bool:
            value = value & valid
        elif value.dtype == object:
            value = np.where(valid, value, "")
        result[key] = value
    return result
