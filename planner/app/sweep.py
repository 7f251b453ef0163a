"""Parameter sweeps: a grid of scenario values × planners × seeds, one task per cell, on Dask.

A sweep file (TOML) names the base scenario, the planners, the seeds, the Monte
Carlo runs, the planning time and a ``[grid]`` of scenario values::

    scenario = "thesis"              # a preset, or a scenario file relative to this file
    planners = ["straight", "sine-diff", "rrt-cost"]
    seeds = 3                        # seeds 1, 2, 3; or a list, e.g. [1, 7, 42]
    runs = 300                       # Monte Carlo runs per cell
    time_limit = 3.0                 # planning time per cell [s]

    [grid]
    "noise.sigma_turn_rate" = [0.002, 0.003, 0.004]      # one dotted key, its values
    separation = { keys = ["vehicles[1].start", "vehicles[1].goal"],
                   values = [[[0, 300, 0], [4000, 300]], [[0, 600, 0], [4000, 600]]],
                   labels = [300, 600] }                 # one axis setting several keys

Planner settings: a sweep file may hold ``[planners.NAME]`` tables, read as the
scenario's own (:mod:`planner.problem.params`) and laid over the base scenario's
tables key by key, for every cell.  TOML cannot hold both a ``planners`` list and
``[planners.NAME]`` tables, so a file with tables names its planners in
``planner_names = [...]``, or, without it, compares exactly the planners that have
a table (an empty ``[planners.straight]`` includes ``straight``)::

    scenario = "thesis"
    planner_names = ["straight", "rrt-cost"]
    [planners.rrt-cost]
    max_iterations = 200

A grid axis is either a dotted scenario key (quoted, the key the scenario's own
messages use: :mod:`planner.problem.mapping`) with a list of values, or a table
``{keys, values[, labels]}`` whose every value is a list with one entry per key,
set together (``labels``, one per value, is what the table and the figure show;
default: the values).  The cells are the combinations of the axes (in file
order, the last axis fastest) × planners × seeds.

One cell: the base scenario's mapping with the cell's values set
(:func:`~planner.problem.mapping.with_overrides`), read by
:func:`~planner.problem.scenario.scenario_from_dict` (which checks every value),
planned by ``registry.get(planner)(scenario, seed=seed, time_limit=...)`` and
evaluated by :func:`~planner.evaluation.montecarlo.evaluate` with ``runs`` and the
same ``seed``; this is what ``plan.py --seed SEED`` does, so a cell equals
``plan.py`` run on that scenario.  Every task is seeded from its cell alone, so
the table does not depend on where or in which order the tasks run: ``--serial``
and Dask give the same table, cell for cell (except ``planning_time_s``, a wall
clock; and a planner stopped by its time limit rather than by
``max_iterations`` plans as far as its CPU gets).  A cell that fails (a scenario
the values make invalid, a planner error, no plan) becomes a row with ``solved``
false and its ``error``; the sweep goes on.

Execution (:func:`run_cells`): a ``dask.distributed`` ``LocalCluster`` of worker
processes with one thread each (OMPL and numba are not thread-friendly; numba's
own threads are set to one per worker, the workers being the parallelism), an
existing scheduler by address, or serially in this process.  Each worker is
warmed up once (imports, numba kernels loaded from the cache) before the cells.

Outputs (:func:`write_outputs`): ``results.csv`` (one row per cell, in cell
order), ``sweep.json`` (the sweep definition and the rows) and ``sweep.png``
(:func:`plot_gain`).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import io
import itertools
import json
import math
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from planner import registry
from planner.evaluation.errors import EvaluationError
from planner.problem.mapping import OverrideError, scenario_to_mapping, with_overrides
from planner.problem.scenario import PRESETS, Scenario, ScenarioError, load_scenario
from planner.problem.tables import Table, read_toml
from planner.problem.trajectory import TrajectoryError
from planner.registry import PlanningError

__all__ = [
    "Axis",
    "Cell",
    "Sweep",
    "SweepError",
    "columns",
    "load_sweep",
    "plot_gain",
    "run_cell",
    "run_cells",
    "write_outputs",
]

#: Most cells a sweep may have (grid points × planners × seeds), checked before any work:
#: each cell is a plan and a Monte Carlo evaluation (a 2000 × 2000 grid ran for minutes
#: without a word).
MAX_CELLS = 10_000
#: Seconds to wait for an existing scheduler (``--scheduler``) before giving up.
CONNECT_TIMEOUT = 10.0
#: Address schemes of a Dask scheduler.
SCHEMES = ("tcp", "tls", "inproc", "ws", "wss", "ucx")
#: Keys a sweep file may have.
SWEEP_KEYS = ("scenario", "planners", "planner_names", "seeds", "runs", "time_limit", "grid")
#: Keys of a multi-key grid axis.
AXIS_KEYS = ("keys", "values", "labels")
#: The errors a cell turns into its row's ``error`` (any other exception is a bug).
CELL_ERRORS = (ScenarioError, PlanningError, EvaluationError, TrajectoryError)
#: Columns every row has, before the metrics (the grid axes come after ``cell``).
ID_COLUMNS = ("planner", "seed", "solved", "error")
#: Headline metrics, team values (mean over the vehicles), in table order.
TEAM_COLUMNS = (
    "final_error_mean",
    "final_error_rmse",
    "final_error_p95",
    "predicted_final_rmse",
    "dead_reckoning_mean",
    "anees",
    "arrival_time_s",
    "planning_time_s",
)
#: Columns that are wall-clock measurements (not reproducible between runs).
TIMING_COLUMNS = ("planning_time_s",)


class SweepError(ScenarioError):
    """A sweep file is malformed; the message names the file and the key."""


@dataclass(frozen=True)
class Axis:
    """One grid axis: the keys it sets together and its values.

    Attributes
    ----------
    name : str
        Column name: the dotted key, or the name of a multi-key axis.
    keys : tuple of str
        Dotted scenario keys set by each value.
    values : tuple of tuple
        One entry per grid value, each a tuple with one value per key.
    labels : tuple
        What the table and figure show for each value (JSON-able scalars or lists).
    """

    name: str
    keys: tuple[str, ...]
    values: tuple[tuple[Any, ...], ...]
    labels: tuple[Any, ...]

    def overrides(self, index: int) -> dict[str, Any]:
        """Dotted key → value for grid value ``index``."""
        return dict(zip(self.keys, self.values[index], strict=True))


@dataclass(frozen=True)
class Cell:
    """One task: a grid point, a planner and a seed, with all it needs to run anywhere.

    Attributes
    ----------
    index : int
        Position in cell order (grid point, then planner, then seed).
    point : tuple of int
        The value index on each axis.
    labels : dict
        Axis name → label of this cell's value.
    overrides : dict
        Dotted key → value applied to ``mapping``.
    planner : str
    seed : int
        Seed of the planner and of the Monte Carlo noise.
    runs : int
    time_limit : float
        [s]
    mapping : dict
        The base scenario's mapping (:func:`~planner.problem.mapping.scenario_to_mapping`).
    source : str
        The base scenario's source, for its error messages.
    """

    index: int
    point: tuple[int, ...]
    labels: dict[str, Any]
    overrides: dict[str, Any]
    planner: str
    seed: int
    runs: int
    time_limit: float
    mapping: dict[str, Any]
    source: str

    def scenario(self) -> Scenario:
        """The cell's scenario: overrides applied, then read (and checked) by the scenario reader.

        Raises
        ------
        ScenarioError
            The values make the scenario invalid (the message names the key).
        """
        from planner.problem.scenario import scenario_from_dict

        return scenario_from_dict(with_overrides(self.mapping, self.overrides), self.source)


@dataclass(frozen=True)
class Sweep:
    """A validated sweep file.

    Attributes
    ----------
    source : str
        The sweep file's path.
    scenario_spec : str
        ``scenario`` as written in the file.
    base : Scenario
        The base scenario.
    planners : tuple of str
    seeds : tuple of int
    runs : int
    time_limit : float
        [s]
    axes : tuple of Axis
    """

    source: str
    scenario_spec: str
    base: Scenario
    planners: tuple[str, ...]
    seeds: tuple[int, ...]
    runs: int
    time_limit: float
    axes: tuple[Axis, ...]

    def cells(self) -> list[Cell]:
        """Every cell, in cell order: grid points (last axis fastest) × planners × seeds."""
        mapping = scenario_to_mapping(self.base)
        points = itertools.product(*(range(len(a.values)) for a in self.axes))
        combos = itertools.product(points, self.planners, self.seeds)
        out = []
        for index, (point, planner, seed) in enumerate(combos):
            overrides: dict[str, Any] = {}
            for axis, i in zip(self.axes, point, strict=True):
                overrides |= axis.overrides(i)
            labels = {a.name: a.labels[i] for a, i in zip(self.axes, point, strict=True)}
            out.append(
                Cell(
                    index,
                    point,
                    labels,
                    overrides,
                    planner,
                    seed,
                    self.runs,
                    self.time_limit,
                    mapping,
                    self.base.source,
                )  # fmt: skip
            )
        return out

    def to_dict(self) -> dict[str, Any]:
        """The definition as JSON-able data (for ``sweep.json``)."""
        return {
            "source": self.source,
            "scenario": self.scenario_spec,
            "planners": list(self.planners),
            "planner_tables": {k: dict(v) for k, v in self.base.planners.items()},
            "seeds": list(self.seeds),
            "runs": self.runs,
            "time_limit": self.time_limit,
            "grid": [
                {
                    "name": a.name,
                    "keys": list(a.keys),
                    "values": [list(v) for v in a.values],
                    "labels": list(a.labels),
                }
                for a in self.axes
            ],  # fmt: skip
        }


# --------------------------------------------------------------------------- reading


def load_sweep(path: str | Path) -> Sweep:
    """Read and check a sweep file (module docstring); every key is checked before any work.

    The base scenario is loaded and its ``[planners.*]`` tables checked; every
    grid key must name a place in the scenario (:func:`with_overrides`).  The
    grid values themselves are checked per cell by the scenario reader: a value
    that makes a cell invalid gives that cell an error row.

    Raises
    ------
    SweepError
        One line naming the file and the key.
    """
    data = _read_toml(Path(path))
    try:
        return _read(Table.of(data, str(path), "", SWEEP_KEYS), Path(path))
    except SweepError:
        raise
    except ScenarioError as exc:  # from Table: already "file: key: message"
        raise SweepError(str(exc)) from None


def _read_toml(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise SweepError(f"{path}: no such sweep file" if not path.exists() else
                         f"{path}: not a regular file")  # fmt: skip
    return read_toml(path, str(path), SweepError)


def _read(top: Table, path: Path) -> Sweep:
    from planner.evaluation.montecarlo import check_runs

    spec = top.string("scenario", "")
    if not spec:
        raise top.fail("scenario", "missing (a preset or a scenario file)")
    planners = _planners(top)
    base = _base_scenario(top, spec, path, planners)
    base = _with_planner_tables(top, base)
    seeds = _seeds(top)
    runs = top.integer("runs", 1000)
    try:
        check_runs(runs, top.key("runs"))
    except EvaluationError as exc:
        raise SweepError(f"{top.source}: {exc}") from None
    time_limit = top.number("time_limit", 5.0, positive=True)
    axes = _axes(top, scenario_to_mapping(base))
    cells = math.prod(len(a.values) for a in axes) * len(planners) * len(seeds)
    if cells > MAX_CELLS:
        shape = " × ".join(
            [*(f"{len(a.values)} {a.name}" for a in axes), f"{len(planners)} planners",
             f"{len(seeds)} seeds"]
        )  # fmt: skip
        raise top.fail(
            "grid" if axes else "seeds",
            f"{shape} = {cells} cells, more than {MAX_CELLS}; split the sweep",
        )
    return Sweep(top.source, spec, base, planners, seeds, runs, time_limit, axes)


def _base_scenario(top: Table, spec: str, path: Path, planners: tuple[str, ...]) -> Scenario:
    where = spec if spec in PRESETS else path.parent / spec
    try:
        base = load_scenario(where)
        registry.check_tables(base, planners)
    except ScenarioError as exc:
        raise top.fail("scenario", str(exc)) from None
    return base


def _planners(top: Table) -> tuple[str, ...]:
    """The planners compared: ``planners = [...]``, or ``planner_names = [...]``, or the
    names of the ``[planners.NAME]`` tables (in file order) when neither list is given.
    """  # noqa: D205
    value = top.data.get("planners")
    key = "planners"
    if isinstance(value, dict) or value is None:
        if "planner_names" in top:
            key, names = "planner_names", top.data["planner_names"]
        elif isinstance(value, dict) and value:
            return tuple(_check_names(top, "planners", list(value), tables=True))
        else:
            raise top.fail("planners", "missing: a list of planner names, or [planners.NAME] "
                           "tables")  # fmt: skip
    else:
        if "planner_names" in top:
            raise top.fail("planner_names", "expected either planner_names or a planners list, "
                           "not both")  # fmt: skip
        names = value
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise top.fail(key, f"expected a non-empty list of planner names, got {names!r}")
    return tuple(_check_names(top, key, names))


def _check_names(top: Table, key: str, names: list[str], tables: bool = False) -> list[str]:
    known = registry.names()
    for i, name in enumerate(names):
        where = f"{key}.{name}" if tables else f"{key}[{i}]"
        if name not in known:
            raise top.fail(where, f"unknown planner {name!r} (known: {', '.join(known)})")
        if name in names[:i]:
            raise top.fail(where, f"{name!r} is listed twice")
    return names


def _with_planner_tables(top: Table, base: Scenario) -> Scenario:
    """``base`` with the sweep's ``[planners.NAME]`` tables over its own, key by key.

    Each table is checked against its planner's parameters, errors naming the sweep
    file (``sweep.toml: planners.rrt-cost.max_iterations: ...``).
    """
    tables = top.data.get("planners")
    if not isinstance(tables, dict):
        return base
    from planner.problem.params import read_params

    merged = {name: dict(t) for name, t in base.planners.items()}
    known = registry.names()
    for name, settings in tables.items():
        if name not in known:
            raise top.fail(f"planners.{name}", f"unknown planner (known: {', '.join(known)})")
        table = Table.of(settings, top.source, f"planners.{name}",
                         settings.keys() if isinstance(settings, dict) else ())  # fmt: skip
        params = registry.entry(name).params
        if params is None:
            Table.of(table.data, table.source, table.path, ())
        else:
            read_params(params, table)
        merged[name] = {**merged.get(name, {}), **table.data}
    return dataclasses.replace(base, planners=merged)


def _seeds(top: Table) -> tuple[int, ...]:
    value = top.data.get("seeds", 1)
    if isinstance(value, list):
        if not value:
            raise top.fail("seeds", "expected a count or a non-empty list of seeds")
        items = Table({f"seeds[{i}]": v for i, v in enumerate(value)}, top.source)
        seeds = tuple(items.integer(k, 0) for k in items.data)
        for i, s in enumerate(seeds):
            if s < 1:
                raise top.fail(f"seeds[{i}]", f"expected a seed ≥ 1, got {s}")
            if s in seeds[:i]:
                raise top.fail(f"seeds[{i}]", f"seed {s} is listed twice")
        return seeds
    count = top.integer("seeds", 1)
    if not 1 <= count <= MAX_CELLS:
        raise top.fail(
            "seeds", f"expected a count in [1, {MAX_CELLS}] or a list of seeds, got {count}"
        )
    return tuple(range(1, count + 1))


def _axes(top: Table, mapping: dict[str, Any]) -> tuple[Axis, ...]:
    raw = top.data.get("grid", {})
    grid = Table.of(raw, top.source, "grid", raw.keys() if isinstance(raw, dict) else ())
    axes: list[Axis] = []
    owner: dict[str, str] = {}
    for name, value in grid.data.items():
        axis = _axis(grid, name, value)
        for key, first in zip(axis.keys, axis.values[0], strict=True):
            if key in owner:
                raise grid.fail(name, f"key {key} is already set by grid axis {owner[key]!r}")
            owner[key] = name
            try:
                with_overrides(mapping, {key: first})  # the key names a place: checked now
            except OverrideError as exc:
                raise grid.fail(name, str(exc)) from None
        axes.append(axis)
    return tuple(axes)


def _axis(grid: Table, name: str, value: Any) -> Axis:
    """One ``[grid]`` entry: ``"key" = [values]`` or ``name = {keys, values[, labels]}``."""
    if isinstance(value, list):
        if not value:
            raise grid.fail(name, "expected a non-empty list of values")
        axis = Axis(name, (name,), tuple((v,) for v in value), tuple(value))
    elif isinstance(value, dict) and ("keys" in value or "values" in value):
        t = Table.of(value, grid.source, grid.key(name), AXIS_KEYS)
        keys, values = t.require("keys"), t.require("values")
        if not isinstance(keys, list) or not keys or not all(isinstance(k, str) for k in keys):
            raise t.fail("keys", f"expected a non-empty list of dotted keys, got {keys!r}")
        if len(set(keys)) != len(keys):
            raise t.fail("keys", f"expected distinct keys, got {keys!r}")
        if not isinstance(values, list) or not values:
            raise t.fail("values", "expected a non-empty list, one entry per grid value")
        for i, v in enumerate(values):
            if not isinstance(v, list) or len(v) != len(keys):
                raise t.fail(
                    f"values[{i}]",
                    f"expected a list of {len(keys)} values (one per key), got {v!r}",
                )
        labels = t.data.get("labels", values)
        if not isinstance(labels, list) or len(labels) != len(values):
            raise t.fail("labels", f"expected a list of {len(values)} labels, got {labels!r}")
        axis = Axis(name, tuple(keys), tuple(tuple(v) for v in values), tuple(labels))
    else:
        raise grid.fail(
            name,
            "expected a list of values, or a table {keys = [...], values = [[...], ...]}; "
            'quote a dotted key: "noise.sigma_turn_rate" = [...]',
        )
    shown = [json.dumps(label) for label in axis.labels]
    if len(set(shown)) != len(shown):
        raise grid.fail(name, f"expected distinct values, got {list(axis.labels)!r}")
    return axis


# --------------------------------------------------------------------------- one cell


def run_cell(cell: Cell) -> dict[str, Any]:
    """Plan and evaluate one cell; a known failure becomes the row's ``error``.

    Returns
    -------
    dict
        ``cell``, the axis labels, ``planner``, ``seed``, ``solved``, ``error`` and,
        for a solved cell, the :data:`TEAM_COLUMNS` and ``final_error_mean_<i>``
        per vehicle (1-based) [m]; ``planning_time_s`` whenever the planner ran.
    """
    from planner.app.cli import no_plan_message
    from planner.evaluation.montecarlo import evaluate

    row: dict[str, Any] = {"cell": cell.index, **cell.labels, "planner": cell.planner,
                           "seed": cell.seed, "solved": False, "error": ""}  # fmt: skip
    try:
        scenario = cell.scenario()
        registry.check_tables(scenario, cell.planner)
        result = registry.get(cell.planner)(scenario, seed=cell.seed, time_limit=cell.time_limit)
        row["planning_time_s"] = result.planning_time_s
        if not result.solved or result.trajectory is None:
            row["error"] = no_plan_message(cell.planner, result, cell.time_limit)
            return row
        evaluation = evaluate(result.trajectory, scenario, runs=cell.runs, seed=cell.seed)
    except CELL_ERRORS as exc:
        row["error"] = " ".join(str(exc).split())  # one line
        return row
    row["solved"] = True
    row |= headline(evaluation.metrics)
    return row


def headline(metrics: dict[str, Any]) -> dict[str, float]:
    """The table's numbers from the evaluator's metrics: team means and per-vehicle means [m].

    ``final_error_mean`` is the team mean ``(1/N) Σ_i mean_runs ‖p̂_i − p_i‖`` at
    arrival; ``final_error_rmse``, ``final_error_p95``, ``predicted_final_rmse`` and
    ``dead_reckoning_mean`` are the means over the vehicles of the per-vehicle
    values; ``anees`` is the full-state ANEES; ``arrival_time_s`` the last arrival.
    """
    fe, dr = metrics["final_error"], metrics["dead_reckoning_final_error"]
    out = {
        "final_error_mean": float(np.mean([v["mean"] for v in fe])),
        "final_error_rmse": float(np.mean([v["rmse"] for v in fe])),
        "final_error_p95": float(np.mean([v["p95"] for v in fe])),
        "predicted_final_rmse": float(np.mean(metrics["predicted_final_rmse"])),
        "dead_reckoning_mean": float(np.mean([v["mean"] for v in dr])),
        "anees": float("nan") if metrics["anees"]["full"] is None else metrics["anees"]["full"],
        "arrival_time_s": float(max(metrics["arrival_time_s"])),
    }
    out |= {f"final_error_mean_{i + 1}": float(v["mean"]) for i, v in enumerate(fe)}
    return out


def _warm_up() -> None:
    """Import the planners and load the numba kernels once in this process (a worker)."""
    from planner.evaluation.montecarlo import evaluate

    scenario = PRESETS["thesis"]()
    result = registry.get("straight")(scenario, seed=1, time_limit=1.0)
    evaluate(result.trajectory, scenario, runs=2, seed=1)


# --------------------------------------------------------------------------- execution


def run_cells(
    cells: list[Cell],
    *,
    serial: bool = False,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    cluster_kwargs: dict[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """Every cell's row, in cell order (not completion order).

    Parameters
    ----------
    cells : list of Cell
    serial : bool
        Run in this process, no Dask.
    workers : int, optional
        Worker processes of the ``LocalCluster`` (default: the CPU count).
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://host:8786``) instead.
    progress : bool
        A tqdm bar over completed cells on stderr.
    cluster_kwargs : dict, optional
        Extra ``LocalCluster`` arguments (tests: ``processes=False``).
    """
    from tqdm import tqdm

    rows: list[dict[str, Any] | None] = [None] * len(cells)
    with tqdm(total=len(cells), desc="sweep", unit="cell", disable=not progress,
              file=sys.stderr) as bar:  # fmt: skip
        for row in _completed(cells, serial, workers, scheduler, cluster_kwargs):
            rows[row["cell"]] = row
            bar.update(1)
    return [r for r in rows if r is not None]


def _completed(
    cells: list[Cell],
    serial: bool,
    workers: int | None,
    scheduler: str | None,
    cluster_kwargs: dict[str, Any] | None,
) -> Iterable[dict[str, Any]]:
    """The rows as the cells complete."""
    if serial:
        yield from map(run_cell, cells)
        return
    import logging

    from dask.distributed import Client, LocalCluster, as_completed

    from estimation.threads import cores

    cluster = None
    if scheduler is None:
        kwargs = {"n_workers": workers or cores(), "threads_per_worker": 1,
                  "processes": True, "dashboard_address": ":0",
                  "silence_logs": logging.ERROR} | (cluster_kwargs or {})  # fmt: skip
        if kwargs["processes"]:  # the workers are the parallelism: one numba thread each
            kwargs.setdefault("env", {"NUMBA_NUM_THREADS": "1"})
        cluster = LocalCluster(**kwargs)
    try:
        with _client(Client, cluster, scheduler) as client:
            client.run(_warm_up)
            # pure=False: fresh task keys, so two sweeps on one scheduler never share results
            futures = client.map(run_cell, cells, pure=False)
            try:
                for future in as_completed(futures):
                    yield future.result()
            finally:
                client.cancel(futures)
    finally:
        if cluster is not None:
            cluster.close()


def _client(client_class: type, cluster: Any, scheduler: str | None) -> Any:
    """A Dask client of ``cluster`` or of the scheduler at ``scheduler``.

    Raises
    ------
    SweepError
        The scheduler does not answer within :data:`CONNECT_TIMEOUT` seconds.
    """
    if cluster is not None:
        return client_class(cluster)
    try:
        return client_class(scheduler, timeout=CONNECT_TIMEOUT)
    except (OSError, TimeoutError) as exc:
        raise SweepError(
            f"--scheduler {scheduler}: no Dask scheduler answered within "
            f"{CONNECT_TIMEOUT:g} s ({type(exc).__name__})"
        ) from None


def scheduler_address(text: str) -> str:
    """An argparse type: a Dask scheduler address ``SCHEME://HOST:PORT``."""
    scheme, sep, rest = text.partition("://")
    host, colon, port = rest.rpartition(":")
    if not (sep and scheme in SCHEMES and host and colon and port.isdigit()) or not (
        0 < int(port) < 65536
    ):
        raise argparse.ArgumentTypeError(
            f"expected a scheduler address such as tcp://host:8786 (schemes: "
            f"{', '.join(SCHEMES)}), got {text!r}"
        )
    return text


