"""Sweeps: the scenario mapping and its overrides, the sweep file, cells, serial = Dask, the CLI."""

from __future__ import annotations

import csv
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.app import sweep as sw
from planner.problem.mapping import OverrideError, scenario_to_mapping, with_overrides
from planner.problem.scenario import (
    PRESETS,
    Beacon,
    Link,
    Vehicle,
    load_scenario,
    scenario_from_dict,
)

pytestmark = [pytest.mark.slow, pytest.mark.dask]

ROOT = Path(__file__).resolve().parents[3]
EXAMPLES = sorted((ROOT / "examples" / "scenarios").glob("*.toml"))


# --------------------------------------------------------------------------- mapping


@pytest.mark.parametrize("spec", [*PRESETS, *map(str, EXAMPLES)])
def test_mapping_round_trip_presets_and_examples(spec):
    s = load_scenario(spec)
    assert scenario_from_dict(scenario_to_mapping(s), s.source) == s


def test_mapping_round_trip_team_built_in_code():
    thesis = load_scenario("thesis")
    s = dataclasses.replace(
        thesis,
        vehicles=(*thesis.vehicles, Vehicle((0.0, 600.0, 0.0), (4000.0, 600.0))),
        links=(Link((1, 0)), Link((2, 1), max_range=500.0)),
        beacons=(Beacon((2000.0, 900.0), max_range=400.0, sigma_range=1.0),),
        initial_cov=(1.0, 1.0, 0.01) * 3,
        obstacles=(((1000.0, -200.0), (1200.0, -200.0), (1100.0, -100.0)),),
        planners={"rrt-cost": {"max_iterations": 10, "cost_reduce": "max"}},
    )
    m = scenario_to_mapping(s)
    assert m["links"] == [{"pair": [1, 2]}, {"pair": [2, 3], "max_range": 500.0}]
    assert scenario_from_dict(m, s.source) == s


positive = st.floats(1e-4, 10.0, allow_nan=False)


@settings(max_examples=40, deadline=None)
@given(
    noise=st.fixed_dictionaries(
        {"sigma_speed": positive, "sigma_turn_rate": st.floats(1e-4, 0.8)}  # within π over 140 s
    ),
    lane=st.floats(25.0, 900.0),
    heading=st.floats(-1.0, 1.0),
    bearing=st.booleans(),
    reach=st.one_of(st.none(), st.floats(10.0, 5000.0)),
)
def test_mapping_round_trip_of_read_scenarios(noise, lane, heading, bearing, reach):
    data = with_overrides(
        scenario_to_mapping(load_scenario("thesis")),
        {
            **{f"noise.{k}": v for k, v in noise.items()},
            "vehicles[1].start": [0.0, lane, heading],
            "vehicles[1].goal": [4000.0, lane],
            "sensors.measurements": ["range", "bearing"] if bearing else ["range"],
            "links": [{"pair": [2, 1]} | ({} if reach is None else {"max_range": reach})],
        },
    )
    s = scenario_from_dict(data, "test")
    assert scenario_from_dict(scenario_to_mapping(s), "test") == s


# --------------------------------------------------------------------------- overrides


def test_overrides_nested_indexed_and_planner_tables():
    base = scenario_to_mapping(load_scenario("thesis"))
    before = json.dumps(base)
    m = with_overrides(
        base,
        {
            "noise.sigma_turn_rate": 0.004,
            "vehicles[1].start": [0.0, 600.0, 0.0],
            "vehicles[1].goal": [4000.0, 600.0],
            "workspace.y": [-1000.0, 1500.0],
            "horizon": 150.0,
            "planners.rrt-cost.max_iterations": 7,
        },
    )
    assert json.dumps(base) == before  # the input is not changed
    s = scenario_from_dict(m, "test")
    assert s.noise.sigma_turn_rate == 0.004
    assert s.vehicles[1] == Vehicle((0.0, 600.0, 0.0), (4000.0, 600.0))
    assert s.vehicles[0] == load_scenario("thesis").vehicles[0]
    assert s.workspace[1] == (-1000.0, 1500.0)
    assert s.horizon == 150.0
    assert s.planners == {"rrt-cost": {"max_iterations": 7}}


