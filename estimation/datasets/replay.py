"""A recorded MRCLAM log through the compiled filters: the same kernels as the Monte Carlo.

The team is N unicycles (:mod:`estimation.models.unicycle`), one per robot; the
sensor suite has, for every ordered robot pair (i, j), a range row and a
bearing row (:class:`~estimation.sensors.Range`, :class:`~estimation.sensors.Bearing`)
and, for every robot and landmark, a beacon range and a beacon bearing row
(:class:`~estimation.sensors.BeaconRange`,
:class:`~estimation.sensors.BeaconBearing`).  One camera detection is one
observation: its range and bearing rows, updated together.

Time.  Every measurement comes in at its own stamp: the filter predicts from
stamp to stamp (every odometry stamp, every measurement stamp, and a grid of
``step`` seconds in between, so no Euler step is longer than ``step``), with the
commanded controls held between odometry stamps (zero-order hold).  The
odometry noise is white with a spectral density (``q = σ² Δt_ref`` for the
noise table's per-step σ at its step ``Δt_ref``), so the predicted covariance
does not depend on how the time is cut (:func:`estimation.compiled_kernels.replay_run`).

Start.  The filter and the dead reckoning start from the ground truth at
``t0``, the first time every robot's ground truth is defined (the latest first
stamp, unless a robot's track is in a gap longer than ``truth_gap`` there:
:meth:`~estimation.datasets.mrclam.MrclamLog.span`), with covariance
``diag(σ_p², σ_p², σ_θ²)`` per robot (default 0.01 m, 0.01 rad: the motion
capture's accuracy, not knowledge a robot would have).

Gate.  An observation is dropped when its innovation's squared Mahalanobis
distance ``yᵀ (H P Hᵀ + R)⁻¹ y`` exceeds the χ² quantile ``gate`` (default
0.999, 2 dof): a few per cent of the camera's ranges are off by more than 0.5 m.
"""

from __future__ import annotations

import itertools
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np

from estimation import compiled, filters, models
from estimation.datasets.mrclam import MrclamLog
from estimation.montecarlo.result import chi2_quantile
from estimation.sensors import (
    BeaconBearing,
    BeaconRange,
    Bearing,
    Range,
    SensorSuite,
    sigma_problem,
)
from estimation.tables import Table, read_toml

#: Which measurements a replay uses.
MEASUREMENTS = ("robots", "landmarks", "both")


@dataclass(frozen=True)
class ReplayNoise:
    """The replay's noise table: a scenario-style ``[noise]`` table plus its step.

    Attributes
    ----------
    sigma_speed, sigma_turn_rate : float
        Odometry σ per step of ``dt`` [m/s, rad/s]: the control noise's spectral
        density is ``σ² dt``.
    sigma_range : float
        Camera range σ [m].
    sigma_bearing : float
        Camera bearing σ [rad].
    dt : float
        The step the odometry σ refer to [s].
    speed_scale, turn_rate_scale : float
        The robots' motion per commanded motion: the replay feeds the filter
        ``(k_v v, k_ω ω)`` (1: the commands as logged).
    detection_interval : float
        At most one detection of the same target by the same robot per this many
        seconds [s] (0: every detection).  The camera's errors on one target are
        correlated from one frame to the next (on mrclam6 the range residuals of
        consecutive detections less than 0.5 s apart correlate at 0.96), and a
        filter that takes them as independent believes itself far better than it is.
    """

    sigma_speed: float = 0.1
    sigma_turn_rate: float = 0.5
    sigma_range: float = 0.12
    sigma_bearing: float = 0.03
    dt: float = 0.02
    speed_scale: float = 1.0
    turn_rate_scale: float = 1.0
    detection_interval: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name.startswith("sigma_") and (problem := sigma_problem(v)) is not None:
                raise ValueError(f"noise {f.name}: {problem}")  # a scenario σ's rule
            low = 0 if f.name == "detection_interval" else np.nextafter(0, 1)
            what = "non-negative" if low == 0 else "positive"
            if isinstance(v, bool) or not isinstance(v, int | float) or not (low <= v < np.inf):
                raise ValueError(f"noise {f.name}: expected a {what} finite number, got {v!r}")

    @property
    def scale(self) -> tuple[float, float]:
        """``(k_v, k_ω)``."""
        return (self.speed_scale, self.turn_rate_scale)

    def density(self, robots: int) -> np.ndarray:
        """Spectral density of each control, ``σ² dt``, shape (2N,)."""
        return np.array([self.sigma_speed**2, self.sigma_turn_rate**2] * robots) * self.dt

    def to_toml(self, comment: str = "") -> str:
        """The table as TOML (``dt`` at the top, ``[noise]`` below)."""
        lines = [f"# {c}" for c in comment.splitlines()]
        lines += [f"dt = {self.dt!r}  # [s] the step the odometry sigmas refer to", "", "[noise]"]
        units = {
            "sigma_speed": "m/s",
            "sigma_turn_rate": "rad/s",
            "sigma_range": "m",
            "sigma_bearing": "rad",
            "speed_scale": "1",
            "turn_rate_scale": "1",
            "detection_interval": "s",
        }
        for k, unit in units.items():
            lines.append(f"{k} = {getattr(self, k)!r}  # [{unit}]")
        return "\n".join(lines) + "\n"

    @classmethod
    def read(cls, path: str | Path) -> ReplayNoise:
        """Read a noise table written by :meth:`to_toml`, by the scenario's rules.

        The same reader as a scenario's ``[noise]`` (:class:`estimation.tables.Table`):
        a missing key takes its default, every σ is checked as a scenario's σ.

        Raises
        ------
        ValueError
            (:class:`~estimation.tables.ScenarioError`) naming the file and the key.
        """
        path = Path(path)
        top = Table.of(read_toml(path, str(path)), str(path), "", ("dt", "noise"))
        names = [f.name for f in fields(cls)]
        table = top.table("noise", [k for k in names if k != "dt"])
        default = cls()
        values = {"dt": top.number("dt", default.dt, positive=True)}
        for k in names:
            if k == "dt":
                continue
            if k.startswith("sigma_"):
                values[k] = table.sigma(k, getattr(default, k))
            else:
                nonneg = k == "detection_interval"
                values[k] = table.number(
                    k, getattr(default, k), positive=not nonneg, nonnegative=nonneg
                )
        return cls(**values)


