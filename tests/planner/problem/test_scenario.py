"""Scenario loading and validation: every bad input names the file and the key."""

import math
import re
from dataclasses import replace

import numpy as np
import pytest

from planner.problem.scenario import (
    PRESETS,
    Scenario,
    ScenarioError,
    Vehicle,
    check_geometry,
    load_scenario,
    scenario_from_dict,
)

# The example of DESIGN.md, verbatim apart from the commented-out tables.
DESIGN_TOML = """
name = "thesis"
dt = 0.1                    # [s]
horizon = 140.0             # [s] both vehicles must arrive by then
speed = 30.0                # [m/s]
max_turn_rate = 0.15        # [rad/s]; Dubins turning radius = speed / max_turn_rate
goal_tolerance = 50.0       # [m]
min_separation = 20.0       # [m]
[noise]
sigma_speed = 0.5           # [m/s]
sigma_turn_rate = 0.003     # [rad/s]
sigma_range = 1.0           # [m]
sigma_bearing = 0.01        # [rad]
[sensors]
measurements = ["range"]    # or ["range", "bearing"]
max_range = 1.0e9           # [m]
[[vehicles]]
start = [0.0, 0.0, 0.0]     # x [m], y [m], heading [rad]
goal = [4000.0, 0.0]
[[vehicles]]
start = [0.0, 300.0, 0.0]
goal = [4000.0, 300.0]
[workspace]
x = [-500.0, 4500.0]
y = [-1000.0, 1300.0]
"""

VEHICLES = """
[[vehicles]]
start = [0.0, 0.0, 0.0]
goal = [4000.0, 0.0]
[[vehicles]]
start = [0.0, 300.0, 0.0]
goal = [4000.0, 300.0]
"""


