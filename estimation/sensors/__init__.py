"""Sensors as parts: a sensor kind owns its rows' formula, Jacobian, residual, noise and activity.

A measurement *row* reads the full state blocks it needs: the observer vehicle's
position and heading, and a target's (another vehicle, or a fixed point in
``params``).  A kind writes its formulas **once**, in its own module, as
functions of the joint state ``x`` and the row's indices
``(pa, ha, pb, hb)`` — the first state index of the observer's position, the
observer's heading, the target's position and the target's heading (−1 where
there is none) — and of ``params[j]`` (e.g. a beacon's position)::

    value(x, pa, ha, pb, hb, params, j)            -> the row's h (unwrapped)
    gradient(x, pa, ha, pb, hb, params, j, g, t)   -> g[t, q] = ∂h/∂x[columns[q]]
    sight(x, pa, ha, pb, hb, params, j)            -> the line of sight's length [m]

built from ``np.sqrt``, ``np.arctan2``, … only and marked
with :func:`estimation.jit.inline`, so the same source serves numpy arrays
batched over leading axes, the dual numbers of
:mod:`estimation.observability.dual` (exact Lie derivatives) and the compiled
kernels, which call it through the dispatch :mod:`estimation.compiled`
generates from the registered kinds (no hand-written if-chain).  A kind's
:meth:`Sensor.columns` says which state entries its gradient fills; no fixed
columns are assumed, so a row may read a target's heading (the relative
heading) or nothing but the observer's heading (the compass).

The activity rule, per row:

* a row is **measured** while its line of sight's true length is ≤ its
  :meth:`SensorSuite.row_max_range` (a kind without a line of sight, the
  compass, has length 0: always measured);
* a row of a kind with ``gated = True`` is **gated** (skipped and counted)
  while that length at the *predicted* state is below
  :data:`MIN_PREDICTED_RANGE`, where its ``H`` is undefined.

A :class:`SensorSuite` stacks components in order, owns the measurement count,
the stacked ``h``, ``H`` and ``R``, the residual with wrapping, and the rules above.
The built-in kinds: :mod:`~estimation.sensors.ranging` (inter-vehicle and beacon
range), :mod:`~estimation.sensors.bearing`, :mod:`~estimation.sensors.compass`
and :mod:`~estimation.sensors.relative_heading`; another installed package adds
one through the entry-point group ``coopnav.sensors``.
"""

from __future__ import annotations

import numbers
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np

from estimation.jit import inline
from estimation.models import Team, _Entries, wrap_angle

#: Updates of a row whose predicted line of sight is shorter than this are skipped
#: (H undefined) [m].
MIN_PREDICTED_RANGE = 1e-6

#: Width of a row's fixed numbers ``par[j]``: the kind's own (up to three, e.g. a
#: beacon's ``(x, y, z)``), then the observer's and the target's known altitude.
PAR_WIDTH = 5
#: Columns of ``par[j]`` with the observer's / the target's fixed altitude [m]:
#: NaN where that vehicle's altitude is its state entry ``p + 2`` (a 3-D position).
OBSERVER_ALTITUDE, TARGET_ALTITUDE = 3, 4

Pair = tuple[int, int]
#: A row's state indices ``(pa, ha, pb, hb)``: observer position and heading,
#: target position and heading (−1: none).
RowIndex = tuple[int, int, int, int]


# --------------------------------------------------------------------------- checks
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


def _check_vehicles(name: str, v: object) -> tuple[int, ...]:
    if not isinstance(v, Sequence) or not v or not all(map(_is_index, v)):
        raise ValueError(
            f"{name}: expected vehicles as a non-empty sequence of vehicle indices, got {v!r}"
        )
    if len(set(v)) != len(v):
        raise ValueError(f"{name}: expected each vehicle once, got {tuple(v)}")
    return tuple(int(i) for i in v)


def _per_row_ranges(name: str, r: object, count: int, what: str) -> tuple[float, ...]:
    """One max range for every item, or one per item (``count``), as floats [m]."""
    if isinstance(r, Sequence) and not isinstance(r, str):
        if len(r) != count:
            raise ValueError(
                f"{name}: expected max_range as one number or one per {what} ({count}), "
                f"got {len(r)} values"
            )
        return tuple(_positive_range(name, v) for v in r)
    return (_positive_range(name, r),) * count


