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


def test_the_animation_is_a_gif_of_run_1(tmp_path):
    from PIL import Image

    scenario = load_scenario("thesis")
    trajectory, _ = make_family("sine-diff", scenario)
    evaluation = evaluate(trajectory, scenario, runs=3, seed=1)
    path = figures.save_animation(
        tmp_path / "flight.gif", evaluation, trajectory, scenario, label=LABEL, frames=4
    )
    with Image.open(path) as gif:
        assert gif.format == "GIF" and gif.n_frames == 4
        first = gif.convert("RGB").tobytes()
        gif.seek(3)
        assert gif.convert("RGB").tobytes() != first  # the vehicles move


def test_plan_animation_flag_writes_flight_gif_and_a_rerun_accepts_it(tmp_path, monkeypatch):
    from planner.app import cli

    calls = []

    def fake(path, *args, **kwargs):  # the real one is tested above; keep this fast
        calls.append(kwargs["label"])
        path.write_bytes(b"GIF89a")
        return path

    monkeypatch.setattr(figures, "save_animation", fake)
    args = ["--planner", "straight", "--runs", "5", "--no-plots", "--quiet", "--animation"]
    out = tmp_path / "o"
    assert cli.main([*args, "--out", str(out)]) == 0
    assert (out / "flight.gif").exists() and calls == ["straight"]
    assert cli.main([*args, "--out", str(out)]) == 0  # an output set may hold the GIF
