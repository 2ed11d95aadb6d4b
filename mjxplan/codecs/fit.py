"""Recover obstacle poses from an obstacle cloud, knowing the scene family.

A network sees an environment only as its cloud (`clouds.obstacle_cloud`);
to show a planned path in Kautham we need the obstacles back. The family
tells what to look for:

1. Fixed obstacles (the cleaning robot's walls) are the same in every scene
   of the family; they are found by sampling the family a few times and kept
   as they are (if the cloud has points on them). Their points are removed
   from the cloud.
2. The remaining points are clustered (a radius graph from scipy's KD-tree,
   radius twice the 99th percentile of the distance to the 4th neighbour;
   connected components); clusters under 5% of the largest one are strays
   and join their nearest cluster.
3. Each cluster is matched to one of the family's variable obstacle shapes
   ("prototypes", e.g. a seat or a block) by the size of its minimum-area
   rectangle (2D) or bounding box (3D). In 2D, a cluster that matches no
   shape (touching obstacles) is split by k-means into as many obstacles as
   its number of points holds (the clear matches tell how many points one
   obstacle gets; without any, its hull's area tells).
4. 2D: the prototype's footprint (through its minimum-area rectangle) is
   placed where the cluster's points leave it the most room on every side:
   the yaw is searched near the alignments of the cluster's own minimum-area
   rectangle, the centre is the middle of the points' ranges (see
   `fit_prototype_2d`). The height comes from the prototype. Obstacles are
   assumed upright (their orientation a yaw).
   3D: clusters are fitted by axis-aligned boxes (their points' bounds); a
   prototype of the same size lends its geoms, else the box is the geom.
   Overlapping 3D obstacles merge into one box (no 3D splitting), and 2D
   shapes of random sizes are matched to the nearest known size (10%).

The fitted scene keeps the template's robot, space and bounds; fitted
obstacles take the names of the template's slots of the same shape, unused
slots stay as inactive padding, so the scene compiles to the family's
structure.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, replace

import numpy as np

from ..scene import IDENTITY, Geom, Obstacle, Scene, box, yaw_quat
from .clouds import convex_polygon, footprint, polygon_area, workspace_dim, world_mesh

log = logging.getLogger("mjxplan")


# -- the family's shapes -------------------------------------------------------
def _shape_key(ob: Obstacle) -> tuple:
    return tuple((g.kind, tuple(np.round(g.size, 6)), tuple(np.round(g.pos, 6)), tuple(np.round(g.quat, 6)),
                  None if g.vertices is None else g.vertices.round(6).tobytes()) for g in ob.geoms)


def _same_pose(a: Obstacle, b: Obstacle) -> bool:
    return (a.active and b.active and np.allclose(a.pos, b.pos, atol=1e-9) and np.allclose(a.quat, b.quat, atol=1e-9)
            and _shape_key(a) == _shape_key(b))


def family_samples(template: Scene, family=None, samples: int = 8) -> list[Scene]:
    """The template plus a few more scenes of its family (when the family is known)."""
    if family is None:
        meta = template.meta or {}
        if "family" not in meta:
            return [template]
        from ..scenes import make_family

        try:
            family = make_family(meta["family"], **meta.get("params", {}))
        except (ValueError, TypeError) as e:
            log.warning("cannot rebuild family %r of scene %r (%s); fitting without it", meta.get("family"),
                        template.name, e)
            return [template]
    base = int((template.meta or {}).get("seed", 0))
    return [template] + [family.sample(base + 1 + k) for k in range(samples)]


def fixed_names(scenes: list[Scene]) -> set[str]:
    """Names of obstacles placed identically (and active) in every scene."""
    if len(scenes) < 2:
        return set()
    first = {o.name: o for o in scenes[0].obstacles}
    out = set()
    for name, ob in first.items():
        if all(any(o.name == name and _same_pose(ob, o) for o in s.obstacles) for s in scenes[1:]):
            out.add(name)
    return out


@dataclass
class Prototype:
    """A variable obstacle shape of the family, in its own frame at yaw 0."""

    key: tuple
    geoms: tuple[Geom, ...]
    z: float  # height of the obstacle frame (2D fits cannot see it)
    slots: list[str]  # the template's obstacle names of this shape, in order
    poly: np.ndarray | None = None  # 2D footprint [K, 2] at the origin, yaw 0
    rect: tuple | None = None  # min-area rectangle of poly: (centre, angle, (w, h))
    half: np.ndarray | None = None  # 3D: half extents of the bounding box at identity
    centre: np.ndarray | None = None  # 3D: bounding box centre in the obstacle frame


def prototypes(template: Scene, fixed: set[str], extra: list[Scene] = ()) -> list[Prototype]:
    protos: dict[tuple, Prototype] = {}
    for s in [template, *extra]:
        for ob in s.obstacles:
            if ob.name in fixed or any(g.kind == "plane" for g in ob.geoms):
                continue
            key = _shape_key(ob)
            if key not in protos:
                protos[key] = Prototype(key, ob.geoms, float(ob.pos[2]), [])
            if s is template:
                protos[key].slots.append(ob.name)
    for p in protos.values():
        origin = Obstacle("proto", p.geoms, (0.0, 0.0, p.z), IDENTITY)
        polys = [footprint(origin, g) for g in p.geoms]
        p.poly = convex_polygon(np.concatenate(polys))
        p.rect = min_area_rect(p.poly)
        v = np.concatenate([world_mesh(origin, g).vertices for g in p.geoms])
        lo, hi = v.min(0), v.max(0)
        p.half, p.centre = (hi - lo) / 2, (hi + lo) / 2
    return list(protos.values())


# -- 2D geometry ---------------------------------------------------------------
def _rot(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s], [s, c]])


def min_area_rect(points: np.ndarray) -> tuple[np.ndarray, float, tuple[float, float]]:
    """Minimum-area enclosing rectangle: (centre [2], angle of its first side, (w, h))."""
    hull = convex_polygon(points)
    if len(hull) < 3:
        d = hull[-1] - hull[0]
        return (hull[0] + hull[-1]) / 2, float(np.arctan2(d[1], d[0])), (float(np.linalg.norm(d)), 0.0)
    best = None
    for e in np.roll(hull, -1, axis=0) - hull:
        a = float(np.arctan2(e[1], e[0]))
        q = hull @ _rot(a)  # coordinates along (cos a, sin a) and its normal
        lo, hi = q.min(0), q.max(0)
        area = float(np.prod(hi - lo))
        if best is None or area < best[0] - 1e-12:
            best = (area, a, lo, hi)
    _, a, lo, hi = best
    return _rot(a) @ ((lo + hi) / 2), a, (float(hi[0] - lo[0]), float(hi[1] - lo[1]))


def _halfplanes(poly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Outward normals [K, 2] and offsets [K] of a counter-clockwise convex polygon."""
    e = np.roll(poly, -1, axis=0) - poly
    n = np.stack([e[:, 1], -e[:, 0]], axis=1)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return n, np.sum(n * poly, axis=1)


