"""LazyRRT (our implementation of OMPL's geometric::LazyRRT).

RRT that grows its tree without checking anything: a new node is the sample
steered `range` from its nearest node. When a node reaches the goal, the
edges of its branch are checked from the root outwards, each at most once
(a checked edge is remembered as valid, as OMPL's Motion::valid); the first
invalid edge is removed with its whole subtree and the search goes on.
Parameters, as OMPL's: `range` (0: 0.2 * the space's maximum extent) and
`goal_bias` (0.05).

In R^n the growth runs in blocks, with the same result as one sample at a
time: a block of samples is drawn, all their nearest nodes are found in one
batched query (`nn_batch.ForestNN`) against the tree as it stands, and all
are steered at once; the samples are then accepted in order up to the first
one whose nearest node would have been a node added earlier in the same
block (or the first that reaches the goal), and the rest is redone against
the grown tree. Unchecked growth is the whole of LazyRRT's loop, so this is
where its time went (one Python-level nearest query per sample).
"""
from __future__ import annotations

import math

import numpy as np

from .base import OwnPlanner
from .nn_batch import ForestNN
from .tree import Tree

BLOCK_MAX = 256  # samples per block (conflicts grow with the block; the tree's size limits them)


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
        tree = self.tree = Tree(self.space, self.dim)
        tree.add(start)
        self._checked = np.zeros(1024, dtype=bool)  # edge parent -> i known valid (the root: its state is)
        self._checked[0] = True
        self.invalidated = self.edge_checks = 0
        if self.space.kind == "Rn":
            return self._plan_blocks(tree, np.asarray(goal, dtype=float), step)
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

    def _plan_blocks(self, tree, goal, step):
        nn, rng, space = ForestNN(tree), self.rng, self.space
        children: list[list[int]] = [[]]

        def remove(j: int) -> None:  # j and its subtree, found through the children lists
            children[int(tree.parent[j])].remove(j)
            stack, out = [j], []
            while stack:
                x = stack.pop()
                out.append(x)
                stack.extend(children[x])
            tree.kill(out)

        while True:
            size = min(BLOCK_MAX, max(8, 4 * int(math.sqrt(tree.n - tree.removed))))
            if self._budget > 0:
                size = min(size, self._budget - self._iters)
            if size <= 0 or self.stop(0):
                return None
            bias = rng.random(size) < self.goal_bias
            T = space.sample(rng, size)
            T[bias] = goal
            pos = 0
            while pos < size:
                S = T[pos:]
                near, new, at_goal = self._block(tree, nn.query(S), S, goal, step)
                a = int(at_goal[0]) + 1 if len(at_goal) else len(S)
                near, new = near[:a], new[:a]
                ids = tree.add_many(new, near)
                children.extend([] for _ in range(a))
                for p, i in zip(near.tolist(), ids.tolist()):
                    children[p].append(i)
                self._iters += a
                pos += a
                if len(at_goal):
                    path = self._check_branch(tree, int(ids[-1]), remove)
                    if path is not None:
                        return path

    def _block(self, tree, nearest, S, goal, step):
        """Parents and new states of samples S[m] taken in order, as one at a time would: the
        batched nearest (old tree) is corrected, sample by sample, wherever a node added earlier
        in the block is nearer (then the new state is steered from that node instead)."""
        near, dn = nearest
        n0, m = tree.n, len(S)
        A = tree.q[near]
        new = np.where((dn <= step)[:, None], S, A + (S - A) * np.minimum(1.0, step / np.maximum(dn, 1e-300))[:, None])
        if m > 1:
            dd = np.sqrt(((S[:, None, :] - new[None, :, :]) ** 2).sum(-1))
            conflict = np.tril(dd < dn[:, None], -1)
            c = 0
            while True:
                rows = conflict[c:].any(axis=1)
                if not rows.any():
                    break
                c += int(np.argmax(rows))  # the first sample whose nearest is a node of this block
                k = int(np.argmin(dd[c, :c]))
                near[c] = n0 + k
                d = float(dd[c, k])
                new[c] = S[c] if d <= step else new[k] + (S[c] - new[k]) * (step / d)
                conflict[c] = False
                dd[:, c] = np.sqrt(((S - new[c]) ** 2).sum(-1))
                conflict[c + 1:, c] = dd[c + 1:, c] < dn[c + 1:]
                c += 1
        at_goal = np.flatnonzero(((new - goal) ** 2).sum(-1) <= 1e-18)  # OwnPlanner.reached
        return near, new, at_goal
