"""Motion and measurement models of the two-vehicle problem (thesis chapter 3).

All functions broadcast over leading axes: a joint state ``x`` has shape
``(..., 6)`` as ``[x1, y1, θ1, x2, y2, θ2]`` ([m, m, rad, m, m, rad]) and a control
``u`` has shape ``(..., 4)`` as ``[v1, ω1, v2, ω2]`` ([m/s, rad/s, m/s, rad/s]).
"""

from __future__ import annotations

import numpy as np

STATE_DIM = 6
CONTROL_DIM = 4
POS_IDX = np.array([[0, 1], [3, 4]])  #: position indices of vehicle 1 and 2
HEADING_IDX = np.array([2, 5])  #: heading indices


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Wrap angles to [-π, π) [rad]."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def pair_step(x: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
    """One Euler step of the two Dubins vehicles, thesis eq. 3.11.

    ``x_k = x_{k-1} + B(θ_{k-1}) u_{k-1}`` with, per vehicle,
    ``x += v cosθ Δt``, ``y += v sinθ Δt``, ``θ += ω Δt``.

    Parameters
    ----------
    x : ndarray, shape (..., 6)
        Joint state [m, m, rad, m, m, rad].
    u : ndarray, shape (..., 4)
        Controls [m/s, rad/s, m/s, rad/s].
    dt : float
        Time step [s].

    Returns
    -------
    ndarray, shape (..., 6)
        Next joint state (headings are not wrapped).
    """
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    out = np.array(np.broadcast_to(x, np.broadcast_shapes(x.shape, u.shape[:-1] + (6,))))
    for i in range(2):
        th = x[..., 3 * i + 2]
        v, w = u[..., 2 * i], u[..., 2 * i + 1]
        out[..., 3 * i] += v * np.cos(th) * dt
        out[..., 3 * i + 1] += v * np.sin(th) * dt
        out[..., 3 * i + 2] += w * dt
    return out


