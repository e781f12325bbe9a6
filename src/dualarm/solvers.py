"""Time integration with a stopping rule: fixed-step RK4 and adaptive Dormand–Prince 5(4).

Both run entirely inside one ``jax.lax.while_loop`` (compiled once per shape) and record the
state on a uniform time grid into a preallocated buffer. The loop stops at the first of:
the stopping predicate (convergence), the time limit, the step budget, or a numerical fault
(a non-finite or diverging state, or a state outside the feasible set, which is *not*
accepted: the step is retried with a quarter of its length down to ``dt_min``, and only then
reported, keeping the last good state).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from typing import Any, Literal, NamedTuple, cast, get_args

import jax
import jax.numpy as jnp

from dualarm.arrays import Array

SolverName = Literal["rk4", "dopri5"]
SOLVERS: tuple[str, ...] = get_args(SolverName)

RUNNING, CONVERGED, TIME_LIMIT, NON_FINITE, INFEASIBLE, STEP_LIMIT, OVERFLOW, STALLED = range(8)
REASONS = {
    RUNNING: "running",
    CONVERGED: "converged",
    TIME_LIMIT: "time_limit",
    NON_FINITE: "numerical_fault",
    INFEASIBLE: "left_feasible_set",
    STEP_LIMIT: "step_limit",
    OVERFLOW: "neighbour_overflow",  # a cell list could not hold every sensed neighbour
    STALLED: "stalled",  # no progress towards the goals over a whole stall window
}


RECORD_SLACK = 1e-6  # of the step: a time this close below a record time is on it


class StepControl(NamedTuple):
    """Numbers of the integrator, as arrays (changing them does not recompile)."""

    dt: Array  # fixed step (rk4) or initial step (dopri5)
    t_max: Array
    record_dt: Array
    rtol: Array
    atol: Array
    dt_min: Array
    dt_max: Array
    max_steps: Array
    state_bound: Array  # |state| beyond this is a blow-up: the step is not taken
    stall_window: Array  # simulated seconds between progress checks (inf: never)
    stall_progress: Array  # the fraction the progress measure must shrink per window
    mark_t: Array  # time of the last progress check (carried from segment to segment)
    mark_m: Array  # the progress measure there (inf before the first check)

    @classmethod
    def from_settings(cls, s, stop=None) -> StepControl:
        """From a scenario's ``[solver]`` and ``[stop]`` tables (NumPy arrays; ``jit`` converts
        them). Without ``stop`` no stall is detected."""
        import numpy as np

        return cls(*(np.array(v) for v in _control_values(s, stop)))

    @classmethod
    def stacked(cls, settings: list) -> StepControl:
        """The controls of many runs, ``settings`` their ``(solver, stop)`` pairs, on a leading
        axis: the arrays of stacking :meth:`from_settings` of each, built a column at a time
        (one array per field, not one per field and run: a batch of 1024 spent 15 ms here)."""
        import numpy as np

        columns = zip(*(_control_values(s, stop) for s, stop in settings), strict=True)
        return cls(*(np.array(c) for c in columns))

    def carried(self, out: Integration) -> StepControl:
        """The control of the next segment: the progress mark continues from ``out``."""
        return self._replace(mark_t=out.mark_t, mark_m=out.mark_m)


def _control_values(s, stop) -> tuple[float, ...]:
    """StepControl's fields, in order, from ``[solver]`` and ``[stop]`` (None: no stall)."""
    window = math.inf if stop is None or stop.stall_window is None else stop.stall_window
    fraction = 0.0 if stop is None else stop.stall_progress
    values: tuple[float, ...] = (s.dt, s.t_max, s.record_dt, s.rtol, s.atol, s.dt_min)
    values += (s.dt_max, s.max_steps)
    return values + (s.state_bound, window, fraction, 0.0, math.inf)


