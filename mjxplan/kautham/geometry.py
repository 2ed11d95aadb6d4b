"""Geometry of Kautham scenes: robot points, shells of enclosing obstacles, workspace bounds."""
from __future__ import annotations

import logging
from dataclasses import replace

import numpy as np

from ..errors import UserError
from ..formats import inventor
from ..formats.inventor import quat_to_mat
from ..scene import Geom, Scene
from ..spaces import quat_xyzw_to_wxyz

from .controls import robot_pose

log = logging.getLogger("mjxplan")


# ---------------------------------------------------------------------------
# geometry of a whole scene

def _geom_points(g: Geom) -> np.ndarray:
    """Points whose convex hull is (or bounds) the geom, in its body frame."""
    if g.kind == "mesh":
        return np.asarray(g.vertices)
    s = np.asarray(g.size, dtype=float)
    if g.kind in ("box", "ellipsoid"):
        half = s[:3]
    elif g.kind == "sphere":
        half = np.repeat(s[0], 3)
    elif g.kind == "cylinder":
        half = np.array([s[0], s[0], s[1]])
    elif g.kind == "capsule":
        half = np.array([s[0], s[0], s[1] + s[0]])
    else:
        raise UserError(f"a {g.kind} geom has no bounded extent")
    corners = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T * half
    return corners @ quat_to_mat(g.quat).T + np.asarray(g.pos)


def _posed(points: np.ndarray, pos, quat) -> np.ndarray:
    return points @ quat_to_mat(quat).T + np.asarray(pos)


def robot_points(scene: Scene, q) -> np.ndarray:
    """World points bounding the robot at configuration q (geom corners / mesh vertices)."""
    r = scene.robot
    if r.mjcf is None:
        pos, quat_xyzw = robot_pose(scene, q)
        quat = quat_xyzw_to_wxyz(np.asarray(quat_xyzw, dtype=float))
        return np.concatenate([_posed(_geom_points(g), pos, quat) for g in r.geoms])
    import mujoco

    from ..collision.compile import compile_scene

    c = compile_scene(replace(scene, obstacles=(), query=None))
    d = mujoco.MjData(c.model)
    d.qpos[c.qpos_adr[0]] = c.to_qpos(np.asarray(q, dtype=float))
    mujoco.mj_kinematics(c.model, d)
    pts = []
    for gid in range(c.model.ngeom):
        aabb = c.model.geom_aabb[gid]
        corners = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T * aabb[3:] + aabb[:3]
        pts.append(corners @ d.geom_xmat[gid].reshape(3, 3).T + d.geom_xpos[gid])
    return np.concatenate(pts)


def _shell(g: Geom, thickness: float) -> list[Geom]:
    """Thin walls on the outside of a closed geom's surface (its faces as slabs/prisms)."""
    if g.kind == "box":
        R, c, h = quat_to_mat(g.quat), np.asarray(g.pos), np.asarray(g.size[:3])
        walls = []
        for ax in range(3):
            for sgn in (-1, 1):
                half = h + thickness  # overlap at the edges so the shell is closed
                half = half.copy()
                half[ax] = thickness / 2
                off = np.zeros(3)
                off[ax] = sgn * (h[ax] + thickness / 2)
                walls.append(Geom("box", tuple(half), c + R @ off, g.quat, rgba=g.rgba, name=f"{g.name}_wall"))
        return walls
    from scipy.spatial import ConvexHull

    pts = _geom_points(g) if g.kind == "mesh" else None
    if pts is None:
        v, _ = inventor.primitive_mesh(g.kind, g.size)
        pts = v @ quat_to_mat(g.quat).T + np.asarray(g.pos)
    hull = ConvexHull(pts)
    walls = []
    for simplex, eq in zip(hull.simplices, hull.equations):
        tri = pts[simplex]
        walls.append(Geom("mesh", vertices=np.concatenate([tri, tri + thickness * eq[:3]]), rgba=g.rgba,
                          name=f"{g.name}_wall"))
    return walls


def _inside(points: np.ndarray, g: Geom) -> bool:
    if g.kind == "box":
        local = (points - np.asarray(g.pos)) @ quat_to_mat(g.quat)
        return bool(np.all(np.abs(local) < np.asarray(g.size[:3])))
    from scipy.spatial import ConvexHull, QhullError

    pts = _geom_points(g) if g.kind == "mesh" else None
    if pts is None:
        v, _ = inventor.primitive_mesh(g.kind, g.size)
        pts = v @ quat_to_mat(g.quat).T + np.asarray(g.pos)
    try:
        eq = ConvexHull(pts).equations
    except QhullError:
        return False
    return bool(np.all(points @ eq[:, :3].T + eq[:, 3] < 0))


def _hollow_containers(scene: Scene, start) -> Scene:
    """Replace obstacle shapes that enclose the robot at the start by thin shells (see module docstring)."""
    pts = robot_points(scene, start)
    hollow, obstacles = [], []
    for ob in scene.obstacles:
        local = (pts - np.asarray(ob.pos)) @ quat_to_mat(ob.quat)
        geoms, changed = [], False
        for g in ob.geoms:
            if ob.active and _inside(local, g):
                ext = float(np.ptp(_geom_points(g), axis=0).min())
                geoms += _shell(g, 0.01 * ext)
                changed = True
            else:
                geoms.append(g)
        if changed:
            hollow.append(ob.name)
            ob = replace(ob, geoms=tuple(geoms))
        obstacles.append(ob)
    if hollow:
        log.info("Kautham collides surfaces: %s enclose the robot and become hollow shells", ", ".join(hollow))
    meta = dict(scene.meta)
    meta["kautham"] = {**meta["kautham"], "hollow": hollow}
    return replace(scene, obstacles=tuple(obstacles), meta=meta)


def _scene_bounds(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    pts = [_posed(_geom_points(g), ob.pos, ob.quat) for ob in scene.active_obstacles for g in ob.geoms]
    if scene.query is not None:
        pts += [robot_points(scene, scene.query.start), robot_points(scene, scene.query.goal)]
    sp = scene.space
    if sp.kind != "Rn" or scene.robot.mobile != "fixed":
        n = sp.npos
        lo, hi = np.zeros(3), np.zeros(3)
        z = scene.robot.base_pos[2]
        lo[:n], hi[:n] = sp.low, sp.high
        if n == 2:
            lo[2] = hi[2] = z
        pts.append(np.stack([lo, hi]))
    allp = np.concatenate(pts) if pts else np.zeros((1, 3))
    return allp.min(0), allp.max(0)


