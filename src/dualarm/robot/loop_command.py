"""``dualarm run grasp --robot mujoco|mujoco-panda [--loop KEY=VALUE …]``: the closed loop from the
command line — one run from the scenario's start configuration, its summary, outputs, figure
and animation."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from dualarm.console import fail, progress_bar
from dualarm.errors import ScenarioError
from dualarm.netcdf_files import write_netcdf
from dualarm.output_sets import output_set, published
from dualarm.outputs import write_text_atomic
from dualarm.robot.loop_phases import LIFT_FRACTION
from dualarm.robot.loop_settings import approach_driver, parse_loop
from dualarm.robot.physics_loop import ClosedLoopResult, LoopProblem

EXIT_FAILED = 3  # as a run that did not arrive


def loop_summary(result: ClosedLoopResult, scenario: Any) -> dict[str, Any]:
    """The command line's JSON: ``arrived``/``converged`` are the grasp's success."""
    return {
        "scenario": scenario.name,
        "kind": scenario.kind,
        "law": result.law,
        "arrived": result.success,
        "converged": result.success,
        "reason": result.reason,
        "robot": result.summary(),
    }


def summary_lines(r: dict[str, Any]) -> list[str]:
    m, s = r["metrics"], r["settings"]
    verdict = "SUCCESS" if r["success"] else f"FAILED at {r['failed'] or 'the end'}"
    lines = [
        f"closed loop {r['robot']} ({approach_driver(r['law'], s['controller'])}, "
        f"{s['rate_hz']:g} Hz, noise "
        f"{s['noise_position'] * 1e3:g} mm / {s['noise_heading']:g} rad, delay "
        f"{s['delay_ticks']} ticks): {verdict}: {r['reason']}",
        "  checks: "
        + ", ".join(
            f"{k} {'ok' if v else ('—' if v is None else 'FAIL')}" for k, v in r["checks"].items()
        ),
        "  phases: " + ", ".join(f"{k} {v:.3g} s" for k, v in r["phase_times"].items()),
    ]
    if m["twist_error_linear_rms"] is not None:
        lines.append(
            "  commanded vs executed hand twist: RMS "
            f"{m['twist_error_linear_rms'] * 1e3:.3g} mm/s, "
            f"{m['twist_error_angular_rms']:.3g} rad/s (max {m['twist_error_linear_max']:.3g} m/s, "
            f"{m['twist_error_angular_max']:.3g} rad/s)"
        )
    if m.get("object_rise") is not None:
        lift = s["lift"]
        lines.append(
            f"  object rose {m['object_rise'] * 1e3:.1f} mm of the {lift * 1e3:g} mm commanded "
            f"(--loop lift; the check passes from {LIFT_FRACTION * lift * 1e3:g} mm, "
            f"{LIFT_FRACTION:.0%} of it)"
        )
    lines.append(
        f"  {r['sim_s']:.3g} s simulated in {r['wall_s']:.3g} s wall "
        f"({r['real_time_factor']:.2f}× real time)"
    )
    return lines


def write_loop_outputs(result: ClosedLoopResult, summary: dict, out: Path) -> dict[str, Path]:
    """``summary.json`` and ``robot.nc`` (every tick: poses, commanded and executed twists…),
    as one set (both or neither)."""
    with output_set(Path(out)) as staging:
        written = {"summary": staging / "summary.json"}
        write_text_atomic(written["summary"], json.dumps(summary, indent=2) + "\n")
        if result.records:
            written["robot"] = write_netcdf(loop_dataset(result), staging / "robot.nc")
    return published(written, staging, Path(out))


def loop_dataset(result: ClosedLoopResult):
    """Every recorded tick of a closed-loop run as a Dataset (``robot.nc``)."""
    import xarray as xr

    rec = result.records
    ds = xr.Dataset(coords={"time": rec["t"], "agent": result.agents, "pose": ["x", "y", "theta"]})
    ds["arm"] = (("agent",), list(result.sides))
    ds["phase"] = (("time",), rec["phase"])
    ds.attrs["phases"] = "0 approach, 1 lower, 2 close, 3 squeeze, 4 lift, 5 hold"
    for key in ("pose", "seen", "goal"):
        ds[key] = (("time", "agent", "pose"), rec[key])
    for key in ("u", "omega", "u_raw", "omega_raw", "goal_distance", "heading_error",
                "manipulability", "damping", "hold_error"):  # fmt: skip
        ds[key] = (("time", "agent"), rec[key])
    ds["twist_commanded"] = (("time", "agent", "twist"), rec["twist_cmd"])
    ds["twist_executed"] = (("time", "agent", "twist"), rec["twist_exe"])
    ds = ds.assign_coords(twist=["vx", "vy", "omega"])
    ds["q"] = (("time", "agent", "joint"), rec["q"])
    ds["q_command"] = (("time", "agent", "joint"), rec["q_cmd"])  # the servos' set point
    ds["qdot_command"] = (("time", "agent", "joint"), rec["qdot"])  # after the safety filter
    ds["link_clearance"] = (("time", "agent"), rec["clearance"])  # nearest, over the links
    ds["object"] = (("time", "xyz"), rec["object"])
    ds["finger_offset"] = (("time", "agent", "finger", "axis"), rec["fingers"])
    ds["retreating"] = (("time", "agent"), np.asarray(rec["retreat"], bool))
    return ds


def prepared_problem(robot: str, sc, law: str, settings) -> LoopProblem:
    """The closed loop's problem (its C tick compiled on an arm pair's first run, about a
    minute); Ctrl-C meanwhile exits 130 with one line."""
    try:
        return LoopProblem(robot, sc, law, settings)
    except KeyboardInterrupt:
        fail("while preparing the controller; nothing written", 130, "interrupted")


PREPARING = "{robot}: preparing the controller (an arm pair's first run compiles it: a minute)"


def _run(plan, sc, law: str, settings, *, quiet: bool) -> tuple[ClosedLoopResult, LoopProblem]:
    """The problem made and run once, with a progress bar on stderr unless ``quiet``."""
    with progress_bar("{task.fields[when]}", quiet=quiet) as bar:
        task = bar.add_task(PREPARING.format(robot=plan.robot), total=None, when="")
        prob = prepared_problem(plan.robot, sc, law, settings)
        bar.update(task, description=f"closed loop {plan.robot}")

        def report(t: float, t_max: float) -> None:
            bar.update(task, completed=t, total=t_max, when=f"t = {t:.1f} s (at most {t_max:g})")

        q0 = np.stack([plan.q0[side] for side in prob.sides])
        return prob.run(q0, report=None if quiet else report), prob


def run_closed_loop_command(
    sc,
    plan,
    *,
    law: str | None,
    loop: list[str] | None,
    out: Path | None,
    plot: Path | None,
    animate: Path | None,
    json_: bool,
    allow_failure: bool,
) -> int:
    """Run, report, write; returns the exit status (0 success, 3 failure)."""
    settings = parse_loop(loop)
    if plot is not None and plot.suffix.lower() != ".png":
        raise ScenarioError("--plot", "the closed loop draws PNG figures (name ending in .png)")
    if not settings.record and (plot is not None or animate is not None or out is not None):
        option = "--plot" if plot is not None else "--animate" if animate is not None else "--out"
        raise ScenarioError(option, "needs the run's ticks: drop --loop record=false")
    result, prob = _run(plan, sc, law or sc.arms.law, settings, quiet=json_)
    summary = loop_summary(result, sc)
    if result.interrupted:
        when = result.reason.removeprefix("interrupted ")  # "at t = … s, in phase …"
        if out is None:
            keep = "nothing written (give --out DIR to keep it)"
            fail(f"{when}; {keep}", 130, "interrupted")
        if not result.metrics["ticks"]:
            fail(f"{when}, before its first tick finished; nothing written", 130, "interrupted")
        written = write_loop_outputs(result, summary, out)
        kept = written.get("robot", written["summary"])
        fail(f"{when}; the run so far is in {kept}", 130, "interrupted")
    try:
        return _report(result, prob, summary, out=out, plot=plot, animate=animate, json_=json_,
                       allow_failure=allow_failure)  # fmt: skip
    except KeyboardInterrupt:  # the run is done: writing its files and pictures was stopped
        fail("after the run, while writing its outputs and figures", 130, "interrupted")


def _report(result, prob, summary, *, out, plot, animate, json_, allow_failure) -> int:
    if out is not None:
        write_loop_outputs(result, summary, out)
    if plot is not None or animate is not None:
        from dualarm.robot.loop_animate import animate_loop, plot_loop

        if plot is not None:
            plot_loop(prob, result, plot)
        if animate is not None:
            anim = animate_loop(prob, result, animate)
    if json_:
        sys.stdout.write(json.dumps(summary) + "\n")
    else:
        for line in summary_lines(summary["robot"]):
            print(line)
        for label, path in (("outputs", out), ("figure", plot)):
            if path is not None:
                print(f"{label}: {path}")
        if animate is not None:
            print(f"animation: {anim}")
    return 0 if result.success or allow_failure else EXIT_FAILED


__all__ = ["loop_summary", "run_closed_loop_command", "summary_lines", "write_loop_outputs"]
