"""OMPL's control RRT, many iterations at a time over a batched propagator.

OMPL's `control::RRT` iteration: sample a state (the goal's sample with
probability `goal_bias`), take the tree node nearest to it, sample a random
control and a random duration in [min, max] steps, propagate while valid
(the motion ends at the last valid state) and, when at least `min` steps were
valid, add the end state as a child of that node; stop when a node reaches
the goal region. In OMPL (and the ompl 2.0 wheel) every propagation step is
one Python callback, which keeps Kautham's control demos (car: 2 s) out of
reach on this machine.

Here a batch of iterations runs together: their targets, nearest nodes (in
the tree as it stands at the batch's start; exact, through yaw-binned KD-trees,
experts.kinonn), controls and durations are drawn at once. Analytic models
integrate every motion for its whole duration in lock-step (numpy RK4, the
propagator's own) and check all the states in one call: the numpy planar
checker (collision.planar) where the scene qualifies, else MuJoCo's
multi-copy batch; physics propagators take one batched call per step. The
path found is re-checked by MuJoCo (`confirm`). It is the same algorithm
with the tree updated every batch instead of every iteration, so a batch's
motions do not extend each other. The batch grows with the tree (at most
one new motion per node already there, up to `batch`), so the first
iterations are OMPL's one by one and the lag stays small against the tree.
With batch = 1 it is OMPL's RRT.

SE3 states (Kautham's F16, dynamics.plane) take the same loop: the model
integrates every motion in one closed-form call (`prop.substates`), MuJoCo's
multi-copy batch checks them, and the nearest neighbours come from
experts.kinose3 (exact under |dp| + acos|<q1, q2>|). OMPL's intermediate
states (every propagation step a node, the goal tested at each) are an option.
"""
from __future__ import annotations

import copy
import time

import numpy as np

from ..dynamics.kinematic import Propagator
from .kinonn import NearestIndex, metric_of
from .kinose3 import SE3NearestIndex
from .kinotree import _finish, _Tree

DEFAULT_BATCH = 512


class _Nodes:
    """Growable tree arrays with batched appends (states, parent, control, steps)."""

    def __init__(self, x0: np.ndarray, m: int, capacity: int = 4096):
        self.X = np.empty((capacity, len(x0)))
        self.parent = np.full(capacity, -1, dtype=np.int64)
        self.U = np.zeros((capacity, m))
        self.steps = np.zeros(capacity, dtype=np.int64)
        self.X[0], self.size = x0, 1

    def add(self, X, parent, U, steps) -> int:
        """Append rows; returns the index of the first."""
        n, i = len(X), self.size
        while i + n > len(self.X):
            for name in ("X", "parent", "U", "steps"):
                a = getattr(self, name)
                setattr(self, name, np.concatenate([a, np.zeros_like(a)]))
        self.X[i:i + n], self.parent[i:i + n], self.U[i:i + n], self.steps[i:i + n] = X, parent, U, steps
        self.size += n
        return i

    path = _Tree.path  # (states, controls, steps) from the root to node i


def fast_propagator(prop, scene, margin: float = 0.0):
    """`prop` checking batches with the numpy planar checker (collision.planar) where the scene
    qualifies (same answers as MuJoCo's, several times faster), else `prop` itself."""
    from ..collision.planar import PlanarChecker

    if type(prop) is not Propagator:
        return prop
    try:
        checker = PlanarChecker(scene, margin)
    except ValueError:
        return prop
    fast = copy.copy(prop)
    fast.valid_configs = checker.valid
    return fast


def propagate_while_valid(prop, x0, U, steps, intermediate: bool = False):
    """`Propagator.propagate` (OMPL's propagateWhileValid) for many motions, checked in one call.

    Every motion is integrated for its whole duration first (the same RK4 sub-steps, so the
    same states; `prop.substates` where the model integrates itself, as the f16 plane), then all
    their sub-step states are checked in one batch; a motion keeps its steps up to the first
    invalid one. Analytic propagators only. With `intermediate`, also the state after each
    propagation step, [S, K, n] (OMPL's intermediate states).
    """
    from ..dynamics.kinematic import rk4, valid_prefix

    K, n = U.shape[0], prop.state_dim
    S, sub = int(steps.max(initial=0)), prop.substeps
    if hasattr(prop, "substates"):  # a model with its own batched integration (dynamics.plane)
        with np.errstate(all="ignore"):
            xs = prop.substates(x0, U, S)
    else:
        xs = np.empty((S, sub, K, n))
        x = np.array(x0, dtype=float)
        with np.errstate(invalid="ignore"):
            for s in range(S):
                for j in range(sub):
                    x = rk4(prop.model, x, U, prop.dt)
                    xs[s, j] = x
    ends, nvalid = valid_prefix(prop.valid, xs, x0, steps)
    if intermediate:
        return ends, nvalid, xs[:, sub - 1]
    return ends, nvalid


