"""Where the chunks of a sweep run: in this process, or as tasks on Dask distributed.

The same :func:`~dualarm.sweep.chunks.run_chunk` runs everywhere, on chunks of the same shape,
so a distributed sweep returns the in-process results bit for bit (same machine type and
library versions). A chunk whose worker is lost is resubmitted by the scheduler (``retries``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from dualarm.driver import INTERRUPTED, BatchInterrupted
from dualarm.errors import ScenarioError
from dualarm.sweep.chunks import ChunkTask, run_chunk

ChunkDone = Callable[[int], None]
CONNECT_TIMEOUT = "5s"  # to reach a --scheduler (Dask retries within it)


def run_in_process(tasks: list[ChunkTask], done: ChunkDone | None = None) -> list[dict]:
    """Chunk after chunk. Ctrl-C keeps what finished: the rows of the chunks done and the rows
    of the running chunk that had ended (``BatchInterrupted``); the others get the status
    INTERRUPTED (before any row ended, the interrupt propagates: nothing to keep)."""
    results = []
    for task in tasks:
        try:
            results.append(run_chunk(task))
        except BatchInterrupted as stop:  # inside a chunk: the rows that ended are kept
            results.append(stop.result)
            break
        except KeyboardInterrupt:
            if not results:
                raise
            break
        if done is not None:
            done(len(task.rows))
    for task in tasks[len(results) :]:
        n = len(task.rows)
        results.append({"status": np.full(n, INTERRUPTED), "message": ["interrupted"] * n})
    return results


def run_on_dask(
    tasks: list[ChunkTask],
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    retries: int = 3,
    done: ChunkDone | None = None,
    client: Any = None,
) -> list[dict]:
    """Chunks as Dask tasks on ``client``, a remote ``scheduler`` or a new local cluster."""
    try:
        from dask.distributed import as_completed
    except ImportError as exc:  # pragma: no cover - distributed is a dependency
        raise ScenarioError("--workers", f"needs dask[distributed]: {exc}") from None
    with DaskConnection(workers, scheduler, client) as c:
        futures = c.map(run_chunk, tasks, retries=retries, pure=False)
        order = {f.key: i for i, f in enumerate(futures)}
        results: list[dict | None] = [None] * len(tasks)
        for future in as_completed(futures):
            i = order[future.key]
            results[i] = future.result()
            if done is not None:
                done(len(tasks[i].rows))
    return results  # type: ignore[return-value]


class DaskConnection:
    """A Dask client: ``client`` as given, one connected to ``scheduler``, or a new local
    cluster of ``workers`` processes; a context manager that closes what it created, and only
    that."""

    def __init__(self, workers: int | None, scheduler: str | None, client: Any):
        self.workers, self.scheduler, self.given = workers, scheduler, client
        self.owned: list[Any] = []

    def __enter__(self):
        from dask.distributed import Client, LocalCluster

        if self.given is not None:
            return self.given
        if self.scheduler is not None:
            try:
                c = Client(self.scheduler, timeout=CONNECT_TIMEOUT)
            except (OSError, TimeoutError, ValueError) as exc:
                raise ScenarioError(
                    "--scheduler", f"cannot reach {self.scheduler!r}: {exc}"
                ) from None
            self.owned.append(c)
            return c
        if self.workers is None or self.workers < 1:
            raise ScenarioError("--workers", f"must be ≥ 1, got {self.workers}")
        cluster = LocalCluster(
            n_workers=self.workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
        )
        c = Client(cluster)
        self.owned += [c, cluster]
        return c

    def __exit__(self, *exc):
        for thing in self.owned:
            thing.close()
        return False


def chunked(rows: list[dict], size: int) -> Iterator[tuple[int, list[dict]]]:
    for i, start in enumerate(range(0, len(rows), size)):
        yield i, rows[start : start + size]
