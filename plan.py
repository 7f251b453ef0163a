"""Plan paths for two cooperating Dubins vehicles; see ``python plan.py --help``."""

import sys


def _main() -> int:
    """``planner.app.cli.main``; Ctrl-C while the package loads is ``interrupted`` and 130 too."""
    try:
        from planner.app.cli import main
    except KeyboardInterrupt:  # the first second: numpy, numba, OMPL load
        print("interrupted", file=sys.stderr)
        return 130
    return main()


if __name__ == "__main__":
    sys.exit(_main())
