"""Free space: the one rule for where a vehicle may be and how close two vehicles may come.

Every check of a position uses :class:`FreeSpace`: the scenario's check of starts
and goals, the trajectory's check of every sample, and the planners' validity
checker.  The rule is:

- **workspace**: closed, ``xmin ≤ x ≤ xmax`` and ``ymin ≤ y ≤ ymax``; a point on
  the bounds is free;
- **obstacles**: closed, a point that touches an obstacle (inside it *or on its
  boundary*) is in collision (``shapely.intersects_xy``); a path is in collision
  also where the chord between two of its samples touches one (the Euler step
  is that straight chord: a wall thinner than a step is not jumped over);
- **separation**: every pair of vehicles ``i < j`` keeps
  ``‖p_j − p_i‖ ≥ min_separation``; exactly ``min_separation`` apart is allowed.

Batched over any leading axes: a position array ``(..., 2)`` gives a bool array
``(...)``, a joint array ``(..., N, 2)`` of N vehicles gives ``(...)``.

In 3-D (positions ``(..., 3)``, a team with airplanes) the same rules hold with
3-D distance for the separation; an obstacle with a height range
(``obstacle_heights``, a prism) is touched only by a point whose z lies in its
closed range, one without (a wall) at any z; and an airplane keeps
``zmin ≤ z ≤ zmax`` (``workspace.z``; a ground vehicle sits at its known altitude).  The
queries behind the verdicts (which obstacle, which pair, at which step) are
public, so that reports name what was broken.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import shapely
from shapely.geometry import Polygon

if TYPE_CHECKING:
    from planner.problem.scenario import Scenario


@dataclass(frozen=True)
class Violation:
    """The first step at which a path breaks one rule of :class:`FreeSpace`.

    Attributes
    ----------
    kind : str
        ``"workspace"``, ``"obstacle"`` or ``"separation"``.
    vehicles : tuple of int
        0-based vehicle index (one for workspace and obstacle, the pair for separation).
    step : int
        First offending step (separation: the step of the closest approach).
    obstacle : int or None
        0-based index into ``scenario.obstacles`` for ``"obstacle"``.
    distance : float or None
        Closest approach [m] for ``"separation"``.
    limit : float or None
        The ``min_separation`` it falls short of [m], for ``"separation"``.
    crossing : bool
        ``"obstacle"`` only: no sample touches it, the chord from ``step`` to
        ``step + 1`` does.
    """

    kind: str
    vehicles: tuple[int, ...]
    step: int
    obstacle: int | None = None
    distance: float | None = None
    limit: float | None = None
    crossing: bool = False

    @property
    def key(self) -> str:
        """Scenario key of the broken rule: ``workspace``, ``obstacles[j]``, ``min_separation``."""
        if self.kind == "obstacle":
            return f"obstacles[{self.obstacle}]"
        return "workspace" if self.kind == "workspace" else "min_separation"

    def __str__(self) -> str:
        v = self.vehicles
        if self.kind == "workspace":
            return f"vehicle {v[0] + 1} leaves the workspace at step {self.step}"
        if self.kind == "obstacle" and self.crossing:
            return (
                f"vehicle {v[0] + 1} crosses obstacle {self.obstacle} between steps "
                f"{self.step} and {self.step + 1}"
            )
        if self.kind == "obstacle":
            return f"vehicle {v[0] + 1} enters obstacle {self.obstacle} at step {self.step}"
        return (
            f"vehicles {v[0] + 1} and {v[1] + 1} come {self.distance:.4g} m apart at step "
            f"{self.step}, closer than min_separation {self.limit:g} m"
        )


class FreeSpace:
    """Workspace, obstacles and minimum separation of one scenario, checked in batches.

    Parameters
    ----------
    scenario : Scenario
        Its ``workspace`` ``((xmin, xmax), (ymin, ymax))`` [m], ``obstacles``
        (polygons of ``(x, y)`` vertices [m]) and ``min_separation`` [m].
    """

    def __init__(self, scenario: Scenario, team=None) -> None:
        (self.xmin, self.xmax), (self.ymin, self.ymax) = scenario.workspace
        self.zmin, self.zmax = scenario.altitude_range
        self.min_separation = float(scenario.min_separation)
        self._polygons = np.array([Polygon(p) for p in scenario.obstacles], dtype=object)
        shapely.prepare(self._polygons)
        heights = scenario.obstacle_heights or (None,) * len(scenario.obstacles)
        self._heights = tuple(heights)
        team = scenario.team if team is None else team
        self._flying = tuple(team.has_altitude(i) for i in range(team.size))

    @property
    def n_obstacles(self) -> int:
        """Number of obstacles M."""
        return len(self._polygons)

    # ------------------------------------------------------------------ one vehicle
    def in_workspace(self, xy: np.ndarray) -> np.ndarray:
        """Points inside the closed workspace rectangle; ``xy`` (..., 2) → bool (...)."""
        xy = np.asarray(xy, dtype=float)
        x, y = xy[..., 0], xy[..., 1]
        return (x >= self.xmin) & (x <= self.xmax) & (y >= self.ymin) & (y <= self.ymax)

    def obstacle_contacts(self, xy: np.ndarray) -> np.ndarray:
        """Which obstacles each point touches (boundary included); ``xy`` (..., 2) → (..., M)."""
        xy = np.asarray(xy, dtype=float)
        out = np.zeros((*xy.shape[:-1], self.n_obstacles), dtype=bool)
        for j, poly in enumerate(self._polygons):
            out[..., j] = shapely.intersects_xy(poly, xy[..., 0], xy[..., 1])
            z = self._heights[j]
            if z is not None and xy.shape[-1] == 3:  # a prism: only within its heights
                out[..., j] &= (xy[..., 2] >= z[0]) & (xy[..., 2] <= z[1])
        return out

    def chord_contacts(self, path: np.ndarray) -> np.ndarray:
        """Which obstacles each step's chord touches; a vehicle's ``path`` (K+1, 2 or 3) → (K, M).

        The chord from sample k to k+1 touches a polygon (boundary included); in
        3-D it touches a prism where the part of the chord over its footprint
        (z linear along the chord) reaches into its height range.
        """
        p = np.asarray(path, dtype=float)
        K = max(len(p) - 1, 0)
        out = np.zeros((K, self.n_obstacles), dtype=bool)
        if K == 0 or self.n_obstacles == 0:
            return out
        a, b = p[:-1], p[1:]
        lo, hi = np.minimum(a[:, :2], b[:, :2]), np.maximum(a[:, :2], b[:, :2])
        for j, poly in enumerate(self._polygons):
            x0, y0, x1, y1 = shapely.bounds(poly)
            # only the chords whose bounding box meets the polygon's can touch it
            near = np.flatnonzero(
                (hi[:, 0] >= x0) & (lo[:, 0] <= x1) & (hi[:, 1] >= y0) & (lo[:, 1] <= y1)
            )
            if len(near) == 0:
                continue
            lines = shapely.linestrings(np.stack([a[near, :2], b[near, :2]], axis=1))
            hit = shapely.intersects(poly, lines)
            z = self._heights[j]
            if z is not None and p.shape[-1] == 3:
                for i in np.flatnonzero(hit):
                    k = near[i]
                    c = shapely.get_coordinates(shapely.intersection(lines[i], poly))
                    d = b[k, :2] - a[k, :2]
                    t = (c - a[k, :2]) @ d / (d @ d) if d @ d > 0 else np.zeros(len(c))
                    zs = a[k, 2] + t * (b[k, 2] - a[k, 2])
                    hit[i] = zs.min() <= z[1] and zs.max() >= z[0]
            out[near, j] = hit
        return out

    def in_free_space(self, xy: np.ndarray) -> np.ndarray:
        """Points in the workspace touching no obstacle; ``xy`` (..., 2) → bool (...)."""
        xy = np.asarray(xy, dtype=float)
        ok = self.in_workspace(xy)
        if xy.shape[-1] == 3:
            return ok & ~self.obstacle_contacts(xy).any(axis=-1)
        for poly in self._polygons:
            ok &= ~shapely.intersects_xy(poly, xy[..., 0], xy[..., 1])
        return ok

    # ------------------------------------------------------------------ vehicle pairs
    @staticmethod
    def pairs(n_vehicles: int) -> tuple[tuple[int, int], ...]:
        """Vehicle pairs ``(i, j)``, ``i < j``, in the order :meth:`separations` uses."""
        return tuple((i, j) for i in range(n_vehicles) for j in range(i + 1, n_vehicles))

    def separations(self, positions: np.ndarray) -> np.ndarray:
        """Distances ``‖p_j − p_i‖`` of every pair; (..., N, 2 or 3) → (..., P) [m]."""
        p = np.asarray(positions, dtype=float)
        n = p.shape[-2]
        if n < 2:
            return np.zeros((*p.shape[:-2], 0))
        # Block i holds p_j − p_i for j > i; the blocks in order are the order of pairs().
        blocks = [p[..., i + 1 :, :] - p[..., i : i + 1, :] for i in range(n - 1)]
        d = blocks[0] if n == 2 else np.concatenate(blocks, axis=-2)
        if p.shape[-1] == 3:
            return np.sqrt(d[..., 0] ** 2 + d[..., 1] ** 2 + d[..., 2] ** 2)
        return np.hypot(d[..., 0], d[..., 1])

    def valid(self, positions: np.ndarray) -> np.ndarray:
        """Every vehicle in free space and every pair far enough apart; (..., N, 2) → (...).

        In 3-D, ``(..., N, 3)``, every flying vehicle is also within the altitude band
        ``[zmin, zmax]``.  The rule of :meth:`violations` at each sample; a whole
        path also needs its chords clear (:meth:`path_valid`).
        """
        p = np.asarray(positions, dtype=float)
        ok = self.in_free_space(p).all(axis=-1)
        if p.shape[-1] == 3:
            for v in np.flatnonzero(self._flying[: p.shape[-2]]):
                ok &= (p[..., v, 2] >= self.zmin) & (p[..., v, 2] <= self.zmax)
        return ok & (self.separations(p) >= self.min_separation).all(axis=-1)

    def path_valid(self, path: np.ndarray) -> bool:
        """A path of joint positions (K+1, N, 2 or 3) breaks no rule (no :meth:`violations`)."""
        return not self.violations(path)

    # ------------------------------------------------------------------ reports
    def violations(self, path: np.ndarray) -> list[Violation]:
        """Every rule a path of joint positions breaks, first step of each.

        Parameters
        ----------
        path : ndarray, shape (K+1, N, 2) or (K+1, N, 3)
            Positions of N vehicles at K+1 steps [m].

        Returns
        -------
        list of Violation
            Per vehicle: leaving the workspace, then each obstacle touched (by a
            sample, or only by the chord between two: ``crossing``); then each
            pair that comes closer than ``min_separation`` (at its closest approach).
        """
        p = np.asarray(path, dtype=float)
        out: list[Violation] = []
        for v in range(p.shape[1]):
            outside = ~self.in_workspace(p[:, v])
            if p.shape[-1] == 3 and v < len(self._flying) and self._flying[v]:
                outside |= (p[:, v, 2] < self.zmin) | (p[:, v, 2] > self.zmax)
            if outside.any():
                out.append(Violation("workspace", (v,), int(np.argmax(outside))))
            hits, chords = self.obstacle_contacts(p[:, v]), self.chord_contacts(p[:, v])
            for j in np.flatnonzero(hits.any(axis=0) | chords.any(axis=0)):
                at = int(np.argmax(hits[:, j])) if hits[:, j].any() else len(p)
                cross = int(np.argmax(chords[:, j])) if chords[:, j].any() else len(p)
                if cross < at - 1:  # through it between samples before any sample is in it
                    out.append(Violation("obstacle", (v,), cross, int(j), crossing=True))
                else:
                    out.append(Violation("obstacle", (v,), at, int(j)))
        sep = self.separations(p)
        for k, pair in enumerate(self.pairs(p.shape[1])):
            if (sep[:, k] < self.min_separation).any():
                step = int(np.argmin(sep[:, k]))
                d, limit = float(sep[step, k]), self.min_separation
                out.append(Violation("separation", pair, step, distance=d, limit=limit))
        return out
