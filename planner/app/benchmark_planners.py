"""Planners against the hand-designed families: time, predicted error, Monte Carlo error.

For each scenario (default: the ``thesis`` preset and
``examples/scenarios/obstacles.toml``) and each planner, plans with ``--seeds``
seeds (the deterministic families once), then evaluates every plan with
``--runs`` Monte Carlo runs (noise seed = plan seed).  Reports per planner:

- plans solved (valid and arriving by the horizon) out of the seeds;
- median planning time (the anytime planners use the whole limit) and median
  time to the first feasible plan;
- median predicted final error (mean over vehicles of the EKF-rollout RMSE at
  arrival) and the median over plans of the Monte Carlo final-error mean and
  variance (averaged over the two vehicles), plus the best plan's;
- median arrival time of the later vehicle.

Usage::

    coopnav benchmark [--seeds 10] [--time-limit 5] [--runs 1000]
        [--scenarios thesis examples/scenarios/obstacles.toml] [--planners ...] [--out DIR]
        [--ompl-benchmark [--max-iterations N]]

Writes ``DIR/benchmark_planners.json`` (every plan's metrics.json mapping,
:func:`planner.evaluation.metrics.plan_metrics`) and ``DIR/benchmark_planners.md``.

``--ompl-benchmark`` runs ``ompl.tools.Benchmark`` instead
(:func:`planner.app.benchmark.run_benchmark`, ``--seeds`` runs per planner, seed 1):
planners are our OMPL planners (default: every one) and any ``ompl.geometric``
planner by its class name (``RRTstar``, ``BITstar``, ``AORRTC``, ...), logged as
OMPL logs them (``geometric_rrt-cost``, ``geometric_RRTstar``).  Every run's plan
gets its predicted error and the Monte Carlo final error of that same plan
(``--runs``/``--mc-runs`` runs, mean, RMSE and p95 per vehicle) as run properties;
our tree planners' best predicted error over time goes into the progress rows.
For each scenario it writes ``DIR/ompl_<scenario>.log``, the Planner Arena
database ``DIR/ompl_<scenario>.db`` (OMPL's converter), the figures
``DIR/ompl_<scenario>_mc_error.png`` (box plot of the Monte Carlo error per
planner, over the plans that met the deadline; not written if none did) and
``DIR/ompl_<scenario>_convergence.png`` (best predicted error against time, from
the database's progress table), and ``DIR/ompl_benchmark.md``.
``--max-iterations N`` bounds our tree planners (OMPL's stop at the time limit).

A planner name that is neither ours nor an OMPL planner class is one ``error:``
line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from planner import registry
from planner.app import benchmark
from planner.app.cli import OneLineParser, exit_code, positive_float, positive_int
from planner.app.figures import save_error_boxplot
from planner.evaluation.metrics import plan_metrics
from planner.evaluation.montecarlo import check_runs, evaluate
from planner.problem.scenario import ScenarioError, load_scenario
from planner.registry import PlanningError


def measure(scenario, planner: str, seed: int, time_limit: float, runs: int) -> dict:
    """Plan once and evaluate the plan: its metrics.json mapping, plus the first-plan time."""
    try:
        result = registry.get(planner)(scenario, seed=seed, time_limit=time_limit)
    except PlanningError as exc:
        return {"planner": planner, "scenario": scenario.name, "seed": seed, "solved": False,
                "error": str(exc)}  # fmt: skip
    evaluation = (
        evaluate(result.trajectory, scenario, runs=runs, seed=seed) if result.solved else None
    )
    row = plan_metrics(planner, scenario, seed, result, evaluation)
    row["first_solution_s"] = result.info.get("time_to_first_solution_s", result.planning_time_s)
    return row


def summarise(rows: list[dict]) -> dict:
    """Medians over one planner's plans on one scenario."""
    solved = [r for r in rows if r["solved"]]
    out: dict = {"solved": len(solved), "plans": len(rows)}
    times = [r["planning_time_s"] for r in rows if "planning_time_s" in r]
    if times:
        out["planning_time_s"] = float(np.median(times))
    if not solved:
        return out
    first = [r["first_solution_s"] for r in solved if r["first_solution_s"] is not None]
    pred = [float(np.mean(r["predicted_final_rmse"])) for r in solved]
    mean = [float(np.mean([f["mean"] for f in r["final_error"]])) for r in solved]
    var = [float(np.mean([f["var"] for f in r["final_error"]])) for r in solved]
    best = int(np.argmin(mean))
    out.update(
        first_solution_s=float(np.median(first)) if first else None,
        predicted=float(np.median(pred)),
        mc_mean=float(np.median(mean)),
        mc_var=float(np.median(var)),
        best_mc_mean=mean[best],
        best_mc_var=var[best],
        arrival_s=float(np.median([max(r["arrival_time_s"]) for r in solved])),
    )
    return out


