"""Numpy validity for planar robots of upright boxes among upright boxes.

Kautham's planar demos (a table, a box top on four legs, among the walls of
rooms, moved in SE2) are upright prisms: a yaw-only box is a rectangle times a
z interval, and two such boxes touch exactly when their z intervals overlap
and their rectangles do (four in-plane separating axes). For a robot that
keeps its height (SE2, R2) the z test is done once per geom pair. Touching
counts as contact, as in `mj_collision` with margin 0. Other robot geoms (the
legs, cylinders that `compile_scene` turns into 16-sided convex meshes) are
supported where a robot box dominates them: their footprint lies inside the
box's rectangle and every obstacle their z range meets also meets the box's,
so they can only touch what the box touches (footprint containment to
`CONTAIN_TOL` of the scene scale). The check runs on a whole batch of states
in a few numpy passes, several times faster than MuJoCo's per-state collision
on these scenes, for the control RRT's batched propagation
(experts.kinobatch); MuJoCo's checker stays the reference that
`control.verify_paths` replays against.

Geoms are read from `compile_scene`'s model at qpos0 (so sizes carry the
margin exactly as the CPU checker's model does); `why_unsupported(scene)`
names the first thing that does not qualify.
"""
from __future__ import annotations

import mujoco
import numpy as np

from ..scene import Scene
from .compile import compile_scene

_BOX, _MESH = int(mujoco.mjtGeom.mjGEOM_BOX), int(mujoco.mjtGeom.mjGEOM_MESH)
_UPRIGHT = 1e-9
CONTAIN_TOL = 1e-6


def _mesh_points(m, d, g, origin) -> np.ndarray:
    """World (or base-frame, minus `origin`) vertices of mesh geom g."""
    mid = int(m.geom_dataid[g])
    v = m.mesh_vert[m.mesh_vertadr[mid]: m.mesh_vertadr[mid] + m.mesh_vertnum[mid]]
    return d.geom_xpos[g] - origin + v @ d.geom_xmat[g].reshape(3, 3).T


def _box_row(pos, mat, size):
    return (pos[0], pos[1], pos[2] - size[2], pos[2] + size[2], mat[0, 0], mat[1, 0], size[0], size[1])


def _inside_rect(pts, row, tol) -> bool:
    x, y, _, _, c, s, a, b = row
    u = c * (pts[:, 0] - x) + s * (pts[:, 1] - y)
    v = c * (pts[:, 1] - y) - s * (pts[:, 0] - x)
    return bool(np.all(np.abs(u) <= a + tol) and np.all(np.abs(v) <= b + tol))


def _prisms(scene: Scene, margin: float):
    """(robot box rows, obstacle box rows, p0) or a reason; a row is (x, y, z_lo, z_hi, cos, sin, half x, half y),
    robot rows' x, y in the base frame."""
    if scene.robot.mjcf is not None or scene.robot.mobile not in ("SE2", "R2"):
        return f"robot {scene.robot.name!r} is not a rigid SE2/R2 body"
    c = compile_scene(scene, copies=1, margin=margin)
    m = c.model
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    p0 = d.xpos[m.body("r0__carrier").id].copy()
    p0[2] = 0.0  # the robot keeps its height: robot rows hold world z
    active = {f"obs_{o.name}": o.active for o in scene.obstacles}
    robot, obst, others = [], [], []
    for g in range(m.ngeom):
        if not (m.geom_contype[g] or m.geom_conaffinity[g]):
            continue
        mine = c.geom_copy[g] == 0
        if not mine and not active.get(m.body(m.geom_bodyid[g]).name, False):
            continue
        t, mat = int(m.geom_type[g]), d.geom_xmat[g].reshape(3, 3)
        if t == _BOX and abs(abs(mat[2, 2]) - 1.0) <= _UPRIGHT:
            (robot if mine else obst).append(_box_row(d.geom_xpos[g] - (p0 if mine else 0.0), mat, m.geom_size[g]))
        elif mine and t == _MESH:
            others.append((g, _mesh_points(m, d, g, p0)))
        else:
            return f"geom {g} ({'robot' if mine else 'obstacle'}) is not an upright box"
    if not robot:
        return "the robot has no upright box"
    tol = CONTAIN_TOL * max(1.0, float(scene.space.max_extent))
    for g, pts in others:
        zlo, zhi = pts[:, 2].min(), pts[:, 2].max()
        meets = [o for o in obst if o[2] <= zhi and zlo <= o[3]]
        if not any(_inside_rect(pts, r, tol) and all(o[2] <= r[3] and r[2] <= o[3] for o in meets) for r in robot):
            return f"robot geom {g} is a mesh no robot box dominates"
    return robot, obst, p0


def why_unsupported(scene: Scene, margin: float = 0.0) -> str:
    r = _prisms(scene, margin)
    return r if isinstance(r, str) else ""


class PlanarChecker:
    """valid(q[B, d]) -> bool[B] for an SE2/R2 scene of upright boxes (`why_unsupported`)."""

    def __init__(self, scene: Scene, margin: float = 0.0):
        r = _prisms(scene, margin)
        if isinstance(r, str):
            raise ValueError(f"scene {scene.name!r}: {r}")
        robot, obst, p0 = r
        self.space, self.se2 = scene.space, scene.robot.mobile == "SE2"
        self.p0 = p0
        # geom pairs whose z intervals overlap (the robot keeps its height); the rest never touch
        self.pairs = [(rg, og) for rg in robot for og in obst if rg[2] <= og[3] and og[2] <= rg[3]]
        self.checks = 0

    def valid(self, q) -> np.ndarray:
        q = np.atleast_2d(np.asarray(q, dtype=float))
        self.checks += len(q)
        ok = self.space.in_bounds(q)
        idx = np.flatnonzero(ok)
        if not idx.size or not self.pairs:
            return ok
        x, y = q[idx, 0] + self.p0[0], q[idx, 1] + self.p0[1]
        if self.se2:
            c, s = np.cos(q[idx, 2]), np.sin(q[idx, 2])
        else:
            c, s = np.ones_like(x), np.zeros_like(x)
        hit = np.zeros(len(idx), dtype=bool)
        for (rx, ry, _, _, rc, rs, ra, rb), (ox, oy, _, _, oc, os_, oa, ob) in self.pairs:
            px, py = x + c * rx - s * ry, y + s * rx + c * ry  # robot box centre in the world
            hit |= _rect_rect(px, py, c * rc - s * rs, s * rc + c * rs, ra, rb, ox, oy, oc, os_, oa, ob)
        ok[idx] = ~hit
        return ok


def _rect_rect(ax, ay, ac, as_, aa, ab, bx, by, bc, bs, ba, bb):
    """Rectangles (centre, unit x axis (cos, sin), half extents) overlap or touch: 4 separating axes."""
    tx, ty = bx - ax, by - ay
    cr, sr = np.abs(ac * bc + as_ * bs), np.abs(ac * bs - as_ * bc)  # |cos|, |sin| of the relative yaw
    ta1, ta2 = ac * tx + as_ * ty, ac * ty - as_ * tx
    tb1, tb2 = bc * tx + bs * ty, bc * ty - bs * tx
    return ((np.abs(ta1) <= aa + ba * cr + bb * sr) & (np.abs(ta2) <= ab + ba * sr + bb * cr)
            & (np.abs(tb1) <= ba + aa * cr + ab * sr) & (np.abs(tb2) <= bb + aa * sr + ab * cr))

