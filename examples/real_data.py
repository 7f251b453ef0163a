"""Real robots through coopnav's filters: the UTIAS MRCLAM datasets.

Three commands::

    python examples/real_data.py DIR [--measurements robots|landmarks|both] [--filter NAME]
                                 [--seconds S] [--noise FILE] [--step DT] --out OUT
    python examples/real_data.py calibrate DIR [--window W] [--no-search] --out noise.toml
    python examples/real_data.py table DIR [--noise FILE] [--smoother] --out PAGE.md

``DIR`` is a dataset folder, its ``.zip`` as the authors distribute it, or a
``.tar.xz``.  The first writes ``OUT/real_data.json`` (team RMSE, dead
reckoning, per-robot RMSE and final error, pose ANEES with its dof, the
measurements used and gated) and ``OUT/real_data.png`` (each robot's path
against the ground truth, its errors and ±3σ against time).  ``calibrate``
measures the noise against the ground truth (:mod:`estimation.datasets.calibrate`),
then searches the detection interval and σ inflations that make the filter
consistent on this log (``--no-search``: the σ as measured), and writes a noise
table that ``--noise`` reads.  ``table`` runs every
measurement set × every registered filter (and the GTSAM smoother with
``--smoother``) and writes the results page.  Bad input: one ``error:`` line,
exit code 2, nothing written.

Dataset: K. Y. K. Leung, Y. Halpern, T. D. Barfoot, H. H. T. Liu, "The UTIAS
multi-robot cooperative localization and mapping dataset", IJRR 30(8), 2011.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from estimation import filters
from estimation.datasets import calibrate, mrclam, replay
from planner.app.output import OutputError, OutputSet
from planner.app.scripts import EXIT_INTERRUPTED
from planner.app.studies import write_new


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2
        raise SystemExit(_fail(message))


def _fail(message: str) -> int:
    print(f"error: {message}", file=sys.stderr)
    return 2


def _replay_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--noise",
        type=Path,
        help="noise table (from `calibrate`); default: uncalibrated, odometry 0.1 m/s and "
        "0.5 rad/s, camera 0.12 m and 0.03 rad",
    )
    p.add_argument("--step", type=float, default=0.02, help="longest prediction step [s]")
    p.add_argument("--seconds", type=float, default=None, help="only the first S seconds")
    p.add_argument("--gate", type=float, default=0.999, help="χ² gate probability (2 dof)")


def _parser(command: str) -> argparse.ArgumentParser:
    p = _Parser(prog=f"real_data.py{'' if command == 'run' else ' ' + command}")
    p.add_argument("dataset", type=Path, help="MRCLAM folder, .zip or .tar.xz")
    if command == "calibrate":
        p.add_argument("--window", type=float, default=10.0, help="odometry window [s]")
        p.add_argument("--dt", type=float, default=0.02, help="step the odometry σ refer to [s]")
        p.add_argument(
            "--no-search",
            action="store_true",
            help="skip the consistency search (detection interval, σ inflations)",
        )
        p.add_argument("--out", type=Path, required=True, help="noise table to write (TOML)")
        return p
    _replay_args(p)
    if command == "table":
        p.add_argument("--smoother", action="store_true", help="add the GTSAM batch smoother")
        p.add_argument("--out", type=Path, required=True, help="results page to write (.md)")
        return p
    p.add_argument("--measurements", choices=replay.MEASUREMENTS, default="both")
    p.add_argument("--filter", default=filters.DEFAULT, help=f"one of {filters.filter_names()}")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    return p


def _write_atomic(target: Path, write) -> None:
    """``write(tmp)`` in a temporary sibling folder, then ``tmp / target.name`` moved onto it."""
    target = target.resolve()
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=target.parent, prefix=f".{target.name}."))
    try:
        write(tmp)
        os.replace(tmp / target.name, target)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _noise(args) -> replay.ReplayNoise:
    return replay.ReplayNoise.read(args.noise) if args.noise else replay.ReplayNoise()


def figure(result: replay.ReplayResult, path: Path) -> None:
    """Each robot: path vs ground truth; x, y errors with ±3σ; heading error with ±3σ."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    N = result.robots
    t = result.t - result.t[0]
    e = replay.pose_errors(result)
    fig, ax = plt.subplots(N, 3, figsize=(14, 2.6 * N), squeeze=False)
    for i in range(N):
        s = 3 * i
        a = ax[i, 0]
        a.plot(result.truth[:, s], result.truth[:, s + 1], "k-", lw=0.8, label="ground truth")
        a.plot(result.est[:, s], result.est[:, s + 1], "C0-", lw=0.8, label=result.filter)
        a.plot(
            result.dead_reckoning[:, s],
            result.dead_reckoning[:, s + 1],
            "C3:",
            lw=0.8,
            label="dead reckoning",
        )
        a.set_aspect("equal", adjustable="datalim")
        a.set_ylabel(f"robot {i + 1}\ny [m]")
        for k, (c, name) in enumerate(((0, "x"), (1, "y"))):
            sd = 3 * np.sqrt(result.cov[:, s + c, s + c])
            ax[i, 1].plot(t, e[:, i, c], f"C{k}-", lw=0.7, label=f"{name} error")
            ax[i, 1].fill_between(t, -sd, sd, color=f"C{k}", alpha=0.15, label=f"±3σ {name}")
        ax[i, 1].set_ylabel("error [m]")
        sd = 3 * np.sqrt(result.cov[:, s + 2, s + 2])
        ax[i, 2].plot(t, e[:, i, 2], "C2-", lw=0.7, label="heading error")
        ax[i, 2].fill_between(t, -sd, sd, color="C2", alpha=0.15, label="±3σ")
        ax[i, 2].set_ylabel("error [rad]")
    ax[0, 0].legend(fontsize=7)
    ax[0, 1].legend(fontsize=7, ncol=2)
    ax[0, 2].legend(fontsize=7)
    ax[-1, 0].set_xlabel("x [m]")
    ax[-1, 1].set_xlabel("time [s]")
    ax[-1, 2].set_xlabel("time [s]")
    fig.suptitle(f"{result.filter}, measurements: {result.measurements}")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def run(args) -> int:
    log = mrclam.load(args.dataset)
    t = time.perf_counter()
    result = replay.replay(
        log, args.measurements, args.filter, _noise(args), args.step, args.seconds, args.gate
    )
    seconds = time.perf_counter() - t
    out = replay.metrics(result)
    out.update(dataset=log.name, unknown_barcodes=log.unknown_barcodes, replay_seconds=seconds)

    with OutputSet.open(args.out) as written:  # locked, written aside, swapped in whole
        write_new(written.staging / "real_data.json", json.dumps(out, indent=2) + "\n")
        figure(result, written.staging / "real_data.png")
        written.commit()
    print(
        f"{log.name} {args.measurements} {args.filter}: team RMSE {out['team_rmse']:.3f} m, "
        f"dead reckoning {out['dead_reckoning_team_rmse']:.3f} m, ANEES {out['anees']:.2f} "
        f"(3 dof), {out['measurements_used']} used, {out['gated']} gated -> {args.out}"
    )
    return 0


