"""Reproduce thesis chapter 4 in one command: Tables 4.1 and 4.2 side by side, every figure type.

Usage::

    coopnav reproduce --out DIR [--runs N] [--seeds K] [--time-limit S] [--quiet]

Every row of thesis Tables 4.1 and 4.2 is run and set beside the thesis's number
(its "mean ± value" columns are the mean and the variance of the final position
error over the Monte Carlo runs [m, m²]; ours are averaged over the two
vehicles):

* the sinusoid rows, all four wavelength pairs (615.38/666.67, 1600/1142.86,
  800/1142.86, 2000/1600 m; in phase and out of phase at the pair's first
  wavelength, "different" at the pair), each twice: with the amplitudes solved so
  that both vehicles arrive at the 140 s deadline (the families' default), and
  with the thesis's listed amplitudes flown at speed (``[planners.<family>]
  amplitudes``), arriving when they arrive.  A plan that arrives after the
  horizon is rejected by the planner registry (``checked_result``); here it is
  evaluated anyway and its row says by how much it is late;
* the straight rows (same heading: ``thesis`` preset; different heading:
  ``thesis-heading``, §4.5);
* the thesis's three RRT rows beside ``rrt``, ``rrt-iterative`` and
  ``rrt-cost``, each planned for seeds 1..K with ``--time-limit`` seconds (the
  Monte Carlo noise seed is the plan seed), median and spread over the seeds;
  and again with the thesis's arrival time (170, 159, 149 s, §4.8–4.10) as the
  horizon, since the thesis's sampled paths did not keep the 140 s deadline.

For each case the report gives the evidence a disagreement is explained by: the
arrival time, the amplitudes flown, and the split of the final error into the
pair's common mode and relative error (``formation_error``, with dead
reckoning's for comparison).  For a pair, e₁,₂ = c ∓ r/2, so the RMS final error
obeys RMS² = common² + relative²/4 exactly; a thesis row whose RMS
√(mean² + var) is below our common-mode RMS cannot be reached by any
inter-vehicle measurement, which sees only r.

Writes ``DIR/report.md``, ``DIR/reproduction.json`` and the figures of chapter 4
(``fig_<case>_paths.png``, ``_paths_xt.png``, ``_errors.png``,
``_final_error_hist.png``, ``_tree.png`` for the tree planners,
``boxplot_types.png`` as Fig. 4.16 and ``boxplot_rows.png`` over every row),
as one output set (:mod:`planner.app.output`).  The run time is printed and
written into the report.  Exit codes: 0 done, 2 bad input (one line on stderr),
130 interrupted.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from planner import registry
from planner.app.cli import (
    EXIT_OK,
    OneLineParser,
    exit_code,
    positive_float,
    positive_int,
)
from planner.app.output import OutputSet
from planner.problem.scenario import Scenario, load_scenario
from planner.registry import PlanningError, PlanResult

#: A mean more than 2 SE from the thesis's but within this fraction of it is "close" (the
#: tolerance σω was calibrated to on the straight row, docs/model.md "Assumptions we chose").
AGREE_RTOL = 0.10
#: Monte Carlo runs behind every thesis number (thesis §4.1).
THESIS_RUNS = 1000
#: Seed of the family rows' Monte Carlo noise (docs/results/thesis.md, Table 4.1, uses seed 1).
FAMILY_SEED = 1

# Variants of a case.
DEADLINE, THESIS_AMPLITUDES, AS_IS = "deadline", "thesis amplitudes", ""
SEEDS, THESIS_HORIZON = "seeds", "thesis horizon"


@dataclass(frozen=True)
class ThesisRow:
    """One row of thesis Table 4.1 or 4.2 and how we run it.

    Attributes
    ----------
    key : str
        Unique slug (file names, JSON).
    tables : tuple of str
        The tables listing it, ``("4.1",)``, ``("4.2",)`` or both.
    motion, transition : str
        The thesis's "Vehicle Motion" and "Transition" columns.
    mean, var : float
        The thesis's "Mean Error" column, mean ± variance [m, m²].
    planner : str
        Our registered planner for the row.
    scenario : str
        Preset.
    wavelengths, amplitudes : tuple of float
        The thesis's "Frequency" (a wavelength [m]) and "Amplitude" [m] columns,
        one per vehicle; empty for non-sinusoid rows.
    figures : str
        Thesis figure numbers this row's figure set reproduces ("" for none).
    label : str
        Short label for the boxplot of trajectory types.
    note : str
        What the thesis text says about the row, where it differs from the table.
    arrival : float
        The thesis's arrival time for a sampling-planner row [s] (§4.8–4.10), past
        our 140 s deadline: the row is also run with it as the horizon.
    """

    key: str
    tables: tuple[str, ...]
    motion: str
    transition: str
    mean: float
    var: float
    planner: str
    scenario: str = "thesis"
    wavelengths: tuple[float, ...] = ()
    amplitudes: tuple[float, ...] = ()
    figures: str = ""
    label: str = ""
    note: str = ""
    arrival: float = 0.0

    @property
    def sinusoid(self) -> bool:
        """A sinusoid row (run with solved and with the thesis's amplitudes)."""
        return bool(self.wavelengths)

    @property
    def tree(self) -> bool:
        """A sampling-planner row (run over seeds)."""
        return self.planner.startswith("rrt")

    @property
    def thesis_rms(self) -> float:
        """RMS final error the thesis's mean and variance imply, √(mean² + var) [m]."""
        return math.sqrt(self.mean**2 + self.var)


def _sine(key, table, transition, planner, wl, amp, mean, var, **kw) -> ThesisRow:
    return ThesisRow(
        key,
        (table,),
        "Sinusoidal",
        transition,
        mean,
        var,
        planner,
        wavelengths=wl,
        amplitudes=amp,
        **kw,
    )


#: Every row of thesis Tables 4.1 and 4.2, in the thesis's order (the straight and
#: RRT rows are listed in both tables with the same numbers: one row each here).
THESIS_ROWS: tuple[ThesisRow, ...] = (
    _sine("inphase-615", "4.1", "In phase", "sine-inphase", (615.38,) * 2, (41.2,) * 2,
          15.51, 143.61, figures="4.4–4.6", label="in phase"),
    _sine("outphase-615", "4.1", "Out phase", "sine-outphase", (615.38,) * 2, (41.2,) * 2,
          14.8, 129.02, figures="4.7–4.9", label="out of phase"),
    _sine("diff-615-667", "4.1", "Different", "sine-diff", (615.38, 666.67), (40.6, 44.65),
          2.974, 4.86, figures="4.13–4.15", label="different λ",
          note="§4.6 and §5.1 give 3.38 m for this case"),
    _sine("inphase-1600", "4.1", "In phase", "sine-inphase", (1600.0,) * 2, (113.5,) * 2,
          15.12, 128.25),
    _sine("outphase-1600", "4.1", "Out phase", "sine-outphase", (1600.0,) * 2, (113.5,) * 2,
          14.82, 127.29),
    _sine("diff-1600-1143", "4.1", "Different", "sine-diff", (1600.0, 1142.86), (112.0, 79.6),
          3.33, 6.51),
    _sine("inphase-800", "4.2", "In phase", "sine-inphase", (800.0,) * 2, (54.8,) * 2,
          15.59, 143.43),
    _sine("outphase-800", "4.2", "Out phase", "sine-outphase", (800.0,) * 2, (54.8,) * 2,
          15.37, 136.59),
    _sine("diff-800-1143", "4.2", "Different", "sine-diff", (800.0, 1142.86), (54.8, 79.06),
          2.67, 3.97),
    _sine("inphase-2000", "4.2", "In phase", "sine-inphase", (2000.0,) * 2, (140.0,) * 2,
          14.61, 124.01),
    _sine("outphase-2000", "4.2", "Out phase", "sine-outphase", (2000.0,) * 2, (140.0,) * 2,
          12.58, 95.32),
    _sine("diff-2000-1600", "4.2", "Different", "sine-diff", (2000.0, 1600.0), (142.1, 112.1),
          3.84, 8.26),
    ThesisRow("straight", ("4.1", "4.2"), "Straight line", "Same heading", 15.38, 137.39,
              "straight", figures="4.1–4.3", label="straight"),
    ThesisRow("straight-heading", ("4.1", "4.2"), "Straight line", "Different heading", 14.9,
              132.49, "straight", scenario="thesis-heading", figures="4.10–4.12",
              label="straight, heading"),
    ThesisRow("rrt", ("4.1", "4.2"), "RRT", "Random", 5.57, 63.92, "rrt", figures="4.17–4.19",
              label="RRT", note="§4.8: RRT, arrives in about 170 s", arrival=170.0),
    ThesisRow("rrt-iterative", ("4.1", "4.2"), "RRT", "Random", 21.36, 498.63, "rrt-iterative",
              figures="4.20–4.22", label="iterative",
              note="§4.9: iterative sampling (21.36 / 21.51 m), arrives in about 159 s",
              arrival=159.0),
    ThesisRow("rrt-cost", ("4.1", "4.2"), "Iterative Sampling", "Random", 13.14, 339.97,
              "rrt-cost", figures="4.23–4.25", label="cost RRT",
              note="§4.10: RRT with the cost function, arrives in about 149 s",
              arrival=149.0),
)  # fmt: skip


@dataclass(frozen=True)
class Case:
    """One thing we run for a row: a variant of it (see :func:`cases`)."""

    row: ThesisRow
    variant: str

    @property
    def key(self) -> str:
        """Unique slug of the case."""
        suffix = {DEADLINE: "-solved", THESIS_AMPLITUDES: "-thesisA",
                  THESIS_HORIZON: f"-{self.row.arrival:g}s"}.get(self.variant, "")  # fmt: skip
        return self.row.key + suffix

    @property
    def figured(self) -> bool:
        """Whether the figure set is drawn: the thesis's own runs of its figured rows."""
        return bool(self.row.figures) and self.variant in (THESIS_AMPLITUDES, AS_IS, SEEDS)


def cases(rows: tuple[ThesisRow, ...] | None = None) -> list[Case]:
    """The cases of ``rows`` (default :data:`THESIS_ROWS`).

    A sinusoid twice (amplitudes solved for the deadline, the thesis's amplitudes);
    a sampling planner over seeds twice (our 140 s deadline, the thesis's arrival
    as the horizon); a straight row once.
    """
    out = []
    rows = THESIS_ROWS if rows is None else rows
    for row in rows:
        if row.sinusoid:
            out += [Case(row, DEADLINE), Case(row, THESIS_AMPLITUDES)]
        else:
            out += [Case(row, SEEDS), Case(row, THESIS_HORIZON)] if row.tree else [Case(row, AS_IS)]
    return out


def case_scenario(case: Case) -> Scenario:
    """The preset of ``case``: its ``[planners.<family>]`` table, or the thesis's horizon."""
    scenario = load_scenario(case.row.scenario)
    if case.variant == THESIS_HORIZON:
        return dataclasses.replace(scenario, horizon=case.row.arrival)
    if not case.row.sinusoid:
        return scenario
    table: dict[str, Any] = {"wavelengths": list(case.row.wavelengths)}
    if case.variant == THESIS_AMPLITUDES:
        table["amplitudes"] = list(case.row.amplitudes)
    return dataclasses.replace(scenario, planners={case.row.planner: table})


# --------------------------------------------------------------------------- measuring


def measure_plan(
    case: Case, scenario: Scenario, seed: int, runs: int, time_limit: float, keep: int
) -> tuple[dict[str, Any], Any, Any]:
    """Plan ``case`` with ``seed`` and evaluate the plan: (measured numbers, plan, evaluation).

    A family's plan that the registry rejects (arriving after the horizon, or two
    sinusoids closer than ``min_separation``) is evaluated anyway, with
    ``solved`` False and its ``violations`` (``late_s`` > 0 says how late); a tree
    planner that finds no plan gives ``{"evaluated": False, ...}``.
    """
    from planner.evaluation.montecarlo import evaluate
    from planner.families import make_family

    try:
        result = registry.get(case.row.planner)(scenario, seed=seed, time_limit=time_limit)
    except PlanningError as exc:
        if case.row.tree:
            raise
        # A family whose one shape breaks the scenario (two sinusoids closer than
        # min_separation): the shape as flown, evaluated anyway and labelled.
        traj, info = make_family(case.row.planner, scenario)
        result = PlanResult(traj, False, 0.0, {**info, "violations": [str(exc)]})
    traj = result.trajectory
    base: dict[str, Any] = {
        "seed": seed,
        "solved": bool(result.solved),
        "violations": list(result.info.get("violations", [])),
        "planning_time_s": result.planning_time_s,
    }
    if traj is None or (case.row.tree and not result.solved):  # a family is evaluated anyway
        return {**base, "evaluated": False}, result, None
    ev = evaluate(traj, scenario, runs=runs, seed=seed, keep=keep)
    m = ev.metrics
    fe, dr, form = m["final_error"], m["dead_reckoning_final_error"], m["formation_error"]
    arrival = list(m["arrival_time_s"])
    return (
        {
            **base,
            "evaluated": True,
            "mean": float(np.mean([e["mean"] for e in fe])),
            "var": float(np.mean([e["var"] for e in fe])),
            "rms": float(np.sqrt(np.mean([e["rmse"] ** 2 for e in fe]))),
            "mean_per_vehicle": [e["mean"] for e in fe],
            "dead_reckoning_mean": float(np.mean([e["mean"] for e in dr])),
            "predicted_rmse": float(np.mean(m["predicted_final_rmse"])),
            "common_rmse": form["common_rmse"],  # [EKF, dead reckoning]
            "relative_rmse": form["relative_rmse"],
            "arrival_time_s": arrival,
            "deadline_met": bool(m["deadline_met"]),
            "late_s": max(0.0, max(arrival) - scenario.horizon),
            "amplitudes": list(result.info.get("amplitudes", [])),
            "anees": m["anees"]["full"],
        },
        result,
        ev,
    )


def summarize_seeds(per_seed: list[dict[str, Any]]) -> dict[str, Any]:
    """Median over the evaluated seeds of each number, and the spread of the mean."""
    done = [p for p in per_seed if p["evaluated"]]
    out: dict[str, Any] = {"seeds": len(per_seed), "solved": sum(p["solved"] for p in per_seed)}
    out["evaluated"] = bool(done)
    if not done:
        return out

    def med(key: str, index: int | None = None) -> float:
        vals = [p[key] if index is None else p[key][index] for p in done]
        return float(np.median(vals))

    for key in (
        "mean",
        "var",
        "rms",
        "dead_reckoning_mean",
        "predicted_rmse",
        "late_s",
        "planning_time_s",
    ):
        out[key] = med(key)
    for key in ("common_rmse", "relative_rmse"):
        out[key] = [med(key, 0), med(key, 1)]
    out["arrival_time_s"] = [
        med("arrival_time_s", i) for i in range(len(done[0]["arrival_time_s"]))
    ]
    out["mean_range"] = [min(p["mean"] for p in done), max(p["mean"] for p in done)]
    out["var_range"] = [min(p["var"] for p in done), max(p["var"] for p in done)]
    out["deadline_met"] = all(p["deadline_met"] for p in done)
    out["amplitudes"] = []
    return out


def median_seed(per_seed: list[dict[str, Any]]) -> int | None:
    """Index of the evaluated seed whose mean is the (lower) median, for the figures."""
    done = sorted((p["mean"], i) for i, p in enumerate(per_seed) if p["evaluated"])
    return done[(len(done) - 1) // 2][1] if done else None


def verdict(row: ThesisRow, mean: float, var: float, runs: int) -> str:
    """Our mean against the thesis's, in Monte Carlo standard errors of the difference.

    ``agrees within 2 SE (+1.3 SE)`` when the two means differ by at most two
    standard errors (:func:`z_score`: ours of ``runs`` runs, the thesis's of
    :data:`THESIS_RUNS`); otherwise the relative difference and its size in SE,
    ``+100% (+41.2 SE)``, with ``close:`` in front when it is within
    :data:`AGREE_RTOL` (significant, but small).
    """
    z = z_score(row, {"mean": mean, "var": var}, runs)
    if abs(z) <= 2:
        return f"agrees within 2 SE ({z:+.1f} SE)"
    rel = (mean - row.mean) / row.mean
    close = "close: " if abs(rel) <= AGREE_RTOL else ""
    return f"{close}{rel:+.0%} ({z:+.1f} SE)"


def agrees(text: str) -> bool:
    """Whether a :func:`verdict` says the means agree."""
    return text.startswith("agrees")


def _percent(fraction: float) -> str:
    """``12%``; a fraction that rounds to zero is ``0%``, never ``-0%``."""
    return f"{fraction:.0%}".replace("-0%", "0%")


def z_score(row: ThesisRow, m: dict[str, Any], runs: int) -> float:
    """(ours − thesis) in standard errors of the difference of the two means.

    The standard error of a mean of n runs is √(var / n); the thesis ran 1000.
    """
    se = math.sqrt(m["var"] / runs + row.var / THESIS_RUNS)
    return (m["mean"] - row.mean) / se if se > 0 else math.inf


def explain(row: ThesisRow, m: dict[str, Any], horizon: float, runs: int) -> str:
    """Why our measurement ``m`` of ``row`` differs from the thesis, from the numbers measured."""
    if not m.get("evaluated"):
        return "no plan was found for any seed"
    common, common_dr = m["common_rmse"]
    rel_ekf, rel_dr = m["relative_rmse"]
    parts = []
    z = z_score(row, m, runs)
    if abs(z) < 2:
        parts.append(
            f"{z:+.1f} standard errors from the thesis's mean at {runs} runs: not a "
            "significant difference"
        )
    if row.thesis_rms < common:
        removed = (common_dr - common) / common_dr
        need = (common_dr - row.thesis_rms) / common_dr
        parts.append(
            f"below the common-mode limit (above): the thesis's RMS {row.thesis_rms:.2f} m is "
            f"under our common-mode RMS alone, {common:.2f} m (ours {m['rms']:.2f}² = "
            f"{common:.2f}² + {rel_ekf:.2f}²/4; relative {rel_dr:.2f} → {rel_ekf:.2f} m); the "
            f"EKF removes {_percent(removed)} of dead reckoning's {common_dr:.2f} m common mode, "
            f"the thesis's number needs {_percent(need)}"
        )
    elif row.thesis_rms > math.hypot(common_dr, rel_dr / 2):
        parts.append(
            f"ours is {row.mean - m['mean']:.2f} m lower. The thesis's RMS √(mean²+var) = "
            f"{row.thesis_rms:.2f} m is above even our dead reckoning's on this path "
            f"({math.hypot(common_dr, rel_dr / 2):.2f} m = √({common_dr:.2f}² + "
            f"{rel_dr:.2f}²/4), no range at all), and its standard deviation "
            f"{math.sqrt(row.var):.1f} m is {math.sqrt(row.var / m['var']):.1f}× ours "
            f"({math.sqrt(max(m.get('var_range', [m['var']]))):.1f} m at most over our seeds): "
            "the thesis's filter did worse on its path than odometry alone does in our model; "
            f"our common mode is {common:.2f} m, {_percent((common_dr - common) / common_dr)} "
            "below dead reckoning's"
        )
    elif m["mean"] > row.mean:
        parts.append(
            f"ours is {m['mean'] - row.mean:.2f} m higher; {common / m['rms']:.0%} of our RMS is "
            f"the common mode ({common:.2f} m, dead reckoning {common_dr:.2f} m)"
        )
    else:
        parts.append(
            f"ours is {row.mean - m['mean']:.2f} m lower; our common mode is {common:.2f} m "
            f"(dead reckoning {common_dr:.2f} m, {_percent((common_dr - common) / common_dr)} "
            "removed), "
            f"relative {rel_ekf:.2f} m"
        )
    late = max(m["arrival_time_s"])
    broken = [v for v in m.get("violations", []) if "after the" not in v]
    if broken:
        parts.append(
            "not a valid plan in our scenario, evaluated anyway (the model has no "
            "collisions): " + "; ".join(broken)
        )
    if m.get("late_s", 0.0) > 0:
        parts.append(
            f"arrives at {late:.1f} s, {m['late_s']:.1f} s after the {horizon:g} s "
            "horizon (deadline missed, evaluated anyway)"
        )
    if row.tree:
        lo, hi = m["mean_range"]
        if horizon == row.arrival:
            flown = (f"flown with the thesis's arrival as the horizon, {horizon:g} s (median "
                     f"arrival {late:.1f} s; {row.note})")  # fmt: skip
        else:
            flown = (f"our plans keep the {horizon:g} s deadline (median arrival {late:.1f} s) "
                     f"where the thesis's did not ({row.note})")  # fmt: skip
        parts.append(f"{flown}; over our {m['solved']} seeds the mean ranges {lo:.2f}–{hi:.2f} "
                     "m, the thesis ran one random plan")  # fmt: skip
    return "; ".join(parts)


def findings(records: list[dict[str, Any]]) -> list[str]:
    """Summary lines computed from every case: what the two amplitude variants and rows show."""
    by = {(r["row"], r["variant"]): r["measured"] for r in records}
    out = []
    pairs = [
        (by.get((row.key, DEADLINE)), by.get((row.key, THESIS_AMPLITUDES)), row)
        for row in THESIS_ROWS
        if row.sinusoid
    ]
    pairs = [(a, b, row) for a, b, row in pairs if a and b and a["evaluated"] and b["evaluated"]]
    if pairs:
        delta = max(abs(a["mean"] - b["mean"]) for a, b, _ in pairs)
        ratios = [
            1 - g / w
            for a, b, _ in pairs
            for w, g in zip(a["amplitudes"], b["amplitudes"], strict=True)
        ]
        early = [max(a["arrival_time_s"]) - max(b["arrival_time_s"]) for a, b, _ in pairs]
        late = sum(b["late_s"] > 0 for _, b, _ in pairs)
        out.append(
            f"**Amplitudes.** The thesis's listed amplitudes are {_percent(min(ratios))}–"
            f"{_percent(max(ratios))} below the ones solved for the deadline; flown at speed "
            f"they arrive {min(early):.1f}–{max(early):.1f} s before the solved ones, which "
            f"arrive at the deadline ({late} of {len(pairs)} late). Between the two variants "
            f"the mean moves by at most {delta:.2f} m over the {len(pairs)} sinusoid rows."
        )
    diff = [
        (by.get((row.key, v)), row)
        for row in THESIS_ROWS
        if row.transition == "Different"
        for v in (DEADLINE, THESIS_AMPLITUDES)
    ]
    diff = [(m, row) for m, row in diff if m and m["evaluated"]]
    if diff:
        means = [m["mean"] for m, _ in diff]
        commons = [m["common_rmse"][0] for m, _ in diff]
        thesis = [row.mean for _, row in diff]
        rms = [row.thesis_rms for _, row in diff]
        out.append(
            f"**Different wavelengths.** Ours {min(means):.2f}–{max(means):.2f} m over the "
            f"{len(diff)} cases (pairs × amplitude variants), the thesis {min(thesis):g}–"
            f"{max(thesis):g} m. Our common-mode RMS alone is {min(commons):.2f}–"
            f"{max(commons):.2f} m in these cases; the thesis's RMS √(mean²+var) is "
            f"{min(rms):.2f}–{max(rms):.2f} m."
        )
    longer = []
    for row in THESIS_ROWS:
        a, b = by.get((row.key, SEEDS)), by.get((row.key, THESIS_HORIZON))
        if row.tree and a and b and a["evaluated"] and b["evaluated"]:
            longer.append(
                f"`{row.planner}` {a['mean']:.2f} m (arrival {max(a['arrival_time_s']):.1f} s) → "
                f"{b['mean']:.2f} m ({max(b['arrival_time_s']):.1f} s, horizon {row.arrival:g} s; "
                f"common mode {a['common_rmse'][0]:.2f} → {b['common_rmse'][0]:.2f} m, dead "
                f"reckoning's {a['common_rmse'][1]:.2f} → {b['common_rmse'][1]:.2f} m), thesis "
                f"{row.mean:g} m"
            )
    if longer:
        out.append(
            "**Sampling planners given the thesis's flight time** (its RRT paths arrive at "
            "170, 159 and 149 s, past the 140 s deadline ours keep; median over seeds): "
            + "; ".join(longer)
            + "."
        )
    same = []
    for row in THESIS_ROWS:
        if row.transition == "In phase":
            twin = next(
                r
                for r in THESIS_ROWS
                if r.transition == "Out phase" and r.wavelengths == row.wavelengths
            )
            a, b = by.get((row.key, THESIS_AMPLITUDES)), by.get((twin.key, THESIS_AMPLITUDES))
            if a and b and a["evaluated"] and b["evaluated"]:
                same.append(
                    f"{row.wavelengths[0]:g} m: ours {a['mean'] - b['mean']:+.2f}, "
                    f"thesis {row.mean - twin.mean:+.2f}"
                )
    if same:
        out.append(
            "**In phase − out of phase** (mean, thesis amplitudes): "
            + "; ".join(same)
            + ". Out of phase leaves the common mode at dead reckoning's when the two "
            "drifts are mirror images (the common-mode limit above)."
        )
    return out


# --------------------------------------------------------------------------- running


def run_case(
    case: Case, runs: int, seeds: int, time_limit: float, out: Path | None
) -> tuple[dict[str, Any], np.ndarray | None]:
    """Measure ``case`` (and draw its figure set into ``out`` when it is figured).

    Returns the case's JSON record and the final errors (runs, 2) of its figured
    plan (the median seed for tree planners), for the boxplots.
    """
    scenario = case_scenario(case)
    keep = 1 if (case.figured and out is not None) else 0
    over_seeds = case.variant in (SEEDS, THESIS_HORIZON)
    seed_list = list(range(1, seeds + 1)) if over_seeds else [FAMILY_SEED]
    per_seed, plans, evals = [], [], []
    for seed in seed_list:
        m, plan, ev = measure_plan(case, scenario, seed, runs, time_limit, keep)
        per_seed.append(m)
        plans.append(plan)
        evals.append(ev)
    if over_seeds:
        summary = summarize_seeds(per_seed)
        pick = median_seed(per_seed)
    else:
        summary, pick = dict(per_seed[0]), 0 if per_seed[0]["evaluated"] else None
    record = {
        "key": case.key,
        "row": case.row.key,
        "variant": case.variant,
        "planner": case.row.planner,
        "scenario": scenario.name,
        "thesis": {"mean": case.row.mean, "var": case.row.var, "rms": case.row.thesis_rms},
        "measured": summary,
        "per_seed": per_seed if over_seeds else [],
        "verdict": (
            verdict(case.row, summary["mean"], summary["var"], runs)
            if summary["evaluated"]
            else "no plan"
        ),
        "explanation": "",
        "figures": [],
    }
    if not agrees(record["verdict"]) or summary.get("violations"):
        record["explanation"] = explain(case.row, summary, scenario.horizon, runs)
    errors = None
    if pick is not None:
        errors = evals[pick].result.final_error()
        if keep and out is not None:
            from planner.app.figures import save_figures

            label = f"{case.row.label} ({case.variant or case.row.planner})"
            if over_seeds:
                label = f"{case.row.label}: {case.row.planner}, seed {seed_list[pick]}"
            files = save_figures(
                out,
                evals[pick],
                plans[pick].trajectory,
                scenario,
                plans[pick].info,
                prefix=f"fig_{case.key}_",
                label=label,
            )
            record["figures"] = [p.name for p in files]
    return record, errors


def run_all(
    all_cases: list[Case],
    runs: int,
    seeds: int,
    time_limit: float,
    out: Path | None,
    progress: bool = False,
) -> tuple[list[dict[str, Any]], dict[str, np.ndarray]]:
    """:func:`run_case` for every case, with a progress bar on stderr."""
    from tqdm import tqdm

    records, errors = [], {}
    for case in tqdm(
        all_cases, desc="reproducing", unit="case", disable=not progress, file=sys.stderr
    ):
        record, err = run_case(case, runs, seeds, time_limit, out)
        records.append(record)
        if err is not None:
            errors[case.key] = err
    return records, errors


def save_boxplots(
    out: Path, all_cases: list[Case], errors: dict[str, np.ndarray], runs: int
) -> list[str]:
    """Fig. 4.16 over the chapter's trajectory types, and one boxplot over every case."""
    from planner.app.figures import save_error_boxplot

    written = []
    types = [c for c in all_cases if c.figured and c.key in errors]
    if types:
        title = f"final position error, both vehicles, {runs} runs (thesis Fig. 4.16)"
        path = save_error_boxplot(
            out / "boxplot_types.png",
            [errors[c.key] for c in types],
            [c.row.label for c in types],
            title,
        )
        written.append(path.name)
    every = [c for c in all_cases if c.key in errors]
    if every:
        title = (
            "final position error of every case (-solved: amplitudes solved for the "
            "deadline; -thesisA: the thesis's)"
        )
        path = save_error_boxplot(
            out / "boxplot_rows.png", [errors[c.key] for c in every], [c.key for c in every], title
        )
        written.append(path.name)
    return written


# --------------------------------------------------------------------------- the report


def _pm(mean: float, var: float) -> str:
    return f"{mean:.2f} ± {var:.1f}"


def _pair(values: list[float] | tuple[float, ...], fmt: str = ".1f") -> str:
    return " / ".join(format(v, fmt) for v in values) if values else "–"


def _measured_cell(rec: dict[str, Any] | None) -> str:
    if rec is None:
        return "–"
    m = rec["measured"]
    if not m["evaluated"]:
        return "no plan"
    cell = _pm(m["mean"], m["var"])
    if m.get("late_s", 0.0) > 0:
        cell += f" (late {m['late_s']:.1f} s)"
    elif not m["solved"] and m.get("violations"):
        cell += " (invalid plan†)"
    return cell


def _seeds_cell(row: ThesisRow, rec: dict[str, Any] | None) -> str:
    """A tree planner's median over seeds, with the number solved and the spread of the mean."""
    if rec is None:
        return "–"
    m = rec["measured"]
    cell = f"`{row.planner}`: {_measured_cell(rec)}"
    if m["evaluated"]:
        lo, hi = m["mean_range"]
        cell += f" (median of {m['solved']}/{m['seeds']} seeds; mean {lo:.2f}–{hi:.2f})"
    return cell


def table_markdown(table: str, records: list[dict[str, Any]]) -> str:
    """Thesis Table ``table``'s family rows beside ours: one line per thesis row.

    Seven columns, each meaning one thing; the amplitudes we solved and every
    arrival are in the evidence table, the sampling rows in :func:`sampling_markdown`.
    """
    by = {(r["row"], r["variant"]): r for r in records}
    head = (
        "| motion | transition | λ1 / λ2 [m] | thesis A1 / A2 [m] | thesis mean ± var | "
        "ours, A solved for the deadline | ours, thesis A |"
    )
    lines = [head, "|---|---|---|---|---|---|---|"]
    for row in THESIS_ROWS:
        if table not in row.tables or row.tree:
            continue
        thesis = f"{row.mean:g} ± {row.var:g}"
        if row.sinusoid:
            solved, given = by.get((row.key, DEADLINE)), by.get((row.key, THESIS_AMPLITUDES))
            cells = [row.motion, row.transition, _pair(row.wavelengths, "g"),
                     _pair(row.amplitudes, "g"), thesis, _measured_cell(solved),
                     _measured_cell(given)]  # fmt: skip
        else:
            rec = by.get((row.key, AS_IS))
            cells = [row.motion, f"{row.transition} ({row.scenario})", "–", "–", thesis,
                     _measured_cell(rec), "–"]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def sampling_markdown(records: list[dict[str, Any]]) -> str:
    """The thesis's sampling-planner rows beside ours, with our 140 s deadline and its horizon."""
    by = {(r["row"], r["variant"]): r for r in records}
    lines = [
        "| thesis row | thesis mean ± var | ours, 140 s deadline | ours, the thesis's arrival "
        "as the horizon |",
        "|---|---|---|---|",
    ]
    for row in THESIS_ROWS:
        if not row.tree:
            continue
        recs = [by.get((row.key, SEEDS)), by.get((row.key, THESIS_HORIZON))]
        if all(r is None for r in recs):
            continue
        deadline, horizon = (_seeds_cell(row, r) for r in recs)
        thesis = f"{row.mean:g} ± {row.var:g}"
        lines.append(f"| {row.note} | {thesis} | {deadline} | {horizon} |")
    return "\n".join(lines)


def evidence_markdown(records: list[dict[str, Any]]) -> str:
    """One line per case: what each disagreement is explained with (eight columns)."""
    head = (
        "| case | amplitudes [m] | arrival [s] | mean ± var | RMS ours / thesis [m] | "
        "common-mode RMS EKF / DR [m] | relative RMS EKF / DR [m] | verdict |"
    )
    lines = [head, "|---|---|---|---|---|---|---|---|"]
    for r in records:
        m = r["measured"]
        if not m["evaluated"]:
            lines.append(
                f"| {r['key']} | – | – | no plan | – / {r['thesis']['rms']:.2f} | – | – | no plan |"
            )
            continue
        cells = [
            r["key"],
            _pair(m.get("amplitudes", [])),
            _pair(m["arrival_time_s"]),
            _pm(m["mean"], m["var"]),
            f"{m['rms']:.2f} / {r['thesis']['rms']:.2f}",
            _pair(m["common_rmse"], ".2f"),
            _pair(m["relative_rmse"], ".2f"),
            r["verdict"],
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def figures_markdown(records: list[dict[str, Any]], boxplots: list[str]) -> str:
    """Every figure, embedded, under the case and the thesis figures it reproduces."""
    rows = {r.key: r for r in THESIS_ROWS}
    parts = []
    for r in records:
        if r["figures"]:
            parts.append(f"### {r['key']} (thesis Fig. {rows[r['row']].figures})\n")
            parts += [f"![{r['key']}: {name}]({name})\n" for name in r["figures"]]
    titles = {"boxplot_types.png": "Trajectory types (thesis Fig. 4.16)",
              "boxplot_rows.png": "Every case"}  # fmt: skip
    for name in boxplots:
        parts.append(f"### {titles.get(name, name)}\n\n![{name}]({name})\n")
    return "\n".join(parts)


#: The one explanation of why range-only rows cannot reach some thesis numbers.
COMMON_MODE = (
    "For a pair, RMS² = common² + relative²/4 exactly, where the common mode is "
    "‖(e1 + e2)/2‖ and the relative error ‖e2 − e1‖. The ranges fix the relative "
    "error (about 36 m → 2.5 m). The common mode is a translation of the pair that no "
    "inter-vehicle measurement sees: the EKF lowers it only through the correlation of "
    "the two vehicles' drifts, which is zero when the drifts are alike (the same heading "
    "history, or mirror images). So a thesis row whose RMS √(mean² + var) is below our "
    "common-mode RMS cannot be reached by inter-vehicle measurements at all; the rows "
    "below that say *below the common-mode limit* are such rows."
)


def report_markdown(
    records: list[dict[str, Any]], boxplots: list[str], args: dict[str, Any], seconds: float
) -> str:
    """The whole ``report.md``."""
    from planner.problem.scenario import Noise

    noise = Noise()
    explained = [r for r in records if r["explanation"]]
    lines = [
        "# Thesis chapter 4, reproduced",
        "",
        f"`coopnav reproduce --out {args['out']} --runs {args['runs']} "
        f"--seeds {args['seeds']} --time-limit {args['time_limit']:g}`: "
        f"**{seconds:.0f} s** ({seconds / 60:.1f} min) on this machine.",
        "",
        f"{args['runs']} Monte Carlo runs per case (noise seed {FAMILY_SEED} for the families, "
        f"the plan seed for the tree planners: seeds 1..{args['seeds']}, "
        f"{args['time_limit']:g} s each). Noise: σv = {noise.sigma_speed} m/s, "
        f"σω = {noise.sigma_turn_rate} rad/s, σρ = {noise.sigma_range} m, range only. "
        '"mean ± var" is the thesis\'s convention: the mean and the variance of the final '
        'position error [m, m²], ours averaged over the two vehicles. "agrees within 2 SE": '
        "the two means differ by at most two standard errors of their difference "
        f"(√(var / runs) each, the thesis's of {THESIS_RUNS} runs); otherwise the verdict gives "
        f'the difference in % and in SE ("close:" within {AGREE_RTOL:.0%}). A sinusoid row '
        "is run twice: with the "
        "amplitudes solved so that both vehicles arrive at the 140 s deadline, and with the "
        "thesis's amplitudes flown at 30 m/s, arriving when they arrive (a late arrival is "
        "evaluated anyway and marked late). A sampling-planner row is run with our 140 s "
        "deadline and again with the thesis's arrival time as the horizon.",
        "",
        "## Table 4.1",
        "",
        table_markdown("4.1", records),
        "",
        "## Table 4.2",
        "",
        table_markdown("4.2", records),
        "",
        "## The sampling planners",
        "",
        sampling_markdown(records),
        "",
        "The straight and RRT rows appear in both thesis tables with the same numbers. The "
        'thesis\'s table labels its three sampling rows "RRT, RRT, Iterative Sampling"; its '
        "text (§4.8–4.10) gives RRT 5.57 m (arrival about 170 s), iterative sampling 21.36 m "
        "(159 s) and the RRT with the cost function 13.14 m (149 s): we pair them with `rrt`, "
        "`rrt-iterative` and `rrt-cost` by the text. §4.6 gives 3.38 m for the 615.38/666.67 "
        "different-wavelength case, the table 2.974 m.",
        "",
        "## The common-mode limit",
        "",
        COMMON_MODE,
        "",
        "## Findings",
        "",
        *[f"* {line}" for line in findings(records)],
        "",
        "## Evidence per case",
        "",
        "Common mode and relative error as RMS over the runs, for the EKF and for dead "
        "reckoning on the same noise (`formation_error`); see the common-mode limit above.",
        "",
        evidence_markdown(records),
        "",
        "## Disagreements explained",
        "",
        *[
            f"* **{r['key']}** (thesis {r['thesis']['mean']:g}, ours "
            f"{r['measured'].get('mean', float('nan')):.2f}, {r['verdict']}): {r['explanation']}."
            for r in explained
        ],
        "",
        "## Figures",
        "",
        figures_markdown(records, boxplots),
        "",
    ]
    return "\n".join(lines)


# --------------------------------------------------------------------------- command line


def build_parser(prog: str = "reproduce_thesis.py") -> argparse.ArgumentParser:
    """The command's arguments (one-line errors, exit 2)."""
    p = OneLineParser(
        prog=prog,
        description="Reproduce thesis chapter 4: Tables 4.1 and 4.2 and its figures.",
    )
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--runs", type=positive_int, default=1000, help="Monte Carlo runs per case")
    p.add_argument("--seeds", type=positive_int, default=5, help="seeds of each tree planner")
    p.add_argument(
        "--time-limit",
        type=positive_float,
        default=5.0,
        help="planning time of each tree-planner seed [s]",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def main(argv: list[str] | None = None, prog: str = "reproduce_thesis.py") -> int:
    """Run the reproduction (``coopnav reproduce``); returns the exit code (module docstring)."""
    args = build_parser(prog).parse_args(argv)
    t0 = time.perf_counter()

    def work() -> int:
        from planner.evaluation.montecarlo import check_runs

        check_runs(args.runs, "--runs")
        all_cases = cases()
        with OutputSet.open(args.out) as out:
            records, errors = run_all(
                all_cases,
                args.runs,
                args.seeds,
                args.time_limit,
                out.staging,
                progress=not args.quiet,
            )
            boxplots = save_boxplots(out.staging, all_cases, errors, args.runs)
            seconds = time.perf_counter() - t0
            shown = {
                "out": str(args.out),
                "runs": args.runs,
                "seeds": args.seeds,
                "time_limit": args.time_limit,
            }
            report = report_markdown(records, boxplots, shown, seconds)
            (out.staging / "report.md").write_text(report, encoding="utf-8")
            data = {"arguments": shown, "run_time_s": seconds, "cases": records}
            (out.staging / "reproduction.json").write_text(
                json.dumps(data, indent=1, allow_nan=False), encoding="utf-8"
            )
            out.commit()
        print(
            f"reproduction of thesis chapter 4: {len(records)} cases, {args.runs} runs each, "
            f"in {seconds:.0f} s; wrote {args.out / 'report.md'}"
        )
        return EXIT_OK

    return exit_code(work)


if __name__ == "__main__":
    sys.exit(main())