def test_overrides_whole_optional_field():
    m = with_overrides(
        scenario_to_mapping(load_scenario("thesis")),
        {"beacons": [{"position": [2000.0, 900.0], "max_range": 400.0, "sigma_range": 1.0}]},
    )
    assert scenario_from_dict(m, "t").beacons == (Beacon((2000.0, 900.0), 400.0, 1.0),)


@pytest.mark.parametrize(
    ("key", "match"),
    [
        ("noize.sigma_range", r"^noize\.sigma_range: unknown top-level key 'noize' \(known: name"),
        ("noise.sigma_turn_rat", r"^noise\.sigma_turn_rat: no key 'sigma_turn_rat' in noise"),
        ("vehicles[2].start", r"^vehicles\[2\]\.start: index 2 out of range \(vehicles has 2"),
        ("vehicles.start", r"^vehicles\.start: vehicles is an array of tables; index it"),
        ("noise[0].sigma_range", r"^noise\[0\]\.sigma_range: noise is not an array of tables"),
        ("dt.x", r"^dt\.x: dt is a value, not a table"),
        ("beacons[0].position", r"^beacons\[0\]\.position: beacons is absent; set the whole"),
        ("a..b", r"^a\.\.b: bad segment ''"),
        ("vehicles[x].start", r"bad segment 'vehicles\[x\]'"),
        ("", r"expected a dotted key"),
    ],
)
def test_override_errors_name_the_key(key, match):
    with pytest.raises(OverrideError, match=match):
        with_overrides(scenario_to_mapping(load_scenario("thesis")), {key: 1.0})


def test_override_values_are_checked_by_the_scenario_reader():
    m = with_overrides(scenario_to_mapping(load_scenario("thesis")), {"noise.sigma_range": -1.0})
    with pytest.raises(ValueError, match=r"^x\.toml: noise\.sigma_range: expected a positive"):
        scenario_from_dict(m, "x.toml")


# --------------------------------------------------------------------------- sweep file

GOOD = """
scenario = "thesis"
planners = ["straight", "sine-inphase"]
seeds = 2
runs = 10
[grid]
"noise.sigma_turn_rate" = [0.002, 0.004]
"""


def _write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_sweep_file_read_and_cells_in_order(tmp_path):
    path = _write(
        tmp_path,
        GOOD + 'lane = { keys = ["vehicles[1].start", "vehicles[1].goal"], values = ['
        "[[0, 300, 0], [4000, 300]], [[0, 600, 0], [4000, 600]]], labels = [300, 600] }\n",
    )
    s = sw.load_sweep(path)
    assert s.planners == ("straight", "sine-inphase") and s.seeds == (1, 2)
    assert [a.name for a in s.axes] == ["noise.sigma_turn_rate", "lane"]
    cells = s.cells()
    assert len(cells) == 2 * 2 * 2 * 2
    assert [c.index for c in cells] == list(range(16))
    # last axis fastest, then planner, then seed
    assert [(c.point, c.planner, c.seed) for c in cells[:5]] == [
        ((0, 0), "straight", 1), ((0, 0), "straight", 2), ((0, 0), "sine-inphase", 1),
        ((0, 0), "sine-inphase", 2), ((0, 1), "straight", 1),
    ]  # fmt: skip
    assert cells[4].overrides == {
        "noise.sigma_turn_rate": 0.002,
        "vehicles[1].start": [0, 600, 0],
        "vehicles[1].goal": [4000, 600],
    }
    assert cells[4].labels == {"noise.sigma_turn_rate": 0.002, "lane": 600}
    assert cells[4].scenario().vehicles[1] == Vehicle((0.0, 600.0, 0.0), (4000.0, 600.0))


def test_sweep_scenario_file_relative_to_the_sweep_file(tmp_path):
    (tmp_path / "sub").mkdir()
    text = (ROOT / "examples" / "scenarios" / "team_beacon.toml").read_text()
    _write(tmp_path / "sub", text, "team.toml")
    s = sw.load_sweep(_write(tmp_path, 'scenario = "sub/team.toml"\nplanners = ["straight"]\n'))
    assert s.base == load_scenario(tmp_path / "sub" / "team.toml")
    assert s.seeds == (1,) and s.runs == 1000 and s.time_limit == 5.0 and s.axes == ()


