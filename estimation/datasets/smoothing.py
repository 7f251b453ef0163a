"""The GTSAM batch smoother (:mod:`estimation.smoother`) over a recorded MRCLAM log.

Keyframes: robot i has a pose every ``keyframe`` seconds on the replay's grid
and at the stamp of every detection it makes or is the target of, so every
measurement is taken at its own time.  Between keyframes the relative motion
and its covariance integrate the same prediction times and held commands as the
filter's replay (:func:`estimation.datasets.replay.timeline`), with the same
spectral density.  Every detection the filter used (its χ² gate passed: the same
measurements, so the two are compared on the same data) is a range and a bearing
row, under a Huber kernel at ``huber`` σ for what outliers passed the gate;
``detections="all"`` takes every detection of the replay's set instead.
Initial guess: the filter's estimate, interpolated to the keyframes.

Measured on mrclam6 (robots only, an earlier noise table: τ 2 s, odometry σ
× 1.5, camera σ × 3): LM reaches the same optimum from the filter's estimate and
from the ground truth (cost 335.155 both, team RMSE equal to 1e-7), so the
smoother's result is the optimum of its model, not a local minimum; the Huber
kernel changes it by less than 1e-4 m; every detection with Huber instead of
the filter's used ones gave 0.513 against 0.492 m (and 0.080 against 0.068 m
with both sets).  The model is what matters (docs/real-data.md).
"""

from __future__ import annotations

import numpy as np

from estimation import models, smoother
from estimation.datasets.mrclam import MrclamLog
from estimation.datasets.replay import ReplayResult, timeline


def _interp(t: np.ndarray, tq: np.ndarray, pose: np.ndarray) -> np.ndarray:
    th = np.unwrap(pose[:, 2])
    out = np.stack([np.interp(tq, t, c) for c in (pose[:, 0], pose[:, 1], th)], axis=-1)
    out[:, 2] = models.wrap_angle(out[:, 2])
    return out


def problem_from_replay(
    log: MrclamLog, result: ReplayResult, keyframe: float = 0.5, detections: str = "used"
):
    """The smoothing problem of a replay's log and detections, keyframe times, initial guess.

    ``detections``: ``"used"`` those the filter used (status 0), ``"all"`` every one.
    """
    if detections not in ("used", "all"):
        raise ValueError(f"expected detections 'used' or 'all', got {detections!r}")
    N = log.size
    step = result.step
    t0, t1 = result.t[0], result.t[-1]
    obs = result.observations
    if detections == "used":
        keep = result.status == 0
        obs = type(obs)(**{k: getattr(obs, k)[keep] for k in obs.__dataclass_fields__})
    T, U, moving, grid = timeline(log, obs.t, t0, t1, step, result.noise.scale)
    every = max(1, int(round(keyframe / step)))
    base = grid[::every]
    dts = np.diff(T)
    qc = result.noise.density(N)
    keys, deltas, covs, init = [], [], [], []
    for i in range(N):
        mine = obs.t[(obs.observer == i) | (obs.target == i)]
        kt = np.unique(np.concatenate([base, mine, [grid[-1]]]))
        ptr = np.searchsorted(T, kt)
        q = moving[:, i, None] * qc[2 * i : 2 * i + 2] * dts[:, None]
        d, c = smoother.motions(dts, U[:, 2 * i : 2 * i + 2], q, ptr)
        keys.append(kt)
        deltas.append(d)
        covs.append(c)
        init.append(_interp(result.t, kt, result.est[:, 3 * i : 3 * i + 3]))
    sr, sb = result.noise.sigma_range, result.noise.sigma_bearing
    rows = []
    for o in range(len(obs.t)):
        i, j, lm = int(obs.observer[o]), int(obs.target[o]), int(obs.landmark[o])
        ki = int(np.searchsorted(keys[i], obs.t[o]))
        if j >= 0:
            kj = int(np.searchsorted(keys[j], obs.t[o]))
            rows.append(smoother.Row("range", i, ki, j, kj, (0.0, 0.0), float(obs.z[o, 0]), sr))
            rows.append(smoother.Row("bearing", i, ki, j, kj, (0.0, 0.0), float(obs.z[o, 1]), sb))
        else:
            b = tuple(map(float, log.landmarks[lm]))
            rows.append(smoother.Row("beacon range", i, ki, -1, ki, b, float(obs.z[o, 0]), sr))
            rows.append(smoother.Row("beacon bearing", i, ki, -1, ki, b, float(obs.z[o, 1]), sb))
    problem = smoother.Problem(tuple(deltas), tuple(covs), result.x0, result.P0, tuple(rows))
    return problem, tuple(keys), tuple(init)


