"""The options ``dualarm run`` and ``dualarm sweep`` share, with one help text each."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from dualarm.laws.registry import law_choices

Scenario = Annotated[str, typer.Argument(help="Built-in name (see `dualarm list`) or a TOML file")]
Set = Annotated[list[str] | None, typer.Option("--set", help="Override a field: key=value")]
Law = Annotated[
    str | None,
    typer.Option(
        help=f"A law by name or alias: {law_choices()}, or a plugin's (default: the scenario's law)"
    ),
]
Json = Annotated[bool, typer.Option("--json", help="Print the summary as one JSON object")]
Yes = Annotated[
    bool, typer.Option("--yes", help="Run even past the work limits (docs/scenarios.md)")
]
Loop = Annotated[
    list[str] | None,
    typer.Option(
        "--loop",
        help="With --robot mujoco|mujoco-panda: KEY=VALUE, e.g. rate_hz=250, "
        "noise_position=0.001, noise_heading=0.01, delay_ticks=2 (repeatable; docs/robot.md)",
    ),
]


BIG_FILE = 2**20  # bytes: a scenario file this large takes seconds to read (100 000
# obstacles, 3 MB: 4 s to the work estimate), so reading it is said first


def file_size(scenario: str) -> int:
    """The bytes of a scenario file (0: a built-in name, or a path the loader will refuse)."""
    path = Path(scenario)
    try:
        return path.stat().st_size if path.is_file() else 0
    except OSError:
        return 0


def is_big_file(scenario: str) -> bool:
    return file_size(scenario) >= BIG_FILE


def say_reading(scenario: str, quiet: bool) -> None:
    """One line on stderr before a large scenario file is read (nothing for built-ins)."""
    from dualarm.console import err_console, plain

    path, size = Path(scenario), file_size(scenario)
    if not quiet and size >= BIG_FILE:
        err_console().print(
            f"reading {plain(path)} ({size / 2**20:.1f} MB)…", highlight=False, soft_wrap=True
        )
