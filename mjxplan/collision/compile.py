"""Scene -> MuJoCo model (MjSpec), shared by the CPU and the MJX checkers.

Layout of a compiled model:
  * every obstacle is a mocap body (static during planning; moved through
    `mocap_pos`, which stays correct on the CPU, unlike editing world geoms);
    inactive padding slots are parked far away so they never collide;
  * the robot is instantiated `copies` times (each with its own base joints),
    so that one `mj_collision` call on the CPU checks `copies` states;
  * collision bits: robot geoms contype=1, obstacles conaffinity=1 and
    contype=0, so only robot-obstacle pairs are generated; with
    `self_collision`, copy k also carries bit k+1 in both masks, so links of
    one copy collide with each other but never with another copy; a URDF
    robot's own pairs then follow Kautham's link rule (`link_rule`).

The safety margin inflates the robot's geoms (box half extents, radii and
half lengths grow by `margin`; mesh vertices move outward by `margin`):
MJX's convex collision functions ignore `geom_margin`, so an inflated robot is
how both backends answer the same, conservative question.

MJX has no collision function for cylinder-box, cylinder-mesh, ellipsoid-box
and ellipsoid-mesh; cylinders and ellipsoids are therefore replaced by their
convex meshes everywhere (CPU and MJX see the same shapes), logged once.
"""
from __future__ import annotations

import hashlib
import logging
from dataclasses import dataclass

import mujoco
import numpy as np

from ..scene import Geom, Robot, Scene
from ..spaces import Space
from . import link_rule, surface_pairs

log = logging.getLogger("mjxplan")

PARK = np.array([1.0e4, 1.0e4, -1.0e4])  # where inactive obstacle slots wait
MAX_MESH_VERTICES = 64  # MJX's documentation advises small convex meshes
MAX_SELF_COLLISION_COPIES = 30
_GEOM_TYPE = {
    "box": mujoco.mjtGeom.mjGEOM_BOX, "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
    "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE, "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
    "ellipsoid": mujoco.mjtGeom.mjGEOM_ELLIPSOID, "mesh": mujoco.mjtGeom.mjGEOM_MESH,
    "plane": mujoco.mjtGeom.mjGEOM_PLANE,
}
_CONVERT = (mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_ELLIPSOID)
_logged: set[str] = set()


def _log_once(msg: str) -> None:
    if msg not in _logged:
        _logged.add(msg)
        log.info(msg)


def hull_vertices(vertices: np.ndarray, max_vertices: int = MAX_MESH_VERTICES) -> np.ndarray:
    """Vertices of the convex hull, capped by farthest-point selection.

    The capped hull lies inside the true hull: capping trades a little
    conservatism for MJX speed; the cap is high enough for Kautham's models.
    """
    from scipy.spatial import ConvexHull, QhullError

    v = np.asarray(vertices, dtype=float).reshape(-1, 3)
    try:
        v = v[ConvexHull(v).vertices]
    except QhullError:  # flat or degenerate: thicken slightly
        v = np.concatenate([v, v + 1e-4 * np.array([[0.0, 0.0, 1.0]])])
        v = v[ConvexHull(v, qhull_options="QJ").vertices]
    if len(v) <= max_vertices:
        return v
    chosen = [int(np.argmax(np.linalg.norm(v - v.mean(0), axis=1)))]
    d = np.linalg.norm(v - v[chosen[0]], axis=1)
    while len(chosen) < max_vertices:
        i = int(np.argmax(d))
        chosen.append(i)
        d = np.minimum(d, np.linalg.norm(v - v[i], axis=1))
    return v[chosen]


def _shape_vertices(gtype, size) -> np.ndarray:
    """Convex mesh vertices of a cylinder or ellipsoid in its geom frame."""
    import trimesh

    if gtype == mujoco.mjtGeom.mjGEOM_CYLINDER:
        mesh = trimesh.creation.cylinder(radius=size[0], height=2 * size[1], sections=16)
    else:
        mesh = trimesh.creation.icosphere(subdivisions=2)
        mesh.apply_scale(np.asarray(size[:3]))
    return hull_vertices(mesh.vertices)


