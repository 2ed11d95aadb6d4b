"""Link pairs that never touch under Kautham's triangle-mesh checks, found once per robot model.

Kautham checks collisions with FCL on triangle meshes: two links collide only
where their surfaces cross, so a small link wholly inside a bigger one (a
TIAGo's 5 mm `arm_tool_link` marker inside its wrist) never collides. MuJoCo
and MJX collide solid convex hulls, where the same pair always overlaps and
every configuration would be invalid.

The answer is worked out when the robot is compiled, with FCL itself (the
library Kautham uses), for the pairs whose relative pose depends on at most
two joints (hinges or bounded slides): welded pairs at their one pose, the
others, where at mid-range one is enclosed by the other (their solid hulls
overlap, their surfaces do not: the only case MuJoCo answers differently), on
a grid over the joints' ranges. Between two grid points no point of
the moving link travels more than the sum of `reach * step` (hinges: reach is
its distance from the axis) or `step` (slides); a pair whose surfaces stay
farther apart than that at every sample (plus twice the safety margin) can
never touch. Grids start coarse and are refined where the bound asks for it.
Such a pair needs no check: it is left out of the compiled model
(`link_rule.apply(skip=...)`), so the CPU checker, the batched copies and MJX
agree. Pairs with more joints between them, or whose surfaces cross somewhere
in range, keep MuJoCo's solid check (conservative where a link is inside
another at some poses only).
"""
from __future__ import annotations

import hashlib
import itertools
import logging

import mujoco
import numpy as np

log = logging.getLogger("mjxplan")

MAX_JOINTS = 2  # pairs more joints apart keep the solid check: their grids grow too fast
FIRST_SAMPLES = {1: 32, 2: 12}  # per joint, refined where the bound asks for more
MAX_SAMPLES = 4096
_cache: dict[str, frozenset] = {}


def _fcl():
    try:
        import fcl
    except ImportError:  # pragma: no cover - python-fcl is a dependency; a broken install keeps solid checks
        log.info("python-fcl is not importable: enclosed robot links keep MuJoCo's solid collision checks")
        return None
    return fcl


def _geom_mesh(m: mujoco.MjModel, g: int):
    """Geom g as a triangle mesh in its own frame (vertices, faces), or None (planes, height fields)."""
    from ..formats.inventor import primitive_mesh

    t, size = int(m.geom_type[g]), m.geom_size[g]
    G = mujoco.mjtGeom
    if t == G.mjGEOM_MESH:
        i = m.geom_dataid[g]
        va, vn, fa, fn = m.mesh_vertadr[i], m.mesh_vertnum[i], m.mesh_faceadr[i], m.mesh_facenum[i]
        v, f = m.mesh_vert[va:va + vn].astype(float), m.mesh_face[fa:fa + fn].astype(np.int64)
        if len(f) == 0:  # MuJoCo keeps no faces for a mesh too small to hull: joggled hull of its points
            from scipy.spatial import ConvexHull

            f = ConvexHull(v, qhull_options="QJ").simplices.astype(np.int64)
        return (v, f) if len(f) else None
    kind = {int(G.mjGEOM_BOX): "box", int(G.mjGEOM_SPHERE): "sphere", int(G.mjGEOM_CYLINDER): "cylinder",
            int(G.mjGEOM_CAPSULE): "capsule", int(G.mjGEOM_ELLIPSOID): "ellipsoid"}.get(t)
    if kind is None:
        return None
    v, f = primitive_mesh(kind, size)
    return (v, f) if len(f) else None


def _bvh(fcl, vertices: np.ndarray, faces: np.ndarray):
    bvh = fcl.BVHModel()
    bvh.beginModel(len(vertices), len(faces))
    bvh.addSubModel(vertices, faces)
    bvh.endModel()
    return bvh


