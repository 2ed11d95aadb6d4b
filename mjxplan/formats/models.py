"""Robot and obstacle models from URDF, MJCF and mesh files.

URDF and MJCF go through MuJoCo's own compiler (`MjSpec`); this module only
prepares what MuJoCo cannot read itself:

* collision meshes in Open Inventor (`.iv`, or Inventor content under any
  name, e.g. `.wrl`), COLLADA (`.dae`), STL or OBJ are read here and handed
  to MuJoCo as in-memory assets, one convex geom per shape of the file (a
  maze made of many Cubes becomes many boxes, never one hull of the lot;
  Inventor primitives stay primitives);
* `<visual>` elements are dropped (only collision geometry matters; a link
  collides with its `<collision_checking>` elements when it has any, else
  its `<collision>` ones, else its visual, as in Kautham's urdf.cpp); the
  links' file order is recorded for Kautham's self-collision rule
  (`collision.link_rule`);
* Kautham's model `scale` multiplies geometry, joint origins and prismatic
  limits.

Every file a model names must lie inside one of the allowed root folders;
anything else is a `UserError` naming the file and element.

`load_model` returns a `Model`: the collision geoms in the root link's frame
(at given joint values) and, for models with moving joints, a self-contained
MJCF string (meshes inline as vertex data) for `Robot(mjcf=...)`.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from ..errors import UserError
from ..scene import IDENTITY, Geom, Obstacle, Robot
from . import inventor
from .mesh_cells import _hull_faces
from .mjcf_guard import check_inside, check_mjcf_files
from .meshes import MESH_SUFFIXES, MAX_SPLIT, _read_mesh, load_geoms, load_mesh, sniff, stl_bytes  # noqa: F401  (public here too)
from .safe_xml import safe_parse_xml
from .inventor import geom_from_affine, mat_to_quat, quat_to_mat, rigid

log = logging.getLogger("mjxplan")



# ---------------------------------------------------------------------------
# files and paths

def resolve_ref(ref: str, base: Path, roots, source: str, element: str) -> Path:
    """A file named inside a model (`package://`, `file://`, relative or absolute) as a checked path."""
    if ref.startswith("file://"):
        ref = ref[len("file://"):]
    if ref.startswith("package://"):
        pkg, _, rest = ref[len("package://"):].partition("/")
        cand = None
        for d in [base, *base.parents]:
            if d.name == pkg:
                cand = d / rest
                break
            if (d / pkg).is_dir():
                cand = d / pkg / rest
                break
        if cand is None:
            raise UserError(f"{source}: {element}: cannot find ROS package {pkg!r} of {ref!r} above {base}")
        p = cand
    else:
        p = Path(ref)
        if not p.is_absolute():
            p = base / p
    p = check_inside(p, roots, source, element)
    if not p.is_file():
        raise UserError(f"{source}: {element}: file {ref!r} not found (looked for {p})")
    return p


def _floats(el, attr: str, n: int, default, source: str, finite: bool = True) -> np.ndarray:
    raw = el.get(attr) if el is not None else None
    if raw is None:
        return np.asarray(default, dtype=float)
    from .urdf_inertials import parse_vector

    vals = parse_vector(raw, n)  # also rejoins a number broken across two lines
    if vals is None:
        try:
            vals = np.array([float(x) for x in raw.split()])
        except ValueError:
            raise UserError(f"{source}: line {el.sourceline}: <{el.tag} {attr}={raw!r}> is not {n} numbers") from None
    if len(vals) != n:
        raise UserError(f"{source}: line {el.sourceline}: <{el.tag} {attr}={raw!r}> needs {n} numbers")
    if finite and not np.all(np.isfinite(vals)):
        raise UserError(f"{source}: line {el.sourceline}: <{el.tag} {attr}={raw!r}> holds a number that is not finite")
    return vals


def _rpy_quat(rpy) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_euler("xyz", rpy).as_quat()
    return np.array([w, x, y, z])


def _quat_rpy(quat) -> np.ndarray:
    import warnings

    from scipy.spatial.transform import Rotation

    w, x, y, z = quat
    with warnings.catch_warnings():  # gimbal lock still gives a valid (roll, pitch, 0)
        warnings.simplefilter("ignore", UserWarning)
        return Rotation.from_quat([x, y, z, w]).as_euler("xyz")


def _fmt(v) -> str:
    return " ".join(repr(float(x)) for x in np.atleast_1d(v))


class _Assets:
    """In-memory mesh assets for MjSpec.from_string, with their exact vertices."""

    def __init__(self):
        self.data: dict[str, bytes] = {}
        self.verts: dict[str, np.ndarray] = {}
        self.faces: dict[str, np.ndarray] = {}
        self.joint_of: dict[str, str] = {}  # URDF child link -> joint name (fixed joints vanish in MuJoCo)
        self.links: list[str] = []  # URDF link names in file order (Kautham's link numbering)

    def add(self, vertices: np.ndarray, faces: np.ndarray | None) -> str:
        v = np.asarray(vertices, dtype=float)
        f = _hull_faces(v) if faces is None else np.asarray(faces)
        name = f"mjxplan_mesh{len(self.data)}.stl"
        self.data[name], self.verts[name], self.faces[name] = stl_bytes(v, f), v, np.asarray(f)
        return name


def _collision_elements(g: Geom, assets: _Assets, name: str):
    from lxml import etree

    col = etree.Element("collision", name=name)
    etree.SubElement(col, "origin", xyz=_fmt(g.pos), rpy=_fmt(_quat_rpy(g.quat)))
    geo = etree.SubElement(col, "geometry")
    if g.kind == "box":
        etree.SubElement(geo, "box", size=_fmt(2 * np.asarray(g.size[:3])))
    elif g.kind == "sphere":
        etree.SubElement(geo, "sphere", radius=_fmt(g.size[0]))
    elif g.kind == "cylinder":
        etree.SubElement(geo, "cylinder", radius=_fmt(g.size[0]), length=_fmt(2 * g.size[1]))
    else:  # ellipsoid, capsule, mesh: a mesh asset (URDF has no ellipsoid; capsules vary by parser)
        if g.kind == "mesh":
            v, f = g.vertices, g.faces
        else:
            v, f = inventor.primitive_mesh(g.kind, g.size)
        etree.SubElement(geo, "mesh", filename=assets.add(v, f))
    return col


def prepare_urdf(path: Path, roots, scale: float = 1.0, inertials: str = "geometric"):
    """A URDF rewritten for MuJoCo: (xml text, assets, robot name, collision geoms per link).

    Collision meshes are read here (one geom per shape) and referenced as
    in-memory STL assets; visuals are dropped; `scale` is applied; inertials
    are handled by `urdf_inertials.sanitize(mode=inertials)`.
    """
    from lxml import etree

    source = str(path)
    root = safe_parse_xml(path, what="URDF")
    if root.tag != "robot":
        raise UserError(f"{source}: expected a <robot> URDF root element, found <{root.tag}>")
    name = root.get("name") or path.stem
    assets = _Assets()
    base = path.parent
    for el in list(root):
        if el.tag == "mujoco":  # MuJoCo's URDF extension: keep our own compiler settings
            root.remove(el)
    from . import urdf_inertials

    urdf_inertials.sanitize(root, source, inertials)
    for link in root.findall("link"):
        lname = link.get("name")
        if not lname:
            raise UserError(f"{source}: line {link.sourceline}: <link> without a name")
        cols = link.findall("collision_checking")
        if cols:  # Kautham's collision model of a link: its <collision_checking> elements when it has any
            for c in link.findall("collision"):
                link.remove(c)
        else:
            cols = link.findall("collision")
        vis = link.findall("visual")
        if not cols:  # Kautham collides a link without collision model with its visual
            for v in vis:
                v.tag = "collision"
            cols = vis
        else:
            for v in vis:
                link.remove(v)
        k = 0
        for col in cols:
            origin = col.find("origin")
            T = rigid(scale * _floats(origin, "xyz", 3, [0, 0, 0], source),
                      _rpy_quat(_floats(origin, "rpy", 3, [0, 0, 0], source)))
            geo = col.find("geometry")
            shape = geo[0] if geo is not None and len(geo) else None
            if shape is None:
                raise UserError(f"{source}: line {col.sourceline}: <{col.tag}> of link {lname!r} has no geometry")
            tag = shape.tag
            S = np.diag([scale, scale, scale, 1.0])
            if tag == "box":
                geoms = [geom_from_affine("box", _floats(shape, "size", 3, None, source) / 2, T @ S)]
            elif tag == "sphere":
                geoms = [geom_from_affine("sphere", _floats(shape, "radius", 1, None, source), T @ S)]
            elif tag == "cylinder":
                r = _floats(shape, "radius", 1, None, source)[0]
                h = _floats(shape, "length", 1, None, source)[0]
                geoms = [geom_from_affine("cylinder", [r, h / 2], T @ S)]
            elif tag == "capsule":
                r = _floats(shape, "radius", 1, None, source)[0]
                h = _floats(shape, "length", 1, None, source)[0]
                geoms = [geom_from_affine("mesh", None, T @ S, vertices=inventor.primitive_mesh("capsule", [r, h / 2])[0])]
            elif tag == "mesh":
                ref = shape.get("filename")
                if not ref:
                    raise UserError(f"{source}: line {shape.sourceline}: <mesh> without a filename")
                file = resolve_ref(ref, base, roots, source, f"line {shape.sourceline}: <mesh filename={ref!r}>")
                ms = _floats(shape, "scale", 3, [1, 1, 1], source)
                S = np.diag([*(scale * ms), 1.0])
                geoms = []
                for g in load_geoms(file, source, roots):
                    M = T @ S @ rigid(g.pos, g.quat)
                    geoms.append(geom_from_affine(g.kind, g.size, M, vertices=g.vertices, faces=g.faces, rgba=g.rgba))
            else:
                raise UserError(f"{source}: line {shape.sourceline}: unknown URDF geometry <{tag}> in link {lname!r}")
            parent, idx = col.getparent(), col.getparent().index(col)
            parent.remove(col)
            for g in geoms:
                parent.insert(idx, _collision_elements(g, assets, f"{lname}_c{k}"))
                idx += 1
                k += 1
    assets.links = [link.get("name") for link in root.findall("link")]  # Kautham's link order: file order
    for joint in root.findall("joint"):
        child = joint.find("child")
        if child is not None and child.get("link"):
            assets.joint_of[child.get("link")] = joint.get("name") or f"{child.get('link')}_joint"
        origin = joint.find("origin")
        if origin is not None:  # written back parsed: numbers broken across lines are rejoined
            origin.set("xyz", _fmt(scale * _floats(origin, "xyz", 3, [0, 0, 0], source)))
            origin.set("rpy", _fmt(_floats(origin, "rpy", 3, [0, 0, 0], source)))
        axis = joint.find("axis")
        if axis is not None and axis.get("xyz") is not None:
            axis.set("xyz", _fmt(_floats(axis, "xyz", 3, None, source)))
        limit = joint.find("limit")
        if limit is not None:
            k = scale if joint.get("type") == "prismatic" else 1.0
            for a in ("lower", "upper", "effort", "velocity"):
                if limit.get(a) is not None:
                    lim = _floats(limit, a, 1, None, source, finite=a in ("lower", "upper"))  # no cap: inf
                    limit.set(a, _fmt((k if a in ("lower", "upper") else 1.0) * lim))
    return etree.tostring(root, encoding="unicode"), assets, name


# ---------------------------------------------------------------------------
# compiling

@dataclass(frozen=True)
class JointInfo:
    """A joint of a model: its name, the link it moves, type and Kautham's limits."""

    name: str
    link: str
    kind: str  # "hinge" | "slide"
    lower: float
    upper: float

    @property
    def movable(self) -> bool:
        return self.lower != self.upper