def _mesh_name(spec: mujoco.MjSpec, vertices: np.ndarray) -> str:
    name = "m" + hashlib.sha1(np.ascontiguousarray(vertices).tobytes()).hexdigest()[:12]
    if spec.mesh(name) is None:
        spec.add_mesh(name=name, uservert=np.asarray(vertices, dtype=float).ravel().tolist())
    return name


def inflate_vertices(v: np.ndarray, margin: float) -> np.ndarray:
    """Move vertices outward from their centroid by `margin` (an approximate offset)."""
    if margin <= 0:
        return v
    c = v.mean(axis=0)
    r = np.linalg.norm(v - c, axis=1, keepdims=True)
    return v + margin * (v - c) / np.maximum(r, 1e-12)


def inflated_size(kind: str, size, margin: float) -> list[float]:
    size = list(size) + [0.0] * (3 - len(size))
    if margin <= 0:
        return size[:3]
    if kind in ("box", "ellipsoid"):
        return [x + margin for x in size[:3]]
    if kind == "cylinder":
        return [size[0] + margin, size[1] + margin, size[2]]
    if kind in ("sphere", "capsule"):
        return [size[0] + margin] + size[1:3]
    return size[:3]


def _add_geom(spec, body, g: Geom, contype: int, conaffinity: int, inflate: float = 0.0, name: str = ""):
    kw = dict(type=_GEOM_TYPE[g.kind], pos=list(g.pos), quat=list(g.quat), contype=contype,
              conaffinity=conaffinity, margin=0.0, gap=0.0)
    if name:
        kw["name"] = name
    if g.kind == "mesh":
        geom = body.add_geom(**kw)
        geom.meshname = _mesh_name(spec, inflate_vertices(hull_vertices(g.vertices), inflate))
    elif g.kind in ("cylinder", "ellipsoid"):
        _log_once(f"{g.kind} geoms are replaced by convex meshes: MJX lacks {g.kind}-box/mesh collisions")
        kw["type"] = mujoco.mjtGeom.mjGEOM_MESH
        geom = body.add_geom(**kw)
        geom.meshname = _mesh_name(spec, _shape_vertices(_GEOM_TYPE[g.kind], inflated_size(g.kind, g.size, inflate)))
    else:
        geom = body.add_geom(size=inflated_size(g.kind, g.size, inflate), **kw)
    if g.rgba is not None:
        geom.rgba = list(g.rgba)
    return geom


_KIND = {v: k for k, v in _GEOM_TYPE.items()}


def _convert_model_geoms(spec: mujoco.MjSpec, inflate: float) -> None:
    """Replace cylinders/ellipsoids of an MJCF/URDF robot by convex meshes; inflate by the margin."""
    for geom in spec.geoms:
        kind = _KIND.get(geom.type)
        if geom.type in _CONVERT:
            _log_once(f"{kind} geoms are replaced by convex meshes: MJX lacks {kind}-box/mesh collisions")
            verts = _shape_vertices(geom.type, inflated_size(kind, list(geom.size), inflate))
            geom.type = mujoco.mjtGeom.mjGEOM_MESH
            geom.meshname = _mesh_name(spec, verts)
        elif geom.type == mujoco.mjtGeom.mjGEOM_MESH and inflate > 0:
            mesh = spec.mesh(geom.meshname)
            if mesh is not None and len(mesh.uservert):
                v = np.asarray(mesh.uservert, dtype=float).reshape(-1, 3) * np.asarray(mesh.scale)
                mesh.uservert = inflate_vertices(v, inflate).ravel().tolist()
                mesh.scale = [1.0, 1.0, 1.0]
        elif kind is not None and inflate > 0:
            geom.size = inflated_size(kind, list(geom.size), inflate)