def worker_count(text: str) -> int:
    """An argparse type: a number of worker processes, 1 to this machine's CPUs."""
    from estimation.threads import cores
    from planner.app.cli import positive_int

    value = positive_int(text)
    cpus = cores()
    if value > cpus:
        raise argparse.ArgumentTypeError(
            f"expected at most {cpus} workers (the CPUs this process may use), got {value}"
        )
    return value


# --------------------------------------------------------------------------- outputs


def columns(sweep: Sweep, rows: list[dict[str, Any]]) -> list[str]:
    """Table columns: ``cell``, the axes, :data:`ID_COLUMNS`, :data:`TEAM_COLUMNS`, per vehicle."""
    vehicles = max((int(k.rsplit("_", 1)[1]) for r in rows for k in r
                    if k.startswith("final_error_mean_")), default=0)  # fmt: skip
    return ["cell", *(a.name for a in sweep.axes), *ID_COLUMNS, *TEAM_COLUMNS,
            *(f"final_error_mean_{i}" for i in range(1, vehicles + 1))]  # fmt: skip


def to_csv(sweep: Sweep, rows: list[dict[str, Any]]) -> str:
    """``results.csv``: one row per cell; lists as JSON, floats in full, blanks for none."""

    def text(value: Any) -> str:
        if value is None:
            return ""
        if isinstance(value, list | tuple | dict):
            return json.dumps(value)
        return repr(value) if isinstance(value, float) else str(value)

    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    cols = columns(sweep, rows)
    writer.writerow(cols)
    for row in rows:
        writer.writerow([text(row.get(c)) for c in cols])
    return out.getvalue()


