"""Scenario: the problem a team of vehicles must solve, its TOML file format and built-in presets.

A scenario fixes the clock (``dt``, ``horizon``), the vehicles' shared speed and
turn-rate limit, the sensor noise, the measurement set, the starts and goals of
2 to 8 vehicles, which pairs measure range (``[[links]]``), the beacons at known
positions (``[[beacons]]``), the workspace and the obstacles.  Everything is
validated once, here; the rest of the package trusts a :class:`Scenario`.

Teams as dataclasses.  ``Scenario.links == ()`` (the default, and what a file
without ``[[links]]`` gives) means *every pair, each up to* ``sensors.max_range``;
:meth:`Scenario.range_links` resolves it, and a :class:`Link` whose ``max_range``
is ``None`` takes ``sensors.max_range`` the same way.  So a team can be built in
code from a preset without restating the links::

    thesis = load_scenario("thesis")
    three = dataclasses.replace(
        thesis,
        vehicles=(*thesis.vehicles, Vehicle((0.0, 600.0, 0.0), (4000.0, 600.0))),
        beacons=(Beacon((2000.0, 900.0), max_range=400.0, sigma_range=1.0),),
    )

The structural rules (2 to 8 vehicles, links between existing, different
vehicles and each pair once, positive ranges and sigmas) are checked in
:meth:`Scenario.__post_init__`, so they hold for a scenario built in code too;
the rules about space and time (:func:`check_geometry`, :func:`check_deadline`)
run when a file or mapping is read, and may be called on a scenario built in code.

Every bad value raises :class:`ScenarioError` whose message names the source (file
or preset) and the dotted key, e.g.
``my.toml: noise.sigma_range: expected a positive finite number, got -1.0``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from estimation import filters, models
from estimation.sensors import COMPONENTS
from planner.problem.derived import derive
from planner.problem.geometry import FreeSpace
from planner.problem.tables import ScenarioError, Table, read_toml

__all__ = [
    "MAX_HORIZON_STEPS",
    "MAX_VEHICLES",
    "MEASUREMENT_KINDS",
    "MIN_VEHICLES",
    "PRESETS",
    "Beacon",
    "Link",
    "Noise",
    "Scenario",
    "ScenarioError",
    "Sensors",
    "Vehicle",
    "check_deadline",
    "check_geometry",
    "check_noise",
    "load_scenario",
    "scenario_from_dict",
]

#: Measurement names a scenario may list: the sensor components of :mod:`estimation.sensors`.
MEASUREMENT_KINDS = tuple(COMPONENTS)
#: Team sizes a scenario may have.  The team size is declared here and read from
#: array shapes everywhere else (:mod:`estimation.layout`).
MIN_VEHICLES, MAX_VEHICLES = 2, 8
#: Most steps ``horizon / dt`` a scenario may have: every trajectory, rollout and
#: Monte Carlo run holds arrays of this length (the thesis has 1400).
MAX_HORIZON_STEPS = 100_000


@dataclass(frozen=True)
class Noise:
    """Sensor noise standard deviations.

    Attributes
    ----------
    sigma_speed : float
        Speed odometry noise [m/s].
    sigma_turn_rate : float
        Turn-rate odometry noise [rad/s].
    sigma_range : float
        Inter-vehicle range noise [m].
    sigma_bearing : float
        Relative bearing noise [rad].
    sigma_compass : float
        Compass (absolute heading) noise [rad], when ``measurements`` lists ``"compass"``.
    sigma_relative_heading : float
        Relative heading noise [rad], when ``measurements`` lists ``"relative_heading"``.
    sigma_climb_rate : float
        Climb-rate odometry noise of an airplane [m/s].
    sigma_altimeter : float
        Barometric altimeter noise [m], when ``measurements`` lists ``"altimeter"``.
    """

    sigma_speed: float = 0.5
    sigma_turn_rate: float = 0.003
    sigma_range: float = 1.0
    sigma_bearing: float = 0.01
    sigma_compass: float = 0.01
    sigma_relative_heading: float = 0.01
    sigma_climb_rate: float = 0.1
    sigma_altimeter: float = 2.0

    def control_cov(self, n_vehicles: int | models.Team) -> np.ndarray:
        """Odometry covariance Σu, diagonal, one σ² per control.

        For N unicycles ``diag(σv², σω², …, σv², σω²)``, shape (2N, 2N); for a
        :class:`~estimation.models.Team`, each control's sigma is the ``[noise]``
        key its model names (:attr:`~estimation.models.VehicleModel.noise_keys`).
        """
        if isinstance(n_vehicles, models.Team):
            return np.diag([getattr(self, k) ** 2 for k in n_vehicles.noise_keys()])
        return np.diag([self.sigma_speed**2, self.sigma_turn_rate**2] * n_vehicles)


@dataclass(frozen=True)
class Sensors:
    """Which inter-vehicle measurements are taken and up to what distance.

    Attributes
    ----------
    measurements : tuple of str
        ``("range",)`` or ``("range", "bearing")``.
    max_range : float
        Measurements are taken only while the true distance is ≤ this [m].
    """

    measurements: tuple[str, ...] = ("range",)
    max_range: float = 1.0e9

    @property
    def use_bearing(self) -> bool:
        """True when relative bearings are measured besides the range."""
        return "bearing" in self.measurements


@dataclass(frozen=True)
class Vehicle:
    """One vehicle: its model, start state and goal position.

    Attributes
    ----------
    start : tuple of float
        Start state in its model's order: ``(x, y, θ)`` [m, m, rad] for the
        unicycle, ``(x, y, z, ψ)`` [m, m, m, rad] for the ``dubins-airplane``.
    goal : tuple of float
        Goal position: ``(x, y)`` [m], or ``(x, y, z)`` for a model with an altitude.
    model : str
        Registered vehicle model (``estimation.models``), default ``"unicycle"``.
    altitude : float
        Known, fixed altitude of a vehicle whose model has none (a ground
        vehicle) [m], the z of its 3-D ranges; default 0.
    """

    start: tuple[float, ...]
    goal: tuple[float, ...]
    model: str = "unicycle"
    altitude: float = 0.0


@dataclass(frozen=True)
class Link:
    """A pair of vehicles that measures range (and bearing, when listed) between them.

    Attributes
    ----------
    pair : (int, int)
        0-based vehicle indices, stored in increasing order (``(1, 0)`` becomes ``(0, 1)``);
        the file's ``pair = [i, j]`` is 1-based.
    max_range : float or None
        The pair measures while its distance is ≤ this [m]; ``None``: ``[sensors] max_range``.
    """

    pair: tuple[int, int]
    max_range: float | None = None

    def __post_init__(self) -> None:
        p = self.pair
        if isinstance(p, tuple | list) and len(p) == 2 and all(_is_int(i) for i in p):
            object.__setattr__(self, "pair", (int(min(p)), int(max(p))))


@dataclass(frozen=True)
class Beacon:
    """A beacon at a known position whose range every vehicle measures while near it.

    Attributes
    ----------
    position : (float, float) or (float, float, float)
        ``(x [m], y [m])`` or ``(x, y, z)`` (z default 0).
    max_range : float
        A vehicle hears the beacon while within this (3-D) distance [m].
    sigma_range : float
        Range noise standard deviation [m].
    """

    position: tuple[float, ...]
    max_range: float
    sigma_range: float


def _is_int(value: Any) -> bool:
    return isinstance(value, int | np.integer) and not isinstance(value, bool)


def _check_vehicle(t: Table, v: Vehicle) -> None:
    """A vehicle's model is registered and its start and goal have that model's sizes."""
    try:
        model = models.model_class(v.model) if isinstance(v.model, str) else None
    except ValueError as err:
        raise t.fail("model", str(err)) from None
    if model is None:
        raise t.fail("model", f"expected a vehicle model name, got {v.model!r}")
    names = ", ".join(model.state_names)
    if len(v.start) != model.state_dim():
        raise t.fail(
            "start",
            f"expected {model.state_dim()} numbers [{names}] for a {model.name}, "
            f"got {len(v.start)}",
        )
    pos = len(model.position)
    if len(v.goal) != pos:
        want = "[x, y, z]" if pos == 3 else "[x, y]"
        raise t.fail("goal", f"expected {pos} numbers {want} for a {model.name}, got {len(v.goal)}")
    if pos == 3 and v.altitude != 0.0:
        raise t.fail(
            "altitude", f"a {model.name} has its altitude in its state (start z), not a key"
        )


@dataclass(frozen=True)
class Scenario:
    """A complete, validated planning and estimation problem for 2 to 8 vehicles.

    Attributes
    ----------
    name : str
        Identifier written to the outputs.
    dt : float
        Time step of simulation and filter [s].
    horizon : float
        Deadline by which both vehicles must arrive [s].
    speed : float
        Common vehicle speed [m/s].
    max_turn_rate : float
        Turn-rate limit [rad/s]; Dubins turning radius = speed / max_turn_rate.
    goal_tolerance : float
        A vehicle has reached its goal within this distance [m].
    min_separation : float
        Vehicles must stay at least this far apart [m].
    noise : Noise
        Odometry and measurement noise.
    sensors : Sensors
        Measurement set and maximum range.
    vehicles : tuple of Vehicle
        :data:`MIN_VEHICLES` to :data:`MAX_VEHICLES` vehicles.
    links : tuple of Link
        Pairs that measure range; ``()`` means every pair up to ``sensors.max_range``
        (see :meth:`range_links`).
    beacons : tuple of Beacon
        Beacons at known positions (default none).
    workspace : tuple of tuple
        ``((xmin, xmax), (ymin, ymax))`` [m].
    obstacles : tuple
        Polygons, each a tuple of ``(x, y)`` vertices [m].
    initial_cov : tuple or None
        Diagonal of the initial estimate covariance (one value per state entry:
        3 per unicycle [m², m², rad²], 4 per airplane [m², m², m², rad²]);
        ``None`` means the initial state is known exactly.
    max_pitch : float
        Pitch limit γ_max of the airplanes [rad]: ``|ż| ≤ speed · sin γ_max``.
    altitude_range : (float, float)
        ``[zmin, zmax]`` of the workspace for the airplanes [m] (``workspace.z``).
    obstacle_heights : tuple
        Per obstacle, ``None`` (an infinitely tall wall) or ``(zlo, zhi)`` [m]: a
        prism over its polygon (``[[obstacles]] z``); ``()``: every obstacle a wall.
    filter_kind : str
        The registered filter every engine runs (``[filter] kind``, default ``"ekf"``).
    planners : dict
        Per-planner parameter tables, keyed by planner name.
    source : str
        File path or ``preset:<name>``; used in error messages.
    """

    name: str = "thesis"
    dt: float = 0.1
    horizon: float = 140.0
    speed: float = 30.0
    max_turn_rate: float = 0.15
    goal_tolerance: float = 50.0
    min_separation: float = 20.0
    noise: Noise = field(default_factory=Noise)
    sensors: Sensors = field(default_factory=Sensors)
    vehicles: tuple[Vehicle, ...] = (
        Vehicle((0.0, 0.0, 0.0), (4000.0, 0.0)),
        Vehicle((0.0, 300.0, 0.0), (4000.0, 300.0)),
    )
    workspace: tuple[tuple[float, float], tuple[float, float]] = (
        (-500.0, 4500.0),
        (-1000.0, 1300.0),
    )
    obstacles: tuple[tuple[tuple[float, float], ...], ...] = ()
    initial_cov: tuple[float, ...] | None = None
    planners: dict[str, dict[str, Any]] = field(default_factory=dict)
    filter_kind: str = "ekf"
    source: str = "preset:thesis"
    links: tuple[Link, ...] = ()
    beacons: tuple[Beacon, ...] = ()
    max_pitch: float = float(np.deg2rad(20.0))
    altitude_range: tuple[float, float] = (0.0, 3000.0)
    obstacle_heights: tuple[tuple[float, float] | None, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "vehicles", tuple(self.vehicles))
        object.__setattr__(self, "links", tuple(self.links))
        object.__setattr__(self, "beacons", tuple(self.beacons))
        object.__setattr__(self, "obstacle_heights", tuple(self.obstacle_heights))
        where = Table({}, self.source)
        n = len(self.vehicles)
        if not MIN_VEHICLES <= n <= MAX_VEHICLES:
            raise where.fail(
                "vehicles",
                f"expected {MIN_VEHICLES} to {MAX_VEHICLES} [[vehicles]] tables, got {n}",
            )
        for i, v in enumerate(self.vehicles):
            _check_vehicle(Table({}, self.source, f"vehicles[{i}]"), v)
        if self.obstacle_heights and len(self.obstacle_heights) != len(self.obstacles):
            raise where.fail(
                "obstacles",
                f"expected one height range per obstacle ({len(self.obstacles)}), "
                f"got {len(self.obstacle_heights)}",
            )
        dim = self.team.state_dim
        cov = self.initial_cov
        if cov is not None and len(cov) != dim:
            sizes = "+".join(str(m.state_dim()) for m in self.team.models)
            raise where.fail(
                "initial_cov",
                f"expected {dim} variances (one per state entry, {sizes}), got {len(cov)}",
            )
        seen: dict[tuple[int, int], int] = {}
        for what, items, cls in (("links", self.links, Link), ("beacons", self.beacons, Beacon)):
            for k, item in enumerate(items):
                if not isinstance(item, cls):
                    raise where.fail(
                        f"{what}[{k}]", f"expected a {cls.__name__}, got {type(item).__name__}"
                    )
        for k, link in enumerate(self.links):
            t = Table({"max_range": link.max_range}, self.source, f"links[{k}]")
            p = link.pair
            if not (isinstance(p, tuple) and len(p) == 2 and all(_is_int(i) for i in p)):
                raise t.fail("pair", f"expected two vehicle numbers, got {p!r}")
            missing = [i + 1 for i in p if not 0 <= i < n]
            if missing:
                raise t.fail(
                    "pair", f"vehicle {missing[0]} does not exist (the scenario has {n} vehicles)"
                )
            if p[0] == p[1]:
                raise t.fail("pair", f"expected two different vehicles, got {p[0] + 1} twice")
            if p in seen:
                raise t.fail(
                    "pair",
                    f"vehicles {p[0] + 1} and {p[1] + 1} are already linked by links[{seen[p]}]",
                )
            seen[p] = k
            if link.max_range is not None:
                t.number("max_range", 0.0, positive=True)
        for k, beacon in enumerate(self.beacons):
            t = Table(
                {"max_range": beacon.max_range, "sigma_range": beacon.sigma_range},
                self.source,
                f"beacons[{k}]",
            )
            p = list(beacon.position)
            t.vector_value(p, "position", 3 if len(p) == 3 else 2)
            t.number("max_range", 0.0, positive=True)
            t.sigma("sigma_range", 0.0)

    def range_links(self) -> tuple[Link, ...]:
        """The links with every default resolved: ``()`` gives every pair ``(i, j)``, ``i < j``.

        Each returned link has a number for ``max_range`` (``sensors.max_range``
        where the link gave none).
        """
        links = self.links or tuple(Link(p) for p in FreeSpace.pairs(self.n_vehicles))
        reach = self.sensors.max_range
        return tuple(Link(k.pair, reach if k.max_range is None else k.max_range) for k in links)

    @property
    def turning_radius(self) -> float:
        """Minimum Dubins turning radius = speed / max_turn_rate [m]."""
        return self.speed / self.max_turn_rate

    @property
    def horizon_steps(self) -> int:
        """Number of steps in the horizon, ``round(horizon / dt)``."""
        return int(round(self.horizon / self.dt))

    @property
    def n_vehicles(self) -> int:
        """Number of vehicles N."""
        return len(self.vehicles)

    @property
    def team(self) -> models.Team:
        """The vehicles' models and known altitudes, in order (:class:`estimation.models.Team`)."""
        return models.Team(
            tuple(models.model_class(v.model) for v in self.vehicles),
            tuple(v.altitude for v in self.vehicles),
        )

    @property
    def is_planar(self) -> bool:
        """Every vehicle is a unicycle (the team the planners handle today)."""
        return all(v.model == "unicycle" for v in self.vehicles)

    @property
    def start_state(self) -> np.ndarray:
        """Joint start state, the vehicles' start blocks in order, shape (n,)."""
        return np.concatenate([np.asarray(v.start, dtype=float) for v in self.vehicles])

    @property
    def goals(self) -> np.ndarray:
        """Horizontal goal positions ``(x, y)``, shape (N, 2) [m]."""
        return np.array([v.goal[:2] for v in self.vehicles], dtype=float)

    def goal_points(self) -> np.ndarray:
        """Goal points in 3-D, shape (N, 3) [m]: a ground vehicle's at its known altitude."""
        return np.array(
            [(*v.goal[:2], v.goal[2] if len(v.goal) > 2 else v.altitude) for v in self.vehicles]
        )

    def control_limits(self, i: int, v: np.ndarray) -> np.ndarray:
        """Vehicle ``i``'s largest ``|u_j|`` per control at horizontal speeds ``v`` [m/s].

        Its model's :meth:`~estimation.models.VehicleModel.control_limits` with the
        scenario's speed, turn-rate limit and the model's ``limit_keys`` (e.g.
        ``max_pitch``), shape ``v.shape + (q,)``.
        """
        model = models.model_class(self.vehicles[i].model)
        limits = {k: float(getattr(self, k)) for k in model.limit_keys}
        return model.control_limits(v, self.speed, self.max_turn_rate, **limits)

    def initial_covariance(self) -> np.ndarray:
        """Initial estimate covariance P0, shape (n, n); zeros when the start is known."""
        if self.initial_cov is None:
            n = self.team.state_dim
            return np.zeros((n, n))
        return np.diag(np.asarray(self.initial_cov, dtype=float))

    def planner_params(self, planner: str) -> dict[str, Any]:
        """The ``[planners.<name>]`` table for ``planner`` (empty if absent)."""
        return dict(self.planners.get(planner, {}))


