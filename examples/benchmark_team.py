"""Monte Carlo cost against team size N: 1000 runs × 1400 steps, all links, one beacon.

The team flies a straight parallel formation (vehicle i at y = i · SPACING, all
heading +x at SPEED), every pair measures range, and one beacon beside the
route is heard by each vehicle only while within BEACON_RANGE of it (part of
the time, less for the vehicles further away).  For each N the numba kernel
(:func:`estimation.montecarlo.simulate`) is timed (best of ``--repeat``, after
one compile/warm-up call) and printed next to an operation-count model.

Operation count per run and step, n = 3N states and t rows taken:

* predict ``F P Fᵀ + G Σu Gᵀ``: two row and two column axpys of length n per
  vehicle, ``4 n N = (4/3) n²``;
* update (the kernel's sparse form, H has five nonzeros a row, t rows taken):
  ``B = P Hᵀ`` 5nt, ``S = H B + R`` 5t², Cholesky t³/6, ``K = B S⁻¹`` n t²,
  ``D = K S − B`` n t², Joseph ``P − K Bᵀ + D Kᵀ`` on the upper triangle n² t,
  the PSD check 50t;

so ``ops ≈ n² t + 2 n t² + t³/6 + 5 n t + 5 t² + 50 t + (4/3) n²`` per run-step,
i.e. ~ (3N)² t while t ≲ n.  With all links ``t ≈ N²/2`` (plus the beacon rows
heard): the Joseph term ``n² t ≈ 4.5 N⁴`` dominates for small teams, the gain
solve and ``D`` (``2 n t² ≈ 1.5 N⁵``) from N ≈ 3 on, and the Cholesky
``t³/6 ≈ N⁶/48`` stays below both up to N = 8.  The model's two constants (a
fixed cost per run-step: odometry, trigonometry, recording the errors; and
seconds per counted operation) are fitted to the measured CPU times by least
squares on the relative error; where cpu and model differ, caches do.

Usage::

    python examples/benchmark_team.py [--runs 1000] [--steps 1400] [--sizes 2 3 4 6 8]
"""

from __future__ import annotations

import itertools
import time

import numpy as np

from estimation import layout, montecarlo
from estimation.rollout import FilterConfig
from estimation.sensors import BeaconRange, Range, SensorSuite
from planner.app.scripts import OneLineParser, exit_code, positive_int

DT = 0.1  # [s]
SPEED = 30.0  # [m/s]
SPACING = 200.0  # [m] between neighbours in the formation
SIGMA_V, SIGMA_W = 0.5, 0.003  # odometry noise [m/s], [rad/s]
SIGMA_RANGE = 1.0  # [m], inter-vehicle and beacon
BEACON_RANGE = 1000.0  # [m]


