"""Hand-designed trajectory families of thesis chapter 4.

* ``straight`` — each vehicle flies the straight line to its goal at the
  scenario speed (thesis §4.2, §4.5) and arrives when it gets there.
* ``sine-inphase`` / ``sine-outphase`` / ``sine-diff`` — each vehicle follows a
  sinusoid about its start→goal line (thesis §4.3, §4.4, §4.6)::

      p(a) = start + a ê + A sin(2π a / λ + φ) n̂,   0 ≤ a ≤ D = ‖goal − start‖

  with ê the unit start→goal direction and n̂ its left normal.  In phase both
  vehicles share λ and φ = 0; out of phase vehicle 2 has φ = π; ``sine-diff``
  gives the vehicles different wavelengths (thesis Table 4.1: 615.38 m and
  666.67 m).  The amplitude A of each vehicle is solved so that its arc length

      L(A) = ∫₀ᴰ √(1 + (A k cos(k a + φ))²) da,   k = 2π/λ,

  equals speed × horizon, so that both vehicles arrive exactly at the deadline
  (thesis §4.6).  The largest turn rate on a sinusoid is speed × A k² (its peak
  curvature A k² at the crests); a family that would exceed ``max_turn_rate`` is
  an error.

Sinusoid families start with the heading of their curve (``atan(A k)`` off the
start→goal line), not the scenario's start heading, as in the thesis.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from estimation import layout
from planner.problem.params import scenario_params
from planner.problem.scenario import Scenario
from planner.problem.trajectory import Trajectory
from planner.registry import PlanningError, PlanResult, checked_result, register

#: Default wavelengths [m] (thesis Table 4.1, first block).
DEFAULT_WAVELENGTH = 615.38
DEFAULT_WAVELENGTH_2 = 666.67
#: Samples per metre of the along-track table used to invert arc length.
_TABLE_DENSITY = 20.0


def _frame(scenario: Scenario, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    start = np.asarray(scenario.vehicles[i].start[:2], dtype=float)
    goal = np.asarray(scenario.vehicles[i].goal, dtype=float)
    d = goal - start
    D = float(np.hypot(*d))
    if D == 0.0:
        raise PlanningError(f"vehicle {i + 1}: start and goal coincide")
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
    """Vehicle ``i`` on the straight line to its goal, one point per step [m], shape (n+1, 2)."""
    start, e, n, D = _frame(scenario, i)
    heading = scenario.vehicles[i].start[2]
    off = math.remainder(heading - math.atan2(e[1], e[0]), 2 * math.pi)
    if abs(off) > 1e-6:
        raise PlanningError(
            f"straight: vehicle {i + 1} starts with heading {heading:.4g} rad, "
            f"{off:.4g} rad off the line to its goal; straight needs it to point at the goal"
        )
    a = np.array([0.0, D])
    return _sample_by_arc_length(a, np.zeros(2), start, e, n, scenario.speed * scenario.dt)


def sine_arc_length(
    amplitude: float, wavelength: float, length: float, phase: float = 0.0
) -> float:
    """Arc length of ``A sin(2π a/λ + φ)`` over ``0 ≤ a ≤ length`` [m] (composite Simpson)."""
    k = 2 * math.pi / wavelength
    m = 2 * max(200, int(length * _TABLE_DENSITY / 2))
    a = np.linspace(0.0, length, m + 1)
    f = np.sqrt(1.0 + (amplitude * k * np.cos(k * a + phase)) ** 2)
    return float((length / m) / 3 * (f[0] + f[-1] + 4 * f[1:-1:2].sum() + 2 * f[2:-1:2].sum()))


def solve_amplitude(wavelength: float, length: float, arc: float, phase: float = 0.0) -> float:
    """Amplitude A [m] such that the sinusoid's arc length over ``length`` equals ``arc``.

    Raises
    ------
    PlanningError
        When ``arc < length`` (the deadline is shorter than the straight line).
    """
    if arc < length * (1 - 1e-12):
        raise PlanningError(
            f"the deadline allows {arc:.6g} m of travel but the straight line is {length:.6g} m"
        )
    if arc <= length:
        return 0.0
    hi = arc  # L(A) ≥ 2A·(number of half waves) grows without bound; bracket generously
    while sine_arc_length(hi, wavelength, length, phase) < arc:
        hi *= 2
    return brentq(
        lambda A: sine_arc_length(A, wavelength, length, phase) - arc, 0.0, hi, xtol=1e-10
    )


def sine_positions(
    scenario: Scenario, i: int, wavelength: float, phase: float
) -> tuple[np.ndarray, float]:
    """Vehicle ``i`` on its sinusoid, one point per step; returns positions and amplitude [m]."""
    if not (math.isfinite(wavelength) and wavelength > 0):
        raise PlanningError(f"wavelength must be a positive finite number [m], got {wavelength!r}")
    start, e, n, D = _frame(scenario, i)
    arc = scenario.speed * scenario.horizon
    A = solve_amplitude(wavelength, D, arc, phase)
    a = np.linspace(0.0, D, int(D * _TABLE_DENSITY) + 1)
    off = A * (np.sin(2 * math.pi * a / wavelength + phase) - math.sin(phase))
    peak_rate = scenario.speed * A * (2 * math.pi / wavelength) ** 2
    if peak_rate > scenario.max_turn_rate:
        raise PlanningError(
            f"vehicle {i + 1}: a sinusoid of wavelength {wavelength:g} m needs amplitude "
            f"{A:.4g} m and a peak turn rate of {peak_rate:.4g} rad/s, above max_turn_rate "
            f"{scenario.max_turn_rate:g} rad/s; use a longer wavelength"
        )
    miss = abs(off[-1])
    if miss > scenario.goal_tolerance:
        raise PlanningError(
            f"vehicle {i + 1}: a sinusoid of wavelength {wavelength:g} m ends {miss:.4g} m "
            f"from its goal (goal_tolerance {scenario.goal_tolerance:g} m); choose a wavelength "
            f"that fits a whole number of half waves into {D:g} m"
        )
    return _sample_by_arc_length(a, off, start, e, n, scenario.speed * scenario.dt), A


@dataclass(frozen=True)
class FamilyParams:
    """Parameters of the sinusoid families, from ``[planners.<family>]``.

    Attributes
    ----------
    wavelengths : tuple of float
        Wavelength λ of vehicle 1 and vehicle 2 [m]; ``sine-inphase`` and
        ``sine-outphase`` default to 615.38 m for both (thesis Table 4.1).
    """

    wavelengths: tuple[float, float] = (DEFAULT_WAVELENGTH, DEFAULT_WAVELENGTH)

    def __post_init__(self) -> None:
        if not all(w > 0 for w in self.wavelengths):
            raise ValueError(f"expected positive wavelengths [m], got {list(self.wavelengths)}")


@dataclass(frozen=True)
class SineDiffParams(FamilyParams):
    """:class:`FamilyParams` of ``sine-diff``: different default wavelengths (615.38, 666.67 m)."""

    wavelengths: tuple[float, float] = (DEFAULT_WAVELENGTH, DEFAULT_WAVELENGTH_2)


#: Family → its parameters (``None``: the family has none).
PARAMS: dict[str, type[FamilyParams] | None] = {
    "straight": None,
    "sine-inphase": FamilyParams,
    "sine-outphase": FamilyParams,
    "sine-diff": SineDiffParams,
}
FAMILIES = tuple(PARAMS)


def make_family(
    name: str, scenario: Scenario, params: FamilyParams | None = None
) -> tuple[Trajectory, dict]:
    """Build the trajectory of family ``name`` for ``scenario``.

    Parameters
    ----------
    name : str
        One of :data:`FAMILIES`.
    scenario : Scenario
    params : FamilyParams, optional
        Default: read from the scenario's ``[planners.<name>]`` table.

    Returns
    -------
    trajectory : Trajectory
    info : dict
        ``wavelengths`` and ``amplitudes`` [m] for the sinusoid families.

    Raises
    ------
    ScenarioError
        A bad ``[planners.<name>]`` table.
    PlanningError
        Unknown family, a goal beyond the deadline, or a turn rate above the limit.
    """
    if name not in PARAMS:
        raise PlanningError(f"unknown family {name!r} (known: {', '.join(FAMILIES)})")
    if params is None:
        params = scenario_params(PARAMS[name], scenario, name)
    if name == "straight":
        paths = tuple(straight_positions(scenario, i) for i in range(scenario.n_vehicles))
        info: dict = {}
    else:
        wl = params.wavelengths
        phases = (0.0, math.pi if name == "sine-outphase" else 0.0)
        (p1, a1), (p2, a2) = (sine_positions(scenario, i, wl[i], phases[i]) for i in range(2))
        paths = (p1, p2)
        info = {"wavelengths": list(wl), "amplitudes": [a1, a2]}
    traj = Trajectory.from_positions(scenario.dt, paths, planner=name)
    rate = float(np.abs(traj.controls[:, layout.turn_rate_idx(traj.n_vehicles)]).max())
    if rate > scenario.max_turn_rate * (1 + 1e-6):
        raise PlanningError(
            f"{name}: turn rate {rate:.4g} rad/s exceeds max_turn_rate {scenario.max_turn_rate:g}"
        )
    return traj, info


def _planner(name: str) -> Callable[..., PlanResult]:
    def plan(
        scenario: Scenario,
        *,
        seed: int = 1,
        time_limit: float = 0.0,
        progress: Callable[[float, str], None] | None = None,
    ) -> PlanResult:
        t0 = time.perf_counter()
        traj, info = make_family(name, scenario)
        problems = traj.violations(scenario)
        if problems:  # a family has one shape: one that breaks the scenario cannot plan it
            raise PlanningError(f"{name}: " + "; ".join(problems))
        return checked_result(traj, scenario, time.perf_counter() - t0, info)

    plan.__name__ = f"plan_{name.replace('-', '_')}"
    plan.__doc__ = f"Registered planner for the ``{name}`` family (deterministic; ignores seed)."
    return plan


_DESCRIPTIONS = {
    "straight": "each vehicle flies straight at its goal (thesis §4.2, §4.5)",
    "sine-inphase": "sinusoids with equal wavelength, in phase (thesis §4.3)",
    "sine-outphase": "sinusoids with equal wavelength, out of phase (thesis §4.4)",
    "sine-diff": "sinusoids with different wavelengths (thesis §4.6)",
}
for _name in FAMILIES:
    register(_name, _DESCRIPTIONS[_name], params=PARAMS[_name])(_planner(_name))
