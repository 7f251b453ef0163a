"""Observability of the thesis trajectory families: ranks, Gramian spectra and their ordering.

Thesis chapter 3 argued by hand; this computes (``estimation.observability``):

* the rank of the 1-D linear observability matrix (§3.1);
* the Lie-derivative observability rank of the Dubins pair for range only,
  bearings only, and range with bearings (§3.2.2), at random states and along
  every family, with its unobservable directions, next to the thesis's eq. 3.22;
* for the families straight, sine-inphase, sine-outphase and sine-diff on the
  ``thesis`` preset, the local observability Gramian of the initial positions
  (§3.3): rank, null-space dimension, smallest eigenvalue beyond the two
  translations, smallest nonzero eigenvalue, condition number, and the
  indistinguishability ``d(r)`` of starts at distance r (zero on a curve of
  indistinguishable starts, the thesis's "space of unobservability");
* the Monte Carlo final error of the same families (``planner.evaluation.montecarlo``) and the
  EKF-predicted RMSE, for comparison;

and says whether the ordering matches the thesis's conclusion (straight and in
phase worst, out of phase better, different wavelengths best).

The Gramian is weighted by the scenario's measurement noise, ``W = Σ Jᵀ R⁻¹ J``
with σρ = 1 m and σβ = 0.01 rad, so eigenvalues are in 1/m² and ``d(r)`` is in
standard deviations of the whole measurement record.

For the scenario's own sensors (``--scenario`` preset or TOML file, any team of
2..8 vehicles with its ``[[links]]`` and ``[[beacons]]``), through
``planner.problem.filtering.filter_config``, the *team* section gives:

* the measurement graph: components of the vehicles joined by links, the beacons
  each component hears, and the rank the rigid motions leave,
  ``3N − Σ_c u(c)`` with ``u`` = 3 / 1 / 0 for 0 / 1 / ≥ 2 beacons
  (:func:`estimation.observability.predicted_lie_rank`): 3N − 3 for a connected
  graph without beacon;
* the Lie-derivative rank computed with every row of the suite at the start,
  with and without the beacons, and along every family with only the rows in
  range at each sample (a beacon row counts only where it is heard);
* the Gramian of the 2N initial positions along every family (each row counted
  while in range): rank, null dimension (the translations stay null unless a
  beacon is heard), smallest nonzero eigenvalue and condition number.

The thesis analyses (Lie ranks of the pair, d(r), Monte Carlo and the ordering
verdicts) are two-vehicle constructions and run only for a pair without beacons.

Writes a table to stdout, ``gramian_spectra.png`` (pairs) and ``observability.json``
to ``--out``.

Usage::

    coopnav observability [--out examples/output/observability]
        [--scenario thesis | FILE.toml] [--runs 1000] [--seed 1] [--radii 1 10 50]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from estimation import observability as ob
from estimation.sensors import Altimeter, BeaconRange, SensorSuite
from planner.app.cli import exit_code
from planner.evaluation.montecarlo import evaluate
from planner.families import FAMILIES, make_family
from planner.problem.filtering import filter_config
from planner.problem.scenario import Scenario, load_scenario
from planner.registry import PlanningError

#: Thesis §3.3 conclusion, worst to best (families in one group are "similar").
THESIS_GROUPS = (("straight", "sine-inphase"), ("sine-outphase",), ("sine-diff",))
#: d(r) below this many standard deviations is "zero" (the search's round-off is ~1e-8).
D_ZERO = 1e-6


def meas_cov(scenario: Scenario, measurement: str) -> np.ndarray:
    """R for a measurement set from the scenario's noise."""
    n = scenario.noise
    return SensorSuite.from_names(measurement, n.sigma_range, n.sigma_bearing).covariance()


def null_description(spec: ob.GramianSpectrum) -> str:
    """The null space in words: translations, plus any relative displacement."""
    extra = ob.RELATIVE_BASIS.T @ spec.null_space  # relative part of each null vector
    u, s, _ = np.linalg.svd(extra)
    words = ["translations"]
    for k in range(int((s > 1e-6).sum())):
        d = u[:, k] * np.sign(u[np.argmax(np.abs(u[:, k])), k])
        words.append(f"relative ({d[0]:+.2f}, {d[1]:+.2f})")
    return " + ".join(words)


