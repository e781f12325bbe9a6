"""The options ``dualarm run`` and ``dualarm sweep`` share, with one help text each."""

from __future__ import annotations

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
