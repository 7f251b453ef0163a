"""Sensors as components: inter-vehicle range and bearing, beacon range, stacked into a suite.

A measurement *row* looks from an observer vehicle ``i`` along a line of sight
``Δ = target − p_i``: the target is another vehicle ``j`` (:class:`Range`,
:class:`Bearing`) or a beacon at a known point ``b`` (:class:`BeaconRange`).
Its formula is written once, as a function of ``(Δx, Δy, θ_i)`` built from
``np.sqrt`` / ``np.arctan2`` only, so the same source serves three callers:

* numpy arrays, batched over leading axes (the EKF, the rollout, the Gramian);
* the dual numbers of :mod:`estimation.observability.dual` (exact Lie
  derivatives), which implement those ufuncs;
* the numba Monte Carlo kernel, which compiles the very same functions and
  dispatches on the integer row table of :attr:`SensorSuite.row_table`
  (a beacon row is the range formula with a fixed target, :meth:`SensorSuite.anchors`).

A component measures a list of vehicle pairs (or of vehicles, for a beacon) and
says how many rows it adds, its model ``h(x)``, its Jacobian, its noise
variances, its per-row ``max_range`` and whether its residual rows are angles
(wrapped).  A :class:`SensorSuite` stacks components in order, owns the
measurement count, the stacked ``h``, ``H`` and ``R``, the residual with
wrapping, the activity rule and the gating rule, per row:

* a row is **measured** while its line of sight's true length (pair distance,
  or vehicle–beacon distance) is ≤ its :meth:`SensorSuite.row_max_range` (the
  component's per-pair or per-beacon ``max_range``, capped by the suite's);
* a row is **gated** (skipped and counted) while that length at the *predicted*
  state is below :data:`MIN_PREDICTED_RANGE`, where ``H`` is undefined.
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
RANGE, BEARING, BEACON_RANGE = 0, 1, 2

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


def sigma_problem(s: object) -> str | None:
    """Why ``s`` cannot be a noise standard deviation, or ``None`` if it can.

    A sigma is a positive finite number whose square (the variance in ``R`` or
    ``Σu``) is a positive finite float64 too: about 1e-154 to 1e154.  The one
    rule, used by the components here and by the scenario reader.
    """
    if isinstance(s, bool) or not isinstance(s, numbers.Real) or not (np.isfinite(s) and s > 0):
        return f"expected sigma as a positive finite number, got {s!r}"
    var = float(s) * float(s)
    if not (np.isfinite(var) and var > 0):  # σ² must be a float64 too (R = diag σ²)
        return (
            "expected sigma whose square is a positive finite float64 "
            f"(about 1e-154 to 1e154), got {s!r}"
        )
    return None


def _check_sigma(name: str, s: object) -> None:
    problem = sigma_problem(s)
    if problem is not None:
        raise ValueError(f"{name}: {problem}")


def _positive_range(name: str, r: object) -> float:
    """One max range: a positive number (inf allowed: no limit) [m]."""
    if isinstance(r, bool) or not isinstance(r, numbers.Real) or not (r > 0):
        raise ValueError(f"{name}: expected max_range as a positive number [m], got {r!r}")
    return float(r)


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


class Sensor:
    """What every component provides; a subclass says where each row looks.

    A row ``r`` looks from the observer vehicle ``i`` along ``Δ = target − p_i``,
    where the target is a vehicle ``j`` or a fixed point; :meth:`_sight` returns
    ``(Δx, Δy, θ_i)`` and the state blocks ``(i, j or None)``.  Everything else —
    ``h``, ``H``, the row distances, the row table — follows from that once.
    """

    kind: ClassVar[int]
    name: ClassVar[str]
    wrapped: ClassVar[bool]
    sigma: float
    _value: ClassVar[Callable]
    _gradient: ClassVar[Callable]

    def row_pairs(self) -> tuple[Pair, ...]:
        """``(observer, target)`` vehicle of each row, in order (fixed point: the observer)."""
        raise NotImplementedError

    def row_max_range(self) -> np.ndarray:
        """Largest distance at which each row is measured, shape (rows,) [m]."""
        raise NotImplementedError

    def _sight(self, z: Sequence, r: int) -> tuple[object, object, object, int, int | None]:
        raise NotImplementedError

    @property
    def rows(self) -> int:
        """Number of measurement rows this sensor adds."""
        return len(self.row_pairs())

    @property
    def vehicles_needed(self) -> int:
        """Smallest team this sensor can be used on."""
        return 1 + max(max(p) for p in self.row_pairs())

    def row_table(self) -> np.ndarray:
        """Rows ``(kind, observer, target)`` for the numba kernel, shape (rows, 3), int64."""
        return np.array([(self.kind, i, j) for i, j in self.row_pairs()], dtype=np.int64)

    def anchors(self) -> np.ndarray:
        """Fixed target point of each row, shape (rows, 2) [m]; zeros for vehicle targets."""
        return np.zeros((self.rows, 2))

    def variances(self) -> np.ndarray:
        """Noise variance of each row, shape (rows,)."""
        return np.full(self.rows, self.sigma**2)

    def evaluate(self, z: Sequence) -> list:
        """Unwrapped model rows at coordinates ``z`` (``z[k]``: state entry k, any number type)."""
        return [self._value(*self._sight(z, r)[:3]) for r in range(self.rows)]

    def h(self, x: np.ndarray) -> np.ndarray:
        """Model ``h(x)``, shape (..., rows), angle rows wrapped to [-π, π)."""
        x = _state(x, self.vehicles_needed)
        out = np.empty(x.shape[:-1] + (self.rows,))
        for r, v in enumerate(self.evaluate(_Entries(x))):
            out[..., r] = v
        return wrap_angle(out) if self.wrapped else out

    def row_distance(self, x: np.ndarray) -> np.ndarray:
        """Distance ``‖Δ‖`` of each row's line of sight at states ``x``, shape (..., rows) [m]."""
        x = _state(x, self.vehicles_needed)
        z = _Entries(x)
        out = np.empty(x.shape[:-1] + (self.rows,))
        for r in range(self.rows):
            dx, dy, th, _, _ = self._sight(z, r)
            out[..., r] = range_value(dx, dy, th)
        return out

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """``∂h/∂x``, shape (..., rows, 3N); inf/NaN rows where ``Δ = 0`` (see gating)."""
        x = _state(x, self.vehicles_needed)
        z = _Entries(x)
        H = np.zeros(x.shape[:-1] + (self.rows, x.shape[-1]))
        s, X, Y, T = layout.STATE_PER_VEHICLE, layout.X, layout.Y, layout.THETA
        with np.errstate(divide="ignore", invalid="ignore"):
            for r in range(self.rows):
                dx, dy, _, i, j = self._sight(z, r)
                gx, gy, gt = self._gradient(dx, dy)
                a = s * i
                # Δ = target − p_i: the observer's position enters with a minus sign.
                H[..., r, a + X] = -gx
                H[..., r, a + Y] = -gy
                H[..., r, a + T] = gt
                if j is not None:
                    b = s * j
                    H[..., r, b + X] = gx
                    H[..., r, b + Y] = gy
        return H