def _chains(step_states, near, U, nvalid, ok, size):
    """Tree rows for OMPL's intermediate states: motion i (of `ok`) adds nvalid[i] one-step nodes, each
    the child of the one before (the first of near[i]), numbered from `size` in order."""
    v = nvalid[ok]
    mot = np.repeat(ok, v)  # the motion of each new node
    j = np.arange(int(v.sum())) - np.repeat(np.cumsum(v) - v, v)  # its step within the motion
    parent = size + np.arange(len(j)) - 1
    parent[j == 0] = near[mot[j == 0]]
    return step_states[j, mot], parent, U[mot], np.ones(len(j), dtype=np.int64)


def rrt_batched(prop, x0, goal, rng, *, time_limit=1.0, iterations=0, goal_bias=0.05, batch=DEFAULT_BATCH,
                confirm=None, intermediate_states=False):
    """OMPL's control RRT with up to `batch` iterations per batched propagation.

    `prop.distance` must be at least |dxy| + 0.5 |dyaw| (true of the metrics here) for the
    nearest-neighbour search (experts.kinonn) to be exact; SE3 propagators (`prop.metric == "se3"`,
    the f16 plane) use experts.kinose3, exact for metrics at least the position distance. `confirm(states, controls, steps)`,
    when given, re-checks a path that reaches the goal (e.g. with MuJoCo's checker where `prop`
    uses a faster one); a path it rejects is not returned and the search goes on.
    `intermediate_states` (OMPL's RRT::setIntermediateStates, analytic propagators): every
    propagation step's state joins the tree, as a one-step child of the one before, and the goal
    is tested at each (OMPL stops a motion at its first state in the goal).
    Reproducible by `rng` under an iteration budget; returns a kinotree.TreeSolution.
    """
    tree = _Nodes(np.asarray(x0, dtype=float), prop.control_dim)
    if getattr(prop, "metric", "") == "se3":  # full SE3 states (the f16 plane): position KD-tree, exact
        index = SE3NearestIndex(prop.distance, tree.X)
    else:
        index = NearestIndex(metric_of(prop), tree.X)
    min_d = prop.settings.min_duration
    prop_all = type(prop) is Propagator or hasattr(prop, "substates")
    if intermediate_states and not prop_all:
        raise ValueError("intermediate states need an analytic propagator")
    t0 = time.perf_counter()
    best, it = None, 0
    if goal.distance(tree.X[:1])[0] <= goal.tolerance:
        best = 0
    batch = max(1, int(batch))
    last = 0.0  # the last batch's duration: a batch that would end past the time limit is not started
    while best is None:
        now = time.perf_counter()
        if (iterations > 0 and it >= iterations) or (iterations <= 0 and now - t0 + last >= time_limit):
            break
        k = min(batch, tree.size) if iterations <= 0 else min(batch, tree.size, iterations - it)
        it += k
        targets = prop.sample_states(rng, k)
        for j in np.flatnonzero(rng.random(k) < goal_bias):
            targets[j] = goal.sample(rng)
        near = index.nearest(targets, tree.size)  # OMPL: nearest to the (goal) sample in the space's metric
        U = prop.sample_controls(rng, k)
        steps = prop.sample_steps(rng, k)
        if intermediate_states:
            ends, nvalid, step_states = propagate_while_valid(prop, tree.X[near], U, steps, intermediate=True)
        elif prop_all:
            ends, nvalid = propagate_while_valid(prop, tree.X[near], U, steps)
        else:
            ends, nvalid = prop.propagate(tree.X[near], U, steps)
        ok = np.flatnonzero(nvalid >= min_d)
        last = time.perf_counter() - now
        if not ok.size:
            continue
        if intermediate_states:
            ends, parent, Uk, Sk = _chains(step_states, near, U, nvalid, ok, tree.size)
            first = tree.add(ends, parent, Uk, Sk)
            index.rebind(tree.X)
            for h in np.flatnonzero(goal.distance(ends) <= goal.tolerance):  # in OMPL's order
                if confirm is None or confirm(*tree.path(first + int(h))):
                    best = first + int(h)
                    break
            continue
        first = tree.add(ends[ok], near[ok], U[ok], nvalid[ok])
        index.rebind(tree.X)
        for h in np.flatnonzero(goal.distance(ends[ok]) <= goal.tolerance):
            if confirm is None or confirm(*tree.path(first + int(h))):
                best = first + int(h)
                break
    tree.X = tree.X[:tree.size]
    return _finish(tree, best, prop.settings.step, it, goal)