BAD_SWEEPS = [
    ("scenario = 'thesis'\nplanners = ['straight']\nrun = 3\n", r"s\.toml: run: unknown key"),
    ("planners = ['straight']\n", r"s\.toml: scenario: missing"),
    ("scenario = 'nope.toml'\nplanners = ['straight']\n", r"s\.toml: scenario: .*nope\.toml: no"),
    ("scenario = 'thesis'\n", r"s\.toml: planners: missing"),
    ("scenario = 'thesis'\nplanners = []\n", r"s\.toml: planners: expected a non-empty list"),
    ("scenario = 'thesis'\nplanners = ['x']\n", r"s\.toml: planners\[0\]: unknown planner 'x'"),
    (
        "scenario = 'thesis'\nplanners = ['straight', 'straight']\n",
        r"s\.toml: planners\[1\]: 'straight' is listed twice",
    ),
    ("scenario = 'thesis'\nplanners = ['straight']\nseeds = 0\n", r"s\.toml: seeds: expected a"),
    (
        "scenario = 'thesis'\nplanners = ['straight']\nseeds = [1, 'a']\n",
        r"s\.toml: seeds\[1\]: expected an integer",
    ),
    (
        "scenario = 'thesis'\nplanners = ['straight']\nseeds = [3, 3]\n",
        r"s\.toml: seeds\[1\]: seed 3 is listed twice",
    ),
    ("scenario = 'thesis'\nplanners = ['straight']\nruns = 1\n", r"s\.toml: runs: expected an in"),
    (
        "scenario = 'thesis'\nplanners = ['straight']\ntime_limit = -1\n",
        r"s\.toml: time_limit: expected a positive",
    ),
    (
        "scenario = 'thesis'\nplanners = ['straight']\ngrid = 3\n",
        r"s\.toml: grid: expected a table",
    ),
    (
        "scenario = 'thesis'\nplanners = ['straight']\n[grid]\nnoise.sigma_range = [1, 2]\n",
        r"s\.toml: grid\.noise: expected a list of values.*quote a dotted key",
    ),
    (
        "scenario = 'thesis'\nplanners = ['straight']\n[grid]\n'noise.sigma_rang' = [1]\n",
        r"s\.toml: grid\.noise\.sigma_rang: noise\.sigma_rang: no key 'sigma_rang' in noise",
    ),
    (
        "scenario = 'thesis'\nplanners = ['straight']\n[grid]\n'noise.sigma_range' = []\n",
        r"s\.toml: grid\.noise\.sigma_range: expected a non-empty list",
    ),
    (
        "scenario = 'thesis'\nplanners = ['straight']\n[grid]\n'dt' = [0.1, 0.1]\n",
        r"s\.toml: grid\.dt: expected distinct values",
    ),
    (
        "scenario = 'thesis'\nplanners = ['straight']\n[grid]\n"
        "a = { keys = ['dt', 'horizon'], values = [[0.1]] }\n",
        r"s\.toml: grid\.a\.values\[0\]: expected a list of 2 values \(one per key\)",
    ),
    (
        "scenario = 'thesis'\nplanners = ['straight']\n[grid]\n"
        "a = { keys = ['dt'], values = [[0.1], [0.2]], labels = [1] }\n",
        r"s\.toml: grid\.a\.labels: expected a list of 2 labels",
    ),
    (
        "scenario = 'thesis'\nplanners = ['straight']\n[grid]\n"
        "a = { keys = ['dt'], values = [[0.1]], label = [1] }\n",
        r"s\.toml: grid\.a\.label: unknown key",
    ),
    (
        "scenario = 'thesis'\nplanners = ['straight']\n[grid]\n"
        "dt = [0.1]\na = { keys = ['dt'], values = [[0.2]] }\n",
        r"s\.toml: grid\.a: key dt is already set by grid axis 'dt'",
    ),
    ("scenario = 'thesis\n", r"s\.toml: invalid TOML"),
]


@pytest.mark.parametrize(("text", "match"), BAD_SWEEPS)
def test_sweep_file_errors_name_file_and_key(tmp_path, text, match):
    with pytest.raises(sw.SweepError, match=match):
        sw.load_sweep(_write(tmp_path, text))


