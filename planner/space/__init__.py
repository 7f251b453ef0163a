"""OMPL's side of the problem: one joint Dubins state space and the objects around it.

:mod:`~planner.space.state_space` (the compound space, numpy conversions, the
steering radius), :mod:`~planner.space.validity` (the validity checker, and edge
samples checked in batches), :mod:`~planner.space.goal` (the goal disks and the
one goal sampler), :mod:`~planner.space.setup` (``make_problem``: the
``SimpleSetup`` every planner runs on) and :mod:`~planner.space.dubins` (shortest
Dubins paths in numpy).
"""
