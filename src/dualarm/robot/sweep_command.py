"""``dualarm sweep grasp --robot mujoco|mujoco-panda --random-starts N``: the closed-loop grasp
from N random feasible arm starts, one table row per start (:mod:`dualarm.robot.start_sweep`)."""

from __future__ import annotations

import csv
import io
import json
import sys
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

from dualarm.console import err_console, fail, progress_bar
from dualarm.errors import ScenarioError
from dualarm.extras import require
from dualarm.laws.registry import resolve_law
from dualarm.output_sets import claim_folder, output_set
from dualarm.outputs import check_dir, write_text_atomic
from dualarm.plugins import plugin_files
from dualarm.robot.loop_command import PREPARING, prepared_problem
from dualarm.robot.loop_settings import LoopSettings, approach_driver, parse_loop
from dualarm.robot.physics_loop import CLOSED_LOOP_ROBOTS, LoopProblem
from dualarm.robot.start_processes import (
    WORKER_START_S,
    LoopSpec,
    default_workers,
    run_starts_in_processes,
    run_starts_on_dask,
)
from dualarm.robot.start_sweep import StartDraws, StartSweep, run_starts, sensing_label, table

START_SWEEP_FILES = ("summary.json", "sweep.csv", "runs.json")
MAX_STARTS = 2000  # past this without --yes: hours on a 2-core machine (≈ 0.5 s a Panda run)
SECONDS_PER_RUN = {"mujoco": 0.4, "mujoco-panda": 0.6}  # measured, docs/robot.md (estimates)
CSV_METRICS = (
    "time_to_enclose", "time_to_grasp", "retreats", "twist_error_linear_rms",
    "twist_error_angular_rms", "link_clearance_min_approach", "object_rise",
    "joint_limit_overshoot_max", "first_collision",
)  # fmt: skip


def check_start_sweep(
    robot: str, count: int | None, seed: int, yes: bool, out: Path | None
) -> None:
    """The options of a sweep of random arm starts, before anything is built."""
    if robot not in CLOSED_LOOP_ROBOTS:
        raise ScenarioError(
            "--robot",
            f"{robot!r}: a sweep runs the closed loop, --robot {' or '.join(CLOSED_LOOP_ROBOTS)}",
        )
    if count is None:
        raise ScenarioError("--random-starts", "with --robot, give the number of arm starts: N")
    if count < 1:
        raise ScenarioError("--random-starts", f"{count}: give at least 1 start")
    if seed < 0:
        raise ScenarioError("--seed", f"{seed}: a seed is a whole number ≥ 0")
    if count > MAX_STARTS and not yes:
        raise ScenarioError(
            "--random-starts",
            f"{count} closed-loop runs take about {_duration(count, robot)} here; give --yes to "
            "run them, "
            f"or at most {MAX_STARTS}",
        )
    check_dir(out, "--out", files=START_SWEEP_FILES)
    claim_folder(out)