def test_sweep_file_missing(tmp_path):
    with pytest.raises(sw.SweepError, match=r"none\.toml: no such sweep file"):
        sw.load_sweep(tmp_path / "none.toml")


def test_sweep_bad_base_scenario_planner_table(tmp_path):
    scen = _write(tmp_path, "[planners.straight]\nfoo = 1\n", "scen.toml")
    path = _write(tmp_path, f"scenario = '{scen.name}'\nplanners = ['straight']\n")
    with pytest.raises(sw.SweepError, match=r"s\.toml: scenario: .*scen\.toml: planners\.straight"):
        sw.load_sweep(path)


def test_sweep_file_sets_planner_tables_with_planner_names(tmp_path):
    text = (
        "scenario = 'thesis'\nplanner_names = ['straight', 'rrt-cost']\n"
        "[planners.rrt-cost]\nmax_iterations = 7\ncandidates = 4\n"
    )
    s = sw.load_sweep(_write(tmp_path, text))
    assert s.planners == ("straight", "rrt-cost")
    assert {c.scenario().planner_params("rrt-cost")["max_iterations"] for c in s.cells()} == {7}
    assert s.cells()[0].scenario().planner_params("rrt-cost") == {
        "max_iterations": 7,
        "candidates": 4,
    }


def test_sweep_planner_tables_alone_name_the_planners_and_merge_over_the_scenario(tmp_path):
    scen = _write(tmp_path, "[planners.rrt-cost]\ncandidates = 3\nspread = 0.5\n", "scen.toml")
    text = f"scenario = '{scen.name}'\n[planners.straight]\n[planners.rrt-cost]\ncandidates = 6\n"
    s = sw.load_sweep(_write(tmp_path, text))
    assert s.planners == ("straight", "rrt-cost")
    assert s.base.planner_params("rrt-cost") == {"candidates": 6, "spread": 0.5}


PLANNER_TABLE_ERRORS = [
    (
        "planner_names = ['rrt-cost']\n[planners.rrt-cost]\nbogus = 1\n",
        r"s\.toml: planners\.rrt-cost\.bogus: unknown key",
    ),
    (
        "planner_names = ['rrt-cost']\n[planners.rrt-cost]\nmax_iterations = 'x'\n",
        r"s\.toml: planners\.rrt-cost\.max_iterations: expected an integer",
    ),
    ("[planners.straight]\nbogus = 1\n", r"s\.toml: planners\.straight\.bogus: unknown key"),
    ("[planners.nope]\n", r"s\.toml: planners\.nope: unknown planner 'nope'"),
    (
        "planner_names = ['straight']\n[planners.nope]\n",
        r"s\.toml: planners\.nope: unknown planner",
    ),
    (
        "planners = ['straight']\nplanner_names = ['straight']\n",
        r"s\.toml: planner_names: expected either planner_names or a planners list",
    ),
    ("planner_names = []\n", r"s\.toml: planner_names: expected a non-empty list"),
]


@pytest.mark.parametrize(("text", "match"), PLANNER_TABLE_ERRORS)
def test_sweep_planner_table_errors_name_the_sweep_file_and_key(tmp_path, text, match):
    with pytest.raises(sw.SweepError, match=match):
        sw.load_sweep(_write(tmp_path, "scenario = 'thesis'\n" + text))


def _three_axis_sweep():
    axes = tuple(sw.Axis(k, (k,), ((v1,), (v2,)), (v1, v2)) for k, v1, v2 in (
        ("dt", 0.1, 0.2), ("speed", 30.0, 31.0), ("max_turn_rate", 0.15, 0.16)))  # fmt: skip
    return sw.Sweep("x", "thesis", load_scenario("thesis"), ("straight", "rrt-cost"), (1, 2), 10,
                    1.0, axes)  # fmt: skip


