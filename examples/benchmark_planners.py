"""Thin wrapper of ``coopnav benchmark`` for a checkout.

See :mod:`planner.app.benchmark_planners`.
"""

import sys

from planner.app.benchmark_planners import main

if __name__ == "__main__":
    sys.exit(main())