def _state(x: object, needed: int, team: Team | None) -> tuple[np.ndarray, Team]:
    """``x`` as floats and its team (default all unicycles); a ValueError if they differ."""
    x = np.asarray(x, dtype=float)
    if team is None:
        dim = x.shape[-1] if x.ndim else 0
        team = Team.of_state(dim) if dim >= 3 and dim % 3 == 0 else None
    if team is None or team.size < needed:
        raise ValueError(
            f"expected states of at least {needed} vehicles (..., {3 * needed}), got {x.shape}"
        )
    if x.shape[-1:] != (team.state_dim,):
        raise ValueError(f"expected states (..., {team.state_dim}) of the team, got {x.shape}")
    return x, team


@inline
def altitude(x, p, par, j, col):
    """A vehicle's altitude: its state entry ``x[p + 2]``, or ``par[j, col]`` when fixed [m]."""
    if np.isnan(par[j, col]):
        return x[p + 2]
    return par[j, col]


# --------------------------------------------------------------------------- interface
class Sensor:
    """What every sensor kind provides; a subclass is one kind, in one module.

    Class attributes
    ----------------
    name : str
        Registry name; a scenario's ``[sensors] measurements`` may list a kind
        whose ``scenario_sigma`` is set.
    wrapped : bool
        The rows are angles: residuals are wrapped to [-π, π).
    gated : bool
        Rows are skipped while their predicted line of sight is shorter than
        :data:`MIN_PREDICTED_RANGE` (their ``H`` is undefined there).
    value, gradient, sight : callables
        The row formulas (module docstring), compiled as they stand.
    scenario_sigma : str or None
        The ``[noise]`` key of the kind's sigma when a scenario lists it by name.
    default_sigma : float
        That sigma when the scenario does not set it.

    A component measures some vehicles or vehicle pairs: :meth:`row_vehicles`
    gives each row's ``(observer, target)`` (target −1: a fixed point).
    """

    name: ClassVar[str]
    wrapped: ClassVar[bool]
    gated: ClassVar[bool] = True
    value: ClassVar[Callable]
    gradient: ClassVar[Callable]
    sight: ClassVar[Callable]
    scenario_sigma: ClassVar[str | None] = None
    default_sigma: ClassVar[float] = 1.0
    sigma: float

    # ---- what a subclass says
    def row_vehicles(self) -> tuple[Pair, ...]:
        """``(observer, target)`` vehicle of each row, in order (target −1: a fixed point)."""
        raise NotImplementedError

    def row_max_range(self) -> np.ndarray:
        """Largest line of sight at which each row is measured, shape (rows,) [m]."""
        return np.full(self.rows, np.inf)

    def params(self) -> np.ndarray:
        """Fixed numbers of each row (a beacon's position), shape (rows, ≤ 3)."""
        return np.zeros((self.rows, 2))

    def row_params(self, team: Team) -> np.ndarray:
        """``par`` of the row functions in ``team``, shape (rows, :data:`PAR_WIDTH`).

        The kind's :meth:`params`, then each row's observer's and target's known
        altitude (:meth:`estimation.models.Team.known_altitude`; NaN where the
        altitude is a state entry; 0 for a fixed-point target).
        """
        own = np.asarray(self.params(), dtype=float)
        out = np.zeros((self.rows, PAR_WIDTH))
        out[:, : own.shape[1]] = own
        for r, (i, j) in enumerate(self.row_vehicles()):
            if i >= team.size or j >= team.size:
                raise ValueError(
                    f"{self.name}: row of vehicles {(i, j)} outside a team of {team.size}"
                )
            out[r, OBSERVER_ALTITUDE] = team.known_altitude(i)
            out[r, TARGET_ALTITUDE] = team.known_altitude(j) if j >= 0 else 0.0
        return out

    def row_columns(self, team: Team) -> tuple[tuple[int, ...], ...]:
        """The state indices each row's gradient fills in ``team`` (default :meth:`columns`)."""
        return tuple(self.columns(*map(int, r)) for r in self.row_index(team))

    @classmethod
    def columns(cls, pa: int, ha: int, pb: int, hb: int) -> tuple[int, ...]:
        """State indices the row's gradient fills, in ``gradient``'s ``q`` order."""
        raise NotImplementedError

    # ---- derived once
    @property
    def rows(self) -> int:
        """Number of measurement rows this sensor adds."""
        return len(self.row_vehicles())

    @property
    def vehicles_needed(self) -> int:
        """Smallest team this sensor can be used on."""
        return 1 + max(max(p) for p in self.row_vehicles())

    def row_pairs(self) -> tuple[Pair, ...]:
        """``(observer, target)`` of each row, a fixed-point target given as the observer."""
        return tuple((i, i if j < 0 else j) for i, j in self.row_vehicles())

    def row_index(self, team: Team) -> np.ndarray:
        """Each row's ``(pa, ha, pb, hb)`` in ``team``'s joint state, shape (rows, 4), int64."""
        out = np.full((self.rows, 4), -1, dtype=np.int64)
        for r, (i, j) in enumerate(self.row_vehicles()):
            out[r, 0], out[r, 1] = team.position_idx(i)[0], team.heading_idx(i)
            if j >= 0:
                out[r, 2], out[r, 3] = team.position_idx(j)[0], team.heading_idx(j)
        return out

    def variances(self) -> np.ndarray:
        """Noise variance of each row, shape (rows,)."""
        return np.full(self.rows, self.sigma**2)

    def _rows(self, x: object, team: Team | None):
        x, team = _state(x, self.vehicles_needed, team)
        return x, self.row_index(team), self.row_params(team), team

    def evaluate(self, z: Sequence, team: Team | None = None) -> list:
        """Unwrapped rows at coordinates ``z`` (``z[k]``: state entry k, any number type)."""
        team = Team.of_state(len(z)) if team is None else team
        idx, par = self.row_index(team), self.row_params(team)
        return [type(self).value(z, *map(int, idx[r]), par, r) for r in range(self.rows)]

    def _each_row(self, fn: Callable, x: object, team: Team | None) -> np.ndarray:
        """``fn`` (``value`` or ``sight``) of every row at states ``x``, shape (..., rows)."""
        x, idx, par, _ = self._rows(x, team)
        z = _Entries(x)
        out = np.empty(x.shape[:-1] + (self.rows,))
        for r in range(self.rows):
            out[..., r] = fn(z, *map(int, idx[r]), par, r)
        return out

    def h(self, x: np.ndarray, team: Team | None = None) -> np.ndarray:
        """Model ``h(x)``, shape (..., rows), angle rows wrapped to [-π, π)."""
        out = self._each_row(type(self).value, x, team)
        return wrap_angle(out) if self.wrapped else out

    def row_distance(self, x: np.ndarray, team: Team | None = None) -> np.ndarray:
        """Line-of-sight length of each row at states ``x``, shape (..., rows) [m]."""
        return self._each_row(type(self).sight, x, team)

    def jacobian(self, x: np.ndarray, team: Team | None = None) -> np.ndarray:
        """``∂h/∂x``, shape (..., rows, n); inf/NaN rows where a gated row's sight is 0."""
        x, idx, par, team = self._rows(x, team)
        z = _Entries(x)
        H = np.zeros(x.shape[:-1] + (self.rows, x.shape[-1]))
        columns = self.row_columns(team)
        with np.errstate(divide="ignore", invalid="ignore"):
            for r in range(self.rows):
                cols = columns[r]
                g = np.zeros(x.shape[:-1] + (1, len(cols)))
                type(self).gradient(z, *map(int, idx[r]), par, r, _Entries(g), 0)
                for q, col in enumerate(cols):
                    H[..., r, col] += g[..., 0, q]
        return H