def test_a_grid_point_failed_on_every_seed_is_hatched_not_a_warning(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = _three_axis_sweep()
    rows = []
    for cell in s.cells():  # rrt-cost fails on every seed at the first grid point
        ok = not (cell.planner == "rrt-cost" and cell.point[:2] == (0, 0))
        rows.append({**cell.labels, "planner": cell.planner, "seed": cell.seed, "solved": ok,
                     "final_error_mean": 10.0 if cell.planner == "straight" else 8.0})  # fmt: skip
    sw.plot_gain(s, rows, tmp_path / "sweep.png")  # warnings are errors in the tests
    table = sw._median_of_finite(sw.gain_table(s, rows, "rrt-cost").reshape(2, 2, -1))
    assert np.isnan(table[0, 0]) and np.allclose(table[np.isfinite(table)], 0.8)
    fig, ax = plt.subplots()
    what = "team mean final error / best family's"
    sw._draw(ax, s, table, True, what)
    hatched = [p for p in ax.patches if p.get_hatch()]
    assert len(hatched) == 1 and hatched[0].get_xy() == (-0.5, -0.5)
    assert any(t.get_text() == "failed" for t in ax.texts)
    assert fig.axes[-1].get_ylabel().startswith(what)
    plt.close(fig)


# --------------------------------------------------------------------------- running


def _columns(rows):
    return [{k: v for k, v in r.items() if k not in sw.TIMING_COLUMNS} for r in rows]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """A tiny sweep (families, 10 runs) with one invalid grid value, run serially."""
    path = _write(
        tmp_path_factory.mktemp("tiny"),
        GOOD + "lane = { keys = ['vehicles[1].start'], values = [[[0, 300, 0]], [[0, 5, 0]]] }\n",
    )
    s = sw.load_sweep(path)
    return s, sw.run_cells(s.cells(), serial=True, progress=False)


def test_failing_cell_is_an_error_row(tiny):
    s, rows = tiny
    assert [r["cell"] for r in rows] == list(range(len(s.cells())))
    bad = [r for r in rows if r["lane"] == [[0, 5, 0]]]
    good = [r for r in rows if r["lane"] == [[0, 300, 0]]]
    assert len(bad) == len(good) == 8
    assert all(not r["solved"] and "closer than min_separation" in r["error"] for r in bad)
    assert all("final_error_mean" not in r for r in bad)
    assert all(r["solved"] and r["error"] == "" and r["final_error_mean"] > 0 for r in good)
    assert all(len({k for k in r if k.startswith("final_error_mean_")}) == 2 for r in good)


def test_no_plan_and_planning_error_are_error_rows(tmp_path):
    # 132 s: the straight line arrives at 133.4 s (a plan, rejected); sine-diff refuses to plan.
    path = _write(tmp_path, "scenario = 'thesis'\nplanners = ['straight', 'sine-diff']\n"
                  "runs = 10\n[grid]\nhorizon = [132.0]\n")  # fmt: skip
    straight, sine = sw.run_cells(sw.load_sweep(path).cells(), serial=True, progress=False)
    assert not straight["solved"] and not sine["solved"]
    assert straight["error"] == (
        "straight found a path but rejected it: arrives at 133.4 s, 1.4 s after the 132 s horizon"
    )
    assert sine["error"].startswith("preset:thesis: horizon: sine-diff: vehicle 1: the deadline")
    assert straight["planning_time_s"] > 0 and "final_error_mean" not in straight


def test_cell_equals_plan_py(tiny, tmp_path):
    from planner.app import cli

    s, rows = tiny
    (row,) = [
        r for r in rows
        if r["noise.sigma_turn_rate"] == 0.002 and r["lane"] == [[0, 300, 0]]
        and r["planner"] == "sine-inphase" and r["seed"] == 2
    ]  # fmt: skip
    scen = _write(tmp_path, "[noise]\nsigma_turn_rate = 0.002\n", "scen.toml")
    out = tmp_path / "out"
    argv = ["--scenario", str(scen), "--planner", "sine-inphase", "--runs", "10", "--seed", "2",
            "--out", str(out), "--no-plots", "--quiet"]  # fmt: skip
    assert cli.main(argv) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    want = sw.headline(metrics)
    assert {k: row[k] for k in want} == want
    assert row["final_error_mean_1"] == metrics["final_error"][0]["mean"]


def test_serial_and_dask_give_the_same_table(tiny):
    pytest.importorskip("distributed", reason="dask[distributed] (the sweep extra)")
    s, serial = tiny
    dask_rows = sw.run_cells(s.cells(), workers=2, progress=False)
    assert _columns(dask_rows) == _columns(serial)


def test_existing_scheduler_gives_the_same_table(tiny):
    distributed = pytest.importorskip("distributed", reason="dask[distributed] (the sweep extra)")
    s, serial = tiny
    # one in-process worker with one thread: the scheduler path without spawning processes
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=":0") as cluster:  # fmt: skip
        rows = sw.run_cells(s.cells(), scheduler=cluster.scheduler_address, progress=False)
    assert _columns(rows) == _columns(serial)


