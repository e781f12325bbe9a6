"""The ``dualarm`` command line (typer + rich), one module per command family.

Contract: ``dualarm list``; ``dualarm run NAME|FILE.toml [--law 1|2|first-z] [--set k=v ...]
[--solver rk4|dopri5] [--out DIR] [--plot FILE.png] [--json] [--csv]``; ``sweep``, ``map``,
``animate``, ``field``, ``view``. Bad input exits with status 2 and one line naming the field; a
numerical fault is reported in the summary.

* :mod:`~dualarm.cli.application` — the app, its global options, :func:`main`;
* :mod:`~dualarm.cli.options` — the options ``run`` and ``sweep`` share;
* :mod:`~dualarm.cli.catalogue` — ``list``, ``show``;
* :mod:`~dualarm.cli.run` — ``run``: one scenario, reported through its kind;
* :mod:`~dualarm.cli.sweep` — ``sweep``, ``map``;
* :mod:`~dualarm.cli.pictures` — ``animate``, ``field``, ``view``.
"""

from dualarm.cli.application import app, main
from dualarm.cli.run import EXIT_NOT_ARRIVED

__all__ = ["EXIT_NOT_ARRIVED", "app", "main"]
