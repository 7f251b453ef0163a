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
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from planner.problem.geometry import FreeSpace

MEASUREMENT_KINDS = ("range", "bearing")


class ScenarioError(ValueError):
    """A scenario file or preset is malformed; the message names the file and the key."""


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

    def control_cov(self) -> np.ndarray:
        """Odometry covariance Σu = diag(σv², σω², σv², σω²), shape (4, 4)."""
        return np.diag([self.sigma_speed**2, self.sigma_turn_rate**2] * 2)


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
        Exactly two vehicles.
    workspace : tuple of tuple
        ``((xmin, xmax), (ymin, ymax))`` [m].
    obstacles : tuple
        Polygons, each a tuple of ``(x, y)`` vertices [m].
    initial_cov : tuple or None
        Diagonal of the initial estimate covariance (6 values, [m², m², rad², ...]);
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
    vehicles: tuple[Vehicle, Vehicle] = (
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
    def start_state(self) -> np.ndarray:
        """Joint start state ``[x1, y1, θ1, x2, y2, θ2]``, shape (6,)."""
        return np.array([*self.vehicles[0].start, *self.vehicles[1].start], dtype=float)

    @property
    def goals(self) -> np.ndarray:
        """Goal positions, shape (2, 2) [m]."""
        return np.array([v.goal for v in self.vehicles], dtype=float)

    def initial_covariance(self) -> np.ndarray:
        """Initial estimate covariance P0, shape (6, 6); zeros when the start is known."""
        if self.initial_cov is None:
            return np.zeros((6, 6))
        return np.diag(np.asarray(self.initial_cov, dtype=float))

    def planner_params(self, planner: str) -> dict[str, Any]:
        """The ``[planners.<name>]`` table for ``planner`` (empty if absent)."""
        return dict(self.planners.get(planner, {}))

    def with_noise(self, **kwargs: float) -> Scenario:
        """A copy with some noise values replaced (for studies)."""
        return replace(self, noise=replace(self.noise, **kwargs))


# --------------------------------------------------------------------------- parsing

_TOP_KEYS = {
    "name",
    "dt",
    "horizon",
    "speed",
    "max_turn_rate",
    "goal_tolerance",
    "min_separation",
    "noise",
    "sensors",
    "vehicles",
    "workspace",
    "obstacles",
    "initial_cov",
    "planners",
}
_NOISE_KEYS = {"sigma_speed", "sigma_turn_rate", "sigma_range", "sigma_bearing"}
_SENSOR_KEYS = {"measurements", "max_range"}
_VEHICLE_KEYS = {"start", "goal"}
_WORKSPACE_KEYS = {"x", "y"}
_OBSTACLE_KEYS = {"polygon"}


class _Reader:
    """Typed access to a parsed TOML table with errors naming source and key."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, key: str, message: str) -> ScenarioError:
        return ScenarioError(f"{self.source}: {key}: {message}")

    def check_keys(self, table: Any, allowed: set[str], prefix: str) -> dict[str, Any]:
        if not isinstance(table, dict):
            raise self.fail(prefix or "<top>", f"expected a table, got {type(table).__name__}")
        for key in table:
            if key not in allowed:
                name = f"{prefix}.{key}" if prefix else key
                raise self.fail(name, f"unknown key (allowed: {', '.join(sorted(allowed))})")
        return table

    def number(
        self, value: Any, key: str, *, positive: bool = False, nonnegative: bool = False
    ) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(key, f"expected a number, got {type(value).__name__} {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise self.fail(key, f"expected a finite number, got {value!r}")
        if positive and value <= 0:
            raise self.fail(key, f"expected a positive finite number, got {value!r}")
        if nonnegative and value < 0:
            raise self.fail(key, f"expected a non-negative finite number, got {value!r}")
        return value

    def vector(self, value: Any, key: str, length: int) -> tuple[float, ...]:
        if not isinstance(value, list) or len(value) != length:
            raise self.fail(key, f"expected a list of {length} numbers, got {value!r}")
        return tuple(self.number(v, f"{key}[{i}]") for i, v in enumerate(value))


def scenario_from_dict(data: dict[str, Any], source: str) -> Scenario:
    """Build and validate a :class:`Scenario` from a parsed TOML mapping.

    Missing keys take the defaults of :class:`Scenario`; unknown keys, wrong types,
    non-finite or out-of-range values raise :class:`ScenarioError`.
    """
    r = _Reader(source)
    data = r.check_keys(data, _TOP_KEYS, "")
    default = Scenario()
    kw: dict[str, Any] = {"source": source}

    name = data.get("name", Path(source).stem if not source.startswith("preset:") else "custom")
    if not isinstance(name, str) or not name:
        raise r.fail("name", f"expected a non-empty string, got {name!r}")
    kw["name"] = name
    for key in ("dt", "horizon", "speed", "max_turn_rate", "goal_tolerance"):
        kw[key] = r.number(data.get(key, getattr(default, key)), key, positive=True)
    kw["min_separation"] = r.number(
        data.get("min_separation", default.min_separation), "min_separation", nonnegative=True
    )
    if kw["dt"] >= kw["horizon"]:
        raise r.fail("dt", f"expected dt < horizon ({kw['horizon']}), got {kw['dt']}")
    steps = kw["horizon"] / kw["dt"]
    if abs(steps - round(steps)) > 1e-6 * steps:
        raise r.fail("horizon", f"expected a whole number of dt steps, got {steps:.6g}")

    noise = r.check_keys(data.get("noise", {}), _NOISE_KEYS, "noise")
    kw["noise"] = Noise(
        **{
            k: r.number(noise.get(k, getattr(default.noise, k)), f"noise.{k}", positive=True)
            for k in _NOISE_KEYS
        }
    )

    sensors = r.check_keys(data.get("sensors", {}), _SENSOR_KEYS, "sensors")
    meas = sensors.get("measurements", list(default.sensors.measurements))
    if (
        not isinstance(meas, list)
        or not all(isinstance(m, str) for m in meas)
        or "range" not in meas
        or any(m not in MEASUREMENT_KINDS for m in meas)
        or len(set(meas)) != len(meas)
    ):
        raise r.fail(
            "sensors.measurements", f'expected ["range"] or ["range", "bearing"], got {meas!r}'
        )
    kw["sensors"] = Sensors(
        measurements=tuple(m for m in MEASUREMENT_KINDS if m in meas),
        max_range=r.number(
            sensors.get("max_range", default.sensors.max_range), "sensors.max_range", positive=True
        ),
    )

    vehicles = data.get("vehicles")
    if vehicles is None:
        kw["vehicles"] = default.vehicles
    else:
        if not isinstance(vehicles, list) or len(vehicles) != 2:
            raise r.fail("vehicles", f"expected exactly two [[vehicles]] tables, got {vehicles!r}")
        parsed = []
        for i, v in enumerate(vehicles):
            v = r.check_keys(v, _VEHICLE_KEYS, f"vehicles[{i}]")
            for k in _VEHICLE_KEYS:
                if k not in v:
                    raise r.fail(f"vehicles[{i}].{k}", "missing")
            parsed.append(
                Vehicle(
                    start=r.vector(v["start"], f"vehicles[{i}].start", 3),
                    goal=r.vector(v["goal"], f"vehicles[{i}].goal", 2),
                )
            )
        kw["vehicles"] = tuple(parsed)

    ws = r.check_keys(data.get("workspace", {}), _WORKSPACE_KEYS, "workspace")
    bounds = []
    for axis, dflt in zip(("x", "y"), default.workspace, strict=True):
        lo, hi = r.vector(ws.get(axis, list(dflt)), f"workspace.{axis}", 2)
        if lo >= hi:
            raise r.fail(f"workspace.{axis}", f"expected [min, max] with min < max, got {[lo, hi]}")
        bounds.append((lo, hi))
    kw["workspace"] = tuple(bounds)

    obstacles = data.get("obstacles", [])
    if not isinstance(obstacles, list):
        raise r.fail("obstacles", "expected an array of [[obstacles]] tables")
    polys = []
    for i, ob in enumerate(obstacles):
        ob = r.check_keys(ob, _OBSTACLE_KEYS, f"obstacles[{i}]")
        poly = ob.get("polygon")
        key = f"obstacles[{i}].polygon"
        if not isinstance(poly, list) or len(poly) < 3:
            raise r.fail(key, f"expected at least 3 [x, y] vertices, got {poly!r}")
        verts = tuple(r.vector(p, f"{key}[{j}]", 2) for j, p in enumerate(poly))
        _check_polygon(r, key, verts)
        polys.append(verts)
    kw["obstacles"] = tuple(polys)

    if "initial_cov" in data:
        cov = r.vector(data["initial_cov"], "initial_cov", 6)
        if any(c < 0 for c in cov):
            raise r.fail("initial_cov", f"expected 6 non-negative variances, got {list(cov)}")
        kw["initial_cov"] = cov

    planners = data.get("planners", {})
    if not isinstance(planners, dict) or not all(isinstance(v, dict) for v in planners.values()):
        raise r.fail("planners", "expected [planners.<name>] tables")
    kw["planners"] = {k: dict(v) for k, v in planners.items()}

    scenario = Scenario(**kw)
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
    r = _Reader(scenario.source)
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


def _check_polygon(r: _Reader, key: str, verts: tuple[tuple[float, float], ...]) -> None:
    from shapely.geometry import Polygon

    poly = Polygon(verts)
    if not poly.is_valid or poly.area <= 0:
        raise r.fail(key, "expected a simple polygon with positive area")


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
