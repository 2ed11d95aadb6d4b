"""Kautham's PRM (`omplPRM`, its `myPRM` on top of OMPL's PRM), ours: the wheel's PRM has no connection filter.

What Kautham changes in OMPL's PRM, each one a parameter here:

    DistanceThreshold        connection filter: a new milestone is joined to one of its
                             MaxNearestNeighbors nearest vertices only when that vertex is in
                             another connected component AND closer than the threshold (so no
                             connection edge is as long as it; grown roadmaps are forests, bounce
                             walks add their own edges)
    BounceDistanceThreshold  the expansion step's random bounce walk from a poorly connected
                             vertex v draws each bounce target uniformly among the states closer
                             to v than the threshold (100 tries, else v itself); 0: anywhere
    BounceSteps              bounces per walk (OMPL's MAX_RANDOM_BOUNCE_STEPS, 5)
    MinGrowTime, MinExpandTime  seconds of each grow (sample and connect) and expand (bounce)
                             phase, alternating; OMPL's 2:1 ratio is 0.4 s : 0.2 s
    MaxNearestNeighbors      k of the connection strategy (10)

The sampler of the grow phase is the expert's (`Sampler 0(r) 1(h) 2(sdk) 3(g) 4(gl)`,
experts.samplers). Like Kautham's, the planner stops at its first solution (start and
goal in one component) and returns the shortest roadmap path between them. Phases are
timed, as in Kautham, so runs are not reproducible.

Like our other planners it is an `OwnPlanner` (experts.own.base: configuration
arrays, the expert's FastValidity, OMPL's path simplifier). Unlike them it honours
`incremental` (Kautham's _Incremental): the roadmap stays for the next query.
"""
from __future__ import annotations

import heapq
import math
import time

import numpy as np

from ...errors import UserError
from ..samplers import ATTEMPTS, cube_dim, from_cube, valid_sampler
from .base import OwnPlanner

# Kautham's defaults (omplPRMplanner.cpp: mymagic, 0.1 * DISTANCE_THRESHOLD_FACTOR for both thresholds)
DEFAULT_DISTANCE_THRESHOLD = 10.0
DEFAULT_BOUNCE_STEPS = 5
DEFAULT_NEIGHBORS = 10
DEFAULT_GROW_TIME, DEFAULT_EXPAND_TIME = 0.4, 0.2
MIN_GROW_TIME = 0.2  # Kautham raises a smaller MinGrowTime to OMPL's ROADMAP_BUILD_TIME
TREE_BATCH = 256  # vertices added between k-d tree rebuilds (Rn)


