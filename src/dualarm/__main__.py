"""``python -m dualarm`` and the ``dualarm`` script: the command line, started so that Ctrl-C or
a termination signal while it starts (its imports take a second or two) ends it with one line
and the signal's status, never a traceback (an interrupt inside an extension's import surfaced
as an ImportError)."""

import os
import signal

STARTING_SIGNALS = tuple(
    getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name)
)


def _while_starting(signum: int, frame: object) -> None:
    # nothing is computed or written yet: say so and leave at once
    os.write(2, b"interrupted (while starting): nothing was run\n")
    os._exit(128 + signum)


def entry() -> None:
    """Import the command line under :func:`_while_starting`, then run it with the handlers it
    installs itself (Ctrl-C and SIGTERM keep what a command computed)."""
    previous = {s: signal.signal(s, _while_starting) for s in STARTING_SIGNALS}
    from dualarm.cli import main

    for s, handler in previous.items():
        signal.signal(s, handler)
    main()


if __name__ == "__main__":
    entry()
