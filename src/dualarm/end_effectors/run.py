"""End-effector agents in closed loop: ``simulate_end_effectors(scenario) -> Trajectory``.

The closed loop (field → law → unicycle) is compiled once per (law, reading, solver, shape);
all numbers travel as arrays, so changing a gain, a start or a tolerance reuses the compiled
code. A run is driven in segments so that a progress callback can report, and so that a fault
keeps everything computed up to it.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from dualarm import executables
from dualarm.angles import wrap_angle
from dualarm.arrays import Array
from dualarm.driver import Driven, ProgressCallback, SegmentCall, drive, segment_plan
from dualarm.dynamics import unicycle
from dualarm.end_effectors.analysis import (
    diagnostics,
    min_clearance,
    neighbour_overflow,
    prepare_diagnostics,
)
from dualarm.end_effectors.assemble import assemble_system, initial_poses, step_control
from dualarm.end_effectors.outcome import stall_causes
from dualarm.end_effectors.trajectory import Trajectory
from dualarm.errors import ScenarioError
from dualarm.fallback import warn_fallback
from dualarm.fields import verlet
from dualarm.fields.dipolar import (
    DipolarSystem,
    Structure,
    agent_goals,
    split_structure,
    with_structure,
)
from dualarm.laws.feedback import feedback
from dualarm.laws.heading import THETA_NH_READINGS
from dualarm.laws.registry import law_names
from dualarm.native import NativeUnavailableError, native, preferred
from dualarm.native.elementwise import NotUnrollableError, batch_minor
from dualarm.scenario import Scenario
from dualarm.solvers import REASONS, SOLVERS, STALLED, StepContext, StepControl, integrate


@functools.partial(jax.jit, static_argnames=("law", "reading"))
def closed_loop_rate(sys: DipolarSystem, P: jax.Array, law: str, reading: str) -> jax.Array:
    """``P'`` of the unicycles (3.1) under the chosen law.

    Jitted on its own so that the solver's stages (4 for RK4, 7 for DOPRI5) share one trace:
    tracing, not XLA compilation, dominates a short run once the persistent cache is warm.
    """
    out = feedback(sys, P, law, reading)
    return unicycle(P, out.u, out.omega)


@functools.lru_cache(maxsize=64)
def batchable_rate(law: str, reading: str, structure: Structure):
    """``(numbers, P) ↦ P'``; under ``vmap`` evaluated entry by entry with the runs on the minor
    axis (:func:`dualarm.native.elementwise.batch_minor`): 2.5–3× the throughput of a plain
    ``vmap`` for a few agents, same equations."""

    def rate(numbers, P):
        return closed_loop_rate(with_structure(numbers, structure), P, law, reading)

    return batch_minor(rate)


def goal_reached(sys: DipolarSystem, P: jax.Array, position_tol, heading_tol) -> jax.Array:
    """Every agent within ``position_tol`` (m) and ``heading_tol`` (rad) of its goal."""
    goal = agent_goals(sys, P)
    pos_err = jnp.hypot(P[:, 0] - goal[:, 0], P[:, 1] - goal[:, 1])
    head_err = jnp.abs(wrap_angle(P[:, 2] - goal[:, 2]))
    return jnp.all((pos_err <= position_tol) & (head_err <= heading_tol))


def goal_distance(sys: DipolarSystem, P: jax.Array, position_tol, heading_tol) -> jax.Array:
    """The stall detector's progress measure: ``Σ_i pos_err_i/position_tol +
    axis_err_i/heading_tol`` (in tolerances; below 1 per term where the stopping rule holds),
    ``axis_err`` the heading's error up to a half turn, ``min(|Δθ|, π − |Δθ|)``: an agent that
    drives to its goal backwards (the hybrid and modulated laws may) turns round only on
    arrival, and the half turn it still has to make is no lack of progress. (The stopping rule
    asks the heading itself.)"""
    goal = agent_goals(sys, P)
    pos_err = jnp.hypot(P[:, 0] - goal[:, 0], P[:, 1] - goal[:, 1])
    head_err = jnp.abs(wrap_angle(P[:, 2] - goal[:, 2]))
    axis_err = jnp.minimum(head_err, jnp.pi - head_err)
    return jnp.sum(pos_err / position_tol + axis_err / heading_tol)


@functools.lru_cache(maxsize=64)
def segment_runner(
    law: str,
    reading: str,
    method: str,
    max_records: int,
    structure: Structure,
    entrywise: bool = True,
):
    """The compiled segment of a run: ``run(numbers, P0, control, t0, t_end, dt0, tols…)``.

    ``numbers`` is the system of :func:`~dualarm.fields.dipolar.split_structure`; its
    ``structure`` is compiled in. ``entrywise=False``: under ``vmap`` the array code runs as
    arrays (a plain ``vmap``, what large systems want) instead of entry by entry.

    ``neighbours`` (cell lists only: :func:`initial_neighbours`, then each segment's
    ``context``): the loop carries a Verlet list (:func:`integrate_with_list`). Without it the
    cells are sorted at every evaluation, which is what a batch wants: under ``vmap`` the
    list's rebuild-or-keep choice would become a select, rebuilding at every evaluation.
    """

    def run(numbers, P0, control, t0, t_end, dt0, position_tol, heading_tol, neighbours=None):
        sys = with_structure(numbers, structure)
        if entrywise:
            rate = batchable_rate(law, reading, structure)
            clearance, reached, distance = batchable_checks(structure)
        else:
            rate, (clearance, reached, distance) = (
                plain_rate(law, reading, structure),
                checks(structure),
            )
        common = {
            "t0": t0,
            "t_end": t_end,
            "dt0": dt0,
            "method": method,
            "max_records": max_records,
            "stop": lambda P: reached(numbers, P, position_tol, heading_tol),
            "progress": lambda P: distance(numbers, P, position_tol, heading_tol),
        }
        if neighbours is not None:  # single runs of cell lists (simulate): a Verlet list
            return integrate_with_list(numbers, P0, control, rate, clearance, neighbours, common)
        return integrate(
            lambda P: rate(numbers, P),
            P0,
            control,
            # one clearance computation serves both: feasible ⇔ every clearance > 0 (3.4)
            feasible=lambda P: clearance(numbers, P) > 0,
            monitor=lambda P: clearance(numbers, P),
            fault=None if sys.sensing is None else lambda P: neighbour_overflow(sys, P),
            **common,
        )

    return jax.jit(run)


def uses_neighbour_list(sys: DipolarSystem) -> bool:
    """Cell lists (a sensing radius with ``neighbours = "cells"``): the loop carries a Verlet
    list (:mod:`dualarm.fields.verlet`) instead of sorting into cells at every evaluation."""
    return sys.sensing is not None and sys.sensing.capacity is not None


def initial_neighbours(sys: DipolarSystem) -> verlet.NeighbourList | None:
    """The list a run with :func:`uses_neighbour_list` starts from (built at its first step),
    or None: pass it to the first segment, and each segment's ``context`` to the next."""
    if not uses_neighbour_list(sys):
        return None
    return verlet.unbuilt(sys.n_agents, verlet.list_slots(sys.sensing))  # type: ignore[arg-type]  # a list: sensed


