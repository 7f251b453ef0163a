"""The scenario as the estimation layer sees it: filter configuration and predicted covariance.

The planners' costs and the Monte Carlo evaluator both need the filter that a
scenario implies; it is built here, once, so neither reaches into the other.
"""

from __future__ import annotations

import numpy as np

from estimation import rollout
from estimation.sensors import SensorSuite
from planner.problem.scenario import Scenario
from planner.problem.trajectory import Trajectory


def filter_config(scenario: Scenario) -> rollout.FilterConfig:
    """The filter's noise and sensor suite for ``scenario``.

    The suite measures ``scenario.sensors.measurements`` (range, and bearings when
    listed) between the two vehicles with ``noise.sigma_range`` / ``sigma_bearing``
    up to ``sensors.max_range``.
    """
    n, s = scenario.noise, scenario.sensors
    return rollout.FilterConfig(
        dt=scenario.dt,
        control_cov=n.control_cov(),
        sensors=SensorSuite.from_names(
            s.measurements, n.sigma_range, n.sigma_bearing, max_range=s.max_range
        ),
    )


def predicted_covariance(trajectory: Trajectory, scenario: Scenario) -> np.ndarray:
    """EKF covariance along the plan from the covariance-only rollout, shape (K+1, 3N, 3N)."""
    return rollout.covariance_rollout(
        trajectory.states,
        trajectory.controls,
        scenario.initial_covariance(),
        filter_config(scenario),
        moving=trajectory.moving(),
        history=True,
    )
