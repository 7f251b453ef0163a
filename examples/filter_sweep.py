"""The initial-heading sweep: every filter's consistency and error against the posterior bound.

For each initial heading σθ₀ in ``--sigmas`` the thesis preset gets
``initial_cov = [1, 1, σθ₀², 1, 1, σθ₀²]`` (position σ 1 m), the ``straight``
plan is flown ``--runs`` times by every filter in ``--filters`` on the same
noise draws (seed ``--seed``), and the table lists, per filter, the
full-state ANEES at the last step (in the filter's own error coordinates,
6 dof, with its 95 % bounds) and the team's mean and RMS final error [m];
beside them the posterior Cramér–Rao bound of the final position
(:mod:`estimation.bound`, ``√(tr B_pp)`` averaged over the vehicles [m]) at the
truth and with its expectations over ``--bound-samples`` sampled truths, and,
when gtsam is installed, the batch smoother's mean final error on the first
``--smoother-runs`` runs with the ``ekf``'s on the same runs
(``planner.evaluation.smoothing.smooth_runs``; 0 skips it).

Usage::

    python examples/filter_sweep.py [--runs 500] [--sigmas 0 0.01 0.03 0.1 0.3]
        [--filters ekf ukf inekf inekf-iter] [--seed 1] [--smoother-runs 50]
        [--bound-samples 50] [--out examples/output/filter_sweep]
        [--docs docs/results/filters.md]

Writes ``OUT/filter_sweep.json`` and the results page ``--docs`` (the page is
written by this command: re-running it re-measures the page).
"""

from __future__ import annotations

import dataclasses
import datetime
import importlib
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from planner.app.scripts import OneLineParser, positive_int

SIGMAS = (0.0, 0.01, 0.03, 0.1, 0.3)


def _smoother():
    """``planner.evaluation.smoothing.smooth_runs`` if gtsam is installed, else None."""
    try:
        importlib.import_module("gtsam")
        mod = importlib.import_module("planner.evaluation.smoothing")
    except ImportError:
        return None
    return getattr(mod, "smooth_runs", None)


def on_sampled_truths(traj, scenario, names, truths, seed: int) -> dict[str, float]:
    """Each filter's RMS final error [m] in the experiment the sampled bound bounds.

    One run per sampled truth ``truths = (states (M, K+1, n), controls (M, K, q))``
    (:func:`estimation.bound.sample_truths`): the truth flies its controls from
    its own start, the filter starts at the nominal ``X[0]`` with ``P0`` and is
    given the nominal controls as odometry, the measurements are the truth's.
    RMS over the truths, per vehicle, averaged over the vehicles.
    """
    from estimation import montecarlo
    from estimation.montecarlo.engine import _square_root
    from planner.problem.filtering import filter_config

    X, U, mov = traj.states, traj.controls, traj.moving()
    P0 = scenario.initial_covariance()
    configs = {n: filter_config(dataclasses.replace(scenario, filter_kind=n)) for n in names}
    config = configs[names[0]]
    S = _square_root(P0, X.shape[1])  # the engine's x̂0 = truth0 + S n
    per = [m.control_dim() for m in config.team.models]
    scale = np.repeat(mov.astype(float), per, axis=-1) * np.sqrt(np.diag(config.control_cov))
    rng = np.random.default_rng(seed)
    states, flown = truths
    sq = {n: [] for n in names}
    for r in range(len(states)):
        n0 = np.linalg.lstsq(S, X[0] - states[r, 0], rcond=None)[0]
        nu = np.divide(U - flown[r], scale, out=np.zeros_like(U), where=scale > 0)
        nz = rng.standard_normal((1, traj.steps, config.measurement_dim))
        draws = montecarlo.NoiseDraws(nu[None], nz, n0[None])
        for n in names:
            res = montecarlo.simulate(states[r], flown[r], mov, traj.arrival_step, configs[n],
                                      draws, P0=P0, keep=0)  # fmt: skip
            sq[n].append(res.final_error()[0] ** 2)
    return {n: float(np.mean(np.sqrt(np.mean(sq[n], axis=0)))) for n in names}


