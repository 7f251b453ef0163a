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
(``planner.evaluation.smoothing.smooth_runs``; 0 skips it) against every
filter's on those runs, LM started from each of ``--smoother-starts``
(default every filter of ``--filters`` and ``dead-reckoning``) with at most
``--smoother-iterations`` iterations each, the lowest cost kept, and beside
it the posterior mean of the final poses on the same runs
(:mod:`estimation.posterior_mean`, the estimate of least mean-square error).  With
``--thesis-runs R`` (0 skips it) the page also gets every filter's ANEES and
final error at the thesis preset as it stands (poses known at the start) on
each plan of ``--thesis-plans``, R runs each.

The sampled-truth experiment (:func:`sampled`: ``--bound-samples`` truths
drawn from the prior and the odometry noise, one run each, the experiment the
sampled bound bounds) lists every filter's RMS final error and, on the first
``--sampled-smoother-runs`` truths (0 skips it), the MAP smoother's and the
posterior mean's (one basin, and mixed over the modes LM reaches,
:func:`estimation.posterior_mean.mixture`) with their margins over the best
filter.  ``--sampled-only`` measures that experiment alone and rewrites only
its section of ``--docs`` (the page must have it: a full run writes it).

Usage::

    python examples/filter_sweep.py [--runs 500] [--sigmas 0 0.01 0.03 0.1 0.3]
        [--filters ekf ukf inekf inekf-iter] [--seed 1] [--smoother-runs 50]
        [--smoother-starts ekf ukf inekf inekf-iter dead-reckoning]
        [--smoother-iterations 100] [--bound-samples 50]
        [--thesis-runs 0] [--thesis-plans straight sine-diff]
        [--sampled-smoother-runs 50] [--sampled-only]
        [--out examples/output/filter_sweep]
        [--docs docs/results/filters.md]

Writes ``OUT/filter_sweep.json``, ``OUT/sampled_truths.json`` and the results
page ``--docs`` (the page is written by this command: re-running it
re-measures the page; each section says which command wrote it).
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


def _smoother_module():
    """``estimation.smoother`` if gtsam is installed, else None."""
    try:
        importlib.import_module("gtsam")
    except ImportError:
        return None
    return importlib.import_module("estimation.smoother")


def truth_draws(traj, config, P0, truths, seed: int) -> list:
    """One run's noise draws per sampled truth: the experiment the sampled bound bounds.

    ``truths = (states (M, K+1, n), controls (M, K, q))``
    (:func:`estimation.bound.sample_truths`).  Run r's draws make the engine's
    (and the smoother's) arithmetic ``x̂0 = truth0 + P0^½ n``, ``ũ = u + σu n``
    on truth r give the filter the nominal start ``X[0]`` and the nominal
    controls as odometry: ``n0 = P0^½⁺ (X[0] − truth_r[0])`` and
    ``ν = (U − flown_r) / σu`` (0 where a vehicle holds); the measurement
    noise is drawn from ``seed`` (the truths, not the filter, carry the
    odometry noise).  Returns a list of M one-run ``NoiseDraws``.
    """
    from estimation import montecarlo
    from estimation.montecarlo.engine import _square_root

    X, U, mov = traj.states, traj.controls, traj.moving()
    S = _square_root(P0, X.shape[1])  # the engine's x̂0 = truth0 + S n
    per = [m.control_dim() for m in config.team.models]
    scale = np.repeat(mov.astype(float), per, axis=-1) * np.sqrt(np.diag(config.control_cov))
    rng = np.random.default_rng(seed)
    states, flown = truths
    out = []
    for r in range(len(states)):
        n0 = np.linalg.lstsq(S, X[0] - states[r, 0], rcond=None)[0]
        nu = np.divide(U - flown[r], scale, out=np.zeros_like(U), where=scale > 0)
        nz = rng.standard_normal((1, traj.steps, config.measurement_dim))
        out.append(montecarlo.NoiseDraws(nu[None], nz, n0[None]))
    return out