def polygon_sdf(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Largest signed distance to the edge lines: <= 0 inside a convex polygon."""
    n, d = _halfplanes(poly)
    return (points @ n.T - d).max(axis=1)



def fit_prototype_2d(points: np.ndarray, proto: Prototype) -> tuple[float, float, float, float]:
    """(x, y, yaw, misfit) of the prototype's footprint over a cluster.

    The prototype's footprint is treated through its minimum-area rectangle
    (w x h, exact for boxes). For a yaw, the points' ranges along the
    rectangle's two sides give its centre (their midpoints) and its slack
    (how much room the points leave inside a w x h rectangle, the smaller of
    the two sides). Near each yaw that aligns the cluster's own minimum-area
    rectangle, a fine grid finds the interval of yaws at which every point
    fits inside (slack >= 0) and takes its middle; when none fits (noisy
    points), the yaw of largest slack. misfit = -slack.
    """
    from scipy.optimize import minimize_scalar

    hull = convex_polygon(points)
    _, a, (w, h) = min_area_rect(points)
    cp, ap, (wp, hp) = proto.rect
    even, odd = abs(w - wp) + abs(h - hp), abs(w - hp) + abs(h - wp)
    tol = 0.05 * max(wp, hp)
    ks = [0, 2] if even < odd - tol else [1, 3] if odd < even - tol else [0, 1, 2, 3]

    def slack(yaw):  # yaw of the obstacle; its rectangle's first side lies at yaw + ap
        ang = np.atleast_1d(yaw) + ap
        U = np.stack([np.cos(ang), np.sin(ang)], 1)
        V = np.stack([-np.sin(ang), np.cos(ang)], 1)
        pu, pv = hull @ U.T, hull @ V.T
        return np.minimum(wp - (pu.max(0) - pu.min(0)), hp - (pv.max(0) - pv.min(0)))

    best = None
    for k in ks:
        y0 = a - ap + k * np.pi / 2
        grid = y0 + np.linspace(-0.25, 0.25, 1001)
        sl = slack(grid)
        i = int(np.argmax(sl))
        if sl[i] >= 0:  # the middle of the yaws at which every point fits inside
            lo = i
            while lo > 0 and sl[lo - 1] >= 0:
                lo -= 1
            hi = i
            while hi < len(grid) - 1 and sl[hi + 1] >= 0:
                hi += 1
            yaw = float(grid[lo] + grid[hi]) / 2
        else:  # no yaw fits them all (noise): the loosest
            res = minimize_scalar(lambda v: -float(slack(v)[0]), bounds=(grid[i] - 5e-4, grid[i] + 5e-4),
                                  method="bounded", options={"xatol": 1e-7})
            yaw = float(res.x) if -res.fun >= sl[i] else float(grid[i])
        sv = float(slack(yaw)[0])
        if best is None or sv > best[1] + 1e-9:
            best = (yaw, sv)
    yaw, s = best
    ang = yaw + ap
    U, V = np.array([np.cos(ang), np.sin(ang)]), np.array([-np.sin(ang), np.cos(ang)])
    pu, pv = hull @ U, hull @ V
    centre = U * (pu.max() + pu.min()) / 2 + V * (pv.max() + pv.min()) / 2
    x, y = centre - _rot(yaw) @ cp
    return float(x), float(y), float(np.mod(yaw + np.pi, 2 * np.pi) - np.pi), -s


# -- clustering ----------------------------------------------------------------
def cluster(points: np.ndarray, radius: float | None = None, min_size: int | None = None) -> list[np.ndarray]:
    """Index arrays of the connected clusters of a radius graph over the points."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    n = len(points)
    if n == 0:
        return []
    tree = cKDTree(points)
    if radius is None:  # a little over the spacing of the sparsest neighbourhoods
        d, _ = tree.query(points, k=min(5, n))
        radius = 2.0 * float(np.quantile(d[:, -1], 0.99)) if n > 1 else 1.0
    pairs = tree.query_pairs(radius, output_type="ndarray")
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n)) if len(pairs) else \
        coo_matrix((n, n))
    _, labels = connected_components(g, directed=False)
    groups = [np.flatnonzero(labels == k) for k in np.unique(labels)]
    sizes = np.array([len(x) for x in groups])
    min_size = max(3, int(0.05 * sizes.max())) if min_size is None else min_size
    big = [x for x in groups if len(x) >= min_size]
    if not big:
        return [np.arange(n)]
    small = [x for x in groups if len(x) < min_size]
    if small:  # stray points join the nearest big cluster
        owner = np.concatenate([np.full(len(x), k) for k, x in enumerate(big)])
        btree = cKDTree(points[np.concatenate(big)])
        extra = [[] for _ in big]
        for x in small:
            _, j = btree.query(points[x[0]])
            extra[owner[j]].append(x)
        big = [np.concatenate([b, *e]) if e else b for b, e in zip(big, extra)]
    return big


