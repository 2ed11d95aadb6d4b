"""A growing tree of states with exact nearest neighbours, for our own planners (experts/own)."""
from __future__ import annotations

import math

import numpy as np



class Tree:
    """A growing tree of states: `add(q, parent) -> index`, `nearest(q)`, `path_to(i)`, `remove(i)`.

    A parent is always added before its children (parent index < child index).
    Removed nodes (`remove`: a node and its subtree) stay in the arrays, marked
    dead, and are never nearest.
    """

    def __init__(self, space, dim: int, capacity: int = 1024):
        self.space = space
        self.q = np.empty((capacity, dim))
        self.parent = np.empty(capacity, dtype=np.int64)
        self.alive = np.zeros(capacity, dtype=bool)
        self.n = 0
        self.removed = 0
        self._kd, self._kd_idx, self._kd_m = None, np.zeros(0, dtype=np.int64), 0
        # R^n: nearest() through jit_tree's compiled KD-tree (exact), made at the first nearest()
        # (a planner without nearest-neighbour queries, EST/SBL, never loads it)
        self.jit = space.kind == "Rn"
        self.kd = None  # jit_tree's node records, nodes 0.._kd_n-1 linked
        self._kd_n = 0
        self._kd_dead = 0  # removed nodes still linked in that KD-tree
        self._kd_linked = 0  # tree size at the last relink

    def kd_sync(self) -> None:
        """Link the nodes added since the last call into the compiled KD-tree (made on first use)."""
        if self.kd is None:
            from . import jit_tree  # numba (OwnPlanner's warm_up imported and compiled it)

            self._J = jit_tree
            cap = len(self.q)
            self.kd = np.zeros((cap, self.q.shape[1] + 4))
            self.stack, self.plane = np.zeros(cap + 1, np.int64), np.zeros(cap + 1)
        if self._kd_n < self.n:
            if self._kd_n == 0:
                self._J.kd_root(self.kd, self.q)
                self._kd_n = 1
            self._J.kd_rebuild_from(self.kd, self.q, self._kd_n, self.n)
            self._kd_n = self.n

    def reserve(self, m: int) -> None:
        """Room for m more nodes (the arrays double)."""
        while self.n + m > len(self.q):
            self.q = np.concatenate([self.q, np.empty_like(self.q)])
            self.parent = np.concatenate([self.parent, np.empty_like(self.parent)])
            self.alive = np.concatenate([self.alive, np.zeros_like(self.alive)])
            if self.kd is not None:
                self.kd = np.concatenate([self.kd, np.zeros_like(self.kd)])
                self.stack, self.plane = np.zeros(len(self.q) + 1, np.int64), np.zeros(len(self.q) + 1)

    def add(self, q, parent: int = -1) -> int:
        if self.n == len(self.q):
            self.reserve(1)
        i = self.n
        self.q[i], self.parent[i], self.alive[i] = q, parent, True
        self.n += 1
        return i

    def remove(self, i: int) -> int:
        """Remove node i and its subtree; returns how many nodes were removed."""
        n = self.n
        dead = np.zeros(n, dtype=bool)
        dead[i] = True
        par = self.parent[:n]
        has = par >= 0
        while True:  # one vectorised pass per tree level below i
            grow = self.alive[:n] & ~dead & has & dead[np.where(has, par, 0)]
            if not grow.any():
                break
            dead |= grow
        dead &= self.alive[:n]
        self.alive[:n] &= ~dead
        k = int(dead.sum())
        self.count_removed(k)
        return k

    def kill(self, idx) -> int:
        """Mark nodes idx removed (a caller that knows the subtree: `remove` finds it)."""
        idx = np.asarray(idx, dtype=np.int64)
        k = int(self.alive[idx].sum())
        self.alive[idx] = False
        self.count_removed(k)
        return k

    def count_removed(self, k: int) -> None:
        """Note k nodes just marked dead (the KD-tree is relinked once they outnumber the live)."""
        self.removed += k
        if self.kd is None:
            return
        self._kd_dead += k
        if 2 * self._kd_dead > self.n - self.removed:
            self.kd_relink()

    def kd_relink(self) -> None:
        """Relink the KD-tree from the live nodes in a shuffled order (balanced on average)."""
        live = np.flatnonzero(self.alive[1:self.n]) + 1
        order = live[np.random.default_rng(len(live)).permutation(len(live))]  # reproducible
        self._J.kd_rebuild(self.kd, self.q, order)
        self._kd_dead, self._kd_linked, self._kd_n = 0, self.n, self.n

    @property
    def states(self) -> np.ndarray:
        return self.q[:self.n]

    def distances(self, q, lo: int = 0) -> np.ndarray:
        """Distance of nodes lo.. to q (inf for removed nodes)."""
        if self.space.kind == "Rn":  # the hot path: plain Euclidean, no dispatch
            diff = self.q[lo:self.n] - q
            d = np.sqrt(np.einsum("ij,ij->i", diff, diff))
        else:
            d = self.space.distance(self.q[lo:self.n], np.asarray(q))
        if self.removed:
            d = np.where(self.alive[lo:self.n], d, np.inf)
        return d

    def nearest(self, q) -> int:
        if self.jit:
            self.kd_sync()
            return int(self._J.kd_nearest(self.kd, self.alive, np.asarray(q, dtype=float), self.stack, self.plane)[0])
        return self._nearest(q)

    def _nearest(self, q) -> int:
        """The nearest live node (exact). Nodes 0..m-1 sit in a KD-tree over their position
        coordinates (all of R^n; x, y(, z) of SE2/SE3), newer ones in a buffer scanned linearly;
        the KD-tree is rebuilt when the buffer outgrows ~4 sqrt(m). For SE2/SE3 the position
        distance is a lower bound of the space's distance: the nearest by position gives a
        radius, and every node within it by position is a candidate."""
        q = np.asarray(q, dtype=float)
        m = self._kd_m
        if self.n - m > max(256, 4 * int(math.sqrt(m))):
            self._rebuild()
            m = self._kd_m
        best, arg = math.inf, -1
        if self.n > m:
            d = self.distances(q, m)
            j = int(np.argmin(d))
            best, arg = float(d[j]), m + j
        if m:
            arg2, d2 = self._kd_nearest(q, best)
            if d2 < best:
                arg, best = arg2, d2
        return arg

    def _rebuild(self) -> None:
        from scipy.spatial import cKDTree

        live = np.flatnonzero(self.alive[:self.n])
        self._kd_idx, self._kd_m = live, self.n
        self._kd = cKDTree(self.q[live, :self.space.npos])

    def _kd_nearest(self, q, bound: float) -> tuple[int, float]:
        """(index, distance) of the nearest live node among the KD-tree's, if nearer than bound."""
        if not len(self._kd_idx):
            return -1, math.inf
        pos = q[:self.space.npos]
        if self.space.kind == "Rn":
            dd, jj = self._kd.query(pos)
            if self.alive[self._kd_idx[jj]]:
                return int(self._kd_idx[jj]), float(dd)
            k = 8
            while True:  # nodes removed since the build are skipped
                k = min(k, len(self._kd_idx))
                dd, jj = self._kd.query(pos, k=k)
                if k == 1:
                    if self.alive[self._kd_idx[jj]]:
                        return int(self._kd_idx[jj]), float(dd)
                else:
                    live = self.alive[self._kd_idx[jj]]
                    if live.any():
                        j = int(np.argmax(live))
                        return int(self._kd_idx[jj[j]]), float(dd[j])
                if k == len(self._kd_idx):
                    return -1, math.inf
                k *= 8
        _, jj = self._kd.query(pos, k=min(8, len(self._kd_idx)))
        cand = self._kd_idx[np.atleast_1d(jj)]
        d = self.space.distance(self.q[cand], q)
        d = np.where(self.alive[cand], d, np.inf)
        radius = min(float(d.min()), bound)
        if not math.isfinite(radius):
            radius = bound if math.isfinite(bound) else np.inf
        cand = self._kd_idx[self._kd.query_ball_point(pos, radius)] if math.isfinite(radius) else self._kd_idx
        if not len(cand):
            return -1, math.inf
        d = np.where(self.alive[cand], self.space.distance(self.q[cand], q), np.inf)
        j = int(np.argmin(d))
        return int(cand[j]), float(d[j])

    def path_to(self, i: int) -> list[int]:
        """Indices root .. i."""
        out = []
        while i >= 0:
            out.append(i)
            i = int(self.parent[i])
        return out[::-1]
