"""Test trajectories and conformance checks for planners (estimation side: estimation.testing).

Importable, so that a planner or a part written outside coopnav can be checked
by the same suites as the built-in ones.  Nothing here is used by the product.
"""

from __future__ import annotations

import numpy as np

from planner.problem.trajectory import Trajectory

#: Relative slack of :func:`check_every_sample` on the control limits (round-off).
LIMIT_SLACK = 1e-9


def weaving_pair(
    steps: int = 300, hold1: int = 40, in_line: bool = False, dt: float = 0.1
) -> Trajectory:
    """Out-of-phase sinusoids (separation 140–460 m); vehicle 1 arrives ``hold1`` steps early.

    ``in_line``: vehicle 1 flies straight and vehicle 2 weaves slightly 300 m behind
    it, so that vehicle 1's bearing to vehicle 2 stays within noise of ±π.
    """
    s = 30.0 * dt * np.arange(steps + 1)
    if in_line:
        p1 = np.column_stack([s, np.zeros_like(s)])
        p2 = np.column_stack([s - 300.0, 2.0 * np.sin(2 * np.pi * s / 300.0)])
    else:
        p1 = np.column_stack([s, 80.0 * np.sin(2 * np.pi * s / 615.38)])
        p2 = np.column_stack([s, 300.0 + 80.0 * np.sin(2 * np.pi * s / 666.67 + np.pi)])
    return Trajectory.from_positions(dt, (p1[: steps + 1 - hold1], p2))


def check_planner(name: str, scenario=None, max_iterations: int = 60, backstop: float = 120.0):
    """A registered planner conforms; returns its plan.

    * its plan is valid (:meth:`Trajectory.violations` empty) and meets the deadline;
    * with ``max_iterations`` (when its parameters have it) the same seed gives the
      same plan, to the bit, whatever the machine's speed (the wall-clock limit
      ``backstop`` [s] is a generous bound only);
    * an OMPL planner (``factory``) honours a user's validity checker (here:
      vehicle 1 stays below y = 150 m) and the problem's goal when driven through
      :func:`planner.make_problem` / :func:`planner.make_planner`.
    """
    import dataclasses

    import planner
    from planner import registry
    from planner.problem.scenario import load_scenario

    scenario = load_scenario("thesis") if scenario is None else scenario
    entry = registry.entry(name)
    fields = {f.name for f in dataclasses.fields(entry.params)} if entry.params else set()
    capped = "max_iterations" in fields
    if capped:
        tables = dict(scenario.planners)
        tables[name] = {**tables.get(name, {}), "max_iterations": max_iterations}
        scenario = dataclasses.replace(scenario, planners=tables)
    first = entry.plan(scenario, seed=3, time_limit=backstop)
    assert first.solved, f"{name}: no valid plan ({first.info.get('violations')})"
    traj = first.trajectory
    assert traj.violations(scenario) == [] and traj.deadline_met(scenario)
    if capped or entry.factory is None:
        again = entry.plan(scenario, seed=3, time_limit=backstop).trajectory
        np.testing.assert_array_equal(again.states, traj.states)
    if entry.factory is not None and capped:
        problem = planner.make_problem(scenario, seed=3)
        ours = problem.checker

        def below(state):
            return ours.isValid(state) and state[0].getY() < 150.0

        problem.setup.setStateValidityChecker(below)
        # twice the cap: the narrower free space (y < 150 m) costs the tree planners
        # more samples (rrt-cost on seed 3: solved at 120 iterations in about 18 s
        # on a busy 2-core machine, 100 s at the 1200 this check used to take)
        p = planner.make_planner(name, problem, seed=3, max_iterations=2 * max_iterations)
        problem.setup.setPlanner(p)
        problem.setup.solve(backstop)
        user = planner.solution_trajectory(problem)
        assert user is not None, f"{name}: no plan under the user's validity checker"
        assert user.states[:, 1].max() < 150.0
        gx = [v.goal for v in scenario.vehicles]
        end = [user.states[-1, 3 * i : 3 * i + 2] for i in range(scenario.n_vehicles)]
        for g, e in zip(gx, end, strict=True):
            assert np.hypot(*(np.asarray(g) - e)) <= scenario.goal_tolerance + 1e-9
        del p
        problem.release()
    return first


def check_every_sample(traj: Trajectory, scenario) -> None:
    """Assert a plan keeps every limit at every sample, from its states and controls.

    Independently of :meth:`Trajectory.violations`: the states follow each model's
    Euler step; every speed is in ``[0, speed]``, every turn rate within
    ``max_turn_rate`` and every other control within its model's limit
    (:meth:`~planner.problem.scenario.Scenario.control_limits`: an airplane's climb
    rate within ``v sin γ_max``); an airplane stays in the altitude band, a ground
    vehicle at its known altitude; every pair keeps the 3-D (or planar)
    ``min_separation``; every sample is in free space (workspace, obstacles, a
    prism within its heights); every vehicle ends in its goal disk or sphere.
    """
    from estimation.models import team_step
    from planner.problem.geometry import FreeSpace

    team, X, U, dt = traj.vehicles, traj.states, traj.controls, traj.dt
    np.testing.assert_allclose(team_step(X[:-1], U, dt, team), X[1:], atol=1e-9)
    P = traj.joint_positions()  # (K+1, N, 2 or 3); a ground vehicle at its known altitude
    for i, c in enumerate(team.control_offsets):
        q = team.models[i].control_dim()
        v = U[:, c]
        assert np.all(v >= 0.0), f"vehicle {i + 1}: a negative speed"
        limit = scenario.control_limits(i, v)  # (K, q)
        over = np.abs(U[:, c : c + q]) > limit * (1 + LIMIT_SLACK)
        assert not over.any(), f"vehicle {i + 1}: control {np.argwhere(over)[0]} over its limit"
        if P.shape[-1] == 3 and team.has_altitude(i):
            assert P[:, i, 2].min() >= scenario.altitude_range[0], f"vehicle {i + 1} too low"
            assert P[:, i, 2].max() <= scenario.altitude_range[1], f"vehicle {i + 1} too high"
        elif P.shape[-1] == 3:
            np.testing.assert_array_equal(P[:, i, 2], team.altitudes[i])
    for i in range(team.size):
        for j in range(i + 1, team.size):
            gap = np.linalg.norm(P[:, i] - P[:, j], axis=-1).min()
            assert gap >= scenario.min_separation, f"vehicles {i + 1}, {j + 1}: {gap:.3f} m apart"
    assert FreeSpace(scenario).in_free_space(P).all(), "a sample outside the free space"
    goals = scenario.goal_points() if P.shape[-1] == 3 else scenario.goals
    end = P[np.asarray(traj.arrival_step), np.arange(team.size)]
    assert np.all(np.linalg.norm(end - goals, axis=-1) <= scenario.goal_tolerance * (1 + 1e-6))