def _path_joints(m: mujoco.MjModel, a: int, b: int) -> list[tuple[int, int]]:
    """(joint, a or b) for the joints on the kinematic path between bodies a and b: those that move one
    relative to the other, with the end each one carries."""
    def up(x):
        chain = [x]
        while x != 0:
            x = m.body_parentid[x]
            chain.append(x)
        return chain

    ua, ub = up(a), up(b)
    above_b = set(ub)
    common = next(x for x in ua if x in above_b)
    return [(j, end) for end, chain in ((a, ua[:ua.index(common)]), (b, ub[:ub.index(common)]))
            for body in chain for j in range(m.body_jntadr[body], m.body_jntadr[body] + m.body_jntnum[body])]


class _Pairs:
    def __init__(self, m: mujoco.MjModel, fcl, margin: float):
        self.m, self.fcl, self.margin = m, fcl, margin
        self.d = mujoco.MjData(m)
        self.objects: dict[int, object] = {}
        self.hulls: dict[int, object] = {}

    def pose(self, joints=(), values=()) -> None:
        """Kinematics with the given joints at the given values, every other joint at qpos0."""
        self.d.qpos[:] = self.m.qpos0
        self.d.qpos[self.m.jnt_qposadr[list(joints)]] = values
        mujoco.mj_kinematics(self.m, self.d)

    def world_vertices(self, g: int) -> np.ndarray:
        return self.obj(g)[1] @ self.d.geom_xmat[g].reshape(3, 3).T + self.d.geom_xpos[g]

    def geoms(self, body: int) -> list[int]:
        m = self.m
        return [g for g in range(m.body_geomadr[body], m.body_geomadr[body] + m.body_geomnum[body])
                if m.geom_contype[g] or m.geom_conaffinity[g]]

    def obj(self, g: int):
        if g not in self.objects:
            vf = _geom_mesh(self.m, g)
            if vf is None:
                self.objects[g] = None
            else:
                self.objects[g] = (self.fcl.CollisionObject(_bvh(self.fcl, *vf), self.fcl.Transform()), vf[0])
        return self.objects[g]

    def gap(self, ga: list[int], gb: list[int]) -> float:
        """Smallest surface distance between the two geom sets at the current pose (0: surfaces cross)."""
        fcl, d = self.fcl, self.d
        best = np.inf
        for g in ga + gb:
            o = self.obj(g)
            o[0].setTransform(fcl.Transform(d.geom_xmat[g].reshape(3, 3).copy(), d.geom_xpos[g].copy()))
        for g1 in ga:
            for g2 in gb:
                o1, o2 = self.obj(g1)[0], self.obj(g2)[0]
                if fcl.collide(o1, o2, fcl.CollisionRequest(), fcl.CollisionResult()):
                    return 0.0
                best = min(best, fcl.distance(o1, o2, fcl.DistanceRequest(), fcl.DistanceResult()))
        return best

    def enclosed(self, ga: list[int], gb: list[int]) -> bool:
        """Is a vertex of one geom set inside a convex hull (what MuJoCo collides, solid) of the other?"""
        from scipy.spatial import ConvexHull

        d = self.d
        world = {}
        for g in ga + gb:
            R, t = d.geom_xmat[g].reshape(3, 3), d.geom_xpos[g]
            if g not in self.hulls:
                self.hulls[g] = ConvexHull(self.obj(g)[1], qhull_options="QJ").equations
            eq = self.hulls[g]
            normals = eq[:, :3] @ R.T  # the hull's planes in world coordinates
            world[g] = (self.world_vertices(g), normals, eq[:, 3] - normals @ t)

        def inside(points, planes):
            return bool(np.any(np.all(points @ planes[0].T + planes[1] <= 0, axis=1)))

        return any(inside(world[g1][0], world[g2][1:]) or inside(world[g2][0], world[g1][1:])
                   for g1 in ga for g2 in gb)

    def reach(self, geoms: list[int], j: int) -> float:
        """Largest distance of the geoms' vertices from hinge j's axis, at the current pose."""
        d = self.d
        anchor, axis = d.xanchor[j], d.xaxis[j] / np.linalg.norm(d.xaxis[j])
        r = 0.0
        for g in geoms:
            v = self.world_vertices(g) - anchor
            r = max(r, float(np.max(np.linalg.norm(v - np.outer(v @ axis, axis), axis=1))))
        return r

    def never_touch(self, a: int, b: int) -> bool:
        m = self.m
        ga, gb = self.geoms(a), self.geoms(b)
        if not ga or not gb or any(self.obj(g) is None for g in ga + gb):
            return False
        sides = _path_joints(m, a, b)
        need = 2 * self.margin
        if not sides:  # welded: one pose says it all
            self.pose()
            return self.gap(ga, gb) > need + 1e-9
        if len(sides) > MAX_JOINTS:
            return False
        J = mujoco.mjtJoint
        joints, ranges, moving, hinge = [], [], [], []
        for j, side in sides:
            kind = int(m.jnt_type[j])
            if kind not in (int(J.mjJNT_HINGE), int(J.mjJNT_SLIDE)):
                return False
            if m.jnt_limited[j]:
                lo, hi = (float(x) for x in m.jnt_range[j])
            elif kind == int(J.mjJNT_HINGE):
                lo, hi = -np.pi, np.pi
            else:
                return False  # an unbounded slide
            joints.append(j)
            ranges.append((lo, hi))
            moving.append(ga if side == a else gb)  # the geoms this joint moves relative to the other link
            hinge.append(kind == int(J.mjJNT_HINGE))
        # only a link enclosed by the other (solid hulls overlap, surfaces do not) is answered
        # differently by MuJoCo: pairs apart at mid-range are left to its check, as cheap and as right
        self.pose(joints, [(lo + hi) / 2 for lo, hi in ranges])
        if self.gap(ga, gb) <= need or not self.enclosed(ga, gb):
            return False
        counts = [FIRST_SAMPLES[len(joints)]] * len(joints)
        while True:
            grids = [np.linspace(lo, hi, n) for (lo, hi), n in zip(ranges, counts)]
            steps = [(hi - lo) / (n - 1) for (lo, hi), n in zip(ranges, counts)]
            low, reach = np.inf, [0.0 if h else 1.0 for h in hinge]
            for values in itertools.product(*grids):
                self.pose(joints, values)
                low = min(low, self.gap(ga, gb))
                if low <= need:
                    return False
                for i, j in enumerate(joints):
                    if hinge[i]:
                        reach[i] = max(reach[i], self.reach(moving[i], j))
            # any pose is within half a step of a sample in every joint; a whole step keeps a factor 2
            if low > need + sum(r * st for r, st in zip(reach, steps)):
                return True
            share = (low - need) / len(joints)
            wanted = [int(np.ceil(r * (hi - lo) / share)) + 2 for r, (lo, hi) in zip(reach, ranges)]
            if np.prod(wanted) > MAX_SAMPLES or all(w <= n for w, n in zip(wanted, counts)):
                return False
            counts = [max(w, n) for w, n in zip(wanted, counts)]


def never_touching(mjcf: str, groups: list[list[str]], margin: float = 0.0) -> frozenset:
    """Pairs of link names (frozensets) of one group that Kautham's rule checks but that never touch
    under its triangle-mesh semantics. Cached per model text and margin."""
    from .link_rule import kautham_checks

    key = hashlib.sha1(f"{margin!r}\n{groups!r}\n{mjcf}".encode()).hexdigest()
    if key in _cache:
        return _cache[key]
    fcl = _fcl()
    out = set()
    if fcl is not None:
        m = mujoco.MjSpec.from_string(mjcf).compile()
        pairs = _Pairs(m, fcl, margin)
        parent = {m.body(i).name: m.body(int(m.body_parentid[i])).name for i in range(1, m.nbody)}
        for group in groups:
            ids = {}
            for name in group:
                bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
                if bid > 0 and pairs.geoms(bid):
                    ids[name] = bid
            names = list(ids)
            for i, a in enumerate(names):
                for b in names[i + 1:]:
                    if kautham_checks(group, parent, a, b) and pairs.never_touch(ids[a], ids[b]):
                        out.add(frozenset((a, b)))
    _cache[key] = frozenset(out)
    return _cache[key]