def write_outputs(out_dir: Path, sweep: Sweep, rows: list[dict[str, Any]]) -> list[Path]:
    """Write ``results.csv``, ``sweep.json`` and ``sweep.png`` into ``out_dir`` (staging)."""
    cols = columns(sweep, rows)
    table = [{c: row.get(c) for c in cols} for row in rows]
    paths = [out_dir / "results.csv", out_dir / "sweep.json", out_dir / "sweep.png"]
    paths[0].write_text(to_csv(sweep, rows), encoding="utf-8")
    payload = {"sweep": sweep.to_dict(), "columns": cols, "rows": table}
    paths[1].write_text(json.dumps(payload, indent=1, allow_nan=False), encoding="utf-8")
    plot_gain(sweep, rows, paths[2])
    return paths


def is_family(planner: str) -> bool:
    """A trajectory family (designed path, no OMPL planner behind it)."""
    return registry.entry(planner).factory is None


def gain_table(sweep: Sweep, rows: list[dict[str, Any]], planner: str) -> np.ndarray:
    """Median over seeds of ``planner``'s team mean final error / the best family's.

    At each grid point and seed the best family is the family planner of least
    ``final_error_mean`` there; the ratio < 1 is a gain.  When the sweep has no
    family, or ``planner`` is one, the value is ``planner``'s own
    ``final_error_mean`` [m].  Shape: one entry per value of each axis; NaN where
    no seed has both numbers.
    """
    shape = tuple(len(a.values) for a in sweep.axes)
    by: dict[tuple[tuple[Any, ...], str, int], float] = {}
    points = {}
    for row in rows:
        if row["solved"]:
            key = tuple(json.dumps(row[a.name]) for a in sweep.axes)
            by[(key, row["planner"], row["seed"])] = row["final_error_mean"]
    for point in itertools.product(*(range(n) for n in shape)):
        points[point] = tuple(
            json.dumps(a.labels[i]) for a, i in zip(sweep.axes, point, strict=True)
        )
    families = [p for p in sweep.planners if is_family(p)]
    ratio = bool(families) and not is_family(planner)
    out = np.full(shape, np.nan)
    for point, key in points.items():
        values = []
        for seed in sweep.seeds:
            mine = by.get((key, planner, seed))
            if mine is None:
                continue
            if not ratio:
                values.append(mine)
                continue
            best = [by[(key, f, seed)] for f in families if (key, f, seed) in by]
            if best:
                values.append(mine / min(best))
        if values:
            out[point] = float(np.median(values))
    return out


