"""The command line's terminal output: one rich console on stderr, and the one-line failure.

Everything printed through rich is markup, so any text that comes from the user (a scenario
name, a key, a value, a path) or quotes it (every error message) goes through :func:`plain`
first: ``[/x]`` in a name is shown, not interpreted.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING, NoReturn

import typer

if TYPE_CHECKING:
    from rich.console import Console
    from rich.progress import Progress


@functools.cache
def err_console() -> Console:
    """rich's console on stderr, made when first needed (`run --json` never loads rich)."""
    from rich.console import Console

    return Console(stderr=True)


def progress_bar(*columns: str, quiet: bool = False) -> Progress:
    """A transient progress bar on stderr: the task's description, a bar, ``columns`` (text
    templates of the task, e.g. ``"{task.fields[when]}"``; ``"m/n"``: done of total), the time
    elapsed. ``quiet``: shows nothing (``--json``)."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    middle = [MofNCompleteColumn() if c == "m/n" else TextColumn(c) for c in columns]
    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        *middle,
        TimeElapsedColumn(),
        console=err_console(),
        transient=True,
        disable=quiet,
    )


def plain(text: object) -> str:
    """``text`` escaped for rich markup (shown literally)."""
    from rich.markup import escape

    return escape(str(text))


def fail(message: str, code: int = 2, label: str = "error") -> NoReturn:
    """Print ``label: message`` as one line on stderr and exit with ``code``."""
    one_line = " ".join(str(message).split())
    err_console().print(f"[bold red]{label}:[/] {plain(one_line)}", highlight=False, soft_wrap=True)
    raise typer.Exit(code=code)
