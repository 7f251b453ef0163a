"""Paths for the vehicle pair: scenarios, trajectories, families, OMPL planners, evaluation, CLI."""
