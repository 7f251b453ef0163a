"""What the study scripts of ``examples/`` share: a reference plan, gaps to it, strict JSON.

``examples/convergence.py`` and ``examples/refine_study.py`` score plans against a
reference (``trajopt``'s ``trajectory.json``) and write their tables as one output
set (:class:`planner.app.output.OutputSet`); the rules they share live here once.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from planner.problem.scenario import Scenario
from planner.problem.trajectory import Trajectory, TrajectoryError
from planner.refine import plan_problems


def load_reference(path: Path, scenario: Scenario) -> Trajectory:
    """The reference plan read from ``path``, checked to be a valid plan of ``scenario``.

    Raises
    ------
    TrajectoryError
        One line: unreadable, not a trajectory.json, another team or clock, or not
        a valid plan (violations, goal disks missed, deadline missed).
    """
    try:
        traj = Trajectory.load(path)
    except OSError as exc:
        raise TrajectoryError(f"--reference {path}: {exc.strerror or exc}") from None
    except (ValueError, KeyError, TypeError) as exc:
        raise TrajectoryError(f"--reference {path}: not a trajectory.json ({exc})") from None
    if traj.n_vehicles != scenario.n_vehicles:
        raise TrajectoryError(
            f"--reference {path}: {traj.n_vehicles} vehicles, the scenario has "
            f"{scenario.n_vehicles}"
        )
    if not math.isclose(traj.dt, scenario.dt):
        raise TrajectoryError(
            f"--reference {path}: dt {traj.dt:g} s, the scenario's is {scenario.dt:g} s"
        )
    problems = plan_problems(traj, scenario)
    if problems:
        raise TrajectoryError(
            f"--reference {path}: not a plan of {scenario.name}: " + "; ".join(problems)
        )
    return traj


def gap(cost: float, reference: float | None) -> float | None:
    """Gap of ``cost`` to the reference, ``100 (J − J_ref) / J_ref`` [%] (``None``: none)."""
    if reference is None or not math.isfinite(cost):
        return None
    return 100.0 * (cost - reference) / reference


def json_safe(value: Any) -> Any:
    """``value`` with every non-finite float replaced by ``None`` (strict JSON)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    return value


def write_new(path: Path, text: str) -> None:
    """Write ``text`` to a new file ``path`` (in a staging directory; mode ``0666 & ~umask``)."""
    with open(path, "x", encoding="utf-8") as fh:
        fh.write(text)
