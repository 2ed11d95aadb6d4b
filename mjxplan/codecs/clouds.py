"""Obstacle point clouds: what MPNet's encoder network sees of an environment.

The cloud of a scene has a fixed number N of points (the encoder network's
input size), in world coordinates, drawn from the active obstacles' geoms:

* 3D workspaces: points uniformly on the geoms' surfaces (trimesh's
  area-weighted surface sampling). A mesh geom is sampled on its convex hull,
  the shape the collision checker uses.
* 2D workspaces (an SE2 space, or an Rn space of dimension 2): points
  uniformly *inside* each geom's footprint, the convex hull of its projection
  on the xy plane. This is MPNet's simple-2D cloud (points uniform in each
  5 x 5 block, 1400 for seven blocks). `mode2d="outline"` samples the
  footprints' boundaries instead.

Points are shared among geoms in proportion to their area (footprint area in
2D, surface area in 3D) by largest remainders, so the point density is the
same on every obstacle and the count is exactly N; `allocation="equal"` gives
every obstacle the same share instead (MPNet's "200 per block"), split by
area among its geoms. Infinite planes are skipped. A scene without obstacles
gets N points at the origin (a fixed-size input still), with a warning.
The same seed gives the same cloud.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ..rotations import quat_to_mat as quat_matrix
from ..scene import Geom, Obstacle, Scene

log = logging.getLogger("mjxplan")
MODES_2D = ("fill", "outline")
ALLOCATIONS = ("area", "equal")


def workspace_dim(scene_or_space) -> int:
    """2 for SE2 and 2-dimensional Rn spaces, else 3."""
    space = getattr(scene_or_space, "space", scene_or_space)
    return 2 if space.kind == "SE2" or (space.kind == "Rn" and space.dim == 2) else 3


def geom_mesh(g: Geom):
    """The geom as a closed trimesh in its own frame (None for planes)."""
    import trimesh

    s = g.size
    if g.kind == "box":
        return trimesh.creation.box(extents=2 * np.asarray(s[:3]))
    if g.kind == "sphere":
        return trimesh.creation.icosphere(subdivisions=3, radius=s[0])
    if g.kind == "capsule":
        return trimesh.creation.capsule(height=2 * s[1], radius=s[0], count=[24, 24])
    if g.kind == "cylinder":
        return trimesh.creation.cylinder(radius=s[0], height=2 * s[1], sections=48)
    if g.kind == "ellipsoid":
        m = trimesh.creation.icosphere(subdivisions=3)
        m.apply_scale(np.asarray(s[:3]))
        return m
    if g.kind == "mesh":
        return trimesh.convex.convex_hull(g.vertices)
    return None  # plane


def geom_world(ob: Obstacle, g: Geom) -> tuple[np.ndarray, np.ndarray]:
    """World rotation [3, 3] and translation [3] of a geom of an obstacle."""
    R_o, R_g = quat_matrix(ob.quat), quat_matrix(g.quat)
    return R_o @ R_g, R_o @ np.asarray(g.pos) + np.asarray(ob.pos)


def world_mesh(ob: Obstacle, g: Geom):
    m = geom_mesh(g)
    if m is None:
        return None
    R, t = geom_world(ob, g)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    m.apply_transform(T)
    return m


def convex_polygon(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull [K, 2] of 2D points."""
    from scipy.spatial import ConvexHull, QhullError

    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    try:
        return pts[ConvexHull(pts).vertices]  # scipy gives 2D hull vertices counter-clockwise
    except QhullError:  # degenerate (a segment or a point)
        return pts[[np.argmin(pts[:, 0] + pts[:, 1]), np.argmax(pts[:, 0] + pts[:, 1])]]


def footprint(ob: Obstacle, g: Geom) -> np.ndarray | None:
    """Counter-clockwise footprint polygon [K, 2] of a geom (None for planes)."""
    m = world_mesh(ob, g)
    return None if m is None else convex_polygon(m.vertices[:, :2])


def polygon_area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def polygon_perimeter(poly: np.ndarray) -> float:
    return float(np.linalg.norm(np.roll(poly, -1, axis=0) - poly, axis=1).sum())