def integrate_with_list(numbers, P0, control, rate, clearance, neighbours, common):
    """:func:`~dualarm.solvers.integrate` of the closed loop on a carried Verlet list
    (:mod:`dualarm.fields.verlet`): every right-hand side, clearance and overflow check uses
    the list where it is exact at the state evaluated, else a list built there (the same
    field; only the cost differs); a new state that moved past the rebuild distance gets a
    new list, which the next step starts with."""
    sensing = numbers.sensing
    if neighbours is None:
        neighbours = verlet.unbuilt(P0.shape[0], verlet.list_slots(sensing))

    def on(lst):
        return numbers._replace(sensing=sensing.with_neighbours(lst))

    return integrate(
        lambda P, lst: rate(on(lst), P),
        P0,
        control,
        feasible=lambda P, lst: clearance(on(lst), P) > 0,
        monitor=lambda P, lst: clearance(on(lst), P),
        fault=lambda P, lst: lst.overflow,
        context=StepContext(
            at_stage=lambda P, lst: verlet.usable_at(P[:, :2], lst, sensing),
            at_state=lambda P, lst: verlet.refreshed(P[:, :2], lst, sensing),
            initial=neighbours,
        ),
        stage_loop=True,  # the swarm's right-hand side compiled once, not four times
        **common,
    )


