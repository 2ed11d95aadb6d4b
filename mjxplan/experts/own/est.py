"""EST, Expansive Space Trees (our implementation of the projection-based EST that Kautham's omplEST
builds: OMPL's geometric::EST with a projection evaluator, today's ProjEST).

Each iteration picks a tree node through a projection grid (a sparsely
filled cell is more likely, `projection.ProjectionGrid`), draws a valid state
within `range` of it (OMPL's valid-state sampler: up to 100 uniform tries
near the node) or, with probability `goal_bias`, the goal, and adds it when
the straight motion from the node is valid. The projection is our simple
default (`projection.projection_axes`). Parameters, as OMPL's: range (0: 0.2
* the maximum extent) and goal_bias (0.05).
"""
from __future__ import annotations

import numpy as np

from .base import OwnPlanner
from .tree import Tree
from .projection import ProjectionGrid


class EST(OwnPlanner):
    name = "EST"
    nearest_queries = False  # expands from projection cells: no nearest-neighbour queries

    def defaults(self) -> None:
        self.range, self.goal_bias = 0.0, 0.05

    def setRange(self, value: float) -> None:  # noqa: N802
        self.range = self.positive("range", value, zero_ok=True)

    def setGoalBias(self, value: float) -> None:  # noqa: N802
        self.goal_bias = self.positive("goal_bias", value, zero_ok=True, most=1.0)

    def plan(self, start, goal):
        step = self.range_or_default(self.range)
        tree, grid = Tree(self.space, self.dim), ProjectionGrid(self.space)
        self.tree = tree
        grid.add(tree.add(start), start)
        goal = np.asarray(goal, dtype=float)
        while not self.stop():
            existing = grid.select(self.rng)
            base = tree.q[existing]
            if self.rng.random() < self.goal_bias:
                new = goal
            else:
                new = self.valid_sample_near(base, step)
                if new is None:
                    continue
            if not self.motion_valid(base, new):
                continue
            i = tree.add(new, existing)
            grid.add(i, new)
            if self.reached(float(self.distance(new, goal))):
                return [tree.q[j] for j in tree.path_to(i)]
        return None