def test_outputs_csv_json_and_figure(tiny, tmp_path):
    s, rows = tiny
    paths = sw.write_outputs(tmp_path, s, rows)
    assert [p.name for p in paths] == ["results.csv", "sweep.json", "sweep.png"]
    table = list(csv.DictReader((tmp_path / "results.csv").read_text().splitlines()))
    assert [int(r["cell"]) for r in table] == list(range(len(rows)))
    assert [float(r["final_error_mean"]) for r in table if r["solved"] == "True"] == [
        r["final_error_mean"] for r in rows if r["solved"]
    ]
    data = json.loads((tmp_path / "sweep.json").read_text())
    assert data["sweep"]["planners"] == ["straight", "sine-inphase"]
    assert len(data["rows"]) == len(rows)
    assert (tmp_path / "sweep.png").stat().st_size > 0


def test_gain_is_the_ratio_to_the_best_family():
    s = sw.Sweep("x", "thesis", load_scenario("thesis"), ("straight", "sine-diff", "rrt-cost"),
                 (1, 2), 10, 1.0, (sw.Axis("dt", ("dt",), ((0.1,),), (0.1,)),))  # fmt: skip
    err = {("straight", 1): 10.0, ("sine-diff", 1): 8.0, ("rrt-cost", 1): 6.0,
           ("straight", 2): 10.0, ("sine-diff", 2): 12.0, ("rrt-cost", 2): 5.0}  # fmt: skip
    rows = [{"dt": 0.1, "planner": p, "seed": k, "solved": True, "final_error_mean": v}
            for (p, k), v in err.items()]  # fmt: skip
    # seed 1: 6 / 8, seed 2: 5 / 10; the median of the two
    assert sw.gain_table(s, rows, "rrt-cost").tolist() == [(6 / 8 + 5 / 10) / 2]
    assert sw.gain_table(s, rows, "straight").tolist() == [10.0]


# --------------------------------------------------------------------------- command line