def run_start_sweep_command(
    scenario: str,
    *,
    robot: str,
    count: int | None,
    seed: int,
    law: str | None,
    set_: list[str] | None,
    loop: list[str] | None,
    out: Path | None,
    json_: bool,
    yes: bool,
    workers: int | None = None,
    scheduler: str | None = None,
) -> None:
    """Validate, run with a progress bar (on ``workers`` processes, default one per core, or
    as tasks on the Dask ``scheduler``), report, write; Ctrl-C keeps the rows so far (130)."""
    from dualarm.config import enable_compilation_cache
    from dualarm.robot.run import plan_robot
    from dualarm.scenario_kind import load_scenario

    try:
        check_start_sweep(robot, count, seed, yes, out)
        law = resolve_law(law)
        assert count is not None  # checked above
        sc = load_scenario(scenario, set_ or [])
        plan_robot(sc, robot)  # a grasp scenario whose goals the arms reach
        settings = replace(parse_loop(loop), record=False)  # a sweep keeps no ticks
        if workers is not None and workers < 1:
            raise ScenarioError("--workers", f"{workers}: give at least 1 process")
        if workers is not None and scheduler is not None:
            raise ScenarioError("--workers", "give either --workers or --scheduler, not both")
        if scheduler is not None:  # reachable, before the controller compiles
            require("distributed", "--scheduler")
            from dualarm.sweep.executors import DaskConnection

            with DaskConnection(None, scheduler, None):
                pass
        if workers is None:  # one per core where the runs repay the workers' start
            workers = default_workers(count, SECONDS_PER_RUN[robot])
        workers = min(workers, count)
        spec = LoopSpec(scenario, tuple(set_ or ()), robot, law or sc.arms.law, settings,
                        tuple(plugin_files()))  # fmt: skip
        try:  # the C tick compiled once, kept across runs
            enable_compilation_cache()
        except OSError as exc:
            why = f"cannot use it as a directory: {exc}"
            raise ScenarioError("DUALARM_CACHE_DIR", why) from exc
    except ScenarioError as exc:
        fail(str(exc))
    if not json_:
        on = f"{workers} processes" if workers > 1 else "one process"
        if scheduler is not None:
            on = f"the Dask cluster at {scheduler}"
        err_console().print(
            f"work: {count} closed-loop runs of {robot} on {on}, about "
            f"{_duration(count, robot, workers)} here (plus the controller's compilation on an "
            "arm pair's first run, about a minute)",
            highlight=False,
        )
    done, prob, draws = _run(sc, spec, count, seed, workers, quiet=json_, scheduler=scheduler)
    summary = start_sweep_summary(done, prob, draws, sc.name, count, seed, settings)
    if out is not None:
        try:
            write_start_sweep(done, summary, out)
        except OSError as exc:
            fail(f"cannot write {exc.filename or out}: {exc.strerror or exc}")
    if done.interrupted:
        where = "give --out DIR to keep them" if out is None else f"the rows so far are in {out}"
        fail(f"after {len(done.rows)} of {count} runs; {where}", 130, "interrupted")
    if json_:
        sys.stdout.write(json.dumps(summary) + "\n")
        return
    for line in summary_lines(summary):
        print(line)
    if out is not None:
        print(f"outputs: {out}")


def _duration(count: int, robot: str, workers: int = 1) -> str:
    seconds = count * SECONDS_PER_RUN[robot] / workers + (WORKER_START_S if workers > 1 else 0)
    if seconds < 90:
        return f"{max(1, round(seconds))} s"
    return f"{seconds / 60:.0f} min" if seconds < 5400 else f"{seconds / 3600:.1f} h"


def _run(
    sc, spec: LoopSpec, count: int, seed: int, workers: int, *, quiet: bool,
    scheduler: str | None = None,
):  # fmt: skip
    """The rows: in this process, or on ``workers`` processes (or the Dask ``scheduler``'s
    workers) once this one has compiled the controller (they load it from the disk cache;
    a remote worker compiles its own) and drawn the starts."""
    robot = spec.robot
    with progress_bar("m/n", "{task.fields[ok]}", quiet=quiet) as bar:
        task = bar.add_task(PREPARING.format(robot=robot), total=count, ok="")
        prob = prepared_problem(robot, sc, spec.law, spec.settings)
        bar.update(task, description=f"sweep {robot}")
        draws = StartDraws(prob, seed=seed)
        successes = 0

        def on_row(row: dict[str, Any]) -> None:
            nonlocal successes
            successes += bool(row["success"])
            bar.update(task, advance=1, ok=f"{successes} grasped")

        if workers == 1 and scheduler is None:
            return run_starts(prob, draws, count, on_row=on_row), prob, draws
        sensing = sensing_label(spec.settings)
        if scheduler is not None:
            try:
                rows = run_starts_on_dask(
                    spec, draws, count, sensing=sensing, scheduler=scheduler, on_row=on_row
                )
            except ScenarioError as exc:  # the scheduler cannot be reached
                fail(str(exc))
            return rows, prob, draws
        rows = run_starts_in_processes(spec, draws, count, workers, sensing=sensing, on_row=on_row)
        return rows, prob, draws


