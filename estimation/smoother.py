"""A batch smoother for a team of unicycles on GTSAM: the best estimate the measurements allow.

One factor graph per log (F. Dellaert, M. Kaess, "Factor graphs for robot
perception", 2017; GTSAM 4.3):

* a ``Pose2`` variable per robot per keyframe time; a prior on each robot's
  first pose (``x0``, ``P0``'s block);
* between consecutive keyframes of a robot, a ``BetweenFactorPose2`` with the
  relative motion ``Δ`` of the unicycle's Euler steps
  (:func:`estimation.models.unicycle.step`) under the measured controls, and its
  covariance ``Σ`` propagated along the steps as the filter does
  (``Σ ← Φ Σ Φᵀ + Γ diag(q) Γᵀ`` in the frame of the first pose, eq. 3.16–3.18),
  turned into the tangent coordinates of ``Δ`` (``Σ_Δ = E Σ Eᵀ``,
  ``E = blockdiag(R(−θ_Δ), 1)``: GTSAM's between error is ``Log(Δ⁻¹ a⁻¹ b)``).
  A single Euler step has no lateral noise, so ``Σ_Δ`` gets a floor of
  :data:`VARIANCE_FLOOR` on its diagonal;
* every range row a ``RangeFactorPose2`` (robot–robot) or ``RangeFactor2D``
  (robot–beacon), every bearing row a ``BearingFactorPose2`` or
  ``BearingFactor2D``; a beacon is a ``Point2`` variable held by a prior of
  σ :data:`BEACON_SIGMA`;
* optionally a Huber kernel on the measurement rows (real data: outliers).

Solved by Levenberg–Marquardt from an initial guess, or from several, keeping
the solution of the lowest cost (:func:`solve_best`: LM stops in a local
minimum, or short of one, near a poor guess; the cost alone chooses, never the
truth); the final poses' marginal covariance by
``gtsam.Marginals``.  That covariance is in GTSAM's ``Pose2`` tangent
coordinates at the estimate, ``x = x̂ · Exp(ξ)``, and the NEES here is
``ξᵀ Σ⁻¹ ξ`` with ``ξ = Log(x̂⁻¹ x)``: the smoother says its coordinates.

:func:`smooth_montecarlo` smooths runs of a Monte Carlo (the same draws as
:func:`estimation.montecarlo.simulate`, so the same noisy odometry and
measurements); :func:`problem_from_replay` builds the graph of a real log.
Needs the optional extra ``coopnav[smoother]`` (``gtsam``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numba
import numpy as np

from estimation import layout, models
from estimation.models import unicycle

#: Diagonal floor of a between factor's covariance (a single Euler step has no
#: lateral noise) [m², rad²].
VARIANCE_FLOOR = 1e-8
#: σ of the prior holding a beacon at its known position [m].
BEACON_SIGMA = 1e-4
#: Measurement kinds a graph takes (rows of other kinds are refused).
KINDS = ("range", "bearing", "beacon range", "beacon bearing")


def _gtsam():
    try:
        import gtsam
    except ImportError as e:  # pragma: no cover - the extra is installed in CI
        raise ImportError("the smoother needs gtsam: pip install 'coopnav[smoother]'") from e
    return gtsam


@dataclass(frozen=True)
class Row:
    """One scalar measurement row of the graph.

    ``kind`` of :data:`KINDS`, observer robot ``i`` at its keyframe ``ki``, target
    robot ``j`` at ``kj`` (−1: a beacon at ``beacon``), value ``z``, σ ``sigma``.
    """

    kind: str
    i: int
    ki: int
    j: int
    kj: int
    beacon: tuple[float, float]
    z: float
    sigma: float


@dataclass(frozen=True)
class Problem:
    """A smoothing problem of N robots.

    ``deltas[i]`` (K_i, 3) and ``covs[i]`` (K_i, 3, 3): robot i's relative motions
    between its keyframes (in the tangent coordinates of ``Δ``); ``x0`` (3N,)
    and ``P0`` (3N, 3N): the prior of the first poses; ``rows``: the measurements.
    """

    deltas: tuple[np.ndarray, ...]
    covs: tuple[np.ndarray, ...]
    x0: np.ndarray
    P0: np.ndarray
    rows: tuple[Row, ...]

    @property
    def robots(self) -> int:
        """N."""
        return len(self.deltas)


@numba.njit(cache=True)
def _integrate(dts, U, q, ptr):  # pragma: no cover - numba
    """Relative motions and covariances of consecutive segments ``ptr[s]:ptr[s+1]`` of steps.

    Each segment starts at the origin pose with zero covariance; step k moves by
    the unicycle's Euler step with controls ``U[k]`` over ``dts[k]`` and adds
    ``Γ diag(q[k]) Γᵀ`` (``q[k]`` the controls' variance times Δt², i.e. the
    variance of the control increments).
    """
    S = ptr.shape[0] - 1
    deltas = np.zeros((S, 3))
    covs = np.zeros((S, 3, 3))
    x = np.zeros(3)
    fv = np.zeros(2)
    gv = np.zeros(3)
    F = np.eye(3)
    G = np.zeros((3, 2))
    for s in range(S):
        x[:] = 0.0
        P = np.zeros((3, 3))
        for k in range(ptr[s], ptr[s + 1]):
            u = U[k]
            unicycle.jacobian(x, 0, u, 0, dts[k], fv, gv)
            F[0, 2] = fv[0]
            F[1, 2] = fv[1]
            G[0, 0] = gv[0]
            G[1, 0] = gv[1]
            G[2, 1] = gv[2]
            Q = G @ np.diag(q[k]) @ G.T
            P = F @ P @ F.T + Q
            unicycle.step(x, 0, u, 0, dts[k], x)
        deltas[s] = x
        c = np.cos(x[2])
        si = np.sin(x[2])
        E = np.array([[c, si, 0.0], [-si, c, 0.0], [0.0, 0.0, 1.0]])
        covs[s] = E @ P @ E.T
    return deltas, covs


def motions(dts: np.ndarray, U: np.ndarray, q: np.ndarray, ptr: np.ndarray):
    """``(deltas, covs)`` of the segments of one robot's steps (see :func:`_integrate`).

    ``dts`` (S,) [s], ``U`` (S, 2) controls [m/s, rad/s], ``q`` (S, 2) control
    increment variances [m², rad²] (``(σ Δt)²``), ``ptr`` (K+1,) segment bounds.
    """
    d, c = _integrate(
        np.ascontiguousarray(dts, float),
        np.ascontiguousarray(U, float),
        np.ascontiguousarray(q, float),
        np.ascontiguousarray(ptr, np.int64),
    )
    c = c + VARIANCE_FLOOR * np.eye(3)
    return d, c


@dataclass(frozen=True)
class Solution:
    """The smoothed poses and the final poses' covariance.

    ``poses[i]`` (K_i+1, 3); ``final_cov`` (3N, 3N) in Pose2 tangent coordinates;
    LM's iterations and its cost before and after.  Started from several
    guesses (:func:`solve_best`): ``start`` the index of the guess kept,
    ``objectives`` every start's final cost and ``candidates`` every start's
    solution (its ``poses``), in the order given.
    """

    poses: tuple[np.ndarray, ...]
    final_cov: np.ndarray
    iterations: int
    initial_error: float
    final_error: float
    start: int = 0
    objectives: tuple[float, ...] = ()
    candidates: tuple[tuple[np.ndarray, ...], ...] = ()


def _key(i: int, k: int) -> int:
    return (i << 32) | k


def _graph(problem: Problem, robust: float | None):
    """The factor graph of ``problem`` and its beacons' values (module docstring)."""
    gtsam = _gtsam()
    graph = gtsam.NonlinearFactorGraph()
    beacon_values = gtsam.Values()
    for i in range(problem.robots):
        P0 = problem.P0[3 * i : 3 * i + 3, 3 * i : 3 * i + 3] + VARIANCE_FLOOR * np.eye(3)
        x0 = problem.x0[3 * i : 3 * i + 3]
        graph.add(
            gtsam.PriorFactorPose2(
                _key(i, 0), gtsam.Pose2(*x0), gtsam.noiseModel.Gaussian.Covariance(P0)
            )
        )
        for k, (d, c) in enumerate(zip(problem.deltas[i], problem.covs[i], strict=True)):
            graph.add(
                gtsam.BetweenFactorPose2(
                    _key(i, k),
                    _key(i, k + 1),
                    gtsam.Pose2(*d),
                    gtsam.noiseModel.Gaussian.Covariance(c),
                )
            )
    beacons: dict[tuple[float, float], int] = {}
    for r in problem.rows:
        if r.kind not in KINDS:
            raise ValueError(f"the smoother takes rows of {', '.join(KINDS)}; got {r.kind!r}")
        noise = gtsam.noiseModel.Isotropic.Sigma(1, r.sigma)
        if robust is not None:
            noise = gtsam.noiseModel.Robust.Create(
                gtsam.noiseModel.mEstimator.Huber.Create(robust), noise
            )
        a = _key(i=r.i, k=r.ki)
        if r.j >= 0:
            b = _key(r.j, r.kj)
            if r.kind == "range":
                graph.add(gtsam.RangeFactorPose2(a, b, r.z, noise))
            else:
                graph.add(gtsam.BearingFactorPose2(a, b, gtsam.Rot2(r.z), noise))
            continue
        if r.beacon not in beacons:
            key = beacons[r.beacon] = gtsam.symbol("l", len(beacons))
            beacon_values.insert(key, gtsam.Point2(*r.beacon))
            graph.add(
                gtsam.PriorFactorPoint2(
                    key, gtsam.Point2(*r.beacon), gtsam.noiseModel.Isotropic.Sigma(2, BEACON_SIGMA)
                )
            )
        b = beacons[r.beacon]
        if r.kind == "beacon range":
            graph.add(gtsam.RangeFactor2D(a, b, r.z, noise))
        else:
            graph.add(gtsam.BearingFactor2D(a, b, gtsam.Rot2(r.z), noise))
    return graph, beacon_values


