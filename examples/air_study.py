"""Airplanes in 3-D: final error with or without an altimeter, with or without vertical manoeuvres.

On ``examples/scenarios/air_pair.toml`` (the thesis pair at altitude, goals at
500 m and 200 m), each plan of the families is flown level (a steady climb or
descent to the goal height) and with vertical sinusoids (amplitude ``--amp``,
wavelength 1000 m along the track, the two airplanes out of phase).  Each plan
is scored by the Monte Carlo evaluator of ``plan.py`` under two sensor sets:
inter-vehicle range only, and range plus a barometric altimeter on each airplane
(``sigma_altimeter``), and from two starts: the file's (every start known
exactly) and one whose altitudes are uncertain by ``--sigma-z0`` (a barometric
offset at take-off: ``initial_cov`` with σz0² on each z, 0 elsewhere).  The table
reports each vehicle's mean final 3-D error,
the predicted vertical standard deviation at arrival (``√P_zz`` of the
covariance rollout), and the ANEES.  Every plan is checked sample by sample
first (turn rate, climb rate ≤ speed · sin(max_pitch), 3-D separation, altitude
band).

With ``--refine-seeds N``, ``rrt-cost`` + refine (the default pipeline of
``plan.py``, :func:`planner.pipeline.plan`) plans each sensor set and start
itself, seeds ``1..N``, bounded by iterations (``--iterations`` for the search,
``--refine-iterations`` gradient evaluations for the refiner), and is scored the
same way.  ``examples/air_tree_study.py`` scores ``rrt-cost`` and ``rrt-cost`` +
refine over more seeds, range only.

Usage::

    python examples/air_study.py [--runs 1000] [--seed 1] [--amp 40] [--sigma-z0 30]
        [--refine-seeds 0] [--iterations 300] [--refine-iterations 60] [--out DIR] [--docs]

Writes ``DIR/air_study.json``, ``DIR/air_study.md`` and ``DIR/air_study.png``;
with ``--docs`` also ``docs/results/air.md`` and ``docs/figures/air_study.png``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from planner.app.scripts import OneLineParser, exit_code, positive_int
from planner.evaluation.montecarlo import evaluate
from planner.families import VerticalParams, make_family
from planner.problem.filtering import predicted_covariance
from planner.problem.scenario import Sensors, load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "examples" / "scenarios" / "air_pair.toml"
FAMILIES = ("straight", "sine-outphase", "sine-diff")
SENSORS = {"range": ("range",), "range + altimeter": ("range", "altimeter")}


def plans(scenario, amp: float) -> dict[str, tuple]:
    """``label -> (trajectory, family, vertical amplitude)``, every plan checked."""
    out = {}
    for family in FAMILIES:
        for vertical in (0.0, amp):
            vp = VerticalParams((vertical,) * scenario.n_vehicles) if vertical else None
            traj, _ = make_family(family, scenario, vertical=vp)
            problems = traj.violations(scenario) + traj.goal_misses(scenario)
            if problems:
                raise SystemExit(f"error: {family} (A_z = {vertical:g} m): {'; '.join(problems)}")
            label = family + (f" + vertical sine {vertical:g} m" if vertical else " (level)")
            out[label] = (traj, family, vertical)
    return out


def initial_cov(scenario, sigma_z0: float) -> tuple[float, ...] | None:
    """σz0² on every airplane's z, 0 elsewhere (``None`` for σz0 = 0: a known start)."""
    if sigma_z0 == 0:
        return None
    team = scenario.team
    cov = np.zeros(team.state_dim)
    for i in range(team.size):
        if team.has_altitude(i):
            cov[team.position_idx(i)[2]] = sigma_z0**2
    return tuple(cov.tolist())


#: The plan label's prefix of the pipeline's rows.
REFINED = "rrt-cost + refine"
#: [s] the pipeline's budget: only a hung search reaches it, and its shares of it never
#: bind before the iteration caps do (the results do not depend on the machine's load)
BACKSTOP = 3600.0


def cases(base, sigma_z0: float) -> list[tuple[str, object]]:
    """``(sensor set, scenario)`` of every sensor set and start (known, then σz0)."""
    return [
        (sensors, dataclasses.replace(base, sensors=Sensors(names, base.sensors.max_range),
                                      initial_cov=initial_cov(base, z0)))
        for z0 in (0.0, sigma_z0)
        for sensors, names in SENSORS.items()
    ]  # fmt: skip