def gramian_entry(traj, scenario: Scenario, measurement: str, radii: list[float]) -> dict:
    """The Gramian of the initial positions along ``traj``: spectrum, null space, d(r)."""
    R = meas_cov(scenario, measurement)
    W = ob.observability_gramian(
        traj.states, measurement, meas_cov=R, max_range=scenario.sensors.max_range
    )
    spec = ob.gramian_spectrum(W)
    d = {
        f"{r:g}": ob.indistinguishability(traj.states, r, measurement, meas_cov=R)[0] for r in radii
    }
    return {
        "rank": spec.rank,
        "null_dim": spec.null_dim,
        "null_space": null_description(spec),
        "eigenvalues": spec.eigenvalues.tolist(),
        "relative_eigenvalues": spec.relative_eigenvalues.tolist(),
        "min_relative_eigenvalue": spec.min_relative_eigenvalue,
        "smallest_nonzero_eigenvalue": spec.smallest_nonzero,
        "condition_number": spec.condition_number,
        "indistinguishability": d,
        "rtol": spec.rtol,
    }


def monte_carlo(traj, scenario: Scenario, measurements: tuple[str, ...], runs: int, seed: int):
    """Monte Carlo final errors.

    ``errors`` (per run, mean of both vehicles) is kept for the paired comparison
    and not written to JSON.
    """
    sc = dataclasses.replace(
        scenario, sensors=dataclasses.replace(scenario.sensors, measurements=measurements)
    )
    ev = evaluate(traj, sc, runs=runs, seed=seed)
    m = ev.metrics
    errors = ev.result.final_error().mean(axis=1)  # (N,)
    return {
        "mean_final_error": float(errors.mean()),
        "se": float(errors.std(ddof=1) / math.sqrt(runs)),
        "per_vehicle": m["final_error"],
        "predicted_final_rmse": m["predicted_final_rmse"],
        "dead_reckoning_mean": float(np.mean([e["mean"] for e in m["dead_reckoning_final_error"]])),
        "steps": traj.steps,
        "errors": errors,
    }


def mc_better(a: dict, b: dict) -> bool:
    """True when a's mean final error is below b's by more than two standard errors.

    Families with the same number of steps share every noise draw (same seed), so
    their runs are paired and the difference's standard error comes from the per-run
    differences; otherwise the two means are treated as independent.
    """
    if a["steps"] == b["steps"]:
        diff = b["errors"] - a["errors"]
        se = diff.std(ddof=1) / math.sqrt(diff.size)
    else:
        se = math.hypot(a["se"], b["se"])
    return b["mean_final_error"] - a["mean_final_error"] > 2 * se


def paired_differences(mc: dict, reference: str = "sine-inphase") -> dict:
    """Mean final error minus the reference's, over runs sharing every noise draw [m]."""
    ref = mc[reference]
    out = {}
    for f, e in mc.items():
        if f != reference and e["steps"] == ref["steps"]:
            d = e["errors"] - ref["errors"]
            out[f] = {"mean": float(d.mean()), "se": float(d.std(ddof=1) / math.sqrt(d.size))}
    return out


