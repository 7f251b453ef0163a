"""The OMPL benchmark database (issue 10, item 1): coopnav benchmark --ompl-benchmark.

One small run (rrt-cost bounded by iterations, OMPL's RRTConnect by class name, two
runs each, 50 Monte Carlo runs per plan) is shared by the database tests; every
planner is bounded by iterations or stops at its first solution, so the time
limit is only a backstop.
"""

from __future__ import annotations

import gc
import importlib
import math
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from planner import evaluate, make_planner, make_problem, solution_trajectory
from planner.app import benchmark
from planner.problem.scenario import load_scenario

pytestmark = [pytest.mark.slow, pytest.mark.ompl]

ROOT = Path(__file__).resolve().parents[3]
RUNS, MC_RUNS, ITERATIONS = 2, 50, 40
MC_COLUMNS = [f"mc_final_error_{s}_v{i}" for i in (1, 2) for s in ("mean", "rmse", "p95")]


def _example():
    return importlib.import_module("planner.app.benchmark_planners")


@pytest.fixture(scope="module")
def example():
    return _example()


@pytest.fixture(scope="module")
def small_run(example, tmp_path_factory):
    out = tmp_path_factory.mktemp("bench") / "out"
    argv = ["--ompl-benchmark", "--planners", "rrt-cost", "RRTConnect", "--seeds", str(RUNS),
            "--runs", str(MC_RUNS), "--max-iterations", str(ITERATIONS), "--time-limit", "60",
            "--scenarios", "thesis", "--out", str(out)]  # fmt: skip
    assert example.main(argv) == 0
    return out


def _rows(db: Path, sql: str, *args) -> list[tuple]:
    with sqlite3.connect(db) as conn:
        return conn.execute(sql, args).fetchall()


def test_outputs_written(small_run):
    names = sorted(p.name for p in small_run.iterdir())
    assert names == [
        "ompl_benchmark.md",
        "ompl_thesis.db",
        "ompl_thesis.log",
        "ompl_thesis_convergence.png",
        "ompl_thesis_mc_error.png",
    ]
    for png in small_run.glob("*.png"):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_planners_logged_under_ompl_names(small_run):
    names = [r[0] for r in _rows(small_run / "ompl_thesis.db", "SELECT name FROM plannerConfigs")]
    assert names == ["geometric_rrt-cost", "geometric_RRTConnect"]


def test_our_planners_settings_hold_their_coopnav_parameters(small_run):
    rows = _rows(small_run / "ompl_thesis.db", "SELECT name, settings FROM plannerConfigs")
    # the converter joins "key = value" lines with ";"
    settings = {
        name: dict(item.strip().split(" = ", 1) for item in text.split(";") if item.strip())
        for name, text in rows
    }
    ours = settings["geometric_rrt-cost"]
    assert ours["coopnav.max_iterations"] == str(ITERATIONS)
    assert ours["coopnav.candidates"] == "10" and ours["coopnav.cost_mode"] == "rollout"
    assert "longest_valid_segment_fraction" in ours  # OMPL's own settings are kept
    assert not any(k.startswith("coopnav.") for k in settings["geometric_RRTConnect"])


def test_coopnav_settings_follow_the_scenario_table_and_overrides():
    import dataclasses

    base = load_scenario("thesis")
    scenario = dataclasses.replace(base, planners={"rrt-cost": {"candidates": 4}})
    got = benchmark.coopnav_settings("rrt-cost", scenario, {"max_iterations": 9})
    assert got["coopnav.candidates"] == "4" and got["coopnav.max_iterations"] == "9"
    assert got != benchmark.coopnav_settings("rrt-cost", base)  # two configurations differ
    assert benchmark.coopnav_settings("RRTstar", base) == {}


def test_every_run_has_predicted_and_monte_carlo_errors(small_run):
    rows = benchmark.read_runs(small_run / "ompl_thesis.db")
    assert [r["planner"] for r in rows] == ["geometric_rrt-cost"] * RUNS + [
        "geometric_RRTConnect"
    ] * RUNS
    for r in rows:
        assert r["solved"] == 1
        values = [r[c] for c in ["predicted_final_error", "mc_final_error_mean", *MC_COLUMNS]]
        assert all(v is not None and math.isfinite(v) and v > 0 for v in values), r["planner"]
        # The headline is the mean over vehicles of the per-vehicle columns.
        means = [r["mc_final_error_mean_v1"], r["mc_final_error_mean_v2"]]
        assert r["mc_final_error_mean"] == pytest.approx(np.mean(means), rel=1e-12)
        pred = [r["predicted_final_error_v1"], r["predicted_final_error_v2"]]
        assert r["predicted_final_error"] == pytest.approx(np.mean(pred), rel=1e-12)
        # RMSE ≥ mean (Jensen).
        assert r["mc_final_error_rmse_v1"] >= r["mc_final_error_mean_v1"]
    mc = _rows(small_run / "ompl_thesis.db", "SELECT mc_runs, mc_seed FROM experiments")
    assert mc == [(MC_RUNS, 1)]


