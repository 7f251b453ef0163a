"""The vehicle layout, declared once: how N vehicles share one state and one control vector.

Each vehicle has the pose ``[x, y, θ]`` ([m, m, rad], :data:`STATE_PER_VEHICLE` = 3)
and the control ``[v, ω]`` ([m/s, rad/s], :data:`CONTROL_PER_VEHICLE` = 2).  The
joint vectors concatenate the vehicles in order::

    state   (..., 3N) = [x1, y1, θ1, x2, y2, θ2, …, xN, yN, θN]
    control (..., 2N) = [v1, ω1, v2, ω2, …, vN, ωN]

The team size N is never stored: every function reads it from an array's last
dimension (:func:`vehicles_in_state`, :func:`vehicles_in_control`), so the same
code serves two vehicles or ten.

This is the layout of a team of unicycles.  A team whose vehicles differ (an
airplane has 4 states and 3 controls) takes its per-vehicle sizes from
:class:`estimation.models.Team` (``state_offsets``, ``position_idx``, …) instead.
"""

from __future__ import annotations

import numpy as np

#: Per-vehicle state ``[x, y, θ]``.
STATE_PER_VEHICLE = 3
#: Per-vehicle control ``[v, ω]``.
CONTROL_PER_VEHICLE = 2
#: Offsets inside one vehicle's state block.
X, Y, THETA = 0, 1, 2
#: Offsets inside one vehicle's control block.
SPEED, TURN_RATE = 0, 1


def _count(dim: int, per: int, what: str) -> int:
    if isinstance(dim, bool) or not isinstance(dim, int | np.integer):
        raise ValueError(f"expected a {what} dimension as an integer, got {dim!r}")
    if dim < per or dim % per:
        raise ValueError(
            f"expected a {what} dimension that is a positive multiple of {per}, got {dim}"
        )
    return int(dim) // per


def vehicles_in_state(dim: int) -> int:
    """Number of vehicles N of a joint state of dimension ``dim`` = 3N."""
    return _count(dim, STATE_PER_VEHICLE, "state")


def vehicles_in_control(dim: int) -> int:
    """Number of vehicles N of a joint control of dimension ``dim`` = 2N."""
    return _count(dim, CONTROL_PER_VEHICLE, "control")


def vehicles_of(x: np.ndarray) -> int:
    """Number of vehicles of a joint state array ``(..., 3N)``."""
    return vehicles_in_state(np.shape(x)[-1])


def state_dim(n: int) -> int:
    """Joint state dimension 3N of ``n`` vehicles."""
    return STATE_PER_VEHICLE * n


def control_dim(n: int) -> int:
    """Joint control dimension 2N of ``n`` vehicles."""
    return CONTROL_PER_VEHICLE * n


def position_idx(n: int) -> np.ndarray:
    """State indices of each vehicle's ``(x, y)``, shape (N, 2): ``[[0, 1], [3, 4], …]``."""
    return STATE_PER_VEHICLE * np.arange(n)[:, None] + np.array([X, Y])


def heading_idx(n: int) -> np.ndarray:
    """State indices of each vehicle's heading θ, shape (N,): ``[2, 5, …]``."""
    return STATE_PER_VEHICLE * np.arange(n) + THETA


def position_columns(n: int) -> np.ndarray:
    """All position indices in order, shape (2N,): ``[x1, y1, x2, y2, …]`` → ``[0, 1, 3, 4, …]``."""
    return position_idx(n).reshape(-1)


def check_planar_poses(team, subject: str) -> None:
    """``ValueError`` unless every vehicle of ``team`` has the planar pose ``(x, y, θ)`` as state.

    The state of this module's layout: 3 entries, the position at 0 and 1, the
    heading at 2 (a unicycle; an airplane's 4 states are not one).  The message
    starts with ``subject``, what needs the poses (e.g. "the inekf runs on SE(2)
    poses (x, y, θ)"), and names the first vehicle that breaks it.
    """
    for i, m in enumerate(team.models):
        if m.state_dim() != STATE_PER_VEHICLE or tuple(m.position) != (X, Y) or m.heading != THETA:
            raise ValueError(
                f"{subject}; vehicle {i + 1} is a {m.name!r} with state {m.state_names}"
            )


