"""The measurement graph of a team and the Lie rank it predicts (observability for N vehicles).

Vehicles are the nodes; every pair row (range or bearing) joins its two
vehicles; every beacon row ties its vehicle to a known point.  A connected
component ``c`` of that graph is measured only through quantities invariant
under the rigid motions that every measured beacon of ``c`` also leaves fixed:

* no beacon — the whole component can be translated (2 directions) and rotated,
  positions *and* headings, about any point (1 more): **3 unobservable directions**
  (for the pair this is the thesis's result, :mod:`.lie`);
* one beacon position — only the rotation of the component about the beacon
  survives: **1 direction**;
* two or more distinct beacon positions — no rigid motion fixes both: **0**.

An isolated vehicle (no row at all) is its own component with 3 unobservable
directions ``(x, y, θ)`` only if it hears no beacon; ranging alone to one beacon
it keeps its distance and its heading relative to the beacon, so 1 direction
remains.  Hence the predicted rank of the observability codistribution

    rank = 3N − Σ_c u(c),   u(c) = 3, 1, 0 for 0, 1, ≥ 2 beacon positions heard in c,

i.e. **3N − 3 for a connected range graph with no beacon**, 3N − 1 once one
beacon is heard, 3N with two.  It is an upper bound that the Lie derivatives
reach at generic states (:func:`~estimation.observability.lie.lie_observability_rank`
computes the rank itself; the tests hold the two equal), and what "heard" means is
structural: a beacon row that exists in the suite, whatever its ``max_range``.
"""

from __future__ import annotations

import numpy as np

from estimation.sensors import BeaconRange, SensorSuite


def components(suite: SensorSuite, vehicles: int) -> list[tuple[int, ...]]:
    """Connected components of the vehicles joined by the suite's pair rows, in order."""
    parent = list(range(vehicles))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for kind_beacon, (i, j) in zip(_beacon_rows(suite), suite.row_pairs(), strict=True):
        if not kind_beacon:
            parent[root(int(i))] = root(int(j))
    groups: dict[int, list[int]] = {}
    for i in range(vehicles):
        groups.setdefault(root(i), []).append(i)
    return [tuple(g) for g in groups.values()]


def _beacon_rows(suite: SensorSuite) -> np.ndarray:
    return np.concatenate([np.full(c.rows, isinstance(c, BeaconRange)) for c in suite.components])


def unobservable_per_component(suite: SensorSuite, vehicles: int) -> list[int]:
    """``u(c)`` of each component of :func:`components`: 3, 1 or 0 (module docstring)."""
    beacon = _beacon_rows(suite)
    owner = suite.row_pairs()[:, 0]
    points = suite.anchors()
    out = []
    for comp in components(suite, vehicles):
        heard = {tuple(points[r]) for r in np.flatnonzero(beacon) if owner[r] in comp}
        out.append({0: 3, 1: 1}.get(len(heard), 0))
    return out


def predicted_lie_rank(suite: SensorSuite, vehicles: int) -> int:
    """``3N − Σ_c u(c)``: the rank the rigid-motion symmetries leave (module docstring)."""
    if vehicles < suite.vehicles_needed:
        raise ValueError(
            f"the suite measures {suite.vehicles_needed} vehicles, got vehicles = {vehicles}"
        )
    return 3 * vehicles - sum(unobservable_per_component(suite, vehicles))