def _rms(errors) -> float:
    """RMS over the runs of final errors (R, N), per vehicle, averaged over the vehicles [m]."""
    return float(np.mean(np.sqrt(np.mean(np.square(errors), axis=0))))


def on_sampled_truths(traj, scenario, names, truths, seed: int, smoother_runs: int = 0,
                      starts=None, iterations: int = 100, modes: bool = False) -> dict:  # fmt: skip
    """Each filter's RMS final error [m] in the experiment the sampled bound bounds.

    One run per sampled truth (:func:`truth_draws`): the truth flies its
    controls from its own start, the filter starts at the nominal ``X[0]`` with
    ``P0`` and is given the nominal controls as odometry, the measurements are
    the truth's.  RMS over the truths, per vehicle, averaged over the vehicles
    (:func:`_rms`).  With ``smoother_runs`` > 0 (and gtsam), the first
    ``smoother_runs`` truths are also smoothed on the same draws
    (:func:`estimation.smoother.smooth_montecarlo`, one truth at a time, LM from
    each of ``starts`` with at most ``iterations`` iterations, the posterior
    mean beside it).  Returns ``{"filters": {name: RMS}, "smoother": {...} or None}``;
    the smoother block holds the MAP's and the posterior mean's RMS, every
    filter's RMS on the same truths, the posterior mean's ANEES (6 dof, state
    coordinates) and the per-truth final errors.
    """
    from estimation import montecarlo
    from planner.problem.filtering import filter_config

    mov = traj.moving()
    P0 = scenario.initial_covariance()
    configs = {n: filter_config(dataclasses.replace(scenario, filter_kind=n)) for n in names}
    config = configs[names[0]]
    states, flown = truths
    draws = truth_draws(traj, config, P0, truths, seed)
    err = {n: [] for n in names}
    for r, d in enumerate(draws):
        for n in names:
            res = montecarlo.simulate(states[r], flown[r], mov, traj.arrival_step, configs[n],
                                      d, P0=P0, keep=0)  # fmt: skip
            err[n].append(res.final_error()[0])
    out = {"filters": {n: _rms(err[n]) for n in names}, "smoother": None}
    smooth = _smoother_module() if smoother_runs > 0 else None
    if smooth is None:
        return out
    M = min(int(smoother_runs), len(states))
    keys = ("final_error", "posterior_mean_final_error", "posterior_mean_nees",
            "posterior_mean_points", "posterior_mean_edge", "posterior_mean_modes",
            "posterior_mean_basin_final_error", "posterior_mean_mirror")  # fmt: skip
    got = {k: [] for k in keys}
    kept: dict[str, int] = {}
    t0 = time.perf_counter()
    for r in range(M):
        o = smooth.smooth_montecarlo(states[r], flown[r], mov, traj.arrival_step, config,
                                     draws[r], P0, runs=1, starts=starts,
                                     max_iterations=iterations, posterior_mean=True,
                                     modes=modes)  # fmt: skip
        for k in keys:
            got[k].append(o[k][0])
        kept[str(o["start"][0])] = kept.get(str(o["start"][0]), 0) + 1
        if (r + 1) % 10 == 0 or r + 1 == M:
            print(f"  sampled truths smoothed {r + 1}/{M} ({time.perf_counter() - t0:.0f} s): "
                  f"MAP {_rms(got['final_error']):.1f} m, posterior mean "
                  f"{_rms(got['posterior_mean_final_error']):.1f} m, " + ", ".join(
                      f"{n} {_rms(err[n][: r + 1]):.1f} m" for n in names),
                  file=sys.stderr)  # fmt: skip
    out["smoother"] = {
        "runs": M,
        "map_rms": _rms(got["final_error"]),
        "posterior_mean_rms": _rms(got["posterior_mean_final_error"]),
        "posterior_mean_basin_rms": _rms(got["posterior_mean_basin_final_error"]),
        "filters_rms": {n: _rms(err[n][:M]) for n in names},
        "posterior_mean_anees": float(np.mean(got["posterior_mean_nees"])),
        "points_mean": float(np.mean(got["posterior_mean_points"])),
        "edge_max": float(np.max(got["posterior_mean_edge"])),
        "modes_mean": float(np.mean(got["posterior_mean_modes"])),
        "mirror_new": int(np.sum(got["posterior_mean_mirror"])),
        "modes": modes,
        "starts": list(dict.fromkeys(starts)) if starts else [config.filter],
        "iterations": iterations,
        "starts_kept": kept,
        "seconds": time.perf_counter() - t0,
        "final_errors": {
            "map": np.array(got["final_error"]).tolist(),
            "posterior_mean": np.array(got["posterior_mean_final_error"]).tolist(),
            "posterior_mean_nees": np.array(got["posterior_mean_nees"]).tolist(),
            "posterior_mean_basin": np.array(got["posterior_mean_basin_final_error"]).tolist(),
        }
        | {n: np.array(err[n][:M]).tolist() for n in names},
    }
    return out