def test_cli_bad_sweep_file_one_line_exit_2_nothing_written(tmp_path, capsys):
    path = _write(tmp_path, "scenario = 'thesis'\nplanners = ['nope']\n")
    out = tmp_path / "out"
    assert sw.main([str(path), "--out", str(out), "--serial"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "s.toml: planners[0]: unknown planner 'nope'" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


def test_cli_bad_arguments_exit_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        sw.main([str(tmp_path / "s.toml"), "--serial", "--workers", "2"])
    assert exc.value.code == 2
    assert "not allowed with argument" in capsys.readouterr().err


def test_cli_serial_writes_the_set(tmp_path, capsys):
    path = _write(tmp_path, "scenario = 'thesis'\nplanners = ['straight']\nruns = 10\n")
    out = tmp_path / "out"
    assert sw.main([str(path), "--out", str(out), "--serial", "--quiet"]) == 0
    assert sorted(p.name for p in out.iterdir()) == [
        ".coopnav-set",
        "results.csv",
        "sweep.json",
        "sweep.png",
    ]
    assert "1 cells (0 failed)" in capsys.readouterr().out
    # A second sweep into the same --out replaces the set (before: results.csv was
    # refused as a file plan.py does not write).
    assert sw.main([str(path), "--out", str(out), "--serial", "--quiet"]) == 0
    assert sorted(p.name for p in out.iterdir()) == [
        ".coopnav-set",
        "results.csv",
        "sweep.json",
        "sweep.png",
    ]


# --------------------------------------------------------------------------- issue 21: bounds

ONE = "scenario = 'thesis'\nplanners = ['straight']\nruns = 10\n"


def _one_line_exit_2(capsys, argv):
    """``sw.main(argv)``: exit 2 (returned, or argparse's SystemExit) and one line, no traceback."""
    try:
        code = sw.main(argv)
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2 and len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err.strip()


@pytest.mark.parametrize("address", ["not a url", "tcp://", "tcp://host:99999", "host:8786"])
def test_a_malformed_scheduler_address_is_one_line(tmp_path, capsys, address):
    # Before: a ValueError traceback from dask.
    path = _write(tmp_path, ONE)
    err = _one_line_exit_2(
        capsys, [str(path), "--out", str(tmp_path / "o"), "--scheduler", address]
    )
    assert "argument --scheduler: expected a scheduler address such as tcp://host:8786" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


def test_a_scheduler_that_does_not_answer_is_one_line(tmp_path, capsys, monkeypatch):
    # Before: a traceback after 45 s.  Port 9 (discard) has no scheduler.
    monkeypatch.setattr(sw, "CONNECT_TIMEOUT", 2.0)
    path = _write(tmp_path, ONE)
    out = tmp_path / "o"
    err = _one_line_exit_2(capsys, [str(path), "--out", str(out), "--scheduler", "tcp://127.0.0.1:9",
                                    "--quiet"])  # fmt: skip
    assert err.startswith(
        "error: --scheduler tcp://127.0.0.1:9: no Dask scheduler answered within 2 s"
    ), err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


def test_more_workers_than_cpus_are_refused(tmp_path, capsys):
    # Before: --workers 1000 started 1000 processes on 2 cores.
    path = _write(tmp_path, ONE)
    err = _one_line_exit_2(capsys, [str(path), "--workers", "1000"])
    assert "argument --workers: expected at most" in err and "got 1000" in err


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ("seeds = 100000000\n", f"seeds: expected a count in [1, {sw.MAX_CELLS}]"),
        (
            "seeds = 101\n[grid]\n'noise.sigma_range' = ["
            + ", ".join(str(1 + i) for i in range(100))
            + "]\n",
            "grid: 100 noise.sigma_range × 1 planners × 101 seeds = 10100 cells, more than 10000",
        ),
    ],  # fmt: skip
)
def test_a_sweep_beyond_its_cell_limit_is_one_line_before_any_work(tmp_path, capsys, text, says):
    # Before: seeds = 1e8 or a 2000 × 2000 grid printed and wrote nothing for minutes.
    path = _write(tmp_path, "scenario = 'thesis'\nplanners = ['straight']\n" + text)
    err = _one_line_exit_2(capsys, [str(path), "--out", str(tmp_path / "o"), "--serial"])
    assert err.startswith(f"error: {path}: {says}"), err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


def test_a_two_thousand_square_grid_is_refused_at_once(tmp_path, capsys):
    values = "[" + ", ".join(str(1.0 + i / 1000) for i in range(2000)) + "]"
    text = (f"scenario = 'thesis'\nplanners = ['straight']\n[grid]\n"
            f"'noise.sigma_range' = {values}\n'noise.sigma_speed' = {values}\n")  # fmt: skip
    path = _write(tmp_path, text)
    with pytest.raises(sw.SweepError, match="= 4000000 cells, more than 10000; split the sweep"):
        sw.load_sweep(path)


# --------------------------------------------------------------------------- airplanes

AIR_PAIR = Path(__file__).resolve().parents[3] / "examples" / "scenarios" / "air_pair.toml"


def test_a_sweep_runs_an_airplane_team(tmp_path, capsys):
    text = (f"scenario = '{AIR_PAIR}'\nplanners = ['straight']\nruns = 10\n"
            "[grid]\n'noise.sigma_climb_rate' = [0.05, 0.2]\n")  # fmt: skip
    out = tmp_path / "out"
    assert sw.main([str(_write(tmp_path, text)), "--out", str(out), "--serial", "--quiet"]) == 0
    with open(out / "results.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["solved"] for r in rows] == ["True", "True"]
    # the climb-rate noise reaches the airplanes' errors
    assert float(rows[0]["final_error_mean"]) != float(rows[1]["final_error_mean"])


def test_a_sweep_refuses_a_planar_planner_on_an_airplane_team_in_one_line(tmp_path, capsys):
    text = f"scenario = '{AIR_PAIR}'\nplanners = ['straight', 'trajopt']\nruns = 10\n"
    out = tmp_path / "out"
    assert sw.main([str(_write(tmp_path, text)), "--out", str(out), "--serial", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "planner 'trajopt' plans unicycle teams only" in err[0]
    assert not out.exists()