def _split(points: np.ndarray, idx: np.ndarray, k: int, seed: int = 0) -> list[np.ndarray]:
    from scipy.cluster.vq import kmeans2

    _, labels = kmeans2(points[idx], k, minit="++", seed=seed)
    return [idx[labels == j] for j in range(k) if np.any(labels == j)]


# -- fitting -------------------------------------------------------------------
@dataclass
class Fitted:
    """One obstacle recovered from a cloud."""

    pos: tuple[float, float, float]
    quat: tuple[float, float, float, float]
    geoms: tuple[Geom, ...]
    key: tuple | None  # the matched prototype's key, None for a measured box
    points: int
    misfit: float


def _near(points: np.ndarray, ob: Obstacle, dim: int, tol: float) -> np.ndarray:
    """bool [N]: points inside (or within tol of) one of the obstacle's geoms."""
    from scipy.spatial import ConvexHull

    hit = np.zeros(len(points), dtype=bool)
    for g in ob.geoms:
        if dim == 2:
            poly = footprint(ob, g)
            if poly is not None and len(poly) >= 3:
                hit |= polygon_sdf(points, poly) <= tol
        else:
            m = world_mesh(ob, g)
            if m is not None:
                eq = ConvexHull(m.vertices).equations
                hit |= (points @ eq[:, :3].T + eq[:, 3]).max(axis=1) <= tol
    return hit