def plain_rate(law: str, reading: str, structure: Structure):
    """``(numbers, P) ↦ P'`` as array code (no entry-by-entry evaluation under ``vmap``)."""

    def rate(numbers, P):
        return closed_loop_rate(with_structure(numbers, structure), P, law, reading)

    return rate


def checks(structure: Structure):
    """The smallest clearance, the stopping rule and the stall measure as ``(numbers, P, …)``
    functions of the array code."""

    def clearance(numbers, P):
        return min_clearance(with_structure(numbers, structure), P)

    def reached(numbers, P, position_tol, heading_tol):
        return goal_reached(with_structure(numbers, structure), P, position_tol, heading_tol)

    def distance(numbers, P, position_tol, heading_tol):
        return goal_distance(with_structure(numbers, structure), P, position_tol, heading_tol)

    return clearance, reached, distance


@functools.lru_cache(maxsize=64)
def batchable_checks(structure: Structure):
    """The smallest clearance and the stopping rule as ``(numbers, P, …)`` functions, evaluated
    entry by entry under ``vmap`` like :func:`batchable_rate` (in a batch they cost as much as
    the closed loop itself when left to a plain ``vmap``)."""

    return tuple(batch_minor(f) for f in checks(structure))


EVALUATIONS = ("auto", "array", "elementwise", "native")


def native_runner(
    law: str,
    reading: str,
    method: str,
    max_records: int,
    structure,
    example,
    wait: bool = True,
    functions: bool = False,
):
    """:func:`segment_runner` as generated C over a batch (:mod:`dualarm.native`).

    ``example`` is one run's arguments (shapes only). Raises
    :class:`~dualarm.native.NativeUnavailableError` or
    :class:`~dualarm.native.elementwise.NotUnrollableError` where it cannot run (with
    ``wait=False`` a compiler failure is raised by ``.ready()``). ``functions=True`` (single
    runs): the right-hand side as one C function called per stage, compiled in half the time;
    batches inline it (≈ 4 % faster per step). Both round the same, so replays stay bit for
    bit.
    """

    static = (law, reading, method, max_records, structure)
    return native(
        "segment", segment_runner(*static), static, *example, wait=wait, functions=functions
    )


def native_or_error(option: str, build: Callable[[], Any]) -> Any:
    """``build()``, with why native code cannot run here as a :class:`ScenarioError`."""
    try:
        return build()
    except NativeUnavailableError as exc:
        why = " ".join(str(exc).split())[:300]  # one line, even with a compiler's error output
        raise ScenarioError(
            option, f"native needs a C compiler and AVX2: {why}; use elementwise"
        ) from None
    except NotUnrollableError as exc:
        raise ScenarioError(
            option, f"native cannot translate this scenario ({exc}); use elementwise"
        ) from None


@functools.lru_cache(maxsize=16)
def _batch_of_one(runner):
    """``runner`` as a batch of one run: the arithmetic of a sweep's rows."""
    batched = jax.jit(jax.vmap(runner))

    def run(*args):
        out = batched(*jax.tree.map(lambda x: np.asarray(x)[None], args))
        return jax.tree.map(lambda x: x[0], out)

    return run


