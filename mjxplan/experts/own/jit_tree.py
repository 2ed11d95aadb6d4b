"""Compiled (numba) tree growth for our planners in R^n: an insert-only KD-tree and LazyRRT's unchecked loop.

LazyRRT checks nothing until a node reaches the goal, so its loop is pure
nearest-neighbour + steering: in Python that is ~50-90 us a sample, in
numba ~1 us. The KD-tree is insert-only and unbalanced (nodes arrive in
random-sample order, so it stays shallow), one split axis per depth
(depth mod dim); removed nodes (`alive` False) stay in it as waypoints and
are never returned, until they outnumber the live ones and the tree is
relinked from the live nodes in a shuffled order (`kd_rebuild`). Euclidean distance on all coordinates: R^n only.

The kernels work on the caller's `Tree` arrays (q, parent, alive) plus
three int arrays of the same capacity (left, right, axis); compiled once
per process (cache=True keeps the machine code in __pycache__).
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def kd_insert(q, left, right, axis, i):
    """Insert node i (q[i]) under root 0 (i > 0)."""
    d = q.shape[1]
    j, depth = 0, 0
    while True:
        a = axis[j]
        if q[i, a] < q[j, a]:
            if left[j] < 0:
                left[j] = i
                break
            j = left[j]
        else:
            if right[j] < 0:
                right[j] = i
                break
            j = right[j]
        depth += 1
    axis[i] = (depth + 1) % d
    left[i] = -1
    right[i] = -1


@njit(cache=True)
def kd_rebuild(q, left, right, axis, order):
    """Relink the KD-tree as root 0 plus the nodes `order`, inserted in that order (dropping
    removed nodes from it: a search through a removed region finds no bound to prune with)."""
    left[0] = -1
    right[0] = -1
    axis[0] = 0
    for i in order:
        kd_insert(q, left, right, axis, i)


@njit(cache=True)
def kd_nearest(q, left, right, axis, alive, x, stack, plane):
    """(index, squared distance) of the live node nearest to x; index -1 when none is live.
    stack/plane: scratch arrays (a subtree to visit, the squared distance to its splitting plane)."""
    best, arg = np.inf, -1
    top = 0
    stack[0], plane[0] = 0, 0.0
    while top >= 0:
        j, p = stack[top], plane[top]
        top -= 1
        if p >= best:  # the whole subtree lies beyond the best distance found since it was pushed
            continue
        d2 = 0.0
        for k in range(q.shape[1]):
            t = q[j, k] - x[k]
            d2 += t * t
        if alive[j] and d2 < best:
            best, arg = d2, j
        a = axis[j]
        diff = x[a] - q[j, a]
        near, far = (left[j], right[j]) if diff < 0 else (right[j], left[j])
        if far >= 0 and diff * diff < best:
            top += 1
            stack[top], plane[top] = far, max(p, diff * diff)
        if near >= 0:
            top += 1
            stack[top], plane[top] = near, p
    return arg, best


@njit(cache=True)
def lazy_grow(q, parent, alive, left, right, axis, n, samples, goal, step, stack, plane, child, sibling):
    """LazyRRT's unchecked growth over samples[m] in order: each is steered `step` from its
    nearest live node and added. Returns (n, used): the new node count and how many samples
    were used, and whether the last one reached the goal (distance <= 1e-9; it stops there).
    child/sibling: each node's first child and next sibling (for `kill_subtree`). The
    caller's arrays hold at least n + m nodes."""
    dim = q.shape[1]
    for s in range(samples.shape[0]):
        x = samples[s]
        near, d2 = kd_nearest(q, left, right, axis, alive, x, stack, plane)
        d = np.sqrt(d2)
        g2 = 0.0
        for k in range(dim):
            if d <= step:
                v = x[k]
            else:
                v = q[near, k] + (x[k] - q[near, k]) * (step / d)
            q[n, k] = v
            t = v - goal[k]
            g2 += t * t
        parent[n] = near
        alive[n] = True
        child[n] = -1
        sibling[n] = child[near]
        child[near] = n
        kd_insert(q, left, right, axis, n)
        n += 1
        if g2 <= 1e-18:
            return n, s + 1, True
    return n, samples.shape[0], False


@njit(cache=True)
def kill_subtree(child, sibling, alive, j, stack):
    """Mark node j and its live descendants removed (a removed node's are removed already);
    returns how many. child/sibling as lazy_grow's."""
    top, k = 0, 0
    stack[0] = j
    while top >= 0:
        x = stack[top]
        top -= 1
        if not alive[x]:
            continue
        alive[x] = False
        k += 1
        c = child[x]
        while c >= 0:
            if alive[c]:
                top += 1
                stack[top] = c
            c = sibling[c]
    return k


def warm_up() -> None:
    """Compile (or load from the cache) the kernels on a toy tree, outside any planning time."""
    q = np.zeros((4, 2))
    left, right, axis = np.full(4, -1, np.int64), np.full(4, -1, np.int64), np.zeros(4, np.int64)
    child, sibling, alive = np.full(4, -1, np.int64), np.full(4, -1, np.int64), np.ones(4, dtype=np.bool_)
    lazy_grow(q, np.full(4, -1, np.int64), alive, left, right, axis, 1,
              np.ones((1, 2)), np.ones(2), 0.5, np.zeros(8, np.int64), np.zeros(8), child, sibling)
    kill_subtree(child, sibling, alive, 1, np.zeros(8, np.int64))
