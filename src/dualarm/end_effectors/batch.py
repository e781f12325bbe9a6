"""Many end-effector runs of one scenario shape as a single ``vmap``-batched computation
(``run_batch``, and the rows of a sweep chunk).

Every variant must share the number of agents, obstacles and formation edges (the compiled
shapes); values may differ freely. Only the final state is kept per run.
"""

from __future__ import annotations

import functools
import time
from typing import Any

import jax
import numpy as np

from dualarm.angles import wrap_angle
from dualarm.config import apply_settings
from dualarm.driver import BatchInterrupted, drive_batch
from dualarm.end_effectors.assemble import assemble_systems, initial_poses
from dualarm.end_effectors.outcome import arrived, stall_causes
from dualarm.end_effectors.run import (
    native_if_possible,
    native_or_error,
    native_runner,
    segment_runner,
)
from dualarm.errors import ScenarioError
from dualarm.fields.dipolar import agent_goals, split_structure
from dualarm.laws.registry import Law, law_name_of
from dualarm.rows import pad_rows
from dualarm.scenario import Scenario
from dualarm.solvers import REASONS, STALLED, StepControl
from dualarm.work import choose_evaluation

BATCH_EVALUATIONS = ("auto", "native", "elementwise", "array")


@functools.lru_cache(maxsize=32)
def batched_runner(law: str, reading: str, method: str, structure, entrywise: bool = True):
    """The closed loop of :mod:`dualarm.end_effectors.run`, ``vmap``-ped over runs, final state
    only.

    Takes the numbers of :func:`~dualarm.fields.dipolar.split_structure` (stacked); every run
    shares ``structure``. ``entrywise``: XLA entry by entry (few agents), else as arrays.
    """
    return jax.jit(jax.vmap(segment_runner(law, reading, method, 2, structure, entrywise)))


def end_effector_runner(
    law: str, reading: str, method: str, structure, evaluation, args, large: bool = False
):
    """``(evaluation used, batched runner)`` for a chunk's arguments ``args`` (leading run axis).

    ``"native"``: generated C (:mod:`dualarm.native`), 6–10× the throughput of XLA for a few
    agents; ``"elementwise"``: XLA, entry by entry; ``"array"``: XLA under a plain ``vmap``;
    ``"auto"`` (``None``): array for systems large enough that unrolling them costs more than
    it gains (:func:`dualarm.work.choose_evaluation`), else native where it can run here (a C
    compiler, AVX2, a scenario it translates), else elementwise.
    """
    evaluation = evaluation or "auto"
    if evaluation not in BATCH_EVALUATIONS:
        raise ScenarioError(
            "--evaluation", f"{evaluation!r} is not one of {', '.join(BATCH_EVALUATIONS)}"
        )
    if evaluation == "array" or (evaluation == "auto" and large):
        return "array", batched_runner(law, reading, method, structure, False)
    if evaluation != "elementwise":
        one = jax.tree.map(lambda x: np.asarray(x)[0], args)

        def build():
            return native_runner(law, reading, method, 2, structure, one)

        if evaluation == "native":
            return "native", native_or_error("--evaluation", build)
        runner = native_if_possible(build, "XLA entry by entry")
        if runner is not None:
            return "native", runner
    return "elementwise", batched_runner(law, reading, method, structure)


def row_outcomes(scenarios, numbers, structure, final, status, law: str):
    """Per run: the stall causes as one string (``agent: cause`` pairs, "" if none) and whether
    it arrived (:func:`dualarm.end_effectors.outcome.arrived`)."""
    first = next(s for s in scenarios if s is not None)
    names = [a.name for a in first.agents]
    causes: list[list] = [[None] * len(names) for _ in scenarios]
    stalled = np.flatnonzero(status == STALLED)
    if stalled.size:
        pick = jax.tree.map(lambda a: np.asarray(a)[stalled], numbers)
        chosen = [scenarios[j] or first for j in stalled]
        found = stall_causes(
            pick,
            structure,
            final[stalled],
            law,
            first.theta_nh,
            np.array([s.stop.position_tol for s in chosen]),
            np.array([s.stop.heading_tol for s in chosen]),
            np.array([[a.goal_in_obstacle for a in s.agents] for s in chosen]),
        )
        for j, c in zip(stalled, found, strict=True):
            causes[j] = c
    text = [
        ", ".join(f"{n}: {c}" for n, c in zip(names, row, strict=True) if c is not None)
        for row in causes
    ]
    done = [
        int(st) in REASONS and arrived(REASONS[int(st)], row)  # INTERRUPTED: not arrived
        for st, row in zip(status, causes, strict=True)
    ]
    return np.array(text, dtype=object), np.array(done)


