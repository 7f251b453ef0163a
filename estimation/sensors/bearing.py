"""Relative bearing of each pair, both ways (thesis eq. 3.12 rows 2–3), wrapped.

``β_ij = atan2(y_j − y_i, x_j − x_i) − θ_i`` (j seen from i).  Gradient, with
``Δ = p_j − p_i`` and ``r² = Δx² + Δy²`` (eq. 3.20 rows 2–3)::

    ∂β/∂(x_i, y_i, θ_i, x_j, y_j) = (Δy/r², −Δx/r², −1, −Δy/r², Δx/r²)

Both bearings of a pair see the same line of sight, so their position
derivatives are equal up to the swap.  (The thesis prints the second bearing row
with the opposite sign on its position terms; differentiating
``atan2(y1 − y2, x1 − x2)`` gives the form here, and the finite-difference test
pins it.)  Units [rad].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from estimation.jit import inline
from estimation.sensors import PairSensor, register_sensor
from estimation.sensors.ranging import pair_value


@inline
def bearing_value(dx, dy, theta):
    """``β = atan2(Δy, Δx) − θ_i`` [rad], unwrapped."""
    return np.arctan2(dy, dx) - theta


@inline
def bearing_gradient(dx, dy):
    """``∂β/∂(Δx, Δy, θ_i) = (−Δy/r², Δx/r², −1)``."""
    r2 = dx * dx + dy * dy
    return -dy / r2, dx / r2, -1.0


@inline
def value(x, pa, ha, pb, hb, par, j):
    """``β_ij`` of the row's observer i and target j [rad], unwrapped."""
    return bearing_value(x[pb] - x[pa], x[pb + 1] - x[pa + 1], x[ha])


@inline
def gradient(x, pa, ha, pb, hb, par, j, g, t):
    """Columns ``(x_i, y_i, θ_i, x_j, y_j)``."""
    gx, gy, gt = bearing_gradient(x[pb] - x[pa], x[pb + 1] - x[pa + 1])
    g[t, 0] = -gx
    g[t, 1] = -gy
    g[t, 2] = gt
    g[t, 3] = gx
    g[t, 4] = gy


@register_sensor
@dataclass(frozen=True)
class Bearing(PairSensor):
    """Relative bearings of each pair: two rows per pair (``β_ij`` then ``β_ji``), wrapped.

    ``sigma`` [rad]; scenario key ``[noise] sigma_bearing``.
    """

    sigma: float = 0.01
    name: ClassVar[str] = "bearing"
    wrapped: ClassVar[bool] = True
    scenario_sigma: ClassVar[str] = "sigma_bearing"
    default_sigma: ClassVar[float] = 0.01
    value: ClassVar = staticmethod(value)
    gradient: ClassVar = staticmethod(gradient)
    sight: ClassVar = staticmethod(pair_value)

    def row_vehicles(self) -> tuple[tuple[int, int], ...]:
        """``(i, j)`` then ``(j, i)`` for each pair: each vehicle sees the other."""
        return tuple(r for i, j in self.pairs for r in ((i, j), (j, i)))

    def _pair_of_row(self) -> tuple[int, ...]:
        return tuple(p for p in range(len(self.pairs)) for _ in (0, 1))

    @classmethod
    def columns(cls, pa: int, ha: int, pb: int, hb: int) -> tuple[int, ...]:
        """``(x_i, y_i, θ_i, x_j, y_j)``."""
        return (pa, pa + 1, ha, pb, pb + 1)
