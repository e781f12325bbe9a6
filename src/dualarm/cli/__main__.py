"""``python -m dualarm.cli``: the command line, as the ``dualarm`` script."""

from dualarm.cli.application import main

main()
