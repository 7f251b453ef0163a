"""The scenario as the estimation layer sees it: filter configuration and predicted covariance.

The planners' costs and the Monte Carlo evaluator both need the filter that a
scenario implies; it is built here, once, so neither reaches into the other.
"""

from __future__ import annotations

from dataclasses import asdict

import numpy as np

from estimation import rollout
from estimation.sensors import COMPONENTS, BeaconRange, PairSensor, SensorSuite
from planner.problem.scenario import Scenario
from planner.problem.trajectory import Trajectory


def sensor_suite(scenario: Scenario) -> SensorSuite:
    """The measurements of ``scenario`` as a :class:`~estimation.sensors.SensorSuite`.

    Rows, in order:

    * ``range`` over the links (:meth:`Scenario.range_links`), σ = ``noise.sigma_range``,
      each pair up to its link's ``max_range``;
    * ``bearing`` over the same links when ``sensors.measurements`` lists it,
      σ = ``noise.sigma_bearing``; likewise ``relative_heading`` (σ =
      ``noise.sigma_relative_heading``), and ``compass`` on every vehicle (σ =
      ``noise.sigma_compass``);
    * one :class:`~estimation.sensors.BeaconRange` per beacon, measured by every
      vehicle up to the beacon's ``max_range`` with its ``sigma_range``.

    When every link measures up to ``sensors.max_range`` and there is no beacon
    (every file without ``[[links]]`` / ``[[beacons]]``, e.g. the presets), the
    limit is the suite's ``max_range`` instead of the components' -- the suite
    two-vehicle scenarios have always had, so their numbers do not move.
    """
    n, s = scenario.noise, scenario.sensors
    links = scenario.range_links()
    pairs = tuple(link.pair for link in links)
    reach = tuple(float(link.max_range) for link in links)  # type: ignore[arg-type]
    sigmas = asdict(n)
    if not scenario.beacons and all(r == s.max_range for r in reach):
        return SensorSuite.from_names(
            s.measurements, pairs=pairs, max_range=s.max_range, sigmas=sigmas
        )
    everyone = tuple(range(scenario.n_vehicles))
    pair_rows = []
    for m in s.measurements:
        kind = COMPONENTS[m]
        sigma = sigmas[kind.scenario_sigma]
        if issubclass(kind, PairSensor):
            pair_rows.append(kind(sigma, pairs, max_range=reach))
        else:
            pair_rows.append(kind(sigma, everyone))
    beacon_rows = [
        BeaconRange(b.sigma_range, b.position, everyone, max_range=b.max_range)
        for b in scenario.beacons
    ]
    return SensorSuite((*pair_rows, *beacon_rows))


def filter_config(scenario: Scenario) -> rollout.FilterConfig:
    """The filter's clock, odometry noise Σu (2N × 2N) and :func:`sensor_suite` for ``scenario``."""
    return rollout.FilterConfig(
        dt=scenario.dt,
        control_cov=scenario.noise.control_cov(scenario.n_vehicles),
        sensors=sensor_suite(scenario),
        filter=scenario.filter_kind,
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