@dataclass(frozen=True)
class PairSensor(Sensor):
    """A sensor measuring every pair in ``pairs``; subclasses fix the row formula.

    Attributes
    ----------
    sigma : float
        Noise standard deviation of each row (units of the measurement).
    pairs : tuple of (int, int)
        Vehicle pairs ``(i, j)`` measured; default the first two vehicles.
    max_range : float or sequence of float
        A pair's rows are measured only while its distance is ≤ this [m]: one
        value for every pair, or one per pair (in ``pairs`` order); default no
        limit.  Stored as one float per pair.
    """

    sigma: float
    pairs: tuple[Pair, ...] = ((0, 1),)
    max_range: float | tuple[float, ...] = np.inf

    def __post_init__(self) -> None:
        _check_sigma(self.name, self.sigma)
        pairs = _check_pairs(self.pairs)
        object.__setattr__(self, "pairs", pairs)
        r = self.max_range
        if isinstance(r, Sequence) and not isinstance(r, str):
            if len(r) != len(pairs):
                raise ValueError(
                    f"{self.name}: expected max_range as one number or one per pair "
                    f"({len(pairs)}), got {len(r)} values"
                )
            ranges = tuple(_positive_range(self.name, v) for v in r)
        else:
            ranges = (_positive_range(self.name, r),) * len(pairs)
        object.__setattr__(self, "max_range", ranges)

    def row_pairs(self) -> tuple[Pair, ...]:
        """``(observer, target)`` of each row, in row order."""
        return self.pairs

    def _pair_of_row(self) -> tuple[int, ...]:
        """Index into ``pairs`` of each row."""
        return tuple(range(len(self.pairs)))

    def row_max_range(self) -> np.ndarray:
        """Largest distance at which each row is measured: its pair's, shape (rows,) [m]."""
        return np.array([self.max_range[p] for p in self._pair_of_row()])

    def _sight(self, z: Sequence, r: int) -> tuple[object, object, object, int, int]:
        i, j = self.row_pairs()[r]
        s, X, Y, T = layout.STATE_PER_VEHICLE, layout.X, layout.Y, layout.THETA
        a, b = s * i, s * j
        return z[b + X] - z[a + X], z[b + Y] - z[a + Y], z[a + T], i, j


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

    def _pair_of_row(self) -> tuple[int, ...]:
        return tuple(p for p in range(len(self.pairs)) for _ in (0, 1))


