"""``dualarm run``: simulate one scenario (its agents, and with ``--robot`` the arms), report
through the scenario's kind, keep what was asked for."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from dualarm.cli import options
from dualarm.console import err_console, fail, plain, progress_bar
from dualarm.errors import ScenarioError
from dualarm.laws.registry import resolve_law
from dualarm.output_sets import claim_folder
from dualarm.outputs import FIGURE_SUFFIXES, check_dir, check_file
from dualarm.work import Work, check_size

if TYPE_CHECKING:
    from dualarm.end_effectors.trajectory import Trajectory
    from dualarm.robot.run import RobotRun

# `dualarm run` exit status when the run did not arrive (see --allow-unconverged)
EXIT_NOT_ARRIVED = 3


def run(
    scenario: options.Scenario,
    law: options.Law = None,
    set_: options.Set = None,
    allow_unconverged: Annotated[
        bool,
        typer.Option(
            "--allow-unconverged",
            help=f"Exit 0 even when the run did not arrive (default: exit {EXIT_NOT_ARRIVED})",
        ),
    ] = False,
    solver: Annotated[
        str | None,
        typer.Option(
            help="rk4 (fixed step, the default) or dopri5 (adaptive: fewer steps on smooth "
            "runs, far more where an agent rests on a switch; docs/reproduction.md)"
        ),
    ] = None,
    theta_nh: Annotated[str | None, typer.Option(help="Reading of (4.7): dipole or thesis")] = None,
    evaluation: Annotated[
        str,
        typer.Option(
            help="auto (native where a C compiler is found, else array), array, native, or "
            "elementwise (a sweep row's arithmetic, to replay it)"
        ),
    ] = "auto",
    out: Annotated[
        Path | None, typer.Option(help="Write trajectory.nc and summary.json here")
    ] = None,
    plot: Annotated[Path | None, typer.Option(help="Write the figure to this PNG")] = None,
    csv: Annotated[
        bool, typer.Option("--csv", help="With --out, also write trajectory.csv")
    ] = False,
    json_: options.Json = False,
    robot: Annotated[
        str | None,
        typer.Option(
            help="Drive two arms with the agents: planar, spatial (kinematics, replaying the "
            "agents' path), mujoco / mujoco-panda / mujoco-baxter / mujoco-ur5 / mujoco-panda-urdf "
            "(the laws in MuJoCo's physics loop, "
            "docs/robot.md) or mujoco-replay (the planar pair replaying the path in MuJoCo)"
        ),
    ] = None,
    loop: options.Loop = None,
    animate: Annotated[
        Path | None, typer.Option(help="With --robot: the arms moving, FILE.gif or FILE.mp4")
    ] = None,
    yes: options.Yes = False,
) -> None:
    """Simulate a scenario and report whether it converged.

    Exit status: 0 when the run arrived (converged, or stopped where the scenario declares its
    goal blocked), 3 when an end-effector or grasp run did not (stalled, time or step limit, a
    numerical fault; 0 with --allow-unconverged), 2 on bad input, 130 when interrupted (143 on
    SIGTERM, 129 on SIGHUP: the run so far kept with --out, as for Ctrl-C).
    """
    try:
        law = resolve_law(law)
        _check_outputs(out, plot, csv)
        if animate is not None:
            from dualarm.robot.animate import check_animate_option

            check_animate_option(animate, robot)
            check_file(animate, "--animate")
        sc, kind = _loaded(scenario, set_, yes, quiet=json_)
        evaluation = kind.evaluation(sc, evaluation)
        if robot is not None:  # reachability is checked here, before any simulation
            from dualarm.robot.run import CLOSED_LOOP, drive, plan_robot

            robot_plan = plan_robot(sc, robot)
            if robot in CLOSED_LOOP:  # the laws in the physics loop: no agents' run first
                from dualarm.robot.loop_command import run_closed_loop_command

                code = run_closed_loop_command(
                    sc, robot_plan, law=law, loop=loop, out=out,
                    plot=plot, animate=animate, json_=json_, allow_failure=allow_unconverged,
                )  # fmt: skip
                if code:
                    raise typer.Exit(code=code)
                return
        if loop:
            raise ScenarioError(
                "--loop",
                "needs --robot mujoco, mujoco-panda or another closed-loop robot "
                "(dualarm list robots)",
            )
        choices = {"law": law, "solver": solver, "theta_nh": theta_nh, "evaluation": evaluation}
        agents_run = _simulated(sc, kind, choices, quiet=json_)
        if agents_run.reason == "interrupted":
            _report_interrupt(agents_run, out, csv)
        traj: Trajectory | RobotRun = agents_run
        if robot is not None:  # what the arms did along the agents' run
            traj = drive(robot_plan, agents_run)
        anim = None
        if animate is not None:
            from dualarm.robot.animate import animate_with_progress

            # --animate needs --robot (check_animate_option): traj is the RobotRun
            anim = animate_with_progress(traj, animate, quiet=json_)  # type: ignore[arg-type]
    except ScenarioError as exc:
        fail(str(exc))
        return
    except KeyboardInterrupt:  # compiling, or before the first segment ended: nothing to keep
        fail("before the first segment finished; nothing written", 130, "interrupted")
    summary = _kept(traj, out, plot, csv)
    if json_:
        sys.stdout.write(json.dumps(summary) + "\n")
    else:
        _print_summary(kind.summary_lines(summary), summary, out, plot)
        if anim is not None:
            w, h = anim.size
            print(f"animation: {anim.path}: {anim.frames} frames, {w}×{h} px, {anim.fps:g} fps")
    # end effectors and grasps say whether they arrived; fingers alone are judged by their
    # margins (fig9–fig13 put goals outside the allowed set on purpose and end at t_max)
    if summary.get("arrived") is False and not allow_unconverged:
        raise typer.Exit(code=EXIT_NOT_ARRIVED)


def _loaded(scenario: str, set_: list[str] | None, yes: bool, quiet: bool) -> tuple[Any, Any]:
    """The validated scenario and its kind, its work checked and (when large) announced, the
    compilation cache on."""
    from dualarm.config import enable_compilation_cache
    from dualarm.scenario_kind import build_scenario, kind_of, raw_kind, raw_scenario

    options.say_reading(scenario, quiet)
    raw = raw_scenario(scenario, set_ or [])
    first = raw_kind(raw)
    early = first.raw_work(raw) if options.is_big_file(scenario) and first else None
    if early is not None:  # a large file: its size said before the seconds of validation
        _announce(early, yes, quiet=quiet)
    sc = build_scenario(raw)
    kind = kind_of(sc)
    work = kind.work(sc)
    if early is None or work != early:
        _announce(work, yes, quiet=quiet)
    try:  # compiled code (XLA's and the generated C) kept across runs
        enable_compilation_cache()
    except OSError as exc:
        raise ScenarioError("DUALARM_CACHE_DIR", f"cannot use it as a directory: {exc}") from exc
    return sc, kind


def _simulated(sc: Any, kind: Any, choices: dict[str, Any], quiet: bool) -> Trajectory:
    """The run, with a progress bar over the kind's time limit on stderr unless ``quiet``."""
    from dualarm.simulation import simulate

    if quiet:
        return simulate(sc, **choices)
    with progress_bar("t = {task.completed:.3g} / {task.total:.3g} s") as bar:
        # compiling (seconds, cold) until the first segment reports
        task = bar.add_task(f"{plain(sc.name)} (compiling)", total=kind.t_max(sc))
        return simulate(
            sc,
            **choices,
            progress=lambda t, _tmax: bar.update(task, completed=t, description=plain(sc.name)),
        )