@dataclass(frozen=True)
class Observations:
    """Every camera detection used, in time order.

    ``t`` (O,) [s], ``observer`` (O,) robot index, ``target`` (O,) robot index or
    −1, ``landmark`` (O,) subject or −1, ``z`` (O, 2) range [m] and bearing [rad],
    ``rows`` (O, 2) the suite rows they are.
    """

    t: np.ndarray
    observer: np.ndarray
    target: np.ndarray
    landmark: np.ndarray
    z: np.ndarray
    rows: np.ndarray


def suite_for(log: MrclamLog, noise: ReplayNoise) -> tuple[SensorSuite, dict]:
    """The sensor suite of a log and the rows of each ``(observer, subject)``.

    Returns the suite and ``{(i, subject): (range row, bearing row)}`` (``i`` 0-based,
    ``subject`` a robot's or a landmark's number).
    """
    N = log.size
    pairs = tuple(itertools.combinations(range(N), 2))
    comps, lookup, row = [], {}, 0
    if pairs:
        comps += [
            Range(noise.sigma_range, pairs),
            Range(noise.sigma_range, tuple((j, i) for i, j in pairs)),
        ]
        comps.append(Bearing(noise.sigma_bearing, pairs))
        P = len(pairs)
        for p, (i, j) in enumerate(pairs):
            lookup[(i, j + 1)] = (p, 2 * P + 2 * p)
            lookup[(j, i + 1)] = (P + p, 2 * P + 2 * p + 1)
        row = 4 * P
    robots = tuple(range(N))
    for s, pos in sorted(log.landmarks.items()):
        comps.append(BeaconRange(noise.sigma_range, pos, robots))
        comps.append(BeaconBearing(noise.sigma_bearing, pos, robots))
        for i in robots:
            lookup[(i, s)] = (row + i, row + N + i)
        row += 2 * N
    return SensorSuite(tuple(comps)), lookup


def thin(m: np.ndarray, interval: float) -> np.ndarray:
    """Rows of one robot's detections ``m`` (time-sorted ``t, subject, …``) kept, a bool mask.

    The first detection of each subject is kept, then each one at least
    ``interval`` [s] after the last kept of that subject (0: all kept).
    """
    keep = np.ones(len(m), dtype=bool)
    if interval > 0:
        last: dict[float, float] = {}
        for k in range(len(m)):
            t, s = m[k, 0], m[k, 1]
            keep[k] = t - last.get(s, -np.inf) >= interval
            if keep[k]:
                last[s] = t
    return keep


