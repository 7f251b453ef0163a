"""Hand-designed trajectory families of thesis chapter 4.

* ``straight`` — each vehicle flies the straight line to its goal at the
  scenario speed (thesis §4.2, §4.5) and arrives when it gets there.
* ``sine-inphase`` / ``sine-outphase`` / ``sine-diff`` — each vehicle follows a
  sinusoid about its start→goal line (thesis §4.3, §4.4, §4.6)::

      p(a) = start + a ê + A sin(2π a / λ + φ) n̂,   0 ≤ a ≤ D = ‖goal − start‖

  with ê the unit start→goal direction and n̂ its left normal.  In phase all
  vehicles share λ and φ = 0; out of phase every second vehicle (2, 4, …) has
  φ = π; ``sine-diff`` gives neighbouring vehicles different wavelengths (thesis
  Table 4.1: 615.38 m and 666.67 m, alternating for a team).  ``wavelengths``
  in ``[planners.<family>]`` is a list of one λ per vehicle [m]; for two vehicles
  ``[λ1, λ2]`` means what it always has.  The amplitude A of each vehicle is
  solved so that its arc length

      L(A) = ∫₀ᴰ √(1 + (A k cos(k a + φ))²) da,   k = 2π/λ,

  equals speed × horizon, so that both vehicles arrive exactly at the deadline
  (thesis §4.6).  ``amplitudes = [A1, …, AN]`` in the same table flies the given
  amplitudes instead (thesis Tables 4.1 and 4.2 list theirs): each vehicle flies
  its arc L(Ai) at the scenario speed and arrives when it gets there, which may be
  before or after the horizon; a late plan is then rejected by the registry's
  :func:`~planner.registry.checked_result` with the miss in seconds (the family
  itself builds it, so a study can still evaluate it).  The largest turn rate on
  a sinusoid is speed × A k² (its peak curvature A k² at the crests); a family
  that would exceed ``max_turn_rate`` is an error.

Sinusoid families start with the heading of their curve (``atan(A k)`` off the
start→goal line), not the scenario's start heading, as in the thesis.

**Airplanes** (:func:`make_family` on a team with ``dubins-airplane`` vehicles).
Every family flies its horizontal track as above, and each airplane's altitude
follows its profile along the horizontal arc length ``s`` of that track (total
``S``)::

    z(s) = z_start + (z_goal − z_start) s / S + A_z sin(2π s / λ_z + φ_z)

(``λ_z`` rounded so that a whole number of waves fits ``S``: every path ends
at its goal height)

with ``A_z = 0`` (a steady climb or descent to the goal height) unless
:class:`VerticalParams` asks for vertical sinusoids (``vertical_amplitudes``,
``vertical_wavelengths``; every second airplane out of phase, ``φ_z = π``).  Its
climb rate is ``v dz/ds``; a profile steeper than the airplane model's climb limit
(``|ż| ≤ v sin γ_max``, :meth:`~planner.problem.scenario.Scenario.control_limits`) is
refused by the trajectory check (:meth:`~planner.problem.trajectory.Trajectory.violations`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from scipy.optimize import brentq

from estimation import layout
from planner.problem.derived import derive
from planner.problem.params import planner_table, scenario_params
from planner.problem.scenario import (
    MAX_HORIZON_STEPS,
    MAX_VEHICLES,
    MIN_VEHICLES,
    Scenario,
    check_deadline,
)
from planner.problem.tables import Table
from planner.problem.trajectory import Trajectory
from planner.registry import PlanningError, PlanResult, checked_result, register

#: Default wavelengths [m] (thesis Table 4.1, first block).
DEFAULT_WAVELENGTH = 615.38
DEFAULT_WAVELENGTH_2 = 666.67
#: Team sizes a wavelength list may be written for (the scenario's bounds).
_TEAM = (MIN_VEHICLES, MAX_VEHICLES)
#: Samples per metre of the along-track table used to invert arc length.
_TABLE_DENSITY = 20.0


def _fail(scenario: Scenario, key: str, message: str) -> PlanningError:
    """A family's error, ``<file>: <key>: <message>`` as every scenario error reads."""
    return PlanningError(str(Table({}, scenario.source).fail(key, message)))