@dataclass(frozen=True)
class PairSensor(Sensor):
    """A sensor measuring every pair in ``pairs``; a subclass fixes the row formula.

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
        ranges = _per_row_ranges(self.name, self.max_range, len(pairs), "pair")
        object.__setattr__(self, "max_range", ranges)

    def row_vehicles(self) -> tuple[Pair, ...]:
        """``(observer, target)`` of each row: each pair once."""
        return self.pairs

    def _pair_of_row(self) -> tuple[int, ...]:
        """Index into ``pairs`` of each row."""
        return tuple(range(len(self.pairs)))

    def row_max_range(self) -> np.ndarray:
        """Largest distance at which each row is measured: its pair's, shape (rows,) [m]."""
        return np.array([self.max_range[p] for p in self._pair_of_row()])


@dataclass(frozen=True)
class VehicleSensor(Sensor):
    """A sensor each of ``vehicles`` carries alone (no partner), one row per vehicle.

    Attributes
    ----------
    sigma : float
        Noise standard deviation of each row.
    vehicles : tuple of int
        Vehicles that carry it (0-based), each once; default the first two.
    """

    sigma: float
    vehicles: tuple[int, ...] = (0, 1)

    def __post_init__(self) -> None:
        _check_sigma(self.name, self.sigma)
        object.__setattr__(self, "vehicles", _check_vehicles(self.name, self.vehicles))

    def row_vehicles(self) -> tuple[Pair, ...]:
        """``(i, −1)`` for each vehicle ``i``."""
        return tuple((i, -1) for i in self.vehicles)


