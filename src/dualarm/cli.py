"""The ``dualarm`` command line (typer + rich).

Contract: ``dualarm list``; ``dualarm run NAME|FILE.toml [--law 1|2|first-z] [--set k=v ...]
[--solver rk4|dopri5] [--out DIR] [--plot FILE.png] [--json] [--csv]``. Bad input exits with
status 2 and one line naming the field; a numerical fault is reported in the summary.
"""

from __future__ import annotations

import gc
import json
import os
import sys
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from dualarm.config import configure
from dualarm.console import (
    err_console,
    fail,
    handle_termination,
    interrupted_status,
    plain,
    progress_bar,
)
from dualarm.errors import ScenarioError
from dualarm.fallback import EvaluationFallbackWarning
from dualarm.laws.registry import law_choices, resolve_law
from dualarm.outputs import FIGURE_SUFFIXES, check_dir, check_file
from dualarm.plugins import load_plugin_file
from dualarm.work import Work, check_size

if TYPE_CHECKING:
    from dualarm.robot.run import RobotRun
    from dualarm.trajectory import Trajectory

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    context_settings={"help_option_names": ["-h", "--help"]},
    help="Dual-arm navigation-function control (Vizins, KTH 2011) in JAX.",
)


def _flags_without_type() -> None:
    """typer prints a type after every option, ``<bool>`` after flags (``--json``, ``--help``)
    too; a flag takes no value, so show none."""
    from typer.core import TyperOption

    shown = TyperOption.display_type_rich

    def display_type_rich(self, ctx):
        return None if self.is_flag else shown(self, ctx)

    TyperOption.display_type_rich = display_type_rich  # type: ignore[method-assign]  # no hook


_flags_without_type()


def _print_version(value: bool) -> None:
    if value:
        from dualarm import __version__

        print(f"dualarm {__version__}")
        raise typer.Exit()


_FORMAT_WARNING = warnings.formatwarning


def _format_warning(message, category, filename, lineno, line=None) -> str:
    """A fallback warning on the command line: one line on stderr, like the errors."""
    if issubclass(category, EvaluationFallbackWarning):
        return f"warning: {message}\n"
    return _FORMAT_WARNING(message, category, filename, lineno, line)


@app.callback()
def _main(
    version: Annotated[
        bool,
        typer.Option(
            "--version", callback=_print_version, is_eager=True, help="Print the version and exit"
        ),
    ] = False,
    plugin: Annotated[
        list[Path] | None,
        typer.Option(
            "--plugin",
            help="Load FILE.py first: a module that registers laws, obstacle shapes or scenario "
            "kinds (dualarm.extend; repeatable; docs/extending.md)",
        ),
    ] = None,
) -> None:
    """Dual-arm navigation-function control (Vizins, KTH 2011) in JAX."""
    configure()  # every command: float64 and the reproducible ISA before any computation
    # figures are files: matplotlib's file-only backend, whatever the display (read when
    # matplotlib is first imported; an MPLBACKEND of the user's own wins)
    os.environ.setdefault("MPLBACKEND", "Agg")
    warnings.formatwarning = _format_warning
    try:
        for file in plugin or []:
            load_plugin_file(file)
    except ScenarioError as exc:
        _fail(str(exc))


# `dualarm run` exit status when the run did not arrive (see --allow-unconverged)
EXIT_NOT_ARRIVED = 3


def _fail(message: str) -> None:
    fail(message)


LISTS = ("scenarios", "laws", "shapes", "kinds")


@app.command("list")
def list_scenarios(
    what: Annotated[
        str, typer.Argument(help=f"What to list: {', '.join(LISTS)} (with the plugins')")
    ] = "scenarios",
) -> None:
    """The built-in scenarios (or the registered laws, obstacle shapes, scenario kinds), one
    per line: wrapped to a terminal's width, one plain line each into a pipe (tools parse it)."""
    if what not in LISTS:
        _fail(f"list: {what!r} is not one of {', '.join(LISTS)}")
    entries = _catalogue(what)
    width = max(len(name) for name, _ in entries)
    for name, text in entries:
        print(_entry(name, text, width).rstrip())


def _catalogue(what: str) -> list[tuple[str, str]]:
    """``(name, description)`` of every item of one list."""
    if what == "laws":
        from dualarm.laws.registry import LAWS

        return [
            (name, f"{law.title}" + (f" (also {', '.join(law.aliases)})" if law.aliases else ""))
            for name, law in LAWS.items()
        ]
    if what == "shapes":
        from dualarm.fields.obstacles import SHAPES

        return [(name, _module_summary(cls)) for name, cls in SHAPES.items()]
    if what == "kinds":
        from dualarm.scenario_kind import KINDS

        return [(name, _module_summary(type(kind))) for name, kind in KINDS.items()]
    from dualarm.scenario_files import builtin_names, load_raw

    return [(name, str(load_raw(name).get("description", ""))) for name in builtin_names()]


