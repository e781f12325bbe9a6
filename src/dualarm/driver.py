"""The one loop every kind's single run goes through: a compiled segment runner driven over
``[0, t_max]``.

A run is integrated in segments (pauses of :func:`~dualarm.solvers.integrate`, not step limits:
they never change the steps) so that a progress callback can report, the stall detector's mark
is carried from segment to segment (:meth:`StepControl.carried`), Ctrl-C keeps every segment
integrated so far, and a fault keeps what was computed up to it. Kinds differ only in the
runner they pass: end effectors (:mod:`dualarm.end_effectors.run`: XLA, generated C or entry by
entry, through the executable cache), fingers and networks (their law (5.3) / (5.2) through
the same cache).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import numpy as np

from dualarm.arrays import Array
from dualarm.solvers import RUNNING, TIME_LIMIT, Integration, StepControl

ProgressCallback = Callable[[float, float], None]
# (y, control, t0, t_end, dt0, context) -> Integration of one segment (NumPy or JAX arrays);
# context: what the loop carries besides y (a Verlet list), None where it carries nothing
SegmentCall = Callable[[Any, StepControl, Any, Any, Any, Any], Integration]

QUIET_SEGMENT_RECORDS = 20_000
# A native segment writes its records with one select per candidate row (codegen's run-time
# scatter), so it keeps few rows: a run is then many short segments, each one C call.
NATIVE_SEGMENT_RECORDS = 16


class SegmentPlan(NamedTuple):
    segments: int
    ends: list[float]  # the end time of each segment
    max_records: int  # record rows per segment (the compiled buffer)


def segment_plan(s, progress: ProgressCallback | None, native: bool = False) -> SegmentPlan:
    """The segments of a run under the ``[solver]`` settings ``s``.

    Segments exist for the progress callback (``s.segments`` of them); without one, only as
    many as keep each segment's record buffer at :data:`QUIET_SEGMENT_RECORDS` rows (each
    segment costs a call, ~0.4 ms). Native segments keep :data:`NATIVE_SEGMENT_RECORDS` rows.
    """
    segments = s.segments
    if native:
        segments = max(1, math.ceil(s.t_max / s.record_dt / NATIVE_SEGMENT_RECORDS))
    elif progress is None:
        segments = min(segments, max(1, math.ceil(s.t_max / s.record_dt / QUIET_SEGMENT_RECORDS)))
    # segments end on the record grid (a pause is a recorded sample: elsewhere it shifted
    # every later sample of the segment off the grid), or on steps where records are denser
    unit = max(s.record_dt, s.dt)
    units_total = s.t_max / unit
    ends = sorted({unit * round(units_total * (j + 1) / segments) for j in range(segments)})
    ends = [e for e in ends if 0 < e < s.t_max] + [s.t_max]
    segments = len(ends)
    longest = max(b - a for a, b in zip([0.0, *ends[:-1]], ends, strict=True))
    return SegmentPlan(segments, ends, min(int(math.ceil(longest / s.record_dt)), s.max_steps) + 2)


@dataclass
class Driven:
    """What the segments of one run gave, concatenated (NumPy)."""

    times: np.ndarray  # (T,)
    states: np.ndarray  # (T, ...)
    steps: int
    rejected: int
    monitor_min: np.ndarray  # the smallest monitor value over every accepted state
    status: int  # solvers' status code of the last segment
    y_final: np.ndarray
    t_final: float
    interrupted: bool  # Ctrl-C: the segments before it are kept
    wall_s: float


def drive(
    call: SegmentCall,
    y0: Any,
    control: StepControl,
    s,
    plan: SegmentPlan,
    progress: ProgressCallback | None = None,
    report_every: int = 1,
    context: Any = None,
) -> Driven:
    """Integrate ``y0`` over the plan's segments with ``call``; ``s`` is the ``[solver]``
    table (``t_max``, ``dt``, ``max_steps``). ``progress(t, t_max)`` is called every
    ``report_every`` segments and at the end. ``context`` (e.g. a neighbour list) is passed
    to the first segment and each segment's ``out.context`` to the next."""
    wall0 = time.perf_counter()
    dt: Array  # NumPy: the first, and each segment's after jax.device_get
    y, t, dt = y0, 0.0, np.array(s.dt)
    times: list[np.ndarray] = []
    states: list[np.ndarray] = []
    steps = rejected = 0
    lowest: np.ndarray | None = None
    status = RUNNING
    out: Integration | None = None
    interrupted = False
    for seg in range(plan.segments):
        budget = control._replace(max_steps=np.array(max(s.max_steps - steps, 1)))
        if out is not None:  # the stall detector's mark continues across segments
            budget = budget.carried(out)
        try:
            end = np.array(plan.ends[seg])
            out = call(y, budget, np.array(t), end, dt, context)
            if isinstance(out.y_final, jax.Array):  # XLA's; generated C's are NumPy already
                out = jax.device_get(out)
        except KeyboardInterrupt:  # Ctrl-C: keep the segments integrated so far
            if not times:
                raise
            interrupted = True
            break
        n = int(out.n_records)
        first = 0 if seg == 0 else 1  # row 0 repeats the previous segment's last state
        times.append(np.asarray(out.times[first:n]))
        states.append(np.asarray(out.states[first:n]))
        steps += int(out.steps)
        rejected += int(out.rejected)
        monitor = np.asarray(out.monitor_min)
        lowest = monitor if lowest is None else np.minimum(lowest, monitor)
        y, t, dt = out.y_final, float(out.t_final), out.dt_next
        if context is not None:
            context = out.context
        status = int(out.status)
        last = status != TIME_LIMIT or t >= s.t_max or seg == plan.segments - 1
        if progress is not None and (last or (seg + 1) % report_every == 0):
            progress(t, s.t_max)
        if last:
            break
    return Driven(
        times=np.concatenate(times),
        states=np.concatenate(states),
        steps=steps,
        rejected=rejected,
        monitor_min=np.asarray(math.inf) if lowest is None else lowest,
        status=status,
        y_final=np.asarray(y),
        t_final=t,
        interrupted=interrupted,
        wall_s=time.perf_counter() - wall0,
    )