def solve(
    problem: Problem,
    initial: tuple[np.ndarray, ...] | None = None,
    robust: float | None = None,
    max_iterations: int = 100,
    marginals: bool = True,
    final: tuple[int, ...] | None = None,
) -> Solution:
    """Levenberg–Marquardt on the problem's factor graph (module docstring).

    ``initial[i]`` (K_i+1, 3): robot i's initial guess at its keyframes (default
    dead reckoning from ``x0``); ``robust``: the Huber threshold of the
    measurement rows in σ (``None``: Gaussian); ``final[i]``: the keyframe whose
    marginal is robot i's final pose (default its last).  Where GTSAM's
    ``Marginals`` refuses the system as too badly conditioned (it happens on the
    thesis preset: 4 km of range-only flight from exactly known starts),
    ``final_cov`` is NaN.
    """
    return solve_best(problem, [initial], robust, max_iterations, marginals, final)


def solve_best(
    problem: Problem,
    initials,
    robust: float | None = None,
    max_iterations: int = 100,
    marginals: bool = True,
    final: tuple[int, ...] | None = None,
) -> Solution:
    """:func:`solve` from each guess of ``initials``; the solution of the lowest objective.

    LM finds a local minimum of the graph's cost ``½ Σ ‖whitened residual‖²``;
    from a poor guess (a filter that a large initial heading error has bent
    away) it can stop in a poor one.  Each guess (as :func:`solve`'s
    ``initial``; ``None`` is dead reckoning) is optimised on the same graph
    and the one whose final cost is lowest is kept (the first of equal ones):
    the choice uses the measurements only, never the truth.  The marginals are
    computed for the one kept.  ``ValueError`` for no guess.
    """
    gtsam = _gtsam()
    initials = list(initials)
    if not initials:
        raise ValueError("solve_best: expected at least one initial guess, got none")
    N = problem.robots
    graph, beacon_values = _graph(problem, robust)
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(max_iterations)
    params.setRelativeErrorTol(1e-12)
    params.setAbsoluteErrorTol(1e-12)
    best = None
    objectives, candidates = [], []
    for s, initial in enumerate(initials):
        if initial is None:
            initial = tuple(
                dead_reckoning(problem.x0[3 * i : 3 * i + 3], d)
                for i, d in enumerate(problem.deltas)
            )
        values = gtsam.Values(beacon_values)
        for i in range(N):
            for k, p in enumerate(initial[i]):
                values.insert(_key(i, k), gtsam.Pose2(*p))
        opt = gtsam.LevenbergMarquardtOptimizer(graph, values, params)
        e0 = graph.error(values)
        result = opt.optimize()
        objectives.append(graph.error(result))
        candidates.append(_poses(result, [len(d) + 1 for d in problem.deltas]))
        if best is None or objectives[-1] < objectives[best[0]]:
            best = (s, result, opt.iterations(), e0)
    start, result, iterations, e0 = best
    poses = candidates[start]
    cov = np.full((3 * N, 3 * N), np.nan)
    if marginals:
        try:
            m = gtsam.Marginals(graph, result)
        except RuntimeError:  # GTSAM's Cholesky refuses a badly conditioned system: NaN
            m = None
        if m is not None:
            last = [len(d) for d in problem.deltas] if final is None else final
            keys = gtsam.KeyVector([_key(i, int(last[i])) for i in range(N)])
            joint = m.jointMarginalCovariance(keys)
            for a_ in range(N):
                for b_ in range(N):
                    cov[3 * a_ : 3 * a_ + 3, 3 * b_ : 3 * b_ + 3] = joint.at(keys[a_], keys[b_])
    return Solution(poses, cov, iterations, e0, objectives[start], start, tuple(objectives),
                    tuple(candidates))  # fmt: skip