@dataclass(frozen=True)
class Model:
    """A model compiled by MuJoCo: collision geoms in the root frame, joints, MJCF."""

    name: str
    geoms: tuple[Geom, ...]
    joints: tuple[JointInfo, ...] = ()
    mjcf: str | None = None  # self-contained MJCF with every joint, when the model has joints
    source: str = ""
    assets: dict = field(default_factory=dict, repr=False)


def _spec_from_file(path: Path, roots, scale: float, inertials: str = "geometric"):
    kind = sniff(path)
    source = str(path)
    if kind == "urdf":
        xml, assets, name = prepare_urdf(path, roots, scale, inertials)
        try:
            spec = mujoco.MjSpec.from_string(xml, assets=assets.data)
        except Exception as e:
            raise UserError(f"{source}: MuJoCo cannot read this URDF: {str(e).splitlines()[0]}") from None
        return spec, assets, name
    if kind == "mjcf":
        if scale != 1.0:
            raise UserError(f"{source}: a scale other than 1 is only supported for URDF and mesh models")
        safe_parse_xml(path, what="MJCF")  # reject entities before MuJoCo reads it
        check_mjcf_files(path, roots, source)  # <include> and assets: inside the allowed folders, recursively
        try:
            spec = mujoco.MjSpec.from_file(str(path))
        except Exception as e:
            raise UserError(f"{source}: MuJoCo cannot read this MJCF: {str(e).splitlines()[0]}") from None
        assets = _Assets()
        meshdir = Path(spec.modelfiledir or path.parent) / (spec.meshdir or "")
        for mesh in spec.meshes:
            if mesh.file:
                file = resolve_ref(mesh.file, meshdir, roots, source, f"<mesh file={mesh.file!r}>")
                parts = _read_mesh(file) if sniff(file) == "mesh" else load_mesh(file)
                v = np.concatenate([p[0] for p in parts])
                mesh.uservert = v.ravel().tolist()
                mesh.file = ""
        return spec, assets, spec.modelname or path.stem
    # a bare mesh file: one rigid link
    geoms = [_scaled(g, scale) for g in load_geoms(path, source, roots)]
    return None, geoms, path.stem


