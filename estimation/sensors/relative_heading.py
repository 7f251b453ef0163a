"""Relative heading of each linked pair, ``h = θ_j − θ_i`` (wrapped).

The row reads both vehicles' headings, the columns today's five fixed
``(x_i, y_i, θ_i, x_j, y_j)`` could not hold: ``∂h/∂θ_i = −1``, ``∂h/∂θ_j = 1``.
It is measured while the pair is within the link's ``max_range`` (its line of
sight is the pair's distance), and never gated (the gradient is defined at any
distance).  Units [rad]; scenario key ``[noise] sigma_relative_heading`` when
``[sensors] measurements`` lists ``"relative_heading"``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from estimation.jit import inline
from estimation.sensors import PairSensor, register_sensor
from estimation.sensors.ranging import pair_value


@inline
def value(x, pa, ha, pb, hb, par, j):
    """``θ_j − θ_i`` [rad], unwrapped."""
    return x[hb] - x[ha]


@inline
def gradient(x, pa, ha, pb, hb, par, j, g, t):
    """Columns ``(θ_i, θ_j)``: ``(−1, 1)``."""
    g[t, 0] = -1.0
    g[t, 1] = 1.0


@register_sensor
@dataclass(frozen=True)
class RelativeHeading(PairSensor):
    """Relative heading ``θ_j − θ_i`` of each pair, one wrapped row per pair; ``sigma`` [rad]."""

    sigma: float = 0.01
    name: ClassVar[str] = "relative_heading"
    wrapped: ClassVar[bool] = True
    gated: ClassVar[bool] = False
    scenario_sigma: ClassVar[str] = "sigma_relative_heading"
    default_sigma: ClassVar[float] = 0.01
    value: ClassVar = staticmethod(value)
    gradient: ClassVar = staticmethod(gradient)
    sight: ClassVar = staticmethod(pair_value)

    @classmethod
    def columns(cls, pa: int, ha: int, pb: int, hb: int) -> tuple[int, ...]:
        """``(θ_i, θ_j)``."""
        return (ha, hb)
