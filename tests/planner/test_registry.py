"""The planner registry: entries, their parameter tables, and the verdict on a trajectory."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from planner import registry
from planner.families import straight_positions
from planner.problem.params import field_types
from planner.problem.scenario import Scenario, ScenarioError, load_scenario
from planner.problem.trajectory import Trajectory
from planner.registry import checked_result

FAMILIES = ("straight", "sine-inphase", "sine-outphase", "sine-diff")
OBSTACLES = Path(__file__).resolve().parents[2] / "examples" / "scenarios" / "obstacles.toml"


def with_tables(**tables):
    return dataclasses.replace(Scenario(), planners=tables, source="run.toml")


@pytest.mark.parametrize("name", registry.names())
def test_every_entry_reads_an_empty_table_to_its_defaults(name):
    e = registry.entry(name)
    expected = None if e.params is None else e.params()
    assert e.read_params(with_tables(**{name: {}})) == expected


@pytest.mark.parametrize("name", [n for n in registry.names() if registry.entry(n).params])
def test_every_parameter_class_is_one_the_reader_reads(name):
    assert set(field_types(registry.entry(name).params)) == {
        f.name for f in dataclasses.fields(registry.entry(name).params)
    }


@pytest.mark.parametrize("name", registry.names())
def test_only_the_families_and_trajopt_lack_an_ompl_factory(name):
    # trajopt refines many plans (families, rrt-cost seeds): it is no single OMPL planner
    assert (registry.entry(name).factory is None) == (name in (*FAMILIES, "trajopt"))


def test_check_tables_accepts_good_tables():
    registry.check_tables(with_tables(**{"sine-diff": {"wavelengths": [600.0, 700.0]}}))
    registry.check_tables(with_tables(**{"rrt-cost": {"max_iterations": 5}, "straight": {}}))
    registry.check_tables(with_tables(**{"ompl-rrt": {"max_iterations": 5}}))


@pytest.mark.parametrize(
    ("tables", "match"),
    [
        (
            {"rrt-cots": {}},
            r"^run\.toml: planners\.rrt-cots: unknown planner \(known: straight, .*rrt-cost.*\)$",
        ),
        ({"straight": {"bogus": 1}}, r"^run\.toml: planners\.straight\.bogus: unknown key"),
        (
            {"ompl-rrt": {"max_iterations": "abc"}},
            r"^run\.toml: planners\.ompl-rrt\.max_iterations: expected an integer, got str 'abc'$",
        ),
        ({"rrt-cost": {"candidats": 3}}, r"^run\.toml: planners\.rrt-cost\.candidats: unknown key"),
        ({"sine-diff": {"wavelengths": [1.0]}}, r"planners\.sine-diff: expected 2 to 8 wavel"),
    ],
)
def test_check_tables_rejects_bad_tables_in_one_line(tables, match):
    with pytest.raises(ScenarioError, match=match) as info:
        registry.check_tables(with_tables(**tables))
    assert len(str(info.value).splitlines()) == 1


def test_names_are_in_module_order_whichever_module_was_imported_first():
    # Before: importing planner.ompl_baselines before the registry listed the baselines first.
    import planner.ompl_baselines  # noqa: F401

    names = registry.names()
    families = [n for n in names if n in FAMILIES]
    baselines = [n for n in names if n.startswith("ompl-")]
    assert names[: len(families)] == families and names[-len(baselines) :] == baselines


def test_unknown_name_and_double_registration():
    with pytest.raises(KeyError, match=r"unknown planner 'nope' \(known: straight, "):
        registry.entry("nope")
    with pytest.raises(ValueError, match="planner 'straight' registered twice"):
        registry.register("straight", "again")(lambda *a, **k: None)
    assert registry.names().count("straight") == 1


def test_checked_result_keeps_a_rejected_path_and_says_why():
    sc = dataclasses.replace(load_scenario(OBSTACLES), horizon=120.0)
    traj = Trajectory.from_positions(sc.dt, tuple(straight_positions(sc, i) for i in range(2)))
    result = checked_result(traj, sc, 0.5, {})
    late = max(traj.arrival_time)
    assert not result.solved and result.trajectory is traj
    assert result.info["violations"] == [
        *traj.violations(sc),
        f"arrives at {late:.1f} s, {late - 120.0:.1f} s after the 120 s horizon",
    ]
    assert any("enters obstacle" in v for v in result.info["violations"])
    ok = checked_result(traj, load_scenario("thesis"), 0.5, {})
    assert ok.solved and "violations" not in ok.info
    assert np.isclose(ok.planning_time_s, 0.5)