def sample_polygon(poly: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """n points uniform inside a convex polygon (fan triangulation)."""
    if n == 0:
        return np.zeros((0, 2))
    if len(poly) < 3:
        return poly[0] + rng.uniform(size=(n, 1)) * (poly[-1] - poly[0])
    a, b, c = poly[0], poly[1:-1], poly[2:]
    areas = 0.5 * np.abs((b[:, 0] - a[0]) * (c[:, 1] - a[1]) - (b[:, 1] - a[1]) * (c[:, 0] - a[0]))
    tri = rng.choice(len(areas), size=n, p=areas / areas.sum())
    u, v = rng.uniform(size=(2, n, 1))
    flip = (u + v) > 1
    u, v = np.where(flip, 1 - u, u), np.where(flip, 1 - v, v)
    return a + u * (b[tri] - a) + v * (c[tri] - a)


def sample_outline(poly: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """n points uniform on a polygon's boundary."""
    if n == 0:
        return np.zeros((0, 2))
    nxt = np.roll(poly, -1, axis=0)
    lengths = np.linalg.norm(nxt - poly, axis=1)
    edge = rng.choice(len(poly), size=n, p=lengths / lengths.sum())
    t = rng.uniform(size=(n, 1))
    return poly[edge] + t * (nxt[edge] - poly[edge])


def allocate(weights: np.ndarray, n: int) -> np.ndarray:
    """Split n into integer counts proportional to weights (largest remainders)."""
    w = np.asarray(weights, dtype=float)
    if len(w) == 0 or w.sum() <= 0:
        return np.zeros(len(w), dtype=np.int64)
    exact = w / w.sum() * n
    counts = np.floor(exact).astype(np.int64)
    order = np.argsort(-(exact - counts), kind="stable")
    counts[order[: n - counts.sum()]] += 1
    return counts


@dataclass
class _Piece:
    obstacle: int
    shape: object  # 2D polygon [K, 2] or world trimesh
    area: float


def _pieces(scene: Scene, dim: int, mode2d: str) -> list[_Piece]:
    pieces = []
    for i, ob in enumerate(scene.active_obstacles):
        for g in ob.geoms:
            if dim == 2:
                poly = footprint(ob, g)
                if poly is None:
                    continue
                area = polygon_area(poly) if mode2d == "fill" else polygon_perimeter(poly)
                pieces.append(_Piece(i, poly, area))
            else:
                m = world_mesh(ob, g)
                if m is not None:
                    pieces.append(_Piece(i, m, float(m.area)))
    return pieces


def obstacle_cloud(scene: Scene, n_points: int, seed=0, *, mode2d: str = "fill", allocation: str = "area",
                   dim: int | None = None) -> np.ndarray:
    """The obstacle point cloud of a scene: float64 [n_points, workspace dim].

    `seed` is anything `np.random.default_rng` takes (an int, or a list such
    as [dataset seed, environment index]).
    """
    import trimesh

    if mode2d not in MODES_2D:
        raise ValueError(f"unknown 2D cloud mode {mode2d!r}; valid: {', '.join(MODES_2D)}")
    if allocation not in ALLOCATIONS:
        raise ValueError(f"unknown point allocation {allocation!r}; valid: {', '.join(ALLOCATIONS)}")
    if n_points < 1:
        raise ValueError(f"cloud_points must be positive, got {n_points}")
    dim = workspace_dim(scene) if dim is None else dim
    rng = np.random.default_rng(seed)
    pieces = _pieces(scene, dim, mode2d)
    if not pieces or sum(p.area for p in pieces) <= 0:
        log.warning("scene %r has no obstacle to sample: its cloud is %d points at the origin", scene.name, n_points)
        return np.zeros((n_points, dim))
    area = np.array([p.area for p in pieces])
    if allocation == "area":
        counts = allocate(area, n_points)
    else:
        owners = np.array([p.obstacle for p in pieces])
        uniq = np.unique(owners)
        per_obstacle = allocate(np.ones(len(uniq)), n_points)
        counts = np.zeros(len(pieces), dtype=np.int64)
        for k, o in enumerate(uniq):
            idx = np.flatnonzero(owners == o)
            counts[idx] = allocate(area[idx], int(per_obstacle[k]))
    out = []
    for p, c in zip(pieces, counts):
        if c == 0:
            continue
        if dim == 2:
            out.append(sample_polygon(p.shape, int(c), rng) if mode2d == "fill" else sample_outline(p.shape, int(c), rng))
        else:
            pts, _ = trimesh.sample.sample_surface(p.shape, int(c), seed=rng)
            out.append(np.asarray(pts))
    return np.concatenate(out, axis=0).astype(np.float64)


def plot_cloud(cloud: np.ndarray, out, scenes=(), path=None, title: str = "") -> None:
    """A picture of a cloud (PNG): points, the footprints of each scene's active obstacles
    (e.g. the true and the fitted ones, in different colours) and optionally a path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cloud = np.asarray(cloud)
    fig = plt.figure(figsize=(6, 6))
    if cloud.shape[1] == 2:
        ax = fig.add_subplot()
        ax.scatter(cloud[:, 0], cloud[:, 1], s=2, c="0.4", label=f"cloud ({len(cloud)} points)")
        for k, (label, sc) in enumerate(scenes.items() if isinstance(scenes, dict) else
                                        ((getattr(s, "name", str(i)), s) for i, s in enumerate(scenes))):
            for j, ob in enumerate(sc.active_obstacles):
                for g in ob.geoms:
                    poly = footprint(ob, g)
                    if poly is not None:
                        ax.fill(poly[:, 0], poly[:, 1], fill=False, ec=f"C{k}", lw=1.2,
                                label=label if j == 0 and g is ob.geoms[0] else None)
        if path is not None:
            p = np.asarray(path)
            ax.plot(p[:, 0], p[:, 1], "-o", ms=3, c="C3", label="path")
        ax.set_aspect("equal")
    else:
        ax = fig.add_subplot(projection="3d")
        ax.scatter(cloud[:, 0], cloud[:, 1], cloud[:, 2], s=1, c="0.4")
        if path is not None:
            p = np.asarray(path)
            ax.plot(p[:, 0], p[:, 1], p[:, 2], "-o", ms=3, c="C3")
    ax.set_title(title)
    if cloud.shape[1] == 2:
        ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)