class Integration(NamedTuple):
    times: jax.Array  # (R,)
    states: jax.Array  # (R, ...) — rows past n_records are padding
    n_records: jax.Array
    t_final: jax.Array
    y_final: jax.Array
    dt_next: jax.Array  # the step the next segment starts with
    steps: jax.Array  # accepted steps
    rejected: jax.Array
    status: jax.Array
    monitor_min: jax.Array  # smallest monitor(y) over every accepted state (inf without one)
    mark_t: jax.Array  # the stall detector's last check (pass on with StepControl.carried)
    mark_m: jax.Array
    context: Any = ()  # the carried step context at the end (see integrate), () without one


class StepContext(NamedTuple):
    """Data a run carries from step to step besides the state (a neighbour list, say).

    With a context, ``f``, ``feasible``, ``monitor`` and ``fault`` of :func:`integrate` are
    called as ``fn(y, c)``: ``f`` on ``at_stage(y, c)`` at every stage of a step (``c`` the
    step's context), the others on ``at_state(y_new, c)``, which is also the context the next
    step starts with when ``y_new`` is taken. ``at_state(y0, initial)`` is the first one.
    """

    at_stage: Callable[[jax.Array, Any], Any]
    at_state: Callable[[jax.Array, Any], Any]
    initial: Any


def rk4_step(f, y, dt):
    k1 = f(y)
    k2 = f(y + 0.5 * dt * k1)
    k3 = f(y + 0.5 * dt * k2)
    k4 = f(y + dt * k3)
    return y + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def rk4_step_looped(f, y, dt):
    """:func:`rk4_step` with its four stages as one loop, so ``f`` is compiled once instead of
    four times (a large right-hand side, such as a swarm's, compiles several times faster).
    The same operations in the same order: equal to :func:`rk4_step` bit for bit."""
    shift = jnp.array([0.0, 0.5, 0.5, 1.0])  # stage i evaluates f(y + shift_i dt k_{i-1})
    weight = jnp.array([1.0, 2.0, 2.0, 1.0])

    def stage(i, carry):
        k_prev, acc = carry
        k = f(jnp.where(i == 0, y, y + shift[i] * dt * k_prev))
        return k, jnp.where(i == 0, k, acc + weight[i] * k)

    _, acc = jax.lax.fori_loop(0, 4, stage, (jnp.zeros_like(y), jnp.zeros_like(y)))
    return y + dt / 6.0 * acc


# Dormand–Prince 5(4) tableau.
_DP_C = (0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0)
_DP_A = (
    (),
    (1 / 5,),
    (3 / 40, 9 / 40),
    (44 / 45, -56 / 15, 32 / 9),
    (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729),
    (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656),
    (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84),
)
_DP_B5 = (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0.0)
_DP_B4 = (5179 / 57600, 0.0, 7571 / 16695, 393 / 640, -92097 / 339200, 187 / 2100, 1 / 40)


def dopri5_step(f, y, dt):
    """One Dormand–Prince step: returns (5th-order solution, error estimate)."""
    ks: list[jax.Array] = []
    for a_row in _DP_A:
        yi = y
        for a, kj in zip(a_row, ks, strict=False):
            if a != 0.0:
                yi = yi + dt * a * kj
        ks.append(f(yi))
    y5 = y + dt * sum(b * k for b, k in zip(_DP_B5, ks, strict=True) if b != 0.0)
    y4 = y + dt * sum(b * k for b, k in zip(_DP_B4, ks, strict=True) if b != 0.0)
    return y5, y5 - y4