def lie_summary(trajs: dict, rng: np.random.Generator, n_random: int) -> dict:
    """Lie ranks at random states and along every family, per measurement set."""
    X = rng.uniform(-5000.0, 5000.0, (n_random, 6))
    X[:, [2, 5]] = rng.uniform(-np.pi, np.pi, (n_random, 2))
    X = X[ob.sensor_suite("range").row_distance(X)[:, 0] > 1.0]
    along = np.concatenate([t.states[::10] for t in trajs.values()])
    start = next(iter(trajs.values())).states[0]
    out = {}
    for measurement in ob.MEASUREMENTS:
        res = ob.lie_observability(start, measurement)
        sym = ob.symmetry_directions(start)
        basis = np.linalg.qr(sym.T)[0]
        same = np.allclose(res.null_space @ res.null_space.T, basis @ basis.T, atol=1e-8)
        entry = {}
        for label, states in (("random", X), ("along_families", along)):
            for order in (1, 2):
                r = ob.lie_observability_rank(states, measurement, order=order)
                entry[f"{label}_order{order}"] = {
                    "min": int(r.min()),
                    "max": int(r.max()),
                    "states": int(r.size),
                }
        obs = ob.lie_observability_matrix(X, measurement)
        G = ob.symmetry_directions(X)
        entry["max_rigid_motion_residual"] = float(
            np.abs(obs @ np.swapaxes(G, -1, -2)).max() / (np.abs(obs).max() * np.abs(G).max())
        )
        entry["rank_at_start"] = res.rank
        # both vehicles flying along the line joining them (sin ψ = 0): first-order
        # derivatives lose rank there, mixed second-order ones restore it
        los = np.array([0.0, 0.0, 0.0, 300.0, 0.0, 0.0])
        entry["line_of_sight_state"] = {
            f"order{k}": ob.lie_observability(los, measurement, order=k).rank for k in (1, 2)
        }
        entry["null_space_is_rigid_motion"] = bool(same)
        out[measurement] = entry
    out["thesis_eq_3_22_rank_at_start"] = int(np.linalg.matrix_rank(ob.thesis_eq_3_22(start)))
    return out


