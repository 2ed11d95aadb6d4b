"""Kinodynamic tree planners in numpy over a batched propagator: RRT with a
best-of-K directed control sampler, and SST.

Why not OMPL for these: the ompl 2.0.1 wheel binds no constructor for
`control.SST` (nor `PDST`), and its `DirectedControlSampler` cannot be
subclassed from Python, so OMPL's planners propagate one control per Python
callback. Here a directed sampler propagates K candidate controls in one call
(numpy for analytic models, one vmapped MJX call or one multithreaded
`mujoco.rollout` for physics) and keeps the candidate that ends nearest the
sampled target, which is what OMPL's SimpleDirectedControlSampler does with
K samples.

A propagator provides: state_dim, sample_states(rng, n), distance(A, b),
sample_controls(rng, k), sample_steps(rng, k), propagate(x0, U, steps) ->
(ends, nvalid) and settings.min_duration. A goal provides distance(X) ->
[N], tolerance, and sample(rng) -> state.

SST follows Li, Littlefield and Bekris (2016): best-first selection among
active nodes within `selection_radius` of a random sample, Monte-Carlo
propagation, and a witness set with `pruning_radius` that keeps one
(cheapest) representative per witness; dominated leaves are removed. Cost is
the trajectory's duration. It is anytime: it runs until the time limit or
iteration budget and returns the cheapest solution.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np


@dataclass
class TreeSolution:
    states: np.ndarray  # [T, n]
    controls: np.ndarray  # [T-1, m]
    steps: np.ndarray  # [T-1] propagation steps
    cost: float  # duration in propagation steps x step
    exact: bool
    iterations: int
    goal_distance: float


class _Tree:
    """Growable node arrays (states, parent, control, steps, cost)."""

    def __init__(self, x0: np.ndarray, m: int, capacity: int = 1024):
        n = len(x0)
        self.X = np.empty((capacity, n))
        self.parent = np.full(capacity, -1, dtype=np.int64)
        self.U = np.zeros((capacity, m))
        self.steps = np.zeros(capacity, dtype=np.int64)
        self.cost = np.zeros(capacity)
        self.active = np.zeros(capacity, dtype=bool)
        self.children = np.zeros(capacity, dtype=np.int64)
        self.size = 0
        self.add(x0, -1, np.zeros(m), 0, 0.0)

    def add(self, x, parent, u, steps, cost) -> int:
        if self.size == len(self.X):
            grow = len(self.X)
            self.X = np.concatenate([self.X, np.empty_like(self.X[:grow])])
            for name in ("parent", "U", "steps", "cost", "active", "children"):
                a = getattr(self, name)
                setattr(self, name, np.concatenate([a, np.zeros_like(a[:grow])]))
        i = self.size
        self.X[i], self.parent[i], self.U[i], self.steps[i], self.cost[i] = x, parent, u, steps, cost
        self.active[i], self.children[i] = True, 0
        if parent >= 0:
            self.children[parent] += 1
        self.size += 1
        return i

    def path(self, i: int):
        idx = []
        while i >= 0:
            idx.append(i)
            i = int(self.parent[i])
        idx = idx[::-1]
        return self.X[idx].copy(), self.U[idx[1:]].copy(), self.steps[idx[1:]].copy()


def _budget(time_limit: float, iterations: int):
    t0 = time.perf_counter()
    if iterations > 0:
        return lambda it: it >= iterations
    return lambda it: time.perf_counter() - t0 >= time_limit


def _sample_target(prop, goal, rng, goal_bias):
    if rng.random() < goal_bias:
        return goal.sample(rng), True
    return prop.sample_states(rng, 1)[0], False


def _finish(tree, best, step, it, goal):
    if best is None:  # approximate: the node nearest the goal
        d = goal.distance(tree.X[:tree.size])
        best = int(np.nanargmin(d))
        exact = False
    else:
        exact = True
    X, U, S = tree.path(best)
    gd = float(goal.distance(X[-1:])[0])
    return TreeSolution(X, U, S, float(S.sum() * step), exact, it, gd)


def rrt_best_of_k(prop, x0, goal, rng, *, time_limit=1.0, iterations=0, goal_bias=0.05, candidates=8):
    """Kinodynamic RRT; each extension propagates `candidates` controls in one batched call."""
    tree = _Tree(np.asarray(x0, dtype=float), prop.control_dim)
    done = _budget(time_limit, iterations)
    min_d = prop.settings.min_duration
    best, it = None, 0
    if goal.distance(tree.X[:1])[0] <= goal.tolerance:
        best = 0
    while best is None and not done(it):
        it += 1
        target, to_goal = _sample_target(prop, goal, rng, goal_bias)
        # towards the goal, measure in the goal's own metric (e.g. only the pushed object's position)
        metric = goal.distance if to_goal else (lambda X: prop.distance(X, target))
        near = int(np.argmin(metric(tree.X[:tree.size])))
        U = prop.sample_controls(rng, candidates)
        steps = prop.sample_steps(rng, candidates)
        ends, nvalid = prop.propagate(tree.X[near], U, steps)
        ok = nvalid >= min_d
        if not ok.any():
            continue
        d = np.where(ok, metric(ends), np.inf)
        k = int(np.argmin(d))
        i = tree.add(ends[k], near, U[k], nvalid[k], tree.cost[near] + nvalid[k] * prop.settings.step)
        if goal.distance(ends[k:k + 1])[0] <= goal.tolerance:
            best = i
    return _finish(tree, best, prop.settings.step, it, goal)


def sst(prop, x0, goal, rng, *, time_limit=1.0, iterations=0, goal_bias=0.05, selection_radius=0.2,
        pruning_radius=0.1, stop_on_first=False):
    """Stable Sparse RRT (anytime, asymptotically near-optimal in duration)."""
    tree = _Tree(np.asarray(x0, dtype=float), prop.control_dim)
    W = [np.asarray(x0, dtype=float)]  # witnesses
    rep = [0]  # representative node of each witness
    done = _budget(time_limit, iterations)
    min_d, step = prop.settings.min_duration, prop.settings.step
    best, best_cost, it = None, np.inf, 0
    if goal.distance(tree.X[:1])[0] <= goal.tolerance:
        best, best_cost = 0, 0.0
    while not done(it) and not (stop_on_first and best is not None):
        it += 1
        target, _ = _sample_target(prop, goal, rng, goal_bias)
        act = np.flatnonzero(tree.active[:tree.size])
        d = prop.distance(tree.X[act], target)
        near = act[d <= selection_radius]
        sel = int(near[np.argmin(tree.cost[near])]) if near.size else int(act[np.argmin(d)])
        U = prop.sample_controls(rng, 1)
        ends, nvalid = prop.propagate(tree.X[sel], U, prop.sample_steps(rng, 1))
        if nvalid[0] < min_d:
            continue
        x_new, c_new = ends[0], tree.cost[sel] + nvalid[0] * step
        if c_new >= best_cost:
            continue  # cannot improve on the solution found
        Wa = np.asarray(W)
        dw = prop.distance(Wa, x_new)
        w = int(np.argmin(dw))
        if dw[w] > pruning_radius:
            W.append(x_new.copy())
            rep.append(-1)
            w = len(W) - 1
        old = rep[w]
        if old >= 0 and tree.cost[old] <= c_new:
            continue  # the witness already has a cheaper representative
        i = tree.add(x_new, sel, U[0], nvalid[0], c_new)
        rep[w] = i
        if old >= 0:
            tree.active[old] = False
            _prune(tree, old, best)
        if goal.distance(ends[:1])[0] <= goal.tolerance and c_new < best_cost:
            best, best_cost = i, c_new
    return _finish(tree, best, step, it, goal)


def _prune(tree: _Tree, i: int, keep) -> None:
    """Remove inactive leaves upward (never the solution node `keep`)."""
    while i > 0 and i != keep and not tree.active[i] and tree.children[i] == 0:
        p = int(tree.parent[i])
        tree.children[p] -= 1
        tree.parent[i] = -2  # deleted
        i = p
