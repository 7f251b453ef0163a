"""Scenario: the problem two vehicles must solve, its TOML file format and built-in presets.

A scenario fixes the clock (``dt``, ``horizon``), the vehicles' shared speed and
turn-rate limit, the sensor noise, the measurement set, the starts and goals, the
workspace and the obstacles.  Everything is validated once, here; the rest of the
package trusts a :class:`Scenario`.

Every bad value raises :class:`ScenarioError` whose message names the source (file
or preset) and the dotted key, e.g.
``my.toml: noise.sigma_range: expected a positive finite number, got -1.0``.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from estimation.layout import STATE_PER_VEHICLE, join_state, state_dim
from estimation.sensors import COMPONENTS
from planner.problem.geometry import FreeSpace
from planner.problem.tables import ScenarioError, Table

__all__ = [
    "MEASUREMENT_KINDS",
    "PRESETS",
    "TEAM_SIZE",
    "Noise",
    "Scenario",
    "ScenarioError",
    "Sensors",
    "Vehicle",
    "check_geometry",
    "load_scenario",
    "scenario_from_dict",
]

#: Measurement names a scenario may list: the sensor components of :mod:`estimation.sensors`.
MEASUREMENT_KINDS = tuple(COMPONENTS)
#: Vehicles in a scenario.  Declared here, and read from array shapes everywhere
#: else (:mod:`estimation.layout`); the OMPL space is the other place a team size
#: other than two has to be supported.
TEAM_SIZE = 2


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
    """

    sigma_speed: float = 0.5
    sigma_turn_rate: float = 0.003
    sigma_range: float = 1.0
    sigma_bearing: float = 0.01

    def control_cov(self, n_vehicles: int = TEAM_SIZE) -> np.ndarray:
        """Odometry covariance Σu = diag(σv², σω², …, σv², σω²), shape (2N, 2N)."""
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
    """Start pose ``(x [m], y [m], heading [rad])`` and goal position ``(x [m], y [m])``."""

    start: tuple[float, float, float]
    goal: tuple[float, float]


