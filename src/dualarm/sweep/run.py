"""``run_sweep``: every combination of the varied keys, as chunked batched runs, in one table."""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from dualarm.config import apply_settings
from dualarm.end_effectors.batch import BATCH_EVALUATIONS
from dualarm.errors import ScenarioError
from dualarm.extras import require
from dualarm.laws.registry import Law, law_name_of
from dualarm.plugins import plugin_files
from dualarm.scenario_files import apply_overrides, load_raw
from dualarm.scenario_kind import ScenarioKind, build_scenario, kind_of, load_scenario
from dualarm.sweep.axes import Axis, check_random_starts, grid_rows, parse_axis, random_starts
from dualarm.sweep.chunks import INVALID, ChunkTask
from dualarm.sweep.executors import chunked, run_in_process, run_on_dask
from dualarm.sweep.result import REASON_NAMES, SweepResult
from dualarm.work import Work, check_size

Progress = Callable[[int, int], None]  # (runs done, runs in all)


def run_sweep(
    scenario: str | Path,
    vary: Sequence[str | Axis] = (),
    *,
    overrides: Sequence[str] = (),
    random_start_count: int | None = None,
    seed: int = 0,
    law: str | Law | None = None,
    chunk_size: int = 64,
    workers: int | None = None,
    scheduler: str | None = None,
    client: Any = None,
    progress: Progress | None = None,
    cache_dir: str | None = None,
    evaluation: str = "auto",
    yes: bool = False,
    on_estimate: Callable[[Work], None] | None = None,
) -> SweepResult:
    """Run a scenario for every combination of ``vary`` (× random starts) and tabulate.

    ``vary`` items are ``Axis`` or strings ``key=start:stop:count[:log]`` / ``key=a,b,c``;
    ``overrides`` (``key=value``) apply to every row. ``workers`` starts a local Dask cluster,
    ``scheduler`` connects to one, ``client`` uses a given Dask client; by default the chunks run
    in this process. ``cache_dir``: the persistent compilation cache the workers should use.
    ``evaluation`` (end effectors): ``"auto"`` (generated C where it can run, else XLA entry
    by entry), ``"native"`` or ``"elementwise"``; the table's ``evaluation`` column says which
    computed each row, and :meth:`SweepResult.command` replays it with the same.
    Invalid rows (a start inside an obstacle, k ≤ 1, …) are reported in the
    table with their message, not run; if every row is invalid the first error is raised.
    The work (runs × steps × bodies, :mod:`dualarm.work`) is estimated before any row is
    built and refused past its limits unless ``yes``; ``on_estimate(work)`` is told it.
    """
    apply_settings()
    law = law_name_of(law)
    _check_executor_options(chunk_size, workers, scheduler, client)
    base_raw = load_raw(scenario) if not isinstance(scenario, dict) else dict(scenario)
    base_raw = apply_overrides(base_raw, list(overrides)) if overrides else base_raw
    base = build_scenario(base_raw)  # the base itself must be valid
    kind = kind_of(base)
    _check_sweep_options(base_raw, kind, law, evaluation, random_start_count)
    axes = [a if isinstance(a, Axis) else parse_axis(a) for a in vary]
    rows = _planned_rows(base_raw, base, kind, axes, random_start_count, seed, yes, on_estimate)
    tasks = _chunk_tasks(base_raw, rows, law, chunk_size, evaluation, cache_dir)
    in_process = workers is None and scheduler is None and client is None
    done = _progress_counter(progress, len(rows))
    wall0 = time.perf_counter()
    if in_process:
        results = run_in_process(tasks, done)
    else:
        results = run_on_dask(tasks, workers=workers, scheduler=scheduler, client=client, done=done)
    wall = time.perf_counter() - wall0
    data = _table(results, rows, axes, base, kind)
    if (data["status"].values == INVALID).all():
        first = results[0]["message"][0]
        raise ScenarioError("--vary", f"every row is invalid; the first: {first}")
    data.attrs.update(
        scenario=str(scenario),
        law=law or getattr(base, "law", ""),
        chunk_size=tasks[0].chunk_size,
        chunks=len(tasks),
        plugins=json.dumps(plugin_files()),
        wall_s=wall,
        executor="in-process" if len(tasks) and in_process else "dask",
    )
    return SweepResult(data, rows, str(scenario), law, tuple(overrides))


def _check_executor_options(
    chunk_size: int, workers: int | None, scheduler: str | None, client: Any
) -> None:
    """A chunk size of at least 1, at most one of workers and scheduler, and Dask's
    ``distributed`` where they ask for it."""
    if chunk_size < 1:
        raise ScenarioError("--chunk-size", f"must be ≥ 1, got {chunk_size}")
    if workers is not None and scheduler is not None:
        raise ScenarioError("--workers", "give either --workers or --scheduler, not both")
    if client is None and (workers is not None or scheduler is not None):
        require("distributed", "--workers" if workers is not None else "--scheduler")


