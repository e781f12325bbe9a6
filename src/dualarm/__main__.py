"""`python -m dualarm` runs the command line, the same as the `dualarm` script."""

from dualarm.cli import main

main()