def observations(
    log: MrclamLog,
    lookup: dict,
    measurements: str,
    t0: float,
    t1: float,
    interval: float = 0.0,
) -> tuple[Observations, int]:
    """The detections in ``(t0, t1]`` of the kind ``measurements`` (robots, landmarks, both).

    Thinned to one per robot and target per ``interval`` seconds (:func:`thin`);
    returns them and the number thinned out.
    """
    if measurements not in MEASUREMENTS:
        raise ValueError(
            f"expected measurements in {', '.join(MEASUREMENTS)}, got {measurements!r}"
        )
    parts, thinned = [], 0
    for i, r in enumerate(log.robots):
        m = r.measurements
        m = m[(m[:, 0] > t0) & (m[:, 0] <= t1)]
        is_robot = m[:, 1] <= log.size
        if measurements == "robots":
            m = m[is_robot]
        elif measurements == "landmarks":
            m = m[~is_robot]
        keep = thin(m, interval)
        thinned += int((~keep).sum())
        m = m[keep]
        parts.append(np.column_stack([m, np.full(len(m), i)]))
    a = np.concatenate(parts) if parts else np.zeros((0, 5))
    a = a[np.argsort(a[:, 0], kind="stable")]
    obs, subj = a[:, 4].astype(np.int64), a[:, 1].astype(np.int64)
    rows = np.array([lookup[(o, s)] for o, s in zip(obs, subj, strict=True)], np.int64)
    robot = subj <= log.size
    out = Observations(
        t=a[:, 0],
        observer=obs,
        target=np.where(robot, subj - 1, -1),
        landmark=np.where(robot, -1, subj),
        z=a[:, 2:4].copy(),
        rows=rows.reshape(-1, 2),
    )
    return out, thinned


@dataclass(frozen=True)
class ReplayResult:
    """A replay's record.

    ``t`` (T,) record times [s] (the grid of ``step``), ``truth`` (T, 3N)
    interpolated ground truth (NaN in its gaps), ``est`` (T, 3N), ``cov`` (T, 3N,
    3N), ``dead_reckoning`` (T, 3N); ``observations`` and their ``status`` (0 used,
    1 gated by χ², 2 on top of its target); the settings; the start ``x0``, ``P0``;
    ``thinned`` the detections left out by the noise table's ``detection_interval``.
    """

    t: np.ndarray
    truth: np.ndarray
    est: np.ndarray
    cov: np.ndarray
    dead_reckoning: np.ndarray
    observations: Observations
    status: np.ndarray
    filter: str
    measurements: str
    step: float
    gate: float
    noise: ReplayNoise
    steps: int
    x0: np.ndarray
    P0: np.ndarray
    thinned: int = 0

    @property
    def robots(self) -> int:
        """Number of robots N."""
        return self.est.shape[1] // 3


def timeline(
    log: MrclamLog, stamps: np.ndarray, t0: float, t1: float, step: float, scale=(1.0, 1.0)
):
    """The prediction times ``T``, held controls ``U`` (S, 2N), ``moving`` (S, N) and the grid.

    ``T`` is every grid time ``t0 + k step ≤ t1``, every odometry stamp and every
    ``stamps`` between; ``U[k]`` the commands in force at ``T[k]`` (zero-order
    hold) times ``scale`` (speed, turn rate); ``moving[k, i]``: robot i is
    commanded to move (no odometry noise otherwise).
    """
    N = log.size
    grid = t0 + step * np.arange(int(np.floor((t1 - t0) / step + 1e-9)) + 1)
    T = np.unique(np.concatenate([grid, stamps] + [r.odometry[:, 0] for r in log.robots]))
    T = T[(T >= t0) & (T <= grid[-1])]
    U = np.concatenate([r.command_at(T[:-1]) * scale for r in log.robots], axis=1)
    moving = (U.reshape(len(U), N, 2) != 0).any(axis=2)
    return T, U, moving, grid


def initial_covariance(robots: int, sigma_position: float, sigma_heading: float) -> np.ndarray:
    """``diag(σp², σp², σθ², …)`` for N robots, shape (3N, 3N)."""
    return np.diag([sigma_position**2, sigma_position**2, sigma_heading**2] * robots)