def _module_summary(cls: type) -> str:
    """The first paragraph of the docstring of the module defining ``cls``, on one line."""
    doc = cls.__doc__ or sys.modules[cls.__module__].__doc__ or ""
    return " ".join(doc.strip().split("\n\n")[0].replace("``", "").split())


def _entry(name: str, text: str, width: int) -> str:
    """``name  text``, the text wrapped under itself to the terminal's width on a terminal."""
    import shutil
    import textwrap

    head = f"{name:<{width}}  "
    if not sys.stdout.isatty():
        return head + text
    columns = max(40, shutil.get_terminal_size().columns)
    return textwrap.fill(text, columns, initial_indent=head, subsequent_indent=" " * len(head))


@app.command()
def show(
    scenario: Annotated[str, typer.Argument(help="Built-in name (see `dualarm list`)")],
) -> None:
    """Print a built-in scenario's TOML: `dualarm show fig4 > mine.toml` starts your own."""
    from dualarm.scenario_files import builtin_names, builtin_path

    if scenario not in builtin_names():
        _fail(f"scenario: {scenario!r} is not a built-in scenario ({', '.join(builtin_names())})")
    sys.stdout.write(builtin_path(scenario).read_text(encoding="utf-8"))


@app.command()
def run(
    scenario: Annotated[
        str, typer.Argument(help="Built-in name (see `dualarm list`) or a TOML file")
    ],
    law: Annotated[
        str | None,
        typer.Option(
            help=f"A law by name or alias: {law_choices()}, or a plugin's (default: the "
            "scenario's law, else modulated)"
        ),
    ] = None,
    set_: Annotated[
        list[str] | None, typer.Option("--set", help="Override a field: key=value")
    ] = None,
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
    json_: Annotated[
        bool, typer.Option("--json", help="Print the summary as one JSON object")
    ] = False,
    robot: Annotated[
        str | None,
        typer.Option(
            help="Drive two arms with the agents: planar, spatial (kinematics, replaying the "
            "agents' path), mujoco / mujoco-panda (the laws in MuJoCo's physics loop, "
            "docs/robot.md) or mujoco-replay (the planar pair replaying the path in MuJoCo)"
        ),
    ] = None,
    loop: Annotated[
        list[str] | None,
        typer.Option(
            "--loop",
            help="With --robot mujoco|mujoco-panda: KEY=VALUE, e.g. rate_hz=250, "
            "noise_position=0.001, noise_heading=0.01, delay_ticks=2 (docs/robot.md)",
        ),
    ] = None,
    animate: Annotated[
        Path | None, typer.Option(help="With --robot: the arms moving, FILE.gif or FILE.mp4")
    ] = None,
    yes: Annotated[
        bool, typer.Option("--yes", help="Run even past the work limits (docs/scenarios.md)")
    ] = False,
) -> None:
    """Simulate a scenario and report whether it converged.

    Exit status: 0 when the run arrived (converged, or stopped where the scenario declares its
    goal blocked), 3 when an end-effector or grasp run did not (stalled, time or step limit, a
    numerical fault; 0 with --allow-unconverged), 2 on bad input, 130 when interrupted (143 on
    SIGTERM, 129 on SIGHUP: the run so far kept with --out, as for Ctrl-C).
    """
    from dualarm.config import enable_compilation_cache
    from dualarm.scenario_kind import kind_of, load_scenario
    from dualarm.simulate import simulate

    try:
        law = resolve_law(law)
        _check_outputs(out, plot, csv)
        if animate is not None:
            from dualarm.robot.animate import check_animate_option

            check_animate_option(animate, robot)
            check_file(animate, "--animate")
        sc = load_scenario(scenario, set_ or [])
        kind = kind_of(sc)
        evaluation = kind.evaluation(sc, evaluation)
        _announce(kind.work(sc), yes, quiet=json_)
        try:  # compiled code (XLA's and the generated C) kept across runs
            enable_compilation_cache()
        except OSError as exc:
            raise ScenarioError(
                "DUALARM_CACHE_DIR", f"cannot use it as a directory: {exc}"
            ) from exc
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
            raise ScenarioError("--loop", "needs --robot mujoco or mujoco-panda (the closed loop)")
        choices: dict[str, Any] = {
            "law": law,
            "solver": solver,
            "theta_nh": theta_nh,
            "evaluation": evaluation,
        }
        traj: Trajectory | RobotRun  # the agents' run, then (--robot) what the arms did
        if json_:
            traj = simulate(sc, **choices)
        else:
            with progress_bar("t = {task.completed:.3g} / {task.total:.3g} s") as bar:
                # compiling (seconds, cold) until the first segment reports
                task = bar.add_task(f"{plain(sc.name)} (compiling)", total=kind.t_max(sc))
                traj = simulate(
                    sc,
                    **choices,
                    progress=lambda t, _tmax: bar.update(
                        task, completed=t, description=plain(sc.name)
                    ),
                )
        if traj.reason == "interrupted":
            _report_interrupt(traj, out, csv)
        if robot is not None:
            traj = drive(robot_plan, traj)
        if animate is not None:
            from dualarm.robot.animate import animate_with_progress

            # --animate needs --robot (check_animate_option): traj is the RobotRun
            anim = animate_with_progress(traj, animate, quiet=json_)  # type: ignore[arg-type]
    except ScenarioError as exc:
        _fail(str(exc))
        return
    except KeyboardInterrupt:  # compiling, or before the first segment ended: nothing to keep
        fail("before the first segment finished; nothing written", 130, "interrupted")
    summary = traj.summary()
    try:
        if out is not None:
            traj.write_outputs(out, csv=csv)
        if plot is not None:
            traj.plot(plot)
    except ScenarioError as exc:  # an output this kind cannot give (--csv of a plugin kind)
        _fail(str(exc))
    except OSError as exc:
        _fail(f"cannot write {exc.filename or out or plot}: {exc.strerror or exc}")
    if json_:
        sys.stdout.write(json.dumps(summary) + "\n")
    else:
        _print_summary(kind.summary_lines(summary), summary, out, plot)
        if animate is not None:
            w, h = anim.size
            print(f"animation: {anim.path}: {anim.frames} frames, {w}×{h} px, {anim.fps:g} fps")
    # end effectors and grasps say whether they arrived; fingers alone are judged by their
    # margins (fig9–fig13 put goals outside the allowed set on purpose and end at t_max)
    if summary.get("arrived") is False and not allow_unconverged:
        raise typer.Exit(code=EXIT_NOT_ARRIVED)