def measure(runs: int, sigmas, names, seed: int, smoother_runs: int, samples: int) -> list[dict]:
    """One row per (σθ₀, filter): ANEES with dof and bounds, final error, bounds, smoother."""
    from estimation.bound import final_position_bound, sample_truths, sampled_posterior_crb
    from planner import load_scenario
    from planner.evaluation.montecarlo import evaluate
    from planner.families import make_family
    from planner.problem.filtering import filter_config

    base = load_scenario("thesis")
    smoother = _smoother() if smoother_runs > 0 else None
    rows = []
    for s in sigmas:
        sc = dataclasses.replace(base, initial_cov=(1.0, 1.0, s * s, 1.0, 1.0, s * s))
        traj, _ = make_family("straight", sc)
        config = filter_config(sc)
        truths = sample_truths(traj.states, traj.controls, sc.initial_covariance(), config,
                               traj.moving(), samples, np.random.default_rng(seed))  # fmt: skip
        B = sampled_posterior_crb(traj.states, traj.controls, sc.initial_covariance(), config,
                                  traj.moving(), truths=truths)  # fmt: skip
        sampled = float(np.mean(final_position_bound(B, traj.arrival_step, config.team)))
        on_truths = on_sampled_truths(traj, sc, names, truths, seed)
        smooth = smooth_filter = None
        if smoother is not None:
            t0 = time.perf_counter()
            out = smoother(traj, sc, runs=runs, seed=seed, smoother_runs=smoother_runs)
            smooth, smooth_filter = out["mean_final_error"], out["filter_mean_final_error"]
            took = time.perf_counter() - t0
            print(f"σθ0 {s:<5g} smoother {smooth:.2f} m (ekf {smooth_filter:.2f} m on the same "
                  f"{out['runs']} runs, {took:.0f} s)", file=sys.stderr)  # fmt: skip
        for name in names:
            t0 = time.perf_counter()
            ev = evaluate(traj, dataclasses.replace(sc, filter_kind=name), runs=runs, seed=seed,
                          bound=True)  # fmt: skip
            block = ev.metrics["filters"][name]
            anees = block["anees"]
            rows.append({
                "sigma_theta0": s,
                "filter": name,
                "coordinates": block["coordinates"],
                "anees": anees["full"],
                "anees_dof": anees["dof"]["full"],
                "anees_bounds95": anees["bounds95"]["full"],
                "final_error_mean": float(np.mean(block["final_error_mean"])),
                "bound_final_rmse": float(np.mean(block["bound_final_rmse"])),
                "sampled_bound_final_rmse": sampled,
                "final_error_rmse_sampled_truths": on_truths[name],
                "bound_samples": samples,
                "final_error_rmse": float(np.mean(block["final_error_rmse"])),
                "smoother_final_error_mean": smooth,
                "smoother_runs": smoother_runs if smooth is not None else 0,
                "ekf_final_error_mean_smoother_runs": smooth_filter,
                "seconds": time.perf_counter() - t0,
            })  # fmt: skip
            print(f"σθ0 {s:<5g} {name:<6} ANEES {anees['full']:.3g}  "
                  f"error {rows[-1]['final_error_mean']:.2f} m", file=sys.stderr)  # fmt: skip
    return rows