def record_rows(s) -> int:
    """Rows of every record a whole run can hold (``[solver]`` table ``s``)."""
    return min(int(math.ceil(s.t_max / s.record_dt)), s.max_steps) + 2


def padded_rows(a: np.ndarray, rows: int) -> np.ndarray:
    """``a`` (T, …) extended to ``rows`` rows with its last row, so that a diagnostic compiled
    for that shape is compiled once whatever T a run ended with."""
    if len(a) >= rows:
        return a
    return np.concatenate([a, np.repeat(a[-1:], rows - len(a), axis=0)])


# ------------------------------------------------------------------------------ batches
INTERRUPTED = -2  # a batch's run that Ctrl-C or a termination signal left unfinished
BATCH_PAUSES = 8  # a batch runs in this many segments: an interrupt keeps the runs that ended


class BatchEnd(NamedTuple):
    """The end of every run of a batch (leading run axis), as one segment call gives it."""

    y_final: np.ndarray
    t_final: np.ndarray
    steps: np.ndarray
    rejected: np.ndarray
    status: np.ndarray  # a solvers status, or INTERRUPTED
    monitor_min: np.ndarray


class BatchInterrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM after some runs of a batch ended (:func:`drive_batch`): ``result`` is
    what the caller made of the batch, its unfinished runs with the status INTERRUPTED."""

    def __init__(self, result: Any):
        super().__init__("interrupted")
        self.result = result


def drive_batch(
    call: Callable[..., Integration],
    numbers: Any,
    y0: np.ndarray,
    control: StepControl,
    t_max: np.ndarray,
    dt0: np.ndarray,
    tolerances: tuple,
    pauses: int = BATCH_PAUSES,
) -> tuple[BatchEnd, bool]:
    """A batch of runs from t = 0 to their ``t_max`` as ``pauses`` segments of the batched
    ``call(numbers, y, control, t0, t_end, dt, *tolerances)`` (pauses never change the steps:
    the same ends as one call, bit for bit). Between segments Ctrl-C keeps the runs that ended:
    ``(end, True)`` with the others' status INTERRUPTED; in the first it propagates (nothing
    ended yet). A run that ended is passed on with no step budget and its lane's result
    dropped."""
    y = np.asarray(y0, dtype=float)
    n = y.shape[0]
    t, dt = np.zeros(n), np.broadcast_to(np.asarray(dt0, float), (n,)).copy()
    steps, rejected = np.zeros(n, np.int64), np.zeros(n, np.int64)
    status = np.full(n, RUNNING)
    lowest = np.full(n, np.inf)
    mark_t = np.broadcast_to(np.asarray(control.mark_t, float), (n,)).copy()
    mark_m = np.broadcast_to(np.asarray(control.mark_m, float), (n,)).copy()
    max_steps = np.broadcast_to(np.asarray(control.max_steps), (n,))
    t_max = np.asarray(t_max, float)
    interrupted = False
    for k in range(pauses):
        active = status == RUNNING
        if not active.any():
            break
        end = t_max if k == pauses - 1 else t_max * (k + 1) / pauses
        budget = control._replace(
            max_steps=np.where(active, np.maximum(max_steps - steps, 1), 0),
            mark_t=mark_t,
            mark_m=mark_m,
        )
        try:
            out = call(numbers, y, budget, t, end, dt, *tolerances)
            if isinstance(out.y_final, jax.Array):
                out = jax.device_get(out)
        except KeyboardInterrupt:
            if k == 0:
                raise
            interrupted = True
            break
        took = active.reshape((-1,) + (1,) * (y.ndim - 1))
        y = np.where(took, np.asarray(out.y_final), y)
        t = np.where(active, np.asarray(out.t_final), t)
        dt = np.where(active, np.asarray(out.dt_next), dt)
        steps = np.where(active, steps + np.asarray(out.steps), steps)
        rejected = np.where(active, rejected + np.asarray(out.rejected), rejected)
        lowest = np.where(active, np.minimum(lowest, np.asarray(out.monitor_min)), lowest)
        mark_t = np.where(active, np.asarray(out.mark_t), mark_t)
        mark_m = np.where(active, np.asarray(out.mark_m), mark_m)
        ended = np.asarray(out.status)
        # a pause ends a segment with TIME_LIMIT: the run goes on unless that was its t_max
        paused = (ended == TIME_LIMIT) & (t < t_max * (1 - 1e-12)) & (k < pauses - 1)
        status = np.where(active, np.where(paused, RUNNING, ended), status)
    if interrupted:
        status = np.where(status == RUNNING, INTERRUPTED, status)
    return BatchEnd(y, t, steps, rejected, status, lowest), interrupted
