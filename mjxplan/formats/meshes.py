"""Mesh files (STL, OBJ, COLLADA through trimesh; Open Inventor through ours) read into triangle meshes and geoms."""
from __future__ import annotations

import io
import logging
import re
import struct
from pathlib import Path

import numpy as np

from ..errors import UserError
from ..scene import Geom
from . import inventor, mesh_cells
from .inventor import quat_to_mat
from .safe_xml import safe_parse_xml

log = logging.getLogger("mjxplan")

MESH_SUFFIXES = (".stl", ".obj", ".dae", ".ply", ".off", ".glb", ".gltf")
MAX_SPLIT = 256  # a mesh with more connected parts than this is kept whole (a visual model, not a shape set)


def load_geoms(path, source: str | None = None, roots=None) -> list[Geom]:
    """Shapes of a mesh file in the file's frame: Inventor primitives kept, other formats as meshes; each
    connected part of a mesh (an Inventor face set's too) is a shape of its own, since its hull collides."""
    path = Path(path)
    kind = sniff(path)
    if kind == "inventor":
        geoms = [part for g in inventor.load(path, roots) for part in _face_set_parts(g, path)]
    elif kind == "mesh":
        geoms = [_part(v, f, name=f"{path.stem}{i}") for i, (v, f) in enumerate(_read_mesh(path))]
    else:
        raise UserError(f"{source or path}: {path.name} is a {kind.upper()} model, not a mesh")
    if not geoms:
        raise UserError(f"{source or path}: {path.name} holds no shapes")
    return geoms


def _face_set_parts(g: Geom, path: Path) -> list[Geom]:
    """An Inventor face set split as the other formats' meshes are (`_split_parts`).

    Kautham collides a face set's triangles; one hull over its parts (an F16's wings and tail drawn in
    one IndexedFaceSet) would fill the space between them.
    """
    if g.kind != "mesh" or g.faces is None or len(g.faces) < 2:
        return [g]
    import trimesh

    parts = _split_parts(trimesh.Trimesh(g.vertices, g.faces, process=False), path)
    if len(parts) == 1:
        return [g]
    return _outside_hulls([_part(v, f, pos=g.pos, quat=g.quat, rgba=g.rgba, name=f"{g.name}_{i}")
                           for i, (v, f) in enumerate(parts)])


def _part(v: np.ndarray, f: np.ndarray, **kw) -> Geom:
    """The mesh geom of one part; a flat one (one triangle, one polygon) thickened to a thin solid."""
    t = inventor.thicken(v)
    return Geom("mesh", vertices=t, faces=f if len(t) == len(v) else None, **kw)


def _outside_hulls(geoms: list[Geom]) -> list[Geom]:
    """The mesh geoms less those inside a larger one's hull, which can add no contact (18 of the F16's 28
    parts lie inside its fuselage's hull; without them a check costs half as much)."""
    from scipy.spatial import ConvexHull, QhullError

    def hull(g):
        try:
            return ConvexHull(g.vertices)
        except QhullError:  # degenerate: keep the part, contain nothing
            return None

    hulls = [hull(g) for g in geoms]
    order = sorted(range(len(geoms)), key=lambda i: -(hulls[i].volume if hulls[i] is not None else 0.0))
    kept: list[int] = []
    for i in order:
        v = geoms[i].vertices
        tol = 1e-9 * float(np.ptp(v, axis=0).max() or 1.0)
        if not any(hulls[j] is not None and np.all(v @ hulls[j].equations[:, :3].T + hulls[j].equations[:, 3] <= tol)
                   for j in kept):
            kept.append(i)
    return [geoms[i] for i in sorted(kept)]


def load_mesh(path) -> list[tuple[np.ndarray, np.ndarray]]:
    """Every shape of a mesh file as a triangle mesh (vertices [V, 3], faces [F, 3])."""
    out = []
    for g in load_geoms(path):
        if g.kind == "mesh":
            v, f = g.vertices, g.faces
            if f is None:
                from scipy.spatial import ConvexHull

                f = ConvexHull(v).simplices
        else:
            v, f = inventor.primitive_mesh(g.kind, g.size)
            v = v @ quat_to_mat(g.quat).T + np.asarray(g.pos)
        out.append((np.asarray(v, dtype=float), np.asarray(f, dtype=np.int64)))
    return out


