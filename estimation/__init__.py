"""Physics and filtering of the two-vehicle problem: models, EKF, rollout, Monte Carlo, observability (numpy/scipy/numba only, no OMPL)."""
