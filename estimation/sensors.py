"""Sensors as components: inter-vehicle range and relative bearing, stacked into a suite.

A measurement *row* relates an observer vehicle ``i`` and a target vehicle ``j``
through the line of sight ``Δ = p_j − p_i``.  Its formula is written once, as a
function of ``(Δx, Δy, θ_i)`` built from ``np.sqrt`` / ``np.arctan2`` only, so
the same source serves three callers:

* numpy arrays, batched over leading axes (the EKF, the rollout, the Gramian);
* the dual numbers of :mod:`estimation.observability.dual` (exact Lie
  derivatives), which implement those ufuncs;
* the numba Monte Carlo kernel, which compiles the very same functions and
  dispatches on the integer row table of :attr:`SensorSuite.row_table`.

A component (:class:`Range`, :class:`Bearing`) measures a list of vehicle pairs
and says how many rows it adds, its model ``h(x)``, its Jacobian, its noise
variances and whether its residual rows are angles (wrapped).  A
:class:`SensorSuite` stacks components in order, owns the measurement count,
the stacked ``h``, ``H`` and ``R``, the residual with wrapping, the
``max_range`` activity rule and the gating rule:

* a row is **measured** while its pair's true distance is ≤ ``max_range``;
* a row is **gated** (skipped and counted) while its pair's *predicted*
  distance is below :data:`MIN_PREDICTED_RANGE`, where ``H`` is undefined.
  With one pair, as in the two-vehicle scenarios, this skips the whole update.
"""

from __future__ import annotations

import numbers
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np

from estimation import layout
from estimation.models import wrap_angle

#: Updates of a pair whose predicted distance is below this are skipped (H undefined) [m].
MIN_PREDICTED_RANGE = 1e-6
#: Row kinds of :attr:`SensorSuite.row_table` (what the numba kernel dispatches on).
RANGE, BEARING = 0, 1

Pair = tuple[int, int]


# --------------------------------------------------------------------------- row formulas
def range_value(dx, dy, theta):
    """Range ``ρ = ‖p_j − p_i‖ = sqrt(Δx² + Δy²)``, thesis eq. 3.12 row 1 [m].

    ``theta`` (the observer's heading) is unused; every row formula takes it.
    """
    return np.sqrt(dx * dx + dy * dy)


def range_gradient(dx, dy):
    """``∂ρ/∂(Δx, Δy, θ_i) = (Δx/ρ, Δy/ρ, 0)``, thesis eq. 3.20 row 1."""
    rho = np.sqrt(dx * dx + dy * dy)
    return dx / rho, dy / rho, 0.0


def bearing_value(dx, dy, theta):
    """Bearing of the target seen from the observer ``β = atan2(Δy, Δx) − θ_i`` [rad].

    Thesis eq. 3.12 rows 2–3 (the four-quadrant form of its arctan), unwrapped;
    :meth:`Bearing.h` wraps it to [-π, π).
    """
    return np.arctan2(dy, dx) - theta


def bearing_gradient(dx, dy):
    """``∂β/∂(Δx, Δy, θ_i) = (−Δy/r², Δx/r², −1)`` with ``r² = Δx² + Δy²``, eq. 3.20 rows 2–3.

    Both bearings of a pair see the same line of sight, so their position
    derivatives are equal.  (The thesis prints the second bearing row with the
    opposite sign on its position terms; differentiating
    ``atan2(y1 − y2, x1 − x2)`` gives the form here, and the finite-difference
    test pins it.)
    """
    r2 = dx * dx + dy * dy
    return -dy / r2, dx / r2, -1.0


# --------------------------------------------------------------------------- components
def _is_index(a: object) -> bool:
    return isinstance(a, int | np.integer) and not isinstance(a, bool) and a >= 0


def _check_pairs(pairs: object) -> tuple[Pair, ...]:
    bad = ValueError(
        f"expected pairs as a non-empty sequence of (i, j) vehicle indices, got {pairs!r}"
    )
    if not isinstance(pairs, Sequence) or not pairs:
        raise bad
    if not all(isinstance(p, Sequence) and len(p) == 2 and all(map(_is_index, p)) for p in pairs):
        raise bad
    out = tuple((int(i), int(j)) for i, j in pairs)
    for i, j in out:
        if i == j:
            raise ValueError(f"expected pairs of two different vehicles, got {(i, j)}")
    if len({frozenset(p) for p in out}) != len(out):
        raise ValueError(f"expected each pair once, got {out}")
    return out