def simulate_end_effectors(
    scenario: Scenario,
    *,
    law: str | None = None,
    solver: str | None = None,
    theta_nh: str | None = None,
    evaluation: str = "auto",
    progress: ProgressCallback | None = None,
) -> Trajectory:
    """Simulate end-effector agents until convergence, the time limit or a fault.

    Parameters
    ----------
    scenario
        A validated end-effector :class:`Scenario`.
    law
        A registered law (:mod:`dualarm.laws.registry`): ``"second"`` (4.4), ``"first"``
        (4.1), ``"first-z"``, ``"hybrid"``; default: the scenario's.
    solver
        ``"rk4"`` (fixed step) or ``"dopri5"`` (adaptive); default: the scenario's.
    theta_nh
        Reading of (4.7): ``"dipole"`` or ``"thesis"``; default: the scenario's.
    evaluation
        ``"auto"`` (default): ``"native"`` where it can run, else ``"array"``. ``"array"``: the
        JAX code compiled by XLA. ``"native"``: generated C (:mod:`dualarm.native`; needs a C
        compiler and AVX2), 2–3× faster for fig4, and a sweep's default arithmetic.
        ``"elementwise"``: a sweep row computed by XLA entry by entry. Run with a row's
        evaluation, a sweep row replays bit for bit. All agree to round-off per step; switching
        laws can amplify it. The trajectory's ``evaluation`` attribute says which ran.
    progress
        Called as ``progress(t, t_max)`` after every segment.
    """
    law, method, reading = checked_choices(scenario, law, solver, theta_nh, evaluation)
    sys = assemble_system(scenario, law)
    control = step_control(scenario)
    s = scenario.solver
    numbers, structure = split_structure(sys)
    P0 = initial_poses(scenario)
    native_run = None
    if evaluation in ("auto", "native"):
        plan = segment_plan(s, progress, native=True)
        static: tuple = (law, reading, method, plan.max_records, structure)
        native_run = start_native_segment(evaluation, static, numbers, P0, control, s.dt)
    # the diagnostics' XLA compile (cold: seconds) overlaps the C compiler
    prepared = _in_background(prepare_diagnostics, sys, law, reading)
    if evaluation in ("auto", "native"):
        native_run = finish_native_segment(evaluation, native_run)
        evaluation = "native" if native_run is not None else "array"
    if evaluation != "native":
        plan = segment_plan(s, progress)
    # native segments are short: report progress about solver.segments times, as asked
    report_every = max(1, math.ceil(plan.segments / s.segments)) if evaluation == "native" else 1
    tol = (np.array(scenario.stop.position_tol), np.array(scenario.stop.heading_tol))
    static = (law, reading, method, plan.max_records, structure, evaluation)
    call = segment_call(static, native_run, numbers, tol)
    # cell lists as a Verlet list, carried from segment to segment like P; not for the
    # evaluations that replay a sweep's rows, which sort the cells at every evaluation
    neighbours = initial_neighbours(sys) if evaluation == "array" else None
    run = drive(call, P0, control, s, plan, progress, report_every, context=neighbours)
    prepared.result()  # its exceptions, if any, are raised here
    return end_effector_trajectory(
        scenario, sys, run, numbers, structure, tol, law, method, reading, evaluation
    )


def checked_choices(
    scenario: Scenario, law: str | None, solver: str | None, theta_nh: str | None, evaluation: str
) -> tuple[str, str, str]:
    """The law, solver and reading of (4.7) a run uses (the scenario's where not given), and
    its evaluation, each checked against those there are."""
    law = law or scenario.law
    method = solver or scenario.solver.method
    reading = theta_nh or scenario.theta_nh
    check_choice("law", law, law_names())
    check_choice("solver", method, SOLVERS)
    check_choice("theta_nh", reading, THETA_NH_READINGS)
    check_choice("evaluation", evaluation, EVALUATIONS)
    return law, method, reading


