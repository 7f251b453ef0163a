"""Fixtures the planner tests share."""

import pytest

from planner import registry
from planner.registry import Entry


@pytest.fixture()
def counted(monkeypatch):
    """A ``counted`` planner that records its calls and plans ``straight``."""
    calls = []
    straight = registry.get("straight")

    def plan(scenario, **kw):
        calls.append(1)
        return straight(scenario, **kw)

    monkeypatch.setitem(registry._REGISTRY, "counted", Entry("counted", "test double", plan))
    return calls
