"""Planning costs built on :mod:`estimation`, behind one interface and looked up by name.

:mod:`~planner.costs.base` holds the interface (a cost's :meth:`~base.Cost.evaluate`
of a whole plan, and the tree's optional incremental form), the registry and the
reader of ``[planners.<name>.cost]`` tables; each cost is one module that
registers itself: ``rollout`` (predicted final error), ``sampled`` (simulated
EKF runs over each edge) and ``gramian`` (observability).  Costs of other
installed packages arrive through the ``coopnav.costs`` entry points.
"""

from planner.costs import gramian, rollout, sampled  # noqa: F401 - importing registers them
from planner.costs.base import (
    Candidates,
    Cost,
    CostSpec,
    Incremental,
    cost_class,
    cost_field,
    cost_names,
    make_cost,
    prepare_cost,
    read_cost_table,
    register_cost,
)

__all__ = [
    "Candidates",
    "Cost",
    "CostSpec",
    "Incremental",
    "cost_class",
    "cost_field",
    "cost_names",
    "make_cost",
    "prepare_cost",
    "read_cost_table",
    "register_cost",
]
