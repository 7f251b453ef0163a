"""Compass: each vehicle measures its own absolute heading, ``h = θ_i`` (wrapped).

The row reads one state entry, the observer's heading, so its gradient is the
single column ``∂h/∂θ_i = 1``.  It has no line of sight: it is always measured
and never gated.  It is an absolute reference for heading only (a magnetometer
or a sun sensor): it removes the team's common rotation, not its translation.
Units [rad]; scenario key ``[noise] sigma_compass`` when ``[sensors]
measurements`` lists ``"compass"`` (every vehicle of the team carries one).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from estimation.jit import inline
from estimation.sensors import VehicleSensor, register_sensor


@inline
def value(x, pa, ha, pb, hb, par, j):
    """``θ_i`` [rad], unwrapped."""
    return x[ha]


@inline
def gradient(x, pa, ha, pb, hb, par, j, g, t):
    """Column ``θ_i``: 1."""
    g[t, 0] = 1.0


@inline
def sight(x, pa, ha, pb, hb, par, j):
    """No line of sight: 0 (always within range, never gated)."""
    return 0.0 * x[ha]


@register_sensor
@dataclass(frozen=True)
class Compass(VehicleSensor):
    """Absolute heading of each of ``vehicles``, one wrapped row each; ``sigma`` [rad]."""

    sigma: float = 0.01
    name: ClassVar[str] = "compass"
    wrapped: ClassVar[bool] = True
    gated: ClassVar[bool] = False
    scenario_sigma: ClassVar[str] = "sigma_compass"
    default_sigma: ClassVar[float] = 0.01
    value: ClassVar = staticmethod(value)
    gradient: ClassVar = staticmethod(gradient)
    sight: ClassVar = staticmethod(sight)

    @classmethod
    def columns(cls, pa: int, ha: int, pb: int, hb: int) -> tuple[int, ...]:
        """``(θ_i,)``."""
        return (ha,)
