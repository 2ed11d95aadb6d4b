"""Open Inventor 2.1, VRML 1.0 and VRML 2.0 ASCII reader and Inventor writer, for Kautham's models.

Kautham describes most robots and obstacles as Inventor scene graphs (read
through Coin, which also reads VRML). The reader walks the graph with
Inventor's semantics (transforms post-multiply the current matrix,
``Separator`` scopes the state, ``DEF``/``USE`` share nodes) and returns one
`Geom` per shape node, posed in the file's frame:

  Cube {width height depth}      -> box (half sizes), or a mesh under shear
  Sphere {radius}                -> sphere (ellipsoid under non-uniform scale)
  Cylinder {radius height}       -> cylinder (Inventor's axis is +y, MuJoCo's +z)
  Cone {bottomRadius height}     -> convex mesh
  Coordinate3 + IndexedFaceSet   -> one mesh per face set (coordIndex, -1 ends a face); also
                                    FaceSet, the triangle-strip sets and a shape's vertexProperty
  File {name} / WWWInline {name} -> the named file's shapes, in the current state

VRML 2.0 (``#VRML V2.0 utf8``) nests the same shapes as fields: ``Transform``
and the other grouping nodes scope their ``children``, ``Shape`` pairs an
``appearance`` with a ``geometry`` (``Box {size}``, ``IndexedFaceSet`` with its
``coord``), ``Inline {url}`` reads a file. Coin's VRML nodes inside an Inventor
file (``VRMLTransform``, ``VRMLCylinder``, ...) are read with VRML 2.0's rules.

Appearance nodes set the colour (Material diffuseColor/transparency,
BaseColor); lights, cameras, hints, normals, textures, lines, text, sensors and
interpolators are ignored (they have no volume); any other node is an error
naming the file, so that a model is never silently half read. A file is
recognised by its header, whatever its extension; text that is not UTF-8 is
read as Latin-1.

`dumps(geoms)` writes geoms back as an Inventor file that `parse` reads to
the same shapes (floats written with `repr`, so the round trip is exact).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import UserError
from ..rotations import axis_angle_quat, mat_to_quat, quat_axis_angle, quat_to_mat  # noqa: F401 (re-exported)
from ..scene import IDENTITY, Geom
from .mjcf_guard import check_inside
from .scene_graph import Node, Parser

HEADERS = ("#Inventor V2", "#VRML V1.0", "#VRML V2.0")
# Nodes without volume or without effect on collision geometry.
IGNORED = {
    "Info", "Label", "ShapeHints", "DrawStyle", "Complexity", "Normal", "NormalBinding", "MaterialBinding",
    "TextureCoordinate2", "TextureCoordinateBinding", "TextureCoordinateDefault", "Texture2", "Texture2Transform",
    "LightModel", "DirectionalLight", "PointLight", "SpotLight", "PerspectiveCamera", "OrthographicCamera",
    "Font", "Environment", "PickStyle", "IndexedLineSet", "LineSet", "PointSet", "AsciiText", "Text2", "Text3",
    "Callback", "EventCallback", "Background", "NavigationInfo", "Viewpoint", "FontStyle",
}
# VRML 2.0's own nodes (read by `_walk_vrml2`); its Material and shapes are Inventor's (`SHARED`).
VRML2_GROUPS = {"Transform", "Group", "Anchor", "Billboard", "Collision", "Switch", "LOD"}
VRML2_IGNORED = {
    "WorldInfo", "Viewpoint", "NavigationInfo", "Background", "Fog", "DirectionalLight", "PointLight", "SpotLight",
    "Sound", "AudioClip", "TimeSensor", "TouchSensor", "PlaneSensor", "SphereSensor", "CylinderSensor",
    "ProximitySensor", "VisibilitySensor", "ColorInterpolator", "CoordinateInterpolator", "NormalInterpolator",
    "OrientationInterpolator", "PositionInterpolator", "ScalarInterpolator", "Script", "IndexedLineSet", "PointSet",
    "Text", "FontStyle", "Color", "Normal", "TextureCoordinate", "ImageTexture", "PixelTexture", "MovieTexture",
    "TextureTransform",
}
SHARED = {"Material", "Cylinder", "Sphere", "Cone", "IndexedFaceSet"}
GROUPS = {"Separator", "Group", "TransformSeparator", "Switch", "LOD", "LevelOfDetail", "WWWAnchor",
          "Selection", "Annotation"}
UNITS = {"METERS": 1.0, "CENTIMETERS": 1e-2, "MILLIMETERS": 1e-3, "MICROMETERS": 1e-6, "MICRONS": 1e-6,
         "NANOMETERS": 1e-9, "ANGSTROMS": 1e-10, "KILOMETERS": 1e3, "FEET": 0.3048, "INCHES": 0.0254,
         "POINTS": 0.0254 / 72, "YARDS": 0.9144, "MILES": 1609.344, "NAUTICAL_MILES": 1852.0}


# ---------------------------------------------------------------------------
# small rigid-transform helpers (wxyz quaternions, 4x4 column-vector matrices)
# (quaternion functions live in mjxplan.rotations)


def rigid(pos=(0, 0, 0), quat=IDENTITY) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = quat_to_mat(quat)
    m[:3, 3] = pos
    return m


def _translate(t) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = t
    return m


def _scale(s) -> np.ndarray:
    return np.diag([*np.broadcast_to(np.asarray(s, dtype=float), (3,)), 1.0])


_Y_TO_Z = rigid(quat=axis_angle_quat([1, 0, 0], -np.pi / 2))  # maps +z onto +y


def geom_from_affine(kind: str, size, M: np.ndarray, *, vertices=None, faces=None, rgba=None,
                     name: str = "") -> Geom:
    """The shape `kind`/`size` (canonical frame) after the affine map M.

    Rotations, translations and per-axis scales keep primitives primitive;
    shear, reflections or a non-uniform radial scale turn them into meshes.
    """
    L, t = np.asarray(M[:3, :3], dtype=float), np.asarray(M[:3, 3], dtype=float)
    s = np.linalg.norm(L, axis=0)
    kw = dict(rgba=rgba, name=name)
    if kind == "mesh":
        v = np.asarray(vertices, dtype=float) @ L.T + t
        return Geom("mesh", (0, 0, 0), vertices=v, faces=faces, **kw)
    size = np.asarray(size, dtype=float)
    similar = (np.all(s > 0) and np.linalg.det(L) > 0
               and np.allclose(L.T @ L, np.diag(s ** 2), atol=1e-9 * max(s.max() ** 2, 1e-300)))
    if similar:
        quat = mat_to_quat(L / s)
        if kind == "box":
            return Geom("box", tuple(size[:3] * s), t, quat, **kw)
        if kind in ("sphere", "ellipsoid"):
            radii = size[:3] * s if kind == "ellipsoid" else size[0] * s
            if np.allclose(radii, radii[0], rtol=1e-12):
                return Geom("sphere", (radii[0],), t, quat, **kw)
            return Geom("ellipsoid", tuple(radii), t, quat, **kw)
        if kind == "cylinder" and np.isclose(s[0], s[1], rtol=1e-12):
            return Geom("cylinder", (size[0] * s[0], size[1] * s[2]), t, quat, **kw)
    v, f = primitive_mesh(kind, size)
    return Geom("mesh", (0, 0, 0), vertices=v @ L.T + t, faces=f, **kw)


def primitive_mesh(kind: str, size) -> tuple[np.ndarray, np.ndarray]:
    """Triangle mesh of a primitive in its canonical MuJoCo frame.

    Made at unit size and scaled: trimesh drops the faces of a sub-millimetre shape as degenerate."""
    import trimesh

    size = np.asarray(size, dtype=float)
    if kind == "box":
        m = trimesh.creation.box(extents=(2.0, 2.0, 2.0))
        m.apply_scale(size[:3])
    elif kind in ("sphere", "ellipsoid"):
        m = trimesh.creation.icosphere(subdivisions=2)
        m.apply_scale(size[0] if kind == "sphere" else size[:3])
    elif kind == "cylinder":
        m = trimesh.creation.cylinder(radius=1.0, height=2.0, sections=24)
        m.apply_scale((size[0], size[0], size[1]))
    elif kind == "capsule" and size[0] > 0:
        m = trimesh.creation.capsule(radius=1.0, height=2 * size[1] / size[0], count=[12, 12])
        m.apply_scale(size[0])
    elif kind == "capsule":
        m = trimesh.creation.capsule(radius=size[0], height=2 * size[1], count=[12, 12])
    else:
        raise ValueError(f"no mesh for a {kind} geom")
    return np.asarray(m.vertices, dtype=float), np.asarray(m.faces, dtype=np.int64)


# ---------------------------------------------------------------------------
# reading


def read_text(path) -> str:
    """File text as UTF-8, or Latin-1 where it is not valid UTF-8."""
    try:
        data = Path(path).read_bytes()
    except OSError as e:
        raise UserError(f"{path}: cannot read model file: {e.strerror or e}") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return data.decode("latin-1")


def is_inventor(path) -> bool:
    """True when the file starts with an Inventor 2.x, VRML 1.0 or VRML 2.0 header."""
    try:
        with open(path, "rb") as f:
            head = f.read(64).lstrip(b"\xef\xbb\xbf")
    except OSError:
        return False
    return any(head.startswith(h.encode()) for h in HEADERS)


def _floats(node: Node, field: str, n: int | None, default, source: str) -> np.ndarray:
    if field not in node.fields:
        return np.asarray(default, dtype=float)
    vals = node.fields[field]
    try:
        arr = np.array([float(int(v, 16)) if v.lower().startswith("0x") else float(v) for v in vals])
    except ValueError:
        raise UserError(f"{source}: line {node.line}: {node.type}.{field} must be numbers, got {' '.join(vals)!r}") from None
    if n is not None and len(arr) < n:
        raise UserError(f"{source}: line {node.line}: {node.type}.{field} needs {n} numbers, got {len(arr)}")
    if not np.all(np.isfinite(arr)):
        raise UserError(f"{source}: line {node.line}: {node.type}.{field} holds a number that is not finite")
    return arr


def _points(node: Node, field: str, source: str) -> np.ndarray:
    pts = _floats(node, field, None, [], source)
    if len(pts) % 3:
        raise UserError(f"{source}: line {node.line}: {node.type}.{field} needs x y z triples")
    return pts.reshape(-1, 3)


class _State:
    __slots__ = ("M", "rgba", "coords")

    def __init__(self, M, rgba, coords):
        self.M, self.rgba, self.coords = M, rgba, coords

    def copy(self) -> "_State":
        return _State(self.M.copy(), self.rgba, self.coords)


class _File:
    """What the walk knows of the file it is in: its name, dialect, folder and the files that include it."""
    __slots__ = ("source", "vrml2", "folder", "including", "roots")

    def __init__(self, source: str, vrml2: bool, folder: Path | None, including: tuple, roots: list):
        self.source, self.vrml2, self.folder, self.including, self.roots = source, vrml2, folder, including, roots


def _faces_from_index(idx: np.ndarray, nverts: int, node: Node, source: str) -> list[list[int]]:
    faces, cur = [], []
    for k in idx.astype(np.int64):
        if k < 0:
            if len(cur) >= 3:
                faces.append(cur)
            cur = []
        else:
            if k >= nverts:
                raise UserError(f"{source}: line {node.line}: {node.type}.coordIndex {k} is out of range "
                                f"(the coordinates have {nverts} points)")
            cur.append(int(k))
    if len(cur) >= 3:
        faces.append(cur)
    return faces


def _strip_triangles(strips: list[list[int]]) -> list[list[int]]:
    return [[s[j], s[j + 1], s[j + 2]] if j % 2 == 0 else [s[j + 1], s[j], s[j + 2]]
            for s in strips for j in range(len(s) - 2)]


def _mesh_geom(points: np.ndarray, polys: list[list[int]], st: _State, name: str):
    if not polys:
        return None
    used = sorted({k for p in polys for k in p})
    remap = {k: i for i, k in enumerate(used)}
    tris = [[remap[p[0]], remap[p[j]], remap[p[j + 1]]] for p in polys for j in range(1, len(p) - 1)]
    v = points[used]
    if len(v) < 3:
        return None
    v = thicken(v)
    return geom_from_affine("mesh", None, st.M, vertices=v, faces=np.array(tris) if len(v) == len(used) else None,
                            rgba=st.rgba, name=name)


def thicken(v: np.ndarray) -> np.ndarray:
    """Give a flat point set a little thickness so that it has a convex volume.

    Kautham collides surfaces; MuJoCo needs convex solids. A planar face set
    (a wall drawn as one polygon, say) gets a twin 0.1 % of its size away; a
    line of points (a sliver triangle) or one point gets twins across it.
    """
    c = v - v.mean(0)
    _, s, vt = np.linalg.svd(c, full_matrices=False)
    tol = 1e-5 * max(s[0], 1e-300)  # MuJoCo keeps mesh vertices in float32: thinner is flat to its hull
    if len(v) >= 4 and s[-1] > tol:
        return v
    extent = float(np.ptp(v, axis=0).max()) or 1.0
    if len(s) == 3 and s[1] > tol:  # a plane: one twin along its normal
        return np.concatenate([v, v + 1e-3 * extent * vt[-1]])
    _, _, across = np.linalg.svd(np.vstack([c, np.zeros((3, 3))]))
    return np.concatenate([v] + [v + 1e-3 * extent * d for d in (across[1:] if s[0] > 1e-300 else across)])


def _roots(text: str, source: str) -> tuple[list[Node], bool]:
    head = text.lstrip("\ufeff").lstrip()
    if not any(head.startswith(h) for h in HEADERS):
        if head.startswith("#VRML"):
            raise UserError(f"{source}: unsupported VRML version {head.split(chr(10), 1)[0]!r} (VRML 1.0 and 2.0 are read)")
        raise UserError(f"{source}: not an Inventor file (expected a '#Inventor V2.1 ascii' header)")
    if head.split("\n", 1)[0].split()[-1:] == ["binary"]:
        raise UserError(f"{source}: binary Inventor files are not supported (save it as ASCII)")
    return Parser(text, source).parse_file(), head.startswith("#VRML V2")


def parse(text: str, source: str = "<inventor>", folder=None) -> list[Geom]:
    """Shapes of an Inventor 2.1 / VRML 1.0 / VRML 2.0 ASCII scene graph, in the file's frame.

    `folder` resolves the files that ``File``, ``WWWInline`` and ``Inline`` nodes name (inside it only)."""
    folder = None if folder is None else Path(folder)
    return _parse(text, source, folder, (), [folder] if folder is not None else [])


def _parse(text: str, source: str, folder: Path | None, including: tuple, allowed) -> list[Geom]:
    roots, vrml2 = _roots(text, source)
    here = _File(source, vrml2, folder, including, list(allowed))
    out: list[Geom] = []
    st = _State(np.eye(4), None, np.zeros((0, 3)))
    for root in roots:
        _walk(root, st, out, here, set())
    return out


def load(path, roots=None) -> list[Geom]:
    """Shapes of an Inventor or VRML file on disk (see `parse`); its includes must lie inside `roots`
    (default: the file's own folder)."""
    path = Path(path)
    return _parse(read_text(path), str(path), path.parent, (path.resolve(),), roots or [path.parent])


MAX_INCLUDES = 16  # nested File/Inline levels


def _include(refs: list[str], node: Node, st: _State, out: list[Geom], here: _File) -> None:
    """Walk the file that a File / WWWInline / Inline node names, in the current state."""
    where = f"{here.source}: line {node.line}: {node.type}"
    refs = [r.strip('"') for r in refs if r.strip('"')]
    if not refs:
        raise UserError(f"{where} names no file")
    if here.folder is None:
        raise UserError(f"{where} names {refs[0]!r}; read the model from its file so that the name can be resolved")
    names = [r[len("file://"):] if r.startswith("file://") else r for r in refs if "://" not in r or r.startswith("file://")]
    if not names:
        raise UserError(f"{where} names {refs[0]!r}: only local files are read")
    # a model names files inside the allowed folders only (its own folder, or the problem's model roots)
    found = [check_inside(here.folder / n, here.roots, here.source, f"line {node.line}: {node.type} {n!r}") for n in names]
    path = next((p for p in found if p.is_file()), None)
    if path is None:
        raise UserError(f"{where} names {names[0]!r}, which is not a file beside {here.source}")
    if path in here.including or len(here.including) >= MAX_INCLUDES:
        raise UserError(f"{where}: {path.name} includes itself, or files nest deeper than {MAX_INCLUDES} levels")
    roots, vrml2 = _roots(read_text(path), str(path))
    there = _File(str(path), vrml2, path.parent, here.including + (path,), here.roots)
    for root in roots:
        _walk(root, st, out, there, set())


def _material(node: Node, st: _State, source: str) -> None:
    if node.type == "BaseColor":
        col, alpha = _floats(node, "rgb", None, [0.8, 0.8, 0.8], source), 1.0
    else:
        col = _floats(node, "diffuseColor", None, [0.8, 0.8, 0.8], source)
        alpha = 1.0 - float(_floats(node, "transparency", None, [0.0], source)[:1].sum())
    if len(col) >= 3:
        st.rgba = (float(col[0]), float(col[1]), float(col[2]), float(np.clip(alpha, 0.0, 1.0)))


def _linked(node: Node, field: str) -> Node | None:
    nodes = node.links.get(field) or []
    return nodes[0] if nodes else None


def _coords(node: Node, st: _State, source: str) -> np.ndarray:
    """A vertex shape's points: its own vertexProperty (Inventor) or coord (VRML 2.0) node, else the state's."""
    for field, points in (("vertexProperty", "vertex"), ("coord", "point")):
        if (c := _linked(node, field)) is not None:
            return _points(c, points, source)
    return st.coords


def _transform(f, scale_field: str) -> np.ndarray:
    """T C R SR S SR^-1 C^-1: Inventor's Transform and VRML 2.0's, which differ in the scale's field name."""
    r, so = f("rotation", 4, [0, 0, 1, 0]), f("scaleOrientation", 4, [0, 0, 1, 0])
    C, SO = _translate(f("center", 3, [0, 0, 0])[:3]), rigid(quat=axis_angle_quat(so[:3], so[3]))
    return (_translate(f("translation", 3, [0, 0, 0])[:3]) @ C @ rigid(quat=axis_angle_quat(r[:3], r[3])) @ SO
            @ _scale(f(scale_field, 3, [1, 1, 1])[:3]) @ np.linalg.inv(SO) @ np.linalg.inv(C))


def _walk_vrml2(t: str, node: Node, st: _State, out: list[Geom], here: _File, stack: set) -> None:
    """A VRML 2.0 node (or Coin's VRML-prefixed one inside an Inventor file): its children are fields."""
    source = here.source
    f = lambda field, n, default: _floats(node, field, n, default, source)  # noqa: E731
    if node.children and t not in VRML2_GROUPS:  # a node written where a field's name belongs: never drop it
        raise UserError(f"{source}: line {node.line}: {node.type} holds a {node.children[0].type} node outside a "
                        f"field (VRML 2.0 names it, e.g. geometry {node.children[0].type} {{...}})")
    if t in VRML2_GROUPS:
        kids = node.links.get("children", []) + node.children  # Coin may write a group's children inline
        if t == "Switch":
            which, choice = int(f("whichChoice", 1, [-1])[0]), node.links.get("choice", [])
            kids = [choice[which]] if 0 <= which < len(choice) else []
        elif t == "LOD":
            kids = node.links.get("level", [])[:1]  # the most detailed level
        inner = st.copy()
        if t == "Transform":
            inner.M = inner.M @ _transform(f, "scale")
        for c in kids:
            _walk(c, inner, out, here, stack)
    elif t == "Shape":
        inner = st.copy()
        if (app := _linked(node, "appearance")) is not None:
            _walk(app, inner, out, here, stack)
        if (geo := _linked(node, "geometry")) is not None:
            _walk(geo, inner, out, here, stack)
    elif t == "Appearance":
        if (mat := _linked(node, "material")) is not None:
            _material(mat, st, source)
    elif t == "Coordinate":
        st.coords = _points(node, "point", source)
    elif t == "Box":
        size = f("size", 3, [2, 2, 2])[:3] / 2
        if min(size) <= 0:
            raise UserError(f"{source}: line {node.line}: Box sizes must be positive")
        out.append(geom_from_affine("box", size, st.M, rgba=st.rgba, name=f"Box{len(out)}"))
    elif t == "Inline":
        _include(node.fields.get("url", []), node, st.copy(), out, here)
    elif t not in VRML2_IGNORED:
        raise UserError(f"{source}: line {node.line}: unsupported VRML 2.0 node {node.type!r}")


def _walk(node: Node, st: _State, out: list[Geom], here: _File, stack: set) -> None:
    t, source = node.type, here.source
    if id(node) in stack:
        raise UserError(f"{source}: line {node.line}: {t} node contains itself")
    stack.add(id(node))
    try:
        coin = t.startswith("VRML") and len(t) > 4  # Coin's VRML 2.0 nodes in an Inventor file
        own = t[4:] if coin else t
        if (coin or here.vrml2) and own not in SHARED:
            _walk_vrml2(own, node, st, out, here, stack)
        else:
            _walk_shared(own, node, st, out, here, stack)
    finally:
        stack.discard(id(node))


def _walk_shared(t: str, node: Node, st: _State, out: list[Geom], here: _File, stack: set) -> None:
    """Inventor's and VRML 1.0's nodes, and the shapes and materials VRML 2.0 shares with them."""
    source = here.source
    f = lambda field, n, default: _floats(node, field, n, default, source)  # noqa: E731
    name = f"{t}{len(out)}"
    if t in GROUPS:
        children = node.children
        if t == "Switch":
            which = int(f("whichChild", 1, [-1])[0])
            children = node.children if which == -3 else ([node.children[which]] if 0 <= which < len(node.children) else [])
        elif t in ("LOD", "LevelOfDetail") and children:
            children = children[:1]  # the most detailed level
        inner = st.copy() if t in ("Separator", "TransformSeparator", "LOD", "LevelOfDetail", "Selection") else st
        for c in children:
            _walk(c, inner, out, here, stack)
        if t == "TransformSeparator":  # scopes only the transform
            st.rgba, st.coords = inner.rgba, inner.coords
    elif t in ("File", "WWWInline"):  # Inventor's SoFile reads its children from the file and scopes nothing
        _include(node.fields.get("name", []), node, st, out, here)
    elif t == "Translation":
        st.M = st.M @ _translate(f("translation", 3, [0, 0, 0])[:3])
    elif t == "Rotation":
        r = f("rotation", 4, [0, 0, 1, 0])
        st.M = st.M @ rigid(quat=axis_angle_quat(r[:3], r[3]))
    elif t == "RotationXYZ":
        axis = {"X": [1, 0, 0], "Y": [0, 1, 0], "Z": [0, 0, 1]}.get((node.fields.get("axis") or ["X"])[0])
        if axis is None:
            raise UserError(f"{source}: line {node.line}: RotationXYZ.axis must be X, Y or Z")
        st.M = st.M @ rigid(quat=axis_angle_quat(axis, f("angle", 1, [0])[0]))
    elif t == "Scale":
        st.M = st.M @ _scale(f("scaleFactor", 3, [1, 1, 1])[:3])
    elif t == "Units":
        u = (node.fields.get("units") or ["METERS"])[0]
        if u not in UNITS:
            raise UserError(f"{source}: line {node.line}: unknown Units.units {u!r}")
        st.M = st.M @ _scale(UNITS[u])
    elif t == "Transform":
        st.M = st.M @ _transform(f, "scaleFactor")
    elif t == "MatrixTransform":
        m = f("matrix", 16, np.eye(4).ravel())
        st.M = st.M @ m[:16].reshape(4, 4).T  # Inventor matrices act on row vectors
    elif t == "ResetTransform":
        st.M = np.eye(4)
    elif t in ("Material", "BaseColor"):
        _material(node, st, source)
    elif t == "Coordinate3":
        st.coords = _points(node, "point", source)
    elif t == "VertexProperty":  # as a property node it sets the coordinates, as Coordinate3 does
        st.coords = _points(node, "vertex", source)
    elif t == "Cube":
        size = [f("width", 1, [2])[0] / 2, f("height", 1, [2])[0] / 2, f("depth", 1, [2])[0] / 2]
        if min(size) <= 0:
            raise UserError(f"{source}: line {node.line}: Cube sizes must be positive")
        out.append(geom_from_affine("box", size, st.M, rgba=st.rgba, name=name))
    elif t == "Sphere":
        r = f("radius", 1, [1])[0]
        if r <= 0:
            raise UserError(f"{source}: line {node.line}: Sphere.radius must be positive")
        out.append(geom_from_affine("sphere", [r], st.M, rgba=st.rgba, name=name))
    elif t == "Cylinder":
        r, h = f("radius", 1, [1])[0], f("height", 1, [2])[0]
        if r <= 0 or h <= 0:
            raise UserError(f"{source}: line {node.line}: Cylinder radius and height must be positive")
        out.append(geom_from_affine("cylinder", [r, h / 2], st.M @ _Y_TO_Z, rgba=st.rgba, name=name))
    elif t == "Cone":
        import trimesh

        r, h = f("bottomRadius", 1, [1])[0], f("height", 1, [2])[0]
        if r <= 0 or h <= 0:
            raise UserError(f"{source}: line {node.line}: Cone bottomRadius and height must be positive")
        m = trimesh.creation.cone(radius=r, height=h, sections=24)  # base at z=0, apex at z=h
        v = np.asarray(m.vertices) - [0, 0, h / 2]
        out.append(geom_from_affine("mesh", None, st.M @ _Y_TO_Z, vertices=v, faces=m.faces, rgba=st.rgba, name=name))
    elif t in ("IndexedFaceSet", "IndexedTriangleStripSet"):
        pts = _coords(node, st, source)
        polys = _faces_from_index(f("coordIndex", None, []), len(pts), node, source)
        g = _mesh_geom(pts, _strip_triangles(polys) if t == "IndexedTriangleStripSet" else polys, st, name)
        if g is not None:
            out.append(g)
    elif t in ("FaceSet", "TriangleStripSet"):
        pts = _coords(node, st, source)
        counts = f("numVertices", None, [])
        start = int(f("startIndex", 1, [0])[0])
        polys, k = [], start
        for c in counts.astype(int):
            if c < 0:  # -1 means "all remaining"
                c = len(pts) - k
            if k + c > len(pts):
                raise UserError(f"{source}: line {node.line}: {t}.numVertices exceeds the coordinates' points")
            polys.append(list(range(k, k + c)))
            k += c
        g = _mesh_geom(pts, _strip_triangles(polys) if t == "TriangleStripSet" else polys, st, name)
        if g is not None:
            out.append(g)
    elif t in IGNORED:
        pass
    else:
        raise UserError(f"{source}: line {node.line}: unsupported Inventor node {node.type!r}")


# ---------------------------------------------------------------------------
# writing

def _r(x) -> str:
    return repr(float(x))


def _pose_lines(pos, quat, ind: str) -> list[str]:
    lines = []
    if any(v != 0 for v in pos):
        lines.append(f"{ind}Translation {{ translation {' '.join(_r(v) for v in pos)} }}")
    axis, angle = quat_axis_angle(quat)
    if angle != 0:
        lines.append(f"{ind}Rotation {{ rotation {' '.join(_r(v) for v in axis)} {_r(angle)} }}")
    return lines


def dumps(geoms) -> str:
    """An Inventor 2.1 ASCII file holding `geoms`, one Separator each."""
    from scipy.spatial import ConvexHull, QhullError

    lines = ["#Inventor V2.1 ascii", "", "Separator {"]
    for g in geoms:
        ind = "    "
        lines.append("  Separator {")
        if g.rgba is not None:
            r, gr, b, a = g.rgba
            lines.append(f"{ind}Material {{ diffuseColor {_r(r)} {_r(gr)} {_r(b)} transparency {_r(1 - a)} }}")
        lines += _pose_lines(g.pos, g.quat, ind)
        s = g.size
        if g.kind == "box":
            lines.append(f"{ind}Cube {{ width {_r(2 * s[0])} height {_r(2 * s[1])} depth {_r(2 * s[2])} }}")
        elif g.kind == "sphere":
            lines.append(f"{ind}Sphere {{ radius {_r(s[0])} }}")
        elif g.kind == "ellipsoid":
            lines.append(f"{ind}Scale {{ scaleFactor {_r(s[0])} {_r(s[1])} {_r(s[2])} }}")
            lines.append(f"{ind}Sphere {{ radius 1.0 }}")
        elif g.kind == "cylinder":
            lines.append(f"{ind}Rotation {{ rotation 1.0 0.0 0.0 {_r(np.pi / 2)} }}")
            lines.append(f"{ind}Cylinder {{ radius {_r(s[0])} height {_r(2 * s[1])} }}")
        elif g.kind in ("mesh", "capsule"):
            if g.kind == "capsule":
                v, fc = primitive_mesh("capsule", s)
            else:  # its hull, which is what collides: read back, one face set is one part, as written
                try:
                    hull = ConvexHull(g.vertices)
                except QhullError:  # a flat point set: qhull's joggle still gives its outline's faces
                    hull = ConvexHull(g.vertices, qhull_options="QJ")
                keep = np.sort(hull.vertices)
                v = g.vertices[keep]
                fc = np.searchsorted(keep, hull.simplices)
            pts = ",\n".join(f"{ind}    {_r(a)} {_r(b)} {_r(c)}" for a, b, c in v)
            idx = ",\n".join(f"{ind}    {int(a)}, {int(b)}, {int(c)}, -1" for a, b, c in fc)
            lines += [f"{ind}Coordinate3 {{ point [", pts, f"{ind}] }}",
                      f"{ind}IndexedFaceSet {{ coordIndex [", idx, f"{ind}] }}"]
        else:
            raise UserError(f"a {g.kind} geom cannot be written to an Inventor file")
        lines.append("  }")
    lines.append("}")
    return "\n".join(lines) + "\n"
