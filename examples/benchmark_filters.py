"""Speed of every filter in the compiled Monte Carlo, as ratios to the EKF's, in one run.

The thesis preset's ``straight`` plan (1400 steps, a range row every step) with
``initial_cov = [1, 1, σθ₀², 1, 1, σθ₀²]``, ``--runs`` runs on the same noise
draws for every filter.  Each filter's kernel is compiled (or loaded from the
cache) first, outside the clock; then the filters are timed in turn,
``--repeats`` rounds (``ekf, ukf, inekf, ekf, ukf, …``, so that a change in the
machine's load falls on every filter alike), and each filter's best round is
kept.  The ratio is that best time over the EKF's.  The machine's load average
is printed with the numbers: on a shared machine only the ratios mean much.

Usage::

    python examples/benchmark_filters.py [--runs 1000] [--repeats 3]
        [--filters ekf ukf inekf] [--sigma-theta0 0.1] [--seed 1]
        [--out examples/output/benchmark_filters]

Writes ``OUT/benchmark_filters.json``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from planner.app.scripts import OneLineParser, positive_int


def _load() -> tuple[float, float, float]:
    """The 1, 5 and 15 minute load averages (zeros where the OS has none)."""
    try:
        return os.getloadavg()
    except OSError:
        return (0.0, 0.0, 0.0)


def measure(runs: int, repeats: int, names, sigma: float, seed: int) -> dict:
    """Best-of-``repeats`` wall time of each filter's Monte Carlo [s], interleaved."""
    from estimation import montecarlo
    from planner import load_scenario
    from planner.families import make_family
    from planner.problem.filtering import filter_config

    base = load_scenario("thesis")
    sc = dataclasses.replace(base, initial_cov=(1.0, 1.0, sigma**2, 1.0, 1.0, sigma**2))
    traj, _ = make_family("straight", sc)
    configs = {n: filter_config(dataclasses.replace(sc, filter_kind=n)) for n in names}
    m = configs[names[0]].measurement_dim
    draws = montecarlo.draw_noise(np.random.default_rng(seed), runs, traj.steps, m,
                                  traj.n_vehicles)  # fmt: skip
    P0 = sc.initial_covariance()

    def run(name, d):
        return montecarlo.simulate(traj.states, traj.controls, traj.moving(), traj.arrival_step,
                                   configs[name], d, P0=P0, keep=0)  # fmt: skip

    small = montecarlo.NoiseDraws(draws.odometry[:2], draws.measurement[:2], draws.initial[:2])
    for name in names:  # compile or load, outside the clock
        run(name, small)
    load_before = _load()
    times: dict[str, list[float]] = {n: [] for n in names}
    for _ in range(repeats):
        for name in names:
            t0 = time.perf_counter()
            run(name, draws)
            times[name].append(time.perf_counter() - t0)
    load_after = _load()
    best = {n: min(t) for n, t in times.items()}
    ref = best[names[0]]
    return {
        "runs": runs,
        "steps": traj.steps,
        "sigma_theta0": sigma,
        "repeats": repeats,
        "seconds": times,
        "best_s": best,
        "ratio_to_first": {n: best[n] / ref for n in names},
        "first": names[0],
        "load_average_before": list(load_before),
        "load_average_after": list(load_after),
        "cores": os.cpu_count(),
    }


def main(argv: list[str] | None = None) -> int:
    """Time the filters; bad input is one ``error:`` line and exit 2."""
    p = OneLineParser(description=__doc__.split("\n")[0])
    p.add_argument("--runs", type=positive_int, default=1000)
    p.add_argument("--repeats", type=positive_int, default=3)
    p.add_argument("--filters", nargs="+", default=["ekf", "ukf", "inekf", "inekf-iter"])
    p.add_argument("--sigma-theta0", type=float, default=0.1)
    p.add_argument("--seed", type=positive_int, default=1)
    p.add_argument("--out", type=Path, default=Path("examples/output/benchmark_filters"))
    args = p.parse_args(argv)
    from estimation import filters

    try:
        if not (np.isfinite(args.sigma_theta0) and args.sigma_theta0 >= 0):
            raise ValueError(f"--sigma-theta0: expected a finite value ≥ 0 [rad], got "
                             f"{args.sigma_theta0}")  # fmt: skip
        for name in args.filters:
            filters.get(name)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    out = measure(args.runs, args.repeats, list(dict.fromkeys(args.filters)), args.sigma_theta0,
                  args.seed)  # fmt: skip
    for n, t in out["best_s"].items():
        print(f"{n:<8} best {t:.3f} s  ({out['ratio_to_first'][n]:.2f}x {out['first']})  "
              f"rounds {', '.join(f'{v:.3f}' for v in out['seconds'][n])}")  # fmt: skip
    lb, la = out["load_average_before"], out["load_average_after"]
    print(f"{out['runs']} runs x {out['steps']} steps; load average {lb[0]:.2f} before, "
          f"{la[0]:.2f} after ({out['cores']} cores)")  # fmt: skip
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "benchmark_filters.json").write_text(json.dumps(out, indent=2))
    print(f"wrote {args.out / 'benchmark_filters.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