class KauthamPRM(OwnPlanner):
    """Kautham's PRM on one environment; setters named as the expert's parameters expect."""

    name = "KauthamPRM"
    nearest_queries = False  # a roadmap (scipy KD-tree): no compiled Tree to load
    incremental = True  # config.incremental keeps the roadmap between queries

    def defaults(self) -> None:
        self.distance_threshold = DEFAULT_DISTANCE_THRESHOLD
        self.bounce_distance_threshold = DEFAULT_DISTANCE_THRESHOLD
        self.bounce_steps = DEFAULT_BOUNCE_STEPS
        self.k = DEFAULT_NEIGHBORS
        self.grow_time, self.expand_time = DEFAULT_GROW_TIME, DEFAULT_EXPAND_TIME
        self.sample_valid = None
        self.clear()

    def plan(self, start, goal):
        if self.config.incremental and self.n:
            self.clear_query()
        else:
            self.clear()
        if self.sample_valid is None or not self.config.incremental:  # the grow phase's sampler, on the query's rng
            self.sample_valid = valid_sampler(self.config.sampler, self.space, self.fast.valid_q, rng=self.rng)
        return self.solve_q(start, goal, self.stop)

    # -- parameters (typed setters: experts.ompl_planners discovers them) ---------------------
    def _bad(self, what: str):
        return UserError(f"planner {self.name}: {what}")

    def setDistanceThreshold(self, value: float) -> None:  # noqa: N802 (the planner-parameter convention)
        if not value > 0:
            raise self._bad("DistanceThreshold must be positive (no roadmap edge would pass the filter)")
        self.distance_threshold = float(value)

    def setBounceDistanceThreshold(self, value: float) -> None:  # noqa: N802
        if not value >= 0:
            raise self._bad("BounceDistanceThreshold must be 0 (anywhere) or positive")
        self.bounce_distance_threshold = float(value)

    def setBounceSteps(self, value: int) -> None:  # noqa: N802
        self.bounce_steps = int(value)

    def setMinGrowTime(self, value: float) -> None:  # noqa: N802
        self.grow_time = max(float(value), MIN_GROW_TIME)

    def setMinExpandTime(self, value: float) -> None:  # noqa: N802
        if not value >= 0:
            raise self._bad("MinExpandTime must be 0 (no expansion) or positive")
        self.expand_time = float(value)

    def setMaxNearestNeighbors(self, value: int) -> None:  # noqa: N802
        self.k = int(value)

    # -- roadmap ------------------------------------------------------------------------------
    def clear(self) -> None:
        self.V = np.zeros((64, self.space.dim))
        self.n = 0
        self.parent: list[int] = []
        self.attempts: list[int] = []
        self.successes: list[int] = []
        self.adj: list[list[tuple[int, float]]] = []
        self.starts: list[int] = []
        self.goals: list[int] = []
        self._tree, self._tree_n = None, 0

    def clear_query(self) -> None:
        """Keep the roadmap (Kautham's _Incremental), forget the query's milestones."""
        self.starts, self.goals = [], []

    def edges(self) -> list[tuple[int, int, float]]:
        return [(a, b, w) for a, nb in enumerate(self.adj) for b, w in nb if a < b]

    def _find(self, v: int) -> int:
        p = self.parent
        while p[v] != v:
            p[v] = p[p[v]]
            v = p[v]
        return v

    def _union(self, a: int, b: int) -> None:
        ra, rb = self._find(a), self._find(b)
        if ra != rb:
            self.parent[rb] = ra

    def _vertex(self, q) -> int:
        if self.n == len(self.V):
            self.V = np.concatenate([self.V, np.zeros_like(self.V)])
        m = self.n
        self.V[m] = q
        self.n += 1
        self.parent.append(m)
        self.attempts.append(1)  # OMPL starts every vertex at one attempt, no success
        self.successes.append(0)
        self.adj.append([])
        return m

    def _edge(self, a: int, b: int) -> None:
        w = float(self.space.distance(self.V[a], self.V[b]))
        self.adj[a].append((b, w))
        self.adj[b].append((a, w))
        self._union(a, b)

    def _neighbours(self, m: int) -> tuple[np.ndarray, np.ndarray]:
        """(indices, distances) of the k nearest vertices before m closer than the threshold, nearest first.

        Rn (Euclidean): a k-d tree over the older vertices, rebuilt every TREE_BATCH additions, plus the
        newer ones by brute force; other spaces: brute force with the space's distance.
        """
        q, thr, k = self.V[m], self.distance_threshold, self.k
        if self.space.kind != "Rn":
            d = self.space.distance(self.V[:m], q)
            idx = np.flatnonzero(d < thr)
            dist = d[idx]
        else:
            if m - self._tree_n >= TREE_BATCH:
                from scipy.spatial import cKDTree

                self._tree, self._tree_n = cKDTree(self.V[:m]), m
            diff = self.V[self._tree_n:m] - q
            d_new = np.sqrt(np.einsum("ij,ij->i", diff, diff))
            idx = self._tree_n + np.flatnonzero(d_new < thr)
            dist = d_new[idx - self._tree_n]
            if self._tree is not None:
                dt, it = self._tree.query(q, k=min(k, self._tree_n), distance_upper_bound=thr)
                dt, it = np.atleast_1d(dt), np.atleast_1d(it)
                keep = np.isfinite(dt)
                idx, dist = np.concatenate([it[keep], idx]), np.concatenate([dt[keep], dist])
        order = np.argsort(dist, kind="stable")[:k]
        return idx[order], dist[order]

    def add_milestone(self, q) -> int:
        """A vertex joined to its k nearest through Kautham's filter (another component, closer than the threshold)."""
        m = self._vertex(q)
        if m == 0 or self.k <= 0:
            return m
        near, _ = self._neighbours(m)  # the filter's distance test, for all k at once
        qm = self.V[m].tolist()
        for nb in near.tolist():
            if self._find(nb) == self._find(m):
                continue
            self.attempts[nb] += 1
            self.attempts[m] += 1
            if self.fast.motion_valid_q(self.V[nb].tolist(), qm):
                self.successes[nb] += 1
                self.successes[m] += 1
                self._edge(nb, m)
        return m

    def _solved(self) -> bool:
        goals = {self._find(g) for g in self.goals}
        return any(self._find(s) in goals for s in self.starts)

    # -- expansion: random bounce walks ---------------------------------------------------------
    def bounce_target(self, center: np.ndarray) -> np.ndarray:
        """A uniform state closer to `center` than the bounce threshold (ATTEMPTS tries, else center)."""
        u = from_cube(self.space, self.rng.random((ATTEMPTS, cube_dim(self.space))))
        if not self.bounce_distance_threshold > 0:
            return u[0]
        near = np.flatnonzero(self.space.distance(u, center) < self.bounce_distance_threshold)
        return u[near[0]] if near.size else center.copy()

    def _last_valid(self, a: np.ndarray, b: np.ndarray):
        """The last free state of the motion a -> b at the checking resolution (b if all free), None if none moved."""
        al, bl = a.tolist(), b.tolist()
        if self.fast.motion_valid_q(al, bl):
            return b
        n = self.fast.steps(al, bl)
        last = None
        for k in range(1, n + 1):
            q = self.space.interpolate(a, b, k / n)
            if not self.fast.valid_q(q.tolist()):
                return last
            last = q
        return last

    def _bounce(self, v: int) -> None:
        """OMPL's randomBounceMotion from v with Kautham's near targets, then the walk's vertices and edges."""
        center = self.V[v].copy()
        prev, walk = center, []
        for _ in range(self.bounce_steps):
            q = self._last_valid(prev, self.bounce_target(center))
            if q is not None:
                walk.append(q)
                prev = q
        if not walk:
            return
        last = self.add_milestone(walk[-1])
        for q in walk[:-1]:
            m = self._vertex(q)
            self._edge(v, m)
            v = m
        if len(walk) > 1 or self._find(v) != self._find(last):
            self._edge(v, last)

    def _expand(self, stop) -> None:
        att = np.asarray(self.attempts[: self.n], dtype=float)
        w = (att - np.asarray(self.successes[: self.n])) / att
        cdf = np.cumsum(w)
        if not cdf.size:
            return
        while not stop():
            if cdf[-1] > 0:
                v = int(np.searchsorted(cdf, self.rng.random() * cdf[-1], side="right"))
            else:
                v = int(self.rng.integers(len(cdf)))
            self._bounce(min(v, len(cdf) - 1))

    # -- solve ------------------------------------------------------------------------------------
    def solve_q(self, start, goal, ptc) -> list[np.ndarray] | None:
        """Grow and expand until start and goal share a component or `ptc()`; the roadmap path or None."""
        self.starts.append(self.add_milestone(np.asarray(start, dtype=float)))
        self.goals.append(self.add_milestone(np.asarray(goal, dtype=float)))
        grow = True
        while not ptc() and not self._solved():
            t_end = time.perf_counter() + (self.grow_time if grow else self.expand_time)

            def stop():
                return ptc() or self._solved() or time.perf_counter() >= t_end
            if grow:
                while not stop():
                    q = self.sample_valid()
                    if q is not None:
                        self.add_milestone(q)
            else:
                self._expand(stop)
            grow = not grow
        return self.path() if self._solved() else None

    def path(self) -> list[np.ndarray] | None:
        """Shortest roadmap path from a start to a goal (Dijkstra)."""
        goals = set(self.goals)
        dist = {s: 0.0 for s in self.starts}
        prev: dict[int, int] = {}
        heap = [(0.0, s) for s in self.starts]
        while heap:
            d, u = heapq.heappop(heap)
            if d > dist.get(u, math.inf):
                continue
            if u in goals:
                out = [u]
                while out[-1] in prev:
                    out.append(prev[out[-1]])
                return [self.V[i].copy() for i in reversed(out)]
            for b, w in self.adj[u]:
                nd = d + w
                if nd < dist.get(b, math.inf):
                    dist[b], prev[b] = nd, u
                    heapq.heappush(heap, (nd, b))
        return None