def table(name: str, summary: dict[str, dict]) -> str:
    """The Markdown table of one scenario's per-planner summaries."""
    head = (
        f"### {name}\n\n| planner | solved | planning time [s] | first plan [s] | "
        "predicted [m] | MC mean ± var [m, m²] | best plan MC mean ± var | arrival [s] |\n"
        "|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for planner, s in summary.items():
        if not s["solved"]:
            t = s.get("planning_time_s")
            took = "cannot plan" if t is None else f"{t:.2f}"
            lines.append(f"| {planner} | 0/{s['plans']} | {took} | – | – | – | – | – |")
            continue
        first = "–" if s["first_solution_s"] is None else f"{s['first_solution_s']:.2f}"
        lines.append(
            f"| {planner} | {s['solved']}/{s['plans']} | {s['planning_time_s']:.2f} | {first} | "
            f"{s['predicted']:.2f} | {s['mc_mean']:.2f} ± {s['mc_var']:.1f} | "
            f"{s['best_mc_mean']:.2f} ± {s['best_mc_var']:.1f} | {s['arrival_s']:.1f} |"
        )
    return head + "\n".join(lines) + "\n"


def _median(values: list, digits: int = 2) -> str:
    """Median of the finite values, with ``digits`` decimals ("–" if none)."""
    finite = [v for v in values if v is not None and np.isfinite(v)]
    return f"{np.median(finite):.{digits}f}" if finite else "–"


def _vehicle_mean(row: dict, statistic: str, n_vehicles: int) -> float | None:
    """Mean over vehicles of the run's ``mc_final_error_<statistic>_v<i>`` column."""
    values = [row.get(f"mc_final_error_{statistic}_v{i}") for i in range(1, n_vehicles + 1)]
    return None if any(v is None for v in values) else float(np.mean(values))


def ompl_table(scenario, rows: list[dict], runs: int, db: Path) -> str:
    """The runs of ``db``: time median over every run, the rest over deadline-met runs."""
    n = len(scenario.vehicles)
    lines = [
        f"#### ompl.tools.Benchmark on {scenario.name} ({runs} runs, database `{db.name}`)\n",
        "| planner | solved | deadline met | time [s] | predicted [m] | MC mean [m] | "
        "MC RMSE [m] | MC p95 [m] | arrival [s] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name in dict.fromkeys(r["planner"] for r in rows):
        mine = [r for r in rows if r["planner"] == name]
        ok = [r for r in mine if r["deadline_met"]]
        lines.append(
            f"| {name} | {sum(bool(r['solved']) for r in mine)}/{len(mine)} | "
            f"{len(ok)}/{len(mine)} | {_median([r['time'] for r in mine])} | "
            f"{_median([r['predicted_final_error'] for r in ok])} | "
            f"{_median([r['mc_final_error_mean'] for r in ok])} | "
            f"{_median([_vehicle_mean(r, 'rmse', n) for r in ok])} | "
            f"{_median([_vehicle_mean(r, 'p95', n) for r in ok])} | "
            f"{_median([r['arrival_time'] for r in ok], 1)} |"
        )
    return "\n".join(lines) + "\n"


def convergence_bands(
    series: list[tuple[np.ndarray, np.ndarray]], grid: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Median, minimum and maximum over runs of step series, on ``grid``, and the run count.

    Each run is a step function (its value holds from one sample to the next and
    after its last); before a run's first sample it has no plan and does not count.
    Where no run has a plan the statistics are NaN.

    Returns
    -------
    median, low, high : ndarray, shape (len(grid),)
        [m]
    count : ndarray of int, shape (len(grid),)
        Runs with a plan at each grid time.
    """
    values = np.full((len(series), len(grid)), np.nan)
    for r, (t, v) in enumerate(series):
        if len(t) == 0:
            continue
        k = np.searchsorted(t, grid, side="right") - 1
        values[r] = np.where(k >= 0, np.asarray(v)[np.maximum(k, 0)], np.nan)
    count = np.isfinite(values).sum(axis=0)
    median, low, high = (np.full(len(grid), np.nan) for _ in range(3))
    for j in np.flatnonzero(count):
        column = values[np.isfinite(values[:, j]), j]
        median[j], low[j], high[j] = np.median(column), column.min(), column.max()
    return median, low, high, count


def plot_convergence(progress: dict[str, list], ax=None) -> list:
    """Best predicted error [m] against time [s]: each planner's median over runs and spread.

    For each planner (one colour): the median over its runs that have a plan by
    then (thick), the band from their minimum to their maximum, and every run
    faintly.  ``progress`` is :func:`planner.app.benchmark.read_progress`'s
    mapping; returns the artists.  The legend sits outside the axes.
    """
    if ax is None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(9, 5))
    artists = []
    ends = [float(t[-1]) for series in progress.values() for t, _ in series if len(t)]
    grid = np.linspace(0.0, max(ends) if ends else 1.0, 400)
    for k, (name, series) in enumerate(progress.items()):
        c = f"C{k}"
        for t, value in series:
            artists += ax.step(t, value, where="post", color=c, alpha=0.2, lw=0.6)
        median, low, high, _ = convergence_bands(series, grid)
        band = ax.fill_between(grid, low, high, step="post", color=c, alpha=0.15, lw=0)
        artists.append(band)
        runs = f"{len(series)} run" + ("s" if len(series) != 1 else "")
        label = f"{name}: median of {runs} with a plan (band: min–max)"
        artists += ax.step(grid, median, where="post", color=c, lw=2.0, label=label)
    ax.set_xlabel("time since the run started [s]")
    ax.set_ylabel("best predicted final error [m] (mean over vehicles)")
    ax.ticklabel_format(axis="y", useOffset=False)  # metres, not an offset of 1e-11
    ax.grid(alpha=0.3)
    if progress:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    return artists


def save_convergence(path: Path, progress: dict[str, list], title: str) -> Path:
    """:func:`plot_convergence` written to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10, 5))
    plot_convergence(progress, ax)
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def ompl_benchmark(scenario, args, planners: list[str]) -> str:
    """One scenario through ``ompl.tools.Benchmark``: log, database, figures and its table."""
    stem = args.out / f"ompl_{scenario.name}"
    log, db = Path(f"{stem}.log"), Path(f"{stem}.db")
    params = {} if args.max_iterations is None else {"max_iterations": args.max_iterations}
    benchmark.run_benchmark(
        scenario,
        planners,
        time_limit=args.time_limit,
        runs=args.seeds,
        mc_runs=args.runs,
        params=params,
        log=log,
    )
    benchmark.write_database([log], db)
    rows = benchmark.read_runs(db)
    # Only plans that are valid and in time (deadline met), as in the table.
    ok = [r for r in rows if r["deadline_met"]]
    names = [
        n for n in dict.fromkeys(r["planner"] for r in rows) if any(r["planner"] == n for r in ok)
    ]
    if names:
        save_error_boxplot(
            Path(f"{stem}_mc_error.png"),
            [np.array([r["mc_final_error_mean"] for r in ok if r["planner"] == n]) for n in names],
            names,
            f"{scenario.name}: Monte Carlo final error of each run's plan (deadline met)\n"
            f"(mean over vehicles, {args.runs} runs per plan)",
        )
    save_convergence(
        Path(f"{stem}_convergence.png"),
        benchmark.read_progress(db),
        f"{scenario.name}: best predicted final error during the search",
    )
    return ompl_table(scenario, rows, args.seeds, db)


def check_planners(planners: list[str], ompl: bool) -> None:
    """Refuse, in one line, a name the chosen mode cannot run."""
    if ompl:
        benchmark.resolve(planners)
        return
    for name in planners:
        if name in registry.names():
            continue
        if benchmark.ompl_class(name) is not None:
            raise benchmark.BenchmarkError(
                f"{name} is an OMPL planner class: it runs with --ompl-benchmark"
            )
        raise benchmark.BenchmarkError(
            f"unknown planner {name!r} (known: {', '.join(registry.names())}; "
            "with --ompl-benchmark also any ompl.geometric planner class)"
        )


def _iterations(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer ≥ 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer ≥ 0, got {text!r}")
    return value


def main(argv: list[str] | None = None, prog: str = "benchmark_planners.py") -> int:
    """Run the benchmark (``coopnav benchmark``); 0 done, 2 bad input (one line)."""
    p = OneLineParser(prog=prog, description=__doc__.splitlines()[0])
    p.add_argument(
        "--seeds", type=positive_int, default=10, help="plans (Benchmark runs) per planner"
    )
    p.add_argument("--time-limit", type=positive_float, default=5.0, help="per plan [s]")
    p.add_argument(
        "--runs", "--mc-runs", dest="runs", type=positive_int, default=1000,
        help="Monte Carlo runs per plan",
    )  # fmt: skip
    p.add_argument(
        "--scenarios", nargs="+", default=["thesis", "examples/scenarios/obstacles.toml"],
        help="presets or TOML files",
    )  # fmt: skip
    p.add_argument(
        "--planners", nargs="+", default=None,
        help="registry names (default: every one; with --ompl-benchmark every OMPL planner "
        "of ours), and with --ompl-benchmark any ompl.geometric class (RRTstar, BITstar, ...)",
    )  # fmt: skip
    p.add_argument("--out", type=Path, default=Path("examples/output"), help="output directory")
    p.add_argument(
        "--ompl-benchmark", action="store_true",
        help="run ompl.tools.Benchmark instead: log, database and figures in --out",
    )  # fmt: skip
    p.add_argument(
        "--max-iterations", type=_iterations, default=None,
        help="with --ompl-benchmark: bound our tree planners' iterations",
    )  # fmt: skip
    args = p.parse_args(argv)
    return exit_code(lambda: _dispatch(args))


def _dispatch(args: argparse.Namespace) -> int:
    check_runs(args.runs, "--runs")  # before any work
    try:
        if args.ompl_benchmark:
            planners = args.planners or benchmark.benchmarkable()
            check_planners(planners, ompl=True)
            return ompl_main(args, planners)
        # trajopt (minutes by design) is the yardstick of examples/convergence.py, not a row here
        planners = args.planners or [n for n in registry.names() if n != "trajopt"]
        check_planners(planners, ompl=False)
        return families_main(args, planners)
    except (ScenarioError, benchmark.BenchmarkError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def ompl_main(args, planners: list[str]) -> int:
    """``--ompl-benchmark``: every scenario through ``ompl.tools.Benchmark``."""
    scenarios = [load_scenario(spec) for spec in args.scenarios]
    for scenario in scenarios:
        registry.check_tables(scenario, planners)
    args.out.mkdir(parents=True, exist_ok=True)
    report = [
        f"ompl.tools.Benchmark: {args.seeds} runs per planner, {args.time_limit:g} s limit, "
        f"{args.runs} Monte Carlo runs per plan (noise seed 1 for every plan).\n"
    ]
    for scenario in scenarios:
        report.append(ompl_benchmark(scenario, args, planners))
        print(report[-1], file=sys.stderr, flush=True)
    (args.out / "ompl_benchmark.md").write_text("\n".join(report))
    print("\n".join(report))
    return 0


def families_main(args, planners: list[str]) -> int:
    """Planners against the families: plan, evaluate that plan, summarise."""
    rows: list[dict] = []
    report = [
        f"Planners vs families: {args.seeds} seeds, {args.time_limit:g} s limit, "
        f"{args.runs} Monte Carlo runs per plan.\n"
    ]
    for spec in args.scenarios:
        scenario = load_scenario(spec)
        registry.check_tables(scenario, planners)
        summary = {}
        for planner in planners:
            # The families (no OMPL factory) are deterministic: one plan.
            seeds = [1] if registry.entry(planner).factory is None else range(1, args.seeds + 1)
            mine = [measure(scenario, planner, s, args.time_limit, args.runs) for s in seeds]
            rows += mine
            summary[planner] = summarise(mine)
            print(f"{scenario.name} {planner}: {summary[planner]}", file=sys.stderr, flush=True)
        report.append(table(scenario.name, summary))
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "benchmark_planners.json").write_text(json.dumps(rows, indent=1))
    (args.out / "benchmark_planners.md").write_text("\n".join(report))
    print("\n".join(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
