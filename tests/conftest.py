"""Test configuration: derandomized hypothesis, and the Monte Carlo kernel warmed once.

The numba kernel compiles (or loads from its on-disk cache) in the session
fixture, before any test starts its clock, so no time-limited test pays for it.
It has one specialisation, so nothing later compiles again
(``tests/test_montecarlo.py::test_kernel_compiles_once`` pins that).
"""

import pytest
from hypothesis import settings

from estimation import montecarlo

settings.register_profile("coopnav", derandomize=True, deadline=None)
settings.load_profile("coopnav")


@pytest.fixture(scope="session", autouse=True)
def _warm_monte_carlo_kernel() -> None:
    montecarlo.warm_up()