def _poses(values, sizes) -> tuple[np.ndarray, ...]:
    """Every robot's poses (``sizes[i]``, 3) in GTSAM ``values``."""
    return tuple(
        np.array([[(p := values.atPose2(_key(i, k))).x(), p.y(), p.theta()] for k in range(n)])
        for i, n in enumerate(sizes)
    )


def dead_reckoning(x0: np.ndarray, deltas: np.ndarray) -> np.ndarray:
    """Poses from ``x0`` composed with the relative motions, shape (K+1, 3)."""
    out = np.empty((len(deltas) + 1, 3))
    out[0] = x0
    for k, (dx, dy, dth) in enumerate(deltas):
        x, y, th = out[k]
        c, s = np.cos(th), np.sin(th)
        out[k + 1] = (x + c * dx - s * dy, y + s * dx + c * dy, th + dth)
    out[:, 2] = models.wrap_angle(out[:, 2])
    return out


def back_reckoning(xf: np.ndarray, deltas: np.ndarray) -> np.ndarray:
    """Poses that end at ``xf`` and follow the relative motions, shape (K+1, 3).

    Dead reckoning run backwards, ``x_k = x_{k+1} · Δ_k⁻¹``: with
    ``x_{k+1} = x_k · Δ_k`` (``t_{k+1} = t_k + R(θ_k) d_k``, ``θ_{k+1} = θ_k + δθ_k``)
    that is ``θ_k = θ_{k+1} − δθ_k`` and ``t_k = t_{k+1} − R(θ_k) d_k``.  Every
    between factor holds exactly; the path ends where a filter ends.
    """
    out = np.empty((len(deltas) + 1, 3))
    out[-1] = xf
    for k in range(len(deltas) - 1, -1, -1):
        dx, dy, dth = deltas[k]
        th = out[k + 1, 2] - dth
        c, s = np.cos(th), np.sin(th)
        out[k] = (out[k + 1, 0] - (c * dx - s * dy), out[k + 1, 1] - (s * dx + c * dy), th)
    out[:, 2] = models.wrap_angle(out[:, 2])
    return out