# --------------------------------------------------------------------------- reading
# One reader per table of the file; each returns the value of one Scenario field
# (or, for the top level, the scalar fields).  Allowed keys come from the
# dataclasses, so a field and its key are declared once.

_SCALARS = ("dt", "horizon", "speed", "max_turn_rate", "goal_tolerance", "min_separation")
_TABLES = (
    "noise",
    "sensors",
    "vehicles",
    "links",
    "beacons",
    "workspace",
    "obstacles",
    "initial_cov",
    "planners",
    "filter",
)
_TOP_KEYS = ("name", *_SCALARS, "max_pitch", *_TABLES)


def _field_names(cls: type) -> tuple[str, ...]:
    return tuple(f.name for f in fields(cls))


def read_top(top: Table) -> dict[str, Any]:
    """``name`` and the scalars (clock, speed, limits) of the top-level table."""
    default = Scenario()
    source = top.source
    name = top.data.get("name", "custom" if source.startswith("preset:") else Path(source).stem)
    if not isinstance(name, str) or not name:
        raise top.fail("name", f"expected a non-empty string, got {name!r}")
    out: dict[str, Any] = {"name": name}
    for key in _SCALARS:
        nonneg = key == "min_separation"
        out[key] = top.number(key, getattr(default, key), positive=not nonneg, nonnegative=nonneg)
    dt, horizon = out["dt"], out["horizon"]
    if dt >= horizon:
        raise top.fail("dt", f"expected dt < horizon ({horizon}), got {dt}")
    steps = horizon / dt
    # Every trajectory and Monte Carlo run holds arrays of this many steps.
    if steps > MAX_HORIZON_STEPS:
        raise top.fail(
            "dt",
            f"expected at most {MAX_HORIZON_STEPS} steps in the horizon, got horizon / dt = "
            f"{horizon:g} s / {dt:g} s = {steps:.4g} steps; use a larger dt",
        )
    if abs(steps - round(steps)) > 1e-6 * steps:
        raise top.fail("horizon", f"expected a whole number of dt steps, got {steps:.6g}")
    out["max_pitch"] = top.number("max_pitch", default.max_pitch, positive=True)
    if not out["max_pitch"] < math.pi / 2:
        raise top.fail(
            "max_pitch", f"expected a pitch limit in (0, π/2) [rad], got {out['max_pitch']!r}"
        )
    # One step must not jump across a goal disk: goals are checked at the samples.
    # (speed = 1e6 flew the 4000 m leg in one step, and the covariance of a single
    # step of odometry is singular: the NEES failed with "Singular matrix".)
    step = out["speed"] * dt
    if step > out["goal_tolerance"]:
        raise top.fail(
            "speed",
            f"expected speed × dt ≤ goal_tolerance ({out['goal_tolerance']:g} m), got "
            f"{out['speed']:g} m/s × {dt:g} s = {step:.4g} m per step; a vehicle would step "
            f"over its goal disk (speed ≤ {out['goal_tolerance'] / dt:.4g} m/s at this dt)",
        )
    return out


