"""Shortest Dubins paths and their sampling, in numpy, batched over leading axes.

OMPL's ``DubinsStateSpace`` computes the same shortest paths (its ``distance``
is the reference in the tests) but exposes neither the word nor the segment
lengths to Python, and calling it once per sample would cross into C++ in the
planners' hot loop.  Here one call scores a target against every tree node, and
one call samples a whole edge every ``speed * dt`` metres.

Words are the six of Dubins (1957): LSL, RSR, LSR, RSL, RLR, LRL.  The
normalised formulas are those of Shkel & Lumelsky (2001), with the distance
``d = D / r`` and the headings ``α, β`` measured from the start→goal line.
A pose is ``(x [m], y [m], θ [rad])``; a path is its word index and its three
segment lengths [m]; beyond its end a path continues straight on.
"""

from __future__ import annotations

import numpy as np

#: Turn direction of each word's three segments: +1 left, 0 straight, −1 right.
WORD_TURNS = np.array(
    [
        [1, 0, 1],  # LSL
        [-1, 0, -1],  # RSR
        [1, 0, -1],  # LSR
        [-1, 0, 1],  # RSL
        [-1, 1, -1],  # RLR
        [1, -1, 1],  # LRL
    ],
    dtype=float,
)
WORD_NAMES = ("LSL", "RSR", "LSR", "RSL", "RLR", "LRL")
_TWO_PI = 2.0 * np.pi


def _mod2pi(a: np.ndarray) -> np.ndarray:
    return np.mod(a, _TWO_PI)


def shortest_paths(
    start: np.ndarray, goal: np.ndarray, radius: float
) -> tuple[np.ndarray, np.ndarray]:
    """Shortest Dubins path from each start pose to each goal pose.

    Parameters
    ----------
    start, goal : ndarray, shape (..., 3)
        Poses ``(x [m], y [m], θ [rad])``; broadcast against each other.
    radius : float
        Minimum turning radius [m].

    Returns
    -------
    word : ndarray of int, shape (...)
        Index into :data:`WORD_NAMES`.
    segments : ndarray, shape (..., 3)
        Segment lengths [m]; their sum is the path length.
    """
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    dx = goal[..., 0] - start[..., 0]
    dy = goal[..., 1] - start[..., 1]
    d = np.hypot(dx, dy) / radius
    phi = np.arctan2(dy, dx)
    a = _mod2pi(start[..., 2] - phi)
    b = _mod2pi(goal[..., 2] - phi)
    sa, sb, ca, cb = np.sin(a), np.sin(b), np.cos(a), np.cos(b)
    cab = np.cos(a - b)
    d2 = d * d
    shape = d.shape
    tpq = np.full(shape + (6, 3), np.inf)
    with np.errstate(invalid="ignore"):
        # LSL
        p2 = 2.0 + d2 - 2.0 * cab + 2.0 * d * (sa - sb)
        t1 = np.arctan2(cb - ca, d + sa - sb)
        tpq[..., 0, :] = _stack(p2 >= 0, _mod2pi(t1 - a), np.sqrt(p2), _mod2pi(b - t1))
        # RSR
        p2 = 2.0 + d2 - 2.0 * cab + 2.0 * d * (sb - sa)
        t1 = np.arctan2(ca - cb, d - sa + sb)
        tpq[..., 1, :] = _stack(p2 >= 0, _mod2pi(a - t1), np.sqrt(p2), _mod2pi(t1 - b))
        # LSR
        p2 = -2.0 + d2 + 2.0 * cab + 2.0 * d * (sa + sb)
        p = np.sqrt(p2)
        t1 = np.arctan2(-ca - cb, d + sa + sb) - np.arctan2(-2.0, p)
        tpq[..., 2, :] = _stack(p2 >= 0, _mod2pi(t1 - a), p, _mod2pi(t1 - b))
        # RSL
        p2 = -2.0 + d2 + 2.0 * cab - 2.0 * d * (sa + sb)
        p = np.sqrt(p2)
        t1 = np.arctan2(ca + cb, d - sa - sb) - np.arctan2(2.0, p)
        tpq[..., 3, :] = _stack(p2 >= 0, _mod2pi(a - t1), p, _mod2pi(b - t1))
        # RLR
        c = (6.0 - d2 + 2.0 * cab + 2.0 * d * (sa - sb)) / 8.0
        p = _mod2pi(_TWO_PI - np.arccos(c))
        t = _mod2pi(a - np.arctan2(ca - cb, d - sa + sb) + 0.5 * p)
        tpq[..., 4, :] = _stack(np.abs(c) <= 1, t, p, _mod2pi(a - b - t + p))
        # LRL
        c = (6.0 - d2 + 2.0 * cab + 2.0 * d * (sb - sa)) / 8.0
        p = _mod2pi(_TWO_PI - np.arccos(c))
        t = _mod2pi(-a + np.arctan2(cb - ca, d + sa - sb) + 0.5 * p)
        tpq[..., 5, :] = _stack(np.abs(c) <= 1, t, p, _mod2pi(b - a - t + p))
    total = tpq.sum(axis=-1)
    word = np.argmin(total, axis=-1)
    seg = np.take_along_axis(tpq, word[..., None, None], axis=-2)[..., 0, :] * radius
    return word, seg


