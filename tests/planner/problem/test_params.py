"""The typed reader of [planners.NAME] tables: every field type, every error on one line."""

import dataclasses
from dataclasses import dataclass, field, replace

import pytest

from planner.problem.params import field_types, parameter_names, read_params, scenario_params
from planner.problem.scenario import Scenario, ScenarioError
from planner.problem.tables import Table


@dataclass(frozen=True)
class Demo:
    count: int = 3
    rate: float = 0.5
    label: str = "a"
    mode: str = field(default="x", metadata={"choices": ("x", "y")})
    flag: bool = False
    pair: tuple[float, float] = (1.0, 2.0)
    many: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if self.rate > 1.0:
            raise ValueError(f"expected rate ≤ 1, got {self.rate}")


def read(data):
    return read_params(Demo, Table(data, "run.toml", "planners.demo"))


def test_empty_table_gives_the_defaults():
    assert read({}) == Demo()


def test_every_field_type_is_converted():
    got = read(
        {
            "count": 7.0,
            "rate": 1,
            "label": "b",
            "mode": "y",
            "flag": True,
            "pair": [3, 4.5],
            "many": [1, 2, 3],
        }
    )
    assert got == Demo(7, 1.0, "b", "y", True, (3.0, 4.5), (1.0, 2.0, 3.0))
    assert type(got.count) is int and type(got.rate) is float
    assert all(type(v) is float for v in got.pair + got.many)


BAD = {
    "unknown key": (
        {"cuont": 1},
        r"^run\.toml: planners\.demo\.cuont: unknown key \(allowed: count, flag, label, many, "
        r"mode, pair, rate\)$",
    ),
    "int from string": ({"count": "abc"}, r"planners\.demo\.count: expected an integer, got str"),
    "int from fraction": ({"count": 2.5}, r"planners\.demo\.count: expected an integer, got float"),
    "int from bool": ({"count": True}, r"planners\.demo\.count: expected an integer, got bool"),
    "int from inf": ({"count": float("inf")}, r"planners\.demo\.count: expected an integer"),
    "float from string": ({"rate": "x"}, r"planners\.demo\.rate: expected a number, got str 'x'"),
    "float from bool": ({"rate": False}, r"planners\.demo\.rate: expected a number, got bool"),
    "float nan": ({"rate": float("nan")}, r"planners\.demo\.rate: expected a finite number"),
    "str from int": ({"label": 3}, r"planners\.demo\.label: expected a string, got int 3"),
    "choice": ({"mode": "z"}, r"planners\.demo\.mode: expected one of 'x', 'y', got 'z'"),
    "bool from int": ({"flag": 1}, r"planners\.demo\.flag: expected true or false, got int 1"),
    "pair too long": ({"pair": [1, 2, 3]}, r"planners\.demo\.pair: expected a list of 2 numbers"),
    "pair element": ({"pair": [1, "a"]}, r"planners\.demo\.pair\[1\]: expected a number, got str"),
    "many not a list": ({"many": 1.0}, r"planners\.demo\.many: expected a list of numbers"),
    "post_init": ({"rate": 2.0}, r"^run\.toml: planners\.demo: expected rate ≤ 1, got 2\.0$"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_values_are_one_line_naming_file_table_and_key(case):
    data, match = BAD[case]
    with pytest.raises(ScenarioError, match=match) as info:
        read(data)
    assert len(str(info.value).splitlines()) == 1


def test_keyword_parameters_are_reported_under_where():
    assert read_params(Demo, {"count": 4}, "make_planner(demo)") == Demo(count=4)
    with pytest.raises(ScenarioError, match=r"^make_planner\(demo\): count: expected an integer"):
        read_params(Demo, {"count": "x"}, "make_planner(demo)")
    with pytest.raises(ScenarioError, match=r"^make_planner\(demo\): expected rate ≤ 1, got 3\.0$"):
        read_params(Demo, {"rate": 3.0}, "make_planner(demo)")


def test_table_that_is_not_a_table():
    with pytest.raises(ScenarioError, match=r"^run\.toml: planners\.demo: expected a table"):
        read_params(Demo, Table(3, "run.toml", "planners.demo"))  # type: ignore[arg-type]


def test_scenario_params_reads_the_scenario_table():
    sc = replace(Scenario(), planners={"demo": {"count": 9}}, source="s.toml")
    assert scenario_params(Demo, sc, "demo") == Demo(count=9)
    assert scenario_params(Demo, sc, "other") == Demo()
    with pytest.raises(ScenarioError, match=r"^s\.toml: planners\.demo\.count: expected an int"):
        scenario_params(Demo, replace(sc, planners={"demo": {"count": "x"}}), "demo")


def test_a_planner_without_parameters_accepts_only_an_empty_table():
    sc = replace(Scenario(), planners={"plain": {}, "bad": {"bogus": 1}}, source="s.toml")
    assert scenario_params(None, sc, "plain") is None
    assert scenario_params(None, sc, "absent") is None
    with pytest.raises(
        ScenarioError, match=r"^s\.toml: planners\.bad\.bogus: unknown key \(allowed: none\)$"
    ):
        scenario_params(None, sc, "bad")


def test_field_types_and_names():
    assert parameter_names(Demo) == ["count", "rate", "label", "mode", "flag", "pair", "many"]
    assert field_types(Demo)["pair"] == tuple[float, float]


@dataclass(frozen=True)
class Unsupported:
    things: list[int] = dataclasses.field(default_factory=list)


@dataclass(frozen=True)
class NoDefault:
    count: int


def test_parameter_classes_the_reader_cannot_read_are_type_errors():
    with pytest.raises(TypeError, match=r"Unsupported\.things: unsupported parameter type"):
        read_params(Unsupported, Table({}, "s", "planners.x"))
    with pytest.raises(TypeError, match=r"NoDefault\.count: a planner parameter needs a default"):
        read_params(NoDefault, Table({}, "s", "planners.x"))
    with pytest.raises(TypeError, match=r"expected a dataclass of planner parameters"):
        read_params(dict, Table({}, "s", "planners.x"))
