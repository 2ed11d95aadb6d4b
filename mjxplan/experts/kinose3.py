"""Exact nearest tree node for many targets at once in an SE3 metric, for RRTB over SE3 states.

The metric (`dynamics.plane.se3_distance`: |dp| + acos|<q1, q2>|) is at least
the position distance |dp|. KD-trees over the nodes' positions give each
target its k nearest by position; the best of them in the full metric, d, is an
upper bound on the answer, and every node nearer than d lies within d of the
target by position: one ball query of radius d per target (the rotation term
is at most pi/2, so the ball stays small against a tree spread wider than
that) yields the candidates, all compared in one array pass.

Nodes arrive in batches (thousands a batch with OMPL's intermediate states),
so the index is a few KD-trees over consecutive node ranges whose sizes at
least double towards the oldest (Bentley and Saxe's logarithmic method): a
batch builds one small tree and merges it with its neighbours while they are
not twice its size, so every node is rebuilt O(log n) times in all, and a
query visits O(log n) trees. Fewer than `min_rebuild` new nodes are
brute-forced until they make a tree of their own.
"""
from __future__ import annotations

from itertools import chain

import numpy as np
from scipy.spatial import cKDTree

from .kinonn import NearestIndex

K0 = 8  # position candidates per target and tree, for the first upper bound


class SE3NearestIndex(NearestIndex):
    """Nearest node of X[:n] (positions in columns 0-2) for targets T[m, 7]; `distance` >= |dp|."""

    def __init__(self, distance, X: np.ndarray, k: int = K0, min_rebuild: int = 128):
        self.distance, self.X, self.k, self.min_rebuild = distance, X, int(k), int(min_rebuild)
        self.levels: list = []  # (first node, KD-tree over nodes first..first+size), oldest first
        self.built = 0

    def _rebuild(self, n: int) -> None:
        """Index nodes built..n: a tree of their own, merged with younger neighbours under twice its size."""
        lo = self.built
        while self.levels and self.levels[-1][1].n < 2 * (n - lo):
            lo = self.levels.pop()[0]
        self.levels.append((lo, cKDTree(self.X[lo:n, :3], balanced_tree=False, compact_nodes=False)))
        self.built = n

    def _search(self, T: np.ndarray, best: np.ndarray, d_best: np.ndarray) -> np.ndarray:
        """best/d_best (the newest nodes' answer) improved from every level (NearestIndex.nearest's core)."""
        m = len(T)
        at = np.arange(m)
        kth = []
        for lo, kd in self.levels:
            k = min(self.k, kd.n)
            r, c = kd.query(T[:, :3], k=k)
            r, c = r.reshape(m, k), c.reshape(m, k) + lo
            d = self.distance(self.X[c], T[:, None, :])
            j = np.argmin(d, axis=1)
            better = d[at, j] < d_best
            best[better], d_best[better] = c[at, j][better], d[at, j][better]
            kth.append(r[:, -1] if k < kd.n else np.full(m, np.inf))
        # every node nearer than d_best lies within d_best by position; where a tree's k-th by position
        # is that far already, its k held its best
        for (lo, kd), r in zip(self.levels, kth):
            rows = np.flatnonzero(r < d_best)
            if rows.size:
                self._balls(kd, lo, T[rows], rows, best, d_best)
        return best

    def _balls(self, kd, lo: int, T, rows, best, d_best) -> None:
        """Update best/d_best[rows] from every node of `kd` within d_best[rows] of T by position."""
        balls = kd.query_ball_point(T[:, :3], d_best[rows], return_sorted=False)
        lens = np.fromiter(map(len, balls), dtype=np.int64, count=len(rows))
        flat = np.fromiter(chain.from_iterable(balls), dtype=np.int64, count=int(lens.sum())) + lo
        if not flat.size:
            return
        owner = np.repeat(np.arange(len(rows)), lens)
        d = self.distance(self.X[flat], T[owner])
        some = lens > 0
        starts = np.concatenate([[0], np.cumsum(lens)[:-1]])[some]
        low = np.minimum.reduceat(d, starts)  # each target's least candidate distance
        hit = np.flatnonzero(d == np.repeat(low, lens[some]))
        first = hit[np.unique(owner[hit], return_index=True)[1]]  # its first candidate at that distance
        sel = rows[some]
        better = low < d_best[sel]
        best[sel[better]] = flat[first][better]
        d_best[sel[better]] = low[better]