def _stack(ok: np.ndarray, t: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    out = np.stack([t, p, q], axis=-1)
    return np.where(ok[..., None], out, np.inf)


def _advance(pose: np.ndarray, turn: np.ndarray, length: np.ndarray, radius: float) -> np.ndarray:
    """Pose after ``length`` metres of a segment turning ``turn`` (+1, 0, −1)."""
    x, y, th = pose[..., 0], pose[..., 1], pose[..., 2]
    dth = turn * length / radius
    th1 = th + dth
    curved = turn != 0
    safe = np.where(curved, turn, 1.0) / radius  # signed curvature, never 0 where used
    xc = x + (np.sin(th1) - np.sin(th)) / safe
    yc = y - (np.cos(th1) - np.cos(th)) / safe
    xs = x + length * np.cos(th)
    ys = y + length * np.sin(th)
    return np.stack([np.where(curved, xc, xs), np.where(curved, yc, ys), th1], axis=-1)


def sample(
    start: np.ndarray, word: np.ndarray, segments: np.ndarray, radius: float, s: np.ndarray
) -> np.ndarray:
    """Poses at arc lengths ``s`` along Dubins paths, straight on past the end.

    Parameters
    ----------
    start : ndarray, shape (..., 3)
        Start poses.
    word, segments : as returned by :func:`shortest_paths`, shapes (...) and (..., 3)
    radius : float
        Turning radius [m].
    s : ndarray, shape (..., M)
        Arc lengths [m] from the start, ≥ 0.

    Returns
    -------
    ndarray, shape (..., M, 3)
        Poses; headings are not wrapped.
    """
    start = np.asarray(start, dtype=float)
    s = np.asarray(s, dtype=float)
    turns = WORD_TURNS[word]  # (..., 3)
    # Poses at the segment joints, then each sample advances from its joint.
    joints = [start]
    for j in range(3):
        joints.append(_advance(joints[-1], turns[..., j], segments[..., j], radius))
    joints = np.stack(joints, axis=-2)  # (..., 4, 3)
    bounds = np.cumsum(segments, axis=-1)  # (..., 3)
    seg_idx = (s[..., :, None] >= bounds[..., None, :]).sum(axis=-1)  # (..., M) in 0..3
    begin = np.concatenate([np.zeros(bounds.shape[:-1] + (1,)), bounds], axis=-1)  # (..., 4)
    all_turns = np.concatenate([turns, np.zeros(turns.shape[:-1] + (1,))], axis=-1)  # (..., 4)
    j0 = np.take_along_axis(joints, seg_idx[..., None], axis=-2)  # (..., M, 3)
    u = s - np.take_along_axis(begin, seg_idx, axis=-1)
    turn = np.take_along_axis(all_turns, seg_idx, axis=-1)
    return _advance(j0, turn, u, radius)


def end_pose(
    start: np.ndarray, word: np.ndarray, segments: np.ndarray, radius: float
) -> np.ndarray:
    """Pose at the end of each path, shape (..., 3)."""
    total = segments.sum(axis=-1)
    return sample(start, word, segments, radius, total[..., None])[..., 0, :]