def write(tmp_path, text: str, name: str = "case.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def assert_rejected(tmp_path, text: str, key: str, message: str) -> None:
    """Loading ``text`` fails with ``<file>: <key>: <message...>``."""
    path = write(tmp_path, text)
    pattern = rf"^{re.escape(str(path))}: {re.escape(key)}: {message}"
    with pytest.raises(ScenarioError, match=pattern):
        load_scenario(path)


# ------------------------------------------------------------------ valid files


def test_design_example_loads_with_documented_values(tmp_path):
    sc = load_scenario(write(tmp_path, DESIGN_TOML))
    thesis = PRESETS["thesis"]()
    for field in ("dt", "horizon", "speed", "max_turn_rate", "goal_tolerance", "min_separation"):
        assert getattr(sc, field) == getattr(thesis, field)
    assert sc.noise == thesis.noise
    assert sc.sensors == thesis.sensors
    assert sc.vehicles == thesis.vehicles
    assert sc.workspace == thesis.workspace
    assert sc.name == "thesis"


def test_overrides_defaults_and_normalisation(tmp_path):
    text = (
        """
dt = 0.5
horizon = 200
speed = 25
initial_cov = [1.0, 2.0, 0.0, 3.0, 4.0, 0.0]
[noise]
sigma_range = 2.5
[sensors]
measurements = ["bearing", "range"]
max_range = 800
[[obstacles]]
polygon = [[1000.0, 100.0], [1200.0, 100.0], [1200.0, 200.0], [1000.0, 200.0]]
[planners.sine-diff]
wavelengths = [600.0, 650.0]
"""
        + VEHICLES
    )
    path = write(tmp_path, text, "my-case.toml")
    sc = load_scenario(path)
    assert sc.name == "my-case"  # file stem when no name is given
    assert sc.source == str(path)
    assert (sc.dt, sc.horizon, sc.speed, sc.horizon_steps) == (0.5, 200.0, 25.0, 400)
    assert isinstance(sc.horizon, float)
    assert sc.noise.sigma_range == 2.5
    assert sc.noise.sigma_speed == Scenario().noise.sigma_speed  # default kept
    assert sc.sensors.measurements == ("range", "bearing") and sc.sensors.use_bearing
    assert sc.sensors.max_range == 800.0
    assert sc.obstacles == (((1000.0, 100.0), (1200.0, 100.0), (1200.0, 200.0), (1000.0, 200.0)),)
    np.testing.assert_array_equal(sc.initial_covariance(), np.diag([1.0, 2.0, 0.0, 3.0, 4.0, 0.0]))
    assert sc.planner_params("sine-diff") == {"wavelengths": [600.0, 650.0]}
    assert sc.planner_params("straight") == {}
    np.testing.assert_array_equal(sc.start_state, [0, 0, 0, 0, 300, 0])
    np.testing.assert_array_equal(sc.goals, [[4000, 0], [4000, 300]])
    assert sc.turning_radius == pytest.approx(25.0 / 0.15)


def test_empty_file_is_the_default_scenario(tmp_path):
    sc = load_scenario(write(tmp_path, ""))
    assert replace(sc, name="thesis", source="preset:thesis") == Scenario()
    np.testing.assert_array_equal(sc.initial_covariance(), np.zeros((6, 6)))


# -------------------------------------------------------------------- presets


def test_thesis_preset():
    sc = load_scenario("thesis")
    assert sc.name == "thesis" and sc.source == "preset:thesis"
    assert [v.start[:2] for v in sc.vehicles] == [(0.0, 0.0), (0.0, 300.0)]
    assert [v.goal for v in sc.vehicles] == [(4000.0, 0.0), (4000.0, 300.0)]
    assert (sc.speed, sc.dt, sc.horizon, sc.horizon_steps) == (30.0, 0.1, 140.0, 1400)
    check_geometry(sc)


def test_thesis_heading_preset():
    sc = load_scenario("thesis-heading")
    thesis = load_scenario("thesis")
    assert sc.name == "thesis-heading" and sc.source == "preset:thesis-heading"
    assert sc.vehicles[0] == thesis.vehicles[0]
    assert sc.vehicles[1].start[:2] == (0.0, 275.0)
    assert sc.vehicles[1].goal == (4000.0, 300.0)
    # Vehicle 2 points at its goal.
    assert sc.vehicles[1].start[2] == pytest.approx(math.atan2(300.0 - 275.0, 4000.0))
    for field in ("speed", "dt", "horizon", "noise", "sensors", "workspace"):
        assert getattr(sc, field) == getattr(thesis, field)
    check_geometry(sc)


# ----------------------------------------------------------------- bad inputs

BAD = {
    # unknown keys, top level and nested
    "unknown-top": ("colour = 'red'", "colour", "unknown key"),
    "unknown-noise": ("[noise]\nsigma_spd = 1.0", "noise.sigma_spd", "unknown key"),
    "unknown-sensors": ("[sensors]\nrange = 3.0", "sensors.range", "unknown key"),
    "unknown-workspace": ("[workspace]\nw = [0.0, 1.0]", "workspace.w", "unknown key"),
    "unknown-vehicle": (
        VEHICLES.replace("goal = [4000.0, 300.0]", "goal = [4000.0, 300.0]\nspeed = 3.0"),
        "vehicles[1].speed",
        "unknown key",
    ),
    "unknown-obstacle": (
        "[[obstacles]]\nshape = 'square'",
        "obstacles[0].shape",
        "unknown key",
    ),
    # wrong types
    "dt-string": ("dt = '0.1'", "dt", "expected a number, got str"),
    "speed-bool": ("speed = true", "speed", "expected a number, got bool"),
    "noise-not-table": ("noise = 3", "noise", "expected a table, got int"),
    "sensors-not-table": ("sensors = [1, 2]", "sensors", "expected a table, got list"),
    "name-int": ("name = 3", "name", "expected a non-empty string"),
    "name-empty": ("name = ''", "name", "expected a non-empty string"),
    "start-short": (
        VEHICLES.replace("start = [0.0, 0.0, 0.0]", "start = [0.0, 0.0]"),
        "vehicles[0].start",
        "expected a list of 3 numbers",
    ),
    "start-string": (
        VEHICLES.replace("start = [0.0, 0.0, 0.0]", "start = [0.0, 'a', 0.0]"),
        "vehicles[0].start[1]",
        "expected a number, got str",
    ),
    "goal-not-list": (
        VEHICLES.replace("goal = [4000.0, 0.0]", "goal = 4000.0"),
        "vehicles[0].goal",
        "expected a list of 2 numbers",
    ),
    "vehicle-not-table": (
        "vehicles = [1, 2]",
        "vehicles[0]",
        "expected a table, got int",
    ),
    "obstacles-table": ("[obstacles]\npolygon = []", "obstacles", "expected an array"),
    "planners-not-tables": ("[planners]\nstraight = 3", "planners", "expected"),
    "initial-cov-short": ("initial_cov = [1.0, 1.0]", "initial_cov", "expected a list of 6"),
    # non-finite
    "dt-nan": ("dt = nan", "dt", "expected a finite number, got nan"),
    "horizon-inf": ("horizon = inf", "horizon", "expected a finite number, got inf"),
    "sigma-neg-inf": ("[noise]\nsigma_range = -inf", "noise.sigma_range", "expected a finite"),
    "max-range-inf": ("[sensors]\nmax_range = inf", "sensors.max_range", "expected a finite"),
    "goal-nan": (
        VEHICLES.replace("goal = [4000.0, 300.0]", "goal = [nan, 300.0]"),
        "vehicles[1].goal[0]",
        "expected a finite number, got nan",
    ),
    "workspace-inf": ("[workspace]\ny = [-inf, 10.0]", "workspace.y[0]", "expected a finite"),
    "initial-cov-nan": (
        "initial_cov = [1.0, 1.0, nan, 1.0, 1.0, 1.0]",
        "initial_cov[2]",
        "expected a finite",
    ),
    # out of range
    "speed-zero": ("speed = 0.0", "speed", r"expected a positive finite number, got 0\.0"),
    "dt-negative": ("dt = -0.1", "dt", r"expected a positive finite number, got -0\.1"),
    "turn-rate-negative": ("max_turn_rate = -0.1", "max_turn_rate", "expected a positive"),
    "min-sep-negative": ("min_separation = -1.0", "min_separation", "expected a non-negative"),
    "dt-above-horizon": ("dt = 200.0\nhorizon = 140.0", "dt", r"expected dt < horizon"),
    "dt-equals-horizon": ("dt = 140.0\nhorizon = 140.0", "dt", r"expected dt < horizon"),
    "horizon-not-multiple": (
        "dt = 0.3\nhorizon = 1.0",
        "horizon",
        "expected a whole number of dt steps",
    ),
    "workspace-empty": ("[workspace]\nx = [10.0, 10.0]", "workspace.x", "expected \\[min, max\\]"),
    "initial-cov-negative": (
        "initial_cov = [1.0, 1.0, -1.0, 1.0, 1.0, 1.0]",
        "initial_cov",
        "expected 6 non-negative variances",
    ),
    "max-range-zero": ("[sensors]\nmax_range = 0.0", "sensors.max_range", "expected a positive"),
    # vehicles
    "one-vehicle": (
        "[[vehicles]]\nstart = [0.0, 0.0, 0.0]\ngoal = [1.0, 0.0]",
        "vehicles",
        r"expected 2 to 8 \[\[vehicles\]\] tables, got 1$",
    ),
    "nine-vehicles": (
        "".join(
            f"[[vehicles]]\nstart = [0.0, {100.0 * i}, 0.0]\ngoal = [4000.0, {100.0 * i}]\n"
            for i in range(9)
        ),
        "vehicles",
        r"expected 2 to 8 \[\[vehicles\]\] tables, got 9$",
    ),
    # not "got 3" tables: the value is named with its type
    "vehicles-not-array": (
        "vehicles = 3",
        "vehicles",
        r"expected an array of \[\[vehicles\]\] tables, got int 3$",
    ),
    "beacons-not-array": (
        'beacons = "none"',
        "beacons",
        r"expected an array of \[\[beacons\]\] tables, got str 'none'$",
    ),
    "missing-goal": (
        VEHICLES.replace("goal = [4000.0, 300.0]", ""),
        "vehicles[1].goal",
        "missing",
    ),
    # measurements
    "meas-bearing-only": ("[sensors]\nmeasurements = ['bearing']", "sensors.measurements", "exp"),
    "meas-duplicate": (
        "[sensors]\nmeasurements = ['range', 'range']",
        "sensors.measurements",
        "expected",
    ),
    "meas-unknown": (
        "[sensors]\nmeasurements = ['range', 'lidar']",
        "sensors.measurements",
        "expected",
    ),
    "meas-string": ("[sensors]\nmeasurements = 'range'", "sensors.measurements", "expected"),
    "meas-empty": ("[sensors]\nmeasurements = []", "sensors.measurements", "expected"),
    "meas-number": ("[sensors]\nmeasurements = [1]", "sensors.measurements", "expected"),
    # polygons
    "polygon-two-vertices": (
        "[[obstacles]]\npolygon = [[0.0, 0.0], [1.0, 1.0]]",
        "obstacles[0].polygon",
        "expected at least 3",
    ),
    "polygon-collinear": (
        "[[obstacles]]\npolygon = [[1000.0, 0.0], [1100.0, 100.0], [1200.0, 200.0]]",
        "obstacles[0].polygon",
        "expected a simple polygon with positive area",
    ),
    "polygon-bowtie": (
        "[[obstacles]]\npolygon = [[1000, 500], [1100, 600], [1100, 500], [1000, 600]]",
        "obstacles[0].polygon",
        "expected a simple polygon with positive area",
    ),
    "polygon-bad-vertex": (
        "[[obstacles]]\npolygon = [[1000, 500], [1100, 600], [1100]]",
        "obstacles[0].polygon[2]",
        "expected a list of 2 numbers",
    ),
    # geometry
    "start-in-obstacle": (
        "[[obstacles]]\npolygon = [[-10.0, -10.0], [10.0, -10.0], [10.0, 10.0], [-10.0, 10.0]]",
        "vehicles[0].start",
        r"\(0, 0\) is inside obstacles\[0\]",
    ),
    "goal-in-second-obstacle": (
        "[[obstacles]]\npolygon = [[100, 100], [200, 100], [200, 200]]\n"
        "[[obstacles]]\npolygon = [[3900, 250], [4100, 250], [4100, 350], [3900, 350]]",
        "vehicles[1].goal",
        r"\(4000, 300\) is inside obstacles\[1\]",
    ),
    "start-outside-workspace": (
        "[workspace]\nx = [100.0, 4500.0]",
        "vehicles[0].start",
        r"\(0, 0\) is outside the workspace",
    ),
    "goal-outside-workspace": (
        "[workspace]\nx = [-500.0, 3000.0]",
        "vehicles[0].goal",
        r"\(4000, 0\) is outside the workspace",
    ),
    "start2-outside-workspace": (
        "[workspace]\ny = [-1000.0, 200.0]",
        "vehicles[1].start",
        r"\(0, 300\) is outside the workspace",
    ),
    "starts-too-close": (
        "min_separation = 400.0",
        "vehicles",
        "starts of vehicles 1 and 2 are 300 m apart, closer than min_separation 400 m",
    ),
    # issue 11, item 3: 1.4e9 steps used to be allocated (9.9 GiB)
    "dt-tiny": (
        "dt = 1e-7",
        "dt",
        r"expected at most 100000 steps in the horizon, got .*1\.4e\+09",
    ),
    # issue 11, item 3: one step beyond the goal disk left P singular (traceback, exit 1)
    "speed-huge": (
        "speed = 1e6",
        "speed",
        r"expected speed × dt ≤ goal_tolerance \(50 m\), got 1e\+06 m/s × 0\.1 s = 1e\+05 m",
    ),
    # issue 11, item 7: straight ran for 154 s, then said "no plan found within 2 s"
    "speed-too-slow-for-deadline": (
        "speed = 0.01",
        "horizon",
        r"vehicle 1 needs at least \(4000 m − goal_tolerance 50 m\) / speed 0\.01 m/s = "
        r"3\.95e\+05 s to reach its goal disk, more than the horizon 140 s$",
    ),
    # issue 11, item 10: exit 1 after the full time limit
    "goals-too-close-for-separation": (
        "goal_tolerance = 5.0\n"
        + VEHICLES.replace("goal = [4000.0, 300.0]", "goal = [4000.0, 10.0]"),
        "vehicles[1].goal",
        r"the goals of vehicles 1 and 2 are 10 m apart: with goal_tolerance 5 m no two points",
    ),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_input_names_file_and_key(tmp_path, case):
    text, key, message = BAD[case]
    assert_rejected(tmp_path, text, key, message)


@pytest.mark.parametrize("key", ["sigma_speed", "sigma_turn_rate", "sigma_range", "sigma_bearing"])
@pytest.mark.parametrize("value", ["-1.0", "0.0"])
def test_nonpositive_sigmas(tmp_path, key, value):
    assert_rejected(
        tmp_path,
        f"[noise]\n{key} = {value}",
        f"noise.{key}",
        rf"expected a positive finite number, got {re.escape(value)}",
    )


def test_missing_file(tmp_path):
    path = tmp_path / "nowhere.toml"
    with pytest.raises(
        ScenarioError, match=rf"^{re.escape(str(path))}: no such scenario file or preset"
    ):
        load_scenario(path)
    # An unknown preset name is reported the same way and lists the presets.
    with pytest.raises(
        ScenarioError, match=r"^thesys: no such .* \(presets: thesis, thesis-heading"
    ):
        load_scenario("thesys")


def test_invalid_toml(tmp_path):
    path = write(tmp_path, "dt = \nhorizon = [1, 2")
    with pytest.raises(ScenarioError, match=rf"^{re.escape(str(path))}: invalid TOML: "):
        load_scenario(path)


def test_unreadable_path_is_a_scenario_error(tmp_path):
    with pytest.raises(ScenarioError, match=rf"^{re.escape(str(tmp_path))}: not a regular file"):
        load_scenario(tmp_path)  # a directory


def test_scenario_from_dict_names_its_source():
    with pytest.raises(ScenarioError, match=r"^inline: noise\.sigma_range: expected a finite"):
        scenario_from_dict({"noise": {"sigma_range": float("nan")}}, "inline")
    with pytest.raises(ScenarioError, match=r"^inline: <top>: expected a table, got list"):
        scenario_from_dict([1, 2], "inline")  # type: ignore[arg-type]


def test_check_geometry_on_a_constructed_scenario():
    sc = Scenario(
        vehicles=(Vehicle((0.0, 0.0, 0.0), (10.0, 0.0)), Vehicle((5.0, 0.0, 0.0), (10.0, 50.0))),
        source="built",
    )
    match = r"^built: vehicles: starts of vehicles 1 and 2 are 5 m apart"
    with pytest.raises(ScenarioError, match=match):
        check_geometry(sc)