@dataclass(frozen=True)
class Scenario:
    """A complete, validated two-vehicle planning and estimation problem.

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
        Exactly :data:`TEAM_SIZE` vehicles.
    workspace : tuple of tuple
        ``((xmin, xmax), (ymin, ymax))`` [m].
    obstacles : tuple
        Polygons, each a tuple of ``(x, y)`` vertices [m].
    initial_cov : tuple or None
        Diagonal of the initial estimate covariance (3 values per vehicle,
        [m², m², rad², ...]);
        ``None`` means the initial state is known exactly.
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
    source: str = "preset:thesis"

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
    def start_state(self) -> np.ndarray:
        """Joint start state ``[x1, y1, θ1, …, xN, yN, θN]``, shape (3N,)."""
        return join_state(np.array([v.start for v in self.vehicles], dtype=float))

    @property
    def goals(self) -> np.ndarray:
        """Goal positions, shape (N, 2) [m]."""
        return np.array([v.goal for v in self.vehicles], dtype=float)

    def initial_covariance(self) -> np.ndarray:
        """Initial estimate covariance P0, shape (3N, 3N); zeros when the start is known."""
        if self.initial_cov is None:
            n = state_dim(self.n_vehicles)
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
_TABLES = ("noise", "sensors", "vehicles", "workspace", "obstacles", "initial_cov", "planners")
_TOP_KEYS = ("name", *_SCALARS, *_TABLES)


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
    if out["dt"] >= out["horizon"]:
        raise top.fail("dt", f"expected dt < horizon ({out['horizon']}), got {out['dt']}")
    steps = out["horizon"] / out["dt"]
    if abs(steps - round(steps)) > 1e-6 * steps:
        raise top.fail("horizon", f"expected a whole number of dt steps, got {steps:.6g}")
    return out


def read_noise(table: Table) -> Noise:
    """``[noise]``: every standard deviation a positive finite number."""
    default = Noise()
    return Noise(
        **{k: table.number(k, getattr(default, k), positive=True) for k in _field_names(Noise)}
    )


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
            "measurements", f'expected ["range"] or ["range", "bearing"], got {meas!r}'
        )
    return Sensors(
        measurements=tuple(m for m in MEASUREMENT_KINDS if m in meas),
        max_range=table.number("max_range", default.max_range, positive=True),
    )


def read_vehicles(top: Table) -> tuple[Vehicle, ...]:
    """``[[vehicles]]``: exactly :data:`TEAM_SIZE` tables with a start pose and a goal."""
    if "vehicles" not in top:
        return Scenario().vehicles
    value = top.data["vehicles"]
    if not isinstance(value, list) or len(value) != TEAM_SIZE:
        raise top.fail(
            "vehicles", f"expected exactly {TEAM_SIZE} [[vehicles]] tables, got {value!r}"
        )
    out = []
    for v in top.tables("vehicles", _field_names(Vehicle)):
        out.append(
            Vehicle(
                start=v.vector_value(v.require("start"), "start", STATE_PER_VEHICLE),
                goal=v.vector_value(v.require("goal"), "goal", 2),
            )
        )
    return tuple(out)


def read_workspace(table: Table) -> tuple[tuple[float, float], tuple[float, float]]:
    """``[workspace]``: ``x = [min, max]`` and ``y = [min, max]`` [m], min < max."""
    bounds = []
    for axis, default in zip(("x", "y"), Scenario().workspace, strict=True):
        lo, hi = table.vector(axis, default, 2)
        if lo >= hi:
            raise table.fail(axis, f"expected [min, max] with min < max, got {[lo, hi]}")
        bounds.append((lo, hi))
    return bounds[0], bounds[1]


def read_obstacles(top: Table) -> tuple[tuple[tuple[float, float], ...], ...]:
    """``[[obstacles]]``: each a simple polygon of at least 3 ``[x, y]`` vertices [m]."""
    from shapely.geometry import Polygon

    polygons = []
    for ob in top.tables("obstacles", ("polygon",)):
        poly = ob.data.get("polygon")
        if not isinstance(poly, list) or len(poly) < 3:
            raise ob.fail("polygon", f"expected at least 3 [x, y] vertices, got {poly!r}")
        verts = tuple(ob.vector_value(p, f"polygon[{j}]", 2) for j, p in enumerate(poly))
        shape = Polygon(verts)
        if not shape.is_valid or shape.area <= 0:
            raise ob.fail("polygon", "expected a simple polygon with positive area")
        polygons.append(verts)
    return tuple(polygons)


def read_initial_cov(top: Table, n_vehicles: int) -> tuple[float, ...] | None:
    """``initial_cov``: the diagonal of P0, 3 non-negative variances per vehicle."""
    if "initial_cov" not in top:
        return None
    n = state_dim(n_vehicles)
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


def scenario_from_dict(data: dict[str, Any], source: str) -> Scenario:
    """Build and validate a :class:`Scenario` from a parsed TOML mapping.

    Missing keys take the defaults of :class:`Scenario`; unknown keys, wrong types,
    non-finite or out-of-range values raise :class:`ScenarioError`.
    """
    top = Table.of(data, source, "", _TOP_KEYS)
    vehicles = read_vehicles(top)
    scenario = Scenario(
        **read_top(top),
        noise=read_noise(top.table("noise", _field_names(Noise))),
        sensors=read_sensors(top.table("sensors", _field_names(Sensors))),
        vehicles=vehicles,
        workspace=read_workspace(top.table("workspace", ("x", "y"))),
        obstacles=read_obstacles(top),
        initial_cov=read_initial_cov(top, len(vehicles)),
        planners=read_planners(top),
        source=source,
    )
    check_geometry(scenario)
    return scenario


def check_geometry(scenario: Scenario) -> None:
    """Starts and goals must be free (:class:`~planner.problem.geometry.FreeSpace`), starts apart.

    A point on an obstacle's boundary is inside it; a point on the workspace
    bounds is inside the workspace; starts exactly ``min_separation`` apart are fine.

    Raises
    ------
    ScenarioError
        Naming the first offending vehicle key.
    """
    r = Table({}, scenario.source)
    free = FreeSpace(scenario)
    for i, v in enumerate(scenario.vehicles):
        for what, xy in (("start", v.start[:2]), ("goal", v.goal)):
            key = f"vehicles[{i}].{what}"
            where = f"({xy[0]:g}, {xy[1]:g})"
            if not free.in_workspace(np.asarray(xy)):
                raise r.fail(key, f"{where} is outside the workspace")
            hits = np.flatnonzero(free.obstacle_contacts(np.asarray(xy)))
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


def load_scenario(spec: str | Path) -> Scenario:
    """Load a scenario from a TOML file path or a preset name (see :data:`PRESETS`).

    Raises
    ------
    ScenarioError
        For an unknown preset, an unreadable file, invalid TOML or any invalid value.
    """
    spec_str = str(spec)
    if spec_str in PRESETS:
        return PRESETS[spec_str]()
    path = Path(spec_str)
    if not path.exists():
        raise ScenarioError(
            f"{spec_str}: no such scenario file or preset (presets: {', '.join(PRESETS)})"
        )
    try:
        with path.open("rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{spec_str}: invalid TOML: {exc}") from None
    except OSError as exc:
        raise ScenarioError(f"{spec_str}: cannot read: {exc.strerror}") from None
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
