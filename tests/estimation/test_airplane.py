"""The Dubins airplane (estimation.models.airplane): its step, a mixed team, its OMPL space."""

import numpy as np
import pytest

from estimation import models
from estimation.models.airplane import DubinsAirplane
from estimation.models.unicycle import Unicycle

DT = 0.1


def test_the_airplane_is_a_unicycle_in_plan_plus_a_climb():
    """Its horizontal channel is the unicycle's step; z integrates the climb rate."""
    rng = np.random.default_rng(3)
    x = np.array([120.0, -40.0, 250.0, 0.7])
    air, ground = models.Team((DubinsAirplane,)), models.Team((Unicycle,))
    for _ in range(20):
        u = np.array([rng.uniform(5, 30), rng.uniform(-0.1, 0.1), rng.uniform(-3, 3)])
        nxt = models.team_step(x, u, DT, air)
        plan = models.team_step(x[[0, 1, 3]], u[:2], DT, ground)
        np.testing.assert_array_equal(nxt[[0, 1, 3]], plan)
        assert nxt[2] == x[2] + u[2] * DT
        x = nxt


def test_a_mixed_team_has_per_vehicle_blocks():
    team = models.Team((Unicycle, DubinsAirplane, DubinsAirplane))
    assert team.state_dim == 11 and team.control_dim == 8
    assert team.state_offsets.tolist() == [0, 3, 7]
    assert team.control_offsets.tolist() == [0, 2, 5]
    assert team.position_idx(1) == (3, 4, 5) and team.heading_idx(2) == 10
    assert team.angle_mask().nonzero()[0].tolist() == [2, 6, 10]
    assert team.noise_keys()[2:5] == ("sigma_speed", "sigma_turn_rate", "sigma_climb_rate")
    x = np.arange(11.0)
    u = np.ones(8)
    F, G = models.team_jacobians(x, u, DT, team)
    assert F.shape == (11, 11) and G.shape == (11, 8)
    # vehicle blocks do not couple
    assert not F[:3, 3:].any() and not G[:3, 2:].any() and not G[3:7, [0, 1, 5, 6, 7]].any()


@pytest.mark.parametrize("climb", [0.0, 0.5, -0.5])
def test_a_climbing_turn_follows_the_vana_owen_helix(climb):
    """A full-rate turn at a constant climb lies within 2 % of the radius of OMPL's path.

    Both end states get the helix's pitch (OMPL's curve parameter) so that OMPL's
    shortest path is that helix; the space's radius is 5 % below ``v / ω``.
    """
    v, w, pitch_max = 30.0, 0.1, 0.3
    zdot = climb * v * np.sin(pitch_max)
    one = models.Team((DubinsAirplane,))
    xs = [np.array([0.0, 0.0, 100.0, 0.0])]
    for _ in range(int(round(np.pi / 2 / w / DT))):
        xs.append(models.team_step(xs[-1], [v, w, zdot], DT, one))
    radius = 0.95 * v / w
    space = DubinsAirplane.ompl_space(radius, max_pitch=pitch_max)
    a, b, mid = space.allocState(), space.allocState(), space.allocState()
    for st, x in ((a, xs[0]), (b, xs[-1])):
        DubinsAirplane.ompl_write(st, x)
        st.setPitch(float(np.arctan(zdot / v)))
    space.interpolate(a, b, 0.5, mid)
    gap = np.linalg.norm(np.array(DubinsAirplane.ompl_read(mid))[:3] - xs[len(xs) // 2][:3])
    assert gap <= 0.02 * radius
    length = np.linalg.norm(np.diff(np.array(xs)[:, :3], axis=0), axis=1).sum()
    assert space.distance(a, b) == pytest.approx(length, rel=0.02)


def test_rows_in_3d_on_a_mixed_team():
    """Range is 3-D distance, a ground vehicle at its known altitude; beacons have a z."""
    from estimation.sensors import Altimeter, BeaconRange, Bearing, Range, SensorSuite

    team = models.Team((DubinsAirplane, Unicycle, DubinsAirplane), altitudes=(0.0, 20.0, 0.0))
    x = np.array([0.0, 0.0, 120.0, 0.3, 30.0, 40.0, 0.0, 300.0, 0.0, 80.0, -1.0])
    ranges = Range(1.0, ((0, 1), (0, 2))).h(x, team)
    np.testing.assert_allclose(ranges, [np.sqrt(30**2 + 40**2 + 100**2), np.hypot(300.0, 40.0)])
    beacon = BeaconRange(1.0, (0.0, 0.0, 50.0), (0, 1))
    np.testing.assert_allclose(beacon.h(x, team), [70.0, np.sqrt(30**2 + 40**2 + 30**2)])
    np.testing.assert_array_equal(Altimeter(2.0, (0, 2)).h(x, team), [120.0, 80.0])
    # the bearing stays azimuth only: atan2(Δy, Δx) − ψ, whatever the heights
    np.testing.assert_allclose(Bearing(0.01, ((0, 1),)).h(x, team)[0], np.arctan2(40, 30) - 0.3)
    suite = SensorSuite((Range(1.0, ((0, 1), (0, 2))), beacon, Altimeter(2.0, (0, 2))))
    cols = ((0, 1, 4, 5, 2), (0, 1, 7, 8, 2, 9), (0, 1, 2), (4, 5), (2,), (9,))
    assert suite.row_columns(team) == cols


def test_an_altimeter_on_a_ground_vehicle_is_refused():
    from estimation.sensors import Altimeter

    team = models.Team((DubinsAirplane, Unicycle))
    with pytest.raises(ValueError, match="altimeter on vehicle 2: its model \\(unicycle\\)"):
        Altimeter(1.0, (0, 1)).h(np.zeros(7), team)


def test_bad_team_altitudes_are_refused():
    for bad in ((0.0,), (0.0, np.nan), "ab", (0.0, "1")):
        with pytest.raises(ValueError, match="expected altitudes as 2 finite numbers"):
            models.Team((DubinsAirplane, Unicycle), altitudes=bad)
