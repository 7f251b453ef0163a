"""The scenario as the estimation layer sees it: filter configuration and predicted covariance.

The planners' costs and the Monte Carlo evaluator both need the filter that a
scenario implies; it is built here, once, so neither reaches into the other.
"""

from __future__ import annotations

from dataclasses import asdict

import numpy as np

from estimation import rollout, workload
from estimation.sensors import COMPONENTS, Altimeter, BeaconRange, PairSensor, SensorSuite
from planner.problem.derived import derive
from planner.problem.scenario import Scenario
from planner.problem.tables import Table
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
    * ``altimeter`` on every vehicle with an altitude state (an airplane), σ =
      ``noise.sigma_altimeter``;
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
    team = scenario.team
    everyone = tuple(range(scenario.n_vehicles))
    flying = tuple(i for i in everyone if team.has_altitude(i))
    if Altimeter.name in s.measurements and not flying:
        raise Table({}, scenario.source).fail(
            "sensors.measurements", "an altimeter needs a vehicle with an altitude state"
        )
    if not scenario.beacons and all(r == s.max_range for r in reach) and scenario.is_planar:
        return SensorSuite.from_names(
            s.measurements, pairs=pairs, max_range=s.max_range, sigmas=sigmas
        )
    pair_rows = []
    for m in s.measurements:
        kind = COMPONENTS[m]
        sigma = sigmas[kind.scenario_sigma]
        if issubclass(kind, PairSensor):
            pair_rows.append(kind(sigma, pairs, max_range=reach))
        elif kind is Altimeter:  # carried by the vehicles whose altitude is a state
            pair_rows.append(kind(sigma, flying))
        else:
            pair_rows.append(kind(sigma, everyone))
    beacon_rows = [
        BeaconRange(b.sigma_range, b.position, everyone, max_range=b.max_range)
        for b in scenario.beacons
    ]
    return SensorSuite((*pair_rows, *beacon_rows))


def check_workload(scenario: Scenario) -> None:
    """One Monte Carlo run of ``scenario`` costs at most ``workload.MAX_RUN_OPERATIONS``.

    Counted for the whole horizon with every row taken (an upper bound): a run is
    the smallest piece of work a kernel call holds Ctrl-C for (275 beacons spent
    more than 150 s in one block that Ctrl-C could not stop).

    Raises
    ------
    ScenarioError
        Naming ``beacons`` (with the most beacons that fit) when the scenario has
        beacons, ``horizon`` otherwise.
    """
    n, steps = scenario.team.state_dim, scenario.horizon_steps
    rows = derive(scenario).sensors.dim
    cost = workload.run_operations(n, rows, steps)
    if cost <= workload.MAX_RUN_OPERATIONS:
        return
    what = (
        f"one Monte Carlo run of {steps} steps with {rows} measurement rows would take about "
        f"{cost:.3g} operations, more than {workload.MAX_RUN_OPERATIONS:.3g} (about a second of "
        "one core, the longest a run may hold off Ctrl-C)"
    )
    where = Table({}, scenario.source)
    beacons = len(scenario.beacons)
    if beacons:
        base = rows - beacons * scenario.n_vehicles
        fit = 0
        while (
            fit < beacons
            and workload.run_operations(n, base + (fit + 1) * scenario.n_vehicles, steps)
            <= workload.MAX_RUN_OPERATIONS
        ):
            fit += 1
        raise where.fail(
            "beacons",
            f"{beacons} beacons heard by {scenario.n_vehicles} vehicles: {what}; "
            f"at most {fit} beacons fit this team and horizon",
        )
    raise where.fail("horizon", f"{what}; use a larger dt, fewer vehicles or fewer links")


def filter_config(scenario: Scenario, sensors: SensorSuite | None = None) -> rollout.FilterConfig:
    """The filter's clock, odometry noise Σu (2N × 2N) and :func:`sensor_suite` for ``scenario``.

    Builds a new one (and, without ``sensors``, a new suite); the layers read the
    scenario's one copy, ``derive(scenario).config`` (:mod:`planner.problem.derived`).
    """
    team = scenario.team
    return rollout.FilterConfig(
        dt=scenario.dt,
        control_cov=scenario.noise.control_cov(team),
        sensors=sensor_suite(scenario) if sensors is None else sensors,
        team=team,
        filter=scenario.filter_kind,
    )


def predicted_covariance(trajectory: Trajectory, scenario: Scenario) -> np.ndarray:
    """EKF covariance along the plan from the covariance-only rollout, shape (K+1, 3N, 3N)."""
    return rollout.covariance_rollout(
        trajectory.states,
        trajectory.controls,
        scenario.initial_covariance(),
        derive(scenario).config,
        moving=trajectory.moving(),
        history=True,
    )