def _base_joints(body, mobile: str, prefix: str) -> None:
    J = mujoco.mjtJoint
    axes = {"x": [1, 0, 0], "y": [0, 1, 0], "z": [0, 0, 1]}
    if mobile == "SE3":
        body.add_freejoint(name=prefix + "free")
        return
    slides = {"R2": "xy", "SE2": "xy", "R3": "xyz"}.get(mobile, "")
    for a in slides:
        body.add_joint(name=prefix + a, type=J.mjJNT_SLIDE, axis=axes[a], limited=False)
    if mobile == "SE2":
        body.add_joint(name=prefix + "yaw", type=J.mjJNT_HINGE, axis=[0, 0, 1], limited=False)


def _add_robot(spec: mujoco.MjSpec, robot: Robot, k: int, margin: float) -> None:
    prefix = f"r{k}_"
    contype, conaff = 1, 0
    if robot.self_collision:
        contype, conaff = 1 | (1 << (k + 1)), 1 << (k + 1)
    if robot.mobile == "fixed":
        base = spec.worldbody.add_body(name=prefix + "_base", pos=list(robot.base_pos), quat=list(robot.base_quat))
    else:
        height = [0.0, 0.0, robot.base_pos[2]] if robot.mobile in ("R2", "SE2") else [0.0, 0.0, 0.0]
        carrier = spec.worldbody.add_body(name=prefix + "_carrier", pos=height)
        _base_joints(carrier, robot.mobile, prefix)
        base = carrier.add_body(name=prefix + "_base", quat=list(robot.base_quat))
    for i, g in enumerate(robot.geoms):
        _add_geom(spec, base, g, contype, conaff, margin, name=f"{prefix}g{i}")
    if robot.mjcf is not None:
        from ..formats.mjcf_guard import check_self_contained

        check_self_contained(robot.mjcf, f"robot {robot.name!r}")  # MuJoCo would follow <include> anywhere
        child = mujoco.MjSpec.from_string(robot.mjcf)
        _convert_model_geoms(child, margin)
        for geom in child.geoms:
            geom.contype, geom.conaffinity, geom.margin, geom.gap = contype, conaff, 0.0, 0.0
        top = child.worldbody.first_body()
        if top is None:
            raise ValueError(f"robot {robot.name!r}: its model has no body")
        groups = link_rule.take(child, prefix)  # URDF robots: Kautham's link order
        base.add_frame().attach_body(top, prefix, "")
        if robot.self_collision and groups is not None:
            bare = [[n[len(prefix):] for n in g] for g in groups]
            never = surface_pairs.never_touching(robot.mjcf, bare, margin)
            skip = frozenset(frozenset(prefix + n for n in pair) for pair in never)
            n_ex, n_pair = link_rule.apply(spec, base, groups, prefix, skip)
            if k == 0:
                _log_once(f"robot {robot.name!r}: self-collision by Kautham's link rule (file order, links i, j "
                          f"checked when j >= i + 2 and not parent-child): {n_ex} MuJoCo body pairs excluded, "
                          f"{n_pair} geom pairs added; {len(never)} link pairs left out that never touch "
                          "on Kautham's triangle meshes (one inside the other, or welded apart)")


@dataclass
class Compiled:
    """A compiled scene and the map from planning coordinates to qpos."""

    scene: Scene
    model: mujoco.MjModel
    copies: int
    qpos_adr: np.ndarray  # [copies, nrq]: where each copy's planned coordinates go in qpos
    geom_copy: np.ndarray  # [ngeom]: robot copy of each geom, -1 for obstacles
    structure: str  # hash of everything jit specialises on

    @property
    def space(self) -> Space:
        return self.scene.space

    def to_qpos(self, q: np.ndarray) -> np.ndarray:
        """Planning coordinates [..., d] -> robot qpos values [..., nrq]."""
        if self.space.kind == "SE3":
            xp = np if isinstance(q, np.ndarray) else __import__("jax.numpy", fromlist=["x"])
            return xp.concatenate([q[..., :3], q[..., 6:7], q[..., 3:6]], axis=-1)
        return q


