"""Constraints the refiner can see: search-only terms of its merit, annealed to zero.

The refiner's descent keeps every iterate feasible and rejects a step that
touches an obstacle or brings two vehicles too close, so on its own it sees those
constraints only as failed line searches: a bend that hugs an obstacle cannot
slide along it, and with a limited sensing range a plan whose vehicles never
come within range has no gradient towards doing so.  The terms here shape the
merit :math:`M` the descent steers by (:meth:`planner.refine.objective.Objective.merit`);
they never enter the exact cost a plan is rated and reported by, and every plan
is still checked sample by sample (:meth:`~planner.refine.objective.Objective.feasible`,
then :meth:`~planner.problem.trajectory.Trajectory.violations`).

**Clearance.**  With ``d_ik`` the signed distance [m] of vehicle i's sample k to
the nearest obstacle (positive outside; shapely's distance to the polygon, or
minus the distance to its boundary inside; the boundary distance is the least
point-to-edge distance, the inside test shapely's) and ``m`` the margin, a penalty that
is zero beyond the margin, quadratic inside it and continuous in value and slope::

    B_obs = κ Σ_i Σ_k Δt_s · [max(0, 1 − d_ik/m)² + β max(0, (δ − d_ik)/m)]     [m]

with ``κ`` [m/s] the weight and ``Δt_s`` the step of the samples summed
(:attr:`Shaping.stride`, 0.5 s by default; every sample of the clock in a
repair).  **Separation** is the same on ``d − d_min`` of every pair (``d_min`` the
scenario's ``min_separation``), with its own margin.
The second term, β = :data:`INSIDE_WEIGHT` and δ = :data:`INSIDE_OFFSET` = 1 m, is
zero on every sample more than δ outside: it is an exact penalty that pushes a
plan found inside an obstacle out (a
repair, :class:`planner.refine.optimize.Descent` ``repair``); both are finite
there (this is no interior barrier).

**Sensing range, smoothed.**  A row is measured while the line of sight is at
most ``R``; the rollout gates it hard.  The merit instead takes the expected
cost over a random range ``R' = R (1 + w ε)``, ε standard logistic, so that the
expected gate of a row at distance ``d`` is the logistic weight
``σ((R − d)/(w R))``, by the quadrature over ε at the sextiles
``ε_j ∈ {−ln 5, 0, ln 5}`` with equal weights::

    J_w(c) = (1/3) Σ_j J(c; R (1 + w ε_j))

Each term is the exact rollout with every finite range scaled (no other change
to the filter); the middle term is the true cost.  ``w`` is a fraction of each
row's range.  A scenario whose every range is longer than the workspace's
diagonal (the presets' 10⁹ m) has no range to smooth: its merit is unchanged.

**Annealing.**  A refinement (:class:`planner.refine.optimize.MultiScale`)
scales ``κ`` and ``w`` by :attr:`Shaping.anneal` ``[stage]`` at its stages (the
knot spacings, coarse to fine) and switches them off after the listed stages:
the last stages and every later cycle descend on the true cost alone, so the
smoothing only shapes the search.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import shapely

from estimation.rollout import FilterConfig
from estimation.sensors import SensorSuite
from planner.problem.derived import derive
from planner.problem.scenario import Scenario

#: Default spacing of the samples the clearance and separation penalties are summed
#: over [s] (a repair sums every sample, as the checks: at 0.5 s it settled with
#: samples between the summed ones inside an obstacle).
STRIDE_S = 0.5
#: Weight β of the exact penalty inside an obstacle (or closer than ``min_separation``),
#: relative to the margin term: the quadratic term alone has a slope of only 2κ/m at
#: the boundary, where a repair settled a few samples inside (measured: straight lines
#: through obstacles.toml's blocks stalled 3 samples in).
INSIDE_WEIGHT = 100.0
#: Distance outside the boundary [m] from which the exact penalty starts (a sample on
#: the boundary touches the obstacle: the exact penalty's minimum must lie outside it).
INSIDE_OFFSET = 1.0
#: The logistic's sextiles (equal-weight quadrature nodes of ``J_w``).
RANGE_NODES = (-math.log(5.0), 0.0, math.log(5.0))


def _check(name: str, value: object, positive: bool = False) -> float:
    """``value`` as a finite float ≥ 0 (> 0 with ``positive``), else ValueError."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating):
        raise ValueError(f"expected {name} as a number ≥ 0, got {value!r}")
    v = float(value)
    if not np.isfinite(v) or v < 0 or (positive and v == 0):
        raise ValueError(f"expected {name} as a {'positive ' if positive else ''}number, got {v!r}")
    return v


