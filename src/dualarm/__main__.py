"""`python -m dualarm` runs the command line, the same as the `dualarm` script."""

import sys

try:  # the command line's imports take a second or two: Ctrl-C then is one line, not a traceback
    from dualarm.cli import main
except KeyboardInterrupt:
    print("interrupted (while starting)", file=sys.stderr)
    sys.exit(130)

main()
