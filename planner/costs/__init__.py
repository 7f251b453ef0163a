"""Planning costs built on :mod:`estimation`, behind one protocol and looked up by name.

:mod:`~planner.costs.base` holds the protocol and the registry; each cost is one
module that registers itself: ``rollout`` (predicted final error),
``sampled`` (simulated EKF runs over each edge) and ``gramian`` (observability).
"""

from planner.costs import gramian, rollout, sampled  # noqa: F401 - importing registers them
from planner.costs.base import (
    Candidates,
    Cost,
    cost_names,
    make_cost,
    prepare_cost,
    register_cost,
)

__all__ = ["Candidates", "Cost", "cost_names", "make_cost", "prepare_cost", "register_cost"]
