"""Thin wrapper of ``coopnav consistency`` for a checkout: see :mod:`planner.app.consistency`."""

import sys

from planner.app.consistency import main

if __name__ == "__main__":
    sys.exit(main())
