"""Compiled (numba) tree growth for our planners in R^n: an insert-only KD-tree and LazyRRT's unchecked loop.

LazyRRT checks nothing until a node reaches the goal, so its loop is pure
nearest-neighbour + steering: in Python that is ~50-90 us a sample, in
numba a few us. The KD-tree is insert-only and unbalanced (nodes arrive in
random-sample order, so it stays shallow), one split axis per depth
(depth mod dim). Its nodes are the tree's indices, each a record
`kd[i] = (coordinates..., axis, left, right, kd parent)` in one float64
row, so a visited node costs one cache line (the search is memory-bound).
Removed nodes (`alive` False) are never returned; `kill_subtree` unlinks
those that are KD leaves (so a search through a removed region meets at
most a path of removed waypoints, each with live nodes below it), the
others stay until they outnumber the live ones and the tree is relinked
from the live nodes in a shuffled order (`kd_rebuild`). Euclidean distance on all
coordinates: R^n only. Compiled once per process (cache=True keeps the
machine code in __pycache__).
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def kd_insert(kd, q, i):
    """Insert node i (state q[i]) under root 0 (i > 0)."""
    d = q.shape[1]
    for k in range(d):
        kd[i, k] = q[i, k]
    kd[i, d + 1] = -1.0
    kd[i, d + 2] = -1.0
    j, depth = 0, 0
    while True:
        a = int(kd[j, d])
        side = d + 1 if q[i, a] < kd[j, a] else d + 2
        nxt = int(kd[j, side])
        depth += 1
        if nxt < 0:
            kd[j, side] = i
            kd[i, d + 3] = j
            break
        j = nxt
    kd[i, d] = depth % d


@njit(cache=True)
def kd_root(kd, q):
    """Make node 0 (q[0]) the KD-tree's only node."""
    d = q.shape[1]
    for k in range(d):
        kd[0, k] = q[0, k]
    kd[0, d], kd[0, d + 1], kd[0, d + 2], kd[0, d + 3] = 0.0, -1.0, -1.0, -1.0


@njit(cache=True)
def kd_rebuild(kd, q, order):
    """Relink the KD-tree as root 0 plus the nodes `order`, inserted in that order (dropping
    removed nodes from it: a search through a removed region finds no bound to prune with)."""
    kd_root(kd, q)
    for i in order:
        kd_insert(kd, q, i)


@njit(cache=True)
def kd_rebuild_from(kd, q, lo, hi):
    """Link nodes lo..hi-1 (in index order) into the KD-tree."""
    for i in range(lo, hi):
        kd_insert(kd, q, i)


@njit(cache=True)
def kd_nearest(kd, alive, x, stack, plane):
    """(index, squared distance) of the live node nearest to x; index -1 when none is live.
    stack/plane: scratch arrays (a subtree to visit, the squared distance to its splitting plane)."""
    d = x.shape[0]
    best, arg = np.inf, -1
    top = 0
    stack[0], plane[0] = 0, 0.0
    while top >= 0:
        j, p = stack[top], plane[top]
        top -= 1
        if p >= best:  # the whole subtree lies beyond the best distance found since it was pushed
            continue
        d2 = 0.0
        for k in range(d):
            t = kd[j, k] - x[k]
            d2 += t * t
        if d2 < best and alive[j]:
            best, arg = d2, j
        a = int(kd[j, d])
        diff = x[a] - kd[j, a]
        lo, hi = int(kd[j, d + 1]), int(kd[j, d + 2])
        near, far = (lo, hi) if diff < 0 else (hi, lo)
        if far >= 0 and diff * diff < best:
            top += 1
            stack[top], plane[top] = far, max(p, diff * diff)
        if near >= 0:
            top += 1
            stack[top], plane[top] = near, p
    return arg, best


@njit(cache=True)
def lazy_grow(q, parent, alive, kd, n, samples, goal, step, stack, plane, child, sibling):
    """LazyRRT's unchecked growth over samples[m] in order: each is steered `step` from its
    nearest live node and added. Returns (n, used, hit): the new node count, how many samples
    were used, and whether the last one reached the goal (distance <= 1e-9; it stops there).
    child/sibling: each node's first child and next sibling (for `kill_subtree`). The
    caller's arrays hold at least n + m nodes."""
    dim = q.shape[1]
    for s in range(samples.shape[0]):
        x = samples[s]
        near, d2 = kd_nearest(kd, alive, x, stack, plane)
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
        kd_insert(kd, q, n)
        n += 1
        if g2 <= 1e-18:
            return n, s + 1, True
    return n, samples.shape[0], False


@njit(cache=True)
def kd_unlink(kd, alive, x):
    """Unlink removed node x from the KD-tree if it is a leaf there, then its KD parent likewise."""
    d = kd.shape[1] - 4
    while x > 0 and not alive[x] and kd[x, d + 1] < 0 and kd[x, d + 2] < 0:
        p = int(kd[x, d + 3])
        if int(kd[p, d + 1]) == x:
            kd[p, d + 1] = -1.0
        else:
            kd[p, d + 2] = -1.0
        x = p


@njit(cache=True)
def kill_subtree(child, sibling, alive, kd, j, stack):
    """Mark node j and its live descendants removed (a removed node's are removed already),
    unlinking them from the KD-tree where they are leaves; returns how many. child/sibling
    as lazy_grow's."""
    top, k = 0, 0
    stack[0] = j
    while top >= 0:
        x = stack[top]
        top -= 1
        if not alive[x]:
            continue
        alive[x] = False
        k += 1
        kd_unlink(kd, alive, x)
        c = child[x]
        while c >= 0:
            if alive[c]:
                top += 1
                stack[top] = c
            c = sibling[c]
    return k


def warm_up() -> None:
    """Compile (or load from the cache) the kernels on a toy tree, outside any planning time."""
    q, kd = np.zeros((4, 2)), np.zeros((4, 6))
    kd_root(kd, q)
    child, sibling, alive = np.full(4, -1, np.int64), np.full(4, -1, np.int64), np.ones(4, dtype=np.bool_)
    lazy_grow(q, np.full(4, -1, np.int64), alive, kd, 1, np.ones((1, 2)), np.ones(2), 0.5,
              np.zeros(8, np.int64), np.zeros(8), child, sibling)
    kd_rebuild(kd, q, np.arange(1, 2))  # relinks the toy tree's node 1 (lazy_grow's)
    kd_nearest(kd, alive, np.ones(2), np.zeros(8, np.int64), np.zeros(8))
    kd_root(kd, q)
    kd_rebuild_from(kd, q, 1, 2)
    kill_subtree(child, sibling, alive, kd, 1, np.zeros(8, np.int64))