ANNOUNCE_BODY_STEPS = 1e8  # runs longer than about a minute say how big they are


def _announce(work: Work, yes: bool, quiet: bool) -> None:
    """Refuse work past the limits without --yes; say the size of a long run on stderr."""
    check_size(work, yes)
    if not quiet and work.body_steps > ANNOUNCE_BODY_STEPS:
        err_console().print(f"work: {plain(work.describe())}", highlight=False)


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


def _register_sweeps() -> None:
    from dualarm.sweep.cli import map_, sweep

    app.command("sweep")(sweep)
    app.command("map")(map_)


_register_sweeps()
from dualarm.viz.commands import register as _register_viz  # noqa: E402

_register_viz(app)  # animate, field, view


def main() -> None:
    # what the imports built lives as long as the process: keep the collector from rescanning
    # it in every collection during the run (~50 ms of garbage collection in `run fig4`)
    gc.freeze()
    handle_termination()  # SIGTERM, SIGHUP: as Ctrl-C, with their own exit status
    try:
        app()
    except ScenarioError as exc:  # raised outside a command (should not happen)
        err_console().print(f"error: {plain(exc)}")
        sys.exit(2)
    except OSError as exc:  # a disk that fills or fails mid-write: one line, not a traceback
        err_console().print(f"error: {plain(exc.filename or '')}: {plain(exc.strerror or exc)}")
        sys.exit(2)
    except KeyboardInterrupt:  # outside a command's own handling
        err_console().print("interrupted")
        sys.exit(interrupted_status())
    except RecursionError:
        err_console().print("error: input nested too deeply to read")
        sys.exit(2)
    except Exception as exc:  # anything else: one line, the traceback on request
        if os.environ.get("DUALARM_DEBUG"):
            raise
        text = " ".join(str(exc).split())[:300]
        err_console().print(
            f"error: unexpected {type(exc).__name__}: {plain(text)} "
            "(set DUALARM_DEBUG=1 for the traceback, and please report it)",
            soft_wrap=True,
            highlight=False,
        )
        sys.exit(2)


if __name__ == "__main__":
    main()