def _read_mesh(path: Path) -> list[tuple[np.ndarray, np.ndarray]]:
    import trimesh

    scale = 1.0
    if path.suffix.lower() == ".dae" or sniff_collada(path):  # trimesh reads COLLADA through pycollada
        scale = collada_unit(path)  # trimesh leaves vertices in the asset's unit
    try:
        obj = trimesh.load(str(path), process=False)
    except Exception as e:  # trimesh raises many kinds of errors on bad files
        raise UserError(f"{path}: cannot read mesh: {str(e).splitlines()[0] if str(e) else type(e).__name__}") from None
    meshes = obj.geometry.values() if isinstance(obj, trimesh.Scene) else [obj]
    if not all(np.all(np.isfinite(g.vertices)) for g in meshes if isinstance(g, trimesh.Trimesh)):
        raise UserError(f"{path}: the mesh has vertices that are not finite numbers")
    parts = []
    if isinstance(obj, trimesh.Scene):
        for node in obj.graph.nodes_geometry:
            T, gname = obj.graph[node]
            g = obj.geometry[gname]
            if isinstance(g, trimesh.Trimesh) and len(g.faces) and len(g.vertices) >= 4:
                v = np.asarray(g.vertices) @ T[:3, :3].T + T[:3, 3]
                parts += _split_parts(trimesh.Trimesh(v, np.asarray(g.faces), process=False), path)
    elif isinstance(obj, trimesh.Trimesh):
        parts = _split_parts(obj, path)
    if not parts:
        raise UserError(f"{path}: the mesh has no triangles")
    return [(scale * v.astype(float), f.astype(np.int64)) for v, f in parts]


def _split_parts(mesh, path: Path) -> list:
    """The connected parts of a mesh (each collides as its own convex hull), or `_soup_parts`.

    STL repeats vertices per facet and COLLADA geometries are often several boxes in one
    node (TIAGo's torso: 11 boxes around the shoulder), so parts are found on the welded
    mesh: one hull over them all would fill the concavities (false self-collisions).
    """
    mesh.merge_vertices()
    f = np.asarray(mesh.faces)
    if len(f):  # a face shared twice or one with a repeated corner (an Inventor strip's join) hides its edges' neighbours
        mesh.update_faces(mesh.unique_faces() & (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2]))
    pieces = mesh.split(only_watertight=False) if len(mesh.faces) else []
    if 1 < len(pieces) <= MAX_SPLIT:
        return [(np.asarray(p.vertices), np.asarray(p.faces)) for p in pieces]
    if not len(mesh.faces):
        return []
    return _soup_parts(np.asarray(mesh.vertices), np.asarray(mesh.faces), path, pieces=len(pieces))


def _soup_parts(v: np.ndarray, f: np.ndarray, path: Path, pieces: int | None = None) -> list:
    """One part, or grid-cell pieces for a loose triangle soup whose hull would fill its space (mesh_cells)."""
    if len(f) > 4 * MAX_SPLIT and mesh_cells.is_soup(v, f):
        if pieces is None:
            import trimesh

            m = trimesh.Trimesh(v, f, process=False)
            m.merge_vertices()
            pieces = len(m.split(only_watertight=False))
        if pieces > MAX_SPLIT:
            return mesh_cells.cells(v, f, str(path))
    return [(v, f)]


def collada_unit(path: Path) -> float:
    """Metres per unit of a COLLADA asset (`<asset><unit meter=...>`), 1 when absent."""
    root = safe_parse_xml(path, what="COLLADA")
    ns = root.tag[: root.tag.index("}") + 1] if root.tag.startswith("{") else ""
    unit = root.find(f"{ns}asset/{ns}unit")
    return float(unit.get("meter", "1")) if unit is not None else 1.0


def sniff_collada(path: Path) -> bool:
    try:
        with open(path, "rb") as f:
            return b"<COLLADA" in f.read(512)
    except OSError:
        return False


def stl_bytes(vertices: np.ndarray, faces: np.ndarray) -> bytes:
    """Binary STL of a triangle mesh (MuJoCo reads STL assets from memory)."""
    v = np.asarray(vertices, dtype=np.float32)
    f = np.asarray(faces, dtype=np.int64)
    buf = io.BytesIO()
    buf.write(b"mjxplan".ljust(80, b" "))
    buf.write(struct.pack("<I", len(f)))
    tri = np.zeros(len(f), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    tri["v"] = v[f]
    buf.write(tri.tobytes())
    return buf.getvalue()


def sniff(path: Path) -> str:
    """'inventor', 'urdf', 'mjcf' or 'mesh' from the file's content (and, for meshes, its suffix)."""
    if inventor.is_inventor(path):
        return "inventor"
    try:
        with open(path, "rb") as f:
            head = f.read(2048)
    except OSError as e:
        raise UserError(f"{path}: cannot read model file: {e.strerror or e}") from None
    text = head.lstrip(b"\xef\xbb\xbf").lstrip()
    if text.startswith(b"<"):
        m = re.search(rb"<\s*([A-Za-z_][\w.-]*)(?![^>]*\?>)", re.sub(rb"<\?.*?\?>|<!--.*?-->|<!DOCTYPE[^>]*>", b"", text, flags=re.S))
        tag = m.group(1).decode() if m else ""
        if tag == "robot":
            return "urdf"
        if tag == "mujoco":
            return "mjcf"
        if tag == "COLLADA":
            return "mesh"
    if path.suffix.lower() in MESH_SUFFIXES:
        return "mesh"
    if text.startswith(b"#VRML"):
        raise UserError(f"{path}: unsupported VRML version (Inventor 2.1 / VRML 1.0 / VRML 2.0 ASCII, STL, OBJ or DAE are)")
    raise UserError(f"{path}: unknown model format (expected URDF, MJCF, Inventor, STL, OBJ or DAE)")
