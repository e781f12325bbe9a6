"""The closed-loop grasps of a random-start sweep on every core: one process per worker, each
with its own :class:`~dualarm.robot.physics_loop.LoopProblem` (its C tick loaded from the disk
cache the parent filled), running the starts the parent drew.

A run depends only on its start and its noise seed (``settings.seed + i``), so the rows are
those of :func:`~dualarm.robot.start_sweep.run_starts` in one process, bit for bit, whatever
the number of workers or the order they finish in (a row's wall time aside). Ctrl-C or SIGTERM
in the parent stops the workers and keeps the rows that came back; the workers ignore the
terminal's Ctrl-C themselves (the parent decides).
"""

from __future__ import annotations

import multiprocessing
import os
import signal
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from dualarm.robot.loop_settings import LoopSettings
from dualarm.robot.start_sweep import StartDraws, StartSweep


@dataclass(frozen=True)
class LoopSpec:
    """What a worker needs to build the parent's problem: the scenario as the command line was
    given it, the arm pair, the law, the settings and the plugin files loaded."""

    scenario: str
    overrides: tuple[str, ...]
    robot: str
    law: str
    settings: LoopSettings
    plugins: tuple[str, ...] = ()


_problem: Any = None  # this worker's LoopProblem (one per process)
_problems: dict[LoopSpec, Any] = {}  # a Dask worker's, one per sweep it has run


def _problem_of(spec: LoopSpec):
    """The spec's LoopProblem, built in this process: its plugins loaded, the C tick loaded
    from the disk cache (compiled there if this machine has none)."""
    from dualarm.config import enable_compilation_cache
    from dualarm.plugins import load_plugin_file
    from dualarm.robot.physics_loop import LoopProblem
    from dualarm.scenario_kind import load_scenario

    for plugin in spec.plugins:
        load_plugin_file(plugin)
    enable_compilation_cache()
    sc = load_scenario(spec.scenario, list(spec.overrides))
    return LoopProblem(spec.robot, sc, spec.law, spec.settings)


def _start_worker(spec: LoopSpec) -> None:
    global _problem
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and stops us
    _problem = _problem_of(spec)


Job = tuple[int, np.ndarray, np.ndarray, LoopSettings, str]


def _row(prob, job: Job) -> dict[str, Any]:
    i, q0, pose0, settings, sensing = job
    res = prob.run(q0, settings=replace(settings, seed=settings.seed + i))
    row = res.summary()
    row.pop("settings")
    row.update(sensing=sensing, start=i, q0=q0.tolist(), pose0=pose0.tolist())
    return row


def _run_start(job: Job) -> dict[str, Any]:
    return _row(_problem, job)


def _draw_candidate(candidate: list[np.ndarray]) -> list:
    from dualarm.robot.random_starts import drawn_arms

    return drawn_arms(_problem, candidate)


def _dask_problem(spec: LoopSpec):
    """A Dask worker's problem for ``spec``, built on its first task."""
    if spec not in _problems:
        _problems[spec] = _problem_of(spec)
    return _problems[spec]


def run_start_task(spec: LoopSpec, job: Job) -> dict[str, Any]:
    """One start as a Dask task."""
    return _row(_dask_problem(spec), job)


def draw_candidate_task(spec: LoopSpec, candidate: list[np.ndarray]) -> list:
    """One candidate start's arms drawn as a Dask task (random_starts.drawn_arms)."""
    from dualarm.robot.random_starts import drawn_arms

    return drawn_arms(_dask_problem(spec), candidate)


WORKER_START_S = 5.0  # s for a worker to start: imports, its problem, the tick from the cache


def default_workers(count: int, seconds_per_run: float = 0.0) -> int:
    """One worker per core this process may use (no more than the runs) when the runs take
    long enough to repay the workers' start — ``count × seconds_per_run`` at least four of
    :data:`WORKER_START_S` — else 1 (this process)."""
    if count * seconds_per_run < 4 * WORKER_START_S:
        return 1
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, min(count, cores or 1))


