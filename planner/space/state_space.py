"""The joint state space in OMPL: each vehicle model's own space, and numpy conversions.

A joint state is a compound of N states, one per vehicle in its model's OMPL
space (:meth:`estimation.models.VehicleModel.ompl_space`: ``DubinsStateSpace``
for the unicycle, ``VanaOwenStateSpace`` for the airplane), each bounded by the
workspace (and, in 3-D, the altitude band); as a numpy row it is the team's
joint state, the vehicles' blocks in order (for unicycles the layout of
:mod:`estimation.layout`, ``[x1, y1, θ1, …, xN, yN, θN]``).  The team size is
the number of subspaces: this module and the scenario reader are the only places
that build it.

The tree planners keep each vehicle's **tree pose**: ``[x, y, θ]`` [m, m, rad]
when the whole team is planar, else ``[x, y, θ, z]`` for every vehicle (a
ground vehicle's z is its known altitude).  The horizontal pose comes first in
both, so the planar Dubins steering reads either; :func:`tree_poses`,
:func:`joint_row` and :func:`pose_positions` are the one conversion.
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


#: The steepest path a planner may hand an airplane stays this fraction below the
#: steepest the model flies (the flown speed is the horizontal chord, a little shorter
#: than the arc on a turn: the margin of the tree's climb, ``planner.tree.tree``).
PITCH_MARGIN = 1e-3


def flyable_pitch(scenario: Scenario, i: int) -> float:
    """The steepest path pitch vehicle ``i`` flies, ``atan(ż_max / v)`` [rad], with the margin.

    Its model's climb limit (its ``"vertical"`` steering control,
    :meth:`~planner.problem.scenario.Scenario.control_limits`) per metre of
    horizontal flight: for the airplane ``|ż| ≤ v sin γ_max`` gives
    ``atan(sin γ_max (1 − PITCH_MARGIN))``, a little below ``γ_max`` because ``v`` is
    the horizontal speed.  0 for a model without a vertical control.
    """
    model = scenario.team.models[i]
    vertical = [j for j, kind in model.steering if kind == "vertical"]
    if not vertical:
        return 0.0
    climb = float(scenario.control_limits(i, np.float64(1.0))[vertical[0]])  # per m/s
    return float(np.arctan(climb * (1.0 - PITCH_MARGIN)))


def make_space(scenario: Scenario) -> ob.CompoundStateSpace:
    """Each vehicle model's own OMPL space, bounded by the workspace.

    For the unicycle: ``DubinsStateSpace(steering_radius)``
    (:meth:`estimation.models.unicycle.Unicycle.ompl_space`); for the airplane
    ``VanaOwenStateSpace(steering_radius, pitch)``, its z bounded by the
    scenario's altitude band ``workspace.z``, with ``pitch`` the steepest the model
    flies (:func:`flyable_pitch`, a little below ``max_pitch``), so that a VanaOwen
    curve flown at the horizontal speed keeps the climb limit.
    """
    space = ob.CompoundStateSpace()
    for i in range(scenario.n_vehicles):
        space.addSubspace(vehicle_space(scenario, i), 1.0)
    space.lock()
    return space


def vehicle_space(scenario: Scenario, i: int) -> ob.StateSpace:
    """Vehicle ``i``'s own OMPL space (its model's), bounded as in :func:`make_space`.

    Also what flies an OMPL path's curves afterwards
    (:func:`planner.ompl_baselines.path_to_trajectory`; a compound space's
    ``getSubspace`` crashes in the 2.0.1 bindings).
    """
    (xmin, xmax), (ymin, ymax) = scenario.workspace
    zmin, zmax = scenario.altitude_range
    team = scenario.team
    model = team.models[i]
    if team.has_altitude(i):
        sub = model.ompl_space(steering_radius(scenario), max_pitch=flyable_pitch(scenario, i))
    else:
        sub = model.ompl_space(steering_radius(scenario))  # the vehicle model's own space
    dims = len(model.position)
    bounds = ob.RealVectorBounds(dims)
    for axis, (lo, hi) in enumerate(((xmin, xmax), (ymin, ymax), (zmin, zmax))[:dims]):
        bounds.setLow(axis, lo)
        bounds.setHigh(axis, hi)
    sub.setBounds(bounds)
    return sub


def vehicle_count(space: ob.CompoundStateSpace) -> int:
    """Number of vehicles N of a joint space (its number of subspaces)."""
    return int(space.getSubspaceCount())


def _team(team: Team | int) -> Team:
    return Team.uniform(team) if isinstance(team, int | np.integer) else team


def state_to_array(state: ob.State, team: Team | int) -> np.ndarray:
    """OMPL joint state → the team's joint state row (an ``int`` N: N unicycles, (3N,)).

    Each vehicle's block is its model's :meth:`~estimation.models.VehicleModel.ompl_read`.
    """
    team = _team(team)
    parts = [m.ompl_read(state[i]) for i, m in enumerate(team.models)]
    return np.array([v for p in parts for v in p], dtype=float)


def array_to_state(row: np.ndarray, state: ob.State, team: Team | None = None) -> ob.State:
    """Write a joint state row into an OMPL joint state (returned).

    ``team`` gives the vehicles' blocks (default: unicycles, ``[x1, y1, θ1, …]`` (3N,)).
    """
    row = np.asarray(row, dtype=float)
    team = Team.of_state(row.shape[-1]) if team is None else team
    for i, (m, a) in enumerate(zip(team.models, team.state_offsets, strict=True)):
        m.ompl_write(state[i], row[a : a + m.state_dim()].tolist())
    return state


def path_to_array(path: og.PathGeometric, team: Team | int) -> np.ndarray:
    """The states of an ``og.PathGeometric`` as joint rows, shape (n, state_dim)."""
    return np.array([state_to_array(s, team) for s in path.getStates()])


# ---------------------------------------------------------------------- tree poses
def pose_width(team: Team) -> int:
    """Columns of a tree pose: 3 ``[x, y, θ]`` for a planar team, else 4 ``[x, y, θ, z]``."""
    return 3 if not any(team.has_altitude(i) for i in range(team.size)) else 4


def tree_poses(row: np.ndarray, team: Team) -> np.ndarray:
    """Joint state rows ``(..., state_dim)`` → tree poses ``(..., N, pose_width)``."""
    row = np.asarray(row, dtype=float)
    if pose_width(team) == 3:
        return layout.split_state(row)
    out = np.empty(row.shape[:-1] + (team.size, 4))
    for i in range(team.size):
        p = team.position_idx(i)
        out[..., i, 0] = row[..., p[0]]
        out[..., i, 1] = row[..., p[1]]
        out[..., i, 2] = row[..., team.heading_idx(i)]
        out[..., i, 3] = row[..., p[2]] if team.has_altitude(i) else team.altitudes[i]
    return out


def joint_row(poses: np.ndarray, team: Team) -> np.ndarray:
    """Tree poses ``(..., N, pose_width)`` → joint state rows ``(..., state_dim)``."""
    poses = np.asarray(poses, dtype=float)
    if pose_width(team) == 3:
        return layout.join_state(poses)
    out = np.empty(poses.shape[:-2] + (team.state_dim,))
    for i in range(team.size):
        p = team.position_idx(i)
        out[..., p[0]] = poses[..., i, 0]
        out[..., p[1]] = poses[..., i, 1]
        out[..., team.heading_idx(i)] = poses[..., i, 2]
        if team.has_altitude(i):
            out[..., p[2]] = poses[..., i, 3]
    return out


def pose_positions(poses: np.ndarray) -> np.ndarray:
    """Positions of tree poses: ``(..., 3)`` → ``(..., 2)``, ``(..., 4)`` → ``(..., 3)`` [m]."""
    poses = np.asarray(poses)
    return poses[..., :2] if poses.shape[-1] == 3 else poses[..., (0, 1, 3)]
