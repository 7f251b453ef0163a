"""Test trajectories and conformance checks for planners (estimation side: estimation.testing).

Importable, so that a planner or a part written outside coopnav can be checked
by the same suites as the built-in ones.  Nothing here is used by the product.
"""

from __future__ import annotations

import numpy as np

from planner.problem.trajectory import Trajectory


def weaving_pair(
    steps: int = 300, hold1: int = 40, in_line: bool = False, dt: float = 0.1
) -> Trajectory:
    """Out-of-phase sinusoids (separation 140–460 m); vehicle 1 arrives ``hold1`` steps early.

    ``in_line``: vehicle 1 flies straight and vehicle 2 weaves slightly 300 m behind
    it, so that vehicle 1's bearing to vehicle 2 stays within noise of ±π.
    """
    s = 30.0 * dt * np.arange(steps + 1)
    if in_line:
        p1 = np.column_stack([s, np.zeros_like(s)])
        p2 = np.column_stack([s - 300.0, 2.0 * np.sin(2 * np.pi * s / 300.0)])
    else:
        p1 = np.column_stack([s, 80.0 * np.sin(2 * np.pi * s / 615.38)])
        p2 = np.column_stack([s, 300.0 + 80.0 * np.sin(2 * np.pi * s / 666.67 + np.pi)])
    return Trajectory.from_positions(dt, (p1[: steps + 1 - hold1], p2))