def rotate_about_start(paths, angles) -> tuple[np.ndarray, ...]:
    """Each robot's path ``paths[i]`` (K_i+1, 3) turned by ``angles[i]`` [rad] about its start.

    ``p_k ← p_0 + R(φ) (p_k − p_0)``, ``θ_k ← θ_k + φ`` (headings wrapped): a rigid
    rotation, so every between factor holds as before.
    """
    out = []
    for p, a in zip(paths, np.asarray(angles, float), strict=True):
        c, s = np.cos(a), np.sin(a)
        q = np.array(p, float, copy=True)
        d = q[:, :2] - q[0, :2]
        q[:, 0] = q[0, 0] + c * d[:, 0] - s * d[:, 1]
        q[:, 1] = q[0, 1] + s * d[:, 0] + c * d[:, 1]
        q[:, 2] = models.wrap_angle(q[:, 2] + a)
        out.append(q)
    return tuple(out)


def mirrored(paths, x0) -> tuple[np.ndarray, ...]:
    """``paths`` with their common initial heading error reflected about the prior's mean.

    ``δ̄ = mean_i wrap(θ_i,0 − θ̂_i,0)`` (``θ̂_i,0`` robot i's heading in the prior
    mean ``x0`` (3N,)); every path turned by ``−2 δ̄`` about its first position
    (:func:`rotate_about_start`).  Two vehicles on range only see a common
    heading error ``θ̄`` through ``cos θ̄`` (:mod:`estimation.posterior_mean`),
    so ``±θ̄`` fit the ranges alike: the posterior has a mirror mode that a
    start from every filter may miss (every filter on the same side).
    """
    N = len(paths)
    x0 = np.asarray(x0, float).reshape(N, 3)
    d = float(np.mean(models.wrap_angle(np.array([p[0, 2] for p in paths]) - x0[:, 2])))
    return rotate_about_start(paths, np.full(N, -2.0 * d))


