"""Matplotlib figures of the thesis's kinds (chapter 4).

Plot helpers take ``ax=None`` (a new figure is made when omitted), return the
artists they drew and never call ``show()``.  matplotlib is imported lazily with
the non-interactive Agg backend, so the package works on machines without a
display.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from estimation import layout

#: Colours of vehicles 1 to 8 (red and blue for the pair, as always), distinct for a full team.
COLORS = (
    "tab:red",
    "tab:blue",
    "tab:green",
    "tab:orange",
    "tab:purple",
    "tab:brown",
    "tab:pink",
    "tab:olive",
)
#: Colour of beacons and their ranges.
BEACON_COLOR = "black"


def color(vehicle: int) -> str:
    """Colour of ``vehicle`` (0-based) in every figure (cycling beyond :data:`COLORS`)."""
    return COLORS[vehicle % len(COLORS)]


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the Agg backend (files only, no display), imported on first use."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _axes(ax: Any, projection: str | None = None) -> Any:
    if ax is not None:
        return ax
    plt = pyplot()
    fig = plt.figure(figsize=(8, 5))
    return fig.add_subplot(111, projection=projection)


def positions_of(states: np.ndarray, team: Any = None) -> np.ndarray:
    """Positions ``(..., N, 2)`` of joint states, ``(..., N, 3)`` for a ``team`` with an airplane.

    ``team`` ``None``: unicycles (:mod:`estimation.layout`); otherwise
    :func:`planner.problem.trajectory.team_positions` (a ground vehicle at its
    known altitude) [m].
    """
    if team is None:
        return layout.positions(states)
    from planner.problem.trajectory import team_positions

    return team_positions(states, team)


def legend_outside(ax: Any, **kwargs: Any) -> Any:
    """The axes' legend beside them, to the right, never over the data."""
    return ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", **kwargs)


def plot_paths(truth: np.ndarray, estimate: np.ndarray, ax: Any = None, team: Any = None) -> list:
    """Paths of every vehicle in the plane, true (solid) and estimated (dashed) [m].

    For a ``team`` with an airplane this is the plan view (x, y) of the 3-D paths.
    """
    ax = _axes(ax)
    artists = []
    true_xy = positions_of(truth, team)[..., :2]
    est_xy = positions_of(estimate, team)[..., :2]
    for i in range(true_xy.shape[1]):
        c = color(i)
        artists += ax.plot(*true_xy[:, i].T, c, label=f"vehicle {i + 1} true")
        artists += ax.plot(
            *est_xy[:, i].T, "--", color=c, alpha=0.7, label=f"vehicle {i + 1} estimate"
        )
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    legend_outside(ax)
    return artists


def plot_paths_3d(truth: np.ndarray, estimate: np.ndarray, team: Any, ax: Any = None) -> list:
    """Paths of every vehicle in 3-D, true (solid) and estimated (dashed) [m].

    ``team`` gives the blocks (a ground vehicle at its known altitude); the
    vertical axis is stretched to its own scale (heights of hundreds of metres
    under a leg of kilometres).
    """
    ax = _axes(ax, projection="3d")
    artists = []
    true_p, est_p = positions_of(truth, team), positions_of(estimate, team)
    for i in range(true_p.shape[1]):
        c = color(i)
        artists += ax.plot(*true_p[:, i].T, c, label=f"vehicle {i + 1} true")
        artists += ax.plot(*est_p[:, i].T, "--", color=c, alpha=0.7,
                           label=f"vehicle {i + 1} estimate")  # fmt: skip
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_box_aspect((2.5, 1.2, 0.8))
    legend_outside(ax)
    return artists