def _scaled(g: Geom, scale: float) -> Geom:
    if scale == 1.0:
        return g
    M = np.diag([scale, scale, scale, 1.0]) @ rigid(g.pos, g.quat)
    return geom_from_affine(g.kind, g.size, M, vertices=g.vertices, faces=g.faces, rgba=g.rgba, name=g.name)


def _configure(spec: mujoco.MjSpec) -> None:
    spec.compiler.fusestatic = False  # keep every link a body (the root link carries geoms too)
    spec.compiler.discardvisual = False
    spec.compiler.boundmass = 1e-6  # links without <inertial> may still move
    spec.compiler.boundinertia = 1e-12
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_AUTO
    for mesh in spec.meshes:
        mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL  # thin or flat meshes have no volume


def _compile(spec, source: str) -> mujoco.MjModel:
    try:
        return spec.compile()
    except Exception as e:
        raise UserError(f"{source}: MuJoCo cannot compile this model: {str(e).splitlines()[0]}") from None


_KIND = {int(mujoco.mjtGeom.mjGEOM_BOX): "box", int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
         int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule", int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
         int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): "ellipsoid", int(mujoco.mjtGeom.mjGEOM_MESH): "mesh"}


def model_geoms(model: mujoco.MjModel, data: mujoco.MjData, source: str) -> list[Geom]:
    """Geoms of a compiled model posed in the world frame of `data` (after kinematics)."""
    out = []
    for gid in range(model.ngeom):
        t = int(model.geom_type[gid])
        if t not in _KIND:
            if t == int(mujoco.mjtGeom.mjGEOM_PLANE):
                raise UserError(f"{source}: plane geoms are not supported in robot and obstacle models")
            continue
        kind = _KIND[t]
        pos, mat = data.geom_xpos[gid].copy(), data.geom_xmat[gid].reshape(3, 3).copy()
        rgba = tuple(float(x) for x in model.geom_rgba[gid])
        name = model.geom(gid).name
        if kind == "mesh":
            mid = model.geom_dataid[gid]
            a, n = model.mesh_vertadr[mid], model.mesh_vertnum[mid]
            fa, fn = model.mesh_faceadr[mid], model.mesh_facenum[mid]
            v = model.mesh_vert[a:a + n].astype(float) @ mat.T + pos
            out.append(Geom("mesh", vertices=v, faces=model.mesh_face[fa:fa + fn].copy(), rgba=rgba, name=name))
        else:
            size = {"box": 3, "sphere": 1, "capsule": 2, "cylinder": 2, "ellipsoid": 3}[kind]
            out.append(Geom(kind, tuple(model.geom_size[gid][:size]), pos, mat_to_quat(mat), rgba=rgba, name=name))
    return out