@dataclass(frozen=True)
class PairSensor:
    """A sensor measuring every pair in ``pairs``; subclasses fix the row formula.

    Attributes
    ----------
    sigma : float
        Noise standard deviation of each row (units of the measurement).
    pairs : tuple of (int, int)
        Vehicle pairs ``(i, j)`` measured; default the first two vehicles.
    """

    sigma: float
    pairs: tuple[Pair, ...] = ((0, 1),)

    kind: ClassVar[int]
    name: ClassVar[str]
    wrapped: ClassVar[bool]
    _value: ClassVar[Callable]
    _gradient: ClassVar[Callable]

    def __post_init__(self) -> None:
        s = self.sigma
        if isinstance(s, bool) or not isinstance(s, numbers.Real) or not (np.isfinite(s) and s > 0):
            raise ValueError(f"{self.name}: expected sigma as a positive finite number, got {s!r}")
        object.__setattr__(self, "pairs", _check_pairs(self.pairs))

    def row_pairs(self) -> tuple[Pair, ...]:
        """``(observer, target)`` of each row, in row order."""
        return self.pairs

    @property
    def rows(self) -> int:
        """Number of measurement rows this sensor adds."""
        return len(self.row_pairs())

    @property
    def vehicles_needed(self) -> int:
        """Smallest team this sensor can be used on."""
        return 1 + max(max(p) for p in self.pairs)

    def row_table(self) -> np.ndarray:
        """Rows ``(kind, observer, target)`` for the numba kernel, shape (rows, 3), int64."""
        return np.array([(self.kind, i, j) for i, j in self.row_pairs()], dtype=np.int64)

    def variances(self) -> np.ndarray:
        """Noise variance of each row, shape (rows,)."""
        return np.full(self.rows, self.sigma**2)

    def evaluate(self, z: Sequence) -> list:
        """Unwrapped model rows at coordinates ``z`` (``z[k]``: state entry k, any number type)."""
        x, y, t = layout.X, layout.Y, layout.THETA
        out = []
        for i, j in self.row_pairs():
            a, b = layout.STATE_PER_VEHICLE * i, layout.STATE_PER_VEHICLE * j
            out.append(self._value(z[b + x] - z[a + x], z[b + y] - z[a + y], z[a + t]))
        return out

    def h(self, x: np.ndarray) -> np.ndarray:
        """Model ``h(x)``, shape (..., rows), angle rows wrapped to [-π, π)."""
        x = _state(x, self.vehicles_needed)
        out = np.empty(x.shape[:-1] + (self.rows,))
        for r, v in enumerate(self.evaluate(_Entries(x))):
            out[..., r] = v
        return wrap_angle(out) if self.wrapped else out

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """``∂h/∂x``, shape (..., rows, 3N); inf/NaN rows where a pair coincides (see gating)."""
        x = _state(x, self.vehicles_needed)
        n = x.shape[-1]
        H = np.zeros(x.shape[:-1] + (self.rows, n))
        s, X, Y, T = layout.STATE_PER_VEHICLE, layout.X, layout.Y, layout.THETA
        with np.errstate(divide="ignore", invalid="ignore"):
            for r, (i, j) in enumerate(self.row_pairs()):
                a, b = s * i, s * j
                gx, gy, gt = self._gradient(
                    x[..., b + X] - x[..., a + X], x[..., b + Y] - x[..., a + Y]
                )
                # Δ = p_j − p_i: the observer's position enters with a minus sign.
                H[..., r, a + X] = -gx
                H[..., r, a + Y] = -gy
                H[..., r, a + T] = gt
                H[..., r, b + X] = gx
                H[..., r, b + Y] = gy
        return H


@dataclass(frozen=True)
class Range(PairSensor):
    """Inter-vehicle range ``ρ_ij = ‖p_j − p_i‖`` of each pair (eq. 3.12 row 1), one row per pair.

    ``sigma`` [m].
    """

    sigma: float = 1.0
    kind: ClassVar[int] = RANGE
    name: ClassVar[str] = "range"
    wrapped: ClassVar[bool] = False
    _value: ClassVar[Callable] = staticmethod(range_value)
    _gradient: ClassVar[Callable] = staticmethod(range_gradient)