def plot_gain(sweep: Sweep, rows: list[dict[str, Any]], path: Path) -> None:
    """``sweep.png``: each non-family planner's error over the best family's, over the grid.

    A heat map over the first two axes (the later axes, if any, folded in by the
    median), a line plot for one axis, bars for none.  Without non-family planners
    (or without families) each planner's own median team mean final error is drawn.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    others = [p for p in sweep.planners if not is_family(p)]
    families = [p for p in sweep.planners if is_family(p)]
    shown = others if (others and families) else list(sweep.planners)
    ratio = bool(others and families)
    what = "team mean final error / best family's" if ratio else "team mean final error [m]"
    n = len(shown)
    fig, axs = plt.subplots(1, n, figsize=(5.0 * n, 4.2), squeeze=False)
    for ax, planner in zip(axs[0], shown, strict=True):
        table = gain_table(sweep, rows, planner)
        if table.ndim > 2:
            table = _median_of_finite(table.reshape(*table.shape[:2], -1))
        _draw(ax, sweep, table, ratio, what)
        ax.set_title(f"{planner}: {what}\n(median over seeds)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _median_of_finite(table: np.ndarray) -> np.ndarray:
    """Median over the last axis of the finite entries; NaN where there is none.

    (``np.nanmedian`` warns "All-NaN slice" for a grid point that failed on every
    seed: that is a failed cell, shown hatched, not a warning.)
    """
    out = np.full(table.shape[:-1], np.nan)
    for index in np.ndindex(out.shape):
        values = table[index][np.isfinite(table[index])]
        if values.size:
            out[index] = float(np.median(values))
    return out


def _label(value: Any) -> str:
    return f"{value:g}" if isinstance(value, float) else json.dumps(value)


def _draw(ax: Any, sweep: Sweep, table: np.ndarray, ratio: bool, what: str) -> None:
    """One planner's panel: bars, a line or a heat map; failed points are hatched, labelled."""
    from matplotlib.patches import Rectangle

    finite = table[np.isfinite(table)]
    if table.ndim == 0 or not sweep.axes:
        ax.bar([0], [float(table)] if finite.size else [0.0], hatch=None if finite.size else "//")
        ax.set_xticks([0], ["every seed failed"] if not finite.size else [""])
        ax.set_ylabel(what)
        return
    first = sweep.axes[0]
    if table.ndim == 1:
        ax.plot(range(len(table)), table, "o-")
        failed = np.flatnonzero(~np.isfinite(table))
        if failed.size:
            ax.plot(failed, np.full(failed.size, np.nanmin(table) if finite.size else 0.0), "x",
                    color="0.3", label="every seed failed")  # fmt: skip
            ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8)
        ax.set_xticks(range(len(table)), [_label(v) for v in first.labels])
        ax.set_xlabel(first.name)
        ax.set_ylabel(what)
        if ratio:
            ax.axhline(1.0, color="0.5", lw=0.8, ls="--")
        return
    second = sweep.axes[1]
    if ratio and finite.size:
        span = max(abs(finite - 1.0).max(), 1e-3)
        image = ax.imshow(table.T, origin="lower", cmap="RdBu_r", vmin=1 - span, vmax=1 + span)
    else:
        image = ax.imshow(table.T, origin="lower", cmap="viridis")
    for (i, j), v in np.ndenumerate(table):
        if math.isnan(v):  # no seed solved: hatched grey, never a colour of the scale
            ax.add_patch(Rectangle((i - 0.5, j - 0.5), 1.0, 1.0, facecolor="0.85",
                                   edgecolor="0.4", hatch="///", lw=0.0))  # fmt: skip
            ax.text(i, j, "failed", ha="center", va="center", fontsize=8, color="black",
                    bbox={"facecolor": "white", "edgecolor": "none", "pad": 1.0})  # fmt: skip
            continue
        rgba = image.cmap(image.norm(v))
        dark = 0.299 * rgba[0] + 0.587 * rgba[1] + 0.114 * rgba[2] < 0.5  # luma
        ax.text(i, j, f"{v:.3g}", ha="center", va="center", fontsize=8,
                color="white" if dark else "black")  # fmt: skip
    ax.set_xticks(range(table.shape[0]), [_label(v) for v in first.labels])
    ax.set_yticks(range(table.shape[1]), [_label(v) for v in second.labels])
    ax.set_xlabel(first.name)
    ax.set_ylabel(second.name)
    bar = ax.figure.colorbar(image, ax=ax, shrink=0.8)
    bar.set_label(what + (" (< 1: planner better)" if ratio else ""), fontsize=8)


