"""The command line's terminal output: one rich console on stderr, and the one-line failure.

Everything printed through rich is markup, so any text that comes from the user (a scenario
name, a key, a value, a path) or quotes it (every error message) goes through :func:`plain`
first: ``[/x]`` in a name is shown, not interpreted.
"""

from __future__ import annotations

import functools
import os
import signal
import sys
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
    elapsed. ``quiet``: shows nothing (``--json``); nor does a bar whose stderr is not a
    terminal (a log file, a pipe: rich's transient bar left an empty line there)."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    middle = [MofNCompleteColumn() if c == "m/n" else TextColumn(c) for c in columns]
    console = err_console()
    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        *middle,
        TimeElapsedColumn(),
        console=console,
        transient=True,
        disable=quiet or not console.is_terminal,
    )


def plain(text: object) -> str:
    """``text`` escaped for rich markup (shown literally)."""
    from rich.markup import escape

    return escape(str(text))


EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports Ctrl-C


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP (a scheduler, ``timeout``, ``kill``, a closed terminal), raised where
    Ctrl-C would be: every command's Ctrl-C path keeps what it computed the same way, and the
    exit status is 128 + the signal's number (143, 129) as a shell reports it."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


_received: list[int] = []  # the termination signal this process received, if any


def _raise_terminated(signum: int, frame: object) -> None:
    if not _received:
        _received.append(signum)
    raise Terminated(signum)


def handle_termination() -> None:
    """SIGTERM and SIGHUP end the command line's commands as Ctrl-C does (:class:`Terminated`,
    a KeyboardInterrupt), in the main thread; elsewhere (an embedding program) nothing changes."""
    for name in ("SIGTERM", "SIGHUP"):
        if hasattr(signal, name):
            try:
                signal.signal(getattr(signal, name), _raise_terminated)
            except ValueError:  # not the main thread
                return


def interrupted_status() -> int:
    """The exit status of a command that was interrupted: 130 for Ctrl-C, 143 for SIGTERM, 129
    for SIGHUP."""
    return 128 + _received[0] if _received else EXIT_INTERRUPTED


class EarlyReaderTolerant:
    """stdout for the command line: when its reader leaves early (``dualarm run fig4 | head -1``)
    the rest of what is printed is dropped instead of ending the command (click ends it with
    status 1 at the first write, perhaps before ``--out`` was written). The command finishes,
    keeps its outputs and exits with its own status."""

    def __init__(self, stream):
        self._stream = stream
        self.reader_left = False

    def _drop_the_rest(self) -> None:
        self.reader_left = True
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, self._stream.fileno())  # the interpreter's own flush at exit too
        os.close(devnull)

    def write(self, text: str) -> int:
        if not self.reader_left:
            try:
                return self._stream.write(text)
            except BrokenPipeError:
                self._drop_the_rest()
        return len(text)

    def flush(self) -> None:
        if not self.reader_left:
            try:
                self._stream.flush()
            except BrokenPipeError:
                self._drop_the_rest()

    def __getattr__(self, name: str):
        return getattr(self._stream, name)


def tolerate_early_readers() -> None:
    """Wrap this process's stdout in :class:`EarlyReaderTolerant` (the command line's main)."""
    if not isinstance(sys.stdout, EarlyReaderTolerant) and sys.stdout is not None:
        sys.stdout = EarlyReaderTolerant(sys.stdout)


def fail(message: str, code: int = 2, label: str = "error") -> NoReturn:
    """Print ``label: message`` as one line on stderr and exit with ``code`` (an interruption's
    130 becomes the status of the termination signal received, labelled with its name)."""
    if code == EXIT_INTERRUPTED and _received:
        code = interrupted_status()
        label = f"{label} ({signal.Signals(_received[0]).name})"
    one_line = " ".join(str(message).split())
    err_console().print(f"[bold red]{label}:[/] {plain(one_line)}", highlight=False, soft_wrap=True)
    raise typer.Exit(code=code)
