"""Barometric altimeter: each carrier's altitude plus noise, its absolute vertical reference.

``h_i = z_i`` (the vehicle's state altitude, e.g. the airplane's ``z``) [m], so
``∂h/∂z_i = 1`` and nothing else; no line of sight (always measured, never
gated).  A barometric altimeter is what an aircraft without GPS has to fix its
height: it makes the vertical translation of the team observable.  Only a
vehicle whose altitude is a state entry can carry one (a ground vehicle's
altitude is known, not estimated).  ``sigma`` [m]; scenario key
``[noise] sigma_altimeter``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from estimation.jit import inline
from estimation.sensors import VehicleSensor, register_sensor


@inline
def value(x, pa, ha, pb, hb, par, j):
    """``z_i`` [m]."""
    return x[pa + 2]


@inline
def gradient(x, pa, ha, pb, hb, par, j, g, t):
    """Column ``(z_i,)``: 1."""
    g[t, 0] = 1.0


@inline
def sight(x, pa, ha, pb, hb, par, j):
    """No line of sight: 0 (always measured)."""
    return 0.0 * x[pa]


@register_sensor
@dataclass(frozen=True)
class Altimeter(VehicleSensor):
    """Altitude ``z_i`` of each carrier, one row per vehicle; ``sigma`` [m]."""

    sigma: float = 1.0
    name: ClassVar[str] = "altimeter"
    wrapped: ClassVar[bool] = False
    gated: ClassVar[bool] = False
    scenario_sigma: ClassVar[str] = "sigma_altimeter"
    default_sigma: ClassVar[float] = 1.0
    value: ClassVar = staticmethod(value)
    gradient: ClassVar = staticmethod(gradient)
    sight: ClassVar = staticmethod(sight)

    @classmethod
    def columns(cls, pa: int, ha: int, pb: int, hb: int) -> tuple[int, ...]:
        """``(z_i,)``: the entry after the observer's ``(x, y)``."""
        return (pa + 2,)

    def _check_carriers(self, team) -> None:
        """A ``ValueError`` for a carrier whose model has no altitude in its state."""
        for i in self.vehicles:
            if i < team.size and not team.has_altitude(i):
                raise ValueError(
                    f"altimeter on vehicle {i + 1}: its model ({team.models[i].name}) has no "
                    "altitude in its state"
                )

    def row_params(self, team):
        """:meth:`Sensor.row_params`, for carriers with a state altitude only."""
        self._check_carriers(team)
        return super().row_params(team)

    def row_columns(self, team) -> tuple[tuple[int, ...], ...]:
        """``(z_i,)`` per row, for carriers with a state altitude only."""
        self._check_carriers(team)
        return super().row_columns(team)
