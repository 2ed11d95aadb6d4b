"""pRRT (our implementation of OMPL's geometric::pRRT: RRT grown by several threads sharing one tree).

"Parallel" here means batched, not threaded: each iteration draws
`thread_count` goal-biased samples (one per OMPL thread), finds their nearest
nodes in the tree as it stood at the iteration's start (as concurrent threads
see it), steers each `range` towards its sample, and checks the batch's
motions in ONE batched validity call (all their states in a multi-copy
MuJoCo model, `OwnPlanner.motions_valid`); the valid ones join the tree. The
first node that reaches the goal ends the search. Each sample counts as one
iteration (one termination check of one OMPL thread), so an iteration budget
means the same number of samples as RRT's. Parameters, as OMPL's: range
(0: 0.2 * the maximum extent), goal_bias (0.05), thread_count (2).
"""
from __future__ import annotations

import numpy as np

from .base import OwnPlanner
from .tree import Tree


class pRRT(OwnPlanner):  # noqa: N801 (OMPL's name)
    name = "pRRT"
    batched = True

    def defaults(self) -> None:
        self.range, self.goal_bias, self.thread_count = 0.0, 0.05, 2
        self.batches = 0  # batched validity calls, last query

    def setRange(self, value: float) -> None:  # noqa: N802
        self.range = self.positive("range", value, zero_ok=True)

    def setGoalBias(self, value: float) -> None:  # noqa: N802
        self.goal_bias = self.positive("goal_bias", value, zero_ok=True, most=1.0)

    def setThreadCount(self, value: int) -> None:  # noqa: N802
        self.thread_count = int(self.positive("thread_count", value, most=1024))

    def plan(self, start, goal):
        step = self.range_or_default(self.range)
        k, space = self.thread_count, self.space
        tree = self.tree = Tree(space, self.dim)
        tree.add(start)
        goal = np.asarray(goal, dtype=float)
        self.batches = 0
        while not self.stop(k):
            bias = self.rng.random(k) < self.goal_bias
            targets = space.sample(self.rng, k)
            targets[bias] = goal
            near = np.array([tree.nearest(x) for x in targets])  # the tree as it stood at the iteration's start
            A = tree.q[near]
            d = space.distance(A, targets)
            t = np.minimum(1.0, step / np.maximum(d, 1e-300))
            B = np.where((d <= step)[:, None], targets, space.interpolate(A, targets, t))
            ok = self.motions_valid(A, B)
            self.batches += 1
            at_goal = space.distance(B, goal) <= 1e-9  # OwnPlanner.reached, for the whole batch
            for j in np.flatnonzero(ok):
                i = tree.add(B[j], int(near[j]))
                if at_goal[j]:
                    return [tree.q[m] for m in tree.path_to(i)]
        return None
