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


@functools.cache
def err_console() -> Console:
    """rich's console on stderr, made when first needed (`run --json` never loads rich)."""
    from rich.console import Console

    return Console(stderr=True)


def plain(text: object) -> str:
    """``text`` escaped for rich markup (shown literally)."""
    from rich.markup import escape

    return escape(str(text))


def fail(message: str, code: int = 2, label: str = "error") -> NoReturn:
    """Print ``label: message`` as one line on stderr and exit with ``code``."""
    one_line = " ".join(str(message).split())
    err_console().print(f"[bold red]{label}:[/] {plain(one_line)}", highlight=False, soft_wrap=True)
    raise typer.Exit(code=code)