def _kept(traj: Any, out: Path | None, plot: Path | None, csv: bool) -> dict[str, Any]:
    """The run's summary, after its outputs are written (one line and exit 2 if they cannot)."""
    summary = traj.summary()
    try:
        if out is not None:
            traj.write_outputs(out, csv=csv)
        if plot is not None:
            traj.plot(plot)
    except ScenarioError as exc:  # an output this kind cannot give (--csv of a plugin kind)
        fail(str(exc))
    except OSError as exc:
        fail(f"cannot write {exc.filename or out or plot}: {exc.strerror or exc}")
    return summary


# runs longer than about ten seconds here (≈ 1 µs per body-step: fig4 4e5 in 0.4 s, a
# 10 000-agent swarm's 1e8 in 77 s) say how big they are
ANNOUNCE_BODY_STEPS = 1e7


def _announce(work: Work, yes: bool, quiet: bool) -> None:
    """Refuse work past the limits without --yes; say the size of a long run on stderr."""
    check_size(work, yes)
    if not quiet and work.body_steps >= ANNOUNCE_BODY_STEPS:
        err_console().print(f"work: {plain(work.describe())}", highlight=False, soft_wrap=True)


def _report_interrupt(traj, out: Path | None, csv: bool) -> None:
    """Ctrl-C during the simulation: the partial run written (with --out), its path said,
    exit status 130 as a shell reports SIGINT."""
    t = float(traj.summary()["t_final"])
    if out is None:
        fail(f"at t = {t:.4g} s; nothing written (give --out DIR to keep it)", 130, "interrupted")
    written = traj.write_outputs(out, csv=csv)
    fail(f"at t = {t:.4g} s; the run so far is in {written['trajectory']}", 130, "interrupted")


RUN_FILES = ("trajectory.nc", "trajectory.csv", "summary.json", "robot.nc")


def _check_outputs(out: Path | None, plot: Path | None, csv: bool) -> None:
    """Reject unusable output paths before any simulation time is spent."""
    if csv and out is None:
        raise ScenarioError("--csv", "needs --out DIR to write trajectory.csv into")
    check_dir(out, "--out", files=RUN_FILES)
    claim_folder(out)
    if plot is not None:
        if plot.suffix.lower() not in FIGURE_SUFFIXES:
            raise ScenarioError("--plot", f"file name must end in {', '.join(FIGURE_SUFFIXES)}")
        check_file(plot, "--plot")


def _print_summary(lines: list[str], s: dict, out: Path | None, plot: Path | None) -> None:
    """The kind's summary lines, the verdict coloured; then the arms' and the outputs."""
    from rich.console import Console

    colour = "green" if s.get("converged", s.get("arrived")) else "yellow"
    Console().print(plain(lines[0]), style=colour, soft_wrap=True, highlight=False)
    for line in lines[1:]:
        print(line)
    if "robot" in s:
        from dualarm.robot.run import summary_lines

        for line in summary_lines(s["robot"]):
            print(line)
    for label, path in (("outputs", out), ("figure", plot)):
        if path is not None:
            print(f"{label}: {path}")