def read_noise(table: Table) -> Noise:
    """``[noise]``: every standard deviation a positive finite number."""
    default = Noise()
    return Noise(**{k: table.sigma(k, getattr(default, k)) for k in _field_names(Noise)})


def read_sensors(table: Table) -> Sensors:
    """``[sensors]``: ``measurements`` is ``["range"]`` or ``["range", "bearing"]``."""
    default = Sensors()
    meas = table.data.get("measurements", list(default.measurements))
    if (
        not isinstance(meas, list)
        or not all(isinstance(m, str) for m in meas)
        or "range" not in meas
        or any(m not in MEASUREMENT_KINDS for m in meas)
        or len(set(meas)) != len(meas)
    ):
        raise table.fail(
            "measurements",
            f'expected "range" and any of {", ".join(MEASUREMENT_KINDS[1:])}, each once, '
            f"got {meas!r}",
        )
    return Sensors(
        measurements=tuple(m for m in MEASUREMENT_KINDS if m in meas),
        max_range=table.number("max_range", default.max_range, positive=True),
    )


def read_vehicles(top: Table) -> tuple[Vehicle, ...]:
    """``[[vehicles]]``: 2 to 8 tables, each with a start pose and a goal."""
    if "vehicles" not in top:
        return Scenario().vehicles
    tables = top.tables("vehicles", _field_names(Vehicle))
    if not MIN_VEHICLES <= len(tables) <= MAX_VEHICLES:
        raise top.fail(
            "vehicles",
            f"expected {MIN_VEHICLES} to {MAX_VEHICLES} [[vehicles]] tables, got {len(tables)}",
        )
    out = []
    for v in tables:
        name = v.string("model", "unicycle", models.model_names())
        model = models.model_class(name)
        if "altitude" in v and len(model.position) == 3:
            raise v.fail("altitude", f"a {name} has its altitude in its state (start z), not a key")
        out.append(
            Vehicle(
                start=v.vector_value(v.require("start"), "start", model.state_dim()),
                goal=v.vector_value(v.require("goal"), "goal", len(model.position)),
                model=name,
                altitude=v.number("altitude", 0.0) if "altitude" in v else 0.0,
            )
        )
    return tuple(out)


