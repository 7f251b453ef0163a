"""Motion model of a team of Dubins vehicles (thesis chapter 3) and the thesis's 1-D model.

All functions broadcast over leading axes.  A joint state ``x`` has shape
``(..., 3N)`` as ``[x1, y1, θ1, …, xN, yN, θN]`` ([m, m, rad]) and a control ``u``
``(..., 2N)`` as ``[v1, ω1, …, vN, ωN]`` ([m/s, rad/s]); see :mod:`estimation.layout`.
N comes from the arrays.  The measurement models are sensor components in
:mod:`estimation.sensors`.
"""

from __future__ import annotations

import numpy as np

from estimation import layout


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Wrap angles to [-π, π) [rad]; arrays or scalars (the numba kernel compiles it too)."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def _state_and_control(x: object, u: object) -> tuple[np.ndarray, np.ndarray, int]:
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    n = layout.vehicles_of(x)
    if u.ndim < 1 or u.shape[-1] != layout.control_dim(n):
        raise ValueError(
            f"expected controls (..., {layout.control_dim(n)}) for states of {n} vehicles, "
            f"got {u.shape}"
        )
    return x, u, n


def team_step(x: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
    """One Euler step of every Dubins vehicle, thesis eq. 3.11.

    ``x_k = x_{k-1} + B(θ_{k-1}) u_{k-1}`` with, per vehicle,
    ``x += v cosθ Δt``, ``y += v sinθ Δt``, ``θ += ω Δt``.

    Parameters
    ----------
    x : ndarray, shape (..., 3N)
        Joint state [m, m, rad, …].
    u : ndarray, shape (..., 2N)
        Controls [m/s, rad/s, …].
    dt : float
        Time step [s].

    Returns
    -------
    ndarray, shape (..., 3N)
        Next joint state (headings are not wrapped).
    """
    x, u, n = _state_and_control(x, u)
    out = np.array(np.broadcast_to(x, np.broadcast_shapes(x.shape, u.shape[:-1] + x.shape[-1:])))
    px, th = layout.position_idx(n).T, layout.heading_idx(n)
    theta = x[..., th]
    v, w = u[..., layout.speed_idx(n)], u[..., layout.turn_rate_idx(n)]
    out[..., px[0]] += v * np.cos(theta) * dt
    out[..., px[1]] += v * np.sin(theta) * dt
    out[..., th] += w * dt
    return out


def team_jacobians(x: np.ndarray, u: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians of :func:`team_step`, thesis eq. 3.16.

    Per vehicle, with ``c = cosθ``, ``s = sinθ``::

        Φ = [[1, 0, -v s Δt],        Γ = [[c Δt, 0 ],
             [0, 1,  v c Δt],             [s Δt, 0 ],
             [0, 0,  1     ]]             [0,    Δt]]

    and the joint ``F = blockdiag(Φ1, …, ΦN)``, ``G = blockdiag(Γ1, …, ΓN)``.

    Returns
    -------
    F : ndarray, shape (..., 3N, 3N)
        ∂x_k/∂x_{k-1}.
    G : ndarray, shape (..., 3N, 2N)
        ∂x_k/∂u_{k-1}.
    """
    x, u, n = _state_and_control(x, u)
    shape = np.broadcast_shapes(x.shape[:-1], u.shape[:-1])
    ns, nc = layout.state_dim(n), layout.control_dim(n)
    F = np.zeros(shape + (ns, ns))
    G = np.zeros(shape + (ns, nc))
    idx = np.arange(ns)
    F[..., idx, idx] = 1.0
    px, py = layout.position_idx(n).T
    th, sv, sw = layout.heading_idx(n), layout.speed_idx(n), layout.turn_rate_idx(n)
    theta, v = x[..., th], u[..., sv]
    c, s = np.cos(theta), np.sin(theta)
    F[..., px, th] = -v * s * dt
    F[..., py, th] = v * c * dt
    G[..., px, sv] = c * dt
    G[..., py, sv] = s * dt
    G[..., th, sw] = dt
    return F, G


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