def _joints(model: mujoco.MjModel, source: str, joint_of: dict | None = None) -> list[JointInfo]:
    """One entry per non-root link, in body order (Kautham's DOFs): moving joints and fixed links."""
    out = []
    top = {b for b in range(1, model.nbody) if model.body_parentid[b] == 0}
    for b in range(1, model.nbody):
        if b not in top and not model.body_jntnum[b]:
            link = model.body(b).name
            out.append((b, JointInfo((joint_of or {}).get(link, f"{link}_fixed"), link, "fixed", 0.0, 0.0)))
    hinge, slide = int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)
    for j in range(model.njnt):
        t = int(model.jnt_type[j])
        jname = model.joint(j).name
        if t not in (hinge, slide):
            raise UserError(f"{source}: joint {jname!r} is a free or ball joint; only revolute, continuous "
                            "and prismatic joints are supported")
        lo, hi = (float(x) for x in model.jnt_range[j])
        if not model.jnt_limited[j]:
            if t == hinge:
                lo, hi = -2 * np.pi, 2 * np.pi  # Kautham's range for continuous joints
            else:
                lo, hi = 0.0, 0.0
        out.append((int(model.jnt_bodyid[j]), JointInfo(jname, model.body(model.jnt_bodyid[j]).name,
                                                         "hinge" if t == hinge else "slide", lo, hi)))
    return [j for _, j in sorted(out, key=lambda bj: bj[0])]