def formation(n: int, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """States (K+1, 3N) and controls (K, 2N) of n vehicles flying straight side by side."""
    s = SPEED * DT * np.arange(steps + 1)
    xy = np.stack([np.column_stack([s, np.full_like(s, i * SPACING)]) for i in range(n)], axis=1)
    U = np.tile([SPEED, 0.0], (steps, n))
    return layout.states_from_poses(xy), U


def team_config(n: int, steps: int) -> FilterConfig:
    """Every pair's range and one beacon beside the middle of the route, below vehicle 0."""
    beacon = (SPEED * DT * steps / 2, -0.5 * BEACON_RANGE)
    suite = SensorSuite(
        (
            Range(SIGMA_RANGE, tuple(itertools.combinations(range(n), 2))),
            BeaconRange(SIGMA_RANGE, beacon, tuple(range(n)), max_range=BEACON_RANGE),
        )
    )
    return FilterConfig(dt=DT, control_cov=np.diag([SIGMA_V**2, SIGMA_W**2] * n), sensors=suite)


def operations(n_vehicles: int, t: np.ndarray) -> np.ndarray:
    """Floating-point multiply-adds of one run-step with ``t`` rows taken (module docstring)."""
    n = 3 * n_vehicles
    update = n * n * t + 2 * n * t * t + t**3 / 6 + 5 * n * t + 5 * t * t + 50 * t
    return np.where(t > 0, update, 0.0) + 4 / 3 * n * n


def measure(n: int, runs: int, steps: int, repeat: int, seed: int) -> dict:
    X, U = formation(n, steps)
    cfg = team_config(n, steps)
    moving = np.ones((steps, n), dtype=bool)
    arrival = (steps,) * n
    P0 = np.diag([1.0, 1.0, 1e-4] * n)
    draws = montecarlo.draw_noise(np.random.default_rng(seed), runs, steps, cfg.measurement_dim, n)
    montecarlo.simulate(X[:3], U[:2], moving[:2], (2,) * n, cfg, _cut(draws, 2))  # warm up
    times, cpu = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        res = montecarlo.simulate(X, U, moving, arrival, cfg, draws, P0=P0, keep=0)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    measured = cfg.sensors.in_range(X[1:])  # (K, m): rows taken (no gating here)
    m_taken = measured.sum(axis=1)
    beacon_rows = measured[:, -n:]
    return {
        "N": n,
        "rows": cfg.measurement_dim,
        "mean_rows_taken": float(m_taken.mean()),
        "beacon_heard_fraction": float(beacon_rows.any(axis=1).mean()),
        "ops_per_run": float(operations(n, m_taken).sum()),
        "seconds": min(times),
        "cpu_seconds": min(cpu),
        "final_error": float(res.final_error().mean()),
        "dead_reckoning": float(res.dead_reckoning_error().mean()),
    }


def _cut(draws: montecarlo.NoiseDraws, steps: int) -> montecarlo.NoiseDraws:
    return montecarlo.NoiseDraws(
        draws.odometry[:1, :steps], draws.measurement[:1, :steps], draws.initial[:1]
    )


def main(argv: list[str] | None = None) -> int:
    p = OneLineParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=positive_int, default=1000)
    p.add_argument("--steps", type=positive_int, default=1400)
    p.add_argument("--sizes", type=positive_int, nargs="+", default=[2, 3, 4, 6, 8])
    p.add_argument("--repeat", type=positive_int, default=3)
    p.add_argument("--seed", type=positive_int, default=1)
    args = p.parse_args(argv)
    rows = [measure(n, args.runs, args.steps, args.repeat, args.seed) for n in args.sizes]
    ops = np.array([r["ops_per_run"] * args.runs for r in rows])
    t = np.array([r["cpu_seconds"] for r in rows])  # CPU time: robust to other load
    # cpu ≈ c0 · runs · steps + c1 · ops: a fixed cost per run-step (odometry,
    # trigonometry, recording the errors) plus the counted operations, fitted by
    # least squares on the relative error (every N weighs the same)
    A = np.column_stack([np.full(len(ops), float(args.runs * args.steps)), ops])
    (c0, c1), *_ = np.linalg.lstsq(A / t[:, None], np.ones_like(t), rcond=None)
    model = A @ (c0, c1)
    print(
        f"Monte Carlo, {args.runs} runs × {args.steps} steps, all links + one beacon "
        f"(numba threads: {montecarlo.kernel.numba.get_num_threads()}):"
    )
    print(
        f"  {'N':>2} {'m':>3} {'m taken':>8} {'beacon':>7} {'ops [1e9]':>10} "
        f"{'time [s]':>9} {'cpu [s]':>8} {'model cpu':>10} {'final err':>10} {'dead reck.':>11}"
    )
    for r, o, m in zip(rows, ops, model, strict=True):
        print(
            f"  {r['N']:>2} {r['rows']:>3} {r['mean_rows_taken']:>8.2f} "
            f"{r['beacon_heard_fraction']:>7.0%} {o / 1e9:>10.2f} {r['seconds']:>9.3f} "
            f"{r['cpu_seconds']:>8.3f} "
            f"{m:>10.3f} {r['final_error']:>10.2f} {r['dead_reckoning']:>11.2f}"
        )
    print(
        f"  model cpu = {c0 * 1e9:.0f} ns per run-step + {c1 * 1e9:.3f} s per 1e9 operations "
        "(least squares on the relative error over N)"
    )
    print(
        "  time: wall clock, best of the repeats; cpu: CPU time of all threads (wall × threads\n"
        "  when the machine is otherwise idle; a larger ratio means other load shared the cores)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(exit_code(main))
