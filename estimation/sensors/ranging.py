"""Range: between two vehicles (thesis eq. 3.12 row 1) and from a vehicle to a beacon, in 3-D.

``ρ = ‖t − p_i‖ = sqrt(Δx² + Δy² + Δz²)`` with the line of sight ``Δ = t − p_i``
from the observer's position ``p_i`` to the target ``t``: another vehicle's
position ``p_j`` (:class:`Range`) or a beacon's known point ``b = (x, y, z)``
(:class:`BeaconRange`).  A vehicle's altitude is its state entry when its model
has one (the airplane's ``z``) and otherwise its known, fixed altitude
(:meth:`estimation.models.Team.known_altitude`, default 0), so between two
ground vehicles at one altitude and a beacon on the ground this is the planar
range of the thesis, bit for bit (``Δz = 0``).  Gradient (thesis eq. 3.20 row 1):
``∂ρ/∂t = Δ/ρ`` and ``∂ρ/∂p_i = −Δ/ρ`` over the position entries in the state
(``Δz`` enters only through a state altitude); the heading does not enter.
Units [m].
"""

from __future__ import annotations

import numbers
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from estimation.jit import inline
from estimation.sensors import (
    OBSERVER_ALTITUDE,
    TARGET_ALTITUDE,
    PairSensor,
    Sensor,
    _check_sigma,
    _check_vehicles,
    _positive_range,
    altitude,
    register_sensor,
)

_A, _T = OBSERVER_ALTITUDE, TARGET_ALTITUDE


@inline
def range_value(dx, dy, dz=0.0):
    """``ρ = sqrt(Δx² + Δy² + Δz²)`` [m]."""
    return np.sqrt(dx * dx + dy * dy + dz * dz)


@inline
def range_gradient(dx, dy, dz=0.0):
    """``∂ρ/∂(Δx, Δy, Δz) = (Δx/ρ, Δy/ρ, Δz/ρ)``, thesis eq. 3.20 row 1 in 3-D."""
    rho = np.sqrt(dx * dx + dy * dy + dz * dz)
    return dx / rho, dy / rho, dz / rho


# ---- between vehicles: Δ = p_j − p_i
@inline
def _pair_delta_z(x, pa, pb, par, j):
    return altitude(x, pb, par, j, _T) - altitude(x, pa, par, j, _A)


@inline
def pair_value(x, pa, ha, pb, hb, par, j):
    """``ρ_ij = ‖p_j − p_i‖`` [m]."""
    return range_value(x[pb] - x[pa], x[pb + 1] - x[pa + 1], _pair_delta_z(x, pa, pb, par, j))


@inline
def pair_gradient(x, pa, ha, pb, hb, par, j, g, t):
    """Columns ``(x_i, y_i, x_j, y_j[, z_i][, z_j])``: ``(−Δ/ρ, Δ/ρ)``, z where in the state."""
    gx, gy, gz = range_gradient(
        x[pb] - x[pa], x[pb + 1] - x[pa + 1], _pair_delta_z(x, pa, pb, par, j)
    )
    g[t, 0] = -gx
    g[t, 1] = -gy
    g[t, 2] = gx
    g[t, 3] = gy
    q = 4
    if np.isnan(par[j, _A]):
        g[t, q] = -gz
        q += 1
    if np.isnan(par[j, _T]):
        g[t, q] = gz


# ---- to a beacon: Δ = b − p_i
@inline
def beacon_value(x, pa, ha, pb, hb, par, j):
    """``ρ_ib = ‖b − p_i‖`` with ``b = par[j, :3]`` [m]."""
    return range_value(
        par[j, 0] - x[pa], par[j, 1] - x[pa + 1], par[j, 2] - altitude(x, pa, par, j, _A)
    )


@inline
def beacon_gradient(x, pa, ha, pb, hb, par, j, g, t):
    """Columns ``(x_i, y_i[, z_i])``: ``−(b − p_i)/ρ_ib``."""
    gx, gy, gz = range_gradient(
        par[j, 0] - x[pa], par[j, 1] - x[pa + 1], par[j, 2] - altitude(x, pa, par, j, _A)
    )
    g[t, 0] = -gx
    g[t, 1] = -gy
    if np.isnan(par[j, _A]):
        g[t, 2] = -gz


def with_altitudes(sensor: Sensor, team) -> tuple[tuple[int, ...], ...]:
    """Each row's :meth:`~Sensor.columns`, then the observer's and the target's state z.

    A vehicle's z column (``p + 2``) is added where its altitude is a state entry,
    in the order the range gradients fill them.
    """
    out = []
    for r, (i, j) in zip(sensor.row_index(team), sensor.row_vehicles(), strict=True):
        cols = list(sensor.columns(*map(int, r)))
        if team.has_altitude(i):
            cols.append(int(r[0]) + 2)
        if j >= 0 and team.has_altitude(j):
            cols.append(int(r[2]) + 2)
        out.append(tuple(cols))
    return tuple(out)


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
        """``(x_i, y_i, x_j, y_j)``; :meth:`row_columns` adds the state altitudes."""
        return (pa, pa + 1, pb, pb + 1)

    def row_columns(self, team) -> tuple[tuple[int, ...], ...]:
        """:meth:`columns` then ``z_i``, ``z_j`` where they are state entries."""
        return with_altitudes(self, team)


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
    position : (float, float) or (float, float, float)
        Beacon position ``b = (x, y)`` or ``(x, y, z)`` [m] (z default 0).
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
            or len(p) not in (2, 3)
            or not all(isinstance(c, numbers.Real) and not isinstance(c, bool) for c in p)
            or not np.isfinite(p).all()
        ):
            raise ValueError(
                f"{self.name}: expected position as two or three finite numbers "
                f"(x, y[, z]) [m], got {p!r}"
            )
        object.__setattr__(self, "position", tuple(float(c) for c in p))
        object.__setattr__(self, "vehicles", _check_vehicles(self.name, self.vehicles))
        object.__setattr__(self, "max_range", _positive_range(self.name, self.max_range))

    def row_vehicles(self) -> tuple[tuple[int, int], ...]:
        """``(i, −1)`` for each vehicle ``i``: the target is the beacon, not a vehicle."""
        return tuple((i, -1) for i in self.vehicles)

    def row_max_range(self) -> np.ndarray:
        """The beacon's ``max_range`` on every row, shape (rows,) [m]."""
        return np.full(self.rows, self.max_range)

    def params(self) -> np.ndarray:
        """The beacon position ``(x, y, z)`` on every row, shape (rows, 3) [m]."""
        b = self.position if len(self.position) == 3 else (*self.position, 0.0)
        return np.tile(b, (self.rows, 1))

    @classmethod
    def columns(cls, pa: int, ha: int, pb: int, hb: int) -> tuple[int, ...]:
        """``(x_i, y_i)``; :meth:`row_columns` adds ``z_i`` where it is a state entry."""
        return (pa, pa + 1)

    def row_columns(self, team) -> tuple[tuple[int, ...], ...]:
        """:meth:`columns` then ``z_i`` where it is a state entry."""
        return with_altitudes(self, team)
