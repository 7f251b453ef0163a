"""Thin wrapper of ``coopnav observability`` for a checkout.

See :mod:`planner.app.observability_report`.
"""

import sys

from planner.app.observability_report import main

if __name__ == "__main__":
    sys.exit(main())
