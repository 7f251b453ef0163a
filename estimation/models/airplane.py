"""The Dubins airplane: a unicycle in the horizontal plane with a bounded climb rate.

State ``[x, y, z, ψ]`` [m, m, m, rad] (east, north, up, heading from the x axis);
control ``[v, ω, ż]`` [m/s, rad/s, m/s]: the horizontal (ground-track) speed,
the turn rate and the climb rate.  Euler step, as the unicycle's (thesis eq.
3.11 with a vertical channel; positions use the prior heading)::

    x_k = x_{k−1} + v cosψ_{k−1} Δt
    y_k = y_{k−1} + v sinψ_{k−1} Δt
    z_k = z_{k−1} + ż Δt
    ψ_k = ψ_{k−1} + ω Δt

Limits: ``|ω| ≤ ω_max`` (``max_turn_rate``) and ``|ż| ≤ v sin γ_max``
(``max_pitch`` γ_max).  With ``v`` the horizontal speed a path at pitch γ climbs
at ``v tan γ``, so the ``sin`` bound is slightly stricter than the pitch limit
and every flown path keeps ``|γ| ≤ γ_max``.

Jacobians, with ``c = cosψ``, ``s = sinψ``::

    Φ − I has (0, 3) = −v s Δt and (1, 3) = v c Δt,
    B = [[c, 0, 0], [s, 0, 0], [0, 0, 1], [0, 1, 0]],   Γ = B Δt,

so ``(Φ − I)² = 0`` (column 3, the heading, is no entry's row).  Odometry noise
on all three controls: ``σv`` (``sigma_speed``), ``σω`` (``sigma_turn_rate``)
and ``σż`` (``sigma_climb_rate``).  The functions below are the only copy of
these formulas.
"""

from __future__ import annotations

import numpy as np

from estimation.jit import inline
from estimation.models import VehicleModel, register_model

#: Default pitch limit γ_max when a scenario does not set ``max_pitch`` [rad] (20°).
DEFAULT_MAX_PITCH = float(np.deg2rad(20.0))


@inline
def step(x, a, u, c, dt, out):
    """``out[a:a+4] = f(x[a:a+4], u[c:c+3])`` (module docstring); ``out`` may be ``x``."""
    psi = x[a + 3]
    v = u[c]
    out[a] = x[a] + v * np.cos(psi) * dt
    out[a + 1] = x[a + 1] + v * np.sin(psi) * dt
    out[a + 2] = x[a + 2] + u[c + 2] * dt
    out[a + 3] = psi + u[c + 1] * dt


@inline
def jacobian(x, a, u, c, dt, fv, gv):
    """``fv = (−v sinψ Δt, v cosψ Δt)``; ``gv = (cosψ, sinψ, 1, 1)``, the entries of B."""
    psi = x[a + 3]
    v = u[c]
    co = np.cos(psi)
    si = np.sin(psi)
    fv[0] = -v * si * dt
    fv[1] = v * co * dt
    gv[0] = co
    gv[1] = si
    gv[2] = 1.0
    gv[3] = 1.0


@register_model
class DubinsAirplane(VehicleModel):
    """The Dubins airplane: state ``[x, y, z, ψ]``, control ``[v, ω, ż]`` (module docstring).

    The state kept is position and heading only.  OMPL's ``VanaOwenStateSpace``,
    which it flies on, also carries a pitch angle; that pitch is a parameter of
    the curves between two states (the slope of the connecting path), not a state
    of ours: it is written as 0 when a state goes to OMPL and dropped when it
    comes back, and the filter never estimates it.
    """

    name = "dubins-airplane"
    state_names = ("x", "y", "z", "psi")
    control_names = ("v", "omega", "climb_rate")
    position = (0, 1, 2)
    heading = 3
    angles = (3,)
    state_entries = ((0, 3), (1, 3))
    control_entries = ((0, 0), (1, 0), (2, 2), (3, 1))
    noise_keys = ("sigma_speed", "sigma_turn_rate", "sigma_climb_rate")
    limit_keys = {"max_pitch": DEFAULT_MAX_PITCH}
    steering = ((1, "lateral"), (2, "vertical"))
    step = staticmethod(step)
    jacobian = staticmethod(jacobian)

    @classmethod
    def control_limits(
        cls,
        v: np.ndarray,
        max_speed: float,
        max_turn_rate: float,
        max_pitch: float = DEFAULT_MAX_PITCH,
    ) -> np.ndarray:
        """``(max_speed, max_turn_rate, v sin γ_max)`` per sample, shape ``v.shape + (3,)``.

        The climb limit ``|ż| ≤ v sin γ_max`` (module docstring), with ``v`` the
        horizontal speed [m/s] and ``max_pitch`` γ_max [rad].
        """
        v = np.asarray(v, dtype=float)
        planar = super().control_limits(v, max_speed, max_turn_rate)
        return np.concatenate([planar, (v * np.sin(max_pitch))[..., None]], axis=-1)

    @classmethod
    def ompl_space(cls, turning_radius: float, max_pitch: float = DEFAULT_MAX_PITCH):
        """OMPL's ``VanaOwenStateSpace(turning_radius, max_pitch)`` [m, rad]."""
        from ompl import base as ob

        return ob.VanaOwenStateSpace(float(turning_radius), float(max_pitch))

    @classmethod
    def ompl_write(cls, state, pose) -> None:
        """Write ``pose = (x, y, z, ψ)`` into a VanaOwen state (its pitch set to 0)."""
        state[0], state[1], state[2] = float(pose[0]), float(pose[1]), float(pose[2])
        state.setYaw(float(pose[3]))
        state.setPitch(0.0)

    @classmethod
    def ompl_read(cls, state) -> tuple[float, ...]:
        """``(x, y, z, ψ)`` of a VanaOwen state (its pitch dropped)."""
        return (state[0], state[1], state[2], state.getYaw())
