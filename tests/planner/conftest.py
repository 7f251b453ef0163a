"""Fixtures the planner tests share."""

import time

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


class FakeClock:
    """A ``time.perf_counter`` that moves only when told: ``advance(s)``, or ``tick`` per read.

    Time-limit tests run on it, so that what they pin (how much work a planner
    starts before its deadline) does not depend on the machine's speed or load.
    """

    def __init__(self, tick: float = 0.0) -> None:
        self.now = 1000.0  # [s]
        self.tick = tick

    def __call__(self) -> float:
        self.now += self.tick
        return self.now

    def advance(self, seconds: float) -> None:
        """Let ``seconds`` [s] pass."""
        self.now += seconds


@pytest.fixture()
def fake_clock(monkeypatch):
    """``time.perf_counter`` replaced by a :class:`FakeClock` (standing still until told)."""
    clock = FakeClock()
    monkeypatch.setattr(time, "perf_counter", clock)
    return clock