def _remove_fixed(points: np.ndarray, scene: Scene, fixed: set[str], dim: int, tol: float) -> tuple[np.ndarray, set]:
    """(points not on a fixed obstacle, the fixed obstacles that the cloud shows)."""
    keep = np.ones(len(points), dtype=bool)
    shown = set()
    for ob in scene.obstacles:
        if ob.name in fixed:
            hit = _near(points, ob, dim, tol)
            if hit.any():
                keep &= ~hit
                shown.add(ob.name)
            else:
                log.warning("obstacle %r is the same in every sampled scene of the family but has no points in the "
                            "cloud: fitting it as a variable obstacle", ob.name)
    return keep, shown


def fit_obstacles(cloud: np.ndarray, template: Scene, family=None, *, radius: float | None = None,
                  tol: float | None = None) -> tuple[set[str], list[Fitted]]:
    """(names of the family's fixed obstacles, the variable obstacles fitted to the cloud)."""
    dim = workspace_dim(template)
    cloud = np.asarray(cloud, dtype=float)
    if cloud.ndim != 2 or cloud.shape[1] != dim:
        raise ValueError(f"cloud has shape {cloud.shape}, the scene's workspace needs [N, {dim}]")
    scenes = family_samples(template, family)
    extent = float(np.max(np.subtract(template.bounds_high, template.bounds_low)))
    tol = 1e-3 * extent if tol is None else tol
    keep, fixed = _remove_fixed(cloud, template, fixed_names(scenes), dim, tol)
    protos = prototypes(template, fixed, scenes[1:])
    pts = cloud[keep]
    groups = cluster(pts, radius)
    if dim == 3:
        return fixed, [_fit_box_3d(pts[idx], protos) for idx in groups]
    # 2D: clusters that look like one known obstacle first; they tell how many
    # points one obstacle gets, which says how many a bigger cluster holds
    fits: list[Fitted] = []
    unclear = []
    counts: dict[tuple, list[int]] = {}
    for idx in groups:
        proto, cost = _best_prototype(pts[idx], protos)
        if proto is not None and cost < CLEAR_FIT:
            fits.append(_fit_2d(pts[idx], proto))
            counts.setdefault(proto.key, []).append(len(idx))
        else:
            unclear.append((idx, proto, cost))
    for idx, proto, cost in unclear:
        if proto is not None:
            if counts:  # the prototype seen most often, and its usual number of points
                key = max(counts, key=lambda k: len(counts[k]))
                proto = next(p for p in protos if p.key == key)
                k = int(round(len(idx) / float(np.median(counts[key]))))
            else:
                parea = polygon_area(proto.poly)
                k = int(round(polygon_area(convex_polygon(pts[idx])) / parea)) if parea > 0 else 1
            if k >= 2:
                log.info("a cluster of %d points holds about %d obstacles: splitting it", len(idx), k)
                for sub in _split(pts, idx, k):
                    sp, sc = _best_prototype(pts[sub], protos)
                    fits.append(_fit_2d(pts[sub], sp) if sp is not None and sc < LOOSE_FIT else
                                _measured_box_2d(pts[sub], protos, template))
                continue
            if cost < LOOSE_FIT:
                fits.append(_fit_2d(pts[idx], proto))
                continue
        fits.append(_measured_box_2d(pts[idx], protos, template))
    return fixed, fits