def _case(s: float):
    """The thesis preset, ``initial_cov = [1, 1, s², 1, 1, s²]``: (scenario, plan, config)."""
    from planner import load_scenario
    from planner.families import make_family
    from planner.problem.filtering import filter_config

    sc = dataclasses.replace(
        load_scenario("thesis"), initial_cov=(1.0, 1.0, s * s, 1.0, 1.0, s * s)
    )
    traj, _ = make_family("straight", sc)
    return sc, traj, filter_config(sc)


def sampled(s: float, names, seed: int, samples: int, smoother_runs: int = 0, starts=None,
            iterations: int = 100) -> dict:  # fmt: skip
    """The sampled-truth experiment at σθ₀ = ``s``: the sampled bound, every filter, the smoother.

    ``samples`` truths drawn with ``seed`` (:func:`estimation.bound.sample_truths`),
    the sampled PCRB of the final position over them, and
    :func:`on_sampled_truths` (the smoother on the first ``smoother_runs``,
    the posterior mean over the modes the starts reach).
    """
    from estimation.bound import final_position_bound, sample_truths, sampled_posterior_crb

    sc, traj, config = _case(s)
    P0 = sc.initial_covariance()
    truths = sample_truths(traj.states, traj.controls, P0, config, traj.moving(), samples,
                           np.random.default_rng(seed))  # fmt: skip
    B = sampled_posterior_crb(traj.states, traj.controls, P0, config, traj.moving(),
                              truths=truths)  # fmt: skip
    bound = float(np.mean(final_position_bound(B, traj.arrival_step, config.team)))
    out = on_sampled_truths(traj, sc, names, truths, seed, smoother_runs, starts, iterations,
                            modes=True)  # fmt: skip
    print(f"σθ0 {s:<5g} on {samples} sampled truths: "
          + ", ".join(f"{n} {v:.1f} m" for n, v in out["filters"].items())
          + f", PCRB {bound:.2f} m", file=sys.stderr)  # fmt: skip
    return {"sigma_theta0": s, "bound_samples": samples, "sampled_bound_final_rmse": bound,
            "filters_rms": out["filters"], "smoother": out["smoother"], "seed": seed}  # fmt: skip


