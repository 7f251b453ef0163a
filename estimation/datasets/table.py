"""The MRCLAM results page: measurement sets × registered filters and the smoother."""

from __future__ import annotations

import time

from estimation import filters
from estimation.datasets import replay


def rows(log, noise: replay.ReplayNoise, step: float, seconds, gate: float, smoother: bool):
    """One row per measurement set × filter (and the smoother after the default filter)."""
    out = []
    for ms in replay.MEASUREMENTS:
        for name in filters.filter_names():
            t = time.perf_counter()
            res = replay.replay(log, ms, name, noise, step, seconds, gate)
            sec = time.perf_counter() - t
            m = replay.metrics(res)
            out.append(
                {
                    "measurements": ms,
                    "estimator": name,
                    "team_rmse": m["team_rmse"],
                    "dead_reckoning": m["dead_reckoning_team_rmse"],
                    "anees": m["anees"],
                    "anees_state": m["anees_state_coordinates"],
                    "gated": m["gated"],
                    "used": m["measurements_used"],
                    "seconds": sec,
                    "span": float(res.t[-1] - res.t[0]),
                }
            )
            if smoother and name == filters.DEFAULT:
                from estimation.datasets import smoothing

                s = smoothing.smooth_replay(log, res)
                out.append(
                    {
                        "measurements": ms,
                        "estimator": "smoother (GTSAM, LM)",
                        "team_rmse": s["team_rmse"],
                        "dead_reckoning": m["dead_reckoning_team_rmse"],
                        "anees": None,
                        "final_nees": s["final_nees"],
                        "final_nees_dof": s["final_nees_dof"],
                        "filter_same_times": s["filter_team_rmse_same_times"],
                        "gated": None,
                        "used": len(res.observations.t),
                        "seconds": s["seconds"],
                        "iterations": s["iterations"],
                        "keyframes": s["keyframes"],
                    }
                )
    return out


def _table(rs) -> list[str]:
    lines = [
        "| measurements | estimator | team RMSE [m] | dead reckoning [m] | pose ANEES (3 dof) "
        "| ANEES in x, y, θ | gated | detections used | seconds |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rs:
        if r["anees"] is None:
            anees = f"final poses: {r['final_nees']:.0f} ({r['final_nees_dof']} dof)"
            extra = f" (ekf on the same 0.5 s times: {r['filter_same_times']:.3f})"
            lines.append(
                f"| {r['measurements']} | {r['estimator']} | {r['team_rmse']:.3f}{extra} "
                f"| {r['dead_reckoning']:.2f} | {anees} | | Huber | all {r['used']} "
                f"| {r['seconds']:.0f} |"
            )
        else:
            lines.append(
                f"| {r['measurements']} | {r['estimator']} | {r['team_rmse']:.3f} "
                f"| {r['dead_reckoning']:.2f} | {r['anees']:.1f} | {r['anees_state']:.1f} "
                f"| {r['gated']} | {r['used']} | {r['seconds']:.1f} |"
            )
    return lines


def _noise_line(noise: replay.ReplayNoise) -> str:
    return (
        f"odometry σ {noise.sigma_speed:.3g} m/s and {noise.sigma_turn_rate:.3g} rad/s per "
        f"{noise.dt} s step (white: spectral density σ² Δt), commands scaled by "
        f"{noise.speed_scale:.3f} (speed) and {noise.turn_rate_scale:.3f} (turn rate), camera "
        f"σ {noise.sigma_range:.3g} m and {noise.sigma_bearing:.3g} rad"
    )


def page(log, sections, step: float, seconds, gate: float, smoother: bool, command: str) -> str:
    """Markdown: one table per ``(title, noise)`` of ``sections``."""
    out = [f"# Real robots: UTIAS MRCLAM ({log.name})", "", f"Written by `{command}`.", ""]
    first = True
    for title, noise in sections:
        rs = rows(log, noise, step, seconds, gate, smoother)
        if first:
            out += [
                f"{log.size} robots, {len(log.landmarks)} landmarks, {rs[0]['span']:.0f} s. Every "
                f"detection at its own stamp, prediction steps ≤ {step} s, commands held between "
                f"their stamps; χ² gate at probability {gate} (2 dof per detection); start from "
                "the ground truth at t0 with σ 0.01 m, 0.01 rad. "
                f"{log.unknown_barcodes} detections of unknown barcodes dropped. Team RMSE: "
                f"over every {step} s step and robot; ANEES in each filter's own error "
                "coordinates (the InEKF's: invariant), then in (x, y, θ).",
                "",
            ]
            first = False
        out += [f"## {title}", "", _noise_line(noise) + ".", ""] + _table(rs) + [""]
    out += [
        'Dataset: K. Y. K. Leung, Y. Halpern, T. D. Barfoot, H. H. T. Liu, "The UTIAS '
        'multi-robot cooperative localization and mapping dataset", IJRR 30(8), 2011.',
        "",
    ]
    return "\n".join(out)