@dataclass(frozen=True)
class Bearing(PairSensor):
    """Relative bearings of each pair (eq. 3.12 rows 2–3): two rows per pair, wrapped.

    For the pair ``(i, j)``: ``β_ij = atan2(y_j − y_i, x_j − x_i) − θ_i`` (j seen from i)
    and ``β_ji = atan2(y_i − y_j, x_i − x_j) − θ_j`` (i seen from j).  ``sigma`` [rad].
    """

    sigma: float = 0.01
    kind: ClassVar[int] = BEARING
    name: ClassVar[str] = "bearing"
    wrapped: ClassVar[bool] = True
    _value: ClassVar[Callable] = staticmethod(bearing_value)
    _gradient: ClassVar[Callable] = staticmethod(bearing_gradient)

    def row_pairs(self) -> tuple[Pair, ...]:
        """``(i, j)`` then ``(j, i)`` for each pair: each vehicle sees the other."""
        return tuple(r for i, j in self.pairs for r in ((i, j), (j, i)))


#: Components by name, in the order a suite built from names stacks them.
COMPONENTS: dict[str, type[PairSensor]] = {"range": Range, "bearing": Bearing}


class _Entries:
    """An array's state entries as a sequence, ``z[k] = x[..., k]`` (no axes moved)."""

    __slots__ = ("x",)

    def __init__(self, x: np.ndarray) -> None:
        self.x = x

    def __getitem__(self, k: int) -> np.ndarray:
        return self.x[..., k]

    def __len__(self) -> int:
        return self.x.shape[-1]


def _state(x: object, needed: int) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    n = layout.vehicles_of(x) if x.ndim else 0
    if n < needed:
        raise ValueError(
            f"expected states of at least {needed} vehicles (..., {3 * needed}), got {x.shape}"
        )
    return x