def test_monte_carlo_belongs_to_the_logged_plan(small_run):
    """The first rrt-cost run is the plan the library makes with the same seed and bound."""
    scenario = load_scenario("thesis")
    problem = make_problem(scenario, 1)
    planner = make_planner("rrt-cost", problem, 1, max_iterations=ITERATIONS)
    problem.setup.setPlanner(planner)
    problem.setup.solve(60.0)
    trajectory = solution_trajectory(problem)
    del planner
    problem.release()
    gc.collect()
    final = evaluate(trajectory, scenario, runs=MC_RUNS, seed=1).metrics["final_error"]
    first = benchmark.read_runs(small_run / "ompl_thesis.db")[0]
    assert first["planner"] == "geometric_rrt-cost"
    for i, f in enumerate(final, 1):
        for s in ("mean", "rmse", "p95"):
            assert first[f"mc_final_error_{s}_v{i}"] == pytest.approx(f[s], rel=1e-9)
    assert first["arrival_time"] == pytest.approx(max(trajectory.arrival_time))


def test_progress_rows_for_rrt_cost(small_run):
    db = small_run / "ompl_thesis.db"
    progress = benchmark.read_progress(db)
    assert list(progress) == ["geometric_rrt-cost"]
    runs = {r["id"]: r for r in benchmark.read_runs(db)}
    series = progress["geometric_rrt-cost"]
    assert len(series) == RUNS
    ids = [r[0] for r in _rows(db, "SELECT DISTINCT runid FROM progress ORDER BY runid")]
    for run_id, (t, value) in zip(ids, series, strict=True):
        assert len(t) >= 1 and np.all(np.diff(t) > 0)
        # The anytime best never gets worse, and ends at the logged plan's prediction.
        assert np.all(np.diff(value) <= 1e-9)
        assert value[-1] == pytest.approx(runs[run_id]["predicted_final_error"], rel=1e-9)
        assert t[-1] == pytest.approx(runs[run_id]["time"], abs=1e-5)


def test_printed_table_reads_the_database(small_run):
    text = (small_run / "ompl_benchmark.md").read_text()
    lines = [line for line in text.splitlines() if line.startswith("| geometric_")]
    assert [line.split(" | ")[0] for line in lines] == [
        "| geometric_rrt-cost",
        "| geometric_RRTConnect",
    ]
    assert all(f"{RUNS}/{RUNS} | {RUNS}/{RUNS}" in line for line in lines)
    assert "nan" not in text


def test_baseline_names_log_as_ompl_names():
    """``ompl-rrt`` is logged as OMPL's RRT; naming one OMPL planner twice is refused."""
    scenario = load_scenario("thesis")
    out = benchmark.run_benchmark(scenario, ["ompl-rrt"], time_limit=60.0, runs=1, mc_runs=2)
    assert list(out) == ["geometric_RRT"]
    with pytest.raises(benchmark.BenchmarkError, match="logged as geometric_RRTConnect"):
        benchmark.run_benchmark(scenario, ["ompl-rrtconnect", "RRTConnect"], runs=1, mc_runs=2)


@pytest.mark.parametrize(
    ("planners", "match"),
    [
        (["NoSuchPlanner"], "unknown planner 'NoSuchPlanner': neither ours"),
        (["rrtstar"], "unknown planner 'rrtstar'"),
        (["SimpleSetup"], "unknown planner 'SimpleSetup'"),  # in ompl.geometric, not a planner
        (["straight"], "straight designs a trajectory"),
        (["RRT", "RRT"], "planner given twice: RRT"),
    ],
)
def test_resolve_refuses(planners, match):
    with pytest.raises(benchmark.BenchmarkError, match=match):
        benchmark.resolve(planners)


@pytest.mark.parametrize(
    ("planners", "match"),
    [
        (["KPIECE1"], "KPIECE1 cannot run on this problem: No projection evaluator specified"),
        (["PRM"], "PRM is multithreaded: its threads and our Python validity checker deadlock"),
        # AORRTC, built and set up before KPIECE1 is refused, is released without a crash.
        (["AORRTC", "KPIECE1"], "KPIECE1 cannot run on this problem"),
    ],
)
def test_ompl_planners_this_problem_cannot_run(planners, match):
    with pytest.raises(benchmark.BenchmarkError, match=match):
        benchmark.run_benchmark(load_scenario("thesis"), planners, runs=1, mc_runs=2)