def team_summary(scenario: Scenario, trajs: dict, stride: int = 50) -> dict:
    """Graph, Lie ranks and Gramians of the scenario's own links and beacons (module docstring)."""
    suite = filter_config(scenario).sensors
    n = scenario.n_vehicles
    team, planar = scenario.team, scenario.is_planar
    if not planar:  # Lie ranks in 3-D cost seconds a state: a few samples per family
        stride = max(1, scenario.horizon_steps // 4)
    beacon_rows = np.concatenate(
        [np.full(c.rows, isinstance(c, BeaconRange)) for c in suite.components]
    )
    pairs_only = tuple(c for c in suite.components if not isinstance(c, BeaconRange))
    start = scenario.start_state
    out: dict = {
        "vehicles": n,
        "rows": suite.dim,
        "links": [
            {"pair": [int(i) + 1, int(j) + 1], "max_range": float(r)}
            for (i, j), r, b in zip(
                suite.row_pairs().tolist(), suite.row_max_range(), beacon_rows, strict=True
            )
            if not b
        ],
        "beacons": [
            {"position": list(b.position), "max_range": b.max_range, "sigma_range": b.sigma}
            for b in suite.beacons
        ],
        "components": [[i + 1 for i in c] for c in ob.graph.components(suite, n)],
        "unobservable_per_component": ob.unobservable_per_component(suite, n, team),
        "predicted_rank": ob.predicted_lie_rank(suite, n, team),
        "rank_at_start": int(ob.lie_observability_rank(start, suite, team=team)),
        "state_dim": team.state_dim,
    }
    if suite.beacons and pairs_only:
        bare = SensorSuite(pairs_only)
        out["predicted_rank_without_beacons"] = ob.predicted_lie_rank(bare, n, team)
        out["rank_at_start_without_beacons"] = int(
            ob.lie_observability_rank(start, bare, team=team)
        )
    flying = tuple(i for i in range(n) if team.has_altitude(i))
    if flying:  # the altimeter's share: the ranks with it (or without, if it is listed)
        has = "altimeter" in suite.names
        other = SensorSuite(
            tuple(c for c in suite.components if c.name != "altimeter")
            if has
            else (*suite.components, Altimeter(scenario.noise.sigma_altimeter, flying))
        )
        key = "without_altimeter" if has else "with_altimeter"
        out[f"predicted_rank_{key}"] = ob.predicted_lie_rank(other, n, team)
        out[f"rank_at_start_{key}"] = int(ob.lie_observability_rank(start, other, team=team))
    families = {}
    for f, traj in trajs.items():
        X = traj.states[::stride]
        active = suite.usable(X, team)
        rank = ob.lie_observability_rank(X, suite, active=active, team=team)
        heard = suite.usable(traj.states, team)[:, beacon_rows]
        families[f] = {
            "lie_rank_min": int(rank.min()),
            "lie_rank_max": int(rank.max()),
            "samples": int(rank.size),
            "beacon_heard_fraction": float(heard.any(axis=1).mean()) if heard.size else 0.0,
        }
        if planar:  # the position Gramian is planar so far
            W = ob.observability_gramian(traj.states, suite, meas_cov=suite.covariance())
            spec = ob.gramian_spectrum(W)
            families[f] |= {
                "gramian_rank": spec.rank,
                "gramian_null_dim": spec.null_dim,
                "smallest_nonzero_eigenvalue": spec.smallest_nonzero,
                "condition_number": float(spec.eigenvalues.max() / spec.smallest_nonzero),
                "eigenvalues": spec.eigenvalues.tolist(),
            }
    out["families"] = families
    return out


def print_team(team: dict) -> None:
    """Print the team's measurement graph and its predicted and computed ranks."""
    n, d = team["vehicles"], team["state_dim"]
    comps = ", ".join("{" + ", ".join(map(str, c)) + "}" for c in team["components"])
    print(
        f"Team of {n} vehicles, {len(team['links'])} links, {len(team['beacons'])} beacons "
        f"({team['rows']} measurement rows); components of the range graph: {comps}, "
        f"unobservable rigid motions per component {team['unobservable_per_component']}"
    )
    rule = "3N − Σu" if d == 3 * n else "n − Σ(u + w)"
    line = (
        f"  Lie rank with every row: {team['rank_at_start']} of {d} at the start "
        f"(predicted {rule} = {team['predicted_rank']})"
    )
    for what in ("without_beacons", "with_altimeter", "without_altimeter"):
        if f"rank_at_start_{what}" in team:
            line += (
                f"; {what.replace('_', ' ')} {team[f'rank_at_start_{what}']} "
                f"(predicted {team[f'predicted_rank_{what}']})"
            )
    print(line)
    if any("gramian_rank" not in e for e in team["families"].values()):
        for f, e in team["families"].items():
            ranks = f"{e['lie_rank_min']}–{e['lie_rank_max']} of {d} at {e['samples']} samples"
            heard = f"{e['beacon_heard_fraction']:.0%}"
            print(f"  {f:<14} Lie rank (rows in range) {ranks}; beacon heard {heard}")
        print("  (the position Gramian is planar so far: not computed for airplanes)\n")
        return
    print(
        f"  {'family':<14}{'Lie rank (rows in range)':>26}{'beacon heard':>14}"
        f"{'W rank':>8}{'null':>6}{'smallest ≠ 0':>14}{'cond':>10}"
    )
    for f, e in team["families"].items():
        print(
            f"  {f:<14}{e['lie_rank_min']:>13}–{e['lie_rank_max']:<3} of {d:<5}"
            f"{e['beacon_heard_fraction']:>13.0%} {e['gramian_rank']:>7}{e['gramian_null_dim']:>6}"
            f"{fmt(e['smallest_nonzero_eigenvalue']):>14}{fmt(e['condition_number']):>10}"
        )
    print(
        f"  W: Gramian of the {2 * n} initial positions, W = Σ Jᵀ R⁻¹ J over the samples with\n"
        "    each row in range; a null dimension of 2 per component without a beacon is its\n"
        "    translation.\n"
    )


# --------------------------------------------------------------------------- ordering
def compare(scores: dict, better, label: str) -> dict:
    """Check the thesis's three claims against one score (``better(a, b)``: a beats b)."""
    worst, middle, best = THESIS_GROUPS
    (s, i), (o,), (d,) = worst, middle, best

    def similar(a, b):
        return not better(scores[a], scores[b]) and not better(scores[b], scores[a])

    claims = {
        "straight ≈ in phase": similar(s, i),
        "out of phase better than straight and in phase": all(
            better(scores[o], scores[w]) for w in worst
        ),
        "different wavelengths best": all(better(scores[d], scores[f]) for f in (s, i, o)),
    }
    return {"score": label, "claims": claims, "agrees": all(claims.values())}


def _gramian_better(a: tuple[int, float], b: tuple[int, float]) -> bool:
    """(−null_dim, λ beyond translations): a smaller null space wins, then a larger λ (1 %)."""
    if a[0] != b[0]:
        return a[0] > b[0]
    return a[1] > 1.01 * b[1] and a[1] > 0


def verdicts(rows: dict, radii: list[float], runs: int) -> list[dict]:
    """The thesis §3.3 claims, each checked against the Gramian and the Monte Carlo."""
    out = []
    rng_ = rows["range"]
    # local Gramian: fewer null directions first, then the eigenvalue beyond the translations
    g = {f: (-e["null_dim"], e["min_relative_eigenvalue"]) for f, e in rng_.items()}
    out.append(compare(g, _gramian_better, "local Gramian (null dim, λ beyond translations)"))
    for r in radii:
        k = f"{r:g}"
        dd = {f: e["indistinguishability"][k] for f, e in rng_.items()}
        out.append(compare(dd, lambda a, b: a > max(1.01 * b, D_ZERO), f"d({k} m)"))
    if runs:
        for meas in ("range", "range+bearing"):
            out.append(
                compare(
                    rows["monte_carlo"][meas],
                    mc_better,
                    f"Monte Carlo {meas} mean final error ({runs} runs, > 2 SE)",
                )
            )
    return out


# --------------------------------------------------------------------------- output
def fmt(v: float, spec: str = ".3g") -> str:
    """``v`` formatted with ``spec``; ``—`` for a missing or NaN value."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "—"
    if isinstance(v, float) and math.isinf(v):
        return "inf"
    return format(v, spec)


def print_tables(report: dict, radii: list[float], runs: int) -> None:
    """Print the report's tables (linear, Lie, Gramian, Monte Carlo, verdicts)."""
    lin = report["linear_1d"]
    print(
        f"1-D linear model (§3.1): observability matrix rank {lin['rank']} of {lin['n']}; "
        f"unobservable: common position and common velocity"
    )
    print()
    print("Lie-derivative rank of the Dubins pair (§3.2.2), words of input fields up to order 2:")
    lie = report["lie"]
    for m in ob.MEASUREMENTS:
        e = lie[m]
        print(
            f"  {m:<14} rank {e['random_order2']['min']}–{e['random_order2']['max']} of 6 at "
            f"{e['random_order2']['states']} random states, "
            f"{e['along_families_order2']['min']}–{e['along_families_order2']['max']} along the "
            f"families; order 1 alone: {e['random_order1']['min']}–{e['random_order1']['max']}, "
            f"but {e['line_of_sight_state']['order1']} (order 2: "
            f"{e['line_of_sight_state']['order2']}) flying along the line of sight; "
            f"null space = rigid motion of the formation: {e['null_space_is_rigid_motion']} "
            f"(|O g| / (|O| |g|) ≤ {e['max_rigid_motion_residual']:.1e} at all random states)"
        )
    print(
        f"  thesis eq. 3.22 as printed: rank {lie['thesis_eq_3_22_rank_at_start']} "
        "(absolute-heading rows from L_f h = ∇h·x; see estimation/observability/lie.py)"
    )
    print()
    for m in ob.MEASUREMENTS:
        rows = report["gramian"][m]
        print(f"Gramian of the initial positions, {m} (W = Σ Jᵀ R⁻¹ J, 1/m²):")
        head = (
            f"  {'family':<14}{'rank':>5}{'null':>5}  {'λ beyond transl.':>16}"
            f"{'smallest ≠ 0':>14}{'cond':>10}"
            + "".join(f"{'d(' + format(r, 'g') + ' m)':>11}" for r in radii)
            + "  null space"
        )
        print(head)
        for f, e in rows.items():
            print(
                f"  {f:<14}{e['rank']:>5}{e['null_dim']:>5}"
                f"  {fmt(e['min_relative_eigenvalue']):>16}"
                f"{fmt(e['smallest_nonzero_eigenvalue']):>14}{fmt(e['condition_number']):>10}"
                + "".join(f"{fmt(e['indistinguishability'][format(r, 'g')]):>11}" for r in radii)
                + f"  {e['null_space']}"
            )
        print()
    print(
        "  λ beyond transl.: smallest eigenvalue once the two always-unobservable translations\n"
        "    are projected out (0: some relative displacement is invisible to first order);\n"
        "  smallest ≠ 0: smallest eigenvalue above the tolerance (with a 3-D null space, the\n"
        "    separation direction alone); cond: λmax / λ beyond transl.;\n"
        "  d(r): least output difference, in σ over the whole record, of any start whose\n"
        "    relative position is r metres away (0: a curve of indistinguishable starts);\n"
        "  relative (a, b): displacement of vehicle 2 relative to vehicle 1 in the null space.\n"
    )
    if runs:
        print(
            f"Monte Carlo, {runs} runs (mean of both vehicles' final error ± standard error) [m]:"
        )
        print(
            f"  {'family':<14}{'range':>16}{'pred. RMSE':>12}{'range+bearing':>18}"
            f"{'pred. RMSE':>12}{'dead reck.':>12}"
        )
        mc = report["monte_carlo"]
        for f in FAMILIES:
            a, b = mc["range"][f], mc["range+bearing"][f]
            print(
                f"  {f:<14}{a['mean_final_error']:>9.2f} ± {a['se']:.2f}"
                f"{np.mean(a['predicted_final_rmse']):>12.2f}"
                f"{b['mean_final_error']:>11.2f} ± {b['se']:.2f}"
                f"{np.mean(b['predicted_final_rmse']):>12.2f}{a['dead_reckoning_mean']:>12.2f}"
            )
        for meas, diffs in report["paired_vs_sine_inphase"].items():
            cells = ", ".join(f"{f} {d['mean']:+.3f} ± {d['se']:.3f}" for f, d in diffs.items())
            print(f"  {meas}: minus sine-inphase on the same noise draws: {cells}")
        print()
    print(
        "Ordering against thesis §3.3 (straight ≈ in phase worst, out of phase better, "
        "different wavelengths best); Gramian and d(r) for range only:"
    )
    for v in report["verdicts"]:
        marks = "; ".join(f"{c}: {'yes' if ok else 'NO'}" for c, ok in v["claims"].items())
        print(f"  {v['score']:<60} {'agrees' if v['agrees'] else 'differs'} — {marks}")


def plot(report: dict, trajs: dict, path: Path) -> None:
    """Save the Gramian spectra of every family to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(trajs), figsize=(4.2 * len(trajs), 7.5), sharey="row")
    colors = {"range": "C0", "bearing": "C1", "range+bearing": "C2"}
    all_top = max(
        max(e["eigenvalues"]) for m in ob.MEASUREMENTS for e in report["gramian"][m].values()
    )
    floor = all_top * 1e-12
    for col, (f, traj) in enumerate(trajs.items()):
        ax = axes[0, col]
        for j, m in enumerate(ob.MEASUREMENTS):
            e = report["gramian"][m][f]
            lam = np.asarray(e["eigenvalues"])
            null = lam <= e["rtol"] * lam.max()
            x = np.arange(4) + (j - 1) * 0.27
            shown = np.where(null, floor, lam)
            ax.bar(
                x,
                shown,
                width=0.25,
                color=colors[m],
                label=m if col == 0 else None,
                hatch=None,
                edgecolor="k",
                linewidth=0.4,
            )
            for xi, is_null in zip(x, null, strict=True):
                if is_null:
                    ax.text(xi, floor * 3, "0", ha="center", va="bottom", fontsize=7)
        ax.set_yscale("log")
        ax.set_xticks(range(4), [f"λ{i + 1}" for i in range(4)])
        r = report["gramian"]["range"][f]
        ax.set_title(
            f"{f}\nrange: null dim {r['null_dim']}, cond {fmt(r['condition_number'])}", fontsize=9
        )
        if col == 0:
            ax.set_ylabel("eigenvalue of W [1/m²] (null shown as 0)")
            ax.legend(fontsize=8, loc="upper left")
        ax2 = axes[1, col]
        X = traj.states
        ax2.plot(X[:, 0], X[:, 1], lw=1, label="vehicle 1")
        ax2.plot(X[:, 3], X[:, 4], lw=1, label="vehicle 2")
        for k in range(0, len(X), 200):
            ax2.plot(X[k, [0, 3]], X[k, [1, 4]], color="0.6", lw=0.5)
        ax2.set_xlabel("x [m]")
        if col == 0:
            ax2.set_ylabel("y [m] (grey: line of sight every 20 s)")
            ax2.legend(fontsize=8)
    fig.suptitle("Local observability Gramian of the initial positions, thesis families")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _jsonable(o):
    if isinstance(o, dict):
        return {k: _jsonable(v) for k, v in o.items() if k != "errors"}
    if isinstance(o, list | tuple):
        return [_jsonable(v) for v in o]
    if isinstance(o, float | np.floating):
        return float(o) if math.isfinite(o) else None  # inf/nan → null (strict JSON)
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.bool_):
        return bool(o)
    return o


def main(argv: list[str] | None = None, prog: str = "observability_report.py") -> int:
    """Write the observability report (``coopnav observability``); returns the exit code."""
    from planner.app.cli import OneLineParser

    p = OneLineParser(prog=prog, description=__doc__.splitlines()[0])
    p.add_argument(
        "--out", type=Path, default=Path("examples/output/observability"),
        help="output directory",
    )  # fmt: skip
    p.add_argument("--scenario", default="thesis", help="preset or TOML file")
    p.add_argument("--runs", type=int, default=1000, help="Monte Carlo runs (0: skip)")
    p.add_argument("--seed", type=int, default=1, help="seed of the states and the noise")
    p.add_argument(
        "--radii",
        type=float,
        nargs="+",
        default=[1.0, 10.0, 50.0],
        help="distances of alternative starts for d(r) [m]",
    )
    p.add_argument(
        "--random-states", type=int, default=1000, help="random states of the Lie rank check"
    )
    args = p.parse_args(argv)
    if args.runs == 1 or args.runs < 0:
        p.error("--runs must be 0 or ≥ 2")
    return exit_code(lambda: report_on(args))


def flyable(scenario: Scenario) -> tuple[dict, dict[str, str]]:
    """The families that can fly ``scenario`` (name → trajectory), and why each other cannot.

    Raises
    ------
    PlanningError
        None of them can.
    """
    trajs, skipped = {}, {}
    for f in FAMILIES:
        try:
            trajs[f] = make_family(f, scenario)[0]
        except PlanningError as exc:
            skipped[f] = str(exc)
    if not trajs:
        raise PlanningError(
            f"{scenario.source}: no family can fly the scenario: " + "; ".join(skipped.values())
        )
    return trajs, skipped


def report_on(args: argparse.Namespace) -> int:
    """The report of ``main``'s arguments; the known errors propagate (one line, exit 2)."""
    scenario = load_scenario(args.scenario)
    trajs, skipped = flyable(scenario)
    for f, why in skipped.items():
        print(f"skipped {f}: {why}")

    lin = ob.linear_observability()
    report: dict = {
        "scenario": scenario.name,
        "noise": dataclasses.asdict(scenario.noise),
        "linear_1d": {"rank": lin.rank, "n": lin.n, "null_space": lin.null_space.T.tolist()},
        "team": team_summary(scenario, trajs),
        "radii_m": args.radii,
        "skipped": skipped,
    }
    # the thesis comparison (§3.3) needs the pair and all four families
    pair = scenario.n_vehicles == 2 and not scenario.beacons and not skipped and scenario.is_planar
    if pair:
        report["lie"] = lie_summary(trajs, np.random.default_rng(args.seed), args.random_states)
        report["gramian"] = {
            m: {f: gramian_entry(t, scenario, m, args.radii) for f, t in trajs.items()}
            for m in ob.MEASUREMENTS
        }
    if pair and args.runs:
        report["monte_carlo"] = {
            "+".join(meas): {
                f: monte_carlo(t, scenario, meas, args.runs, args.seed) for f, t in trajs.items()
            }
            for meas in (("range",), ("range", "bearing"))
        }
        report["paired_vs_sine_inphase"] = {
            meas: paired_differences(mc) for meas, mc in report["monte_carlo"].items()
        }
    if pair:
        report["verdicts"] = verdicts(
            {"range": report["gramian"]["range"], "monte_carlo": report.get("monte_carlo")},
            args.radii,
            args.runs,
        )
        print_tables(report, args.radii, args.runs)
    print_team(report["team"])

    args.out.mkdir(parents=True, exist_ok=True)
    written = [args.out / "observability.json"]
    if pair:
        plot(report, trajs, args.out / "gramian_spectra.png")
        written.insert(0, args.out / "gramian_spectra.png")
    written[-1].write_text(json.dumps(_jsonable(report), indent=2))
    print(f"\nwrote {' and '.join(map(str, written))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