# --------------------------------------------------------------------------- suite
@dataclass(frozen=True)
class SensorSuite:
    """Sensor components stacked into one measurement vector, in component order.

    Attributes
    ----------
    components : tuple of Range or Bearing
        The sensors; their rows are stacked in this order.
    max_range : float
        A row is measured only while its pair's (true or nominal) distance is ≤ this [m].
    variance_scale : float
        Every noise variance is multiplied by this (a coarser clock, see
        :meth:`estimation.rollout.FilterConfig.on_clock`).
    """

    components: tuple[PairSensor, ...]
    max_range: float = np.inf
    variance_scale: float = 1.0

    def __post_init__(self) -> None:
        comps = tuple(self.components) if isinstance(self.components, Sequence) else None
        if not comps or not all(isinstance(c, PairSensor) for c in comps):
            raise ValueError(
                "expected components as a non-empty sequence of Range/Bearing, "
                f"got {self.components!r}"
            )
        object.__setattr__(self, "components", comps)
        if isinstance(self.max_range, bool) or not (float(self.max_range) > 0):
            raise ValueError(f"expected a positive max_range [m], got {self.max_range!r}")
        v = self.variance_scale
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"expected a positive finite variance_scale, got {v!r}")
        # The row description, computed once (read-only; filters call for it every step).
        table = np.concatenate([c.row_table() for c in comps])
        wrapped = np.concatenate([np.full(c.rows, c.wrapped) for c in comps])
        var = np.concatenate([c.variances() for c in comps]) * v
        for name, arr in (
            ("table", table),
            ("wrapped", wrapped),
            ("var", var),
            ("R", np.diag(var)),
        ):
            arr.flags.writeable = False
            object.__setattr__(self, f"_{name}", arr)

    @classmethod
    def from_names(
        cls,
        names: Sequence[str],
        sigma_range: float = 1.0,
        sigma_bearing: float = 0.01,
        pairs: Sequence[Pair] = ((0, 1),),
        max_range: float = np.inf,
    ) -> SensorSuite:
        """A suite measuring ``names`` (subset of :data:`COMPONENTS`) on ``pairs``, range first."""
        if isinstance(names, str):
            names = tuple(names.split("+"))
        unknown = [n for n in names if n not in COMPONENTS]
        if unknown or not names or len(set(names)) != len(names):
            raise ValueError(
                f"unknown measurement {'+'.join(map(str, names))!r}; expected names from "
                f"{', '.join(COMPONENTS)}, each once"
            )
        sigma = {"range": sigma_range, "bearing": sigma_bearing}
        return cls(
            tuple(COMPONENTS[n](sigma[n], tuple(pairs)) for n in COMPONENTS if n in names),
            max_range=max_range,
        )

    # ---- what is measured
    @property
    def dim(self) -> int:
        """The measurement count m: rows of ``z``, ``h``, ``H`` and ``R``."""
        return sum(c.rows for c in self.components)

    @property
    def names(self) -> tuple[str, ...]:
        """Component names in order, e.g. ``("range", "bearing")``."""
        return tuple(c.name for c in self.components)

    @property
    def use_bearing(self) -> bool:
        """True when a :class:`Bearing` component is part of the suite."""
        return any(isinstance(c, Bearing) for c in self.components)

    @property
    def vehicles_needed(self) -> int:
        """Smallest team the suite can be used on."""
        return max(c.vehicles_needed for c in self.components)

    def row_table(self) -> np.ndarray:
        """``(kind, observer, target)`` of every row, shape (m, 3), int64 (for the numba kernel)."""
        return self._table

    def row_pairs(self) -> np.ndarray:
        """``(observer, target)`` of every row, shape (m, 2), int64."""
        return self.row_table()[:, 1:]

    def wrapped(self) -> np.ndarray:
        """Which rows are angles whose residuals are wrapped, shape (m,), bool."""
        return self._wrapped

    def variances(self) -> np.ndarray:
        """Noise variance of every row, shape (m,)."""
        return self._var

    def covariance(self) -> np.ndarray:
        """Measurement noise covariance ``R = diag(variances)``, shape (m, m), read-only."""
        return self._R

    def scaled(self, factor: float) -> SensorSuite:
        """The same suite with every noise variance multiplied by ``factor``."""
        return replace(self, variance_scale=self.variance_scale * factor)

    # ---- model
    def evaluate(self, z: Sequence) -> list:
        """Unwrapped rows of ``h`` at coordinates ``z`` (``z[k]`` state entry k, e.g. duals)."""
        return [v for c in self.components for v in c.evaluate(z)]

    def h(self, x: np.ndarray) -> np.ndarray:
        """Stacked model ``h(x)``, shape (..., m), angle rows wrapped."""
        if len(self.components) == 1:
            return self.components[0].h(x)
        return np.concatenate([c.h(x) for c in self.components], axis=-1)

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """Stacked Jacobian ``H = ∂h/∂x``, shape (..., m, 3N); undefined where a pair coincides."""
        if len(self.components) == 1:
            return self.components[0].jacobian(x)
        return np.concatenate([c.jacobian(x) for c in self.components], axis=-2)

    def wrap(self, y: np.ndarray) -> np.ndarray:
        """Differences of measurements ``y`` (..., m) with the angle rows wrapped (a copy)."""
        y = np.array(y, dtype=float)
        w = self._wrapped
        if w.any():
            y[..., w] = wrap_angle(y[..., w])
        return y

    def residual(self, z: np.ndarray, h: np.ndarray) -> np.ndarray:
        """Innovation ``y = z − h``, angle rows wrapped, shape (..., m)."""
        return self.wrap(np.subtract(z, h))

    # ---- which rows are taken
    def row_distance(self, x: np.ndarray) -> np.ndarray:
        """Distance ``‖p_j − p_i‖`` of each row's pair at states ``x``, shape (..., m) [m]."""
        x = _state(x, self.vehicles_needed)
        p = layout.positions(x)
        obs, tgt = self.row_pairs().T
        d = p[..., tgt, :] - p[..., obs, :]
        return range_value(d[..., 0], d[..., 1], 0.0)

    def in_range(self, x: np.ndarray) -> np.ndarray:
        """Rows measured at true (or nominal) states ``x``: distance ≤ ``max_range``, (..., m)."""
        return self.row_distance(x) <= self.max_range

    def gated(self, x: np.ndarray) -> np.ndarray:
        """Rows gated at predicted states ``x``: pair closer than :data:`MIN_PREDICTED_RANGE`."""
        return self.row_distance(x) < MIN_PREDICTED_RANGE

    def usable(self, x: np.ndarray) -> np.ndarray:
        """Rows taken at nominal states ``x`` (in range and not gated), shape (..., m)."""
        d = self.row_distance(x)
        return (d <= self.max_range) & (d >= MIN_PREDICTED_RANGE)