def test_bad_monte_carlo_runs_refused():
    with pytest.raises(benchmark.BenchmarkError, match="expected 2 to 10000000 Monte Carlo runs"):
        benchmark.run_benchmark(load_scenario("thesis"), ["RRT"], mc_runs=1)


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        (["--ompl-benchmark", "--planners", "rrt-cost", "BITstarr"], "unknown planner 'BITstarr'"),
        (["--ompl-benchmark", "--planners", "sine-diff"], "sine-diff designs a trajectory"),
        (["--planners", "RRTstar"], "RRTstar is an OMPL planner class: it runs with"),
        (["--planners", "nope"], "unknown planner 'nope'"),
    ],
)
def test_bad_name_is_one_line_exit_2(example, tmp_path, capsys, extra, match):
    out = tmp_path / "out"
    assert example.main([*extra, "--scenarios", "thesis", "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and match in lines[0]
    assert not out.exists()


def test_families_mode_output_unchanged(example, tmp_path, capsys):
    """The default mode (no --ompl-benchmark) keeps its table and files."""
    out = tmp_path / "out"
    argv = ["--planners", "straight", "--seeds", "1", "--runs", "20", "--scenarios", "thesis",
            "--out", str(out)]  # fmt: skip
    assert example.main(argv) == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "benchmark_planners.json",
        "benchmark_planners.md",
    ]
    text = (out / "benchmark_planners.md").read_text()
    assert text.startswith(
        "Planners vs families: 1 seeds, 5 s limit, 20 Monte Carlo runs per plan."
    )
    assert (
        "| planner | solved | planning time [s] | first plan [s] | predicted [m] | "
        "MC mean ± var [m, m²] | best plan MC mean ± var | arrival [s] |" in text
    )
    assert "| straight | 1/1 |" in text
    assert capsys.readouterr().out.strip() == text.strip()


def test_convergence_bands_are_median_and_spread_of_the_runs_with_a_plan(example):
    series = [
        (np.array([1.0, 3.0]), np.array([10.0, 8.0])),
        (np.array([2.0]), np.array([12.0])),
        (np.array([0.5, 2.5]), np.array([9.0, 6.0])),
    ]
    grid = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    median, low, high, count = example.convergence_bands(series, grid)
    assert count.tolist() == [0, 2, 3, 3, 3]
    assert np.isnan(median[0]) and np.isnan(low[0]) and np.isnan(high[0])
    assert median[1:].tolist() == [9.5, 10.0, 8.0, 8.0]
    assert low[1:].tolist() == [9.0, 9.0, 6.0, 6.0]
    assert high[1:].tolist() == [10.0, 12.0, 12.0, 12.0]


def test_convergence_plot_has_a_median_and_band_per_planner_and_legend_outside(example):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run = (np.array([0.5, 1.5]), np.array([10.0, 9.0]))
    progress = {"geometric_rrt-cost": [run, run], "geometric_RRTstar": [run]}
    fig, ax = plt.subplots()
    example.plot_convergence(progress, ax)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == [
        "geometric_rrt-cost: median of 2 runs with a plan (band: min–max)",
        "geometric_RRTstar: median of 1 run with a plan (band: min–max)",
    ]
    assert len(ax.collections) == 2  # one band per planner
    fig.canvas.draw()
    legend = ax.get_legend().get_window_extent()
    assert legend.x0 >= ax.get_window_extent().x1  # beside the data, not over it
    plt.close(fig)


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["--time-limit", "-1"], "--time-limit: expected a positive finite number, got '-1'"),
        (["--time-limit", "nan"], "argument --time-limit: expected a positive finite number"),
        (["--seeds", "0"], "argument --seeds: expected a positive integer, got '0'"),
        (["--runs", "1"], "error: --runs: expected an integer in [2, 10000000], got 1"),
    ],
)
def test_bad_arguments_are_one_line_and_exit_2(load_example, tmp_path, capsys, args, says):
    # Issue 21 item 14; before: --time-limit -1 exited 0 with "0/10 solved".
    bench = load_example("benchmark_planners")
    try:
        code = bench.main([*args, "--planners", "straight", "--out", str(tmp_path / "o")])
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2 and len(err.splitlines()) == 1 and says in err, err
    assert not (tmp_path / "o").exists()


def test_the_ompl_benchmark_runs_an_airplane_team(example, tmp_path):
    out = tmp_path / "out"
    air = str(ROOT / "examples" / "scenarios" / "air_pair.toml")
    argv = ["--ompl-benchmark", "--planners", "rrt-cost", "RRTConnect", "--seeds", "1",
            "--runs", "10", "--max-iterations", "60", "--time-limit", "60",
            "--scenarios", air, "--out", str(out)]  # fmt: skip
    assert example.main(argv) == 0
    report = (out / "ompl_benchmark.md").read_text()
    for name in ("geometric_rrt-cost", "geometric_RRTConnect"):
        row = next(line for line in report.splitlines() if line.startswith(f"| {name} |"))
        assert row.split("|")[2].strip() == "1/1" and row.split("|")[3].strip() == "1/1"