def pair_jacobians(x: np.ndarray, u: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians of :func:`pair_step`, thesis eq. 3.16.

    Per vehicle, with ``c = cosθ``, ``s = sinθ``::

        Φ = [[1, 0, -v s Δt],        Γ = [[c Δt, 0 ],
             [0, 1,  v c Δt],             [s Δt, 0 ],
             [0, 0,  1     ]]             [0,    Δt]]

    and the joint ``F = blockdiag(Φ1, Φ2)``, ``G = blockdiag(Γ1, Γ2)``.

    Returns
    -------
    F : ndarray, shape (..., 6, 6)
        ∂x_k/∂x_{k-1}.
    G : ndarray, shape (..., 6, 4)
        ∂x_k/∂u_{k-1}.
    """
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    shape = np.broadcast_shapes(x.shape[:-1], u.shape[:-1])
    F = np.zeros(shape + (6, 6))
    G = np.zeros(shape + (6, 4))
    idx = np.arange(6)
    F[..., idx, idx] = 1.0
    for i in range(2):
        th = x[..., 3 * i + 2]
        v = u[..., 2 * i]
        c, s = np.cos(th), np.sin(th)
        r = 3 * i
        F[..., r, r + 2] = -v * s * dt
        F[..., r + 1, r + 2] = v * c * dt
        G[..., r, 2 * i] = c * dt
        G[..., r + 1, 2 * i] = s * dt
        G[..., r + 2, 2 * i + 1] = dt
    return F, G


def range_model(x: np.ndarray) -> np.ndarray:
    """Inter-vehicle range ρ = ‖p2 − p1‖, thesis eq. 3.12 first row [m], shape (...,)."""
    x = np.asarray(x, dtype=float)
    return np.hypot(x[..., 3] - x[..., 0], x[..., 4] - x[..., 1])


def range_jacobian(x: np.ndarray) -> np.ndarray:
    """∂ρ/∂x, thesis eq. 3.20 first row, shape (..., 6).

    ``[-Δx/ρ, -Δy/ρ, 0, Δx/ρ, Δy/ρ, 0]`` with ``Δ = p2 − p1``.  Undefined at ρ = 0;
    callers gate updates whose predicted range is below 1e-6 m.
    """
    x = np.asarray(x, dtype=float)
    dx = x[..., 3] - x[..., 0]
    dy = x[..., 4] - x[..., 1]
    rho = np.hypot(dx, dy)
    H = np.zeros(x.shape[:-1] + (6,))
    H[..., 0] = -dx / rho
    H[..., 1] = -dy / rho
    H[..., 3] = dx / rho
    H[..., 4] = dy / rho
    return H


def bearing_model(x: np.ndarray) -> np.ndarray:
    """Relative bearings, thesis eq. 3.12 rows 2–3 [rad], shape (..., 2), wrapped.

    ``β1 = atan2(y2 − y1, x2 − x1) − θ1`` and ``β2 = atan2(y1 − y2, x1 − x2) − θ2``
    (the four-quadrant form of the thesis's arctan).
    """
    x = np.asarray(x, dtype=float)
    dx = x[..., 3] - x[..., 0]
    dy = x[..., 4] - x[..., 1]
    b1 = np.arctan2(dy, dx) - x[..., 2]
    b2 = np.arctan2(-dy, -dx) - x[..., 5]
    return wrap_angle(np.stack([b1, b2], axis=-1))


def bearing_jacobian(x: np.ndarray) -> np.ndarray:
    """∂β/∂x, thesis eq. 3.20 rows 2–3, shape (..., 2, 6).

    ``∂β1/∂x = [Δy/ρ², -Δx/ρ², -1, -Δy/ρ², Δx/ρ², 0]`` and
    ``∂β2/∂x = [Δy/ρ², -Δx/ρ², 0, -Δy/ρ², Δx/ρ², -1]``.

    Both bearings see the same line of sight, so their position derivatives are
    equal.  (The thesis prints the second row with the opposite sign on its
    position terms; differentiating ``atan2(y1 − y2, x1 − x2)`` gives the form
    above, and the finite-difference test pins it.)
    """
    x = np.asarray(x, dtype=float)
    dx = x[..., 3] - x[..., 0]
    dy = x[..., 4] - x[..., 1]
    r2 = dx * dx + dy * dy
    H = np.zeros(x.shape[:-1] + (2, 6))
    for row in range(2):
        H[..., row, 0] = dy / r2
        H[..., row, 1] = -dx / r2
        H[..., row, 3] = -dy / r2
        H[..., row, 4] = dx / r2
    H[..., 0, 2] = -1.0
    H[..., 1, 5] = -1.0
    return H


def measurement_model(x: np.ndarray, use_bearing: bool) -> np.ndarray:
    """Stacked measurement ``h(x)``: ``[ρ]`` or ``[ρ, β1, β2]``, shape (..., m)."""
    rho = range_model(x)[..., None]
    if not use_bearing:
        return rho
    return np.concatenate([rho, bearing_model(x)], axis=-1)


def measurement_jacobian(x: np.ndarray, use_bearing: bool) -> np.ndarray:
    """Stacked measurement Jacobian ``H = ∂h/∂x``, shape (..., m, 6)."""
    H = range_jacobian(x)[..., None, :]
    if not use_bearing:
        return H
    return np.concatenate([H, bearing_jacobian(x)], axis=-2)


def measurement_cov(sigma_range: float, sigma_bearing: float, use_bearing: bool) -> np.ndarray:
    """Measurement noise covariance R, shape (m, m): diag(σρ²[, σβ², σβ²])."""
    if not use_bearing:
        return np.array([[sigma_range**2]])
    return np.diag([sigma_range**2, sigma_bearing**2, sigma_bearing**2])


def linear_1d_model() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The 1-D two-vehicle model of thesis eq. 3.1–3.2.

    State ``[x1, ẋ1, x2, ẋ2]``, input the accelerations ``[a1, a2]``,
    measurements relative range ``x1 − x2`` and relative velocity ``ẋ1 − ẋ2``.

    Returns
    -------
    A : ndarray, shape (4, 4)
    B : ndarray, shape (4, 2)
    C : ndarray, shape (2, 4)
    """
    A = np.array([[0, 1, 0, 0], [0, 0, 0, 0], [0, 0, 0, 1], [0, 0, 0, 0]], dtype=float)
    B = np.array([[0, 0], [1, 0], [0, 0], [0, 1]], dtype=float)
    C = np.array([[1, 0, -1, 0], [0, 1, 0, -1]], dtype=float)
    return A, B, C
