"""A coopnav plug-in sensor kind: each vehicle's signed distance to a shoreline.

A vehicle that follows a coast sees it (radar, a laser altimeter over the water
edge): it measures its distance to the line ``y = 0``, ``h = y_i`` [m], an
absolute reference across the shore and none along it.  Gradient: the single
column ``∂h/∂y_i = 1``.  No line of sight: always measured, never gated.  A
scenario lists it as ``[sensors] measurements = ["range", "shoreline"]``; its
sigma is ``default_sigma`` (5 m).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from numba.extending import register_jitable

from estimation.sensors import VehicleSensor


@register_jitable(inline="always")
def value(x, pa, ha, pb, hb, par, j):
    """``y_i`` [m]."""
    return x[pa + 1]


@register_jitable(inline="always")
def gradient(x, pa, ha, pb, hb, par, j, g, t):
    """Column ``y_i``: 1."""
    g[t, 0] = 1.0


@register_jitable(inline="always")
def sight(x, pa, ha, pb, hb, par, j):
    """No line of sight: 0."""
    return 0.0 * x[pa]


@dataclass(frozen=True)
class Shoreline(VehicleSensor):
    """Distance of each of ``vehicles`` to the line y = 0; ``sigma`` [m]."""

    sigma: float = 5.0
    name: ClassVar[str] = "shoreline"
    wrapped: ClassVar[bool] = False
    gated: ClassVar[bool] = False
    scenario_sigma: ClassVar[str] = "sigma_shoreline"
    default_sigma: ClassVar[float] = 5.0
    value: ClassVar = staticmethod(value)
    gradient: ClassVar = staticmethod(gradient)
    sight: ClassVar = staticmethod(sight)

    @classmethod
    def columns(cls, pa, ha, pb, hb):
        """``(y_i,)``."""
        return (pa + 1,)