def plot_paths_time(
    truth: np.ndarray, estimate: np.ndarray, t: np.ndarray, axes: Any = None, team: Any = None
) -> list:
    """Positions against time, x–t, y–t (and z–t), of every vehicle: true solid, estimated dashed.

    Panels sharing the time axis, each at its own scale, so that a flight of
    kilometres over minutes reads as it is (an x–y–t curve makes it a short line).
    A ``team`` with an airplane gets a third panel, z–t (a ground vehicle at its
    known altitude).

    Parameters
    ----------
    truth, estimate : ndarray, shape (K+1, 3N)
        One run's truth and estimate.
    t : ndarray, shape (K+1,)
        Time [s].
    axes : sequence of Axes, optional
        Where to draw x–t, y–t (and z–t).
    team : Team, optional
        The vehicles (default unicycles, ``(K+1, 3N)`` states).
    """
    true_xy, est_xy = positions_of(truth, team), positions_of(estimate, team)
    names = "xyz"[: true_xy.shape[-1]]
    if axes is None:
        plt = pyplot()
        _, axes = plt.subplots(len(names), 1, sharex=True, figsize=(9, 3 * len(names)))
    artists = []
    for j, name in enumerate(names):
        ax = axes[j]
        for i in range(true_xy.shape[1]):
            c = color(i)
            artists += ax.plot(t, true_xy[:, i, j], c, label=f"vehicle {i + 1} true")
            artists += ax.plot(t, est_xy[:, i, j], "--", color=c, alpha=0.7,
                               label=f"vehicle {i + 1} estimate")  # fmt: skip
        ax.set_ylabel(f"{name} [m]")
        ax.grid(alpha=0.3)
    legend_outside(axes[0])
    axes[-1].set_xlabel("t [s]")
    return artists


def plot_position_errors(
    t: np.ndarray,
    truth: np.ndarray,
    estimate: np.ndarray,
    cov: np.ndarray,
    vehicle: int,
    axes: Any = None,
    team: Any = None,
) -> list:
    """X and y (and, for an airplane, z) error of one vehicle against time with ±3σ bounds.

    Parameters
    ----------
    t : ndarray, shape (K+1,)
        Time [s].
    truth, estimate : ndarray, shape (K+1, 3N)
        One run's truth and estimate.
    cov : ndarray, shape (K+1, 3N, 3N)
        That run's filter covariance.
    vehicle : int
        0-based vehicle index.
    axes : sequence of Axes, optional
        Where to draw the x, y (and z) errors, one per position entry of the vehicle.
    team : Team, optional
        The vehicles (default unicycles, ``(K+1, 3N)`` states).
    """
    if team is None:
        position = layout.position_idx(layout.vehicles_of(truth))[vehicle]
    else:
        position = team.position_idx(vehicle)
    if axes is None:
        plt = pyplot()
        _, axes = plt.subplots(len(position), 1, sharex=True, figsize=(7, 2.5 * len(position)))
    artists = []
    for j, name in enumerate("xyz"[: len(position)]):
        idx = position[j]
        sigma = np.sqrt(np.maximum(cov[:, idx, idx], 0.0))
        ax = axes[j]
        artists += ax.plot(t, estimate[:, idx] - truth[:, idx], "r", label="error")
        artists += ax.plot(t, 3 * sigma, "b", lw=0.8, label="±3σ")
        artists += ax.plot(t, -3 * sigma, "b", lw=0.8)
        ax.set_ylabel(f"{name} error [m]")
        ax.grid(alpha=0.3)
    axes[0].set_title(f"vehicle {vehicle + 1}")
    axes[-1].set_xlabel("t [s]")
    return artists


def plot_error_histogram(errors: np.ndarray, vehicle: int, ax: Any = None, bins: int = 100) -> list:
    """Histogram of one vehicle's final position error over the runs, mean marked [m]."""
    ax = _axes(ax)
    _, _, patches = ax.hist(errors, bins=bins, color=color(vehicle), alpha=0.6)
    mean = float(np.mean(errors))
    line = ax.axvline(mean, color="k", ls="--", label=f"mean {mean:.2f} m")
    ax.set_xlabel(f"vehicle {vehicle + 1} final position error [m]")
    ax.set_ylabel("runs")
    ax.set_title(f"vehicle {vehicle + 1}: mean {mean:.2f} m (dashed)", fontsize="medium")
    return [*patches, line]