def integrate(
    f: Callable[..., jax.Array],  # f(y), or f(y, c) with a context; so feasible, monitor, fault
    y0: jax.Array,
    control: StepControl,
    *,
    t0: jax.Array | float = 0.0,
    t_end: Array | None = None,
    dt0: jax.Array | None = None,
    method: str,  # one of SOLVERS (checked)
    max_records: int,
    stop: Callable[[jax.Array], jax.Array],
    feasible: Callable[..., jax.Array],
    monitor: Callable[..., jax.Array] | None = None,
    fault: Callable[..., jax.Array] | None = None,
    progress: Callable[[jax.Array], jax.Array] | None = None,
    context: StepContext | None = None,
    stage_loop: bool = False,
) -> Integration:
    """Integrate ``y' = f(y)`` from ``y0`` at ``t0`` to at most ``t_end`` (default t_max).

    ``stop(y)`` is the convergence predicate; ``feasible(y)`` says whether a state may be
    accepted. Records fall on the grid ``t0 + n · record_dt``; the first row is ``y0``.
    Must be called inside ``jit`` (``method`` and ``max_records`` are static). Reaching
    ``t_end`` ends with TIME_LIMIT, so a long run can be driven segment by segment; steps are
    clipped only at ``control.t_max``, so a segment may end up to one step past ``t_end``.
    ``monitor(y)``, if given, is minimised over every accepted state (not only the recorded
    ones): the run's true minimum clearance, say. ``fault(y)``, if given, is checked on every
    new state: True stops the run with OVERFLOW, keeping the last good state.

    ``progress(y)`` (≥ 0, 0 at the goal), if given, is the stall detector's measure: every
    ``control.stall_window`` seconds of simulated time it is compared with its value at the
    previous check, and a run whose measure did not shrink by the fraction
    ``control.stall_progress`` ends with STALLED. The check times depend only on ``t``, and the
    mark travels in and out (``mark_t``, ``mark_m``), so segments never change where a run stops.
    A state with a component beyond ``control.state_bound`` (a blow-up) is never taken: the
    step is retried smaller and, at ``dt_min``, reported as NON_FINITE with the last good state.

    ``context`` (:class:`StepContext`), if given, travels with the state and is passed to
    ``f``, ``feasible``, ``monitor`` and ``fault``; the last one is returned.
    ``stage_loop``: RK4's stages as a loop (:func:`rk4_step_looped`; compiles ``f`` once).
    """
    if context is None:
        context, f, feasible, monitor, fault = _without_context(f, feasible, monitor, fault)
    t_end = control.t_max if t_end is None else t_end
    dt0 = cast(jax.Array, control.dt) if dt0 is None else dt0  # a tracer: called inside jit
    t0 = jnp.asarray(t0, dtype=jnp.float64)
    if method not in SOLVERS:
        raise ValueError(f"solver must be one of {SOLVERS}, got {method!r}")
    loop = _StepLoop(
        f=f,
        feasible=feasible,
        watch=monitor if monitor is not None else _no_monitor,
        fault=fault,
        stop=stop,
        progress=progress,
        context=context,
        control=control,
        method=method,
        stage_loop=stage_loop,
        t0=t0,
        t_end=t_end,
        max_records=max_records,
    )
    end = jax.lax.while_loop(_running, loop.step, loop.initial(y0, dt0))
    return Integration(
        end.times[:-1], end.states[:-1], end.n, end.t, end.y, end.dt, end.steps, end.rejected,
        end.status, end.lowest, end.mark_t, end.mark_m, end.ctx,
    )  # fmt: skip


class _LoopState(NamedTuple):
    """What the integration loop carries from step to step."""

    t: jax.Array
    y: jax.Array
    dt: jax.Array  # the step to try next
    steps: jax.Array  # accepted
    rejected: jax.Array
    n: jax.Array  # rows recorded
    status: jax.Array
    times: jax.Array  # (max_records + 1,): the last row is scratch (see _StepLoop.record)
    states: jax.Array
    lowest: jax.Array  # the smallest monitor value so far
    mark_t: jax.Array
    mark_m: jax.Array
    ctx: Any


class _Verdict(NamedTuple):
    """What became of a tried step."""

    accept: jax.Array  # the error control accepts it (always, for rk4)
    finite: jax.Array  # finite and within the state bound
    ok: jax.Array  # finite and feasible
    can_shrink: jax.Array  # above dt_min: a refused step is retried smaller
    faulty: jax.Array
    take: jax.Array  # the new state becomes the state
    dt_next: jax.Array
    ctx: Any  # the context at the new state


def _running(s: _LoopState) -> jax.Array:
    return s.status == RUNNING


