"""Nominal states and controls through sampled positions, as the trajectory builds them."""

from __future__ import annotations

import numpy as np

from estimation import layout


def chord_states(
    positions: np.ndarray, moving: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """Nominal states and controls through sampled positions, as :class:`Trajectory` builds them.

    Each step's heading is its chord direction, its speed the chord length over
    ``dt`` and its turn rate the heading change to the next step (see
    :meth:`planner.problem.trajectory.Trajectory.from_positions`), so the covariance
    rolled out along them is the one the evaluator predicts along the final
    trajectory, and the states follow the Euler kinematics exactly.  While a
    vehicle holds it keeps its last heading.

    Parameters
    ----------
    positions : ndarray, shape (..., m+1, N, 2)
        Positions of every vehicle at successive steps [m].
    moving : ndarray of bool, shape (..., m, N)
        Vehicle under way during the step.
    dt : float
        Step [s].

    Returns
    -------
    states : ndarray, shape (..., m+1, 3N)
    controls : ndarray, shape (..., m, 2N)
    """
    d = np.diff(positions, axis=-3)  # (..., m, N, 2)
    chord = np.hypot(d[..., 0], d[..., 1])
    heading = np.arctan2(d[..., 1], d[..., 0])
    # Holds keep the last heading under way: forward-fill over non-moving steps.
    steps = np.arange(moving.shape[-2])[:, None]
    last = np.maximum.accumulate(np.where(moving, steps, 0), axis=-2)
    heading = np.unwrap(np.take_along_axis(heading, last, axis=-2), axis=-2)
    theta = np.concatenate([heading, heading[..., -1:, :]], axis=-2)  # (..., m+1, N)
    states = layout.states_from_poses(positions, theta)
    speed = np.where(moving, chord / dt, 0.0)  # v = chord / dt
    turn_rate = np.diff(theta, axis=-2) / dt  # ω = Δθ / dt
    controls = layout.join_control(np.stack([speed, turn_rate], axis=-1))
    return states, controls