def score(traj, s, sensors: str, z0: float, runs: int, seed: int, **plan: object) -> dict:
    """One row: the plan under one sensor set and start (final errors, predicted σz, ANEES)."""
    t0 = time.perf_counter()
    ev = evaluate(traj, s, runs=runs, seed=seed)
    P = predicted_covariance(traj, s)
    team = s.team
    sigma_z = [
        float(np.sqrt(P[a, team.position_idx(i)[2], team.position_idx(i)[2]]))
        for i, a in enumerate(traj.arrival_step)
    ]
    row = {
        **plan,
        "sensors": sensors,
        "sigma_z0_m": z0,
        "final_error_mean_m": [e["mean"] for e in ev.metrics["final_error"]],
        "predicted_rmse_m": ev.metrics["predicted_final_rmse"],
        "predicted_sigma_z_m": sigma_z,
        "anees": ev.metrics["anees"]["full"],
        "evaluation_s": time.perf_counter() - t0,
    }
    print(f"{row['plan']:38s} {sensors:18s} σz0 {z0:4g} m  " + " / ".join(
        f"{e:.2f}" for e in row["final_error_mean_m"]) + " m", flush=True)  # fmt: skip
    return row


def measure(base, runs: int, seed: int, amp: float, sigma_z0: float) -> list[dict]:
    """Every family plan under every sensor set and start."""
    rows = []
    for label, (traj, family, vertical) in plans(base, amp).items():
        for sensors, s in cases(base, sigma_z0):
            z0 = 0.0 if s.initial_cov is None else sigma_z0
            rows.append(score(traj, s, sensors, z0, runs, seed, plan=label, family=family,
                              vertical_amplitude_m=vertical))  # fmt: skip
    return rows


def refine_rows(base, args: argparse.Namespace) -> list[dict]:
    """``rrt-cost`` + refine planned for every sensor set and start, seeds 1..refine_seeds."""
    from planner.pipeline import plan
    from planner.refine import RefineParams

    rows = []
    params = RefineParams(max_iterations=args.refine_iterations)
    for sensors, s in cases(base, args.sigma_z0):
        z0 = 0.0 if s.initial_cov is None else args.sigma_z0
        s = dataclasses.replace(s, planners={"rrt-cost": {"max_iterations": args.iterations}})
        for k in range(1, args.refine_seeds + 1):
            result = plan("rrt-cost", s, seed=k, time_limit=BACKSTOP, params=params)
            label = f"{REFINED} seed {k}"
            traj = result.trajectory
            problems = traj.violations(s) + traj.goal_misses(s) if traj is not None else ["none"]
            if not result.solved or problems:
                raise SystemExit(f"error: {label}: {'; '.join(problems)}")
            start = result.info["refine"].get("start_planner")
            rows.append(score(traj, s, sensors, z0, args.runs, args.seed, plan=label,
                              family=REFINED, vertical_amplitude_m=None,
                              start_planner=start))  # fmt: skip
    return rows


def lie_ranks(base, trajectory, states: int = 5) -> dict[str, dict]:
    """Lie rank (order 2) at ``states`` samples of the plan, and the graph rule, per sensor set."""
    from estimation import observability as ob
    from planner.problem.filtering import sensor_suite

    X = trajectory.states[np.linspace(1, trajectory.steps, states).astype(int)]
    out = {}
    for sensors, names in SENSORS.items():
        s = dataclasses.replace(base, sensors=Sensors(names, base.sensors.max_range))
        suite = sensor_suite(s)
        rank = ob.lie_observability_rank(X, suite, order=2, team=s.team)
        out[sensors] = {
            "lie_rank": sorted(set(int(r) for r in rank)),
            "rule": ob.predicted_lie_rank(suite, s.n_vehicles, s.team),
            "state_dim": s.team.state_dim,
        }
    return out


