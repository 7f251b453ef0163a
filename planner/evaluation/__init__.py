"""Monte Carlo evaluation of a trajectory and the metrics built from it."""