def load_model(path, roots=None, scale: float = 1.0, joint_values: dict | None = None,
               inertials: str = "geometric") -> Model:
    """Compile a URDF, MJCF or mesh model; geoms at `joint_values` (others at 0).

    `inertials`: "geometric" ignores a URDF's inertial data, "physics" keeps the valid ones
    (see `urdf_inertials`)."""
    path = Path(path)
    roots = [path.parent] if roots is None else list(roots)
    source = str(path)
    if not path.is_file():
        raise UserError(f"{source}: model file not found")
    if not (scale > 0 and np.isfinite(scale)):
        raise UserError(f"{source}: model scale must be positive, got {scale}")
    spec, assets, name = _spec_from_file(path, roots, scale, inertials)
    if spec is None:  # a bare mesh
        return Model(name, tuple(assets), (), None, source)
    _configure(spec)
    model = _compile(spec, source)
    joints = _joints(model, source, getattr(assets, "joint_of", None))
    data = mujoco.MjData(model)
    for jn, v in (joint_values or {}).items():
        if any(j.name == jn and j.kind == "fixed" for j in joints):
            continue
        try:
            data.qpos[model.jnt_qposadr[model.joint(jn).id]] = v
        except KeyError:
            raise UserError(f"{source}: model has no joint {jn!r}") from None
    mujoco.mj_kinematics(model, data)
    geoms = model_geoms(model, data, source)
    if not geoms:
        raise UserError(f"{source}: the model has no collision geometry")
    mjcf = None
    if any(j.kind != "fixed" for j in joints):
        for mesh in spec.meshes:
            if mesh.file in assets.verts:
                # faces too: MuJoCo's writer rejects a vertex-only mesh whose compiled face normals it kept
                mesh.userface = assets.faces[mesh.file].astype(np.int32).ravel().tolist()
                mesh.uservert = assets.verts[mesh.file].ravel().tolist()
                mesh.file = ""
        if assets.links:
            from ..collision import link_rule

            link_rule.record(spec, [assets.links])  # self-collision follows Kautham's link rule
        try:
            mjcf = spec.to_xml()
        except Exception as e:
            raise UserError(f"{source}: MuJoCo cannot write this model as MJCF: {str(e).splitlines()[0]}") from None
    return Model(name, tuple(geoms), tuple(joints), mjcf, source, assets.data if assets else {})