# --------------------------------------------------------------------------- registry
#: Built-in sensor kinds by name, in the order a suite built from names stacks them
#: (plug-ins: entry-point group ``coopnav.sensors``, appended in discovery order).
KINDS: dict[str, type[Sensor]] = {}


def register_sensor(cls: type[Sensor]) -> type[Sensor]:
    """Class decorator: add a sensor kind to :data:`KINDS` under ``cls.name``."""
    if cls.name in KINDS and KINDS[cls.name] is not cls:
        raise ValueError(f"a sensor kind named {cls.name!r} is already registered")
    KINDS[cls.name] = cls
    return cls


def sensor_kinds() -> dict[str, type[Sensor]]:
    """Every registered kind by name: built-ins, then plug-ins."""
    from estimation import plugins

    out = dict(KINDS)
    for name, cls in plugins.discover("coopnav.sensors", _BUILT_IN).items():
        if name not in out:
            out[name] = register_sensor(cls)
    return out


def kind_id(cls: type[Sensor]) -> int:
    """The integer the compiled dispatch knows ``cls`` by: its place in :func:`sensor_kinds`."""
    return list(sensor_kinds().values()).index(cls)


def scenario_kinds() -> dict[str, type[Sensor]]:
    """The kinds a scenario's ``[sensors] measurements`` may name (those with a sigma key)."""
    return {n: c for n, c in sensor_kinds().items() if c.scenario_sigma is not None}


# --------------------------------------------------------------------------- suite
def _three(params: np.ndarray) -> np.ndarray:
    """A kind's fixed numbers padded (or cut) to three columns, floats."""
    p = np.asarray(params, dtype=float)
    out = np.zeros((p.shape[0], 3))
    out[:, : min(3, p.shape[1])] = p[:, :3]
    return out


