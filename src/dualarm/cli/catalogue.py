"""``dualarm list`` and ``dualarm show``: what is built in and registered."""

from __future__ import annotations

import sys
from typing import Annotated

import typer

from dualarm.console import fail

LISTS = ("scenarios", "laws", "shapes", "kinds", "robots")


def list_scenarios(
    what: Annotated[
        str, typer.Argument(help=f"What to list: {', '.join(LISTS)} (with the plugins')")
    ] = "scenarios",
) -> None:
    """The built-in scenarios, or the registered laws, obstacle shapes, scenario kinds or the
    robots --robot drives.

    One per line: wrapped to a terminal's width; into a pipe, one plain line each (tools parse
    it)."""
    if what not in LISTS:
        fail(f"list: {what!r} is not one of {', '.join(LISTS)}")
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
    if what == "robots":
        from dualarm.robot.run import CLOSED_LOOP, ROBOT_DESCRIPTIONS

        return [
            (name, f"{'closed loop' if name in CLOSED_LOOP else 'no closed loop'}: {text}")
            for name, text in ROBOT_DESCRIPTIONS.items()
        ]
    from dualarm.scenario_files import builtin_names, load_raw

    return [(name, str(load_raw(name).get("description", ""))) for name in builtin_names()]


def robot_table_text(robot: str) -> str | None:
    """The ``[robot]`` table of a published robot of ``--robot`` as TOML, None if not one."""
    from dualarm.extras import available

    if not available("mujoco"):  # the robots are the robot extra's
        return None
    from dualarm.robot.model_robots import ROBOT_TABLES
    from dualarm.scenario_files import scenario_to_toml

    table = ROBOT_TABLES.get(robot)
    if table is None:
        return None
    body = scenario_to_toml(table)
    return (
        f"# {robot}'s table: add it to a grasp scenario and run it with --robot mujoco-model\n"
        f"[robot]\n" + body.replace("[[arms]]", "[[robot.arms]]")
    )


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


def show(
    scenario: Annotated[str, typer.Argument(help="Built-in name (see `dualarm list`)")],
) -> None:
    """Print a built-in scenario's TOML: `dualarm show fig4 > mine.toml` starts your own; a
    published robot's `[robot]` table (`dualarm show mujoco-ur5`), for a grasp scenario."""
    from dualarm.scenario_files import builtin_hint, builtin_names, builtin_path

    if scenario not in builtin_names():
        text = robot_table_text(scenario)
        if text is not None:
            sys.stdout.write(text)
            return
        fail(f"scenario: {scenario!r} is not a built-in scenario; {builtin_hint(scenario)}")
    sys.stdout.write(builtin_path(scenario).read_text(encoding="utf-8"))
