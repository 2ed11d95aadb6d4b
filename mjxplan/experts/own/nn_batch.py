"""Exact batched nearest neighbours over a growing `Tree` in R^n (our planners' hot path).

`ForestNN` answers "nearest live node of each of these m query points" in a
few vectorised calls: nodes sit in a logarithmic forest of KD-trees
(Bentley-Saxe: level k holds `base * 2^k` nodes, two full levels merge into
the next, so a node is rebuilt O(log n) times) plus a small buffer of the
newest nodes scanned by brute force. Every query is one `cKDTree.query` per
level for the whole batch, instead of one Python-level query per sample.
Nodes removed from the tree (`Tree.remove`) are skipped at query time and
dropped at the next merge. Euclidean distance on all coordinates: for R^n
spaces only (the planners keep their per-sample path elsewhere).
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


class ForestNN:
    def __init__(self, tree, base: int = 256):
        self.tree, self.base = tree, base
        self.levels: list = []  # [(cKDTree, node indices)] or None, level k ~ base * 2^k nodes
        self.m = 0  # nodes 0..m-1 are in the forest, m..n-1 in the buffer
        self._removed = 0  # tree.removed when the levels were last pruned

    def _sync(self) -> None:
        """Move the buffer into the forest once it holds `base` nodes (carrying merges upwards)."""
        t = self.tree
        while t.n - self.m >= self.base:
            idx = np.arange(self.m, self.m + self.base)
            self.m += self.base
            k = 0
            while k < len(self.levels) and self.levels[k] is not None:
                idx = np.concatenate([self.levels[k][1], idx])
                self.levels[k] = None
                k += 1
            idx = idx[t.alive[idx]]
            if k == len(self.levels):
                self.levels.append(None)
            self.levels[k] = (cKDTree(t.q[idx]), idx) if len(idx) else None

    def _prune(self) -> None:
        """Rebuild the levels that removals left mostly dead (else queries keep skipping them)."""
        t = self.tree
        self._removed = t.removed
        for k, lvl in enumerate(self.levels):
            if lvl is not None:
                live = lvl[1][t.alive[lvl[1]]]
                if 10 * len(live) < 9 * len(lvl[1]):
                    self.levels[k] = (cKDTree(t.q[live]), live) if len(live) else None

    def query(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(index, distance) of the nearest live node to each row of Q[m, d] (index -1 if none)."""
        self._sync()
        t = self.tree
        if t.removed != self._removed:
            self._prune()
        Q = np.asarray(Q, dtype=float)
        best = np.full(len(Q), np.inf)
        arg = np.full(len(Q), -1, dtype=np.int64)
        if t.n > self.m:  # the buffer, brute force
            diff = t.q[self.m:t.n][None, :, :] - Q[:, None, :]
            d = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
            if t.removed:
                d[:, ~t.alive[self.m:t.n]] = np.inf
            j = np.argmin(d, axis=1)
            best = d[np.arange(len(Q)), j]
            arg = np.where(np.isfinite(best), self.m + j, -1)
        for k in range(len(self.levels)):
            if self.levels[k] is None:
                continue
            kd, idx = self.levels[k]
            dd, jj = kd.query(Q)
            cand = idx[jj]
            dead = np.flatnonzero(~t.alive[cand])
            if len(dead):  # nodes removed since the level was built: the first live of a few more
                kk = min(32, len(idx))
                d2, j2 = kd.query(Q[dead], k=kk)
                d2, j2 = d2.reshape(len(dead), kk), j2.reshape(len(dead), kk)
                live = t.alive[idx[j2]]
                got = live.any(axis=1)
                first = np.argmax(live, axis=1)
                r = np.arange(len(dead))
                dd[dead] = np.where(got, d2[r, first], np.inf)
                cand[dead] = np.where(got, idx[j2[r, first]], -1)
                if not got.all():  # a dead neighbourhood: rebuild the level from its live nodes
                    live_idx = idx[t.alive[idx]]
                    self.levels[k] = (cKDTree(t.q[live_idx]), live_idx) if len(live_idx) else None
                    if len(live_idx):
                        miss = dead[~got]
                        d3, j3 = self.levels[k][0].query(Q[miss])
                        dd[miss], cand[miss] = d3, live_idx[j3]
            better = dd < best
            best = np.where(better, dd, best)
            arg = np.where(better, cand, arg)
        return arg, best