def pose_slice(i: int) -> slice:
    """Slice of vehicle ``i``'s pose ``[x, y, θ]`` in the joint state."""
    return slice(STATE_PER_VEHICLE * i, STATE_PER_VEHICLE * (i + 1))


def speed_idx(n: int) -> np.ndarray:
    """Control indices of each vehicle's speed v, shape (N,): ``[0, 2, …]``."""
    return CONTROL_PER_VEHICLE * np.arange(n) + SPEED


def turn_rate_idx(n: int) -> np.ndarray:
    """Control indices of each vehicle's turn rate ω, shape (N,): ``[1, 3, …]``."""
    return CONTROL_PER_VEHICLE * np.arange(n) + TURN_RATE


def split_state(x: np.ndarray) -> np.ndarray:
    """``(..., 3N)`` → ``(..., N, 3)``: one pose row per vehicle (a view when possible)."""
    x = np.asarray(x)
    return x.reshape(x.shape[:-1] + (vehicles_of(x), STATE_PER_VEHICLE))


def join_state(poses: np.ndarray) -> np.ndarray:
    """``(..., N, 3)`` → ``(..., 3N)``: the inverse of :func:`split_state`."""
    poses = np.asarray(poses)
    if poses.ndim < 2 or poses.shape[-1] != STATE_PER_VEHICLE:
        raise ValueError(f"expected poses with shape (..., N, 3), got {poses.shape}")
    return poses.reshape(poses.shape[:-2] + (-1,))


def split_control(u: np.ndarray) -> np.ndarray:
    """``(..., 2N)`` → ``(..., N, 2)``: one ``[v, ω]`` row per vehicle."""
    u = np.asarray(u)
    n = vehicles_in_control(u.shape[-1])
    return u.reshape(u.shape[:-1] + (n, CONTROL_PER_VEHICLE))


def join_control(u: np.ndarray) -> np.ndarray:
    """``(..., N, 2)`` → ``(..., 2N)``: the inverse of :func:`split_control`."""
    u = np.asarray(u)
    if u.ndim < 2 or u.shape[-1] != CONTROL_PER_VEHICLE:
        raise ValueError(f"expected controls with shape (..., N, 2), got {u.shape}")
    return u.reshape(u.shape[:-2] + (-1,))


def positions(x: np.ndarray) -> np.ndarray:
    """Each vehicle's position, ``(..., 3N)`` → ``(..., N, 2)`` [m]."""
    return split_state(x)[..., [X, Y]]


def headings(x: np.ndarray) -> np.ndarray:
    """Each vehicle's heading, ``(..., 3N)`` → ``(..., N)`` [rad]."""
    return split_state(x)[..., THETA]


def states_from_poses(xy: np.ndarray, theta: np.ndarray | None = None) -> np.ndarray:
    """Joint states from positions ``(..., N, 2)`` [m] and headings ``(..., N)`` [rad] (or 0)."""
    xy = np.asarray(xy, dtype=float)
    if xy.ndim < 2 or xy.shape[-1] != 2:
        raise ValueError(f"expected positions with shape (..., N, 2), got {xy.shape}")
    poses = np.zeros(xy.shape[:-1] + (STATE_PER_VEHICLE,))
    poses[..., [X, Y]] = xy
    if theta is not None:
        poses[..., THETA] = theta
    return join_state(poses)


def position_var(P: np.ndarray) -> np.ndarray:
    """Position variance ``Pxx + Pyy`` of each vehicle, ``(..., 3N, 3N)`` → ``(..., N)`` [m²]."""
    P = np.asarray(P)
    if P.ndim < 2 or P.shape[-1] != P.shape[-2]:
        raise ValueError(f"expected covariances with shape (..., 3N, 3N), got {P.shape}")
    d = split_state(np.diagonal(P, axis1=-2, axis2=-1))  # (..., N, 3)
    return d[..., X] + d[..., Y]


def position_rmse(P: np.ndarray) -> np.ndarray:
    """Predicted position RMSE of each vehicle ``sqrt(Pxx + Pyy)`` [m], shape (..., N)."""
    return np.sqrt(position_var(P))
