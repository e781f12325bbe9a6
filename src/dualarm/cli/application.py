"""The typer app: its global options (``--version``, ``--plugin``), the commands of this package
registered on it, and :func:`main`, the one place a process's failures become one line and an
exit status."""

from __future__ import annotations

import gc
import inspect
import os
import sys
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from dualarm.config import configure
from dualarm.console import (
    err_console,
    fail,
    handle_termination,
    interrupted_status,
    plain,
    tolerate_early_readers,
)
from dualarm.errors import ScenarioError
from dualarm.fallback import EvaluationFallbackWarning
from dualarm.plugins import load_plugin_file

if TYPE_CHECKING:
    pass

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


def _fail(message: str) -> None:
    fail(message)


def reflowed(doc: str | None) -> str | None:
    """A docstring as help: the lines of each paragraph joined, so that the terminal wraps them
    to its width (typer keeps a docstring's own line breaks, which break mid-sentence at 80
    columns)."""
    if doc is None:
        return None
    paragraphs = inspect.cleandoc(doc).split("\n\n")
    return "\n\n".join(" ".join(p.split()) for p in paragraphs)


def _register_commands() -> None:
    from dualarm.cli.catalogue import list_scenarios, show
    from dualarm.cli.pictures import animate_cmd, field_cmd, view_cmd
    from dualarm.cli.run import run
    from dualarm.cli.sweep import map_, sweep

    commands: dict[str, Callable[..., None]] = {
        "list": list_scenarios, "show": show, "run": run, "sweep": sweep, "map": map_,
        "animate": animate_cmd, "field": field_cmd, "view": view_cmd,
    }  # fmt: skip
    for name, function in commands.items():
        app.command(name, help=reflowed(function.__doc__))(function)


_register_commands()


def main() -> None:
    # what the imports built lives as long as the process: keep the collector from rescanning
    # it in every collection during the run (~50 ms of garbage collection in `run fig4`)
    gc.freeze()
    handle_termination()  # SIGTERM, SIGHUP: as Ctrl-C, with their own exit status
    tolerate_early_readers()  # `dualarm run fig4 | head -1`: the run still ends as it would
    try:
        app()
    except ScenarioError as exc:  # raised outside a command (should not happen)
        err_console().print(f"error: {plain(exc)}", highlight=False, soft_wrap=True)
        sys.exit(2)
    except OSError as exc:  # a disk that fills or fails mid-write: one line, not a traceback
        where = plain(exc.filename or "")
        why = plain(exc.strerror or exc)
        err_console().print(f"error: {where}: {why}", highlight=False, soft_wrap=True)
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
