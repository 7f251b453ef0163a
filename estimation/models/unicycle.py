"""The Dubins unicycle of the thesis (chapter 3): state ``[x, y, θ]``, control ``[v, ω]``.

Euler step, thesis eq. 3.11 (positions use the prior heading)::

    x_k = x_{k−1} + v cosθ_{k−1} Δt
    y_k = y_{k−1} + v sinθ_{k−1} Δt
    θ_k = θ_{k−1} + ω Δt

Jacobians, thesis eq. 3.16, with ``c = cosθ``, ``s = sinθ``::

    Φ = [[1, 0, −v s Δt],        Γ = [[c Δt, 0 ],
         [0, 1,  v c Δt],             [s Δt, 0 ],
         [0, 0,  1     ]]             [0,    Δt]]

so ``Φ − I`` has the entries (0, 2) and (1, 2), and ``Γ = B(θ) Δt`` the entries
(0, 0), (1, 0) and (2, 1) of the input matrix ``B = [[c, 0], [s, 0], [0, 1]]``.
Units: [m, m, rad] and [m/s, rad/s], Δt [s].  The functions below are the only
copy of these formulas: numpy, the dual numbers and the compiled kernels all
call them.
"""

from __future__ import annotations

import numpy as np

from estimation.jit import inline
from estimation.models import VehicleModel, register_model


@inline
def step(x, a, u, c, dt, out):
    """``out[a:a+3] = f(x[a:a+3], u[c:c+2])`` by eq. 3.11; ``out`` may be ``x``."""
    th = x[a + 2]
    v = u[c]
    out[a] = x[a] + v * np.cos(th) * dt
    out[a + 1] = x[a + 1] + v * np.sin(th) * dt
    out[a + 2] = th + u[c + 1] * dt


@inline
def jacobian(x, a, u, c, dt, fv, gv):
    """Eq. 3.16: ``fv = (−v sinθ Δt, v cosθ Δt)``; ``gv = (cosθ, sinθ, 1)``, the entries of B."""
    th = x[a + 2]
    v = u[c]
    co = np.cos(th)
    si = np.sin(th)
    fv[0] = -v * si * dt
    fv[1] = v * co * dt
    gv[0] = co
    gv[1] = si
    gv[2] = 1.0


@register_model
class Unicycle(VehicleModel):
    """The thesis's Dubins vehicle: constant-speed unicycle with a turn-rate limit.

    State ``[x, y, θ]`` [m, m, rad], control ``[v, ω]`` [m/s, rad/s]; odometry
    noise ``σv`` (``sigma_speed``) and ``σω`` (``sigma_turn_rate``) on the controls.
    It flies on OMPL's ``DubinsStateSpace`` with turning radius ``v / ω_max``.
    """

    name = "unicycle"
    state_names = ("x", "y", "theta")
    control_names = ("v", "omega")
    position = (0, 1)
    heading = 2
    angles = (2,)
    state_entries = ((0, 2), (1, 2))
    control_entries = ((0, 0), (1, 0), (2, 1))
    noise_keys = ("sigma_speed", "sigma_turn_rate")
    step = staticmethod(step)
    jacobian = staticmethod(jacobian)

    @classmethod
    def ompl_space(cls, turning_radius: float, **limits: float):
        """OMPL's ``DubinsStateSpace(turning_radius)`` [m] (forward-only Dubins curves)."""
        from ompl import base as ob

        return ob.DubinsStateSpace(turning_radius)