def measure(runs: int, sigmas, names, seed: int, smoother_runs: int, samples: int,
            starts=None, iterations: int = 100,
            sampled_smoother_runs: int = 0) -> tuple[list[dict], list[dict]]:  # fmt: skip
    """One row per (σθ₀, filter): ANEES with dof and bounds, final error, bounds, smoother.

    And one row per σθ₀ of the sampled-truth experiment (:func:`sampled`,
    the smoother on ``sampled_smoother_runs`` of its truths).
    """
    from planner.evaluation.montecarlo import evaluate

    smoother = _smoother() if smoother_runs > 0 else None
    rows, on = [], []
    for s in sigmas:
        sc, traj, _ = _case(s)
        on.append(sampled(s, names, seed, samples, sampled_smoother_runs, starts, iterations))
        on_truths, sampled_bound = on[-1]["filters_rms"], on[-1]["sampled_bound_final_rmse"]
        smooth = smooth_filter = mean = mean_anees = took = None
        same_runs: dict[str, float] = {}
        kept: dict[str, int] = {}
        grid: dict[str, float] = {}
        if smoother is not None:
            t0 = time.perf_counter()
            out = smoother(traj, sc, runs=runs, seed=seed, smoother_runs=smoother_runs,
                           starts=starts, max_iterations=iterations,
                           posterior_mean=True)  # fmt: skip
            smooth, smooth_filter = out["mean_final_error"], out["filter_mean_final_error"]
            mean = out["posterior_mean_mean_final_error"]
            mean_anees = out["posterior_mean_anees"]
            grid = {"points_mean": float(out["posterior_mean_points"].mean()),
                    "edge_max": float(out["posterior_mean_edge"].max())}  # fmt: skip
            same_runs = {n: float(e.mean()) for n, e in out["filters_final_error"].items()}
            kept = {n: int(np.sum(out["start"] == n)) for n in out["starts"]}
            took = time.perf_counter() - t0
            print(f"σθ0 {s:<5g} smoother {smooth:.2f} m, posterior mean {mean:.2f} m ("
                  + ", ".join(f"{n} {v:.2f} m" for n, v in same_runs.items())
                  + f" on the same {out['runs']} runs; starts kept {kept}; {took:.0f} s)",
                  file=sys.stderr)  # fmt: skip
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
                "sampled_bound_final_rmse": sampled_bound,
                "final_error_rmse_sampled_truths": on_truths[name],
                "bound_samples": samples,
                "final_error_rmse": float(np.mean(block["final_error_rmse"])),
                "smoother_final_error_mean": smooth,
                "posterior_mean_final_error_mean": mean,
                "posterior_mean_anees": mean_anees,
                "posterior_mean_grid": grid,
                "smoother_seconds": took if smooth is not None else None,
                "smoother_runs": smoother_runs if smooth is not None else 0,
                "ekf_final_error_mean_smoother_runs": smooth_filter,
                "filters_final_error_mean_smoother_runs": same_runs,
                "smoother_starts_kept": kept,
                "smoother_iterations": iterations,
                "seconds": time.perf_counter() - t0,
            })  # fmt: skip
            print(f"σθ0 {s:<5g} {name:<6} ANEES {anees['full']:.3g}  "
                  f"error {rows[-1]['final_error_mean']:.2f} m", file=sys.stderr)  # fmt: skip
    return rows, on


def defaults(runs: int, plans, names, seed: int) -> list[dict]:
    """Every filter at the thesis preset as it stands (poses known at the start), per plan.

    One row per (plan, filter): the full-state ANEES at the last step with its
    dof and 95 % bounds, and the team's mean final error [m]; ``runs`` runs on
    the same draws (seed ``seed``) for every filter.
    """
    from planner import load_scenario
    from planner.evaluation.montecarlo import evaluate
    from planner.families import make_family

    base = load_scenario("thesis")
    rows = []
    for plan in plans:
        traj, _ = make_family(plan, base)
        for name in names:
            ev = evaluate(traj, dataclasses.replace(base, filter_kind=name), runs=runs, seed=seed)
            block = ev.metrics["filters"][name]
            anees = block["anees"]
            rows.append({
                "plan": plan,
                "filter": name,
                "runs": runs,
                "anees": anees["full"],
                "anees_dof": anees["dof"]["full"],
                "anees_bounds95": anees["bounds95"]["full"],
                "final_error_mean": float(np.mean(block["final_error_mean"])),
            })  # fmt: skip
            print(f"thesis defaults {plan} {name:<6} ANEES {anees['full']:.3g}", file=sys.stderr)
    return rows


