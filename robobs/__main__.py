"""``python -m robobs`` and the ``robobs`` command (pyproject's console script).

The command's modules import numpy, MuJoCo and Rerun (about a second, longer on a loaded
machine); a Ctrl-C meanwhile is caught here, so it ends as one later does in ``cli.main``:
one line and exit 130, not a traceback. (``import robobs`` itself is light: its names are
imported on first use, see ``robobs.__getattr__``.)"""

import sys


def main() -> int:
    try:
        from .cli import main as command      # the heavy imports
    except KeyboardInterrupt:
        print("robobs: interrupted", file=sys.stderr)
        return 130                            # cli.EXIT_INTERRUPTED (not imported yet)
    return command()


if __name__ == "__main__":
    sys.exit(main())