def _planar_errors(poses: np.ndarray, true_xy: np.ndarray) -> np.ndarray:
    """Position errors ``‖(x̂, ŷ) − (x, y)‖`` [m]; ``poses`` (N, 3), ``true_xy`` (N, 2)."""
    return np.hypot(*(poses[:, :2] - true_xy).T)


def tangent_error(est: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """``ξ = Log(x̂⁻¹ x)`` of Pose2s (..., 3): the error in the smoother's coordinates."""
    gtsam = _gtsam()
    est, truth = np.atleast_2d(est), np.atleast_2d(truth)
    return np.array(
        [
            gtsam.Pose2.Logmap(gtsam.Pose2(*a).between(gtsam.Pose2(*b)))
            for a, b in zip(est, truth, strict=True)
        ]
    )


def final_nees(sol: Solution, truth_final: np.ndarray, est_final=None) -> tuple[float, np.ndarray]:
    """Joint NEES (3N dof) and per-robot NEES (3 dof) of the final poses, tangent coordinates.

    ``est_final`` (N, 3): the poses ``sol.final_cov`` belongs to (default the last ones).
    """
    N = len(sol.poses)
    if not np.isfinite(sol.final_cov).all():  # the marginals could not be computed
        return float("nan"), np.full(N, np.nan)
    est = np.array([p[-1] for p in sol.poses]) if est_final is None else est_final
    xi = tangent_error(est, truth_final.reshape(N, 3)).reshape(-1)
    joint = float(xi @ np.linalg.solve(sol.final_cov, xi))
    per = np.array(
        [
            xi[3 * i : 3 * i + 3]
            @ np.linalg.solve(
                sol.final_cov[3 * i : 3 * i + 3, 3 * i : 3 * i + 3], xi[3 * i : 3 * i + 3]
            )
            for i in range(N)
        ]
    )
    return joint, per


# --------------------------------------------------------------------------- Monte Carlo
def planar_team(team, suite) -> None:
    """``ValueError`` unless the smoother's planar graph is the problem.

    Every vehicle a unicycle (a Pose2), and every beacon at its observers'
    altitude, so that a 3-D range is the planar one.
    """
    layout.check_planar_poses(team, "the smoother is planar (Pose2)")
    from estimation.sensors import sensor_kinds

    kinds = list(sensor_kinds())
    table, anchors = suite.row_table(), np.asarray(suite.anchors(), float)
    for j in range(anchors.shape[0]):
        if kinds[table[j, 0]].startswith("beacon") and anchors.shape[1] > 2:
            alt = team.known_altitude(int(table[j, 1]))
            if anchors[j, 2] != alt:
                raise ValueError(
                    f"the smoother is planar (Pose2): a beacon at z = {anchors[j, 2]:g} m "
                    f"is not at vehicle {int(table[j, 1]) + 1}'s altitude {alt:g} m"
                )


def montecarlo_problem(
    states, controls, moving, config, draws, P0, r: int
) -> tuple[Problem, np.ndarray, np.ndarray]:
    """Run ``r`` of a Monte Carlo as a smoothing problem, and its initial estimate ``x0``.

    The noisy odometry and measurements are the engine's
    (:func:`estimation.testing.scaled_inputs` is the same arithmetic:
    ``ũ = u + σu · moving · n``, ``z = h(X_{k+1}) + σz · n``, ``x̂0 = X0 + P0^½ n``);
    a keyframe after every step a vehicle moves (a vehicle that holds does not
    move and gets no odometry noise: its poses are one).  Returns the problem,
    ``x̂0`` and ``kmap`` (K+1, N): the keyframe of each vehicle at each step.
    """
    from estimation.montecarlo.engine import _square_root

    X, U = np.asarray(states, float), np.asarray(controls, float)
    N = X.shape[1] // 3
    suite = config.sensors
    planar_team(config.team, suite)
    mov = np.repeat(np.asarray(moving, float), 2, axis=1)
    sig_u = np.sqrt(np.diag(config.control_cov))
    um = U + sig_u * mov * draws.odometry[r]
    z = suite.h(X[1:]) + np.sqrt(suite.variances()) * draws.measurement[r]
    measured = suite.in_range(X[1:])
    P0 = np.zeros((3 * N, 3 * N)) if P0 is None else np.asarray(P0, float)
    x0 = X[0] + _square_root(P0, 3 * N) @ draws.initial[r]
    deltas, covs = [], []
    mv = np.asarray(moving, bool)
    kmap = np.vstack([np.zeros((1, N), np.int64), np.cumsum(mv, axis=0)])
    for i in range(N):
        go = mv[:, i]
        q = (sig_u[2 * i : 2 * i + 2] * config.dt) ** 2 * np.ones((int(go.sum()), 2))
        ptr = np.arange(int(go.sum()) + 1)
        d, c = motions(np.full(int(go.sum()), config.dt), um[go, 2 * i : 2 * i + 2], q, ptr)
        deltas.append(d)
        covs.append(c)
    table, anchors, sig = suite.row_table(), suite.anchors(), np.sqrt(suite.variances())
    kinds = list(__import__("estimation.sensors", fromlist=["x"]).sensor_kinds())
    rows = []
    for k, j in zip(*np.nonzero(measured), strict=True):
        kind = kinds[table[j, 0]]
        i, t = int(table[j, 1]), int(table[j, 2])
        beacon = kind.startswith("beacon")
        rows.append(
            Row(
                kind,
                i,
                int(kmap[k + 1, i]),
                -1 if beacon else t,
                int(kmap[k + 1, t]),
                tuple(map(float, anchors[j][:2])),  # planar_team: z is the altitude
                float(z[k, j]),
                float(sig[j]),
            )
        )
    return Problem(tuple(deltas), tuple(covs), x0, P0, tuple(rows)), x0, kmap


#: The start :func:`smooth_montecarlo` names for dead reckoning from the noisy ``x̂0``.
DEAD_RECKONING = "dead-reckoning"


def smooth_montecarlo(
    states,
    controls,
    moving,
    arrival_step,
    config,
    draws,
    P0=None,
    runs: int = 50,
    starts=None,
    max_iterations: int = 100,
    posterior_mean: bool = False,
    modes: bool = False,
) -> dict:
    """Smooth the first ``runs`` runs of a Monte Carlo; final errors and NEES, and the filters'.

    Arguments as :func:`estimation.montecarlo.simulate` (the same draws give the
    same noisy odometry and measurements).  ``starts``: the initial guesses of
    LM on each run, registered filter names and :data:`DEAD_RECKONING`; default
    the scenario filter (``config.filter``) alone.  A filter's guess is its
    final estimate carried back along the run's odometry
    (:func:`back_reckoning`): its estimates along the run jump at every update
    where the odometry factors (a floor of σ 1e-4 across the track) allow none,
    which put LM's start at a cost of about 1e11 on the thesis preset, still
    unconverged after 100 iterations; carried back it starts near 1e6 and
    settles within 20.  With several starts each run keeps the solution of the
    lowest graph cost (:func:`solve_best`); ``max_iterations`` LM's cap per start.
    A vehicle's final pose is its pose at its arrival step given *all* the
    run's measurements (it holds still after arriving, with no odometry noise).
    Returns a dict of arrays:
    ``final_error`` (runs, N) [m] at each vehicle's arrival step, ``nees``
    (runs,) joint over the arrival poses (3N dof) and ``nees_vehicle`` (runs, N)
    (3 dof), both in Pose2 tangent coordinates; ``filter_final_error`` (runs, N)
    the scenario filter's on the same runs, ``filters_final_error`` every
    simulated filter's (the scenario's and the starts'); ``start`` (runs,) the
    start kept, ``objective`` (runs, starts) every start's final cost;
    ``anees`` and ``mean_final_error``.  With ``posterior_mean`` also the
    posterior mean of the final poses (:func:`estimation.posterior_mean.posterior_mean`,
    its grid centred on the solution kept): ``posterior_mean_final_error``
    (runs, N) [m], ``posterior_mean_nees`` (runs,) (3N dof, state coordinates
    ``x − x̄``, headings wrapped), ``posterior_mean_points`` and
    ``posterior_mean_edge`` (runs,) (its grid's size and the weight left at its
    edge), ``posterior_mean_modes`` (runs,) (the modes it mixes: 1 unless
    ``modes``), ``posterior_mean_anees`` and ``posterior_mean_mean_final_error``.
    With ``modes`` the posterior mean is the mixture over the distinct modes
    LM reached from the starts and from the kept solution's mirror
    (:func:`mirrored`) (:func:`estimation.posterior_mean.mixture` over
    :attr:`Solution.candidates`, the lowest cost first, then the mirror's),
    each weighted by its posterior mass; ``posterior_mean_basin_final_error``
    (runs, N) [m] is the kept solution's basin alone (without ``modes``, the
    posterior mean itself), ``posterior_mean_mirror`` (runs,) whether the
    mirror's mode was a new one.  ``ValueError`` for an unknown start.
    """
    from estimation import filters
    from estimation.montecarlo import simulate
    from estimation.montecarlo.noise import NoiseDraws

    starts = (config.filter,) if starts is None else tuple(dict.fromkeys(starts))
    if not starts:
        raise ValueError("smoother starts: expected at least one, got none")
    for name in starts:
        if name != DEAD_RECKONING:
            try:
                filters.get(name)
            except ValueError as e:
                raise ValueError(f"smoother start: {e} or {DEAD_RECKONING!r}") from None
    runs = int(min(runs, draws.runs))
    sub = NoiseDraws(draws.odometry[:runs], draws.measurement[:runs], draws.initial[:runs])
    simulated = dict.fromkeys([config.filter, *(n for n in starts if n != DEAD_RECKONING)])
    mcs = {
        name: simulate(states, controls, moving, arrival_step,
                       dataclasses.replace(config, filter=name), sub, P0, keep=runs)
        for name in simulated
    }  # fmt: skip
    X = np.asarray(states, float)
    N = X.shape[1] // 3
    arrival = np.asarray(arrival_step, int)
    err, nees, per = np.zeros((runs, N)), np.zeros(runs), np.zeros((runs, N))
    won, objective = [], np.zeros((runs, len(starts)))
    pm_err, pm_nees, pm_basin = np.zeros((runs, N)), np.zeros(runs), np.zeros((runs, N))
    pm_points, pm_edge, pm_modes = np.zeros(runs, int), np.zeros(runs), np.zeros(runs, int)
    pm_mirror = np.zeros(runs, bool)
    for r in range(runs):
        problem, _, kmap = montecarlo_problem(states, controls, moving, config, sub, P0, r)
        inits = [
            None
            if name == DEAD_RECKONING
            else tuple(
                back_reckoning(mcs[name].est_history[r][-1, 3 * i : 3 * i + 3], problem.deltas[i])
                for i in range(N)
            )
            for name in starts
        ]
        final = tuple(int(kmap[arrival[i], i]) for i in range(N))
        sol = solve_best(problem, inits, max_iterations=max_iterations, final=final)
        won.append(starts[sol.start])
        objective[r] = sol.objectives
        truth = np.concatenate([X[arrival[i], 3 * i : 3 * i + 3] for i in range(N)])
        fin = np.array([p[final[i]] for i, p in enumerate(sol.poses)])
        true_xy = truth.reshape(N, 3)[:, :2]
        err[r] = _planar_errors(fin, true_xy)
        nees[r], per[r] = final_nees(sol, truth, fin)
        if posterior_mean:
            from estimation.posterior_mean import mixture
            from estimation.posterior_mean import posterior_mean as integrate

            if modes:
                order = np.argsort(sol.objectives, kind="stable")
                mirror = solve(problem, mirrored(sol.poses, problem.x0),
                               max_iterations=max_iterations, marginals=False)  # fmt: skip
                centers = [sol.candidates[j] for j in order] + [mirror.poses]
                pm = mixture(problem, centers, final=final)
                pm_modes[r] = len(pm.components)
                pm_mirror[r] = len(centers) - 1 in pm.centers
                basin = pm.components[0].final  # the kept solution's basin alone
            else:
                pm = integrate(problem, sol.poses, final=final)
                pm_modes[r] = 1
                basin = pm.final
            pm_err[r] = _planar_errors(pm.final, true_xy)
            pm_basin[r] = _planar_errors(basin, true_xy)
            e = truth - pm.final.reshape(-1)
            e[2::3] = models.wrap_angle(e[2::3])
            pm_nees[r] = float(e @ np.linalg.solve(pm.cov, e))
            pm_points[r], pm_edge[r] = pm.points, pm.edge
    ferrs = {name: mc.final_error() for name, mc in mcs.items()}
    mean_block = (
        {
            "posterior_mean_final_error": pm_err,
            "posterior_mean_nees": pm_nees,
            "posterior_mean_points": pm_points,
            "posterior_mean_edge": pm_edge,
            "posterior_mean_modes": pm_modes,
            "posterior_mean_basin_final_error": pm_basin,
            "posterior_mean_mirror": pm_mirror,
            "posterior_mean_mean_final_error": float(pm_err.mean()),
            "posterior_mean_anees": float(pm_nees.mean()),
            "posterior_mean_coordinates": "state (x − x̄, headings wrapped)",
        }
        if posterior_mean
        else {}
    )
    return mean_block | {
        "runs": runs,
        "final_error": err,
        "nees": nees,
        "nees_dof": 3 * N,
        "nees_vehicle": per,
        "filter_final_error": ferrs[config.filter],
        "filters_final_error": ferrs,
        "starts": starts,
        "start": np.array(won),
        "objective": objective,
        "mean_final_error": float(err.mean()),
        "filter_mean_final_error": float(ferrs[config.filter].mean()),
        "anees": float(nees.mean()) if np.isfinite(nees).all() else None,
        "coordinates": "Pose2 tangent (x = x̂ Exp(ξ))",
    }
