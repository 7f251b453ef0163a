"""Physics and filtering of a team of Dubins vehicles; numpy, scipy and numba only, never OMPL.

Data flow, one module each:

* :mod:`~estimation.layout` — how N vehicles share one state ``(..., 3N)`` and one
  control ``(..., 2N)``; index helpers and the position RMSE;
* :mod:`~estimation.models` — the motion model (eq. 3.11, 3.16) and the 1-D model;
* :mod:`~estimation.sensors` — measurement components (range, bearing) stacked in a
  :class:`~estimation.sensors.SensorSuite`;
* :mod:`~estimation.ekf` — batched EKF predict / update steps;
* :mod:`~estimation.rollout` — :class:`~estimation.rollout.FilterConfig` and the
  covariance-only rollout (the planners' cost engine);
* :mod:`~estimation.montecarlo` — the numba Monte Carlo engine;
* :mod:`~estimation.observability` — linear, Lie-derivative and Gramian analyses.
"""
