"""Exact nearest tree node for many targets at once, in a control RRT's state metric.

The metric (OMPL's SE2 distance |dxy| + 0.5 |dyaw|, plus non-negative terms for further
state entries: `Propagator.distance`, `PhysicsPropagator.distance`) is at least
|dxy| + 0.5 |dyaw|. Nodes are split into `bins` yaw intervals with one x-y KD-tree each:
a node of bin b outside a target's k x-y nearest in that bin is at least the k-th x-y
distance plus half the target's yaw distance to the bin away, so a target's best
candidate is exact once every bin's bound is above it; bins that fail (rare: within a
bin the yaw term varies by half the bin's width only) retry with 8 times as many
candidates. A single x-y KD-tree fails far from the tree, where the yaw term (up to
pi/2) exceeds the spread of the frontier's x-y distances. Nodes arrive in batches; the
trees are rebuilt when a batch is larger than `min_rebuild` (the yaw bins keep each
tree small and cheap to build) and smaller batches are brute-forced until then.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

BINS = 16
K0 = 4  # x-y candidates per bin and target, widened 8-fold where the bound fails
TWO_PI = 2 * math.pi


def se2_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """`Propagator.distance` for states [..., 3] with yaw in [-pi, pi], in fewer array passes."""
    dx, dy = a[..., 0] - b[..., 0], a[..., 1] - b[..., 1]
    dt = np.abs(a[..., 2] - b[..., 2])
    return np.sqrt(dx * dx + dy * dy) + 0.5 * np.minimum(dt, TWO_PI - dt)


def metric_of(prop):
    """The fast form of the propagator's metric where it has one."""
    from ..dynamics.kinematic import Propagator

    if isinstance(prop, Propagator) and prop.state_dim == 3 and type(prop).distance is Propagator.distance:
        return se2_distance
    return prop.distance


def _yaw_gap(theta: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Least |wrapped yaw difference| from theta to the interval [lo, hi]."""
    inside = (theta >= lo) & (theta <= hi)
    d_lo, d_hi = np.abs(theta - lo), np.abs(theta - hi)
    d = np.minimum(np.minimum(d_lo, TWO_PI - d_lo), np.minimum(d_hi, TWO_PI - d_hi))
    return np.where(inside, 0.0, d)


class NearestIndex:
    """Nearest node of X[:n] (rows appended by the caller, `rebind` after it grows X) for targets [m, n]."""

    def __init__(self, distance, X: np.ndarray, bins: int = BINS, k: int = K0, min_rebuild: int = 512):
        self.distance, self.X, self.k, self.min_rebuild = distance, X, int(k), int(min_rebuild)
        self.edges = np.linspace(-math.pi, math.pi, int(bins) + 1)
        self.trees: list = []  # (node indices, KD-tree over their x, y) per yaw bin
        self.built = 0

    def rebind(self, X: np.ndarray) -> None:
        self.X = X

    def _rebuild(self, n: int) -> None:
        yaw = np.mod(self.X[:n, 2] + math.pi, TWO_PI) - math.pi
        b = np.clip(np.searchsorted(self.edges, yaw, side="right") - 1, 0, len(self.edges) - 2)
        self.trees = []
        for i in range(len(self.edges) - 1):
            idx = np.flatnonzero(b == i)
            kd = cKDTree(self.X[idx, :2], balanced_tree=False, compact_nodes=False) if idx.size else None
            self.trees.append((idx, kd))
        self.built = n

    def _brute(self, T: np.ndarray, lo: int, hi: int) -> tuple[np.ndarray, np.ndarray]:
        d = self.distance(self.X[None, lo:hi, :], T[:, None, :])  # [m, hi - lo]
        j = np.argmin(d, axis=1)
        return lo + j, d[np.arange(len(T)), j]

    def _query_bin(self, i: int, T: np.ndarray, k: int, best, d_best, rows) -> np.ndarray:
        """Update best/d_best[rows] from bin i's k nearest; returns the rows' lower bounds for the rest."""
        idx, kd = self.trees[i]
        k = min(k, idx.size)
        r, c = kd.query(T[rows, :2], k=k)
        r, c = r.reshape(len(rows), k), idx[c.reshape(len(rows), k)]
        d = self.distance(self.X[c], T[rows, None, :])
        j = np.argmin(d, axis=1)
        dj, cj = d[np.arange(len(rows)), j], c[np.arange(len(rows)), j]
        better = dj < d_best[rows]
        best[rows[better]], d_best[rows[better]] = cj[better], dj[better]
        if k == idx.size:
            return np.full(len(rows), np.inf)
        return r[:, -1] + 0.5 * _yaw_gap(T[rows, 2], self.edges[i], self.edges[i + 1])

    def nearest(self, T: np.ndarray, n: int) -> np.ndarray:
        """Index of the nearest of nodes X[:n] for each target row of T (ties: any one, deterministically)."""
        T = np.atleast_2d(T)
        if n - self.built > self.min_rebuild:
            self._rebuild(n)
        if not self.built:
            return self._brute(T, 0, n)[0]
        best = np.zeros(len(T), dtype=np.int64)
        d_best = np.full(len(T), np.inf)
        if n > self.built:  # the newest nodes
            best, d_best = self._brute(T, self.built, n)
        return self._search(T, best, d_best)

    def _search(self, T: np.ndarray, best: np.ndarray, d_best: np.ndarray) -> np.ndarray:
        """best/d_best (the newest nodes' answer) improved from the indexed nodes."""
        everyone = np.arange(len(T))
        bounds = [None if kd is None else self._query_bin(i, T, self.k, best, d_best, everyone)
                  for i, (_, kd) in enumerate(self.trees)]
        for i, lb in enumerate(bounds):  # widen where a bin may still hold a nearer node
            k = self.k
            while lb is not None:
                rows = np.flatnonzero(lb <= d_best)
                if not rows.size:
                    break
                k *= 8
                lb = np.full(len(T), np.inf)
                lb[rows] = self._query_bin(i, T, k, best, d_best, rows)
        return best