def defaults_section(rows: list[dict]) -> str:
    """The page's table of :func:`defaults` (empty without rows)."""
    if not rows:
        return ""
    names = list(dict.fromkeys(r["filter"] for r in rows))
    b = rows[0]["anees_bounds95"]
    head = ["plan"] + [f"`{n}` ANEES" for n in names] + [f"`{n}` error [m]" for n in names]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for plan in dict.fromkeys(r["plan"] for r in rows):
        at = {r["filter"]: r for r in rows if r["plan"] == plan}
        cells = [f"`{plan}`"]
        for n in names:
            lo, hi = at[n]["anees_bounds95"]
            a = at[n]["anees"]
            cells.append(f"**{a:.2f}**" if lo <= a <= hi else f"{a:.2f}")
        cells += [f"{at[n]['final_error_mean']:.1f}" for n in names]
        lines.append("| " + " | ".join(cells) + " |")
    inside = all(r["anees_bounds95"][0] <= r["anees"] <= r["anees_bounds95"][1] for r in rows)
    return f"""

## At the thesis defaults

The thesis preset as it stands (the initial poses known exactly, `initial_cov`
unset), {rows[0]["runs"]} runs per cell on the same draws for every filter: the
full state's ANEES at the last step ({rows[0]["anees_dof"]:g} dof, 95 % bounds
{b[0]:.2f}–{b[1]:.2f}; **bold** inside) and the team's mean final error.
{
        "Every filter is inside the bounds on every plan."
        if inside
        else "Not every filter is inside the bounds: see the cells not in bold."
    }

{chr(10).join(lines)}
"""


