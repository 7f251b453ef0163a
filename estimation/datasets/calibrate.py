"""Noise of an MRCLAM log measured against its ground truth (robust: median absolute deviation).

Odometry.  Over windows of ``window`` seconds the ground truth's motion is
compared with the integral of the commanded controls (zero-order hold):
``δs = (Δx cos θ̄ + Δy sin θ̄) − ∫ v dt`` and ``δθ = Δθ − ∫ ω dt`` (``θ̄`` the
heading at the window's middle, ``Δθ`` unwrapped).  For white control noise of
spectral density ``q`` the variance of either is ``q · window``, so
``q = σ̂² / window`` and the per-step σ at the noise table's step ``dt`` is
``sqrt(q / dt)``.  The commanded controls are not what the wheels did, and their
error is not white: :func:`odometry_windows` gives ``q`` for several windows,
so a reader sees how far it is from white (``q`` constant in the window).

Camera.  Each detection's range and bearing against the ones the ground truth
gives at its stamp (the target robot's interpolated pose, or the landmark's
known position): ``σ̂ = 1.4826 · median |r − median r|`` of the residuals ``r``,
which ignores the few per cent of outliers.
"""

from __future__ import annotations

import numpy as np

from estimation import models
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


def odometry_residuals(log: MrclamLog, window: float, truth_gap: float = 0.5) -> np.ndarray:
    """``(δs, δθ)`` of every robot's consecutive windows of ``window`` s, shape (W, 2)."""
    if not (0 < window < np.inf):
        raise ValueError(f"expected a positive window [s], got {window!r}")
    t0, t1 = log.span()
    out = []
    for r in log.robots:
        t = np.arange(t0, t1, window / 2.0)
        pose = r.pose_at(t, truth_gap)
        cmd = _integral(r, t)
        a, mid, b = pose[:-2:2], pose[1:-1:2], pose[2::2]
        ca, cb = cmd[:-2:2], cmd[2::2]
        dth = models.wrap_angle(b[:, 2] - a[:, 2])
        ds = (b[:, 0] - a[:, 0]) * np.cos(mid[:, 2]) + (b[:, 1] - a[:, 1]) * np.sin(mid[:, 2])
        res = np.column_stack([ds - (cb[:, 0] - ca[:, 0]), dth - (cb[:, 1] - ca[:, 1])])
        out.append(res[np.isfinite(res).all(axis=1)])
    return np.concatenate(out)


def odometry_windows(log: MrclamLog, windows=(0.2, 0.5, 1.0, 2.0, 5.0)) -> list[dict]:
    """Spectral densities ``q = σ̂²/window`` of speed and turn rate for several windows."""
    rows = []
    for w in windows:
        res = odometry_residuals(log, w)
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


def calibrate(log: MrclamLog, window: float = 1.0, dt: float = 0.02) -> tuple[ReplayNoise, dict]:
    """The noise table measured on ``log`` and a report of how it was measured.

    Odometry σ at the step ``dt`` from windows of ``window`` s; camera σ from every
    detection (robots and landmarks together, as the filter uses one σ for both).
    """
    res = odometry_residuals(log, window)
    q = np.array([robust_sigma(res[:, 0]), robust_sigma(res[:, 1])]) ** 2 / window
    cam = camera_residuals(log)
    noise = ReplayNoise(
        sigma_speed=float(np.sqrt(q[0] / dt)),
        sigma_turn_rate=float(np.sqrt(q[1] / dt)),
        sigma_range=robust_sigma(cam["range"]),
        sigma_bearing=robust_sigma(cam["bearing"]),
        dt=float(dt),
    )
    robot = cam["robot"].astype(bool)
    report = {
        "window": float(window),
        "odometry_windows": odometry_windows(log),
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
    }
    return noise, report