def read_links(top: Table) -> tuple[Link, ...]:
    """``[[links]]``: ``pair = [i, j]`` (1-based vehicle numbers), optional ``max_range`` [m].

    Absent: ``()``, every pair.  The vehicles, duplicates and ranges are checked by
    :class:`Scenario`.
    """
    if "links" in top and top.data["links"] == []:
        raise top.fail("links", "expected at least one [[links]] table (omit it for every pair)")
    out = []
    for t in top.tables("links", _field_names(Link)):
        pair = t.vector_value(t.require("pair"), "pair", 2)
        if not all(float(p).is_integer() for p in pair):
            raise t.fail("pair", f"expected two vehicle numbers (1-based), got {list(pair)}")
        reach = t.number("max_range", math.nan) if "max_range" in t else None
        out.append(Link((int(pair[0]) - 1, int(pair[1]) - 1), reach))
    return tuple(out)


def read_beacons(top: Table) -> tuple[Beacon, ...]:
    """``[[beacons]]``: ``position = [x, y]``, ``max_range``, ``sigma_range`` [m], all required."""
    out = []
    for t in top.tables("beacons", _field_names(Beacon)):
        for key in _field_names(Beacon):
            t.require(key)
        out.append(
            Beacon(
                position=t.vector("position", (), _beacon_length(t)),
                max_range=t.number("max_range", math.nan),
                sigma_range=t.sigma("sigma_range", math.nan),
            )
        )
    return tuple(out)