CLEAR_FIT, LOOSE_FIT = 0.1, 0.25  # relative side-length mismatch of a cluster and a prototype


def _best_prototype(P: np.ndarray, protos: list[Prototype]) -> tuple[Prototype | None, float]:
    if not protos or len(P) < 3:
        return None, np.inf
    _, _, wh = min_area_rect(P)
    costs = [_size_cost(wh, p.rect[2]) for p in protos]
    i = int(np.argmin(costs))
    return protos[i], costs[i]


def _fit_2d(P: np.ndarray, proto: Prototype) -> Fitted:
    x, y, yaw, f = fit_prototype_2d(P, proto)
    return Fitted((x, y, proto.z), yaw_quat(yaw), proto.geoms, proto.key, len(P), f)


def _measured_box_2d(P: np.ndarray, protos: list[Prototype], template: Scene) -> Fitted:
    """No known shape fits: a box of the cluster's minimum-area rectangle."""
    c, a, (w, h) = min_area_rect(P)
    z = float(np.median([p.z for p in protos])) if protos else 0.0
    hz = 0.5 * float(template.bounds_high[2] - template.bounds_low[2])
    return Fitted((float(c[0]), float(c[1]), z), yaw_quat(a), (box((w / 2, h / 2, hz)),), None, len(P), 0.0)


def _fit_box_3d(P: np.ndarray, protos: list[Prototype]) -> Fitted:
    """An axis-aligned box over the points; a prototype of the same size lends its geoms."""
    lo, hi = P.min(0), P.max(0)
    half, centre = (hi - lo) / 2, (hi + lo) / 2
    for p in protos:  # surface points reach every face: the bounds are exact but for rounding
        if np.allclose(p.half, half, rtol=2e-3, atol=1e-9):
            return Fitted(tuple(float(v) for v in centre - p.centre), IDENTITY, p.geoms, p.key, len(P), 0.0)
    return Fitted(tuple(float(v) for v in centre), IDENTITY, (box(tuple(half)),), None, len(P), 0.0)


def _size_cost(wh, pwh) -> float:
    """Relative mismatch of two rectangles' side lengths (order-free)."""
    a, b = np.sort(wh), np.sort(pwh)
    return float(np.max(np.abs(a - b) / np.maximum(b, 1e-9)))


def fit_scene(cloud: np.ndarray, template: Scene, family=None, **kw) -> Scene:
    """A scene of the template's family whose obstacles are fitted to the cloud."""
    fixed, fits = fit_obstacles(cloud, template, family, **kw)
    slots: dict[tuple, list[str]] = {}
    for ob in template.obstacles:
        if ob.name not in fixed:
            slots.setdefault(_shape_key(ob), []).append(ob.name)
    used: set[str] = set()
    placed: dict[str, Obstacle] = {}
    fits = sorted(fits, key=lambda f: (f.pos[0], f.pos[1], f.pos[2]))
    leftovers = []
    for f in fits:
        free = [n for n in slots.get(f.key, []) if n not in used] if f.key is not None else []
        if free:
            used.add(free[0])
            placed[free[0]] = Obstacle(free[0], f.geoms, f.pos, f.quat)
        else:
            leftovers.append(f)
    free_any = [o.name for o in template.obstacles if o.name not in fixed and o.name not in used]
    for j, f in enumerate(leftovers):
        name = free_any.pop(0) if free_any else f"fit{j}"
        used.add(name)
        placed[name] = Obstacle(name, f.geoms, f.pos, f.quat)
    obstacles = []
    for ob in template.obstacles:
        if ob.name in fixed:
            obstacles.append(ob)
        elif ob.name in placed:
            src = placed.pop(ob.name)
            obstacles.append(replace(ob, geoms=src.geoms, pos=src.pos, quat=src.quat, active=True))
        else:
            obstacles.append(replace(ob, active=False))
    obstacles += list(placed.values())  # more obstacles than the template has slots
    meta = {**(template.meta or {}), "fitted_from_cloud": {"fixed": sorted(fixed), "fitted": len(fits)}}
    return replace(template, name=f"{template.name}_fitted", obstacles=tuple(obstacles), meta=meta)