def run_starts_in_processes(
    spec: LoopSpec,
    draws: StartDraws,
    count: int,
    workers: int,
    *,
    sensing: str,
    on_row: Callable[[dict[str, Any]], None] | None = None,
) -> StartSweep:
    """``count`` grasps from ``draws``'s starts 0 … count − 1 on ``workers`` processes (spawned:
    JAX's threads do not survive a fork), rows in start order; Ctrl-C keeps the rows done. The
    starts not yet drawn are drawn by the workers too (the Panda's IK: over half of a Panda
    sweep's work), the same starts as in one process; each start's run is queued as soon as it
    is accepted, so the workers run starts while the next are drawn."""
    done: dict[int, dict[str, Any]] = {}
    context = multiprocessing.get_context("spawn")
    pool = context.Pool(workers, initializer=_start_worker, initargs=(spec,))
    interrupted = False
    pending: list = []

    def collect(block: bool) -> None:
        """The rows that came back (all of them, waiting, when ``block``)."""
        while pending:
            ready = [r for r in pending if r.ready()]
            for r in ready:
                pending.remove(r)
                row = r.get()
                done[row["start"]] = row
                if on_row is not None:
                    on_row(row)
            if not block or not pending:
                return
            pending[0].wait(POLL_S)

    try:
        draws.pool_map = lambda candidates: pool.map(_draw_candidate, candidates)
        try:
            for i in range(count):
                job = (i, *draws[i], spec.settings, sensing)
                pending.append(pool.apply_async(_run_start, (job,)))
                collect(block=False)
        finally:
            draws.pool_map = None
        collect(block=True)
        pool.close()
    except KeyboardInterrupt:  # Ctrl-C, SIGTERM, SIGHUP in the parent
        interrupted = True
        pool.terminate()
    finally:
        pool.join()
    return StartSweep([done[i] for i in sorted(done)], interrupted=interrupted)


POLL_S = 0.05  # s between looks at the runs still out


def run_starts_on_dask(
    spec: LoopSpec,
    draws: StartDraws,
    count: int,
    *,
    sensing: str,
    scheduler: str | None = None,
    client: Any = None,
    on_row: Callable[[dict[str, Any]], None] | None = None,
) -> StartSweep:
    """``count`` grasps from ``draws``'s starts as Dask tasks on ``client`` or the cluster at
    ``scheduler`` (each worker builds the problem once; a task whose worker is lost is
    resubmitted), rows in start order, the rows of one process; Ctrl-C cancels the tasks not
    done and keeps the rows that came back."""
    from dask.distributed import as_completed

    from dualarm.sweep.executors import DaskConnection

    done: dict[int, dict[str, Any]] = {}
    with DaskConnection(None, scheduler, client) as c:

        def pool_map(candidates: list) -> list:
            return c.gather(c.map(draw_candidate_task, [spec] * len(candidates), candidates,
                                  pure=False, retries=3))  # fmt: skip

        try:  # the starts drawn on the cluster too, the same as in one process
            draws.pool_map = pool_map
            jobs = [(i, *draws[i], spec.settings, sensing) for i in range(count)]
        except KeyboardInterrupt:
            return StartSweep([], interrupted=True)
        finally:
            draws.pool_map = None
        futures = [c.submit(run_start_task, spec, job, retries=3, pure=False) for job in jobs]
        try:
            for future in as_completed(futures):
                row = future.result()
                done[row["start"]] = row
                if on_row is not None:
                    on_row(row)
        except KeyboardInterrupt:
            c.cancel(futures)
            return StartSweep([done[i] for i in sorted(done)], interrupted=True)
    return StartSweep([done[i] for i in sorted(done)])


__all__ = [
    "WORKER_START_S",
    "LoopSpec",
    "default_workers",
    "draw_candidate_task",
    "run_start_task",
    "run_starts_in_processes",
    "run_starts_on_dask",
]
