"""A grid over a low-dimensional projection of the states, for EST and SBL.

OMPL's EST/SBL (as Kautham builds them) expand a tree from nodes picked by
the cells of a projection: a cell with fewer nodes is more likely to be
chosen (weight 1 / its node count), then a node of the cell uniformly. Our
projection is simpler than OMPL's default projection: the position
coordinates x, y of SE2 and x, y, z of SE3 (as OMPL's), and for R^n the first
min(2, n) coordinates (OMPL projects n > 2 joint spaces randomly), each axis
split into 20 cells over its bounds (OMPL's PROJECTION_DIMENSION_SPLITS).
"""
from __future__ import annotations

import numpy as np

SPLITS = 20


def projection_axes(space) -> tuple[int, ...]:
    if space.kind == "SE2":
        return (0, 1)
    if space.kind == "SE3":
        return (0, 1, 2)
    return tuple(range(min(2, space.dim)))


class ProjectionGrid:
    """Node indices by projection cell; `select(rng)` picks a node, sparse cells first."""

    def __init__(self, space):
        self.axes = np.array(projection_axes(space))
        lo, hi = np.asarray(space.low)[self.axes], np.asarray(space.high)[self.axes]
        self.low = lo
        self.size = np.where(hi > lo, (hi - lo) / SPLITS, 1.0)
        self.cells: dict[tuple, list[int]] = {}
        self.slot: dict[tuple, int] = {}  # cell -> index in `weights`
        self.keys: list[tuple] = []
        self.weights = np.zeros(64)

    def key(self, q) -> tuple:
        return tuple(np.floor((np.asarray(q)[self.axes] - self.low) / self.size).astype(np.int64).tolist())

    def cell(self, q) -> list[int]:
        """The nodes in q's cell (empty list when none)."""
        return self.cells.get(self.key(q), [])

    def add(self, i: int, q) -> None:
        k = self.key(q)
        members = self.cells.setdefault(k, [])
        members.append(i)
        s = self.slot.get(k)
        if s is None:
            s = self.slot[k] = len(self.keys)
            self.keys.append(k)
            if s == len(self.weights):
                self.weights = np.concatenate([self.weights, np.zeros_like(self.weights)])
        self.weights[s] = 1.0 / len(members)

    def remove(self, i: int, q) -> None:
        k = self.key(q)
        members = self.cells[k]
        members.remove(i)
        self.weights[self.slot[k]] = 1.0 / len(members) if members else 0.0

    def select(self, rng) -> int:
        w = self.weights[:len(self.keys)]
        c = np.cumsum(w)
        s = int(np.searchsorted(c, rng.random() * c[-1], side="right"))
        members = self.cells[self.keys[min(s, len(self.keys) - 1)]]
        return members[int(rng.integers(len(members)))]
