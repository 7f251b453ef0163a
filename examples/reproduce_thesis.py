"""Thin wrapper of ``coopnav reproduce`` for a checkout: see :mod:`planner.app.reproduce`."""

import sys

from planner.app.reproduce import main

if __name__ == "__main__":
    sys.exit(main())
