"""Plan paths for two cooperating Dubins vehicles; see ``python plan.py --help``."""

import sys

from planner.app.cli import main

if __name__ == "__main__":
    sys.exit(main())
