"""Run a parameter sweep on Dask; see ``python examples/sweep.py --help`` and planner.app.sweep.

Usage::

    python examples/sweep.py SWEEP.toml [--out DIR] [--serial | --workers N | --scheduler ADDRESS]
        [--quiet]

Writes ``DIR/results.csv`` (one row per cell), ``DIR/sweep.json`` and ``DIR/sweep.png``.
Needs ``dask[distributed]`` unless ``--serial`` (``pip install -e '.[sweep]'``).
"""

import sys


def main(argv: list[str] | None = None) -> int:
    """``planner.app.sweep.main``; Ctrl-C while the package loads is ``interrupted`` and 130."""
    try:
        from planner.app.sweep import main as sweep_main
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    return sweep_main(argv)


if __name__ == "__main__":
    sys.exit(main())