def freeze_joints(mjcf: str, values: dict[str, float]) -> str:
    """The MJCF with the named joints removed, their bodies fixed at the given values."""
    if not values:
        return mjcf
    spec = mujoco.MjSpec.from_string(mjcf)
    for jname, v in values.items():
        j = spec.joint(jname)
        if j is None:
            raise ValueError(f"model has no joint {jname!r}")
        body = j.parent
        R = quat_to_mat(body.quat)
        axis = np.asarray(j.axis, dtype=float)
        axis = axis / np.linalg.norm(axis)
        if j.type == mujoco.mjtJoint.mjJNT_HINGE:
            q = inventor.axis_angle_quat(axis, v)
            p = np.asarray(j.pos, dtype=float)
            body.pos = (np.asarray(body.pos) + R @ (p - quat_to_mat(q) @ p)).tolist()
            out = np.zeros(4)
            mujoco.mju_mulQuat(out, np.asarray(body.quat, dtype=float), q)
            body.quat = out.tolist()
        else:
            body.pos = (np.asarray(body.pos) + R @ (axis * v)).tolist()
        spec.delete(j)
    spec.compile()
    return spec.to_xml()


# ---------------------------------------------------------------------------
# robots and obstacles

def robot_from_urdf(path, mobile: str = "fixed", joints=None, scale: float = 1.0, roots=None,
                    base_pos=(0.0, 0.0, 0.0), base_quat=IDENTITY, name: str | None = None,
                    joint_values: dict | None = None, self_collision: bool | None = None) -> Robot:
    """A `Robot` from a URDF (or MJCF / mesh) file.

    A mobile robot (R2, R3, SE2, SE3) is rigid: all its links become geoms of
    one body, posed at `joint_values`. A fixed-base robot keeps its joints:
    `joints` names the planned ones (default: every movable joint); the
    others are frozen at `joint_values` (default 0) in the MJCF.
    """
    model = load_model(path, roots, scale, joint_values)
    rname = name or model.name
    moving = [j for j in model.joints if j.kind != "fixed"]
    if mobile != "fixed" or not moving:
        if mobile == "fixed" and joints:
            raise UserError(f"{path}: the model has no joints to plan")
        return Robot(rname, geoms=model.geoms, mobile=mobile, base_pos=base_pos, base_quat=base_quat)
    known = {j.name: j for j in moving}
    planned = tuple(joints) if joints is not None else tuple(j.name for j in moving if j.movable)
    for j in planned:
        if j not in known:
            raise UserError(f"{path}: the model has no joint {j!r}; its joints: {', '.join(known)}")
    fixed = {j.name: float((joint_values or {}).get(j.name, 0.0)) for j in moving if j.name not in planned}
    mjcf = freeze_joints(model.mjcf, fixed)
    sc = len(planned) > 1 if self_collision is None else self_collision
    return Robot(rname, mjcf=mjcf, mobile="fixed", joints=planned, base_pos=base_pos, base_quat=base_quat,
                 self_collision=sc)


def obstacle_from_file(path, name: str | None = None, pos=(0.0, 0.0, 0.0), quat=IDENTITY, scale: float = 1.0,
                       roots=None, movable: bool = False, joint_values: dict | None = None,
                       active: bool = True) -> Obstacle:
    """An `Obstacle` (rigid, at pos/quat) from a URDF, MJCF or mesh file."""
    model = load_model(path, roots, scale, joint_values)
    return Obstacle(name or model.name, model.geoms, pos=pos, quat=quat, movable=movable, active=active)
