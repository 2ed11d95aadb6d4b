"""LazyRRT (our implementation of OMPL's geometric::LazyRRT).

RRT that grows its tree without checking anything: a new node is the sample
steered `range` from its nearest node. When a node reaches the goal, the
edges of its branch are checked from the root outwards, each at most once
(a checked edge is remembered as valid); the first invalid edge is removed
with its whole subtree and the search goes on. Parameters, as OMPL's:
`range` (0: 0.2 * the space's maximum extent) and `goal_bias` (0.05).
"""
from __future__ import annotations

import numpy as np

from .base import OwnPlanner, Tree


class LazyRRT(OwnPlanner):
    name = "LazyRRT"

    def defaults(self) -> None:
        self.range, self.goal_bias = 0.0, 0.05
        self.invalidated = 0  # edges found invalid (and removed with their subtree), last query

    def setRange(self, value: float) -> None:  # noqa: N802 (OMPL's setter names are the parameters)
        self.range = self.positive("range", value, zero_ok=True)

    def setGoalBias(self, value: float) -> None:  # noqa: N802
        self.goal_bias = self.positive("goal_bias", value, zero_ok=True, most=1.0)

    def plan(self, start, goal):
        step = self.range_or_default(self.range)
        tree = self.tree = Tree(self.space, self.dim)
        tree.add(start)
        checked = np.zeros(1024, dtype=bool)  # edge parent -> i known valid (the root: its state is)
        checked[0] = True
        self.invalidated = 0
        while not self.stop():
            target = self.sample_or_goal(goal, self.goal_bias)
            near = tree.nearest(target)
            i = tree.add(self.steer(tree.q[near], target, step), near)
            if i >= len(checked):
                checked = np.concatenate([checked, np.zeros_like(checked)])
            if not self.reached(float(self.distance(tree.q[i], goal))):
                continue
            branch = tree.path_to(i)
            for j in branch:  # from the root outwards
                if checked[j]:
                    continue
                if self.motion_valid(tree.q[tree.parent[j]], tree.q[j]):
                    checked[j] = True
                else:
                    tree.remove(j)
                    self.invalidated += 1
                    break
            else:
                return [tree.q[j] for j in branch]
        return None
