"""OMPL's side of the problem: the joint Dubins state space, validity, goal and setup."""
