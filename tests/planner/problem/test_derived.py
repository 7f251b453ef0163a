"""A scenario's filter configuration, sensor suite and free space are derived once."""

import dataclasses
import json

import pytest

from planner.app import cli
from planner.problem import derived, filtering, geometry
from planner.problem.derived import derive
from planner.problem.scenario import load_scenario


@pytest.fixture()
def constructions(monkeypatch):
    """Counts of ``sensor_suite``, ``filter_config`` and ``FreeSpace`` builds."""
    counts = {"sensor_suite": 0, "filter_config": 0, "FreeSpace": 0}
    for name in ("sensor_suite", "filter_config"):
        real = getattr(filtering, name)

        def counting(*a, _real=real, _name=name, **kw):
            counts[_name] += 1
            return _real(*a, **kw)

        monkeypatch.setattr(filtering, name, counting)
    init = geometry.FreeSpace.__init__

    def counting_init(self, *a, **kw):
        counts["FreeSpace"] += 1
        init(self, *a, **kw)

    monkeypatch.setattr(geometry.FreeSpace, "__init__", counting_init)
    return counts


def test_derive_returns_one_object_per_scenario_and_a_new_one_for_a_changed_scenario():
    sc = load_scenario("examples/scenarios/limited_range.toml")
    d = derive(sc)
    assert derive(sc) is d
    assert d.config is d.config and d.free is d.free and d.config.sensors is d.sensors
    other = dataclasses.replace(sc, min_separation=50.0)
    assert derive(other) is not d
    assert derive(other).free.min_separation == 50.0 and d.free.min_separation == 20.0


def test_the_memo_is_dropped_with_its_scenario():
    sc = load_scenario("thesis")
    derive(sc)
    key = id(sc)
    assert key in derived._MEMO
    del sc
    assert key not in derived._MEMO


def test_one_plan_py_call_builds_each_derived_object_once(constructions, tmp_path):
    # load, search (rrt-cost), starts (straight, spread-pass), refinement, checks, Monte
    # Carlo, metrics: one call.  A sensing range, and rrt-cost capped at 40 iterations (it
    # solves in 15 or so) so that its plan comes inside the search share on a busy machine
    # and the refinement runs.
    scenario = tmp_path / "capped.toml"
    capped = "[sensors]\nmax_range = 2000.0\n\n[planners.rrt-cost]\nmax_iterations = 40\n"
    scenario.write_text(capped)
    out = tmp_path / "out"
    argv = ["--scenario", str(scenario), "--time-limit", "5",
            "--runs", "20", "--no-plots", "--quiet", "--out", str(out)]  # fmt: skip
    assert cli.main(argv) == 0
    assert constructions == {"sensor_suite": 1, "filter_config": 1, "FreeSpace": 1}
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["planner"].endswith("+refine")  # the whole pipeline ran
