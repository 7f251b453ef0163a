"""The MRCLAM results page: measurement sets × registered filters (and the smoother)."""

from __future__ import annotations

import time

from estimation import filters
from estimation.datasets import replay


def page(log, noise: replay.ReplayNoise, args, smoother: bool = False, noise_file=None) -> str:
    """Markdown of every measurement set × filter on ``log`` (full span unless ``args.seconds``)."""
    rows = []
    for ms in replay.MEASUREMENTS:
        for name in filters.filter_names():
            t = time.perf_counter()
            res = replay.replay(log, ms, name, noise, args.step, args.seconds, args.gate)
            sec = time.perf_counter() - t
            m = replay.metrics(res)
            rows.append(
                (
                    ms,
                    name,
                    m["team_rmse"],
                    m["dead_reckoning_team_rmse"],
                    f"{m['anees']:.1f}",
                    m["gated"],
                    m["measurements_used"],
                    sec,
                )
            )
            if smoother and name == filters.DEFAULT:
                from estimation.datasets import smoothing

                s = smoothing.smooth_replay(log, res)
                rows.append(
                    (
                        ms,
                        f"smoother (from {name}; same 0.5 s times: {name} "
                        f"{s['filter_team_rmse_same_times']:.3f} m)",
                        s["team_rmse"],
                        m["dead_reckoning_team_rmse"],
                        f"final {s['final_nees']:.0f} ({s['final_nees_dof']} dof)",
                        "Huber",
                        len(res.observations.t),
                        s["seconds"],
                    )
                )
    span = rows and res.t[-1] - res.t[0]
    src = (
        f"`{noise_file}`" if noise_file else "the defaults of `ReplayNoise` (the issue's reference)"
    )
    out = [
        f"# Real robots: UTIAS MRCLAM ({log.name})",
        "",
        "Written by `python examples/real_data.py table DATASET"
        + (f" --noise {noise_file}" if noise_file else "")
        + (" --smoother" if smoother else "")
        + " --out PAGE`.",
        "",
        f"{log.size} robots, {len(log.landmarks)} landmarks, {span:.0f} s; noise from {src}: "
        f"odometry σ {noise.sigma_speed:.3g} m/s and {noise.sigma_turn_rate:.3g} rad/s per "
        f"{noise.dt} s step (white: spectral density σ² Δt), camera σ {noise.sigma_range:.3g} m "
        f"and {noise.sigma_bearing:.3g} rad. Longest prediction step {args.step} s, every "
        f"measurement at its own stamp, χ² gate {args.gate} (2 dof), start from the ground "
        f"truth (σ 0.01 m, 0.01 rad). {log.unknown_barcodes} detections of unknown "
        "barcodes dropped.",
        "",
        "| measurements | estimator | team RMSE [m] | dead reckoning [m] | pose ANEES (3 dof) "
        "| gated | detections | seconds |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for ms, name, rmse, dr, anees, gated, used, sec in rows:
        out.append(
            f"| {ms} | {name} | {rmse:.3f} | {dr:.2f} | {anees} | {gated} | {used} | {sec:.1f} |"
        )
    out += [
        "",
        'Dataset: K. Y. K. Leung, Y. Halpern, T. D. Barfoot, H. H. T. Liu, "The UTIAS '
        'multi-robot cooperative localization and mapping dataset", IJRR 30(8), 2011.',
        "",
    ]
    return "\n".join(out)