def _check_sweep_options(
    base_raw: dict,
    kind: ScenarioKind,
    law: str | None,
    evaluation: str,
    random_start_count: int | None,
) -> None:
    """The evaluation is one a batch has, and the scenario's kind can sweep with these
    options (random starts: not for a swarm, whose starts come from ``[swarm]``)."""
    if evaluation not in BATCH_EVALUATIONS:
        raise ScenarioError(
            "--evaluation", f"{evaluation!r} is not one of {', '.join(BATCH_EVALUATIONS)}"
        )
    kind.check_sweep(law, evaluation, random_start_count)
    if random_start_count is not None and "swarm" in base_raw:
        raise ScenarioError(
            "--random-starts",
            "a swarm generates its agents' starts from [swarm]: vary swarm.seed or "
            "swarm.jitter instead (--vary swarm.seed=0:99:100)",
        )


def _planned_rows(
    base_raw: dict,
    base: Any,
    kind: ScenarioKind,
    axes: list[Axis],
    random_start_count: int | None,
    seed: int,
    yes: bool,
    on_estimate: Callable[[Work], None] | None,
) -> list[dict[str, Any]]:
    """The sweep's rows (every combination of ``axes`` × random starts), once its work is
    estimated (refused past the limits unless ``yes``) and its varied keys are known."""
    runs = math.prod(len(a.values) for a in axes) * max(random_start_count or 1, 1)
    work = kind.work(base, runs)
    check_size(work, yes)
    extra = None
    if random_start_count is not None:
        check_random_starts(random_start_count, seed)
        extra = kind.random_starts(base, random_start_count, seed)
        if extra is None:
            extra = random_starts(base, random_start_count, seed)
    rows = grid_rows(axes, extra)
    for key in rows[0]:  # an unknown key fails the same way in every row: say so once
        _check_key(base_raw, key, rows[0][key])
    if on_estimate is not None:
        on_estimate(work)
    return rows


def _chunk_tasks(
    base_raw: dict,
    rows: list[dict[str, Any]],
    law: str | None,
    chunk_size: int,
    evaluation: str,
    cache_dir: str | None,
) -> list[ChunkTask]:
    """The rows cut into chunks of ``chunk_size``, each a task for an executor."""
    return [
        ChunkTask(
            base_raw,
            chunk,
            law=law,
            chunk_size=min(chunk_size, len(rows)),
            index=i,
            options={
                "evaluation": evaluation,
                "plugins": plugin_files(),  # a Dask worker loads them before the rows
                **({"cache_dir": cache_dir} if cache_dir else {}),
            },
        )
        for i, chunk in chunked(rows, chunk_size)
    ]


def _progress_counter(progress: Progress | None, total: int) -> Callable[[int], None]:
    """``done(n)``: ``n`` more runs are done; tells ``progress`` the runs done so far."""
    done_runs = 0

    def done(n: int) -> None:
        nonlocal done_runs
        done_runs += n
        if progress is not None:
            progress(done_runs, total)

    return done


def _check_key(base_raw: dict, key: str, value: Any) -> None:
    try:
        load_scenario(base_raw, {key: value})
    except ScenarioError as exc:
        text = str(exc)
        if any(word in text for word in ("unknown field", "no item named", "out of range")):
            raise ScenarioError("--vary", f"{key}: {exc}") from None


def _table(results: list[dict], rows: list[dict], axes: list[Axis], base, kind) -> xr.Dataset:
    def cat(key: str, fill_shape: tuple[int, ...] = (), fill: Any = np.nan) -> np.ndarray:
        parts = []
        for r in results:
            n = len(r["message"])
            if key in r:
                parts.append(np.asarray(r[key]))
            else:  # a chunk where every row was invalid
                parts.append(np.full((n, *fill_shape), INVALID if key == "status" else fill))
        return np.concatenate(parts)

    status = cat("status").astype(int)
    reason = np.array([REASON_NAMES[int(s)] for s in status])
    message = np.array([m for r in results for m in r["message"]], dtype=object)
    per, names, extra, coords = kind.sweep_columns(base, cat)
    pos_err = cat("position_error", (len(names),))
    data_vars: dict[str, Any] = {
        "status": (("run",), status),
        "reason": (("run",), reason.astype(str)),
        "converged": (("run",), reason == "converged"),
        "message": (("run",), message.astype(str)),
        "t_final": (("run",), cat("t_final")),
        "steps": (("run",), cat("steps")),
        "position_error": (("run", per), pos_err),
        "max_position_error": (("run",), np.max(pos_err, axis=1)),
        **extra,
    }
    for key in rows[0]:
        values = [r[key] for r in rows]
        if isinstance(values[0], list | tuple):
            data_vars[key] = (("run", f"{key}.index"), np.array(values, dtype=float))
        else:
            data_vars[key] = (("run",), np.array(values, dtype=float))
    ds = xr.Dataset(data_vars, coords={"run": np.arange(len(rows)), **coords})
    ds.attrs["varied"] = ",".join(
        [a.key for a in axes]
        + [k for k in rows[0] if "start" in k and k not in {a.key for a in axes}]
    )
    return ds