def markdown(rows: list[dict], args: argparse.Namespace, ranks: dict | None = None) -> str:
    """The results page."""
    lines = [
        "# Airplanes: altimeter and vertical manoeuvres",
        "",
        "Written by `python examples/air_study.py "
        f"--runs {args.runs} --seed {args.seed} --amp {args.amp:g} "
        f"--sigma-z0 {args.sigma_z0:g} --refine-seeds {args.refine_seeds} "
        f"--iterations {args.iterations} --refine-iterations {args.refine_iterations} --docs` on "
        "`examples/scenarios/air_pair.toml`. Two Dubins airplanes fly the thesis leg at",
        "altitude; see [Air vehicles in 3-D](../airplane.md). Every plan passed the",
        "sample-by-sample check first: turn rate, climb rate ≤ speed · sin(max_pitch), 3-D",
        "separation and the",
        "altitude band. Final error is the 3-D position error at arrival, as a mean over runs",
        "for vehicle 1 / vehicle 2. σz is the predicted vertical standard deviation at arrival",
        "(√P_zz of the covariance rollout).",
        "",
        "| plan | sensors | start σz0 [m] | final error mean [m] | predicted σz [m] | ANEES |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        err = " / ".join(f"{e:.2f}" for e in r["final_error_mean_m"])
        sz = " / ".join(f"{e:.2f}" for e in r["predicted_sigma_z_m"])
        lines.append(
            f"| {r['plan']} | {r['sensors']} | {r['sigma_z0_m']:g} | {err} | {sz} | "
            f"{r['anees']:.2f} |"
        )
    best = {
        (s, z0): min(
            (
                r
                for r in rows
                if r["sensors"] == s and r["sigma_z0_m"] == z0 and r["family"] != REFINED
            ),  # fmt: skip
            key=lambda r: np.mean(r["final_error_mean_m"]),
        )
        for s in SENSORS
        for z0 in dict.fromkeys(r["sigma_z0_m"] for r in rows)
    }

    def team(r):
        return float(np.mean(r["final_error_mean_m"]))

    def pick(sensors, z0):  # the families: one plan under every sensor set and start
        return [r for r in rows if r["sensors"] == sensors and r["sigma_z0_m"] == z0
                and r["family"] != REFINED]  # fmt: skip

    z0 = max(r["sigma_z0_m"] for r in rows)
    bare, alt = pick("range", z0), pick("range + altimeter", z0)
    known = max(
        abs(team(a) - team(b))
        for a, b in zip(pick("range", 0.0), pick("range + altimeter", 0.0), strict=True)
    )
    gain = [team(a) - team(b) for a, b in zip(bare, alt, strict=True)]
    worst = max(bare, key=lambda r: r["anees"])
    lines += [
        "",
        "What the table shows:",
        "",
        f"- From a known start, the altimeter changes a family's final error by at most "
        f"{known:.2f} m:",
        "the climb-rate odometry drifts the height by only the predicted σz above, and the",
        "error is the horizontal drift that inter-vehicle ranges cannot see.",
        f"- From a start altitude uncertain by σz0 = {z0:g} m, range alone leaves the common "
        "height unobservable (Lie rank below), and the altimeter removes "
        f"{min(gain):.1f} to {max(gain):.1f} m of a family's team mean final error.",
        f"- Without the altimeter and from the uncertain start the EKF is inconsistent "
        f"(ANEES up to {worst['anees']:.1f} of 8, {worst['plan']}): it is linearised "
        "about an estimated height difference that the ranges barely see. "
        "Vertical manoeuvres change that ANEES, but they do not make the common height "
        "observable. Only an absolute reference (the altimeter, a beacon, or a ground "
        "vehicle at a known altitude) does.",
    ]
    refined = [r for r in rows if r["family"] == REFINED]
    if refined:
        lines += ["", f"`{REFINED}`, planned for each sensor set and start (`--refine-seeds "
                  f"{args.refine_seeds}`, {args.iterations} search iterations, "
                  f"{args.refine_iterations} refinement iterations), against the best family:",
                  ""]  # fmt: skip
        for (s, z0), b in best.items():
            mine = [team(r) for r in refined if r["sensors"] == s and r["sigma_z0_m"] == z0]
            lines.append(
                f"- {s}, σz0 {z0:g} m: mean {np.mean(mine):.2f} m over {len(mine)} seeds "
                f"(range {min(mine):.2f}–{max(mine):.2f} m) against {team(b):.2f} m "
                f"({b['plan']}); {sum(m < team(b) for m in mine)} of {len(mine)} seeds better."
            )
    lines += [
        "",
        "![Final errors and the plans](../figures/air_study.png)",
        "",
        "Best family by the team's mean final error: "
        + "; ".join(
            f"{s}, σz0 {z0:g} m: {r['plan']} ({np.mean(r['final_error_mean_m']):.2f} m)"
            for (s, z0), r in best.items()
        )
        + ".",
        "",
        *(
            [
                "Lie rank of the team along the straight plan (order 2, at 5 samples), and the",
                "graph-and-beacons rule extended to 3-D ([Air vehicles in 3-D](../airplane.md)):",
                "",
                "| sensors | Lie rank | rule | state entries |",
                "|---|---|---|---|",
                *(
                    f"| {k} | {', '.join(map(str, v['lie_rank']))} | {v['rule']} | "
                    f"{v['state_dim']} |"
                    for k, v in (ranks or {}).items()
                ),
                "",
            ]
            if ranks
            else []
        ),
        "**More seeds of `rrt-cost` are on their own page.** `examples/air_tree_study.py` "
        "scores `rrt-cost` and `rrt-cost` + refine against these families over ten seeds "
        "(range only) and measures the time to a first plan "
        "([rrt-cost on the airplane pair](air_tree.md)).",
        "",
    ]
    return "\n".join(lines)


def figure(rows: list[dict], trajectories: dict, path: Path) -> None:
    """Bars of the team's mean final error per plan and sensor set; plan and side views."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
    labels = list(dict.fromkeys(r["plan"] for r in rows))
    x = np.arange(len(labels))
    cases = list(dict.fromkeys((r["sensors"], r["sigma_z0_m"]) for r in rows))
    w = 0.8 / len(cases)
    for k, (s, z0) in enumerate(cases):
        vals = [np.mean(next(r for r in rows if r["plan"] == p and r["sensors"] == s
                             and r["sigma_z0_m"] == z0)["final_error_mean_m"])
                for p in labels]  # fmt: skip
        axes[0].bar(x + w * k, vals, width=w, label=f"{s}, σz0 {z0:g} m")
    axes[0].set_xticks(x + 0.4 - w / 2, labels, rotation=30, ha="right", fontsize=7)
    axes[0].set_ylabel("team mean final error [m]")
    axes[0].legend()
    for label in (labels[1], labels[3]):
        traj = trajectories[label][0]
        for i in range(traj.n_vehicles):
            p = traj.positions(i)
            name = label.replace(" + vertical sine", ", A_z")
            axes[1].plot(p[:, 0], p[:, 1], lw=0.8, label=f"{name}, v{i + 1}")
            axes[2].plot(p[:, 0], p[:, 2], lw=0.8, label=f"{name}, v{i + 1}")
    axes[1].set(xlabel="x [m]", ylabel="y [m]", title="plan view")
    axes[2].set(xlabel="x [m]", ylabel="z [m]", title="side view")
    axes[2].legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _non_negative(text: str) -> float:
    value = float(text)
    if not (np.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"expected a finite number ≥ 0, got {text!r}")
    return value


def main(argv: list[str] | None = None) -> int:
    parser = OneLineParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=positive_int, default=1000)
    parser.add_argument("--seed", type=positive_int, default=1)
    parser.add_argument("--amp", type=_non_negative, default=40.0, help="vertical A_z [m]")
    parser.add_argument("--sigma-z0", type=_non_negative, default=30.0, help="start σz [m]")
    parser.add_argument("--refine-seeds", type=int, default=0,
                        help="rrt-cost + refine seeds per sensor set and start")  # fmt: skip
    parser.add_argument("--iterations", type=positive_int, default=300)
    parser.add_argument("--refine-iterations", type=positive_int, default=60)
    parser.add_argument("--out", type=Path, default=Path("air_study"))
    parser.add_argument("--docs", action="store_true", help="also write the docs results page")
    args = parser.parse_args(argv)
    if args.refine_seeds < 0:
        parser.error(f"--refine-seeds: expected an integer ≥ 0, got {args.refine_seeds}")
    base = load_scenario(SCENARIO)
    rows = measure(base, args.runs, args.seed, args.amp, args.sigma_z0)
    rows += refine_rows(base, args)
    args.out.mkdir(parents=True, exist_ok=True)
    trajectories = plans(base, args.amp)
    ranks = lie_ranks(base, trajectories["straight (level)"][0])
    (args.out / "air_study.json").write_text(json.dumps({"rows": rows, "lie": ranks}, indent=2))
    page = markdown(rows, args, ranks)
    (args.out / "air_study.md").write_text(page)
    figure(rows, trajectories, args.out / "air_study.png")
    if args.docs:
        (ROOT / "docs" / "results" / "air.md").write_text(page)
        figure(rows, trajectories, ROOT / "docs" / "figures" / "air_study.png")
    print(f"wrote {args.out / 'air_study.md'}, air_study.json, air_study.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(exit_code(main))
