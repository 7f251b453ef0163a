"""The plan figures: titled with the planner as recorded and the run, legends beside the data."""

import pytest

from planner.app import figures
from planner.evaluation.montecarlo import evaluate
from planner.families import make_family
from planner.problem.scenario import load_scenario

LABEL = "rrt-cost+refine"  # what metrics.json records for the default pipeline


@pytest.fixture(scope="module")
def figure_set():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenario = load_scenario("thesis")
    trajectory, info = make_family("straight", scenario)
    evaluation = evaluate(trajectory, scenario, runs=5, seed=1)
    figs = dict(figures.figure_set(evaluation, trajectory, scenario, {}, label=LABEL))
    yield figs
    for fig in figs.values():
        plt.close(fig)


def _titles(fig):
    texts = [ax.get_title() for ax in fig.axes]
    if fig._suptitle is not None:
        texts.append(fig._suptitle.get_text())
    return " | ".join(texts)


def test_the_set_has_x_t_and_y_t_panels_instead_of_a_3d_view(figure_set):
    assert list(figure_set) == ["paths.png", "paths_xt.png", "errors.png", "final_error_hist.png"]
    x_axis, y_axis = figure_set["paths_xt.png"].axes
    assert (x_axis.get_ylabel(), y_axis.get_ylabel(), y_axis.get_xlabel()) == (
        "x [m]",
        "y [m]",
        "t [s]",
    )
    assert all(ax.name == "rectilinear" for fig in figure_set.values() for ax in fig.axes)


@pytest.mark.parametrize("name", ["paths.png", "paths_xt.png", "errors.png"])
def test_every_run_figure_names_the_recorded_planner_and_the_run(figure_set, name):
    assert f"{LABEL} on thesis, run 1 of 5" in _titles(figure_set[name])


def test_the_histogram_names_the_planner_and_the_runs(figure_set):
    assert f"{LABEL} on thesis: final position error over 5 runs" in _titles(
        figure_set["final_error_hist.png"]
    )


@pytest.mark.parametrize("name", ["paths.png", "paths_xt.png"])
def test_legends_sit_beside_the_data(figure_set, name):
    fig = figure_set[name]
    fig.canvas.draw()
    ax = fig.axes[0]
    legend = ax.get_legend()
    assert legend is not None
    assert legend.get_window_extent().x0 >= ax.get_window_extent().x1
