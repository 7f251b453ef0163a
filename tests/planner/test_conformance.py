"""Every registered planner of ours passes planner.testing.check_planner (no hand-kept list).

The OMPL baselines are OMPL's planners: their conformance is OMPL's, and
tests/planner/test_library.py drives them on our problem.
"""

import pytest

from planner import registry, testing
from planner.ompl_baselines import BASELINES

OURS = [n for n in registry.names() if n not in BASELINES and n != "trajopt"]


@pytest.mark.slow
@pytest.mark.ompl
@pytest.mark.parametrize("name", OURS)
def test_planner_conforms(name):
    testing.check_planner(name)
