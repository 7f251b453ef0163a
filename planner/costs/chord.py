"""Nominal states and controls through sampled positions, as the trajectory builds them."""

from __future__ import annotations

import numpy as np

from estimation import layout
from estimation.models import Team


def chord_states(
    positions: np.ndarray, moving: np.ndarray, dt: float, team: Team | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Nominal states and controls through sampled positions, as :class:`Trajectory` builds them.

    Each step's heading is its chord direction, its speed the chord length over
    ``dt`` and its turn rate the heading change to the next step (see
    :meth:`planner.problem.trajectory.Trajectory.from_positions`), so the covariance
    rolled out along them is the one the evaluator predicts along the final
    trajectory, and the states follow the Euler kinematics exactly.  While a
    vehicle holds it keeps its last heading.

    In 3-D (``positions`` with a z column, and the ``team``) the heading and speed
    are the horizontal chord's and an airplane's climb rate is ``Δz / dt`` (its
    third control); a ground vehicle's z (its known altitude) is not a state.

    Parameters
    ----------
    positions : ndarray, shape (..., m+1, N, 2), or (..., m+1, N, 3) with ``team``
        Positions of every vehicle at successive steps [m].
    moving : ndarray of bool, shape (..., m, N)
        Vehicle under way during the step.
    dt : float
        Step [s].
    team : Team, optional
        The vehicles, for 3-D positions (default: unicycles).

    Returns
    -------
    states : ndarray, shape (..., m+1, 3N) (the team's ``state_dim`` in 3-D)
    controls : ndarray, shape (..., m, 2N) (the team's ``control_dim`` in 3-D)
    """
    d = np.diff(positions, axis=-3)  # (..., m, N, 2)
    chord = np.hypot(d[..., 0], d[..., 1])
    heading = np.arctan2(d[..., 1], d[..., 0])
    # Holds keep the last heading under way: forward-fill over non-moving steps.
    steps = np.arange(moving.shape[-2])[:, None]
    last = np.maximum.accumulate(np.where(moving, steps, 0), axis=-2)
    heading = np.unwrap(np.take_along_axis(heading, last, axis=-2), axis=-2)
    theta = np.concatenate([heading, heading[..., -1:, :]], axis=-2)  # (..., m+1, N)
    speed = np.where(moving, chord / dt, 0.0)  # v = chord / dt
    turn_rate = np.diff(theta, axis=-2) / dt  # ω = Δθ / dt
    if positions.shape[-1] == 2:
        states = layout.states_from_poses(positions, theta)
        controls = layout.join_control(np.stack([speed, turn_rate], axis=-1))
        return states, controls
    if team is None:
        raise ValueError("expected the team with 3-D positions")
    states = np.empty(positions.shape[:-2] + (team.state_dim,))
    controls = np.empty(speed.shape[:-1] + (team.control_dim,))
    for i, c in enumerate(team.control_offsets):
        p = team.position_idx(i)
        states[..., p[0]] = positions[..., i, 0]
        states[..., p[1]] = positions[..., i, 1]
        states[..., team.heading_idx(i)] = theta[..., i]
        controls[..., c] = speed[..., i]
        controls[..., c + 1] = turn_rate[..., i]
        if team.has_altitude(i):
            states[..., p[2]] = positions[..., i, 2]
            controls[..., c + 2] = np.where(moving[..., i], d[..., i, 2] / dt, 0.0)  # ż = Δz / dt
    return states, controls