def start_sweep_summary(
    done: StartSweep, prob: LoopProblem, draws: StartDraws, scenario: str, count: int,
    seed: int, settings: LoopSettings,
) -> dict[str, Any]:  # fmt: skip
    """The command's JSON: the table line over the runs and every failure's reason."""
    lines = table(done.rows)
    return {
        "scenario": scenario,
        "robot": prob.robot,
        "arms": list(prob.sides),
        "law": prob.law,
        "sensing": sensing_label(settings),
        "random_starts": count,
        "seed": seed,
        "start_draws": draws.draws,
        "runs": len(done.rows),
        "interrupted": done.interrupted,
        "table": lines[0] if lines else None,
        "failures": [
            {"start": r["start"], "failed": r["failed"], "reason": r["reason"]}
            for r in done.rows
            if not r["success"]
        ],
        "settings": asdict(settings),
    }


def summary_lines(s: dict[str, Any]) -> list[str]:
    t = s["table"]
    lines = [
        f"sweep of {s['robot']} ({approach_driver(s['law'], s['settings']['controller'])}, "
        f"{s['settings']['rate_hz']:g} Hz, "
        f"{s['sensing']} sensing): {s['runs']} random arm starts (seed {s['seed']}, "
        f"{s['start_draws']} draws)"
    ]
    if t is None:
        return lines
    fails = ", ".join(f"{k} {v}" for k, v in t["failed_first"].items())
    lines += [
        f"  success {t['success']}/{t['runs']} ({100 * t['success_rate']:.1f} %)"
        + (f"; the first failed check: {fails}" if fails else ""),
        f"  collisions {t['collisions']}; joint-limit violations {t['joint_limit_violations']}; "
        f"runs with a retreat {t['runs_with_retreat']} ({t['successes_with_retreat']} of them "
        "grasped)",
    ]
    if t["time_to_grasp_median_s"] is not None:
        line = (
            f"  time to grasp: median {t['time_to_grasp_median_s']:.3g} s, max "
            f"{t['time_to_grasp_max_s']:.3g} s"
        )
        if t["twist_error_linear_rms_mean"] is not None:  # none for a baseline controller
            line += (
                "; commanded vs executed hand twist, RMS over the successes: "
                f"{t['twist_error_linear_rms_mean'] * 1e3:.3g} mm/s, "
                f"{t['twist_error_angular_rms_mean']:.3g} rad/s"
            )
        lines.append(line)
    lines.append(f"  {t['real_time_factor']:.3g}× real time over the sweep")
    for f in s["failures"][:10]:
        lines.append(f"  #{f['start']} {f['failed'] or 'failed'}: {f['reason']}")
    if len(s["failures"]) > 10:
        lines.append(f"  … and {len(s['failures']) - 10} more (runs.json)")
    return lines


def write_start_sweep(done: StartSweep, summary: dict[str, Any], out: Path) -> None:
    """``summary.json``, ``runs.json`` (every row in full, start configurations included) and
    ``sweep.csv`` (one line per start), as one set (all or none)."""
    with output_set(Path(out)) as staging:
        _write_start_sweep_files(done, summary, staging)


def _write_start_sweep_files(done: StartSweep, summary: dict[str, Any], out: Path) -> None:
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    write_text_atomic(out / "runs.json", json.dumps(done.rows, indent=1) + "\n")
    buf = io.StringIO()
    writer = csv.writer(buf)
    joints = []
    if done.rows:  # the start's joint angles, to rerun one: q0_right_1 …
        q0 = done.rows[0]["q0"]
        arms = zip(summary["arms"], q0, strict=True)
        joints = [f"q0_{side}_{j + 1}" for side, q in arms for j in range(len(q))]
    writer.writerow(
        ["start", "success", "failed", "reason", *CSV_METRICS, "sim_s", "wall_s", *joints]
    )
    for r in done.rows:
        m = r["metrics"]
        writer.writerow([
            r["start"], r["success"], r["failed"] or "", r["reason"],
            *("" if m.get(k) is None else m[k] for k in CSV_METRICS),
            r["sim_s"], r["wall_s"], *(v for arm in r["q0"] for v in arm),
        ])  # fmt: skip
    write_text_atomic(out / "sweep.csv", buf.getvalue())


__all__ = ["check_start_sweep", "run_start_sweep_command", "start_sweep_summary", "summary_lines"]
