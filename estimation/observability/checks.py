"""Input checks shared by the observability analyses; each raises ValueError saying what came."""

from __future__ import annotations

import numpy as np

from estimation import layout
from estimation.sensors import MIN_PREDICTED_RANGE, SensorSuite

#: Measurement sets by name (:meth:`SensorSuite.from_names`): name → (range?, bearings?).
MEASUREMENTS = {"range": (True, False), "bearing": (False, True), "range+bearing": (True, True)}
#: Default relative tolerance for numerical rank: a singular value (Lie, linear) or an
#: eigenvalue (Gramian) counts as zero when it is at most this times the largest one.
#: Both computations are exact up to round-off (≈1e-15 relative), so 1e-9 leaves six
#: orders of margin; for the range Gramian it means a line of sight that turns by less
#: than ≈ 3e-5 rad over the whole trajectory counts as not turning.
RANK_RTOL = 1e-9
#: Below this distance [m] the range and bearing Jacobians are undefined (the EKF gates there).
MIN_RANGE = MIN_PREDICTED_RANGE

Measurement = str | SensorSuite


def sensor_suite(measurement: Measurement) -> SensorSuite:
    """The sensors of ``measurement``: a :class:`SensorSuite`, or a name of :data:`MEASUREMENTS`.

    A name measures the first two vehicles; its noise is irrelevant here (the
    analyses weight by ``meas_cov``).
    """
    if isinstance(measurement, SensorSuite):
        return measurement
    if not isinstance(measurement, str) or measurement not in MEASUREMENTS:
        raise ValueError(
            f"unknown measurement {measurement!r}; expected a SensorSuite or one of "
            f"{', '.join(MEASUREMENTS)}"
        )
    return SensorSuite.from_names(measurement)


def finite_array(a: object, name: str) -> np.ndarray:
    """``a`` as a float array, refusing what is not numbers or not finite."""
    try:
        arr = np.asarray(a, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(
            f"expected {name} as an array of numbers, got {type(a).__name__}"
        ) from None
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite (no NaN or inf)")
    return arr


def check_state(x: object, name: str = "x", team=None) -> np.ndarray:
    """Joint states ``(..., 3N)``, or ``(..., team.state_dim)`` of a given team."""
    x = finite_array(x, name)
    if team is not None:
        if x.ndim < 1 or x.shape[-1] != team.state_dim:
            raise ValueError(f"expected {name} with shape (..., {team.state_dim}), got {x.shape}")
        return x
    if x.ndim < 1 or x.shape[-1] % layout.STATE_PER_VEHICLE or x.shape[-1] == 0:
        raise ValueError(f"expected {name} with shape (..., 3N), got {x.shape}")
    return x


def check_states(states: object, min_steps: int = 1) -> np.ndarray:
    """State sequences ``(..., K+1, 3N)`` with at least ``min_steps`` samples."""
    X = finite_array(states, "states")
    n = X.shape[-1] if X.ndim else 0
    if X.ndim < 2 or n == 0 or n % layout.STATE_PER_VEHICLE or X.shape[-2] < min_steps:
        raise ValueError(f"expected states with shape (..., K+1, 3N), got {X.shape}")
    return X


def check_rtol(rtol: float) -> float:
    """A relative tolerance in (0, 1)."""
    if not (np.isfinite(rtol) and 0.0 < rtol < 1.0):
        raise ValueError(f"expected rtol in (0, 1), got {rtol!r}")
    return float(rtol)


def meas_cov_inverse(meas_cov: object, m: int) -> np.ndarray:
    """R⁻¹ for ``m`` measurement rows (identity when ``meas_cov`` is None)."""
    if meas_cov is None:
        return np.eye(m)
    R = finite_array(meas_cov, "meas_cov")
    if R.shape != (m, m):
        raise ValueError(f"expected meas_cov with shape {(m, m)}, got {R.shape}")
    if not np.allclose(R, R.T) or np.linalg.eigvalsh(R).min() <= 0:
        raise ValueError("meas_cov must be symmetric positive definite")
    return np.linalg.inv(R)


def check_separation(x: np.ndarray, suite: SensorSuite, team=None) -> np.ndarray:
    """Distances of the measured pairs (..., m); refuses states where a pair coincides."""
    d = suite.row_distance(x, team)
    if ((d < MIN_RANGE) & suite.gated_rows()).any():
        raise ValueError(
            f"the vehicles coincide (range < {MIN_RANGE:g} m) at some state; "
            "range and bearing are undefined there"
        )
    return d


def check_controls(controls: object, states_shape: tuple[int, ...]) -> np.ndarray:
    """Controls ``(..., K, 2N)`` matching states ``(..., K+1, 3N)``."""
    U = np.asarray(controls, dtype=float)
    n = layout.vehicles_in_state(states_shape[-1])
    want = states_shape[:-2] + (states_shape[-2] - 1, layout.control_dim(n))
    if U.shape != want:
        raise ValueError(
            f"expected controls with shape {want} for states {states_shape}, got {U.shape}"
        )
    return finite_array(U, "controls")


def check_dt(dt: object) -> float:
    """A positive finite step [s]."""
    try:
        val = float(dt)
    except (TypeError, ValueError):
        raise ValueError(f"expected dt as a positive finite number [s], got {dt!r}") from None
    if not (np.isfinite(val) and val > 0):
        raise ValueError(f"expected dt as a positive finite number [s], got {dt!r}")
    return val
