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
beacon is heard, 3N with two.

**In 3-D** (a team with airplanes, whose altitude is a state entry; ranges are
3-D distances, bearings azimuths, a ground vehicle sits at its known altitude):
the rigid motions that the dynamics and every row leave invariant are the
horizontal ones above (translations along x and y, the rotation about the
vertical axis: the beacons' *horizontal* positions count) and, in addition, the
vertical translation of every state altitude of the component.  That one is
broken by any row that reads an absolute height: an altimeter, a beacon range
of an airplane, or a range between an airplane and a ground vehicle (whose
altitude is known).  So

    rank = n − Σ_c [u(c) + w(c)],   w(c) = 1 if c has an airplane and none of those rows, else 0,

with ``n`` the team's state dimension (3 per ground vehicle, 4 per airplane):
two airplanes ranging to each other have rank 8 − 4 = 4, with an altimeter on
one 5; an airplane ranging to a ground vehicle 7 − 3 = 4.

Either rank is an upper bound that the Lie derivatives reach at generic states
(:func:`~estimation.observability.lie.lie_observability_rank` computes the rank
itself; the tests hold the two equal), and what "heard" means is
structural: a beacon row that exists in the suite, whatever its ``max_range``.
"""

from __future__ import annotations

import numpy as np

from estimation.models import Team
from estimation.sensors import Altimeter, BeaconRange, SensorSuite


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


def _reads_height(suite: SensorSuite, team: Team) -> np.ndarray:
    """Rows that change under a common vertical shift of the state altitudes, (m,) bool."""
    alt = np.concatenate([np.full(c.rows, isinstance(c, Altimeter)) for c in suite.components])
    beacon = _beacon_rows(suite)
    out = np.zeros(suite.dim, dtype=bool)
    for r, (i, j) in enumerate(suite.row_pairs()):
        air_i, air_j = team.has_altitude(int(i)), team.has_altitude(int(j))
        if alt[r] or (beacon[r] and air_i):
            out[r] = air_i
        elif not beacon[r] and i != j and suite.kind_rows("range")[r]:
            out[r] = air_i != air_j  # an airplane against a known altitude
    return out


def unobservable_per_component(
    suite: SensorSuite, vehicles: int, team: Team | None = None
) -> list[int]:
    """``u(c) + w(c)`` of each component of :func:`components` (module docstring).

    ``u(c)`` = 3, 1 or 0 for 0, 1, ≥ 2 beacon *horizontal* positions heard in ``c``;
    ``w(c)`` = 1 for a component with an airplane whose heights nothing reads.
    """
    team = Team.uniform(vehicles) if team is None else team
    beacon = _beacon_rows(suite)
    owner = suite.row_pairs()[:, 0]
    points = suite.anchors()[:, :2]
    height = _reads_height(suite, team)
    out = []
    for comp in components(suite, vehicles):
        rows = np.isin(owner, comp)
        heard = {tuple(points[r]) for r in np.flatnonzero(beacon & rows)}
        u = {0: 3, 1: 1}.get(len(heard), 0)
        w = int(any(team.has_altitude(i) for i in comp) and not (height & rows).any())
        out.append(u + w)
    return out


def predicted_lie_rank(suite: SensorSuite, vehicles: int, team: Team | None = None) -> int:
    """``n − Σ_c (u(c) + w(c))``: the rank the rigid-motion symmetries leave (module docstring).

    ``n`` is the team's state dimension (3N for unicycles, the default team).
    """
    if vehicles < suite.vehicles_needed:
        raise ValueError(
            f"the suite measures {suite.vehicles_needed} vehicles, got vehicles = {vehicles}"
        )
    team = Team.uniform(vehicles) if team is None else team
    return team.state_dim - sum(unobservable_per_component(suite, vehicles, team))