def plot_error_boxplot(
    errors: list[np.ndarray], labels: list[str], ax: Any = None, title: str = ""
) -> dict:
    """Final-error distributions of several trajectory types side by side (thesis Fig. 4.16).

    Each box spans the 25th to 75th percentile with the median marked; whiskers
    reach the furthest run within 1.5 interquartile ranges; a diamond marks the
    mean.

    Parameters
    ----------
    errors : list of ndarray
        One array of final position errors [m] per trajectory type (any shape:
        every run and vehicle is one sample).
    labels : list of str
        One label per array.
    ax : Axes, optional
    title : str, optional

    Returns
    -------
    dict
        Matplotlib's boxplot artists.
    """
    if len(errors) != len(labels):
        raise ValueError(f"expected one label per error array, got {len(labels)} for {len(errors)}")
    if ax is None:
        plt = pyplot()
        _, ax = plt.subplots(figsize=(max(6.0, 0.9 * len(errors) + 2.0), 4.5))
    data = [np.ravel(e) for e in errors]
    artists = ax.boxplot(
        data,
        showmeans=True,
        meanprops={"marker": "D", "markerfacecolor": "white", "markeredgecolor": "k"},
        flierprops={"markersize": 2, "alpha": 0.4},
    )
    ax.set_xticks(range(1, len(labels) + 1), labels, rotation=30, ha="right", fontsize="small")
    ax.set_ylabel("final position error [m]")
    ax.grid(axis="y", alpha=0.3)
    if title:
        ax.set_title(title)
    return artists


def save_error_boxplot(
    path: Path, errors: list[np.ndarray], labels: list[str], title: str = ""
) -> Path:
    """:func:`plot_error_boxplot` written to ``path`` (a figure sized to the number of boxes)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(min(max(7.0, 0.8 * len(errors) + 2.0), 24.0), 5))
    plot_error_boxplot(errors, labels, ax, title)
    return _save(fig, path)


def plot_tree(edges: np.ndarray, truth: np.ndarray, ax: Any = None, team: Any = None) -> list:
    """A planner's search tree and the chosen paths (for an airplane: the plan view).

    ``edges`` has shape (E, N, 2, 2): edge, vehicle, endpoint, (x, y) [m].
    """
    from matplotlib.collections import LineCollection

    ax = _axes(ax)
    artists = []
    true_xy = positions_of(truth, team)[..., :2]
    for i in range(true_xy.shape[1]):
        lc = LineCollection(edges[:, i], colors=color(i), linewidths=0.3, alpha=0.35)
        artists.append(ax.add_collection(lc))
        artists += ax.plot(*true_xy[:, i].T, color=color(i), lw=2, label=f"vehicle {i + 1} plan")
    ax.autoscale()
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    legend_outside(ax)
    return artists


def plot_obstacles(obstacles: Any, ax: Any, heights: Any = None) -> list:
    """Fill the scenario's obstacle polygons; a prism (``heights[j]`` = (lo, hi) [m]) labelled."""
    artists = []
    for j, poly in enumerate(obstacles):
        p = np.asarray(poly)
        artists += ax.fill(p[:, 0], p[:, 1], color="0.6", alpha=0.6)
        z = heights[j] if heights else None
        if z is not None:
            cx, cy = p.mean(axis=0)
            artists.append(ax.text(cx, cy, f"z {z[0]:g}–{z[1]:g} m", ha="center",
                                   va="center", fontsize="small"))  # fmt: skip
    return artists