def _beacon_length(t: Table) -> int:
    """A beacon position has 2 numbers ``[x, y]`` or 3 ``[x, y, z]``."""
    p = t.data.get("position")
    return 3 if isinstance(p, list) and len(p) == 3 else 2


def read_workspace(table: Table) -> tuple[tuple[float, float], ...]:
    """``[workspace]``: ``x``, ``y`` and (airplanes) ``z`` as ``[min, max]`` [m], min < max.

    Returns the x and y bounds, then the z bounds.
    """
    bounds = []
    default = Scenario()
    for axis, d in zip(("x", "y", "z"), (*default.workspace, default.altitude_range), strict=True):
        lo, hi = table.vector(axis, d, 2)
        if lo >= hi:
            raise table.fail(axis, f"expected [min, max] with min < max, got {[lo, hi]}")
        bounds.append((lo, hi))
    return tuple(bounds)


def read_obstacle_heights(top: Table) -> tuple[tuple[float, float] | None, ...]:
    """``[[obstacles]] z = [lo, hi]`` [m] of each obstacle (a prism); ``None``: a wall."""
    out: list[tuple[float, float] | None] = []
    for ob in top.tables("obstacles", ("polygon", "z")):
        if "z" not in ob:
            out.append(None)
            continue
        lo, hi = ob.vector("z", (), 2)
        if lo >= hi:
            raise ob.fail("z", f"expected [lo, hi] with lo < hi, got {[lo, hi]}")
        out.append((lo, hi))
    return tuple(out) if any(h is not None for h in out) else ()


