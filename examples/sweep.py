"""Run a parameter sweep on Dask; see ``python examples/sweep.py --help`` and planner.app.sweep.

Usage::

    python examples/sweep.py SWEEP.toml [--out DIR] [--serial | --workers N | --scheduler ADDRESS]
        [--quiet]

Writes ``DIR/results.csv`` (one row per cell), ``DIR/sweep.json`` and ``DIR/sweep.png``.
Needs ``dask[distributed]`` unless ``--serial`` (``pip install -e '.[sweep]'``).
"""

import sys

from planner.app.sweep import main

if __name__ == "__main__":
    sys.exit(main())