def run_filter(
    filter_name: str,
    suite: SensorSuite,
    team: models.Team,
    step: float,
    T: np.ndarray,
    U: np.ndarray,
    moving: np.ndarray,
    t_obs: np.ndarray,
    obs_rows: np.ndarray,
    obs_z: np.ndarray,
    rec: np.ndarray,
    density: np.ndarray,
    x0: np.ndarray,
    P0: np.ndarray,
    threshold: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The compiled replay kernel (``replay_run``) of ``filter_name`` over prepared arrays.

    ``T`` (S+1,) prediction times [s], ``U`` (S, 2N) the controls held over each
    interval, ``moving`` (S, N); observation o measured at its time ``t_obs[o]``
    (one of ``T``, increasing) with suite rows ``obs_rows[o]`` and values
    ``obs_z[o]``; the records at ``T[rec]``; control spectral density ``density``
    (2N,); the start ``x0``, ``P0``; the χ² ``threshold`` of one observation.
    Returns the estimates, covariances (state coordinates) and dead reckoning at
    the records, and each observation's status (0 used, 1 gated, 2 on its target).
    """
    k_of = np.searchsorted(T, t_obs) - 1  # observation o is measured at T[k + 1]
    ptr = np.searchsorted(k_of, np.arange(len(T) + 1), side="left").astype(np.int64)
    c = compiled.contiguous
    n, r = len(x0), int(np.count_nonzero(rec))
    out = (
        np.empty((r, n)),
        np.empty((r, n, n)),
        np.empty((r, n)),
        np.full(len(t_obs), -1, np.int64),
    )
    compiled.kernels(filter_name).replay_run(
        c(T, np.float64),
        c(U, np.float64),
        c(moving, np.float64),
        ptr,
        c(obs_rows, np.int64),
        c(obs_z, np.float64),
        c(rec, np.bool_),
        c(density, np.float64),
        c(x0, np.float64),
        c(P0, np.float64),
        float(threshold),
        compiled.pack_rows(suite, step, team, filter_name),
        compiled.pack_team(team),
        out,
    )
    return out


def warm_up(filter_name: str = filters.DEFAULT) -> None:
    """Compile (first run after install) or load a filter's replay kernel, on a two-step log.

    One specialisation serves every log: the sensor kinds are dispatched at run
    time, so two robots with one range and bearing detection compile what five
    robots and fifteen landmarks use.
    """
    suite = SensorSuite((Range(0.1, ((0, 1),)), Bearing(0.03, ((0, 1),))))
    T = np.array([0.0, 0.1, 0.2])
    U = np.tile([0.1, 0.0, 0.1, 0.0], (2, 1))
    run_filter(
        filter_name, suite, models.Team.uniform(2), 0.1, T, U, np.ones((2, 2)),
        np.array([0.2]), np.array([[0, 1]]), np.array([[1.0, 0.0]]), np.ones(3, bool),
        np.full(4, 1e-3), np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0]), np.eye(6) * 1e-4, np.inf,
    )  # fmt: skip


def replay(
    log: MrclamLog,
    measurements: str = "both",
    filter_name: str = filters.DEFAULT,
    noise: ReplayNoise | None = None,
    step: float = 0.02,
    seconds: float | None = None,
    gate: float = 0.999,
    sigma_position0: float = 0.01,
    sigma_heading0: float = 0.01,
    truth_gap: float = 0.5,
) -> ReplayResult:
    """Run the filter ``filter_name`` over ``log`` (module docstring: time, start, gate).

    Parameters
    ----------
    step : float
        Longest prediction step and the record grid [s].
    seconds : float, optional
        Only the first ``seconds`` from ``t0``; default the whole common span.
    gate : float
        χ² probability of the gate (2 dof per detection); 1 turns it off.
    truth_gap : float
        Ground truth interpolated over gaps up to this long, NaN in longer ones [s].

    Raises
    ------
    ValueError
        A bad setting or unknown filter (the message says which).
    """
    noise = ReplayNoise() if noise is None else noise
    filters.get(filter_name)
    if not (0 < step < np.inf) or (seconds is not None and not (0 < seconds < np.inf)):
        raise ValueError(f"expected a positive step and seconds, got {step!r}, {seconds!r}")
    if not (0 < gate <= 1):
        raise ValueError(f"expected the gate's probability in (0, 1], got {gate!r}")
    t0, t1 = log.span(truth_gap)
    if seconds is not None:
        t1 = min(t1, t0 + seconds)
    N = log.size
    team = models.Team.uniform(N)
    suite, lookup = suite_for(log, noise)
    obs, thinned = observations(log, lookup, measurements, t0, t1, noise.detection_interval)
    T, U, moving, grid = timeline(log, obs.t, t0, t1, step, noise.scale)
    keep = obs.t <= grid[-1]
    obs = Observations(**{k: v[keep] for k, v in asdict(obs).items()})
    rec = np.isin(T, grid)
    truth = np.concatenate([r.pose_at(grid, truth_gap) for r in log.robots], axis=1)
    x0 = np.concatenate([r.pose_at(np.array([t0]))[0] for r in log.robots])
    P0 = initial_covariance(N, sigma_position0, sigma_heading0)
    threshold = chi2_quantile(gate, 2) if gate < 1 else np.inf
    out = run_filter(
        filter_name, suite, team, step, T, U, moving, obs.t, obs.rows, obs.z, rec,
        noise.density(N), x0, P0, threshold,
    )  # fmt: skip
    est, cov, dr, status = out
    return ReplayResult(
        grid,
        truth,
        est,
        cov,
        dr,
        obs,
        status,
        filter_name,
        measurements,
        step,
        gate,
        noise,
        len(T) - 1,
        x0,
        P0,
        thinned,
    )


def pose_errors(result: ReplayResult, est: np.ndarray | None = None) -> np.ndarray:
    """``(x̂ − x, ŷ − y, wrap(θ̂ − θ))`` per robot, shape (T, N, 3) (NaN where no truth)."""
    est = result.est if est is None else est
    e = (est - result.truth).reshape(len(result.t), result.robots, 3)
    e[..., 2] = models.wrap_angle(e[..., 2])
    return e


def metrics(result: ReplayResult) -> dict:
    """The replay's numbers: RMSE, dead reckoning, ANEES (pose, 3 dof), measurements used.

    ``team_rmse = sqrt(mean_{t,i} ‖p̂_i − p_i‖²)`` over the record grid where the
    ground truth is defined [m]; per robot the same over t and the final error
    ``‖p̂_i − p_i‖`` at the last record time with truth; ``anees = mean_{t,i}
    e_iᵀ P_ii⁻¹ e_i`` with ``e_i`` the pose error and ``P_ii`` the robot's 3×3
    block, both in the filter's own error coordinates (:attr:`Filter.coordinates`,
    e.g. the InEKF's invariant ones); ``anees_state_coordinates`` the same with
    ``(x̂ − x, ŷ − y, θ̂ − θ wrapped)``.
    """
    e = pose_errors(result)
    d = pose_errors(result, result.dead_reckoning)
    ok = np.isfinite(e).all(axis=2)  # (T, N)
    sq = np.where(ok, (e[..., :2] ** 2).sum(-1), np.nan)
    dsq = np.where(ok, (d[..., :2] ** 2).sum(-1), np.nan)
    N = result.robots

    def nees_of(e, P):
        blocks = np.stack([P[:, 3 * i : 3 * i + 3, 3 * i : 3 * i + 3] for i in range(N)], 1)
        ee = np.where(ok[..., None], e.reshape(len(e), N, 3), 0.0)
        out = np.einsum("tni,tni->tn", ee, np.linalg.solve(blocks, ee[..., None])[..., 0])
        return np.where(ok, out, np.nan)

    f = filters.get(result.filter)
    truth = np.where(np.isfinite(result.truth), result.truth, result.est)
    e_own, P_own = f.nees_inputs(result.est, truth, result.cov)
    nees = nees_of(np.asarray(e_own), np.asarray(P_own))
    nees_state = nees_of(e.reshape(len(e), -1), result.cov)
    robots = []
    for i in range(N):
        last = np.flatnonzero(ok[:, i])[-1]
        robots.append(
            {
                "robot": i + 1,
                "rmse": float(np.sqrt(np.nanmean(sq[:, i]))),
                "final_error": float(np.sqrt(sq[last, i])),
                "dead_reckoning_rmse": float(np.sqrt(np.nanmean(dsq[:, i]))),
                "anees": float(np.nanmean(nees[:, i])),
            }
        )
    st = result.status
    kinds = {
        "robots": result.observations.target >= 0,
        "landmarks": result.observations.landmark >= 0,
    }
    return {
        "team_rmse": float(np.sqrt(np.nanmean(sq))),
        "dead_reckoning_team_rmse": float(np.sqrt(np.nanmean(dsq))),
        "anees": float(np.nanmean(nees)),
        "anees_dof": 3,
        "anees_coordinates": f.coordinates,
        "anees_state_coordinates": float(np.nanmean(nees_state)),
        "measurements_used": int((st == 0).sum()),
        "gated": int((st == 1).sum()),
        "gated_on_target": int((st == 2).sum()),
        "thinned": result.thinned,
        "used_by_kind": {k: int(((st == 0) & v).sum()) for k, v in kinds.items()},
        "robots": robots,
        "filter": result.filter,
        "measurements": result.measurements,
        "seconds": float(result.t[-1] - result.t[0]),
        "step": result.step,
        "prediction_steps": result.steps,
        "gate_probability": result.gate,
        "noise": asdict(result.noise),
    }
