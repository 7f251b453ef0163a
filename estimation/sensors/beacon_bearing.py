"""Bearing from a vehicle to a beacon at a known point, in the vehicle's frame, wrapped.

``β_ib = atan2(b_y − y_i, b_x − x_i) − θ_i``: the relative bearing of
:mod:`estimation.sensors.bearing` with a fixed target ``b``.  With
``Δ = b − p_i`` and ``r² = Δx² + Δy²`` its gradient is::

    ∂β_ib/∂(x_i, y_i, θ_i) = (Δy/r², −Δx/r², −1)

Unlike the bearing between vehicles it reads an absolute direction: the beacon
fixes the vehicle's heading as well as its position (with a range, both).
Units [rad].  A camera that sees a landmark (the UTIAS MRCLAM robots,
:mod:`estimation.datasets.mrclam`) measures this row and the beacon range.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from estimation.jit import inline
from estimation.sensors import register_sensor
from estimation.sensors.bearing import bearing_gradient, bearing_value
from estimation.sensors.ranging import BeaconRange, beacon_value


@inline
def value(x, pa, ha, pb, hb, par, j):
    """``β_ib`` with ``b = par[j]`` [rad], unwrapped."""
    return bearing_value(par[j, 0] - x[pa], par[j, 1] - x[pa + 1], x[ha])


@inline
def gradient(x, pa, ha, pb, hb, par, j, g, t):
    """Columns ``(x_i, y_i, θ_i)``: ``(Δy/r², −Δx/r², −1)``."""
    gx, gy, gt = bearing_gradient(par[j, 0] - x[pa], par[j, 1] - x[pa + 1])
    g[t, 0] = -gx
    g[t, 1] = -gy
    g[t, 2] = gt


@register_sensor
@dataclass(frozen=True)
class BeaconBearing(BeaconRange):
    """Bearing from each of ``vehicles`` to a beacon at ``position``, one row per vehicle.

    The attributes and checks of :class:`~estimation.sensors.ranging.BeaconRange`
    (``sigma`` here in [rad]); gated like it (the bearing is undefined on the beacon).
    """

    name: ClassVar[str] = "beacon bearing"
    wrapped: ClassVar[bool] = True
    value: ClassVar = staticmethod(value)
    gradient: ClassVar = staticmethod(gradient)
    sight: ClassVar = staticmethod(beacon_value)

    @classmethod
    def columns(cls, pa: int, ha: int, pb: int, hb: int) -> tuple[int, ...]:
        """``(x_i, y_i, θ_i)``."""
        return (pa, pa + 1, ha)
