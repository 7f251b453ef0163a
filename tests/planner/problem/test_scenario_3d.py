"""Scenarios with airplanes and mixed teams: what is read, and every bad key named."""

import re
from pathlib import Path

import numpy as np
import pytest

from estimation.models.airplane import DubinsAirplane
from estimation.models.unicycle import Unicycle
from planner import registry
from planner.problem.filtering import filter_config
from planner.problem.scenario import ScenarioError, load_scenario

ROOT = Path(__file__).resolve().parents[3]
AIR_GROUND = ROOT / "examples" / "scenarios" / "air_ground.toml"
AIR_PAIR = ROOT / "examples" / "scenarios" / "air_pair.toml"


def test_a_mixed_team_is_read_with_per_vehicle_sizes():
    s = load_scenario(AIR_GROUND)
    assert s.team.models == (DubinsAirplane, Unicycle, DubinsAirplane)
    assert s.team.state_dim == 11 and s.start_state.shape == (11,)
    np.testing.assert_array_equal(s.goal_points()[1], [4000.0, 0.0, 0.0])  # known altitude
    assert s.beacons[0].position == (2000.0, 700.0, 40.0)
    cfg = filter_config(s)
    np.testing.assert_allclose(
        np.sqrt(np.diag(cfg.control_cov)), [0.5, 0.003, 0.1, 0.5, 0.003, 0.5, 0.003, 0.1]
    )
    assert cfg.team == s.team and cfg.sensors.names == ("range", "beacon range")
    assert s.initial_covariance().shape == (11, 11)


def test_the_altimeter_is_carried_by_the_airplanes_only(tmp_path):
    text = AIR_GROUND.read_text().replace(
        'measurements = ["range"]', 'measurements = ["range", "altimeter"]'
    )
    path = tmp_path / "alt.toml"
    path.write_text(text)
    suite = filter_config(load_scenario(path)).sensors
    assert suite.names == ("range", "altimeter", "beacon range")
    assert suite.components[1].vehicles == (0, 2)
    assert suite.components[1].sigma == 2.0  # the default sigma_altimeter


BAD = {
    "unknown-model": (
        ('model = "dubins-airplane"', 'model = "glider"', 1),
        "vehicles[0].model",
        "expected one of 'unicycle', 'dubins-airplane', got 'glider'",
    ),
    "airplane-start-of-3": (
        ("start = [0.0, 0.0, 300.0, 0.0]", "start = [0.0, 0.0, 0.0]", 1),
        "vehicles[0].start",
        r"expected a list of 4 numbers, got \[0.0, 0.0, 0.0\]",
    ),
    "airplane-goal-of-2": (
        ("goal = [4000.0, 0.0, 500.0]", "goal = [4000.0, 0.0]", 1),
        "vehicles[0].goal",
        "expected a list of 3 numbers",
    ),
    "airplane-altitude-key": (
        ("goal = [4000.0, 0.0, 500.0]", "goal = [4000.0, 0.0, 500.0]\naltitude = 10.0", 1),
        "vehicles[0].altitude",
        "a dubins-airplane has its altitude in its state",
    ),
    "pitch-too-steep": (
        ("max_pitch = 0.35", "max_pitch = 1.6", 1),
        "max_pitch",
        r"expected a pitch limit in \(0, π/2\)",
    ),
    "z-range-reversed": (
        ("z = [50.0, 1500.0]", "z = [1500.0, 50.0]", 1),
        "workspace.z",
        "expected .min, max. with min < max",
    ),
    "start-below-the-floor": (
        ("start = [0.0, 0.0, 300.0, 0.0]", "start = [0.0, 0.0, 10.0, 0.0]", 1),
        "vehicles[0].start",
        r"z = 10 m is outside workspace.z \[50, 1500\]",
    ),
    "prism-reversed": (
        (
            "[workspace]",
            "[[obstacles]]\npolygon = [[1000, -50], [1200, -50], [1100, 100]]\n"
            "z = [400.0, 100.0]\n[workspace]",
            1,
        ),
        "obstacles[0].z",
        "expected .lo, hi. with lo < hi",
    ),  # fmt: skip
    "initial-cov-of-6": (
        ("[noise]", "initial_cov = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]\n[noise]", 1),
        "initial_cov",
        "expected a list of 8 numbers",
    ),
    "climb-noise-too-large": (
        ("sigma_climb_rate = 0.1", "sigma_climb_rate = 1000.0", 1),
        "noise.sigma_climb_rate",
        "expected at most",
    ),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_3d_keys_name_the_file_and_the_key(tmp_path, case):
    (old, new, count), key, message = BAD[case]
    text = AIR_PAIR.read_text()
    assert text.count(old) >= count
    path = tmp_path / "case.toml"
    path.write_text(text.replace(old, new, count))
    with pytest.raises(
        ScenarioError, match=rf"^{re.escape(str(path))}: {re.escape(key)}: {message}"
    ):
        load_scenario(path)


def test_an_altimeter_without_an_airplane_is_refused(tmp_path):
    path = tmp_path / "ground.toml"
    path.write_text('[sensors]\nmeasurements = ["range", "altimeter"]\n')
    with pytest.raises(ScenarioError, match="sensors.measurements: an altimeter needs a vehicle"):
        filter_config(load_scenario(path))


def test_the_planners_refuse_airplanes_in_one_line():
    s = load_scenario(AIR_PAIR)
    with pytest.raises(ScenarioError, match=r"vehicles\[0\].model: the planners plan unicycle"):
        registry.check_tables(s)


@pytest.mark.parametrize("z, inside", [(200.0, True), (450.0, False)])
def test_an_airplane_goal_is_checked_against_a_prism_in_3d(tmp_path, z, inside):
    # a prism from 0 to 400 m around vehicle 2's goal: the goal at 200 m is in it, at 450 m above
    text = AIR_PAIR.read_text().replace("goal = [4000.0, 300.0, 200.0]",
                                        f"goal = [4000.0, 300.0, {z}]")  # fmt: skip
    text += "\n[[obstacles]]\npolygon = [[3900, 200], [4100, 200], [4100, 400], [3900, 400]]\n"
    text += "z = [0.0, 400.0]\n"
    path = tmp_path / "prism.toml"
    path.write_text(text)
    if inside:
        with pytest.raises(ScenarioError, match=re.escape(
                "vehicles[1].goal: (4000, 300, 200) is inside obstacles[0]")):  # fmt: skip
            load_scenario(path)
    else:
        assert load_scenario(path).vehicles[1].goal[2] == 450.0
