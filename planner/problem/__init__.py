"""The problem layer: scenarios (TOML and presets), the geometry rules, trajectories.

Nothing here imports OMPL: a :class:`~planner.problem.scenario.Scenario` states the
problem, a :class:`~planner.problem.trajectory.Trajectory` is the one hand-off
between every planner and the evaluator.
"""
