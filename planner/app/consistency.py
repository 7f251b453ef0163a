"""Filter consistency over time: ANEES of the full state at several instants.

``R · ANEES ~ χ²(3N · R)`` over R runs of N vehicles for a consistent filter;
values above the upper bound mean the EKF is overconfident.  Uses the full
history of ``--runs`` runs (memory grows as runs × steps × (3N)² doubles, so keep
runs in the hundreds).

Usage::

    coopnav consistency [--runs 200] [--seed 5]
"""

from __future__ import annotations

import dataclasses

import numpy as np

from estimation import layout, models, montecarlo
from planner.families import make_family
from planner.problem.derived import derive
from planner.problem.scenario import load_scenario


def anees_over_time(traj, scenario, runs: int, seed: int, steps: list[int]) -> list[float]:
    """ANEES of the full state at each of ``steps`` over ``runs`` runs."""
    config = derive(scenario).config
    draws = montecarlo.draw_noise(
        np.random.default_rng(seed), runs, traj.steps, config.measurement_dim, traj.n_vehicles
    )
    res = montecarlo.simulate(
        traj.states, traj.controls, traj.moving(), traj.arrival_step, config, draws, keep=runs
    )
    out = []
    for k in steps:
        e = res.est_history[:, k] - traj.states[k]
        heading = layout.heading_idx(traj.n_vehicles)
        e[:, heading] = models.wrap_angle(e[:, heading])
        sol = np.linalg.solve(res.cov_history[:, k], e[..., None])[..., 0]
        out.append(float(np.einsum("ni,ni->n", e, sol).mean()))
    return out


def main(argv: list[str] | None = None, prog: str = "consistency.py") -> int:
    """Print the ANEES table (``coopnav consistency``); returns the exit code."""
    from planner.app.cli import OneLineParser, positive_int

    p = OneLineParser(prog=prog, description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=positive_int, default=200, help="Monte Carlo runs")
    p.add_argument("--seed", type=positive_int, default=5, help="noise seed")
    args = p.parse_args(argv)
    base = load_scenario("thesis")
    lo, hi = montecarlo.anees_bounds(args.runs, layout.state_dim(len(base.vehicles)))
    print(f"ANEES of the full state, {args.runs} runs; 95% bounds [{lo:.2f}, {hi:.2f}]")
    for meas in (("range",), ("range", "bearing")):
        sc = dataclasses.replace(base, sensors=dataclasses.replace(base.sensors, measurements=meas))
        for family in ("straight", "sine-inphase", "sine-outphase", "sine-diff"):
            traj, _ = make_family(family, sc)
            steps = [10, 350, 700, 1050, traj.steps]
            values = anees_over_time(traj, sc, args.runs, args.seed, steps)
            cells = "  ".join(
                f"t={k * sc.dt:5.0f} s: {v:5.2f}" for k, v in zip(steps, values, strict=True)
            )
            print(f"{'+'.join(meas):<14}{family:<15}{cells}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
