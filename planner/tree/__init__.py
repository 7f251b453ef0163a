"""The RRT variants of thesis §4.8–4.10 on one time-stamped tree, as OMPL planners.

Importing this package registers them with :mod:`planner.registry`, in CLI order:
``rrt`` (:mod:`~planner.tree.rrt`), ``rrt-iterative`` (:mod:`~planner.tree.iterative`)
and ``rrt-cost`` (:mod:`~planner.tree.cost_rrt`).  The shared parts: :mod:`~planner.tree.tree`
(storage, nearest node, results), :mod:`~planner.tree.steer` (joint steering),
:mod:`~planner.tree.sampling` (informed targets), :mod:`~planner.tree.goals` (the
problem's goal as the tree asks it), :mod:`~planner.tree.base` (the ``ob.Planner``)
and :mod:`~planner.tree.params` (their tuning).
"""

from planner.registry import register
from planner.tree.base import tree_factory, tree_plan
from planner.tree.cost_rrt import CostRRT
from planner.tree.iterative import IterativeRRT
from planner.tree.params import CostRRTParams, IterativeParams, TreeParams
from planner.tree.rrt import RRT

#: name → (class, description), in CLI order.
_VARIANTS = {
    "rrt": (RRT, "thesis Algorithm 1: RRT on the joint Dubins space"),
    "rrt-iterative": (
        IterativeRRT,
        "thesis Algorithm 2: vehicles take turns, least predicted error of n follower candidates",
    ),
    "rrt-cost": (
        CostRRT,
        "thesis Algorithm 3: extend toward the least predicted error of n candidates",
    ),
}

for _name, (_cls, _description) in _VARIANTS.items():
    register(
        _name, _description, params=_cls.Params, factory=tree_factory(_cls, _name), spatial=True
    )(tree_plan(_cls, _name))

__all__ = ["RRT", "CostRRT", "CostRRTParams", "IterativeRRT", "IterativeParams", "TreeParams"]
