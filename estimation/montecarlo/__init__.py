"""Monte Carlo engine: truth, odometry, measurements and the EKF for many runs at once.

* :mod:`~estimation.montecarlo.noise` — the standard-normal draws (:func:`draw_noise`);
* :mod:`~estimation.montecarlo.engine` — :func:`simulate`: checks and packs the inputs;
* :mod:`~estimation.montecarlo.kernel` — the numba kernel, parallel over runs;
* :mod:`~estimation.montecarlo.result` — :class:`MonteCarloResult` and its statistics.
"""

from estimation.montecarlo.engine import simulate, warm_up
from estimation.montecarlo.noise import NoiseDraws, draw_noise
from estimation.montecarlo.result import MonteCarloResult, anees_bounds, nees_on_support

__all__ = [
    "MonteCarloResult",
    "NoiseDraws",
    "anees_bounds",
    "draw_noise",
    "nees_on_support",
    "simulate",
    "warm_up",
]
