"""The MRCLAM results page: measurement sets × registered filters and the smoother."""

from __future__ import annotations

import time

import numpy as np

from estimation import filters
from estimation.datasets import replay


def _final_error(m: dict) -> float:
    """Mean over robots of the final position error [m]."""
    return float(np.mean([r["final_error"] for r in m["robots"]]))


def rows(log, noise: replay.ReplayNoise, step: float, seconds, gate: float, smoother: bool):
    """One row per measurement set × filter (and the smoother after the default filter).

    Every filter row also holds its team RMSE on the smoother's keyframe grid
    (``same_times``), so the smoother's row is compared on the same times.
    """
    from estimation.datasets import smoothing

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
                    "same_times": smoothing.rmse_on_keyframes(res),
                    "final_error": _final_error(m),
                    "dead_reckoning": m["dead_reckoning_team_rmse"],
                    "anees": m["anees"],
                    "anees_state": m["anees_state_coordinates"],
                    "gated": m["gated"],
                    "thinned": m["thinned"],
                    "used": m["measurements_used"],
                    "seconds": sec,
                    "span": float(res.t[-1] - res.t[0]),
                }
            )
            if smoother and name == filters.DEFAULT:
                s = smoothing.smooth_replay(log, res)
                out.append(
                    {
                        "measurements": ms,
                        "estimator": smoothing.NAME,
                        "team_rmse": s["team_rmse"],
                        "same_times": s["team_rmse"],
                        "final_error": float(np.mean(s["final_error"])),
                        "dead_reckoning": m["dead_reckoning_team_rmse"],
                        "anees": None,
                        "final_nees": s["final_nees"],
                        "final_nees_dof": s["final_nees_dof"],
                        "gated": None,
                        "thinned": m["thinned"],
                        "used": s["detections"],
                        "seconds": s["seconds"],
                        "iterations": s["iterations"],
                        "keyframes": s["keyframes"],
                    }
                )
    return out


def _table(rs) -> list[str]:
    lines = [
        "| measurements | estimator | team RMSE [m] | on the 0.5 s keyframes [m] "
        "| final error [m] | dead reckoning [m] | pose ANEES (3 dof) | ANEES in x, y, θ "
        "| gated | thinned | detections used | seconds |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rs:
        if r["anees"] is None:
            anees = f"final poses: {r['final_nees']:.1f} ({r['final_nees_dof']} dof)"
            lines.append(
                f"| {r['measurements']} | {r['estimator']} | | {r['team_rmse']:.3f} "
                f"| {r['final_error']:.3f} | {r['dead_reckoning']:.2f} | {anees} | | Huber "
                f"| {r['thinned']} | {r['used']} | {r['seconds']:.0f} |"
            )
        else:
            lines.append(
                f"| {r['measurements']} | {r['estimator']} | {r['team_rmse']:.3f} "
                f"| {r['same_times']:.3f} | {r['final_error']:.3f} | {r['dead_reckoning']:.2f} "
                f"| {r['anees']:.2f} | {r['anees_state']:.2f} | {r['gated']} | {r['thinned']} "
                f"| {r['used']} | {r['seconds']:.1f} |"
            )
    return lines


def _gaps(rs) -> list[str]:
    """Per measurement set: each filter against the smoother on the same times (the room)."""
    lines = [
        "| measurements | filter | team RMSE on the keyframes [m] | smoother [m] | room [m] "
        "| final error [m] | smoother's [m] | room [m] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for ms in replay.MEASUREMENTS:
        s = [r for r in rs if r["measurements"] == ms and r["anees"] is None]
        if not s:
            continue
        for r in rs:
            if r["measurements"] != ms or r["anees"] is None:
                continue
            lines.append(
                f"| {ms} | {r['estimator']} | {r['same_times']:.3f} | {s[0]['team_rmse']:.3f} "
                f"| {r['same_times'] - s[0]['team_rmse']:+.3f} | {r['final_error']:.3f} "
                f"| {s[0]['final_error']:.3f} | {r['final_error'] - s[0]['final_error']:+.3f} |"
            )
    return lines


def _noise_line(noise: replay.ReplayNoise) -> str:
    every = (
        f"at most one detection of a target by a robot per {noise.detection_interval:g} s"
        if noise.detection_interval > 0
        else "every detection"
    )
    return (
        f"odometry σ {noise.sigma_speed:.3g} m/s and {noise.sigma_turn_rate:.3g} rad/s per "
        f"{noise.dt} s step (white: spectral density σ² Δt), commands scaled by "
        f"{noise.speed_scale:.3f} (speed) and {noise.turn_rate_scale:.3f} (turn rate), camera "
        f"σ {noise.sigma_range:.3g} m and {noise.sigma_bearing:.3g} rad, {every}"
    )


def page(log, sections, step: float, seconds, gate: float, smoother: bool, command: str) -> str:
    """Markdown: one table per ``(title, noise)`` of ``sections`` (and the smoother's room)."""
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
                f"over every {step} s step and robot, and over the smoother's 0.5 s keyframes; "
                "final error: the mean over robots at the last step; ANEES in each filter's own "
                "error coordinates (the InEKF's: invariant), then in (x, y, θ); thinned: "
                "detections left out by the detection interval.",
                "",
            ]
            first = False
        out += [f"## {title}", "", _noise_line(noise) + ".", ""] + _table(rs) + [""]
        if smoother:
            out += [
                "The room a better filter has: each filter against the smoother on the same "
                "times (positive: the smoother is better).",
                "",
            ]
            out += _gaps(rs) + [""]
    out += [
        'Dataset: K. Y. K. Leung, Y. Halpern, T. D. Barfoot, H. H. T. Liu, "The UTIAS '
        'multi-robot cooperative localization and mapping dataset", IJRR 30(8), 2011.',
        "",
    ]
    return "\n".join(out)