def plot_beacons(beacons: Any, ax: Any) -> list:
    """Each beacon as a star at its position, with its ``max_range`` circle dashed [m]."""
    from matplotlib.patches import Circle

    artists = []
    for k, b in enumerate(beacons):
        x, y = b.position[:2]  # a beacon's height (3-D) is not drawn in the plane
        label = "beacon (range)" if k == 0 else None
        artists += ax.plot(x, y, "*", color=BEACON_COLOR, ms=12, label=label)
        circle = Circle((x, y), b.max_range, fill=False, ls="--", lw=0.8, color=BEACON_COLOR)
        artists.append(ax.add_patch(circle))
    if artists:  # a range is a circle only on equal axes
        ax.set_aspect("equal", adjustable="datalim")
    return artists


def plot_links(scenario: Any, ax: Any) -> list:
    """Explicit ``[[links]]`` as dotted lines between the starts (every pair: none drawn)."""
    artists = []
    for k, link in enumerate(scenario.links):
        i, j = link.pair
        (xi, yi), (xj, yj) = scenario.vehicles[i].start[:2], scenario.vehicles[j].start[:2]
        label = "range link (at start)" if k == 0 else None
        artists += ax.plot([xi, xj], [yi, yj], ":", color="0.4", lw=1.0, label=label)
    return artists


def plot_scene(scenario: Any, ax: Any) -> list:
    """What every plan figure shows under the paths: obstacles, beacons, explicit links."""
    return [
        *plot_obstacles(scenario.obstacles, ax, scenario.obstacle_heights),
        *plot_beacons(scenario.beacons, ax),
        *plot_links(scenario, ax),
    ]


def figure_set(
    evaluation: Any, trajectory: Any, scenario: Any, info: dict, label: str = ""
) -> list[tuple[str, Any]]:
    """The standard figures as ``(file name, figure)`` pairs (see :func:`save_figures`).

    Every title starts with ``label`` (default: the trajectory's planner), the
    scenario and the run shown: ``rrt-cost+refine on thesis, run 1 of 1000``.
    """
    plt = pyplot()
    label = label or trajectory.planner
    res = evaluation.result
    truth, est, cov, t = res.truth, res.est_history[0], res.cov_history[0], trajectory.t
    head = f"{label} on {scenario.name}, run 1 of {res.runs}"
    n = trajectory.n_vehicles
    team = trajectory.team  # None: unicycles (the planar figures as they always were)
    figures = []

    fig, ax = plt.subplots(figsize=(10, 4.5))
    plot_scene(scenario, ax)
    plot_paths(truth, est, ax, team)
    ax.set_title(f"{head}: true and estimated paths" + (" (plan view)" if team else ""))
    figures.append(("paths.png", fig))

    if team is not None:  # a team with an airplane: its paths in 3-D too
        fig = plt.figure(figsize=(11, 6))
        ax = fig.add_subplot(111, projection="3d")
        plot_paths_3d(truth, est, team, ax)
        ax.set_title(f"{head}: true and estimated paths in 3-D")
        figures.append(("paths_3d.png", fig))

    dims = 2 if team is None else 3
    fig, axes = plt.subplots(dims, 1, sharex=True, figsize=(10, 3 * dims))
    plot_paths_time(truth, est, t, axes, team)
    axes[0].set_title(f"{head}: {'x and y' if dims == 2 else 'x, y and z'} against time")
    figures.append(("paths_xt.png", fig))

    width = min(5.5 * n, 24.0)  # a team of eight stays a printable page wide
    fig, axes = plt.subplots(dims, n, sharex=True, figsize=(width, 3 * dims), squeeze=False)
    for i in range(n):
        rows = 2 if team is None else len(team.position_idx(i))
        plot_position_errors(t, truth, est, cov, i, axes[:rows, i], team)
        for ax in axes[rows:, i]:  # a ground vehicle's altitude is known: no z error
            ax.set_visible(False)
        axes[rows - 1, i].tick_params(labelbottom=True)
    handles, names = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles[:2], names[:2], loc="lower center", ncol=2, fontsize="small",
               bbox_to_anchor=(0.5, -0.04))  # fmt: skip
    fig.suptitle(f"{head}: position error and the filter's ±3σ")
    figures.append(("errors.png", fig))

    fig, axes = plt.subplots(1, n, figsize=(width, 4), squeeze=False)
    err = res.final_error()
    for i in range(n):
        plot_error_histogram(err[:, i], i, axes[0, i])
    fig.suptitle(f"{label} on {scenario.name}: final position error over {res.runs} runs")
    figures.append(("final_error_hist.png", fig))

    if "tree" in info and len(info["tree"]):
        fig, ax = plt.subplots(figsize=(10, 4.5))
        plot_scene(scenario, ax)
        plot_tree(np.asarray(info["tree"]), truth, ax, team)
        ax.set_title(f"{label} on {scenario.name}: search tree and chosen paths")
        figures.append(("tree.png", fig))
    return figures


