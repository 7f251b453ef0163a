"""The posterior mean of the final poses: the smoother's graph integrated over the initial headings.

The batch smoother (:mod:`estimation.smoother`) finds the MAP of the whole
trajectory, the mode of ``p(X | z) ∝ exp(−E(X))`` with ``E`` the graph's cost
``½ Σ ‖whitened residual‖²``.  The estimate of least mean-square error is the
posterior *mean* ``E[x_final | z]`` instead, and the two part where the
posterior is far from Gaussian.  On a range-only pair with an uncertain
initial heading it is: a heading error δ bends a 4 km path into a banana, and
along the common heading the cost is nearly flat.

What makes the posterior non-Gaussian is the initial headings ``θ`` (one per
robot): fixed, the rest ``Y`` of the graph (positions, later headings, beacons)
is nearly linear.  So, as in the integrated nested Laplace approximation
(H. Rue, S. Martino, N. Chopin, "Approximate Bayesian inference for latent
Gaussian models by using integrated nested Laplace approximations", JRSS B
71(2), 2009, §3.1 and §6.5), the headings are integrated on a grid and ``Y``
by Laplace's method (L. Tierney, J. B. Kadane, "Accurate approximations for
posterior moments and marginal densities", JASA 81, 1986):

* **Directions.** At the MAP (``center``) the initial headings' marginal
  covariance ``Σθ = V Λ Vᵀ`` (the graph eliminated with the first poses last).
  The grid lives in ``z``, ``θ(z) = θ* + V_k Λ_k^½ z`` over the ``k`` columns of
  ``V`` of largest variance (``directions``; ``k = N`` is every heading, fewer
  leaves the well determined ones to Laplace's method).
* **Conditional smoother.** At each ``z`` a factor ``(V_kᵀ (θ − θ*) − Λ_k^½ z) / σ_t``
  with ``σ_t = TIGHT Λ_k^½`` holds the headings, and Gauss–Newton (sparse
  Cholesky, QR if Cholesky refuses) solves the graph from the neighbour's
  solution, each robot's path rotated about its first position by the step in
  its heading.  Its cost ``E_z`` (of the smoother's own graph, without that
  factor) and ``log |R_z|``, ``R_z`` the square-root information of the
  linearised graph there, give the Laplace marginal
  ``log p(z | data) = −E_z − log |R_z| + const``: ``|R|² = det H`` of the whole
  graph, which is ``det H_YY · σ_t⁻²ᵏ (1 + O(TIGHT²))``, a constant over the
  grid.
* **Grid.** ``z`` on the lattice ``step · ℤᵏ``, explored outward from ``z = 0``
  while a point's log weight is within ``drop`` of the largest so far (Rue et
  al.'s rule; their δz = 1, δπ = 2.5).  A uniform lattice is the trapezoidal
  rule, which converges exponentially fast in the step for a smooth integrand
  that decays (L. N. Trefethen, J. A. C. Weideman, "The exponentially
  convergent trapezoidal rule", SIAM Review 56(3), 2014).
* **Mean.** ``E[x_f | data] ≈ Σ w_z μ_z / Σ w_z``, ``μ_z`` the conditional mode
  of the final poses (the conditional mean to Laplace's order), headings by
  their circular mean; the covariance the mixture's
  ``Σ w_z (C_z + (μ_z − x̄)(μ_z − x̄)ᵀ)``, ``C_z`` the conditional covariance, in
  state coordinates ``(x, y, θ)`` (GTSAM's tangent ``ξ`` at ``μ_z`` mapped by
  ``blockdiag(R(θ_z), 1)``).
* **Mass.** ``Σ_z exp(ell_z) (step / TIGHT)ᵏ`` is the lattice's posterior mass
  up to a constant of the graph, whatever its centre (the holding factor's σ
  is proportional to ``Λ_k^½``, which cancels the Jacobian ``|Λ_k|^½`` of
  ``θ(z)``): lattices about different modes can be weighed against each other.
* **Modes.** A lattice explores the basin of its centre.  :func:`mixture`
  integrates about each of several centres (the LM solutions from several
  starts), drops lattices of a basin already held, and mixes the rest by
  their mass.  On two vehicles flying abeam on range only the posterior has
  two modes where their headings differ: the ranges see the common heading
  ``θ̄`` only through ``cos θ̄``, so ``±θ̄`` (about the heading that flies
  square to the baseline) fit them alike.

Needs the optional extra ``coopnav[smoother]`` (``gtsam``).
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np

from estimation import models, smoother

#: Width of the heading-holding factor as a fraction of the direction's Laplace σ.
TIGHT = 1e-4
#: Gauss–Newton stops when the cost falls by less than this [cost units, nats].
COST_TOL = 1e-4


@dataclass(frozen=True)
class PosteriorMean:
    """The posterior mean of the final poses and how it was integrated.

    ``final`` (N, 3): the mean final pose of each robot, ``(x, y)`` [m] and the
    circular mean heading [rad]; ``cov`` (3N, 3N): the posterior covariance of
    the final poses in state coordinates ``(x, y, θ)`` about ``final``
    [m², rad²].  ``directions`` (N, k): the grid's heading directions (columns,
    unit); ``scales`` (k,): their Laplace σ at the MAP [rad]; ``z`` (P, k),
    ``log_weight`` (P,) (normalised so that the largest is 0) and ``finals``
    (P, N, 3): every grid point, its log weight and its conditional final poses.
    ``ess``: Kish's effective number of points ``(Σw)² / Σw²``; ``edge``: the
    largest weight among the points on the lattice's open edge (a neighbour
    not evaluated), relative to the largest weight (small: the grid holds the
    posterior; at most ``e^−drop`` unless ``max_points`` cut the exploration);
    ``iterations``: Gauss–Newton's iterations over all points; ``center``
    (N,): the first headings ``θ*`` the grid is centred on [rad], ``step`` its
    lattice step (in ``z``); ``log_mass``:
    the log of the posterior mass the lattice holds, up to a constant of the
    problem (the same for every lattice on one graph, whatever its centre,
    directions or step), so that lattices about different modes can be
    weighted against each other (:func:`mixture`).
    """

    final: np.ndarray
    cov: np.ndarray
    directions: np.ndarray
    scales: np.ndarray
    z: np.ndarray
    log_weight: np.ndarray
    finals: np.ndarray
    ess: float
    edge: float
    iterations: int
    center: np.ndarray
    step: float
    log_mass: float = 0.0

    def covers(self, paths, tol: float, final=None) -> bool:
        """Whether ``paths`` (one per robot) lie in this lattice's basin.

        Their first headings fall within half a step of a grid point (in the
        grid's ``z``) whose conditional final poses are within ``tol``
        posterior σ of theirs (in :attr:`cov`, per degree of freedom);
        ``final[i]``: robot i's final keyframe (default its last).
        """
        th = np.array([p[0, 2] for p in paths])
        z = self.directions.T @ models.wrap_angle(th - self.center) / self.scales
        near = np.all(np.abs(self.z - z) <= 0.5 * self.step + 1e-12, axis=1)
        last = [len(p) - 1 for p in paths] if final is None else final
        fin = np.array([p[int(k)] for p, k in zip(paths, last, strict=True)])
        return any(_close(self.finals[q], fin, self.cov, tol) for q in np.flatnonzero(near))

    @property
    def points(self) -> int:
        """The number of grid points."""
        return len(self.log_weight)


def _check(problem, center, directions, step, drop, max_points, final):
    """``ValueError`` for arguments :func:`posterior_mean` cannot take."""
    N = problem.robots
    if final is not None:
        sizes = [len(d) + 1 for d in problem.deltas]
        if len(final) != N or not all(0 <= int(f) < s for f, s in zip(final, sizes, strict=True)):
            raise ValueError(
                f"posterior_mean: final: expected one keyframe per robot, 0 to its last "
                f"({', '.join(str(s - 1) for s in sizes)}), got {tuple(final)}"
            )
    if center is None or len(center) != N:
        got = "None" if center is None else f"{len(center)} paths"
        raise ValueError(f"posterior_mean: center: expected one path per robot ({N}), got {got}")
    for i, p in enumerate(center):
        want = (len(problem.deltas[i]) + 1, 3)
        if np.shape(p) != want or not np.isfinite(p).all():
            raise ValueError(
                f"posterior_mean: center[{i}]: expected finite poses of shape {want}, "
                f"got shape {np.shape(p)}" + ("" if np.shape(p) != want else " with NaN/inf")
            )
    if isinstance(directions, bool) or not isinstance(directions, int | np.integer):
        raise ValueError(f"posterior_mean: directions: expected an integer, got {directions!r}")
    if not 1 <= directions <= N:
        raise ValueError(f"posterior_mean: directions: expected 1 to {N}, got {directions}")
    if not (np.isfinite(step) and step > 0):
        raise ValueError(f"posterior_mean: step: expected a finite value > 0, got {step}")
    if not (np.isfinite(drop) and drop > 0):
        raise ValueError(f"posterior_mean: drop: expected a finite value > 0, got {drop}")
    if max_points < 1:
        raise ValueError(f"posterior_mean: max_points: expected at least 1, got {max_points}")


class _Graph:
    """The smoother's graph of one problem, its orderings and a Gauss–Newton solver."""

    def __init__(self, problem, robust, final=None):
        gtsam = smoother._gtsam()
        self.gtsam = gtsam
        self.N = problem.robots
        self.sizes = [len(d) + 1 for d in problem.deltas]
        self.graph, self.beacons = smoother._graph(problem, robust)
        beacon_keys = list(self.beacons.keys())
        steps = max(self.sizes)
        # time-major, the last poses last (then the beacons): the final poses' marginal
        # is the tail of the elimination; reversed, the first poses are.
        forward = [
            smoother._key(i, k) for k in range(steps) for i in range(self.N) if k < self.sizes[i]
        ]
        final = [s - 1 for s in self.sizes] if final is None else final
        self.last = [smoother._key(i, int(final[i])) for i in range(self.N)]
        self.first = [smoother._key(i, 0) for i in range(self.N)]
        self.pose_keys = set(forward)
        body = [k for k in forward if k not in set(self.last)]
        self.forward = self._ordering(body + self.last + beacon_keys)
        rev = [k for k in reversed(forward) if k not in set(self.first)]
        self.backward = self._ordering(rev + self.first + beacon_keys)

    def _ordering(self, keys):
        o = self.gtsam.Ordering()
        for k in keys:
            o.push_back(k)
        return o

    def values(self, paths):
        """GTSAM values of robot paths ``paths[i]`` (K_i+1, 3) and the beacons."""
        v = self.gtsam.Values(self.beacons)
        for i, p in enumerate(paths):
            for k, q in enumerate(p):
                v.insert(smoother._key(i, k), self.gtsam.Pose2(*q))
        return v

    def rotated(self, values, dtheta):
        """``values`` with robot i's path rotated by ``dtheta[i]`` about its first position."""
        paths = smoother._poses(values, self.sizes)
        return self.values(smoother.rotate_about_start(paths, dtheta))

    def eliminate(self, graph, values, ordering):
        """Linearise at ``values`` and eliminate in ``ordering`` (sparse Cholesky, QR if refused).

        Returns ``(net, log_det_R, Lambda_tail)``: the Bayes net, ``log |R|`` of
        its square-root information (``½ log det H``), and the information of the
        ordering's last :attr:`N` poses and the beacons after them (their
        marginal, from the tail of the net), in ordering order.
        """
        gtsam = self.gtsam
        lin = graph.linearize(values)
        try:
            net = lin.eliminateSequential(ordering)
        except RuntimeError:  # Cholesky refuses a badly conditioned system
            net = lin.eliminateSequential(ordering, gtsam.EliminateQR)
        log_det = net.logDeterminant()
        if not np.isfinite(log_det):  # QR: diagonals of either sign
            log_det = sum(
                float(np.sum(np.log(np.abs(np.diag(net.at(j).R()))))) for j in range(net.size())
            )
        tail = self.N + len(self.beacons.keys())
        keys = [ordering.at(j) for j in range(ordering.size() - tail, ordering.size())]
        dims = [3 if j < self.N else 2 for j in range(tail)]
        col = dict(zip(keys, np.cumsum([0, *dims[:-1]]), strict=True))
        R = np.zeros((sum(dims), sum(dims)))
        row = 0
        for j in range(net.size() - tail, net.size()):
            c = net.at(j)
            A, _ = c.jacobian()
            at = 0
            for key in c.keys():
                d = 3 if key in self.pose_keys else 2
                R[row : row + A.shape[0], col[key] : col[key] + d] = A[:, at : at + d]
                at += d
            row += A.shape[0]
        return net, float(log_det), R.T @ R

    def solve(self, graph, values, max_iterations):
        """Gauss–Newton from ``values`` with a halving line search.

        Returns ``(values, iterations, log|R|, Λ)``: ``log |R|`` and the final
        poses' (and beacons') marginal information ``Λ`` at the last
        linearisation point, within :data:`COST_TOL` of the solution.
        """
        cost = graph.error(values)
        for its in range(1, max_iterations + 1):
            net, log_det, Lam = self.eliminate(graph, values, self.forward)
            delta = net.optimize()
            alpha = 1.0
            for _ in range(30):
                trial = values.retract(delta if alpha == 1.0 else delta.scale(alpha))
                c = graph.error(trial)
                if c <= cost:
                    break
                alpha /= 2
            else:
                return values, its, log_det, Lam
            values, fell, cost = trial, cost - c, c
            if fell < COST_TOL:
                return values, its, log_det, Lam
        net, log_det, Lam = self.eliminate(graph, values, self.forward)
        return values, max_iterations, log_det, Lam


def _factor(gtsam, first, V, target, sigmas, theta_star):
    """The factor ``(Vᵀ wrap(θ − θ*) − target) / σ`` on the robots' first headings."""

    def error(this, values, H):
        th = np.array([values.atPose2(k).theta() for k in first])
        e = V.T @ models.wrap_angle(th - theta_star) - target
        if H is not None:
            for i in range(len(first)):
                H[i] = np.column_stack([np.zeros((V.shape[1], 2)), V[i]])
        return e

    return gtsam.CustomFactor(gtsam.noiseModel.Diagonal.Sigmas(sigmas), list(first), error)


def _moments(w, finals, covs):
    """The mean and covariance of a mixture of final poses (state coordinates).

    ``w`` (P,) weights summing to 1, ``finals`` (P, N, 3) the components' means
    and ``covs`` (P, 3N, 3N) their covariances: ``x̄ = Σ w_p μ_p`` (headings by
    their circular mean) and ``P̄ = Σ w_p (C_p + (μ_p − x̄)(μ_p − x̄)ᵀ)``, the
    differences' headings wrapped.
    """
    mean = np.einsum("p,pij->ij", w, finals)
    mean[:, 2] = np.arctan2(
        np.einsum("p,pi->i", w, np.sin(finals[:, :, 2])),
        np.einsum("p,pi->i", w, np.cos(finals[:, :, 2])),
    )
    d = finals - mean
    d[:, :, 2] = models.wrap_angle(d[:, :, 2])
    d = d.reshape(len(w), -1)
    return mean, np.einsum("p,pij->ij", w, covs) + np.einsum("p,pi,pj->ij", w, d, d)


def _state_cov(final, Lam, N):
    """The final poses' covariance in state coordinates from their tangent information."""
    C = np.linalg.inv(Lam)[: 3 * N, : 3 * N]
    J = np.zeros((3 * N, 3 * N))
    for i in range(N):
        c, s = np.cos(final[i, 2]), np.sin(final[i, 2])
        J[3 * i : 3 * i + 3, 3 * i : 3 * i + 3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    return J @ C @ J.T


def posterior_mean(
    problem,
    center,
    directions: int = 1,
    step: float = 1.0,
    drop: float = 5.0,
    max_points: int = 200,
    max_iterations: int = 20,
    robust: float | None = None,
    final=None,
) -> PosteriorMean:
    """The posterior mean of the final poses of ``problem`` (module docstring).

    ``center[i]`` (K_i+1, 3): robot i's path at the MAP, or near it (the
    smoother's solution, :attr:`estimation.smoother.Solution.poses`);
    ``directions``: how many heading directions the grid spans (1 to N, those
    of largest variance first); ``step``: the lattice step in units of each
    direction's Laplace σ; ``drop``: the exploration goes on from a point whose
    log weight is within ``drop`` of the largest; ``max_points``: the most grid
    points (the exploration stops there; :attr:`PosteriorMean.edge` says how
    much weight it left at its edge); ``max_iterations``: Gauss–Newton's cap per
    point; ``robust``: the graph's Huber threshold (as
    :func:`estimation.smoother.solve`); ``final[i]``: robot i's final keyframe
    (default its last).  ``ValueError`` for arguments out of range.
    """
    _check(problem, center, directions, step, drop, max_points, final)
    gtsam = smoother._gtsam()
    N = problem.robots
    G = _Graph(problem, robust, final)
    v0 = G.values(center)
    _, _, Lam = G.eliminate(G.graph, v0, G.backward)
    heads = [3 * i + 2 for i in range(N)]
    S_theta = np.linalg.inv(Lam)[np.ix_(heads, heads)]
    lam, V = np.linalg.eigh(0.5 * (S_theta + S_theta.T))
    order = np.argsort(lam)[::-1][:directions]
    V, scales = V[:, order], np.sqrt(np.maximum(lam[order], 0.0))
    if not (scales > 0).all():
        raise np.linalg.LinAlgError("posterior_mean: a heading direction has no variance")
    theta_star = np.array([c[0, 2] for c in center])
    sigmas = TIGHT * scales
    done: dict[tuple[int, ...], tuple] = {}
    queue = [(0, (0,) * directions, None)]
    best, its_total, count = -np.inf, 0, 0
    while queue and len(done) < max_points:
        _, n, parent = heapq.heappop(queue)
        if n in done:
            continue
        z = step * np.array(n, float)
        graph = gtsam.NonlinearFactorGraph(G.graph)
        graph.add(_factor(gtsam, G.first, V, scales * z, sigmas, theta_star))
        if parent is None:
            start = v0
        else:
            pv = done[parent][0]
            th = np.array([pv.atPose2(k).theta() for k in G.first])
            want = theta_star + V @ (scales * z)
            start = G.rotated(pv, models.wrap_angle(want - th))
        values, its, log_det, Lam_f = G.solve(graph, start, max_iterations)
        its_total += its
        ell = -G.graph.error(values) - log_det
        fin = np.array([[(p := values.atPose2(k)).x(), p.y(), p.theta()] for k in G.last])
        done[n] = (values, ell, fin, Lam_f)
        best = max(best, ell)
        if ell >= best - drop:
            for a in range(directions):
                for sgn in (-1, 1):
                    m = list(n)
                    m[a] += sgn
                    m = tuple(m)
                    if m not in done:
                        count += 1
                        heapq.heappush(queue, (count, m, n))
    keys = list(done)
    ell = np.array([done[n][1] for n in keys])
    top = ell.max()
    # ∫ p(θ) dθ ≈ Σ_z p(θ(z)) stepᵏ |Λ_k|^½ (the trapezoidal rule in z), and
    # exp(ell_z) = p(θ(z)) ∏ σ_t (1 + O(TIGHT²)) up to the problem's constant, with
    # σ_t = TIGHT Λ_k^½: the mass is Σ exp(ell_z) (step / TIGHT)ᵏ, whatever Λ_k.
    log_mass = float(top + np.log(np.sum(np.exp(ell - top))) + directions * np.log(step / TIGHT))
    ell -= top
    w = np.exp(ell)
    w /= w.sum()
    finals = np.array([done[n][2] for n in keys])
    covs = np.array([_state_cov(finals[p], done[n][3], N) for p, n in enumerate(keys)])
    mean, cov = _moments(w, finals, covs)
    open_ = [
        p
        for p, n in enumerate(keys)
        if any(
            tuple(n[b] + (sgn if b == a else 0) for b in range(directions)) not in done
            for a in range(directions)
            for sgn in (-1, 1)
        )
    ]
    edge = float(np.exp(ell[open_]).max()) if open_ else 0.0
    return PosteriorMean(
        final=mean,
        cov=cov,
        directions=V,
        scales=scales,
        z=step * np.array(keys, float),
        log_weight=ell,
        finals=finals,
        ess=float(1.0 / np.sum(w**2)),
        edge=edge,
        iterations=its_total,
        center=theta_star,
        step=float(step),
        log_mass=log_mass,
    )


@dataclass(frozen=True)
class Mixture:
    """The posterior mean of the final poses over several modes of the graph.

    ``final`` (N, 3) and ``cov`` (3N, 3N) as :class:`PosteriorMean`'s, of the
    whole mixture; ``components``: one :class:`PosteriorMean` per distinct
    mode, ``weights`` (C,) their posterior masses normalised to sum to 1, and
    ``centers`` (C,) the index in ``centers`` each was integrated about.
    """

    final: np.ndarray
    cov: np.ndarray
    components: tuple[PosteriorMean, ...]
    weights: np.ndarray
    centers: tuple[int, ...]

    @property
    def points(self) -> int:
        """The number of grid points over all components."""
        return sum(c.points for c in self.components)

    @property
    def edge(self) -> float:
        """The largest weight any component's lattice left at its open edge (relative)."""
        return max(c.edge for c in self.components)


def _close(a, b, cov, tol: float) -> bool:
    """Final poses ``a``, ``b`` (N, 3) within ``tol`` σ of ``cov`` (per degree of freedom)."""
    d = a - b
    d[:, 2] = models.wrap_angle(d[:, 2])
    d = d.reshape(-1)
    return bool(d @ np.linalg.solve(cov, d) < tol**2 * len(d))


def mixture(problem, centers, tol: float = 0.1, **kwargs) -> Mixture:
    """The posterior mean over the modes of ``problem`` that ``centers`` reach.

    :func:`posterior_mean` integrates the basin of one centre; where the
    posterior has several modes (two vehicles on range only: a common heading
    error ``θ̄`` is seen through ``cos θ̄``, so ``±θ̄`` fit the ranges alike)
    it misses the others.  Each of ``centers`` (a sequence of paths per robot,
    e.g. the LM solutions from every start,
    :attr:`estimation.smoother.Solution.candidates`) gets its lattice
    (``kwargs`` as :func:`posterior_mean`'s); lattices whose means lie within
    ``tol`` posterior σ of an earlier one's (in its covariance, per degree of
    freedom) are the same mode and dropped; the rest are weighted by their
    posterior mass (:attr:`PosteriorMean.log_mass`, comparable across
    lattices), ``w_c ∝ exp(log_mass_c)``, and mixed
    (``x̄ = Σ w_c x̄_c``, ``P̄ = Σ w_c (P̄_c + (x̄_c − x̄)(x̄_c − x̄)ᵀ)``).  A centre
    an earlier lattice already covers (:meth:`PosteriorMean.covers`) is not
    integrated again.
    Lattices that overlap without sharing a mean are counted twice where
    they overlap.  ``ValueError`` for no centre, a bad ``tol`` or what
    :func:`posterior_mean` refuses.
    """
    centers = list(centers)
    if not centers:
        raise ValueError("posterior_mean: mixture: expected at least one center, got none")
    if not (np.isfinite(tol) and tol > 0):
        raise ValueError(f"posterior_mean: mixture: tol: expected a finite value > 0, got {tol}")
    kept: list[PosteriorMean] = []
    at: list[int] = []
    for c, center in enumerate(centers):
        if any(k.covers(center, tol, kwargs.get("final")) for k in kept):
            continue
        pm = posterior_mean(problem, center, **kwargs)
        if any(_close(k.final, pm.final, k.cov, tol) for k in kept):
            continue
        kept.append(pm)
        at.append(c)
    logm = np.array([k.log_mass for k in kept])
    w = np.exp(logm - logm.max())
    w /= w.sum()
    mean, cov = _moments(w, np.array([k.final for k in kept]), np.array([k.cov for k in kept]))
    return Mixture(mean, cov, tuple(kept), w, tuple(at))