@dataclass(frozen=True)
class Shaping:
    """Weights of the search-only terms (module docstring); all zero: the plain merit.

    Attributes
    ----------
    clearance : float
        Margin ``m`` of the obstacle penalty [m] (0: off).
    separation : float
        Margin of the separation penalty beyond ``min_separation`` [m] (0: off).
    weight : float
        ``κ`` [m/s]: penalty per second of a sample at the obstacle's boundary.
    range_width : float
        Logistic width ``w`` of every finite sensing range, a fraction of it (0: off).
    anneal : tuple of float
        Factor on ``weight`` and ``range_width`` at each stage of a refinement; later
        stages have none (the true merit).
    stride : float
        Spacing of the samples the penalties sum [s] (at most one step apart: every
        sample); the refiner sums every sample while it repairs a broken plan.
    """

    clearance: float = 0.0
    separation: float = 0.0
    weight: float = 1.0
    range_width: float = 0.0
    anneal: tuple[float, ...] = (1.0, 0.5)
    stride: float = STRIDE_S

    def __post_init__(self) -> None:
        for name in ("clearance", "separation", "weight", "range_width", "stride"):
            object.__setattr__(self, name, _check(name, getattr(self, name)))
        a = self.anneal
        if isinstance(a, str) or not hasattr(a, "__len__"):
            raise ValueError(f"expected anneal as a list of numbers ≥ 0, got {a!r}")
        object.__setattr__(self, "anneal", tuple(_check("anneal", f) for f in a))

    @property
    def active(self) -> bool:
        """Any term on."""
        on = self.weight > 0 and (self.clearance > 0 or self.separation > 0)
        return on or self.range_width > 0

    def at_stage(self, stage: int) -> Shaping:
        """The shaping of refinement stage ``stage`` (0-based): scaled, or off past the list."""
        f = self.anneal[stage] if 0 <= stage < len(self.anneal) else 0.0
        return dataclasses.replace(self, weight=self.weight * f, range_width=self.range_width * f)


def scaled_suite(suite: SensorSuite, factor: float) -> SensorSuite:
    """``suite`` with every finite ``max_range`` (the suite's and each component's) × ``factor``."""

    def scale(r):
        if isinstance(r, tuple):
            return tuple(scale(x) for x in r)
        return float(r) * factor if np.isfinite(r) else r

    comps = tuple(
        dataclasses.replace(c, max_range=scale(c.max_range)) if hasattr(c, "max_range") else c
        for c in suite.components
    )
    return dataclasses.replace(suite, components=comps, max_range=scale(suite.max_range))