@dataclasses.dataclass(frozen=True)
class _StepLoop:
    """One step of :func:`integrate`'s loop, with the functions and numbers it closes over."""

    f: Callable[..., jax.Array]
    feasible: Callable[..., jax.Array]
    watch: Callable[..., jax.Array]
    fault: Callable[..., jax.Array] | None
    stop: Callable[[jax.Array], jax.Array]
    progress: Callable[[jax.Array], jax.Array] | None
    context: StepContext
    control: StepControl
    method: str
    stage_loop: bool
    t0: jax.Array
    t_end: Any
    max_records: int

    def initial(self, y0: jax.Array, dt0: jax.Array) -> _LoopState:
        """The loop's first state: ``y0`` at ``t0`` recorded as the first row."""
        times = jnp.zeros(self.max_records + 1).at[0].set(self.t0)
        states = jnp.zeros((self.max_records + 1,) + y0.shape).at[0].set(y0)
        status0 = jnp.where(self.stop(y0), CONVERGED, RUNNING)
        zero = jnp.array(0, dtype=jnp.int64)
        mark_t = jnp.asarray(self.control.mark_t, jnp.float64)
        mark_m = jnp.asarray(self.control.mark_m, jnp.float64)
        ctx0 = self.context.at_state(y0, self.context.initial)
        lowest0 = self.watch(y0, ctx0)
        return _LoopState(
            self.t0, y0, dt0, zero, zero, jnp.array(1), status0, times, states, lowest0,
            mark_t, mark_m, ctx0,
        )  # fmt: skip

    def step(self, s: _LoopState) -> _LoopState:
        """Try a step from ``s``: take it, or retry smaller, or end the run."""
        rate = functools.partial(_at_stage, self.f, self.context.at_stage, s.ctx)
        # Only t_max clips a step: a segment end (t_end < t_max) is a pause after the step that
        # crosses it, so cutting a run into segments never changes the steps it takes.
        h = jnp.minimum(s.dt, self.control.t_max - s.t)
        y_new, accept, dt_next = self.trial_step(rate, s.y, s.dt, h)
        verdict = self.judge(y_new, s.ctx, h, accept, dt_next)
        take = verdict.take
        t_new = jnp.where(take, s.t + h, s.t)
        y_next = jnp.where(take, y_new, s.y)
        steps_new = s.steps + take.astype(s.steps.dtype)
        stalled, mark_t, mark_m = self.check_progress(take, t_new, y_next, s.mark_t, s.mark_m)
        status = self.status_after(verdict, t_new, y_next, steps_new, stalled)
        times, states, n = self.record(
            t_new, y_next, s.n, s.times, s.states, take, status != RUNNING
        )
        return _LoopState(
            t=t_new,
            y=y_next,
            dt=verdict.dt_next,
            steps=steps_new,
            rejected=s.rejected + (~take).astype(s.rejected.dtype),
            n=n,
            status=status,
            times=times,
            states=states,
            lowest=jnp.where(take, jnp.minimum(s.lowest, self.watch(y_new, verdict.ctx)), s.lowest),
            mark_t=mark_t,
            mark_m=mark_m,
            ctx=jax.tree.map(lambda a, b: jnp.where(take, a, b), verdict.ctx, s.ctx),
        )

    def trial_step(self, rate, y, dt, h) -> tuple[jax.Array, jax.Array, jax.Array]:
        """The new state of a step of length ``h``, whether the error control accepts it, and
        the step to try next."""
        control = self.control
        if self.method == "rk4":
            y_new = (rk4_step_looped if self.stage_loop else rk4_step)(rate, y, h)
            accept = jnp.array(True)
            dt_next = jnp.minimum(2.0 * dt, control.dt)  # regrow after a subdivided step
        else:
            y_new, err = dopri5_step(rate, y, h)
            scale = control.atol + control.rtol * jnp.maximum(jnp.abs(y), jnp.abs(y_new))
            err_norm = jnp.sqrt(jnp.mean((err / scale) ** 2))
            err_norm = jnp.where(jnp.isfinite(err_norm), err_norm, jnp.inf)
            at_floor = h <= control.dt_min * (1 + 1e-12)
            accept = (err_norm <= 1.0) | at_floor
            factor = jnp.clip(0.9 * err_norm ** (-1 / 5), 0.2, 5.0)
            factor = jnp.where(err_norm == 0, 5.0, factor)
            dt_next = jnp.clip(h * factor, control.dt_min, control.dt_max)
        return y_new, accept, dt_next

    def judge(self, y_new, ctx, h, accept, dt_next) -> _Verdict:
        """Whether the tried state ``y_new`` is taken, retried smaller or a fault."""
        control = self.control
        # a state this large has diverged (an unstable step) even while still finite
        finite = jnp.all(jnp.isfinite(y_new) & (jnp.abs(y_new) < control.state_bound))
        ctx_new = self.context.at_state(y_new, ctx)
        ok = finite & self.feasible(y_new, ctx_new)
        # A step that lands outside the feasible set (or a stage that did, giving NaN) is
        # retried with a quarter of the step; only below dt_min is it reported as a fault.
        can_shrink = h > control.dt_min * (1 + 1e-12)
        retry = accept & ~ok & can_shrink
        dt_next = jnp.where(retry, jnp.maximum(0.25 * h, control.dt_min), dt_next)
        fault = self.fault
        faulty = fault(y_new, ctx_new) & accept & ok if fault is not None else jnp.array(False)
        take = accept & ok & ~faulty
        return _Verdict(accept, finite, ok, can_shrink, faulty, take, dt_next, ctx_new)

    def check_progress(self, took, t_new, y_next, mark_t, mark_m):
        """The stall detector: ``(stalled, mark_t, mark_m)`` after a step."""
        if self.progress is None:
            return jnp.array(False), mark_t, mark_m
        due = took & (t_new - mark_t >= self.control.stall_window)
        m = self.progress(y_next)
        stalled = due & (m > (1.0 - self.control.stall_progress) * mark_m)
        return stalled, jnp.where(due, t_new, mark_t), jnp.where(due, m, mark_m)

    def status_after(self, v: _Verdict, t_new, y_next, steps_new, stalled) -> jax.Array:
        """The run's status after a step: RUNNING, or why it ends (the first reason listed)."""
        take, t_end = v.take, self.t_end
        return jnp.select(
            [
                v.faulty,
                v.accept & ~v.finite & ~v.can_shrink,
                v.accept & v.finite & ~v.ok & ~v.can_shrink,
                take & self.stop(y_next),
                stalled,
                take & (t_new >= t_end - 1e-12 * jnp.maximum(1.0, jnp.abs(t_end))),
                steps_new >= self.control.max_steps,
            ],
            [OVERFLOW, NON_FINITE, INFEASIBLE, CONVERGED, STALLED, TIME_LIMIT, STEP_LIMIT],
            default=RUNNING,
        )

    def record(self, carry_t, carry_y, n, times, states, took, force):
        """Write the state as row ``n`` when it is due (on the record grid, or ``force``)."""
        # Rows that are not due go to a scratch row past the end, so every step is one in-place
        # row update (a masked select of the whole buffer would cost O(max_records) per step).
        max_records = self.max_records
        # due at the first step that reaches the grid time, less the round-off that summing
        # the steps leaves in t (a step short of it by 1e-18 s put every 20th sample of
        # record_dt = dt two steps after the last): RECORD_SLACK of a step
        slack = RECORD_SLACK * self.control.dt
        due = force | (took & (carry_t - self.t0 >= n * self.control.record_dt - slack))
        idx = jnp.where(due, jnp.minimum(n, max_records - 1), max_records)
        times = times.at[idx].set(carry_t)
        states = states.at[idx].set(carry_y)
        return times, states, jnp.where(due, jnp.minimum(n + 1, max_records), n)


def _without_context(f, feasible, monitor, fault):
    """A trivial context, and the functions of ``y`` as functions of ``(y, c)``."""
    keep = _keep_context
    context = StepContext(at_stage=keep, at_state=keep, initial=())
    f, feasible = _ignoring_context(f), _ignoring_context(feasible)
    monitor = None if monitor is None else _ignoring_context(monitor)
    fault = None if fault is None else _ignoring_context(fault)
    return context, f, feasible, monitor, fault


def _no_monitor(y, c):
    return jnp.array(jnp.inf)


def _ignoring_context(fn):
    return lambda y, c: fn(y)


def _keep_context(y, c):
    return c


def _at_stage(fn, at_stage, ctx, y):
    return fn(y, at_stage(y, ctx))
