"""A synthetic MRCLAM log (written in the format by the fixture) and an excerpt of mrclam6."""

from pathlib import Path

import numpy as np
import pytest

from estimation.datasets import mrclam

SHARED = Path("/work/shared/data/mrclam6.tar.xz")


def synthetic_log(seconds=40.0, seed=0, outlier=False) -> mrclam.MrclamLog:
    """Three robots driving arcs, two landmarks; camera noise 0.02 m and 0.02 rad.

    The truth integrates (finely) not the commands but 1.05 v and 0.95 ω:
    dead reckoning drifts.
    """
    rng = np.random.default_rng(seed)
    t0 = 1.0e9
    landmarks = {4: (3.0, 2.0), 5: (-2.0, 1.0)}
    barcodes = {11: 1, 12: 2, 13: 3, 14: 4, 15: 5}
    starts = [(0.0, 0.0, 0.0), (1.0, -1.0, 1.0), (-1.0, 1.0, -2.0)]
    robots = []
    fine = 0.001
    for s, start in enumerate(starts, start=1):
        t_odo = t0 + 0.5 + np.cumsum(rng.uniform(0.01, 0.05, int(seconds / 0.03)))
        t_odo = t_odo[t_odo < t0 + seconds]
        v = 0.2 + 0.05 * np.sin(np.arange(len(t_odo)) / 50.0 + s)
        w = 0.3 * np.cos(np.arange(len(t_odo)) / 70.0 + s)
        odo = np.column_stack([t_odo, np.round(v, 3), np.round(w, 3)])
        robots.append((s, start, odo))
    tt = t0 + np.arange(0.0, seconds, fine)
    poses = []
    for s, start, odo in robots:
        r = mrclam.RobotLog(s, odo, np.zeros((0, 4)), np.zeros((0, 4)))
        u = r.command_at(tt)
        x = np.empty((len(tt), 3))
        x[0] = start
        for k in range(len(tt) - 1):
            x[k + 1] = x[k] + fine * np.array(
                [
                    1.05 * u[k, 0] * np.cos(x[k, 2]),
                    1.05 * u[k, 0] * np.sin(x[k, 2]),
                    0.95 * u[k, 1],
                ]
            )
        poses.append(x)
    out = []
    for idx, (s, _, odo) in enumerate(robots):
        gt_t = tt[::17]
        gt = np.column_stack([gt_t, poses[idx][::17]])
        gt[:, 3] = (gt[:, 3] + np.pi) % (2 * np.pi) - np.pi
        meas = []
        for k in range(300 + 50 * idx, len(tt), 250):
            me = poses[idx][k]
            for subj in (1, 2, 3, 4, 5):
                if subj == s:
                    continue
                p = poses[subj - 1][k, :2] if subj <= 3 else np.array(landmarks[subj])
                d = p - me[:2]
                rg = np.hypot(*d) + 0.02 * rng.standard_normal()
                b = np.arctan2(d[1], d[0]) - me[2] + 0.02 * rng.standard_normal()
                meas.append((tt[k], subj, rg, (b + np.pi) % (2 * np.pi) - np.pi))
        meas = np.array(meas)
        if outlier and idx == 0:
            meas[5, 2] += 3.0
        out.append(mrclam.RobotLog(s, odo, meas, gt))
    return mrclam.MrclamLog("synthetic", tuple(out), landmarks, barcodes, 0)


@pytest.fixture(scope="session")
def synthetic_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("mrclam") / "synthetic"
    mrclam.write(synthetic_log(), folder)
    return folder


@pytest.fixture(scope="session")
def mrclam6_excerpt(tmp_path_factory):
    """The first 60 s of mrclam6, cut from the shared file (skipped where it does not exist)."""
    if not SHARED.exists():
        pytest.skip("the shared mrclam6.tar.xz is not on this machine")
    folder = tmp_path_factory.mktemp("mrclam6") / "mrclam6_60s"
    mrclam.write(mrclam.excerpt(mrclam.load(SHARED), 60.0), folder)
    return folder