@dataclass(frozen=True)
class SensorSuite:
    """Sensor components stacked into one measurement vector, in component order.

    Attributes
    ----------
    components : tuple of Sensor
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
        kinds = sensor_kinds()
        for c in comps:
            if kinds.get(c.name) is not type(c):
                raise ValueError(f"sensor kind {type(c).__name__} ({c.name!r}) is not registered")
        ids = list(kinds.values())
        table = np.concatenate(
            [
                np.array([(ids.index(type(c)), i, j) for i, j in c.row_pairs()], dtype=np.int64)
                for c in comps
            ]
        )
        wrapped = np.concatenate([np.full(c.rows, c.wrapped) for c in comps])
        gate = np.concatenate([np.full(c.rows, type(c).gated) for c in comps])
        var = np.concatenate([c.variances() for c in comps]) * v
        reach = np.minimum(np.concatenate([c.row_max_range() for c in comps]), self.max_range)
        for name, arr in (
            ("table", table),
            ("params", np.concatenate([_three(c.params()) for c in comps])),
            ("reach", reach),
            ("wrapped", wrapped),
            ("gate", gate),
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
        sigmas: dict[str, float] | None = None,
    ) -> SensorSuite:
        """A suite measuring ``names`` (kinds of :func:`scenario_kinds`), in registry order.

        A pair kind measures ``pairs``; a vehicle kind (the compass) is carried by
        every vehicle of ``pairs``.  ``sigmas`` maps a kind's ``scenario_sigma``
        key to its sigma; ``sigma_range`` / ``sigma_bearing`` are the range's and
        the bearing's.
        """
        if isinstance(names, str):
            names = tuple(names.split("+"))
        kinds = scenario_kinds()
        unknown = [n for n in names if n not in kinds]
        if unknown or not names or len(set(names)) != len(names):
            raise ValueError(
                f"unknown measurement {'+'.join(map(str, names))!r}; expected names from "
                f"{', '.join(kinds)}, each once"
            )
        given = {"sigma_range": sigma_range, "sigma_bearing": sigma_bearing, **(sigmas or {})}
        vehicles = tuple(sorted({i for p in pairs for i in p}))
        comps = []
        for n, kind in kinds.items():
            if n not in names:
                continue
            sigma = given.get(kind.scenario_sigma, kind.default_sigma)
            if issubclass(kind, PairSensor):
                comps.append(kind(sigma, tuple(pairs)))
            else:
                comps.append(kind(sigma, vehicles))
        return cls(tuple(comps), max_range=max_range)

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
        """True when a bearing component is part of the suite."""
        return any(c.name == "bearing" for c in self.components)

    @property
    def vehicles_needed(self) -> int:
        """Smallest team the suite can be used on."""
        return max(c.vehicles_needed for c in self.components)

    def row_table(self) -> np.ndarray:
        """``(kind, observer, target)`` of every row, shape (m, 3), int64 (:func:`kind_id`)."""
        return self._table

    def row_index(self, team: Team) -> np.ndarray:
        """Each row's state indices ``(pa, ha, pb, hb)`` in ``team``, shape (m, 4), int64."""
        return np.concatenate([c.row_index(team) for c in self.components])

    def row_columns(self, team: Team) -> tuple[tuple[int, ...], ...]:
        """The state indices each row's gradient fills (:meth:`Sensor.row_columns`), per row."""
        return tuple(c for comp in self.components for c in comp.row_columns(team))

    def row_params(self, team: Team) -> np.ndarray:
        """``par`` of every row in ``team`` (:meth:`Sensor.row_params`), shape (m, PAR_WIDTH)."""
        return np.concatenate([c.row_params(team) for c in self.components])

    def kind_rows(self, name: str) -> np.ndarray:
        """Which rows belong to components of the kind ``name``, shape (m,), bool."""
        return np.concatenate([np.full(c.rows, c.name == name) for c in self.components])

    def gated_rows(self) -> np.ndarray:
        """Which rows obey the gating rule (their kind's ``gated``), shape (m,), bool."""
        return self._gate

    def row_pairs(self) -> np.ndarray:
        """``(observer, target)`` of every row, shape (m, 2), int64 (a beacon row: ``(i, i)``)."""
        return self.row_table()[:, 1:]

    def anchors(self) -> np.ndarray:
        """Fixed numbers of every row (a beacon's ``(x, y, z)``), zeros elsewhere, (m, 3) [m]."""
        return self._params

    def row_max_range(self) -> np.ndarray:
        """Largest distance each row is measured at: min(component's, suite's), (m,) [m]."""
        return self._reach

    @property
    def beacons(self) -> tuple[Sensor, ...]:
        """The beacon-range components, in order."""
        return tuple(c for c in self.components if c.name == "beacon range")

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
    def evaluate(self, z: Sequence, team: Team | None = None) -> list:
        """Unwrapped rows of ``h`` at coordinates ``z`` (``z[k]`` state entry k, e.g. duals)."""
        return [v for c in self.components for v in c.evaluate(z, team)]

    def h(self, x: np.ndarray, team: Team | None = None) -> np.ndarray:
        """Stacked model ``h(x)``, shape (..., m), angle rows wrapped."""
        if len(self.components) == 1:
            return self.components[0].h(x, team)
        return np.concatenate([c.h(x, team) for c in self.components], axis=-1)

    def jacobian(self, x: np.ndarray, team: Team | None = None) -> np.ndarray:
        """Stacked Jacobian ``H = ∂h/∂x``, shape (..., m, n); undefined where gated."""
        if len(self.components) == 1:
            return self.components[0].jacobian(x, team)
        return np.concatenate([c.jacobian(x, team) for c in self.components], axis=-2)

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
    def row_distance(self, x: np.ndarray, team: Team | None = None) -> np.ndarray:
        """Length of each row's line of sight at states ``x``, shape (..., m) [m].

        ``‖p_j − p_i‖`` for a pair row, ``‖b − p_i‖`` for a beacon row, 0 for a
        row without a line of sight (the compass).
        """
        if len(self.components) == 1:
            return self.components[0].row_distance(x, team)
        return np.concatenate([c.row_distance(x, team) for c in self.components], axis=-1)

    def in_range(self, x: np.ndarray, team: Team | None = None) -> np.ndarray:
        """Rows measured at true (or nominal) states ``x``: distance ≤ :meth:`row_max_range`."""
        return self.row_distance(x, team) <= self._reach

    def gated(self, x: np.ndarray, team: Team | None = None) -> np.ndarray:
        """Rows gated at predicted states ``x``: line of sight below :data:`MIN_PREDICTED_RANGE`.

        A pair row: the two vehicles nearly coincide; a beacon row: the vehicle is
        nearly on the beacon.  ``H`` is undefined there.
        """
        return (self.row_distance(x, team) < MIN_PREDICTED_RANGE) & self._gate

    def usable(self, x: np.ndarray, team: Team | None = None) -> np.ndarray:
        """Rows taken at nominal states ``x`` (in range and not gated), shape (..., m)."""
        d = self.row_distance(x, team)
        return (d <= self._reach) & ((d >= MIN_PREDICTED_RANGE) | ~self._gate)