@dataclass(frozen=True)
class BeaconRange(Sensor):
    """Range from each of ``vehicles`` to a beacon at a known point, one row per vehicle.

    ``ρ_ib = ‖b − p_i‖``: the range row formula (:func:`range_value`) with the
    target a fixed point, so ``∂ρ_ib/∂p_i = −(b − p_i)/ρ_ib`` and nothing else.
    The row's target in :meth:`row_table` is the observer itself (the kernel
    reads the point from :meth:`anchors`).  Unlike the inter-vehicle range it is
    not invariant under translations of the team: it is the absolute reference.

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

    kind: ClassVar[int] = BEACON_RANGE
    name: ClassVar[str] = "beacon range"
    wrapped: ClassVar[bool] = False
    _value: ClassVar[Callable] = staticmethod(range_value)
    _gradient: ClassVar[Callable] = staticmethod(range_gradient)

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
        v = self.vehicles
        if not isinstance(v, Sequence) or not v or not all(map(_is_index, v)):
            raise ValueError(
                f"{self.name}: expected vehicles as a non-empty sequence of vehicle indices, "
                f"got {v!r}"
            )
        if len(set(v)) != len(v):
            raise ValueError(f"{self.name}: expected each vehicle once, got {tuple(v)}")
        object.__setattr__(self, "vehicles", tuple(int(i) for i in v))
        object.__setattr__(self, "max_range", _positive_range(self.name, self.max_range))

    def row_pairs(self) -> tuple[Pair, ...]:
        """``(i, i)`` for each vehicle ``i``: the target is the beacon, not a vehicle."""
        return tuple((i, i) for i in self.vehicles)

    def row_max_range(self) -> np.ndarray:
        """The beacon's ``max_range`` on every row, shape (rows,) [m]."""
        return np.full(self.rows, self.max_range)

    def anchors(self) -> np.ndarray:
        """The beacon position on every row, shape (rows, 2) [m]."""
        return np.tile(self.position, (self.rows, 1))

    def _sight(self, z: Sequence, r: int) -> tuple[object, object, object, int, None]:
        i = self.vehicles[r]
        a = layout.STATE_PER_VEHICLE * i
        bx, by = self.position
        return bx - z[a + layout.X], by - z[a + layout.Y], z[a + layout.THETA], i, None


#: Components by name, in the order a suite built from names stacks them: the
#: pair sensors a scenario's ``[sensors] measurements`` list may name.
#: :class:`BeaconRange` is not here: it needs a position, so a scenario declares it
#: in its own ``[[beacons]]`` tables (``planner.problem.filtering.filter_config``).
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
    components : tuple of Range, Bearing or BeaconRange
        The sensors; their rows are stacked in this order.
    max_range : float
        A row is measured only while its line of sight's (true or nominal) length is
        ≤ this [m] *and* ≤ its component's own ``max_range`` (per pair or per beacon,
        :meth:`row_max_range`); default no limit.
    variance_scale : float
        Every noise variance is multiplied by this (a coarser clock, see
        :meth:`estimation.rollout.FilterConfig.on_clock`).
    """

    components: tuple[Sensor, ...]
    max_range: float = np.inf
    variance_scale: float = 1.0

    def __post_init__(self) -> None:
        comps = tuple(self.components) if isinstance(self.components, Sequence) else None
        if not comps or not all(isinstance(c, Sensor) for c in comps):
            raise ValueError(
                "expected components as a non-empty sequence of Range/Bearing/BeaconRange, "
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
        reach = np.minimum(np.concatenate([c.row_max_range() for c in comps]), self.max_range)
        for name, arr in (
            ("table", table),
            ("anchors", np.concatenate([c.anchors() for c in comps])),
            ("reach", reach),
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
        """``(observer, target)`` of every row, shape (m, 2), int64 (a beacon row: ``(i, i)``)."""
        return self.row_table()[:, 1:]

    def anchors(self) -> np.ndarray:
        """Fixed target point of every row (beacon rows), zeros elsewhere, shape (m, 2) [m]."""
        return self._anchors

    def row_max_range(self) -> np.ndarray:
        """Largest distance each row is measured at: min(component's, suite's), (m,) [m]."""
        return self._reach

    @property
    def beacons(self) -> tuple[BeaconRange, ...]:
        """The :class:`BeaconRange` components, in order."""
        return tuple(c for c in self.components if isinstance(c, BeaconRange))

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
        """Length of each row's line of sight at states ``x``, shape (..., m) [m].

        ``‖p_j − p_i‖`` for a pair row, ``‖b − p_i‖`` for a beacon row.
        """
        x = _state(x, self.vehicles_needed)
        if all(isinstance(c, PairSensor) for c in self.components):
            p = layout.positions(x)
            obs, tgt = self.row_pairs().T
            d = p[..., tgt, :] - p[..., obs, :]
            return range_value(d[..., 0], d[..., 1], 0.0)
        return np.concatenate([c.row_distance(x) for c in self.components], axis=-1)

    def in_range(self, x: np.ndarray) -> np.ndarray:
        """Rows measured at true (or nominal) states ``x``: distance ≤ :meth:`row_max_range`."""
        return self.row_distance(x) <= self._reach

    def gated(self, x: np.ndarray) -> np.ndarray:
        """Rows gated at predicted states ``x``: line of sight below :data:`MIN_PREDICTED_RANGE`.

        A pair row: the two vehicles nearly coincide; a beacon row: the vehicle is
        nearly on the beacon.  ``H`` is undefined there.
        """
        return self.row_distance(x) < MIN_PREDICTED_RANGE

    def usable(self, x: np.ndarray) -> np.ndarray:
        """Rows taken at nominal states ``x`` (in range and not gated), shape (..., m)."""
        d = self.row_distance(x)
        return (d <= self._reach) & (d >= MIN_PREDICTED_RANGE)