class Shaper:
    """The search-only terms of one :class:`Shaping` on one scenario, for batches of motion.

    Parameters
    ----------
    scenario : Scenario
    shaping : Shaping
    """

    def __init__(self, scenario: Scenario, shaping: Shaping) -> None:
        self.shaping = shaping
        d = derive(scenario)
        self.dt = float(scenario.dt)
        self.stride = max(1, int(round(shaping.stride / self.dt)))
        self.min_separation = float(scenario.min_separation)
        self._polygons = [shapely.Polygon(q) for q in scenario.obstacles]
        for p in self._polygons:
            shapely.prepare(p)
        # each obstacle's closed ring of vertices, (E + 1, 2)
        self._rings = [np.asarray(p.exterior.coords, dtype=float)[:, :2] for p in self._polygons]
        self._boxes = [np.asarray(p.bounds) for p in self._polygons]
        # a range no two points of the workspace are apart (the presets' 1e9 m) is no limit
        (x0, x1), (y0, y1) = scenario.workspace
        z0, z1 = scenario.altitude_range if not scenario.is_planar else (0.0, 0.0)
        span = math.hypot(x1 - x0, y1 - y0, z1 - z0)
        reach = d.config.sensors.row_max_range()
        finite = bool((reach < span).any())
        w = shaping.range_width
        #: Filter configurations of the range quadrature (none: the exact rollout alone).
        self.range_configs: tuple[FilterConfig, ...] = ()
        if w > 0 and finite:
            self.range_configs = tuple(
                dataclasses.replace(d.config, sensors=scaled_suite(d.config.sensors, 1 + w * e))
                for e in RANGE_NODES
                if e != 0.0
            )
        on = shaping.weight > 0
        self.obstacles = on and shaping.clearance > 0 and bool(self._polygons)
        self.pairs = on and shaping.separation > 0 and scenario.n_vehicles > 1

    @property
    def active(self) -> bool:
        """Any term changes the merit of this scenario."""
        return self.obstacles or self.pairs or bool(self.range_configs)

    def penalty(self, positions: np.ndarray, steps: np.ndarray) -> np.ndarray:
        """Clearance plus separation penalty of each plan, (b,) [m].

        ``positions`` (b, K+1, N, 2+) [m]; ``steps`` (b,) the last step of each plan
        (samples after it are not summed).
        """
        b = positions.shape[0]
        out = np.zeros(b)
        if not (self.obstacles or self.pairs):
            return out
        s = self.shaping
        p = positions[:, :: self.stride, :, :2]  # (b, S, N, 2)
        k = np.arange(p.shape[1]) * self.stride
        live = (k[None, :] <= np.asarray(steps)[:, None]).astype(float)  # (b, S)
        weight = s.weight * self.stride * self.dt
        if self.obstacles:
            d = self.signed_distance(p)  # (b, S, N)
            bi, si, _ = np.nonzero(d < s.clearance)  # the samples the penalty sees
            terms = _hinge(d[bi, si, _], s.clearance) * live[bi, si]
            out += weight * np.bincount(bi, weights=terms, minlength=b)
        if self.pairs:
            n = p.shape[2]
            gaps = [
                np.hypot(*(p[:, :, j] - p[:, :, i]).transpose(2, 0, 1)) - self.min_separation
                for i in range(n)
                for j in range(i + 1, n)
            ]
            g = np.stack(gaps, axis=-1)  # (b, S, P)
            out += weight * (live[..., None] * _hinge(g, s.separation)).sum(axis=(1, 2))
        return out

    def signed_distance(self, xy: np.ndarray) -> np.ndarray:
        """Signed distance to the nearest obstacle, (..., 2) → (...) [m] (inside: negative).

        Only points within the margin of an obstacle's bounding box are measured;
        the rest are reported at the margin (where the penalty is zero).
        """
        m = self.shaping.clearance
        flat = xy.reshape(-1, 2)
        out = np.full(len(flat), m)
        for poly, ring, (x0, y0, x1, y1) in zip(
            self._polygons, self._rings, self._boxes, strict=True
        ):
            near = (
                (flat[:, 0] > x0 - m) & (flat[:, 0] < x1 + m)
                & (flat[:, 1] > y0 - m) & (flat[:, 1] < y1 + m)
            )  # fmt: skip
            idx = np.flatnonzero(near)
            if not len(idx):
                continue
            d = _ring_distance(flat[idx], ring)
            inside = shapely.intersects_xy(poly, flat[idx, 0], flat[idx, 1])
            out[idx] = np.minimum(out[idx], np.where(inside, -d, d))
        return out.reshape(xy.shape[:-1])


def _ring_distance(xy: np.ndarray, ring: np.ndarray) -> np.ndarray:
    """Distance of points ``(M, 2)`` to a polygon's boundary, a closed ring ``(E + 1, 2)`` [m].

    The least point-to-segment distance over the edges ``a → b``:
    ``‖p − a − t (b − a)‖``, ``t = clip((p − a)·(b − a) / ‖b − a‖², 0, 1)``.
    """
    a, ab = ring[:-1], np.diff(ring, axis=0)  # (E, 2)
    ap = xy[:, None, :] - a[None]  # (M, E, 2)
    t = np.clip((ap * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-300), 0.0, 1.0)
    gap = ap - t[..., None] * ab
    return np.sqrt((gap * gap).sum(-1)).min(axis=1)


def _hinge(d: np.ndarray, margin: float) -> np.ndarray:
    """``max(0, 1 − d/m)² + β max(0, (δ − d)/m)``: zero beyond the margin ``m``, C¹ at it.

    The second term (β = :data:`INSIDE_WEIGHT`, δ = :data:`INSIDE_OFFSET`) is an exact (L1)
    penalty, steep enough to push a repair out; it is zero on every sample more than δ
    outside, and its minimum lies δ outside (at the boundary a sample still touches).
    """
    u = d / margin
    exact = INSIDE_WEIGHT * np.maximum(0.0, (INSIDE_OFFSET - d) / margin)
    return np.square(np.maximum(0.0, 1.0 - u)) + exact


__all__ = ["RANGE_NODES", "STRIDE_S", "Shaper", "Shaping", "scaled_suite"]