def page(rows: list[dict], command: str, runs: int) -> str:
    """The results page: the table, how it was measured, what it says."""
    names = list(dict.fromkeys(r["filter"] for r in rows))
    coords = {r["filter"]: r["coordinates"] for r in rows}
    lo, hi = rows[0]["anees_bounds95"] if rows[0]["anees_bounds95"] else (None, None)
    smooth = any(r["smoother_final_error_mean"] is not None for r in rows)
    samples = rows[0]["bound_samples"]
    head = (
        ["σθ₀ [rad]"]
        + [f"`{n}` ANEES" for n in names]
        + [f"`{n}` error mean (RMS) [m]" for n in names]
    )
    head += ["PCRB at the truth [m]", f"PCRB, {samples} truths sampled [m]"]
    if smooth:
        head += ["smoother error (`ekf` on the same runs) [m]"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for s in dict.fromkeys(r["sigma_theta0"] for r in rows):
        at = {r["filter"]: r for r in rows if r["sigma_theta0"] == s}
        cells = [f"{s:g}"]
        for n in names:
            a = at[n]["anees"]
            b = at[n]["anees_bounds95"]
            inside = b is not None and b[0] <= a <= b[1]
            cells.append(f"**{a:.3g}**" if inside else f"{a:.3g}")
        cells += [
            f"{at[n]['final_error_mean']:.1f} ({at[n]['final_error_rmse']:.1f})" for n in names
        ]
        first = at[names[0]]
        cells += [f"{first['bound_final_rmse']:.2f}", f"{first['sampled_bound_final_rmse']:.2f}"]
        if smooth:
            v = first["smoother_final_error_mean"]
            f = first["ekf_final_error_mean_smoother_runs"]
            cells.append("–" if v is None else f"{v:.1f} ({f:.1f})")
        lines.append("| " + " | ".join(cells) + " |")
    truth_head = ["σθ₀ [rad]"] + [f"`{n}` RMS [m]" for n in names]
    truth_head += [f"PCRB, {samples} truths sampled [m]"]
    truth_lines = ["| " + " | ".join(truth_head) + " |", "|" + "---|" * len(truth_head)]
    for s in dict.fromkeys(r["sigma_theta0"] for r in rows):
        at = {r["filter"]: r for r in rows if r["sigma_theta0"] == s}
        cells = [f"{s:g}"] + [f"{at[n]['final_error_rmse_sampled_truths']:.1f}" for n in names]
        cells.append(f"{at[names[0]]['sampled_bound_final_rmse']:.2f}")
        truth_lines.append("| " + " | ".join(cells) + " |")
    bounds = f"{lo:.2f}–{hi:.2f}" if lo is not None else "–"
    stamp = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    smoother_runs = max(r["smoother_runs"] for r in rows)
    smoother_line = (
        f"- **smoother**: the GTSAM batch smoother's mean final error on the first "
        f"{smoother_runs} runs (`estimation.smoother.smooth_montecarlo`), and in brackets "
        "the `ekf`'s on those same runs."
        if smooth
        else "- The batch smoother (`estimation.smoother`, gtsam) was not run."
    )
    below = sorted(
        {r["sigma_theta0"] for r in rows if r["final_error_rmse"] < r["bound_final_rmse"]}
    )
    caveat = (
        ""
        if not below
        else "\n\nAt σθ₀ = " + ", ".join(f"{s:g}" for s in below) + " rad a filter's RMS "
        "final error is *below* the PCRB at the truth: that one is linearised at the one "
        "true trajectory, and so taken it bounds only estimators unbiased to first order, "
        "which these filters are not once the heading error bends the position error."
    )
    coord_lines = "\n".join(f"- `{n}`: {coords[n]}" for n in names)
    return f"""# Filters against the initial heading error

Written by `{command}` on {stamp} ({platform.machine()}, {os.cpu_count()} cores,
shared with other work, load average {load:.1f} at the end). The thesis preset (two
vehicles 300 m apart flying 4 km, range only, `straight` plan) with
`initial_cov = [1, 1, σθ₀², 1, 1, σθ₀²]`; {runs} Monte Carlo runs per cell, the
same noise draws for every filter.

{chr(10).join(lines)}

- **ANEES**: the full state's NEES at the last step, averaged over the runs,
  each filter's in its own error coordinates, 6 degrees of freedom (the rank
  of the covariance); its 95 % bounds for {runs} runs are {bounds}; **bold**
  is inside them.
- **error**: the team's final position error, its mean and its RMS over the
  runs (each averaged over the two vehicles).
- **PCRB at the truth**: the posterior Cramér–Rao bound of the final position
  linearised along the one true trajectory (`estimation.bound.posterior_crb`),
  `√(tr B_pp)` averaged over the vehicles; compare it with the RMS.
- **PCRB, truths sampled**: the same bound with its expectations taken over
  {samples} true trajectories drawn from the initial distribution and the
  odometry noise (`estimation.bound.sampled_posterior_crb`, a Van Trees bound
  in the noise parameters). It bounds the experiment in which the truth is
  random; this Monte Carlo flies the nominal truth every run and draws the
  initial estimate instead, so the two agree only as far as the problem is
  invariant under moving the truth. See
  [Filters](../filters.md#the-posterior-cramerrao-bound-estimationboundpy).
{smoother_line}{caveat}

Flown on the {samples} sampled truths themselves, one run each (the truth starts
from its own draw and flies its own controls; the filter starts at the
nominal start with `P0` and is given the nominal controls as odometry): the
experiment the sampled bound is a bound for.

{chr(10).join(truth_lines)}

Error coordinates:

{coord_lines}

The raw numbers, with each cell's ANEES bounds and RMS errors, are in
`filter_sweep.json` beside the command's output.
"""


def main(argv: list[str] | None = None) -> int:
    """Run the sweep; bad input is one ``error:`` line and exit 2."""
    p = OneLineParser(description=__doc__.split("\n")[0])
    p.add_argument("--runs", type=int, default=500)
    p.add_argument("--sigmas", type=float, nargs="+", default=list(SIGMAS))
    p.add_argument("--filters", nargs="+", default=["ekf", "ukf", "inekf", "inekf-iter"])
    p.add_argument("--seed", type=positive_int, default=1)
    p.add_argument("--smoother-runs", type=int, default=50)
    p.add_argument("--bound-samples", type=positive_int, default=50)
    p.add_argument("--out", type=Path, default=Path("examples/output/filter_sweep"))
    p.add_argument("--docs", type=Path, default=Path("docs/results/filters.md"))
    args = p.parse_args(argv)
    from estimation import filters

    try:
        if args.runs < 2:
            raise ValueError(f"--runs: expected at least 2, got {args.runs}")
        if args.smoother_runs < 0:
            raise ValueError(f"--smoother-runs: expected ≥ 0, got {args.smoother_runs}")
        if not all(np.isfinite(s) and s >= 0 for s in args.sigmas):
            raise ValueError(f"--sigmas: expected finite values ≥ 0 [rad], got {args.sigmas}")
        for name in args.filters:
            filters.get(name)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    rows = measure(args.runs, args.sigmas, args.filters, args.seed, args.smoother_runs,
                   args.bound_samples)  # fmt: skip
    command = "python examples/filter_sweep.py" + (
        ""
        if argv is None and len(sys.argv) == 1
        else " " + " ".join(sys.argv[1:] if argv is None else argv)
    )
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "filter_sweep.json").write_text(json.dumps(rows, indent=2, allow_nan=False))
    args.docs.parent.mkdir(parents=True, exist_ok=True)
    args.docs.write_text(page(rows, command, args.runs))
    print(f"wrote {args.out / 'filter_sweep.json'}, {args.docs}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
