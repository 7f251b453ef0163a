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


def calibrate(
    log: MrclamLog, window: float = 10.0, dt: float = 0.02, fit_scale: bool = True
) -> tuple[ReplayNoise, dict]:
    """The noise table measured on ``log`` and a report of how it was measured.

    Odometry: the scales ``k_v``, ``k_ω`` (:func:`scales`, when ``fit_scale``),
    then σ at the step ``dt`` from the residuals over windows of ``window`` s;
    camera σ from every detection (robots and landmarks together, as the filter
    uses one σ for both).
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
    }
    return noise, report