def read_obstacles(top: Table) -> tuple[tuple[tuple[float, float], ...], ...]:
    """``[[obstacles]]``: each a simple polygon of at least 3 ``[x, y]`` vertices [m]."""
    from shapely.geometry import Polygon

    polygons = []
    for ob in top.tables("obstacles", ("polygon", "z")):
        poly = ob.data.get("polygon")
        if not isinstance(poly, list) or len(poly) < 3:
            raise ob.fail("polygon", f"expected at least 3 [x, y] vertices, got {poly!r}")
        verts = tuple(ob.vector_value(p, f"polygon[{j}]", 2) for j, p in enumerate(poly))
        shape = Polygon(verts)
        if not shape.is_valid or shape.area <= 0:
            raise ob.fail("polygon", "expected a simple polygon with positive area")
        polygons.append(verts)
    return tuple(polygons)


def read_initial_cov(top: Table, vehicles: tuple[Vehicle, ...]) -> tuple[float, ...] | None:
    """``initial_cov``: the diagonal of P0, one non-negative variance per state entry."""
    if "initial_cov" not in top:
        return None
    n = sum(models.model_class(v.model).state_dim() for v in vehicles)
    cov = top.vector("initial_cov", (), n)
    if any(c < 0 for c in cov):
        raise top.fail("initial_cov", f"expected {n} non-negative variances, got {list(cov)}")
    return cov


def read_planners(top: Table) -> dict[str, dict[str, Any]]:
    """``[planners.<name>]`` tables, kept raw: the registry reads each with its planner's params."""
    planners = top.data.get("planners", {})
    if not isinstance(planners, dict) or not all(isinstance(v, dict) for v in planners.values()):
        raise top.fail("planners", "expected [planners.<name>] tables")
    return {k: dict(v) for k, v in planners.items()}


def read_filter(table: Table) -> str:
    """``[filter] kind``: a registered filter (:mod:`estimation.filters`), default ``"ekf"``."""
    return table.string("kind", filters.DEFAULT, filters.filter_names())


def scenario_from_dict(data: dict[str, Any], source: str) -> Scenario:
    """Build and validate a :class:`Scenario` from a parsed TOML mapping.

    Missing keys take the defaults of :class:`Scenario`; unknown keys, wrong types,
    non-finite or out-of-range values raise :class:`ScenarioError`.
    """
    top = Table.of(data, source, "", _TOP_KEYS)
    vehicles = read_vehicles(top)
    x, y, z = read_workspace(top.table("workspace", ("x", "y", "z")))
    scenario = Scenario(
        **read_top(top),
        noise=read_noise(top.table("noise", _field_names(Noise))),
        sensors=read_sensors(top.table("sensors", _field_names(Sensors))),
        vehicles=vehicles,
        links=read_links(top),
        beacons=read_beacons(top),
        workspace=(x, y),
        altitude_range=z,
        obstacles=read_obstacles(top),
        obstacle_heights=read_obstacle_heights(top),
        initial_cov=read_initial_cov(top, vehicles),
        planners=read_planners(top),
        filter_kind=read_filter(top.table("filter", ("kind",))),
        source=source,
    )
    check_geometry(scenario)
    check_deadline(scenario)
    check_noise(scenario)
    from planner.problem.filtering import check_workload  # it builds on this module

    check_workload(scenario)
    return scenario