def build_spec(scene: Scene, copies: int = 1, margin: float = 0.0) -> mujoco.MjSpec:
    spec = mujoco.MjSpec()
    spec.option.gravity = [0.0, 0.0, 0.0]
    spec.compiler.degree = False
    for i, ob in enumerate(scene.obstacles):
        pos = list(ob.pos) if ob.active else list(PARK + [0.0, 10.0 * i, 0.0])
        body = spec.worldbody.add_body(name=f"obs_{ob.name}", pos=pos, quat=list(ob.quat), mocap=True)
        for j, g in enumerate(ob.geoms):
            _add_geom(spec, body, g, 0, 1, 0.0, name=f"obs_{ob.name}_g{j}")
    for k in range(copies):
        _add_robot(spec, scene.robot, k, margin)
    return spec


def compile_scene(scene: Scene, copies: int = 1, margin: float = 0.0) -> Compiled:
    """Compile a scene; `copies` robot instances for batched CPU checks."""
    if scene.robot.self_collision:
        copies = min(copies, MAX_SELF_COLLISION_COPIES)
    from ..errors import UserError
    from ..numbers import check_geometry_scale, check_scene_geoms

    check_scene_geoms(scene)  # before MuJoCo: absurd sizes fail its compiler or, worse, its collision tests
    spec = build_spec(scene, copies, margin)
    try:
        model = spec.compile()
    except ValueError as e:
        msg = " ".join(str(e).split())
        raise UserError(f"scene {scene.name!r} does not compile: {msg}") from None
    check_geometry_scale(scene, model)  # absurd sizes make MuJoCo's collision tests silently wrong
    adr = np.stack([_planned_qpos_adr(model, scene, k) for k in range(copies)])
    geom_copy = np.full(model.ngeom, -1, dtype=np.int64)
    for gid in range(model.ngeom):
        name = model.body(model.geom_bodyid[gid]).name
        if name.startswith("r") and "_" in name and name[1:name.index("_")].isdigit():
            geom_copy[gid] = int(name[1:name.index("_")])
    return Compiled(scene, model, copies, adr, geom_copy, structure_key(model))


def _planned_qpos_adr(model: mujoco.MjModel, scene: Scene, k: int) -> np.ndarray:
    robot, prefix = scene.robot, f"r{k}_"
    if robot.mobile == "SE3":
        a = model.jnt_qposadr[model.joint(prefix + "free").id]
        return np.arange(a, a + 7)
    if robot.mobile != "fixed":
        names = {"R2": "xy", "R3": "xyz", "SE2": ["x", "y", "yaw"]}[robot.mobile]
        return np.array([model.jnt_qposadr[model.joint(prefix + n).id] for n in names])
    adr = []
    for j in robot.joints:
        try:
            jid = model.joint(prefix + j).id
        except KeyError:
            raise ValueError(f"robot {robot.name!r} has no joint {j!r}") from None
        adr.append(model.jnt_qposadr[jid])
    return np.array(adr, dtype=np.int64)


def structure_key(model: mujoco.MjModel) -> str:
    """Hash of the fields that fix a compiled MJX function's shape and code path."""
    h = hashlib.sha1()
    for arr in (model.geom_type, model.geom_bodyid, model.geom_contype, model.geom_conaffinity, model.geom_dataid,
                model.body_parentid, model.jnt_type, model.mesh_vertnum, model.mesh_vert, model.body_mocapid,
                np.array([model.nq, model.nv, model.ngeom]),
                # explicit pairs and excludes (Kautham's link rule); empty, they leave the hash unchanged
                model.pair_geom1, model.pair_geom2, model.exclude_signature):
        h.update(np.ascontiguousarray(arr).tobytes())
    return h.hexdigest()[:16]
