"""What a scenario implies, derived once: sensor suite, filter configuration, free space.

A :class:`~planner.problem.scenario.Scenario` is frozen, so everything the layers
read off it (the estimation layer's :class:`~estimation.rollout.FilterConfig` and
its :class:`~estimation.sensors.SensorSuite`, the :class:`FreeSpace` that every
position check uses) is a function of it alone.
:func:`derive` builds those once per scenario object, on first use, and every
later call on the same object returns the same :class:`Derived`: a pipeline call
(search, starts, refinement, checks, costs, Monte Carlo) builds each of them once,
not once per layer or per plan checked.

A changed scenario is a new object (``dataclasses.replace``), so it gets its own
:class:`Derived`; nothing can go stale.  The memo is keyed by the object's
identity and dropped when the scenario is garbage-collected (not pickled with it).
"""

from __future__ import annotations

import weakref
from functools import cached_property
from typing import TYPE_CHECKING

from planner.problem.geometry import FreeSpace

if TYPE_CHECKING:
    from estimation.rollout import FilterConfig
    from estimation.sensors import SensorSuite
    from planner.problem.scenario import Scenario


class Derived:
    """The scenario's sensor suite, filter configuration and free space, each built once.

    Each attribute is built on first access (so a scenario being validated can ask
    for its free space before its sensors are known to be sound) and kept.  Treat
    the values as read-only: they are shared by every layer.

    Parameters
    ----------
    scenario : Scenario
    """

    def __init__(self, scenario: Scenario) -> None:
        self._scenario = weakref.ref(scenario)

    @property
    def scenario(self) -> Scenario:
        """The scenario these were derived from."""
        s = self._scenario()
        if s is None:  # pragma: no cover - the memo is dropped with its scenario
            raise RuntimeError("the scenario of this Derived is gone")
        return s

    @cached_property
    def sensors(self) -> SensorSuite:
        """:func:`planner.problem.filtering.sensor_suite` of the scenario."""
        from planner.problem.filtering import sensor_suite

        return sensor_suite(self.scenario)

    @cached_property
    def config(self) -> FilterConfig:
        """:func:`~planner.problem.filtering.filter_config` of the scenario, on :attr:`sensors`."""
        from planner.problem.filtering import filter_config

        return filter_config(self.scenario, sensors=self.sensors)

    @cached_property
    def free(self) -> FreeSpace:
        """:class:`FreeSpace` of the scenario (its own team)."""
        return FreeSpace(self.scenario)


_MEMO: dict[int, Derived] = {}


def derive(scenario: Scenario) -> Derived:
    """The one :class:`Derived` of ``scenario`` (built on the first call for this object)."""
    key = id(scenario)
    d = _MEMO.get(key)
    if d is not None and d._scenario() is scenario:
        return d
    d = Derived(scenario)
    _MEMO[key] = d
    weakref.finalize(scenario, _MEMO.pop, key, None)
    return d


__all__ = ["Derived", "derive"]
