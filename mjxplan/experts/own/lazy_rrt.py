"""LazyRRT (our implementation of OMPL's geometric::LazyRRT).

RRT that grows its tree without checking anything: a new node is the sample
steered `range` from its nearest node. When a node reaches the goal, the
edges of its branch are checked from the root outwards, each at most once
(a checked edge is remembered as valid, as OMPL's Motion::valid); the first
invalid edge is removed with its whole subtree and the search goes on.
Parameters, as OMPL's: `range` (0: 0.2 * the space's maximum extent) and
`goal_bias` (0.05).

In R^n the unchecked growth (LazyRRT's whole loop between goal hits) runs
compiled (`jit_tree.lazy_grow`: a KD-tree and the steering in numba), 256
samples a call; the samples, the order and the result are those of one
sample at a time. Other spaces take the Python loop (`Tree.nearest`).
"""
from __future__ import annotations

import numpy as np

from .base import OwnPlanner
from .jit_tree import kill_subtree, lazy_grow
from .tree import Tree

CHUNK = 256  # samples drawn (and grown, compiled) per call: the time limit is checked between calls


class LazyRRT(OwnPlanner):
    name = "LazyRRT"

    def defaults(self) -> None:
        self.range, self.goal_bias = 0.0, 0.05
        self.invalidated = 0  # edges found invalid (and removed with their subtree), last query
        self.edge_checks = 0  # motion checks of tree edges, last query (each edge at most once)

    def setRange(self, value: float) -> None:  # noqa: N802 (OMPL's setter names are the parameters)
        self.range = self.positive("range", value, zero_ok=True)

    def setGoalBias(self, value: float) -> None:  # noqa: N802
        self.goal_bias = self.positive("goal_bias", value, zero_ok=True, most=1.0)

    def plan(self, start, goal):
        step = self.range_or_default(self.range)
        tree = self.tree = Tree(self.space, self.dim, capacity=1 << 16)  # grows unchecked: fewer doublings
        tree.add(start)
        self._checked = np.zeros(1024, dtype=bool)  # edge parent -> i known valid (the root: its state is)
        self._checked[0] = True
        self.invalidated = self.edge_checks = 0
        if self.space.kind == "Rn":
            return self._plan_jit(tree, np.asarray(goal, dtype=float), step)
        while not self.stop():
            target = self.sample_or_goal(goal, self.goal_bias)
            near = tree.nearest(target)
            i = tree.add(self.steer(tree.q[near], target, step), near)
            if not self.reached(float(self.distance(tree.q[i], goal))):
                continue
            path = self._check_branch(tree, i, tree.remove)
            if path is not None:
                return path
        return None

    def _check_branch(self, tree, i: int, remove):
        """The states root .. i if every edge of the branch is valid; else remove the first
        invalid edge's subtree (remove(j)) and return None. Checked edges are never re-checked."""
        if len(self._checked) < tree.n:
            self._checked = np.concatenate([self._checked, np.zeros(len(tree.q), dtype=bool)])
        checked = self._checked
        branch = tree.path_to(i)
        for j in branch:  # from the root outwards
            if checked[j]:
                continue
            self.edge_checks += 1
            if self.motion_valid(tree.q[tree.parent[j]], tree.q[j]):
                checked[j] = True
            else:
                remove(j)
                self.invalidated += 1
                return None
        return [tree.q[j] for j in branch]

    def _plan_jit(self, tree, goal, step):
        """R^n: the unchecked growth runs compiled (jit_tree.lazy_grow), CHUNK samples a call."""
        rng, space = self.rng, self.space
        child, sibling = np.full(1, -1, np.int64), np.full(1, -1, np.int64)

        def remove(j: int) -> None:  # j and its subtree (compiled, through the child/sibling links)
            tree.count_removed(kill_subtree(child, sibling, tree.alive, tree.kd, j, tree.stack))

        while True:
            size = CHUNK if self._budget <= 0 else min(CHUNK, self._budget - self._iters)
            if size <= 0 or self.stop(0):
                return None
            bias = rng.random(size) < self.goal_bias
            T = space.sample(rng, size)
            T[bias] = goal
            pos = 0
            while pos < size:
                tree.reserve(size - pos)
                tree.kd_sync()
                if len(child) < len(tree.q):
                    child = np.concatenate([child, np.full(len(tree.q) - len(child), -1, np.int64)])
                    sibling = np.concatenate([sibling, np.full(len(tree.q) - len(sibling), -1, np.int64)])
                tree.n, used, hit = lazy_grow(tree.q, tree.parent, tree.alive, tree.kd, tree.n, T[pos:], goal, step,
                                              tree.stack, tree.plane, child, sibling)
                tree._kd_n = tree.n  # lazy_grow linked its nodes
                self._iters += used
                pos += used
                if tree.n > max(4096, 2 * tree._kd_linked):  # insertion order is the growth's: rebalance
                    tree.kd_relink()
                if hit:
                    path = self._check_branch(tree, tree.n - 1, remove)
                    if path is not None:
                        return path
