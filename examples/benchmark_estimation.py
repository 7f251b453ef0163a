"""Speed of the batched Monte Carlo engine and the thesis Table 4.1 reproduction.

Measures, in one run of this script on this machine:

1. the full thesis Monte Carlo (1000 runs × 1400 steps, range update every step)
   with the numba engine, against a per-run filterpy ``ExtendedKalmanFilter``
   loop timed on a subset of runs and scaled to 1000 runs;
2. how the engine's cost grows with runs and with steps (three sizes each);
3. the four families on the ``thesis`` preset and ``straight`` on
   ``thesis-heading``, 1000 runs each: mean ± variance of each vehicle's final
   error beside thesis Table 4.1.

Usage::

    python examples/benchmark_estimation.py [--runs 1000] [--filterpy-runs 10] [--out DIR]

Writes ``DIR/benchmark_estimation.json`` and ``DIR/table_4_1.md``.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

import planner
from estimation import models, montecarlo
from planner.app.scripts import OneLineParser, exit_code, positive_int
from planner.evaluation.montecarlo import evaluate
from planner.families import make_family
from planner.problem.filtering import filter_config

#: Thesis Table 4.1 "Mean Error" column (mean ± variance) [m, m²], for comparison only.
THESIS_TABLE_4_1 = {
    ("thesis", "straight"): (15.38, 137.39),
    ("thesis", "sine-inphase"): (15.51, 143.61),
    ("thesis", "sine-outphase"): (14.8, 129.02),
    ("thesis", "sine-diff"): (2.974, 4.86),
    ("thesis-heading", "straight"): (14.9, 132.49),
}


def filterpy_loop(traj, config, draws, runs: int) -> np.ndarray:
    """Reference: one filterpy EKF per run on the same draws; returns final estimates (runs, 3N).

    The scenario measures every step (no ``max_range`` cut, no gating), as the thesis run does.
    """
    suite = config.sensors
    sig_u = np.sqrt(np.diag(config.control_cov))
    sig_z = np.sqrt(suite.variances())
    moving = traj.moving()
    n = traj.states.shape[1]
    z_true = suite.h(traj.states[1:])  # (K, m), the same for every run
    out = np.empty((runs, n))
    for r in range(runs):
        f = ExtendedKalmanFilter(dim_x=n, dim_z=suite.dim)
        f.x = traj.states[0].copy()
        f.P = np.zeros((n, n))
        f.R = config.meas_cov
        f.predict_x = lambda _u: None  # the state step is done explicitly below
        for k in range(traj.steps):
            scale = np.repeat(moving[k], 2)
            u = traj.controls[k] + sig_u * scale * draws.odometry[r, k]
            F, G = models.team_jacobians(f.x, u, config.dt)
            f.F = F
            f.Q = G @ config.step_control_cov(moving[k]) @ G.T
            f.x = models.team_step(f.x, u, config.dt)  # filterpy's predict_x is linear: step here
            f.predict()
            z = z_true[k] + sig_z * draws.measurement[r, k]
            f.update(z, suite.jacobian, suite.h, residual=suite.residual)
        out[r] = f.x
    return out


def time_engine(traj, config, draws, repeats: int = 3) -> tuple[float, float]:
    """Best-of-``repeats`` wall time and CPU time (all threads) of :func:`montecarlo.simulate` [s].

    On a shared machine the CPU time is the steadier figure: other work lengthens
    the wall time, much less the CPU a run needs.
    """
    best, best_cpu = np.inf, np.inf
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        montecarlo.simulate(
            traj.states, traj.controls, traj.moving(), traj.arrival_step, config, draws
        )
        best = min(best, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    return best, best_cpu


def truncated(traj, steps: int):
    """The first ``steps`` steps of a trajectory (every vehicle still moving)."""
    from planner.problem.trajectory import Trajectory

    return Trajectory(
        dt=traj.dt,
        states=traj.states[: steps + 1],
        controls=traj.controls[:steps],
        arrival_step=(steps,) * traj.n_vehicles,
        planner=traj.planner,
    )


def main(argv: list[str] | None = None) -> int:
    p = OneLineParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=positive_int, default=1000)
    p.add_argument("--filterpy-runs", type=positive_int, default=10)
    p.add_argument("--seed", type=positive_int, default=1)
    p.add_argument("--out", type=Path, default=Path("examples/output"))
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    report: dict = {}

    scenario = planner.load_scenario("thesis")
    traj, _ = make_family("sine-diff", scenario)
    config = filter_config(scenario)
    rng = np.random.default_rng(args.seed)
    t0 = time.perf_counter()
    draws = montecarlo.draw_noise(
        rng, args.runs, traj.steps, config.measurement_dim, traj.n_vehicles
    )
    t_draw = time.perf_counter() - t0
    montecarlo.warm_up()  # numba compiles (or loads its cache) once
    t_engine, cpu_engine = time_engine(traj, config, draws)

    n_fp = args.filterpy_runs
    t0, c0 = time.perf_counter(), time.process_time()
    ref = filterpy_loop(traj, config, draws, n_fp)
    t_fp = (time.perf_counter() - t0) / n_fp * args.runs
    cpu_fp = (time.process_time() - c0) / n_fp * args.runs
    res = montecarlo.simulate(
        traj.states, traj.controls, traj.moving(), traj.arrival_step, config, draws
    )
    agree = float(np.abs(ref - res.est_final[:n_fp]).max())
    report["full_thesis_mc"] = {
        "runs": args.runs,
        "steps": traj.steps,
        "engine_s": t_engine,
        "engine_cpu_s": cpu_engine,
        "noise_draw_s": t_draw,
        "filterpy_scaled_s": t_fp,
        "filterpy_scaled_cpu_s": cpu_fp,
        "filterpy_runs_timed": n_fp,
        "speedup": t_fp / t_engine,
        "cpu_ratio": cpu_fp / cpu_engine,
        "load_average": list(os.getloadavg()),
        "max_abs_difference_vs_filterpy": agree,
    }
    print(
        f"full thesis MC {args.runs} runs x {traj.steps} steps: engine {t_engine:.3f} s "
        f"({cpu_engine:.3f} s of CPU; + {t_draw:.3f} s drawing noise); filterpy loop {t_fp:.1f} s"
        f" ({cpu_fp:.1f} s of CPU; scaled from {n_fp} runs) -> {t_fp / t_engine:.0f}x wall, "
        f"{cpu_fp / cpu_engine:.0f}x CPU; max |difference| {agree:.2e}; load average "
        + " ".join(f"{v:.1f}" for v in os.getloadavg())
    )

    scaling = {"runs": [], "steps": []}
    for n in (args.runs // 4, args.runs // 2, args.runs):
        d = montecarlo.NoiseDraws(draws.odometry[:n], draws.measurement[:n], draws.initial[:n])
        scaling["runs"].append(
            {"runs": n, "steps": traj.steps, "s": time_engine(traj, config, d)[0]}
        )
    for k in (traj.steps // 4, traj.steps // 2, traj.steps):
        tk = truncated(traj, k)
        d = montecarlo.NoiseDraws(draws.odometry[:, :k], draws.measurement[:, :k], draws.initial)
        scaling["steps"].append({"runs": args.runs, "steps": k, "s": time_engine(tk, config, d)[0]})
    report["scaling"] = scaling
    for axis in ("runs", "steps"):
        rows = ", ".join(f"{r[axis]}: {r['s'] * 1e3:.0f} ms" for r in scaling[axis])
        print(f"cost vs {axis}: {rows}")

    table = []
    errors = {}
    for (preset, family), (t_mean, t_var) in THESIS_TABLE_4_1.items():
        sc = planner.load_scenario(preset)
        tr, info = make_family(family, sc)
        ev = evaluate(tr, sc, runs=args.runs, seed=args.seed)
        m = ev.metrics
        errors[f"{family}\n({preset})"] = (
            ev.result.final_error(),
            ev.result.dead_reckoning_error(),
        )
        fe, dr = m["final_error"], m["dead_reckoning_final_error"]
        row = {
            "scenario": preset,
            "family": family,
            "amplitudes": info.get("amplitudes"),
            "arrival_time_s": m["arrival_time_s"],
            "mean": [fe[0]["mean"], fe[1]["mean"]],
            "var": [fe[0]["var"], fe[1]["var"]],
            "dead_reckoning_mean": [dr[0]["mean"], dr[1]["mean"]],
            "predicted_final_rmse": m["predicted_final_rmse"],
            "formation_error": m["formation_error"],
            "anees_full": m["anees"]["full"],
            "anees_bounds95": m["anees"]["bounds95"]["full"],
            "thesis": [t_mean, t_var],
        }
        table.append(row)
    report["table_4_1"] = table
    lines = [
        "| scenario | family | vehicle 1 mean ± var [m] | vehicle 2 mean ± var [m] | "
        "dead reckoning v1/v2 [m] | common-mode RMS EKF/DR [m] | relative RMS EKF/DR [m] | "
        "ANEES (95% bounds) | thesis Table 4.1 |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in table:
        lo, hi = r["anees_bounds95"]
        fm = r["formation_error"]
        lines.append(
            f"| {r['scenario']} | {r['family']} | {r['mean'][0]:.2f} ± {r['var'][0]:.1f} | "
            f"{r['mean'][1]:.2f} ± {r['var'][1]:.1f} | "
            f"{r['dead_reckoning_mean'][0]:.1f} / {r['dead_reckoning_mean'][1]:.1f} | "
            f"{fm['common_rmse'][0]:.1f} / {fm['common_rmse'][1]:.1f} | "
            f"{fm['relative_rmse'][0]:.1f} / {fm['relative_rmse'][1]:.1f} | "
            f"{r['anees_full']:.2f} ({lo:.2f}–{hi:.2f}) | {r['thesis'][0]} ± {r['thesis'][1]} |"
        )
    md = "\n".join(lines)
    print(md)
    (args.out / "table_4_1.md").write_text(md + "\n")
    (args.out / "benchmark_estimation.json").write_text(json.dumps(report, indent=2))
    boxplot(errors, args.out / "families_boxplot.png")
    print(f"wrote benchmark_estimation.json, table_4_1.md and families_boxplot.png to {args.out}")
    return 0


def boxplot(errors: dict, path: Path) -> None:
    """Thesis Fig. 4.16: final error per family (EKF and dead reckoning), both vehicles pooled."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10, 4.5))
    labels = list(errors)
    pos = np.arange(len(labels))
    ekf_data = [errors[k][0].ravel() for k in labels]
    dr_data = [errors[k][1].ravel() for k in labels]
    b1 = ax.boxplot(ekf_data, positions=pos - 0.18, widths=0.3, showmeans=True, patch_artist=True)
    b2 = ax.boxplot(dr_data, positions=pos + 0.18, widths=0.3, showmeans=True, patch_artist=True)
    for patch in b1["boxes"]:
        patch.set_facecolor("tab:blue")
    for patch in b2["boxes"]:
        patch.set_facecolor("0.8")
    ax.set_xticks(pos, labels)
    ax.set_ylabel("final position error [m]")
    ax.legend([b1["boxes"][0], b2["boxes"][0]], ["cooperative EKF", "dead reckoning"])
    ax.set_title("final position error, both vehicles, mean marked")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(exit_code(main))