def run_calibrate(args) -> int:
    log = mrclam.load(args.dataset)
    noise, report = calibrate.calibrate(log, args.window, args.dt, search=not args.no_search)
    lines = [
        f"Noise of {log.name} measured against its ground truth by",
        f"examples/real_data.py calibrate (odometry window {args.window} s; camera: 1.4826 MAD).",
        "",
        "odometry spectral density q = σ²/window [(m/s)² s, (rad/s)² s] by window:",
    ]
    for w in report["odometry_windows"]:
        lines.append(
            f"  {w['window']:>4} s: q_speed {w['q_speed']:.3g}, q_turn_rate "
            f"{w['q_turn_rate']:.3g} ({w['samples']} windows)"
        )
    for kind, c in report["camera"].items():
        lines.append(
            f"camera, {kind}: σ range {c['sigma_range']:.4f} m, σ bearing "
            f"{c['sigma_bearing']:.4f} rad, {c['detections']} detections, "
            f"{100 * c['outliers_over_0.5m']:.1f} % off by > 0.5 m"
        )
    rho = report["detection_correlation"]
    measured = report["measured"]
    lines += [
        f"consecutive detections of one target < 0.5 s apart: residuals correlate at "
        f"{rho['range']:.2f} (range), {rho['bearing']:.2f} (bearing) over {rho['pairs']} pairs",
        f"as measured: odometry σ {measured.sigma_speed:.4g} m/s, {measured.sigma_turn_rate:.4g} "
        f"rad/s per {measured.dt} s; camera σ {measured.sigma_range:.4g} m, "
        f"{measured.sigma_bearing:.4g} rad",
    ]
    if "consistency" in report:
        rows = report["consistency"]
        good = sorted((r for r in rows if r["consistent"]), key=lambda r: r["rmse"])
        lines += [
            f"consistency search ({len(rows)} settings, {filters.DEFAULT}; consistent: pose "
            f"ANEES within ×{calibrate.CONSISTENT} of its 3 dof on every set, "
            f"{len(good)} settings): interval τ [s], speed σ ×, turn-rate σ ×, camera σ ×, "
            "the most accurate first (geometric mean of the team RMSE):",
        ]
        for r in (good or sorted(rows, key=lambda r: r["score"]))[:8]:
            sets = ", ".join(
                f"{k} {r[k]['team_rmse']:.3f} m ANEES {r[k]['anees']:.2f}" for k in calibrate.SCORED
            )
            k = f"×{r['k_speed']:g}, ×{r['k_turn']:g}, ×{r['k_camera']:g}"
            lines.append(f"  τ {r['interval']:g}, {k}: {sets}")
    text = noise.to_toml("\n".join(lines))

    def write(tmp: Path) -> None:
        (tmp / args.out.name).write_text(text)

    _write_atomic(args.out, write)
    print(text, end="")
    return 0


def run_table(args) -> int:
    from estimation.datasets import table

    log = mrclam.load(args.dataset)
    sections = []
    if args.noise:
        sections.append((f"Noise calibrated from the ground truth (`{args.noise}`)", _noise(args)))
    sections.append(("The uncalibrated reference noise", replay.ReplayNoise()))
    rest = [a if a != str(args.dataset) else args.dataset.name for a in sys.argv[2:]]
    command = "python examples/real_data.py table " + " ".join(rest)
    page = table.page(log, sections, args.step, args.seconds, args.gate, args.smoother, command)

    def write(tmp: Path) -> None:
        (tmp / args.out.name).write_text(page)

    _write_atomic(args.out, write)
    print(page)
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    command = argv[0] if argv and argv[0] in ("calibrate", "table") else "run"
    try:
        args = _parser(command).parse_args(argv[1:] if command != "run" else argv)
        if command != "run" or args.filter in filters.filter_names():
            pass
        else:
            return _fail(
                f"unknown filter {args.filter!r}; expected one of "
                f"{', '.join(filters.filter_names())}"
            )
        return {"run": run, "calibrate": run_calibrate, "table": run_table}[command](args)
    except SystemExit as e:
        return int(e.code or 0)
    except (mrclam.FormatError, ValueError, OSError, OutputError) as e:
        return _fail(str(e))
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
