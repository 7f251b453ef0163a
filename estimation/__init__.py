"""Physics and filtering of the two-vehicle problem.

Models, EKF, covariance rollout, Monte Carlo and observability; numpy, scipy and
numba only, never OMPL.
"""