def _frame(
    scenario: Scenario, i: int, family: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    start = np.asarray(scenario.vehicles[i].start[:2], dtype=float)
    goal = np.asarray(scenario.vehicles[i].goal[:2], dtype=float)
    d = goal - start
    D = float(np.hypot(*d))
    if D == 0.0:
        raise _fail(
            scenario,
            f"vehicles[{i}].goal",
            f"{family}: vehicle {i + 1}: start and goal coincide; the family flies along the "
            "line from start to goal",
        )
    e = d / D
    return start, e, np.array([-e[1], e[0]]), D


def _sample_by_arc_length(
    a: np.ndarray,
    offsets: np.ndarray,
    start: np.ndarray,
    e: np.ndarray,
    n: np.ndarray,
    step: float,
) -> np.ndarray:
    """Positions every ``step`` metres of arc along ``start + a ê + offset n̂``, end included."""
    pts = start + a[:, None] * e + offsets[:, None] * n
    seg = np.hypot(*np.diff(pts, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    L = s[-1]
    steps = max(1, math.ceil(L / step - 1e-9))
    s_k = np.minimum(np.arange(steps + 1) * step, L)
    a_k = np.interp(s_k, s, a)
    o_k = np.interp(s_k, s, offsets)
    return start + a_k[:, None] * e + o_k[:, None] * n


def straight_positions(scenario: Scenario, i: int) -> np.ndarray:
    """Vehicle ``i`` on the straight line to its goal, one point per step [m], shape (n+1, 2).

    Raises
    ------
    PlanningError
        The start heading does not point at the goal, or the line takes more than
        :data:`~planner.problem.scenario.MAX_HORIZON_STEPS` steps (found before
        sampling it: a slow vehicle's line can be millions of steps).
    """
    start, e, n, D = _frame(scenario, i, "straight")
    heading = scenario.vehicles[i].start[scenario.team.models[i].heading]
    off = math.remainder(heading - math.atan2(e[1], e[0]), 2 * math.pi)
    if abs(off) > 1e-6:
        raise _fail(
            scenario,
            f"vehicles[{i}].start",
            f"straight: vehicle {i + 1} starts with heading {heading:.4g} rad, "
            f"{off:.4g} rad off the line to its goal; straight needs it to point at the goal",
        )
    steps = math.ceil(D / (scenario.speed * scenario.dt) - 1e-9)
    if steps > MAX_HORIZON_STEPS:
        raise _fail(
            scenario,
            "speed",
            f"straight: vehicle {i + 1} needs {steps} steps to fly its {D:g} m at "
            f"{scenario.speed:g} m/s, more than {MAX_HORIZON_STEPS}",
        )
    a = np.array([0.0, D])
    return _sample_by_arc_length(a, np.zeros(2), start, e, n, scenario.speed * scenario.dt)


class OutOfTime(Exception):
    """A family's construction passed its deadline (the planner returns no plan)."""


class _SineArc:
    """``L(A)`` of one sinusoid for any amplitude: the nodes' ``cos(k a + φ)`` tabulated once.

    Composite Simpson over ``m`` intervals (``m`` even, at least 400, about
    :data:`_TABLE_DENSITY` per metre)::

        L(A) ≈ h/3 (f₀ + f_m + 4 Σ f_odd + 2 Σ f_even),   f_j = √(1 + (A k cos(k a_j + φ))²)
    """

    def __init__(self, wavelength: float, length: float, phase: float) -> None:
        self.k = 2 * math.pi / wavelength
        m = 2 * max(200, int(length * _TABLE_DENSITY / 2))
        self.cos = np.cos(self.k * np.linspace(0.0, length, m + 1) + phase)
        self.h3 = (length / m) / 3

    def __call__(self, amplitude: float) -> float:
        f = np.sqrt(1.0 + (amplitude * self.k * self.cos) ** 2)
        return float(self.h3 * (f[0] + f[-1] + 4 * f[1:-1:2].sum() + 2 * f[2:-1:2].sum()))


def sine_arc_length(
    amplitude: float, wavelength: float, length: float, phase: float = 0.0
) -> float:
    """Arc length of ``A sin(2π a/λ + φ)`` over ``0 ≤ a ≤ length`` [m] (composite Simpson)."""
    return _SineArc(wavelength, length, phase)(amplitude)


def solve_amplitude(
    wavelength: float, length: float, arc: float, phase: float = 0.0, deadline: float = math.inf
) -> float:
    """Amplitude A [m] such that the sinusoid's arc length over ``length`` equals ``arc``.

    Brent's method on ``L(A) − arc`` (:func:`sine_arc_length`), the clock read at
    each evaluation.

    Raises
    ------
    PlanningError
        When ``arc < length`` (the deadline is shorter than the straight line).
    OutOfTime
        Past ``deadline`` (a ``time.perf_counter()`` time) before it converged.
    """
    if arc < length * (1 - 1e-12):
        raise PlanningError(
            f"the deadline allows {arc:.6g} m of travel but the straight line is {length:.6g} m"
        )
    if arc <= length:
        return 0.0
    arc_of = _SineArc(wavelength, length, phase)

    def miss(A: float) -> float:
        if time.perf_counter() > deadline:
            raise OutOfTime("the time limit came while solving a sinusoid's amplitude")
        return arc_of(A) - arc

    hi = arc  # L(A) ≥ 2A·(number of half waves) grows without bound; bracket generously
    while miss(hi) < 0:
        hi *= 2
    return brentq(miss, 0.0, hi, xtol=1e-10)


def _given_amplitude(
    scenario: Scenario, i: int, wavelength: float, amplitude: float, phase: float, family: str
) -> float:
    """``amplitude`` [m] if its arc, flown at speed, fits :data:`MAX_HORIZON_STEPS` steps."""
    key = f"planners.{family}.amplitudes[{i}]"
    if not (math.isfinite(amplitude) and amplitude > 0):
        raise _fail(scenario, key, f"expected a positive finite amplitude [m], got {amplitude!r}")
    _, _, _, D = _frame(scenario, i, family)
    arc = sine_arc_length(amplitude, wavelength, D, phase)  # flown at speed: L(A) / v seconds
    steps = math.ceil(arc / (scenario.speed * scenario.dt) - 1e-9)
    if steps > MAX_HORIZON_STEPS:
        raise _fail(
            scenario,
            key,
            f"{family}: vehicle {i + 1}: amplitude {amplitude:g} m makes an arc of {arc:.6g} m, "
            f"{steps} steps at {scenario.speed:g} m/s, more than {MAX_HORIZON_STEPS}",
        )
    return amplitude


def sine_positions(
    scenario: Scenario,
    i: int,
    wavelength: float,
    phase: float,
    family: str = "sine",
    amplitude: float | None = None,
    deadline: float = math.inf,
) -> tuple[np.ndarray, float]:
    """Vehicle ``i`` on its sinusoid, one point per step; returns positions and amplitude [m].

    ``amplitude`` ``None`` (the default): A is solved so that the arc length is
    speed × horizon (:func:`solve_amplitude`), arrival at the deadline.  Given: that
    A [m] is flown at the scenario speed, arrival after L(A) / speed, before or
    after the horizon.

    Errors name the scenario's file and ``planners.<family>.wavelengths[i]`` (the key
    that changes the sinusoid) or ``planners.<family>.amplitudes[i]`` for a given
    amplitude, or ``horizon`` when the deadline is shorter than the line; :class:`OutOfTime`
    past ``deadline`` (a ``time.perf_counter()`` time) while solving the amplitude.
    """
    key = f"planners.{family}.wavelengths[{i}]"
    if not (math.isfinite(wavelength) and wavelength > 0):
        raise _fail(scenario, key, f"expected a positive finite wavelength [m], got {wavelength!r}")
    start, e, n, D = _frame(scenario, i, family)
    if amplitude is None:
        arc = scenario.speed * scenario.horizon
        try:
            A = solve_amplitude(wavelength, D, arc, phase, deadline)
        except PlanningError as exc:
            raise _fail(scenario, "horizon", f"{family}: vehicle {i + 1}: {exc}") from None
        fix = "use a longer wavelength"
    else:
        A = _given_amplitude(scenario, i, wavelength, amplitude, phase, family)
        fix = "use a smaller amplitude or a longer wavelength"
    a = np.linspace(0.0, D, int(D * _TABLE_DENSITY) + 1)
    off = A * (np.sin(2 * math.pi * a / wavelength + phase) - math.sin(phase))
    peak_rate = scenario.speed * A * (2 * math.pi / wavelength) ** 2
    if peak_rate > scenario.max_turn_rate:
        raise _fail(
            scenario,
            key if amplitude is None else f"planners.{family}.amplitudes[{i}]",
            f"{family}: vehicle {i + 1}: a sinusoid of wavelength {wavelength:g} m needs "
            f"amplitude {A:.4g} m and a peak turn rate of {peak_rate:.4g} rad/s, above "
            f"max_turn_rate {scenario.max_turn_rate:g} rad/s; {fix}",
        )
    miss = abs(off[-1])
    if miss > scenario.goal_tolerance:
        raise _fail(
            scenario,
            key,
            f"{family}: vehicle {i + 1}: a sinusoid of wavelength {wavelength:g} m ends "
            f"{miss:.4g} m from its goal (goal_tolerance {scenario.goal_tolerance:g} m); choose "
            f"a wavelength that fits a whole number of half waves into {D:g} m",
        )
    return _sample_by_arc_length(a, off, start, e, n, scenario.speed * scenario.dt), A


@dataclass(frozen=True)
class FamilyParams:
    """Parameters of the sinusoid families, from ``[planners.<family>]``.

    Attributes
    ----------
    wavelengths : tuple of float
        Wavelength λ of each vehicle, in vehicle order [m]: as many as the scenario
        has vehicles (checked by :func:`make_family`, which knows the team).  Empty
        (the default): :meth:`for_team`'s defaults, 615.38 m for every vehicle for
        ``sine-inphase`` and ``sine-outphase`` (thesis Table 4.1).
    amplitudes : tuple of float
        Amplitude A of each vehicle, in vehicle order [m], flown as given: each
        vehicle flies its arc at the scenario speed and arrives when it gets there,
        before or after the horizon (a late plan is rejected by the registry with
        its miss; :func:`make_family` still builds it).  As many as the scenario has
        vehicles.  Empty (the default): each A is solved so that every vehicle
        arrives at the deadline.
    """

    wavelengths: tuple[float, ...] = ()
    amplitudes: tuple[float, ...] = ()
    #: Default wavelengths, repeated in turn over the team.
    defaults: ClassVar[tuple[float, ...]] = (DEFAULT_WAVELENGTH,)

    def __post_init__(self) -> None:
        for name in ("wavelengths", "amplitudes"):
            values = tuple(getattr(self, name))
            if values and not _TEAM[0] <= len(values) <= _TEAM[1]:
                raise ValueError(
                    f"expected {_TEAM[0]} to {_TEAM[1]} {name} [m], one per vehicle, "
                    f"got {list(values)}"
                )
            if not all(math.isfinite(x) and x > 0 for x in values):
                raise ValueError(f"expected positive {name} [m], got {list(values)}")
            object.__setattr__(self, name, values)

    def for_team(self, n_vehicles: int) -> tuple[float, ...]:
        """One wavelength per vehicle [m]: the given list, or the defaults in turn."""
        if self.wavelengths:
            return self.wavelengths
        return tuple(self.defaults[i % len(self.defaults)] for i in range(n_vehicles))


@dataclass(frozen=True)
class SineDiffParams(FamilyParams):
    """:class:`FamilyParams` of ``sine-diff``: defaults alternate 615.38 and 666.67 m.

    For two vehicles the default is the thesis's pair (615.38, 666.67) m; vehicles
    3, 4, … take them in turn, so neighbours always differ.
    """

    defaults: ClassVar[tuple[float, ...]] = (DEFAULT_WAVELENGTH, DEFAULT_WAVELENGTH_2)


@dataclass(frozen=True)
class VerticalParams:
    """The airplanes' vertical sinusoid over any family's track (module docstring).

    Attributes
    ----------
    vertical_amplitudes : tuple of float
        ``A_z`` of each vehicle [m] (a ground vehicle's entry is ignored); empty: 0.
    vertical_wavelengths : tuple of float
        ``λ_z`` of each vehicle along the horizontal arc [m]; empty: 1000 m each.
    """

    vertical_amplitudes: tuple[float, ...] = ()
    vertical_wavelengths: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        for name in ("vertical_amplitudes", "vertical_wavelengths"):
            values = tuple(getattr(self, name))
            low = 0.0 if name == "vertical_amplitudes" else 1e-9
            if not all(math.isfinite(x) and x >= low for x in values):
                raise ValueError(f"expected {name} ≥ {low:g} [m], got {list(values)}")
            object.__setattr__(self, name, values)


#: λ_z when :class:`VerticalParams` gives none [m].
DEFAULT_VERTICAL_WAVELENGTH = 1000.0


def altitude_profile(
    path: np.ndarray, z0: float, z1: float, amplitude: float, wavelength: float, phase: float
) -> np.ndarray:
    """``z`` at each point of a horizontal ``path`` (n+1, 2) (module docstring) [m].

    The wavelength is rounded to ``S / m`` with ``m = max(1, round(S / λ_z))`` whole
    waves, so that the sine is back at its phase at the end and the path ends at
    the goal height ``z1`` (for ``φ_z`` = 0 or π).
    """
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])
    S = s[-1] if s[-1] > 0 else 1.0
    waves = max(1, round(S / wavelength))
    return z0 + (z1 - z0) * s / S + amplitude * np.sin(2 * np.pi * waves * s / S + phase)


def _lift(
    scenario: Scenario, paths: tuple[np.ndarray, ...], vertical: VerticalParams | None
) -> tuple[np.ndarray, ...]:
    """Each airplane's horizontal path with its altitude profile as a third column."""
    vertical = vertical or VerticalParams()
    team, out = scenario.team, []
    for i, p in enumerate(paths):
        if not team.has_altitude(i):
            out.append(p)
            continue
        v = scenario.vehicles[i]
        amp = vertical.vertical_amplitudes[i] if vertical.vertical_amplitudes else 0.0
        wl = (
            vertical.vertical_wavelengths[i]
            if vertical.vertical_wavelengths
            else DEFAULT_VERTICAL_WAVELENGTH
        )
        z0 = v.start[team.models[i].position[2]]
        z = altitude_profile(p, z0, v.goal[2], amp, wl, math.pi * (i % 2))
        out.append(np.column_stack([p, z]))
    return tuple(out)


#: Family → its parameters (``None``: the family has none).
PARAMS: dict[str, type[FamilyParams] | None] = {
    "straight": None,
    "sine-inphase": FamilyParams,
    "sine-outphase": FamilyParams,
    "sine-diff": SineDiffParams,
}
FAMILIES = tuple(PARAMS)


def make_family(
    name: str,
    scenario: Scenario,
    params: FamilyParams | None = None,
    vertical: VerticalParams | None = None,
    deadline: float = math.inf,
) -> tuple[Trajectory, dict]:
    """Build the trajectory of family ``name`` for ``scenario``.

    Parameters
    ----------
    name : str
        One of :data:`FAMILIES`.
    scenario : Scenario
    params : FamilyParams, optional
        Default: read from the scenario's ``[planners.<name>]`` table.
    vertical : VerticalParams, optional
        The airplanes' vertical sinusoids (default none: steady climbs).
    deadline : float
        A ``time.perf_counter()`` time: the clock is read between the vehicles'
        paths and in each amplitude solve.

    Returns
    -------
    trajectory : Trajectory
    info : dict
        ``wavelengths`` and ``amplitudes`` [m] for the sinusoid families.

    Raises
    ------
    ScenarioError
        A bad ``[planners.<name>]`` table, or a goal no path reaches by the horizon
        (:func:`~planner.problem.scenario.check_deadline`, checked before any sampling).
    PlanningError
        Unknown family, a shape beyond the deadline, or a turn rate above the limit.
        Given ``amplitudes`` whose arcs arrive after the horizon are no error here:
        the trajectory is built as flown (the registered planner rejects it as late).
    OutOfTime
        Past ``deadline`` before the trajectory was built.
    """
    if name not in PARAMS:
        raise PlanningError(f"unknown family {name!r} (known: {', '.join(FAMILIES)})")
    check_deadline(scenario)
    if params is None:
        params = scenario_params(PARAMS[name], scenario, name)
    n = scenario.n_vehicles
    if name == "straight":
        paths = tuple(straight_positions(scenario, i) for i in range(n))
        info: dict = {}
    else:
        wl = params.for_team(n)
        if len(wl) != n:
            raise planner_table(scenario, name).fail(
                "wavelengths",
                f"expected {n} wavelengths [m], one per vehicle, got {len(wl)}: {list(wl)}",
            )
        given = params.amplitudes
        if given and len(given) != n:
            raise planner_table(scenario, name).fail(
                "amplitudes",
                f"expected {n} amplitudes [m], one per vehicle, got {len(given)}: {list(given)}",
            )
        amps: tuple[float | None, ...] = given or (None,) * n
        # Out of phase: every second vehicle is shifted by half a wave.
        shift = math.pi if name == "sine-outphase" else 0.0
        sines = []
        for i in range(n):
            _on_time(deadline)
            sines.append(
                sine_positions(scenario, i, wl[i], shift * (i % 2), name, amps[i], deadline)
            )
        paths = tuple(p for p, _ in sines)
        info = {"wavelengths": list(wl), "amplitudes": [a for _, a in sines]}
    _on_time(deadline)
    if scenario.is_planar:
        traj = Trajectory.from_positions(scenario.dt, paths, planner=name)
        turn = layout.turn_rate_idx(traj.n_vehicles)
    else:
        team = scenario.team
        paths = _lift(scenario, paths, vertical)
        traj = Trajectory.from_positions(scenario.dt, paths, planner=name, team=team)
        turn = team.control_offsets + 1  # every model's second control
        info["vertical"] = {"amplitudes": list((vertical or VerticalParams()).vertical_amplitudes)}
    rate = float(np.abs(traj.controls[:, turn]).max())
    if rate > scenario.max_turn_rate * (1 + 1e-6):
        raise _fail(
            scenario,
            "max_turn_rate",
            f"{name}: turn rate {rate:.4g} rad/s exceeds max_turn_rate {scenario.max_turn_rate:g}",
        )
    return traj, info


def _on_time(deadline: float) -> None:
    """:class:`OutOfTime` once the clock is past ``deadline`` (a ``perf_counter`` time)."""
    if time.perf_counter() > deadline:
        raise OutOfTime("the time limit came before the family's paths were built")


def _planner(name: str) -> Callable[..., PlanResult]:
    def plan(
        scenario: Scenario,
        *,
        seed: int = 1,
        time_limit: float = math.inf,
        progress: Callable[[float, str], None] | None = None,
    ) -> PlanResult:
        t0 = time.perf_counter()
        try:
            traj, info = make_family(name, scenario, deadline=t0 + time_limit)
        except OutOfTime as exc:  # a family is one shape: no partial plan to give
            reason = f"{exc} ({time_limit:g} s)"
            return PlanResult(None, False, time.perf_counter() - t0, {"reason": reason})
        problems = traj.violations(scenario)
        if problems:  # a family has one shape: one that breaks the scenario cannot plan it
            broken = derive(scenario).free.violations(traj.joint_positions())
            key = broken[0].key if broken else "vehicles"
            raise _fail(scenario, key, f"{name}: " + "; ".join(problems))
        return checked_result(traj, scenario, time.perf_counter() - t0, info)

    plan.__name__ = f"plan_{name.replace('-', '_')}"
    plan.__doc__ = (
        f"Registered planner for the ``{name}`` family (deterministic; ignores seed).\n\n"
        "No plan (``info['reason']``) if ``time_limit`` [s] ends before its paths are built."
    )
    return plan


_DESCRIPTIONS = {
    "straight": "each vehicle flies straight at its goal (thesis §4.2, §4.5)",
    "sine-inphase": "sinusoids with equal wavelength, in phase (thesis §4.3)",
    "sine-outphase": "sinusoids with equal wavelength, out of phase (thesis §4.4)",
    "sine-diff": "sinusoids with different wavelengths (thesis §4.6)",
}
for _name in FAMILIES:
    register(_name, _DESCRIPTIONS[_name], params=PARAMS[_name], spatial=True)(_planner(_name))
