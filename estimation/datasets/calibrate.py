"""Noise of an MRCLAM log measured against its ground truth (robust: median absolute deviation).

Odometry.  Over windows of ``window`` seconds the ground truth's motion is
compared with the integral of the commanded controls (zero-order hold):
``Δs = Δx cos θ̄ + Δy sin θ̄`` and ``Δθ`` against ``∫ v dt`` and ``∫ ω dt``
(``θ̄`` the heading at the window's middle).  The robots do not do what they are
told: on mrclam6 they drive and turn about 7 % less than commanded, so first
the scales ``k_v = Σ Δs ∫v / Σ (∫v)²`` (and ``k_ω``) are fitted, then the
residuals ``δs = Δs − k_v ∫ v dt`` and ``δθ = Δθ − k_ω ∫ ω dt`` measured.
For white control noise of
spectral density ``q`` the variance of either is ``q · window``, so
``q = σ̂² / window`` and the per-step σ at the noise table's step ``dt`` is
``sqrt(q / dt)``.  The commanded controls are not what the wheels did, and their
error is not white: :func:`odometry_windows` gives ``q`` for several windows,
so a reader sees how far it is from white (``q`` constant in the window).

Camera.  Each detection's range and bearing against the ones the ground truth
gives at its stamp (the target robot's interpolated pose, or the landmark's
known position): ``σ̂ = 1.4826 · median |r − median r|`` of the residuals ``r``,
which ignores the few per cent of outliers.

Consistency.  Neither error is white: the odometry's spectral density grows
with the window (heavy tails and slow drifts), and the camera's errors on one
target persist from frame to frame (:func:`detection_correlation`).  A filter fed
the σ above takes every detection as new information and is overconfident.  So
:func:`consistency` replays the log over a small grid of settings (the detection
interval τ of :class:`~estimation.datasets.replay.ReplayNoise`, the speed σ
times ``k_v``, the turn-rate σ times ``k_ω``, the camera σ times ``k_c``).  Of
the settings whose pose ANEES is within a factor :data:`CONSISTENT` of its
3 dof on every measurement set, it
keeps the most accurate (least geometric mean of the sets' team RMSE); if none
is, the one nearest consistency (least ``mean ln²(ANEES/3)``).  A fit of the
filter's consistency to the ground truth, on this log only.
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np

from estimation import filters, models
from estimation.datasets import replay
from estimation.datasets.mrclam import MrclamLog, RobotLog
from estimation.datasets.replay import ReplayNoise

#: MAD to σ for a Gaussian.
MAD_SCALE = 1.4826


def robust_sigma(r: np.ndarray) -> float:
    """``1.4826 · median |r − median r|`` (NaNs ignored)."""
    r = np.asarray(r, dtype=float)
    r = r[np.isfinite(r)]
    if r.size < 2:
        raise ValueError(f"expected at least 2 residuals to measure a sigma, got {r.size}")
    return float(MAD_SCALE * np.median(np.abs(r - np.median(r))))


def _integral(robot: RobotLog, t: np.ndarray) -> np.ndarray:
    """``∫_{t_start}^{t} (v, ω) dt`` of the zero-order-held commands, shape (len(t), 2)."""
    o = robot.odometry
    stamps = o[:, 0]
    cum = np.vstack([np.zeros(2), np.cumsum(o[:-1, 1:] * np.diff(stamps)[:, None], axis=0)])
    i = np.searchsorted(stamps, t, side="right") - 1
    ic = np.clip(i, 0, None)
    out = cum[ic] + o[ic, 1:] * (t - stamps[ic])[:, None]
    out[i < 0] = 0.0
    return out


#: The short windows whose increments are summed into longer ones [s].
BASE_WINDOW = 0.2


def odometry_increments(log: MrclamLog, window: float, truth_gap: float = 0.5) -> np.ndarray:
    """Truth and commanded increments of every robot's consecutive windows, shape (W, 4).

    Columns ``Δs`` [m], ``Δθ`` [rad] (the ground truth's) and ``∫ v dt`` [m],
    ``∫ ω dt`` [rad] (the commands', zero-order hold).  ``Δs`` sums over
    pieces of at most :data:`BASE_WINDOW` ``Δx cos θ̄ + Δy sin θ̄`` (``θ̄`` each piece's
    middle heading): the distance along the path, not the chord of a long arc.
    """
    if not (0 < window < np.inf):
        raise ValueError(f"expected a positive window [s], got {window!r}")
    t0, t1 = log.span()
    n = max(1, int(np.ceil(window / BASE_WINDOW - 1e-9)))  # n pieces of ≤ BASE_WINDOW
    base = window / n
    out = []
    for r in log.robots:
        t = np.arange(t0, t1, base / 2.0)
        pose = r.pose_at(t, truth_gap)
        cmd = _integral(r, t)
        a, mid, b = pose[:-2:2], pose[1:-1:2], pose[2::2]
        ca, cb = cmd[:-2:2], cmd[2::2]
        dth = models.wrap_angle(b[:, 2] - a[:, 2])
        ds = (b[:, 0] - a[:, 0]) * np.cos(mid[:, 2]) + (b[:, 1] - a[:, 1]) * np.sin(mid[:, 2])
        inc = np.column_stack([ds, dth, cb - ca])
        blocks = len(inc) // n
        inc = inc[: blocks * n].reshape(blocks, n, 4).sum(axis=1)  # NaN pieces spoil a block
        out.append(inc[np.isfinite(inc).all(axis=1)])
    return np.concatenate(out)


def scales(inc: np.ndarray) -> tuple[float, float]:
    """Least-squares ``k_v = Σ Δs ∫v / Σ (∫v)²`` and ``k_ω`` likewise (one pair for the team)."""
    kv = float(inc[:, 0] @ inc[:, 2] / (inc[:, 2] @ inc[:, 2]))
    kw = float(inc[:, 1] @ inc[:, 3] / (inc[:, 3] @ inc[:, 3]))
    return kv, kw


def odometry_residuals(
    log: MrclamLog, window: float, scale: tuple[float, float] = (1.0, 1.0)
) -> np.ndarray:
    """``(δs, δθ) = (Δs − k_v ∫v, Δθ − k_ω ∫ω)`` of every window, shape (W, 2)."""
    inc = odometry_increments(log, window)
    return inc[:, :2] - inc[:, 2:] * np.asarray(scale)


def odometry_windows(
    log: MrclamLog, windows=(0.2, 0.5, 1.0, 2.0, 5.0, 10.0), scale=(1.0, 1.0)
) -> list[dict]:
    """Spectral densities ``q = σ̂²/window`` of speed and turn rate for several windows."""
    rows = []
    for w in windows:
        res = odometry_residuals(log, w, scale)
        rows.append(
            {
                "window": float(w),
                "q_speed": robust_sigma(res[:, 0]) ** 2 / w,
                "q_turn_rate": robust_sigma(res[:, 1]) ** 2 / w,
                "samples": int(len(res)),
            }
        )
    return rows


def camera_residuals(log: MrclamLog, truth_gap: float = 0.5) -> dict[str, np.ndarray]:
    """Range [m] and bearing [rad] residuals (measured − truth) of robot and landmark detections."""
    out: dict[str, list] = {"range": [], "bearing": [], "robot": []}
    for r in log.robots:
        m = r.measurements
        if not len(m):
            continue
        me = r.pose_at(m[:, 0], truth_gap)
        target = np.full((len(m), 2), np.nan)
        is_robot = m[:, 1] <= log.size
        for s in np.unique(m[:, 1]).astype(int):
            sel = m[:, 1] == s
            if s <= log.size:
                target[sel] = log.robots[s - 1].pose_at(m[sel, 0], truth_gap)[:, :2]
            else:
                target[sel] = log.landmarks[s]
        d = target - me[:, :2]
        out["range"].append(m[:, 2] - np.hypot(d[:, 0], d[:, 1]))
        out["bearing"].append(
            models.wrap_angle(m[:, 3] - (np.arctan2(d[:, 1], d[:, 0]) - me[:, 2]))
        )
        out["robot"].append(is_robot)
    return {k: np.concatenate(v) if v else np.zeros(0) for k, v in out.items()}


def detection_correlation(log: MrclamLog, within: float = 0.5) -> dict[str, float]:
    """Correlation of the residuals of consecutive detections of one target by one robot.

    Pairs less than ``within`` [s] apart, both inside ``|range residual| < 0.5 m``
    and ``|bearing residual| < 0.05 rad``; ``{"range": ρ, "bearing": ρ, "pairs": n}``.
    """
    pairs: dict[str, list] = {"range": [], "bearing": []}
    cam = camera_residuals(log)
    start = 0
    for r in log.robots:
        m = r.measurements
        rr = cam["range"][start : start + len(m)]
        bb = cam["bearing"][start : start + len(m)]
        start += len(m)
        for s in np.unique(m[:, 1]):
            i = np.flatnonzero(m[:, 1] == s)
            a, b = i[:-1], i[1:]
            ok = (m[b, 0] - m[a, 0] < within) & (np.abs(rr[a]) < 0.5) & (np.abs(rr[b]) < 0.5)
            ok &= (np.abs(bb[a]) < 0.05) & (np.abs(bb[b]) < 0.05)
            pairs["range"].append(np.column_stack([rr[a[ok]], rr[b[ok]]]))
            pairs["bearing"].append(np.column_stack([bb[a[ok]], bb[b[ok]]]))
    out: dict[str, float] = {}
    for k, v in pairs.items():
        p = np.concatenate(v) if v else np.zeros((0, 2))
        out[k] = float(np.corrcoef(p.T)[0, 1]) if len(p) > 2 else float("nan")
        out["pairs"] = int(len(p))
    return out


#: The consistency search's grid: detection intervals [s] and σ inflations of the
#: speed, the turn rate and the camera (the turn rate's error is the heaviest-tailed).
INTERVALS = (0.0, 1.0, 2.0)
SPEED_INFLATIONS = (1.0, 1.5, 2.0)
TURN_INFLATIONS = (1.0, 1.5, 2.0, 3.0)
CAMERA_INFLATIONS = (1.0, 2.0, 3.0)
#: The measurement sets it scores.
SCORED = ("robots", "landmarks", "both")
#: Consistent: ANEES within this factor of its dof (both ways).
CONSISTENT = 1.5


def inflated(noise: ReplayNoise, interval: float, k_speed: float, k_turn: float, k_camera: float):
    """``noise`` with that detection interval and its speed, turn-rate and camera σ inflated."""
    return dataclasses.replace(
        noise,
        sigma_speed=noise.sigma_speed * k_speed,
        sigma_turn_rate=noise.sigma_turn_rate * k_turn,
        sigma_range=noise.sigma_range * k_camera,
        sigma_bearing=noise.sigma_bearing * k_camera,
        detection_interval=float(interval),
    )


def consistency(
    log: MrclamLog,
    noise: ReplayNoise,
    filter_name: str = filters.DEFAULT,
    intervals=INTERVALS,
    speed=SPEED_INFLATIONS,
    turn=TURN_INFLATIONS,
    camera=CAMERA_INFLATIONS,
    sets=SCORED,
    step: float = 0.02,
    gate: float = 0.999,
) -> tuple[ReplayNoise, list[dict]]:
    """The most accurate consistent grid setting (module docstring).

    Returns the chosen noise table and one row per setting: ``interval``,
    ``k_speed``, ``k_turn``, ``k_camera``, per set ``anees`` and ``team_rmse``, ``score``
    (``mean ln²(ANEES/3)``), ``consistent``, ``rmse`` (geometric mean over sets).
    """
    rows = []
    for tau, kv, kw, kc in itertools.product(intervals, speed, turn, camera):
        trial = inflated(noise, tau, kv, kw, kc)
        row: dict = {"interval": tau, "k_speed": kv, "k_turn": kw, "k_camera": kc}
        ratio, rmse = [], []
        for ms in sets:
            m = replay.metrics(replay.replay(log, ms, filter_name, trial, step, None, gate))
            row[ms] = {"anees": m["anees"], "team_rmse": m["team_rmse"]}
            ratio.append(np.log(m["anees"] / m["anees_dof"]))
            rmse.append(np.log(m["team_rmse"]))
        row["score"] = float(np.mean(np.square(ratio)))
        row["consistent"] = bool(np.all(np.abs(ratio) <= np.log(CONSISTENT)))
        row["rmse"] = float(np.exp(np.mean(rmse)))
        rows.append(row)
    good = [r for r in rows if r["consistent"]]
    best = min(good, key=lambda r: r["rmse"]) if good else min(rows, key=lambda r: r["score"])
    keys = ("interval", "k_speed", "k_turn", "k_camera")
    return inflated(noise, *(best[k] for k in keys)), rows


def calibrate(
    log: MrclamLog,
    window: float = 10.0,
    dt: float = 0.02,
    fit_scale: bool = True,
    search: bool = True,
) -> tuple[ReplayNoise, dict]:
    """The noise table measured on ``log`` and a report of how it was measured.

    Odometry: the scales ``k_v``, ``k_ω`` (:func:`scales`, when ``fit_scale``),
    then σ at the step ``dt`` from the residuals over windows of ``window`` s;
    camera σ from every detection (robots and landmarks together, as the filter
    uses one σ for both).  With ``search``, then the detection interval and the
    σ inflations of :func:`consistency`.
    """
    scale = scales(odometry_increments(log, window)) if fit_scale else (1.0, 1.0)
    res = odometry_residuals(log, window, scale)
    q = np.array([robust_sigma(res[:, 0]), robust_sigma(res[:, 1])]) ** 2 / window
    cam = camera_residuals(log)
    noise = ReplayNoise(
        sigma_speed=float(np.sqrt(q[0] / dt)),
        sigma_turn_rate=float(np.sqrt(q[1] / dt)),
        sigma_range=robust_sigma(cam["range"]),
        sigma_bearing=robust_sigma(cam["bearing"]),
        dt=float(dt),
        speed_scale=scale[0],
        turn_rate_scale=scale[1],
    )
    robot = cam["robot"].astype(bool)
    report = {
        "window": float(window),
        "odometry_windows": odometry_windows(log, scale=scale),
        "camera": {
            kind: {
                "sigma_range": robust_sigma(cam["range"][sel]),
                "sigma_bearing": robust_sigma(cam["bearing"][sel]),
                "median_range": float(np.nanmedian(cam["range"][sel])),
                "outliers_over_0.5m": float(np.mean(np.abs(cam["range"][sel]) > 0.5)),
                "detections": int(sel.sum()),
            }
            for kind, sel in (("robots", robot), ("landmarks", ~robot))
            if sel.any()
        },
        "detection_correlation": detection_correlation(log),
        "measured": noise,
    }
    if search:
        noise, report["consistency"] = consistency(log, noise)
    return noise, report
