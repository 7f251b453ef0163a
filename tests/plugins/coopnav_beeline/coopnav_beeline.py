"""A coopnav plug-in: one planner (``beeline``) and one cost (``rms``).

``beeline`` flies every vehicle along the straight line to its goal, at the
scenario speed, into its goal disk by ``margin`` metres.  ``rms`` rates a plan
by the root mean square over the vehicles of their predicted final errors,
``√(mean_i var_i)``, where coopnav's ``rollout`` takes the mean of ``√var_i``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from planner.costs.rollout import RolloutCost
from planner.problem.trajectory import Trajectory
from planner.registry import Entry, PlanResult, checked_result, plan_params


@dataclass(frozen=True)
class BeelineParams:
    """``[planners.beeline]``.

    Attributes
    ----------
    margin : float
        How far into its goal disk each vehicle flies [m].
    """

    margin: float = 0.0

    def __post_init__(self) -> None:
        if not self.margin >= 0:
            raise ValueError(f"expected margin ≥ 0 [m], got {self.margin}")


def plan_beeline(scenario, *, seed, time_limit, progress=None) -> PlanResult:
    """Every vehicle straight to its goal disk (``seed`` and ``time_limit`` are not needed)."""
    params = plan_params(BeelineParams, scenario, "beeline")
    t0 = time.perf_counter()
    step = scenario.speed * scenario.dt
    paths = []
    for vehicle in scenario.vehicles:
        start, goal = np.asarray(vehicle.start[:2]), np.asarray(vehicle.goal)
        distance = float(np.linalg.norm(goal - start))
        fly = min(distance, max(distance - scenario.goal_tolerance + params.margin, 0.0))
        s = np.minimum(np.arange(math.ceil(fly / step - 1e-9) + 1) * step, fly)
        paths.append(start + s[:, None] * (goal - start) / max(distance, 1e-9))
    headings = tuple(vehicle.start[2] for vehicle in scenario.vehicles)
    trajectory = Trajectory.from_positions(scenario.dt, tuple(paths), "beeline", headings)
    return checked_result(trajectory, scenario, time.perf_counter() - t0, {"margin": params.margin})


#: What the ``coopnav.planners`` entry point names: the registry's entry.
BEELINE = Entry("beeline", "straight to the goal disks (a plug-in)", plan_beeline, BeelineParams)


@dataclass(frozen=True)
class RmsParams:
    """``[planners.<name>.cost]`` with ``mode = "rms"``.

    Attributes
    ----------
    to_go_step : float
        Coarse step of the tree's straight-line continuation [s].
    """

    to_go_step: float = 2.0


class RmsCost(RolloutCost):
    """Root mean square over the vehicles of the predicted final errors [m].

    The rollout cost with another rating of the arrival variances: the tree's
    incremental form, :meth:`evaluate` and the refiner all follow from it.
    """

    Params = RmsParams
    result_key = "rms_cost"  # plan_info key of a plan's score

    @classmethod
    def from_params(cls, scenario, params: RmsParams) -> RmsCost:
        """Built from its parameters."""
        return cls(scenario, to_go_step=params.to_go_step)

    def score_variances(self, final_var: np.ndarray) -> np.ndarray:
        """``√(mean_i var_i)`` over the last axis [m]."""
        return np.sqrt(np.mean(final_var, axis=-1))
