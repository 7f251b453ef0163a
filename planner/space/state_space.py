"""The joint state space in OMPL: one ``DubinsStateSpace`` per vehicle, and numpy conversions.

A joint state is a compound of N Dubins states, one per vehicle, each bounded by
the workspace; as a numpy row it is the joint state of :mod:`estimation.layout`,
``[x1, y1, θ1, …, xN, yN, θN]``.  The team size is the number of subspaces: this
module and the scenario reader are the only places that build it.
"""

from __future__ import annotations

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from estimation import layout
from estimation.models import Team
from planner.problem.scenario import Scenario

# OMPL informs and debugs on every solve; warnings and errors still show.
ou.setLogLevel(ou.LOG_WARN)

#: The steering radius exceeds the turning radius by this fraction.  The chord
#: headings of the sampled trajectory (see :mod:`planner.problem.trajectory`) turn by
#: exactly ``speed dt / r`` per step on an arc, so without a margin the turn
#: rate sits on the limit (measured: 1e-11 above it, inside the trajectory's
#: 1e-6 tolerance); with it every plan stays 0.1 % below.
TURN_MARGIN = 1e-3


def steering_radius(scenario: Scenario) -> float:
    """Dubins radius used by every planner: turning radius × (1 + TURN_MARGIN) [m]."""
    return scenario.turning_radius * (1.0 + TURN_MARGIN)


def make_space(scenario: Scenario) -> ob.CompoundStateSpace:
    """Each vehicle model's own OMPL space, bounded by the workspace.

    For the unicycle: ``DubinsStateSpace(steering_radius)``
    (:meth:`estimation.models.unicycle.Unicycle.ompl_space`).
    """
    space = ob.CompoundStateSpace()
    (xmin, xmax), (ymin, ymax) = scenario.workspace
    for model in Team.uniform(scenario.n_vehicles).models:
        sub = model.ompl_space(steering_radius(scenario))  # the vehicle model's own space
        bounds = ob.RealVectorBounds(2)
        bounds.setLow(0, xmin)
        bounds.setHigh(0, xmax)
        bounds.setLow(1, ymin)
        bounds.setHigh(1, ymax)
        sub.setBounds(bounds)
        space.addSubspace(sub, 1.0)
    space.lock()
    return space


def vehicle_count(space: ob.CompoundStateSpace) -> int:
    """Number of vehicles N of a joint space (its number of Dubins subspaces)."""
    return int(space.getSubspaceCount())


def state_to_array(state: ob.State, n_vehicles: int) -> np.ndarray:
    """OMPL joint state → ``[x1, y1, θ1, …]``, shape (3N,)."""
    poses = [(s.getX(), s.getY(), s.getYaw()) for s in (state[i] for i in range(n_vehicles))]
    return layout.join_state(np.array(poses, dtype=float))


def array_to_state(row: np.ndarray, state: ob.State) -> ob.State:
    """Write a joint state row ``[x1, y1, θ1, …]`` (3N,) into an OMPL joint state (returned)."""
    for i, (x, y, theta) in enumerate(layout.split_state(np.asarray(row, dtype=float)).tolist()):
        sub = state[i]
        sub.setXY(x, y)
        sub.setYaw(theta)
    return state


def path_to_array(path: og.PathGeometric, n_vehicles: int) -> np.ndarray:
    """The states of an ``og.PathGeometric`` as joint rows, shape (n, 3N)."""
    return np.array([state_to_array(s, n_vehicles) for s in path.getStates()])