def start_native_segment(
    evaluation: str,
    static: tuple[str, str, str, int, Structure],
    numbers: DipolarSystem,
    P0: Array,
    control: StepControl,
    dt: float,
) -> Any:
    """The generated C of a run's segment (``static``: :func:`native_runner`'s law … structure),
    its compiler started in its own process; None where ``"auto"`` cannot use it."""
    example = (numbers, P0, control, 0.0, 0.0, np.array(dt), 0.0, 0.0)
    example = jax.tree.map(np.asarray, example)

    def build():  # generates the C; the compiler then runs in its own process
        return native_runner(*static, example, wait=False, functions=True)

    if evaluation == "native":
        return native_or_error("evaluation", build)
    return native_if_possible(build)


def finish_native_segment(evaluation: str, native_run: Any) -> Any:
    """:func:`start_native_segment`'s C once its compiler is done, or None where ``"auto"``
    cannot use it."""
    if evaluation == "native":
        native_or_error("evaluation", native_run.ready)
    elif native_run is not None:
        native_run = native_if_possible(native_run.ready)
    return native_run


def segment_call(static: tuple, native_run: Any, numbers: DipolarSystem, tol: tuple) -> SegmentCall:
    """The driver's call of one segment, ``static`` being (law, reading, method, max_records,
    structure, evaluation): XLA's executable (kept on disk), a batch of one or the C."""
    evaluation = static[-1]
    runner = segment_runner(*static[:-1])
    if evaluation == "elementwise":
        runner = _batch_of_one(runner)
    elif evaluation == "native":
        runner = native_run.repeated_run()

    def call(P, budget, t0, t_end, dt, neighbours):
        args: tuple[Any, ...] = (numbers, P, budget, t0, t_end, dt, *tol)
        if neighbours is not None:
            args = (*args, neighbours)
        if evaluation != "array":  # replays: no XLA executable kept on disk
            return runner(*args)
        return executables.call("segment", runner, static, *args)

    return call


def end_effector_trajectory(
    scenario: Scenario,
    sys: DipolarSystem,
    run: Driven,
    numbers: DipolarSystem,
    structure: Structure,
    tol: tuple,
    law: str,
    method: str,
    reading: str,
    evaluation: str,
) -> Trajectory:
    """The trajectory of a driven run: its poses, their diagnostics and, for a stalled run,
    why each agent stalled."""
    poses = run.states
    diag = diagnostics(sys, poses, law, reading)
    causes: list = [None] * len(scenario.agents)
    if run.status == STALLED:
        causes = stall_causes(  # type: ignore[call-arg]  # tol: (position, heading)
            jax.tree.map(lambda a: np.asarray(a)[None], numbers),
            structure,
            run.y_final[None],
            law,
            reading,
            *(np.array([v]) for v in tol),
            np.array([[a.goal_in_obstacle for a in scenario.agents]]),
        )[0]
    return Trajectory.from_run(
        scenario=scenario,
        law=law,
        solver=method,
        theta_nh=reading,
        times=run.times,
        poses=poses,
        diag=diag,
        reason="interrupted" if run.interrupted else REASONS[run.status],
        steps=run.steps,
        rejected=run.rejected,
        wall_s=run.wall_s,
        min_clearance_all_steps=float(run.monitor_min),
        evaluation=evaluation,
        stall_causes=causes,
    )


_background = None


def _in_background(fn, *args):
    global _background
    if _background is None:
        from concurrent.futures import ThreadPoolExecutor

        _background = ThreadPoolExecutor(1, thread_name_prefix="dualarm-prepare")
    return _background.submit(fn, *args)


def native_if_possible(build: Callable[[], Any], instead: str = "XLA (the array code)"):
    """``build()`` where generated C is the fast choice here (:func:`dualarm.native.preferred`:
    not where JAX computes on a GPU) and can run; otherwise None. A C that cannot run (no
    compiler, no AVX2, a primitive without a C rule) warns once per process with the reason and
    what runs ``instead``; the single runs and the batches share this one policy."""
    if not preferred():
        return None
    try:
        return build()
    except (NativeUnavailableError, NotUnrollableError) as exc:
        warn_fallback("generated C", instead, str(exc))
        return None


def check_choice(name: str, value: str, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ScenarioError(name, f"{value!r} is not one of {', '.join(allowed)}")