def batch_arguments(numbers, scenarios: list) -> tuple:
    """The batched segment runner's arguments for ``scenarios`` (one row each, from t = 0 to
    their t_max): the stacked numbers, starts, step controls, times and tolerances."""
    return (
        numbers,
        np.stack([initial_poses(s) for s in scenarios]),
        StepControl.stacked([(s.solver, s.stop) for s in scenarios]),
        np.zeros(len(scenarios)),
        np.array([s.solver.t_max for s in scenarios]),
        np.array([s.solver.dt for s in scenarios]),
        np.array([s.stop.position_tol for s in scenarios]),
        np.array([s.stop.heading_tol for s in scenarios]),
    )


def run_end_effector_rows(
    scenarios: list, chunk_size: int, law: str | None = None, evaluation: str | None = None
) -> dict[str, np.ndarray]:
    """A sweep chunk of end-effector rows (None: invalid) as one batch, padded to ``chunk_size``."""
    first = next(s for s in scenarios if s is not None)
    shape = (len(first.agents), len(first.obstacles), len(first.formation))
    for i, s in enumerate(scenarios):
        if s is not None and (len(s.agents), len(s.obstacles), len(s.formation)) != shape:
            raise ScenarioError("--vary", f"row {i} changes the number of agents/obstacles/edges")
    law = law or first.law
    padded = pad_rows(scenarios, chunk_size)
    systems = assemble_systems(padded, law)
    try:
        numbers, structure = split_structure(systems, batched=True)
    except ValueError as exc:
        raise ScenarioError("--vary", f"{exc} (leaders, formation edges)") from None
    args = batch_arguments(numbers, padded)
    large = choose_evaluation((len(first.agents), len(first.obstacles)), "auto") == "array"
    evaluation, runner = end_effector_runner(
        law,
        first.theta_nh,
        first.solver.method,
        structure,
        evaluation,
        args,
        large,
    )
    numbers_, P0, control, _, t_max, dt0, *tolerances = args
    out, interrupted = drive_batch(runner, numbers_, P0, control, t_max, dt0, tuple(tolerances))
    goals = np.asarray(_batched_goals(systems, out.y_final))
    final = np.asarray(out.y_final)
    cause, arrived = row_outcomes(padded, numbers, structure, final, np.asarray(out.status), law)
    rows = {
        "cause": cause,
        "arrived": arrived,
        "status": np.asarray(out.status),
        "t_final": np.asarray(out.t_final),
        "steps": np.asarray(out.steps),
        "min_clearance": np.asarray(out.monitor_min),
        "position_error": np.hypot(*(final[..., :2] - goals[..., :2]).transpose(2, 0, 1)),
        "heading_error": np.abs(np.asarray(wrap_angle(final[..., 2] - goals[..., 2]))),
        "final": final,
        "evaluation": np.array([evaluation] * len(padded)),
    }
    if interrupted:  # the runs that ended are kept; the sweep stops after this chunk
        raise BatchInterrupted(rows)
    return rows


def run_batch(
    scenarios: list[Scenario], *, law: str | Law | None = None, evaluation: str = "auto"
) -> list[dict[str, Any]]:
    """Final outcome of each scenario: reason, t_final, steps, per-agent final errors.

    ``evaluation``: ``"auto"`` (generated C where it can run, else XLA entry by entry),
    ``"native"`` or ``"elementwise"``; each row says which (``simulate(…, evaluation=…)``
    with the same replays it bit for bit). ``batch_wall_s`` is the wall time of the batched
    computation alone.
    """
    apply_settings()
    first = scenarios[0]
    law = law_name_of(law) or first.law
    for s in scenarios[1:]:  # these choose the compiled code, so they must agree
        if (s.theta_nh, s.solver.method) != (first.theta_nh, first.solver.method):
            raise ValueError("all scenarios of a batch need the same theta_nh and solver.method")
    systems = assemble_systems(scenarios, law)
    numbers, structure = split_structure(systems, batched=True)
    args = batch_arguments(numbers, scenarios)
    large = choose_evaluation((len(first.agents), len(first.obstacles)), "auto") == "array"
    used, runner = end_effector_runner(
        law, first.theta_nh, first.solver.method, structure, evaluation, args, large
    )
    t0 = time.perf_counter()
    out = runner(*args)
    jax.block_until_ready(out.y_final)
    wall = time.perf_counter() - t0
    # One batched goal computation and one device-to-host copy per output, not one per run.
    goals = np.asarray(_batched_goals(systems, out.y_final))
    final = np.asarray(out.y_final)
    errors = np.hypot(final[..., 0] - goals[..., 0], final[..., 1] - goals[..., 1])
    status, t_final, steps = (np.asarray(x) for x in (out.status, out.t_final, out.steps))
    lowest = np.asarray(out.monitor_min)
    return [
        {
            "reason": REASONS[int(status[j])],
            "t_final": float(t_final[j]),
            "steps": int(steps[j]),
            "position_error": errors[j].tolist(),
            "min_clearance": float(lowest[j]),
            "final": final[j].tolist(),
            "batch_wall_s": wall,
            "evaluation": used,
        }
        for j in range(len(scenarios))
    ]


_batched_goals = jax.jit(jax.vmap(agent_goals))