def check_geometry(scenario: Scenario) -> None:
    """Starts, goals and beacons in free space; starts apart; goal disks that allow separation.

    The rule is :class:`~planner.problem.geometry.FreeSpace`'s: a point on an
    obstacle's boundary is inside it (an airplane's point in 3-D: above or below a
    prism's heights it is free; a ground vehicle's against the footprint); a point on
    the workspace bounds is inside the workspace; starts exactly ``min_separation``
    apart are fine.  A beacon may lie outside the workspace (on a shore) but not
    inside an obstacle.  Two vehicles
    can end inside their goal disks (radius ``goal_tolerance``) at once only if the
    farthest points of the disks are more than ``min_separation`` apart,
    ``‖g_j − g_i‖ + 2 goal_tolerance > min_separation`` (at equality the only
    solution is the two far boundary points, which no planner can aim for).

    Raises
    ------
    ScenarioError
        Naming the first offending key.
    """
    r = Table({}, scenario.source)
    free = derive(scenario).free
    zlo, zhi = scenario.altitude_range
    for i, v in enumerate(scenario.vehicles):
        for what, p in (("start", v.start), ("goal", v.goal)):
            key = f"vehicles[{i}].{what}"
            xy = p[:2]
            where = f"({xy[0]:g}, {xy[1]:g})"
            if not free.in_workspace(np.asarray(xy)):
                raise r.fail(key, f"{where} is outside the workspace")
            flies = len(models.model_class(v.model).position) == 3
            if flies and not zlo <= p[2] <= zhi:
                raise r.fail(key, f"z = {p[2]:g} m is outside workspace.z [{zlo:g}, {zhi:g}]")
            # an airplane's point is checked in 3-D (above or below a prism is free),
            # a ground vehicle's against the obstacle's footprint
            point = np.asarray(p[:3] if flies else xy, dtype=float)
            if flies:
                where = f"({xy[0]:g}, {xy[1]:g}, {p[2]:g})"
            hits = np.flatnonzero(free.obstacle_contacts(point))
            if len(hits):
                raise r.fail(key, f"{where} is inside obstacles[{hits[0]}]")
    starts = np.array([v.start[:2] for v in scenario.vehicles], dtype=float)
    for (i, j), gap in zip(free.pairs(len(starts)), free.separations(starts), strict=True):
        if gap < free.min_separation:
            raise r.fail(
                "vehicles",
                f"starts of vehicles {i + 1} and {j + 1} are {gap:g} m apart, closer than "
                f"min_separation {free.min_separation:g} m",
            )
    reach = 2 * scenario.goal_tolerance
    for (i, j), gap in zip(free.pairs(len(starts)), free.separations(scenario.goals), strict=True):
        if gap + reach <= free.min_separation:
            raise r.fail(
                f"vehicles[{j}].goal",
                f"the goals of vehicles {i + 1} and {j + 1} are {gap:g} m apart: with "
                f"goal_tolerance {scenario.goal_tolerance:g} m no two points of their goal disks "
                f"are more than min_separation {free.min_separation:g} m apart, so they cannot "
                "both arrive",
            )
    for k, beacon in enumerate(scenario.beacons):
        hits = np.flatnonzero(free.obstacle_contacts(np.asarray(beacon.position)))
        if len(hits):
            x, y = beacon.position
            raise r.fail(f"beacons[{k}].position", f"({x:g}, {y:g}) is inside obstacles[{hits[0]}]")


