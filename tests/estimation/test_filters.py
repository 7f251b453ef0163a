"""The filter registry, the scenario's choice of filter, and the EKF's compiled update.

The EKF's numbers are held to the numpy oracle and filterpy by the Monte Carlo
tests and by check_filter (tests/estimation/test_parts.py); here: selection,
errors, and the update on a covariance that is no longer finite.
"""

import numpy as np
import pytest

from estimation import filters
from estimation.rollout import FilterConfig, covariance_rollout
from estimation.sensors import Range, SensorSuite
from planner import load_scenario
from planner.problem.filtering import filter_config
from planner.problem.scenario import ScenarioError, scenario_from_dict


def test_the_ekf_is_registered_and_the_default():
    assert filters.DEFAULT == "ekf" and "ekf" in filters.filter_names()
    assert filters.get("ekf").module.__name__ == "estimation.filters.ekf"
    assert filter_config(load_scenario("thesis")).filter == "ekf"


def test_an_unknown_filter_is_refused_by_the_config_and_the_scenario():
    with pytest.raises(
        ValueError, match="unknown filter 'pf'; expected one of ekf, ukf, inekf, inekf-iter"
    ):
        FilterConfig(0.1, np.eye(4), SensorSuite((Range(1.0),)), filter="pf")
    with pytest.raises(ScenarioError, match=r"filter.*kind.*expected one of 'ekf', .*got 'pf'"):
        scenario_from_dict({"filter": {"kind": "pf"}}, "x.toml")
    with pytest.raises(ScenarioError, match="filter"):
        scenario_from_dict({"filter": {"kind": "ekf", "extra": 1}}, "x.toml")


def test_the_scenario_filter_is_recorded():
    sc = scenario_from_dict({"filter": {"kind": "ekf"}}, "x.toml")
    assert sc.filter_kind == "ekf" and filter_config(sc).filter == "ekf"


def test_update_leaves_an_infinite_covariance_alone_instead_of_raising():
    # The PSD floor's eigh raises on inf inside the parallel loop; a covariance that
    # is no longer finite is left as it is (the evaluator reports it as not finite).
    cfg = FilterConfig(0.1, np.eye(4) * 1e-2, SensorSuite((Range(1.0),)))
    X = np.array([[0.0, 0.0, 0.0, 300.0, 0.0, 0.0]] * 2)
    P0 = np.diag([np.inf, 1.0, 1e-4, 1.0, 1.0, 1e-4])
    P = covariance_rollout(X, np.zeros((1, 4)), P0, cfg)
    assert not np.isfinite(P).all()


def test_the_inekf_names_the_vehicle_it_cannot_take_from_1():
    # the message numbers vehicles as every other does (it said "vehicle 0")
    from pathlib import Path

    from estimation.filters.inekf import check_team

    air = load_scenario(Path(__file__).parents[2] / "examples" / "scenarios" / "air_ground.toml")
    with pytest.raises(ValueError, match=r"vehicle 1 is a 'dubins-airplane'"):
        check_team(air.team)
