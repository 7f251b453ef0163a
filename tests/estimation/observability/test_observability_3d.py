"""The Lie rank in 3-D (airplanes, a ground vehicle at a known altitude) against the rule.

The graph-and-beacons rule extended to 3-D (:mod:`estimation.observability.graph`):
``rank = n − Σ_c (u(c) + w(c))``; each case's rank is computed from the Lie
derivatives at random states and held to the rule and to the number written here.
"""

import numpy as np
import pytest

from estimation import observability as ob
from estimation import testing
from estimation.models import Team
from estimation.models.airplane import DubinsAirplane as A
from estimation.models.unicycle import Unicycle as G
from estimation.sensors import Altimeter, BeaconRange, Bearing, Range, SensorSuite

B1, B2 = (40.0, 25.0, 10.0), (-30.0, 60.0, 0.0)
CASES = {
    # name: (team, components, rank written out: n − Σ (u + w))
    "air-air range": ((A, A), (Range(1.0),), 8 - 4),
    "air-air range+altimeter": ((A, A), (Range(1.0), Altimeter(1.0, (0,))), 8 - 3),
    "air-air range+bearing": ((A, A), (Range(1.0), Bearing(0.01)), 8 - 4),
    "air-ground range": ((A, G), (Range(1.0),), 7 - 3),
    "air-air beacon": ((A, A), (Range(1.0), BeaconRange(1.0, B1, (0,))), 8 - 1),
    "air-air-ground, ground hears the beacon": (
        (A, A, G),
        (Range(1.0, ((0, 1), (1, 2))), BeaconRange(1.0, B1, (2,))),
        11 - 1,
    ),
    "air, air apart, altimeters": ((A, A), (Altimeter(1.0, (0, 1)),), 8 - 6),
    "air-air, two beacons": (
        (A, A),
        (Range(1.0), BeaconRange(1.0, B1, (0,)), BeaconRange(1.0, B2, (1,))),
        8,
    ),
    "air-air, one beacon point above another": (
        (A, A),
        (Range(1.0), BeaconRange(1.0, B1, (0,)), BeaconRange(1.0, (40.0, 25.0, 300.0), (1,))),
        8 - 1,
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_3d_lie_rank_follows_the_extended_rule(case):
    models, comps, written = CASES[case]
    team = Team(models, altitudes=tuple(12.0 if m is G else 0.0 for m in models))
    suite = SensorSuite(comps)
    rng = np.random.default_rng(len(case))
    X = np.stack([testing.random_team_state(rng, team, min_range=20.0) for _ in range(2)]) / 20
    order = 1 if team.control_dim > 6 else 2  # order 1 reaches it with 3 inputs a vehicle
    rank = ob.lie_observability_rank(X, suite, order=order, team=team)
    predicted = ob.predicted_lie_rank(suite, team.size, team)
    assert predicted == written
    np.testing.assert_array_equal(rank, predicted)