def noise_limits(scenario: Scenario) -> list[tuple[str, float, float, str]]:
    """Every noise level and initial variance with its physical limit: ``(key, value, limit, why)``.

    The limits keep the EKF's linearisation meaningful, and so its covariance
    finite, over the whole horizon ``T`` at the step ``dt``.  With ``D`` the
    workspace diagonal [m]:

    * a white odometry noise σ drifts by ``σ √(dt T)`` over the horizon: the
      heading drift of ``sigma_turn_rate`` at most π rad, the position drift of
      ``sigma_speed`` at most ``D``;
    * a measurement noise beyond the scale of what it measures measures nothing:
      ``sigma_bearing`` at most π rad, every range sigma (``noise.sigma_range`` and
      each beacon's) at most ``D``;
    * ``initial_cov``: a heading variance at most π² rad², a position variance at
      most ``D²``.
    """
    span = math.hypot(*(hi - lo for lo, hi in scenario.workspace))
    root = math.sqrt(scenario.dt * scenario.horizon)
    noise = scenario.noise
    drift = f"the drift over the horizon, sigma × √(dt × horizon) = sigma × {root:.4g} s,"
    out = [
        ("noise.sigma_speed", noise.sigma_speed, span / root,
         f"{drift} stays within the workspace diagonal {span:.4g} m"),
        ("noise.sigma_turn_rate", noise.sigma_turn_rate, math.pi / root,
         f"{drift} stays within π rad"),
        ("noise.sigma_range", noise.sigma_range, span,
         f"a range noise beyond the workspace diagonal {span:.4g} m measures nothing"),
        ("noise.sigma_bearing", noise.sigma_bearing, math.pi,
         "a bearing noise beyond π rad measures nothing"),
    ]  # fmt: skip
    if not scenario.is_planar:
        height = scenario.altitude_range[1] - scenario.altitude_range[0]
        out += [
            ("noise.sigma_climb_rate", noise.sigma_climb_rate, height / root,
             f"{drift} stays within the workspace height {height:.4g} m"),
            ("noise.sigma_altimeter", noise.sigma_altimeter, height,
             f"an altimeter noise beyond the workspace height {height:.4g} m measures nothing"),
        ]  # fmt: skip
    out += [
        (f"beacons[{k}].sigma_range", b.sigma_range, span,
         f"a range noise beyond the workspace diagonal {span:.4g} m measures nothing")
        for k, b in enumerate(scenario.beacons)
    ]  # fmt: skip
    angles = scenario.team.angle_mask()
    for i, var in enumerate(scenario.initial_cov or ()):
        heading = bool(angles[i])
        out.append(
            (f"initial_cov[{i}]", var, math.pi**2 if heading else span**2,
             "a heading variance within π² rad²" if heading
             else f"a position variance within the workspace diagonal squared, ({span:.4g} m)²")
        )  # fmt: skip
    return out


def check_noise(scenario: Scenario) -> None:
    """Every noise level and initial variance within its physical limit (:func:`noise_limits`).

    Beyond them the EKF's linearisation is broken (σω = 1e150 predicted an RMSE of
    6e153 m; σv = 1e150 and initial_cov = 1e308 made the NEES fail after planning).

    Raises
    ------
    ScenarioError
        Naming the first key beyond its limit, the limit and why.
    """
    for key, value, limit, why in noise_limits(scenario):
        if value > limit:
            raise Table({}, scenario.source).fail(
                key, f"expected at most {limit:.4g} ({why}), got {value!r}"
            )


def check_deadline(scenario: Scenario) -> None:
    """Every vehicle can reach its goal disk by the horizon, flying straight at full speed.

    No path is shorter than the straight line, so a vehicle needs at least
    ``(‖goal − start‖ − goal_tolerance) / speed`` seconds; more than ``horizon``
    means no planner can meet the deadline.

    Raises
    ------
    ScenarioError
        Naming ``horizon`` and the first vehicle that cannot make it.
    """
    starts = np.array([v.start[:2] for v in scenario.vehicles], dtype=float)
    gaps = np.hypot(*(scenario.goals - starts).T)  # horizontal: speed is the horizontal speed
    for i, gap in enumerate(gaps):
        need = max(gap - scenario.goal_tolerance, 0.0) / scenario.speed
        if need > scenario.horizon:
            raise Table({}, scenario.source).fail(
                "horizon",
                f"vehicle {i + 1} needs at least ({gap:g} m − goal_tolerance "
                f"{scenario.goal_tolerance:g} m) / speed {scenario.speed:g} m/s = {need:.4g} s "
                f"to reach its goal disk, more than the horizon {scenario.horizon:g} s",
            )


def load_scenario(spec: str | Path) -> Scenario:
    """Load a scenario from a TOML file path or a preset name (see :data:`PRESETS`).

    Raises
    ------
    ScenarioError
        For an unknown preset, an unreadable file, a file that is not UTF-8 text,
        invalid TOML or any invalid value.
    """
    spec_str = str(spec)
    if spec_str in PRESETS:
        return PRESETS[spec_str]()
    path = Path(spec_str)
    if not path.exists():
        raise ScenarioError(
            f"{spec_str}: no such scenario file or preset (presets: {', '.join(PRESETS)})"
        )
    if not path.is_file():  # a directory, or a device such as /dev/zero that never ends
        raise ScenarioError(f"{spec_str}: not a regular file")
    data = read_toml(path, spec_str)
    return scenario_from_dict(data, spec_str)


def _thesis() -> Scenario:
    """Thesis §4.1: starts [0,0] and [0,300], goals [4000,0] and [4000,300], 30 m/s."""
    return Scenario(name="thesis", source="preset:thesis")


def _thesis_heading() -> Scenario:
    """Thesis §4.5: vehicle 2 starts at [0,275], heading at its goal [4000,300]."""
    heading = math.atan2(300.0 - 275.0, 4000.0)
    return Scenario(
        name="thesis-heading",
        source="preset:thesis-heading",
        vehicles=(
            Vehicle((0.0, 0.0, 0.0), (4000.0, 0.0)),
            Vehicle((0.0, 275.0, heading), (4000.0, 300.0)),
        ),
    )


PRESETS = {"thesis": _thesis, "thesis-heading": _thesis_heading}
