"""SBL, Single-query Bidirectional Lazy planner (our implementation of OMPL's geometric::SBL).

Two trees, rooted at the start and at the goal, grow in turn: a node is
picked through the tree's projection grid (sparse cells first), and a valid
state within `range` of it (up to 100 uniform tries) joins the tree WITHOUT
checking the edge. Whenever the new node's projection cell holds nodes of
the other tree, one of them (uniformly) is the candidate connection: the new
node gets a child at that node's state, and the two root-to-connection
branches are checked edge by edge from the roots (each edge at most once;
an invalid edge is removed with its subtree). Both branches valid: the path
is found. The projection is our simple default (`projection.projection_axes`).
Parameter, as OMPL's: range (0: 0.2 * the maximum extent).
"""
from __future__ import annotations

import numpy as np

from .base import OwnPlanner
from .tree import Tree
from .projection import ProjectionGrid


class _Side:
    def __init__(self, planner, root):
        self.tree, self.grid = Tree(planner.space, planner.dim), ProjectionGrid(planner.space)
        self.checked = [True]  # edge parent -> i known valid; the root has none
        self.grid.add(self.tree.add(root), root)

    def add(self, q, parent: int) -> int:
        i = self.tree.add(q, parent)
        self.checked.append(False)
        self.grid.add(i, q)
        return i

    def remove(self, i: int) -> None:
        before = self.tree.alive[:self.tree.n].copy()
        self.tree.remove(i)
        for j in np.flatnonzero(before & ~self.tree.alive[:self.tree.n]):
            self.grid.remove(int(j), self.tree.q[j])


class SBL(OwnPlanner):
    name = "SBL"
    nearest_queries = False  # expands from projection cells: no nearest-neighbour queries

    def defaults(self) -> None:
        self.range = 0.0
        self.invalidated = 0  # edges found invalid (removed with their subtree), last query

    def setRange(self, value: float) -> None:  # noqa: N802
        self.range = self.positive("range", value, zero_ok=True)

    def _branch_valid(self, side: _Side, i: int) -> bool:
        """Check the unchecked edges root .. i, from the root; remove the first invalid one's subtree."""
        t = side.tree
        for j in t.path_to(i):
            if side.checked[j]:
                continue
            if self.motion_valid(t.q[t.parent[j]], t.q[j]):
                side.checked[j] = True
            else:
                side.remove(j)
                self.invalidated += 1
                return False
        return True

    def plan(self, start, goal):
        step = self.range_or_default(self.range)
        sides = self.sides = (_Side(self, start), _Side(self, goal))
        self.invalidated = 0
        from_start = True
        while not self.stop():
            side, other = (sides[0], sides[1]) if from_start else (sides[1], sides[0])
            here = from_start
            from_start = not from_start
            existing = side.grid.select(self.rng)
            new = self.valid_sample_near(side.tree.q[existing], step)
            if new is None:
                continue
            i = side.add(new, existing)
            cell = other.grid.cell(new)
            if not cell:
                continue
            o = cell[int(self.rng.integers(len(cell)))]
            c = side.add(other.tree.q[o], i)  # the connection, an edge new -> other's node
            if self._branch_valid(side, c) and self._branch_valid(other, o):
                mine = [side.tree.q[j] for j in side.tree.path_to(i)]  # root .. new
                theirs = [other.tree.q[j] for j in other.tree.path_to(o)[::-1]]  # connection .. other root
                path = mine + theirs
                return path if here else path[::-1]
        return None