#: The smoother's name in tables.
NAME = "smoother (GTSAM, LM)"
#: The keyframe interval [s] (a keyframe also at every detection's stamp).
KEYFRAME = 0.5


def _keyframe_grid(result: ReplayResult, keyframe: float) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the replay's grid every ``keyframe`` s, and the ground truth there (T, N, 3)."""
    every = max(1, int(round(keyframe / result.step)))
    idx = np.arange(0, len(result.t), every)
    return idx, result.truth[idx].reshape(len(idx), -1, 3)


def _rmse(est: np.ndarray, truth: np.ndarray) -> float:
    """``sqrt(mean_{t,i} ‖p̂_i − p_i‖²)`` over the (T, N, 3) poses where the truth is [m]."""
    ok = np.isfinite(truth).all(axis=2)
    return float(np.sqrt(np.mean(((est - truth)[..., :2] ** 2).sum(-1)[ok])))


def rmse_on_keyframes(result: ReplayResult, keyframe: float = KEYFRAME) -> float:
    """A replay's team RMSE on the smoother's keyframe grid (every ``keyframe`` s) [m]."""
    idx, truth = _keyframe_grid(result, keyframe)
    return _rmse(result.est[idx].reshape(truth.shape), truth)


def smooth_replay(
    log: MrclamLog,
    result: ReplayResult,
    keyframe: float = KEYFRAME,
    huber: float = 3.0,
    detections: str = "used",
) -> dict:
    """Smooth a replay's log; team RMSE over the keyframe grid, the filter's on the same times.

    ``team_rmse = sqrt(mean_{t,i} ‖p̂_i − p_i‖²)`` over the grid keyframes (every
    ``keyframe`` s) where the ground truth is defined [m]; ``final_nees`` the
    joint NEES of the last poses (3N dof, Pose2 tangent coordinates).
    """
    import time

    start = time.perf_counter()
    problem, keys, init = problem_from_replay(log, result, keyframe, detections)
    sol = smoother.solve(problem, init, robust=huber)
    seconds = time.perf_counter() - start
    idx, truth = _keyframe_grid(result, keyframe)
    grid = result.t[idx]
    est = np.stack([p[np.searchsorted(k, grid)] for p, k in zip(sol.poses, keys, strict=True)], 1)
    last = np.array([p[-1] for p in sol.poses])
    joint, per = smoother.final_nees(sol, result.truth[-1], last)
    return {
        "team_rmse": _rmse(est, truth),
        "filter_team_rmse_same_times": rmse_on_keyframes(result, keyframe),
        "final_error": [
            float(np.hypot(*(last[i, :2] - result.truth[-1, 3 * i : 3 * i + 2])))
            for i in range(len(keys))
        ],
        "final_nees": joint,
        "final_nees_dof": 3 * len(keys),
        "final_nees_robot": per.tolist(),
        "detections": len(problem.rows) // 2,
        "keyframes": int(sum(len(k) for k in keys)),
        "factors": len(problem.rows) + int(sum(len(d) for d in problem.deltas)),
        "iterations": sol.iterations,
        "initial_cost": sol.initial_error,
        "final_cost": sol.final_error,
        "seconds": seconds,
    }