def save_figures(
    out: Path,
    evaluation: Any,
    trajectory: Any,
    scenario: Any,
    info: dict,
    prefix: str = "",
    label: str = "",
) -> list[Path]:
    """Write the standard figure set to ``out`` and return the paths written.

    ``paths.png`` (the plane; the plan view for a team with an airplane),
    ``paths_3d.png`` (only for a team with an airplane: the paths in 3-D),
    ``paths_xt.png`` (x and y, and z for such a team, against time),
    ``errors.png``, ``final_error_hist.png`` and, for a tree planner
    (``info["tree"]``), ``tree.png``; each name starts with ``prefix`` (default
    none: ``coopnav plan``'s names) so that several sets can share a directory.
    ``label`` names the plan in the titles (default: its planner; ``coopnav plan``
    gives the planner as ``metrics.json`` records it, e.g. ``rrt-cost+refine``).
    Legends sit outside the axes.
    """
    figures = figure_set(evaluation, trajectory, scenario, info, label)
    return [_save(fig, out / f"{prefix}{name}") for name, fig in figures]


def save_animation(
    path: Path,
    evaluation: Any,
    trajectory: Any,
    scenario: Any,
    label: str = "",
    frames: int = 70,
    fps: int = 10,
) -> Path:
    """An animated GIF of run 1: true and estimated vehicles, 3σ ellipses, range links lit.

    Each frame shows every vehicle's true position (filled) with its trail, its
    estimate (hollow) and the filter's 3σ position ellipse, magnified so that it
    reads at the workspace's scale (the factor is in the title); a link is drawn
    solid while its pair measures range (true distance ≤ the link's range) and
    faint dotted otherwise; a beacon's line to a vehicle shows while the vehicle
    hears it.  ``frames`` instants evenly spread over the flight, ``fps`` per second.
    """
    from matplotlib.patches import Ellipse
    from PIL import Image

    plt = pyplot()
    label = label or trajectory.planner
    res = evaluation.result
    truth, est, cov, t = res.truth, res.est_history[0], res.cov_history[0], trajectory.t
    true_xy, est_xy = layout.positions(truth), layout.positions(est)
    n = true_xy.shape[1]
    index = layout.position_idx(n)
    steps = np.unique(np.linspace(0, len(t) - 1, frames).round().astype(int))
    # 3σ ellipses are metres wide on a kilometres-wide map: magnify them to be seen
    sigma = np.sqrt(max(float(np.max(np.trace(cov[:, index[0]][:, :, index[0]], axis1=1,
                                              axis2=2))), 1e-12))  # fmt: skip
    span = float(np.ptp(true_xy[..., 0]) + np.ptp(true_xy[..., 1]))
    scale = max(1.0, round(0.05 * span / (3.0 * sigma)))

    fig, ax = plt.subplots(figsize=(10, 4.8), dpi=80)
    plot_scene(scenario, ax)
    for i in range(n):
        ax.plot(*true_xy[:, i].T, color=color(i), lw=0.6, alpha=0.25)
    links = scenario.range_links()
    link_lines = [ax.plot([], [], color="0.2", lw=1.2)[0] for _ in links]
    beacon_lines = [[ax.plot([], [], color=BEACON_COLOR, lw=0.8, ls="--")[0] for _ in range(n)]
                    for _ in scenario.beacons]  # fmt: skip
    trails, trues, ests, ellipses = [], [], [], []
    for i in range(n):
        c = color(i)
        trails.append(ax.plot([], [], color=c, lw=1.8)[0])
        trues.append(ax.plot([], [], "o", color=c, ms=7, label=f"vehicle {i + 1} true")[0])
        ests.append(ax.plot([], [], "o", mfc="none", mec=c, ms=9, mew=1.5,
                            label=f"vehicle {i + 1} estimate")[0])  # fmt: skip
        ellipses.append(ax.add_patch(Ellipse((0, 0), 0, 0, fill=False, color=c, lw=1.0)))
    ax.plot([], [], color="0.2", lw=1.2, label="range measured")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale()
    legend_outside(ax)
    title = ax.set_title(" ")

    def draw(k: int) -> list:
        for i in range(n):
            trails[i].set_data(true_xy[: k + 1, i, 0], true_xy[: k + 1, i, 1])
            trues[i].set_data([true_xy[k, i, 0]], [true_xy[k, i, 1]])
            ests[i].set_data([est_xy[k, i, 0]], [est_xy[k, i, 1]])
            block = cov[k][np.ix_(index[i], index[i])]
            values, vectors = np.linalg.eigh(0.5 * (block + block.T))
            width, height = 2 * 3 * scale * np.sqrt(np.maximum(values[::-1], 0.0))
            ellipses[i].set_center(est_xy[k, i])
            ellipses[i].set_width(width)
            ellipses[i].set_height(height)
            ellipses[i].set_angle(np.degrees(np.arctan2(vectors[1, -1], vectors[0, -1])))
        for line, link in zip(link_lines, links, strict=True):
            a, b = true_xy[k, link.pair[0]], true_xy[k, link.pair[1]]
            measured = np.hypot(*(b - a)) <= link.max_range
            line.set_data([a[0], b[0]], [a[1], b[1]])
            line.set_linestyle("-" if measured else ":")
            line.set_alpha(0.9 if measured else 0.25)
        for lines, beacon in zip(beacon_lines, scenario.beacons, strict=True):
            for i, line in enumerate(lines):
                heard = np.hypot(*(true_xy[k, i] - beacon.position)) <= beacon.max_range
                points = [beacon.position, true_xy[k, i]] if heard else [[np.nan] * 2] * 2
                line.set_data(*np.transpose(points))
        title.set_text(f"{label} on {scenario.name}, run 1 of {res.runs}: t = {t[k]:5.1f} s "
                       f"(3σ ellipses × {scale:g})")  # fmt: skip
        return [*trails, *trues, *ests, *ellipses, *link_lines, title]

    # The map, the full paths and the legend are drawn once; each frame blits only
    # what moves onto a copy of them (a full redraw per frame took 0.4 s).
    moving = [*trails, *trues, *ests, *ellipses, *link_lines, title,
              *(line for lines in beacon_lines for line in lines)]  # fmt: skip
    for artist in moving:
        artist.set_animated(True)
    fig.subplots_adjust(left=0.07, right=0.78, top=0.9, bottom=0.12)
    canvas = fig.canvas
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    images = []
    for k in steps:
        canvas.restore_region(background)
        for artist in draw(int(k)):
            ax.draw_artist(artist)
        for line in (line for lines in beacon_lines for line in lines):
            ax.draw_artist(line)
        canvas.blit(fig.bbox)
        frame = np.asarray(canvas.buffer_rgba())[..., :3]
        images.append(Image.fromarray(frame.copy()).quantize(colors=64))
    plt.close(fig)
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps),
                   loop=0, optimize=True)  # fmt: skip
    return path


def _save(fig: Any, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")  # the legends outside the axes included
    pyplot().close(fig)
    return path