# --------------------------------------------------------------------------- command line


def main(argv: list[str] | None = None, prog: str = "sweep.py") -> int:
    """``coopnav sweep SWEEP.toml [--out DIR] [--serial | --workers N | --scheduler A]``.

    Exit codes as ``plan.py``: 0 done (failed cells are rows, not failures), 2 bad
    input (one line on stderr, nothing written), 130 interrupted.
    """
    from planner.app.cli import EXIT_OK, OneLineParser, exit_code
    from planner.app.output import OutputSet

    p = OneLineParser(prog=prog, description="Run a parameter sweep (planners × seeds × grid).")
    p.add_argument("sweep", type=Path, help="sweep TOML file")
    p.add_argument("--out", type=Path, default=Path("out/sweep"), help="output directory")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--serial", action="store_true", help="run in this process, no Dask")
    where.add_argument(
        "--workers", type=worker_count, help="LocalCluster worker processes (at most the CPUs)"
    )
    where.add_argument(
        "--scheduler", metavar="ADDRESS", type=scheduler_address,
        help="an existing Dask scheduler, e.g. tcp://host:8786",
    )  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    args = p.parse_args(argv)

    def work() -> int:
        sweep = load_sweep(args.sweep)
        cells = sweep.cells()
        with OutputSet.open(args.out) as out:  # checked before any work
            rows = run_cells(cells, serial=args.serial, workers=args.workers,
                             scheduler=args.scheduler, progress=not args.quiet)  # fmt: skip
            write_outputs(out.staging, sweep, rows)
            written = out.commit()
        failed = sum(not r["solved"] for r in rows)
        if not args.quiet:
            print(summary(sweep, rows))
        print(f"{len(rows)} cells ({failed} failed); wrote "
              + ", ".join(str(args.out / q.name) for q in written))  # fmt: skip
        return EXIT_OK

    return exit_code(work)


def summary(sweep: Sweep, rows: list[dict[str, Any]]) -> str:
    """Markdown table: grid point × planner, medians over seeds of the team errors [m]."""
    head = [a.name for a in sweep.axes] + ["planner", "solved", "final error mean [m]",
                                           "predicted [m]", "dead reckoning [m]"]  # fmt: skip
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for row in rows:
        key = (*(json.dumps(row[a.name]) for a in sweep.axes), row["planner"])
        groups.setdefault(key, []).append(row)
    for key, group in groups.items():
        ok = [r for r in group if r["solved"]]

        def med(col: str, ok: list[dict[str, Any]] = ok) -> str:
            return f"{np.median([r[col] for r in ok]):.2f}" if ok else "—"

        labels = [_label(group[0][a.name]) for a in sweep.axes]
        cells = [*labels, key[-1], f"{len(ok)}/{len(group)}", med("final_error_mean"),
                 med("predicted_final_rmse"), med("dead_reckoning_mean")]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
