"""Range: between two vehicles (thesis eq. 3.12 row 1) and from a vehicle to a beacon.

``ρ = ‖t − p_i‖ = sqrt(Δx² + Δy²)`` with the line of sight ``Δ = t − p_i`` from
the observer's position ``p_i`` to the target ``t``: another vehicle's position
``p_j`` (:class:`Range`) or a beacon's known point ``b`` (:class:`BeaconRange`).
Gradient (thesis eq. 3.20 row 1): ``∂ρ/∂t = Δ/ρ`` and ``∂ρ/∂p_i = −Δ/ρ``; the
heading does not enter.  Units [m].
"""

from __future__ import annotations

import numbers
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numba.extending import register_jitable

from estimation.sensors import (
    PairSensor,
    Sensor,
    _check_sigma,
    _check_vehicles,
    _positive_range,
    register_sensor,
)


@register_jitable(inline="always")
def range_value(dx, dy, theta=0.0):
    """``ρ = sqrt(Δx² + Δy²)`` [m]; ``theta`` unused (kept for the old row signature)."""
    return np.sqrt(dx * dx + dy * dy)


@register_jitable(inline="always")
def range_gradient(dx, dy):
    """``∂ρ/∂(Δx, Δy, θ_i) = (Δx/ρ, Δy/ρ, 0)``, thesis eq. 3.20 row 1."""
    rho = np.sqrt(dx * dx + dy * dy)
    return dx / rho, dy / rho, 0.0


# ---- between vehicles: Δ = p_j − p_i
@register_jitable(inline="always")
def pair_value(x, pa, ha, pb, hb, par, j):
    """``ρ_ij = ‖p_j − p_i‖`` [m]."""
    return range_value(x[pb] - x[pa], x[pb + 1] - x[pa + 1])


@register_jitable(inline="always")
def pair_gradient(x, pa, ha, pb, hb, par, j, g, t):
    """Columns ``(x_i, y_i, x_j, y_j)``: ``(−Δx/ρ, −Δy/ρ, Δx/ρ, Δy/ρ)``."""
    gx, gy, _ = range_gradient(x[pb] - x[pa], x[pb + 1] - x[pa + 1])
    g[t, 0] = -gx
    g[t, 1] = -gy
    g[t, 2] = gx
    g[t, 3] = gy


# ---- to a beacon: Δ = b − p_i
@register_jitable(inline="always")
def beacon_value(x, pa, ha, pb, hb, par, j):
    """``ρ_ib = ‖b − p_i‖`` with ``b = par[j]`` [m]."""
    return range_value(par[j, 0] - x[pa], par[j, 1] - x[pa + 1])


@register_jitable(inline="always")
def beacon_gradient(x, pa, ha, pb, hb, par, j, g, t):
    """Columns ``(x_i, y_i)``: ``−(b − p_i)/ρ_ib``."""
    gx, gy, _ = range_gradient(par[j, 0] - x[pa], par[j, 1] - x[pa + 1])
    g[t, 0] = -gx
    g[t, 1] = -gy


@register_sensor
@dataclass(frozen=True)
class Range(PairSensor):
    """Inter-vehicle range ``ρ_ij = ‖p_j − p_i‖`` of each pair (eq. 3.12 row 1), one row per pair.

    ``sigma`` [m]; scenario key ``[noise] sigma_range``.
    """

    sigma: float = 1.0
    name: ClassVar[str] = "range"
    wrapped: ClassVar[bool] = False
    scenario_sigma: ClassVar[str] = "sigma_range"
    default_sigma: ClassVar[float] = 1.0
    value: ClassVar = staticmethod(pair_value)
    gradient: ClassVar = staticmethod(pair_gradient)
    sight: ClassVar = staticmethod(pair_value)

    @classmethod
    def columns(cls, pa: int, ha: int, pb: int, hb: int) -> tuple[int, ...]:
        """``(x_i, y_i, x_j, y_j)``."""
        return (pa, pa + 1, pb, pb + 1)


@register_sensor
@dataclass(frozen=True)
class BeaconRange(Sensor):
    """Range from each of ``vehicles`` to a beacon at a known point, one row per vehicle.

    ``ρ_ib = ‖b − p_i‖``: the range formula with a fixed target, so
    ``∂ρ_ib/∂p_i = −(b − p_i)/ρ_ib`` and nothing else.  Unlike the inter-vehicle
    range it is not invariant under translations of the team: it is the absolute
    reference.  A scenario declares beacons in ``[[beacons]]`` tables.

    Attributes
    ----------
    sigma : float
        Range noise standard deviation [m].
    position : (float, float)
        Beacon position ``b = (x, y)`` [m].
    vehicles : tuple of int
        Vehicles that range to the beacon (0-based), each once.
    max_range : float
        A vehicle hears the beacon only while within this distance [m]; default no limit.
    """

    sigma: float
    position: tuple[float, float]
    vehicles: tuple[int, ...] = (0, 1)
    max_range: float = np.inf

    name: ClassVar[str] = "beacon range"
    wrapped: ClassVar[bool] = False
    value: ClassVar = staticmethod(beacon_value)
    gradient: ClassVar = staticmethod(beacon_gradient)
    sight: ClassVar = staticmethod(beacon_value)

    def __post_init__(self) -> None:
        _check_sigma(self.name, self.sigma)
        p = self.position
        if (
            not isinstance(p, Sequence)
            or len(p) != 2
            or not all(isinstance(c, numbers.Real) and not isinstance(c, bool) for c in p)
            or not np.isfinite(p).all()
        ):
            raise ValueError(
                f"{self.name}: expected position as two finite numbers (x, y) [m], got {p!r}"
            )
        object.__setattr__(self, "position", (float(p[0]), float(p[1])))
        object.__setattr__(self, "vehicles", _check_vehicles(self.name, self.vehicles))
        object.__setattr__(self, "max_range", _positive_range(self.name, self.max_range))

    def row_vehicles(self) -> tuple[tuple[int, int], ...]:
        """``(i, −1)`` for each vehicle ``i``: the target is the beacon, not a vehicle."""
        return tuple((i, -1) for i in self.vehicles)

    def row_max_range(self) -> np.ndarray:
        """The beacon's ``max_range`` on every row, shape (rows,) [m]."""
        return np.full(self.rows, self.max_range)

    def params(self) -> np.ndarray:
        """The beacon position on every row, shape (rows, 2) [m]."""
        return np.tile(self.position, (self.rows, 1))

    @classmethod
    def columns(cls, pa: int, ha: int, pb: int, hb: int) -> tuple[int, ...]:
        """``(x_i, y_i)``."""
        return (pa, pa + 1)