def smoother_section(rows: list[dict]) -> str:
    """The page's table of the smoother against every filter on the same runs."""
    done = [r for r in rows if r["smoother_final_error_mean"] is not None]
    if not done:
        return ""
    names = list(dict.fromkeys(r["filter"] for r in rows))
    head = ["σθ₀ [rad]", "MAP smoother [m]", "posterior mean [m]"]
    head += [f"`{n}` [m]" for n in names]
    head += ["MAP − best filter [m]", "posterior mean − best filter [m]"]
    head += ["posterior mean ANEES", "grid points (edge weight)", "starts kept"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for s in dict.fromkeys(r["sigma_theta0"] for r in done):
        r = next(x for x in done if x["sigma_theta0"] == s)
        same = r["filters_final_error_mean_smoother_runs"]
        sm, pm = r["smoother_final_error_mean"], r["posterior_mean_final_error_mean"]
        best = min(same[n] for n in names if n in same)
        kept = ", ".join(f"{n} {c}" for n, c in r["smoother_starts_kept"].items() if c)
        cells = [f"{s:g}", f"{sm:.1f}", f"{pm:.1f}"]
        cells += [f"{same[n]:.1f}" if n in same else "–" for n in names]
        g = r["posterior_mean_grid"]
        cells += [f"{sm - best:+.1f}", f"{pm - best:+.1f}", f"{r['posterior_mean_anees']:.2f}",
                  f"{g['points_mean']:.1f} ({g['edge_max']:.0e})", kept]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    r0 = done[0]
    starts = ", ".join(f"`{n}`" for n in r0["smoother_starts_kept"])
    took = sum({r["sigma_theta0"]: r["smoother_seconds"] for r in done}.values())
    return f"""

## The smoother against every filter, on the same runs

Two smoother estimates on the first {r0["smoother_runs"]} runs of each row
above, each run's mean final error beside each filter's on those same runs.

- **MAP smoother** (`estimation.smoother.smooth_montecarlo`): the GTSAM factor
  graph solved by Levenberg–Marquardt (at most {r0["smoother_iterations"]}
  iterations per start) from every guess of {starts} (a filter's guess: its
  final estimate carried back along the run's odometry; `dead-reckoning`:
  forward from the initial estimate); each run keeps the solution of the
  lowest graph cost, the measurements alone choosing. With so few iterations
  LM stops short of the mode where the cost is flat, near its best start.
- **posterior mean** (`estimation.posterior_mean.posterior_mean`): the
  estimate of least mean-square error, `E[x_final | data]` of the same graph:
  the posterior integrated over the initial headings' direction of largest
  variance on a lattice (each point the graph solved with that heading held,
  weighted by its Laplace marginal `exp(−E) / |R|`), centred on the MAP
  smoother's solution. Its ANEES is in state coordinates (6 dof); the grid
  column is its mean number of points and the largest weight its lattice left
  at its edge, relative to its peak.

A negative margin is the room the best filter still has. See
[Filters](../filters.md#the-smoother-and-the-posterior-mean) for what a
positive one says. The two smoothers took {took:.0f} s in all.

{chr(10).join(lines)}
"""


#: The heading of the sampled-truth section (``--sampled-only`` rewrites it alone).
SAMPLED_HEADING = "## On sampled truths: every filter, the smoother and the posterior mean"


def sampled_section(on: list[dict], command: str) -> str:
    """The page's section of the sampled-truth experiment (:func:`sampled` rows, by σθ₀)."""
    on = sorted(on, key=lambda r: r["sigma_theta0"])
    names = list(on[0]["filters_rms"])
    samples = on[0]["bound_samples"]
    head = ["σθ₀ [rad]"] + [f"`{n}` RMS [m]" for n in names]
    head += [f"PCRB, {samples} truths sampled [m]"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in on:
        cells = [f"{r['sigma_theta0']:g}"] + [f"{r['filters_rms'][n]:.1f}" for n in names]
        cells.append(f"{r['sampled_bound_final_rmse']:.2f}")
        lines.append("| " + " | ".join(cells) + " |")
    done = [r for r in on if r["smoother"] is not None]
    smoother = ""
    if done:
        from estimation.montecarlo.result import anees_bounds

        sm0 = done[0]["smoother"]
        M = sm0["runs"]
        lo, hi = anees_bounds(M, 6)
        head = ["σθ₀ [rad]"] + [f"`{n}` [m]" for n in names]
        head += ["MAP smoother [m]", "posterior mean, one basin [m]", "posterior mean [m]"]
        head += ["MAP − best filter [m]", "one basin − best filter [m]"]
        head += ["posterior mean − best filter [m]", "posterior mean ANEES", "modes mixed"]
        slines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for r in done:
            sm = r["smoother"]
            same = sm["filters_rms"]
            best = min(same.values())
            pm = sm["posterior_mean_rms"]
            a = sm["posterior_mean_anees"]
            cells = [f"{r['sigma_theta0']:g}"] + [f"{same[n]:.1f}" for n in names]
            cells += [f"{sm['map_rms']:.1f}", f"{sm['posterior_mean_basin_rms']:.1f}",
                      f"**{pm:.1f}**" if pm <= best else f"{pm:.1f}"]  # fmt: skip
            basin = sm["posterior_mean_basin_rms"]
            cells += [f"{sm['map_rms'] - best:+.1f}", f"{basin - best:+.1f}", f"{pm - best:+.1f}",
                      f"**{a:.2f}**" if lo <= a <= hi else f"{a:.2f}",
                      f"{sm['modes_mean']:.2f} ({sm['mirror_new']} by the mirror)"]  # fmt: skip
            slines.append("| " + " | ".join(cells) + " |")
        starts = ", ".join(f"`{n}`" for n in sm0["starts"])
        took = sum(r["smoother"]["seconds"] for r in done)
        smoother = f"""

The smoother on the first {M} of those truths, on the same draws, every
filter's RMS on the same truths beside it (RMS over the truths per vehicle,
averaged over the vehicles; **bold**: the posterior mean at or below every
filter's, and its ANEES inside the 95 % bounds of {M} runs, {lo:.2f}–{hi:.2f},
6 dof, state coordinates):

- **MAP smoother**: LM (at most {sm0["iterations"]} iterations per start) from
  each of {starts}, the lowest graph cost kept, as in the fixed-truth table.
- **posterior mean, one basin**: `estimation.posterior_mean.posterior_mean`
  about the kept solution alone (the fixed-truth table's estimator).
- **posterior mean**: `estimation.posterior_mean.mixture`: a lattice about
  every distinct mode LM reached, from every start and from the kept
  solution's mirror (`estimation.smoother.mirrored`: its common initial
  heading error reflected about the prior's mean), each weighted by its
  posterior mass; "modes mixed" is their mean number per truth and in how
  many truths the mirror's was a new one.

The margins are against the best filter on those truths. The smoother took
{took:.0f} s in all.

{chr(10).join(slines)}"""
    return f"""

{SAMPLED_HEADING}

Written by `{command}` on {_stamp()}.
One run per sampled truth ({samples} truths drawn from the prior and the
odometry noise, `estimation.bound.sample_truths`, seed {on[0]["seed"]}): the
truth starts from its own draw and flies its own controls; the filter starts
at the nominal start with `P0` and is given the nominal controls as
odometry; the measurements are the truth's. This is the experiment the
sampled bound is a bound for, and the one in which the posterior mean is the
estimate of least mean-square error (see
[Filters](../filters.md#the-smoother-and-the-posterior-mean)).

{chr(10).join(lines)}{smoother}
"""


def _stamp() -> str:
    """When and where a table was measured: the date, the machine and its load."""
    stamp = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return (f"{stamp} ({platform.machine()}, {os.cpu_count()} cores, shared with other "
            f"work, load average {load:.1f} at the end)")  # fmt: skip


def splice(text: str, section: str) -> str:
    """``text`` (a page) with its :data:`SAMPLED_HEADING` section replaced by ``section``.

    The section runs from its heading to the next ``## `` heading (or the
    end).  ``ValueError`` if the page has no such section.
    """
    at = text.find(SAMPLED_HEADING)
    if at < 0:
        raise ValueError(f"the page has no section {SAMPLED_HEADING!r}: run the full sweep first")
    end = text.find("\n## ", at + len(SAMPLED_HEADING))
    end = len(text) if end < 0 else end
    return text[:at].rstrip("\n") + section.rstrip("\n") + "\n" + text[end:]


def page(rows: list[dict], command: str, runs: int, thesis_rows=(), on=()) -> str:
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
        lines.append("| " + " | ".join(cells) + " |")
    bounds = f"{lo:.2f}–{hi:.2f}" if lo is not None else "–"
    smoother_line = (
        "- **smoother**: in its own table below."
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
    extra = (sampled_section(list(on), command) if on else "") + smoother_section(rows)
    extra += defaults_section(list(thesis_rows))
    return f"""# Filters against the initial heading error

Written by `{command}` on {_stamp()}. The thesis preset (two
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

The same filters flown on the sampled truths themselves, with the
smoother beside them: [below](#on-sampled-truths-every-filter-the-smoother-and-the-posterior-mean).

Error coordinates:

{coord_lines}

The raw numbers, with each cell's ANEES bounds and RMS errors, are in
`filter_sweep.json` beside the command's output.{extra}"""


def main(argv: list[str] | None = None) -> int:
    """Run the sweep; bad input is one ``error:`` line and exit 2."""
    p = OneLineParser(description=__doc__.split("\n")[0])
    p.add_argument("--runs", type=int, default=500)
    p.add_argument("--sigmas", type=float, nargs="+", default=list(SIGMAS))
    p.add_argument("--filters", nargs="+", default=["ekf", "ukf", "inekf", "inekf-iter"])
    p.add_argument("--seed", type=positive_int, default=1)
    p.add_argument("--smoother-runs", type=int, default=50)
    p.add_argument("--smoother-starts", nargs="+", default=None)
    p.add_argument("--smoother-iterations", type=positive_int, default=100)
    p.add_argument("--bound-samples", type=positive_int, default=50)
    p.add_argument("--sampled-smoother-runs", type=int, default=50)
    p.add_argument("--sampled-only", action="store_true")
    p.add_argument("--thesis-runs", type=int, default=0)
    p.add_argument("--thesis-plans", nargs="+", default=["straight", "sine-diff"])
    p.add_argument("--out", type=Path, default=Path("examples/output/filter_sweep"))
    p.add_argument("--docs", type=Path, default=Path("docs/results/filters.md"))
    args = p.parse_args(argv)
    from estimation import filters
    from estimation.smoother import DEAD_RECKONING
    from planner.families import FAMILIES

    try:
        if args.runs < 2:
            raise ValueError(f"--runs: expected at least 2, got {args.runs}")
        if args.smoother_runs < 0:
            raise ValueError(f"--smoother-runs: expected ≥ 0, got {args.smoother_runs}")
        if not all(np.isfinite(s) and s >= 0 for s in args.sigmas):
            raise ValueError(f"--sigmas: expected finite values ≥ 0 [rad], got {args.sigmas}")
        for name in args.filters:
            filters.get(name)
        starts = args.smoother_starts or [*args.filters, DEAD_RECKONING]
        for name in starts:
            if name != DEAD_RECKONING and name not in filters.filter_names():
                choices = ", ".join(filters.filter_names())
                raise ValueError(f"--smoother-starts: unknown start {name!r}; expected one of "
                                 f"{choices} or {DEAD_RECKONING}")  # fmt: skip
        if not 0 <= args.sampled_smoother_runs <= args.bound_samples:
            raise ValueError("--sampled-smoother-runs: expected 0 (skip) to --bound-samples "
                             f"({args.bound_samples}), got "
                             f"{args.sampled_smoother_runs}")  # fmt: skip
        if args.sampled_only:
            if not args.docs.is_file():
                raise ValueError(f"--sampled-only: {args.docs} does not exist: run the full "
                                 "sweep first")  # fmt: skip
            splice(args.docs.read_text(), "")  # the page must have the section
        if args.thesis_runs != 0 and args.thesis_runs < 2:
            raise ValueError(f"--thesis-runs: expected 0 (skip) or at least 2, got "
                             f"{args.thesis_runs}")  # fmt: skip
        for plan in args.thesis_plans:
            if plan not in FAMILIES:
                raise ValueError(f"--thesis-plans: unknown plan {plan!r}; expected one of "
                                 f"{', '.join(FAMILIES)}")  # fmt: skip
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    command = "python examples/filter_sweep.py" + (
        ""
        if argv is None and len(sys.argv) == 1
        else " " + " ".join(sys.argv[1:] if argv is None else argv)
    )
    if args.sampled_only:
        args.out.mkdir(parents=True, exist_ok=True)
        on = []
        for s in args.sigmas:  # the JSON after every row: a long run keeps what it measured
            on.append(sampled(s, args.filters, args.seed, args.bound_samples,
                              args.sampled_smoother_runs, starts,
                              args.smoother_iterations))  # fmt: skip
            (args.out / "sampled_truths.json").write_text(json.dumps(on, indent=2, allow_nan=False))
        args.docs.write_text(splice(args.docs.read_text(), sampled_section(on, command)))
        print(f"wrote {args.out / 'sampled_truths.json'}, {args.docs} (its sampled-truth section)")
        return 0
    rows, on = measure(args.runs, args.sigmas, args.filters, args.seed, args.smoother_runs,
                       args.bound_samples, starts, args.smoother_iterations,
                       args.sampled_smoother_runs)  # fmt: skip
    thesis_rows = (defaults(args.thesis_runs, args.thesis_plans, args.filters, args.seed)
                   if args.thesis_runs else [])  # fmt: skip
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "sampled_truths.json").write_text(json.dumps(on, indent=2, allow_nan=False))
    (args.out / "filter_sweep.json").write_text(json.dumps(rows, indent=2, allow_nan=False))
    if thesis_rows:
        (args.out / "thesis_defaults.json").write_text(json.dumps(thesis_rows, indent=2))
    args.docs.parent.mkdir(parents=True, exist_ok=True)
    args.docs.write_text(page(rows, command, args.runs, thesis_rows, on))
    print(f"wrote {args.out / 'filter_sweep.json'}, {args.docs}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