# The built-in kinds, in the order a suite built from names stacks them (their
# kernel ids): the altimeter and the beacon bearing, added last, after the thesis's kinds.
# isort: off
from estimation.sensors import bearing as _bearing  # noqa: E402,F401
from estimation.sensors import compass as _compass  # noqa: E402,F401
from estimation.sensors import ranging as _ranging  # noqa: E402,F401
from estimation.sensors import relative_heading as _relative_heading  # noqa: E402,F401
from estimation.sensors import altimeter as _altimeter  # noqa: E402,F401
from estimation.sensors import beacon_bearing as _beacon_bearing  # noqa: E402,F401

# isort: on
from estimation.sensors.altimeter import Altimeter  # noqa: E402
from estimation.sensors.beacon_bearing import BeaconBearing  # noqa: E402
from estimation.sensors.bearing import Bearing  # noqa: E402
from estimation.sensors.compass import Compass  # noqa: E402
from estimation.sensors.ranging import BeaconRange, Range, range_gradient, range_value  # noqa: E402
from estimation.sensors.relative_heading import RelativeHeading  # noqa: E402

#: The built-in kinds' names: a plug-in may not take one.
_BUILT_IN = tuple(KINDS)
#: The kinds a scenario's ``[sensors] measurements`` may list, by name (plug-ins included).
COMPONENTS = scenario_kinds()

__all__ = [
    "COMPONENTS",
    "KINDS",
    "PAR_WIDTH",
    "Altimeter",
    "MIN_PREDICTED_RANGE",
    "BeaconBearing",
    "BeaconRange",
    "Bearing",
    "Compass",
    "PairSensor",
    "Range",
    "RelativeHeading",
    "Sensor",
    "SensorSuite",
    "VehicleSensor",
    "range_gradient",
    "range_value",
    "register_sensor",
    "sensor_kinds",
    "sigma_problem",
]
