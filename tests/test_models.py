"""Inventor reader/writer, mesh readers and URDF/MJCF models through MuJoCo."""
from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from mjxplan.errors import UserError
from mjxplan.scene import Geom
from mjxplan.formats import inventor, models
from mjxplan.formats.inventor import quat_to_mat

FIX = Path(__file__).resolve().parent / "fixtures" / "kautham"
MODELS = FIX / "models"
SHARED = Path(__file__).resolve().parents[1].parent / "shared"
KMODELS = SHARED / "kautham" / "demos" / "models"
needs_shared = pytest.mark.skipif(not KMODELS.is_dir(), reason="../shared/kautham is absent")


def _same_rotation(q1, q2, tol=1e-9):
    return np.allclose(quat_to_mat(q1), quat_to_mat(q2), atol=tol)


def _header(body: str) -> str:
    return "#Inventor V2.1 ascii\n" + body


# -- Inventor ------------------------------------------------------------------

def test_inventor_walls_separators_rotation_def_use():
    geoms = inventor.load(MODELS / "obstacles" / "walls.iv")
    assert [g.kind for g in geoms] == ["box"] * 6  # one box per Cube, never one hull of the room
    assert np.allclose(geoms[0].size, (1.0, 0.01, 0.05)) and np.allclose(geoms[0].pos, (1, -1, 0.05))
    assert np.allclose(geoms[2].size, (0.01, 1.0, 0.05)) and np.allclose(geoms[2].pos, (0, 0, 0.05))
    # Separators scope the Translation: the pillars sit at their own translation only
    for g, y in ((geoms[4], -0.5), (geoms[5], 0.5)):
        assert np.allclose(g.pos, (0.6, y, 0.05)) and np.allclose(g.size, (0.1, 0.1, 0.05))
        assert _same_rotation(g.quat, inventor.axis_angle_quat([0, 0, 1], np.pi / 4))
    assert geoms[5].rgba == (1.0, 0.0, 0.0, 1.0)  # the Material holds outside the inner Separators


def test_inventor_latin1_wrl_and_transform_scale():
    path = MODELS / "obstacles" / "block.wrl"
    with pytest.raises(UnicodeDecodeError):
        path.read_bytes().decode("utf-8")
    assert inventor.is_inventor(path) and models.sniff(path) == "inventor"
    (g,) = inventor.load(path)
    assert g.kind == "box" and np.allclose(g.size, (0.1, 0.05, 0.05))


def test_inventor_face_sets_become_separate_meshes():
    geoms = inventor.load(MODELS / "obstacles" / "faces.iv")
    assert [g.kind for g in geoms] == ["mesh", "mesh"]
    tet, pyr = geoms
    assert np.allclose(np.sort(tet.vertices, 0), np.sort([[0, 0, 0], [0.2, 0, 0], [0, 0.2, 0], [0, 0, 0.2]], 0))
    assert len(tet.faces) == 4
    assert len(pyr.vertices) == 5 and len(pyr.faces) == 6  # the quad base is fanned into 2 triangles
    assert np.allclose(pyr.vertices.max(0), (1.2, 1.2, 0.2))



def test_an_inventor_face_set_of_several_parts_collides_part_by_part(tmp_path):
    """Kautham collides a face set's triangles: two solids drawn in one IndexedFaceSet are two hulls, not one."""
    from mjxplan.collision.checker import Checker
    from mjxplan.scene import Obstacle, Robot, Scene, box
    from mjxplan.spaces import Space

    tet = [0, 2, 1, -1, 0, 1, 3, -1, 0, 3, 2, -1, 1, 2, 3, -1]
    f = tmp_path / "two.wrl"
    # a third solid lies inside the first: its hull adds no contact, so it is left out
    index = tet + [k + 4 if k >= 0 else k for k in tet] + [k + 8 if k >= 0 else k for k in tet]
    f.write_text("#VRML V1.0 ascii\nSeparator { Coordinate3 { point [ 0 0 0, 0.2 0 0, 0 0.2 0, 0 0 0.2,"
                 " 1 1 0, 1.2 1 0, 1 1.2 0, 1 1 0.2, 0.01 0.01 0.01, 0.05 0.01 0.01, 0.01 0.05 0.01, 0.01 0.01 0.05 ] }\n"
                 f"IndexedFaceSet {{ coordIndex [ {', '.join(map(str, index))} ] }} }}\n")
    (g,) = inventor.load(f)  # the reader keeps the face set whole
    assert len(g.vertices) == 12
    parts = models.load_geoms(f)
    assert len(parts) == 2 and all(p.kind == "mesh" and len(p.vertices) == 4 for p in parts)
    assert np.allclose(parts[0].vertices.max(0), (0.2, 0.2, 0.2))  # the outer solid, not the inner
    assert np.allclose(parts[1].vertices.min(0), (1, 1, 0)) and np.allclose(parts[1].vertices.max(0), (1.2, 1.2, 0.2))
    robot = Robot("cube", geoms=(box((0.03, 0.03, 0.03)),), mobile="R2", base_pos=(0, 0, 0.05))
    scene = Scene("parts", robot, (Obstacle("two", tuple(parts)),), Space("Rn", (-1, -1), (2, 2)), (-1, -1, -1), (2, 2, 2))
    # between the two solids, inside the hull of both: free; inside a solid: colliding
    assert Checker(scene, backend="cpu").valid(np.array([[0.6, 0.6], [0.05, 0.05]])).tolist() == [True, False]

def test_inventor_primitives_and_transforms():
    text = _header("""
    Separator {
      Transform { translation 1 2 3 rotation 0 0 1 1.5707963267948966 }
      Sphere { radius 0.5 }
      Cylinder { radius 0.2 height 2 }          # Inventor's cylinder axis is +y
      TransformSeparator { Translation { translation 10 0 0 } Cube { } }
      Cube { width 1 height 1 depth 1 }          # the TransformSeparator did not leak
      Scale { scaleFactor 1 2 3 }
      Sphere { radius 1 }
    }
    Separator { RotationXYZ { axis X angle 1.5707963267948966 } Cylinder { radius 1 height 1 } }
    Separator { MatrixTransform { matrix 1 0 0 0  0.5 1 0 0  0 0 1 0  0 0 0 1 } Cube { } }
    Separator { Units { units CENTIMETERS } Cube { width 100 height 100 depth 100 } }
    Separator { Switch { whichChild 1 Cube { } Sphere { radius 3 } } }
    Separator { Cone { bottomRadius 1 height 2 } DrawStyle { style LINES } Info { string "x" } }
    """)
    g = inventor.parse(text)
    kinds = [x.kind for x in g]
    assert kinds == ["sphere", "cylinder", "box", "box", "ellipsoid", "cylinder", "mesh", "box", "sphere", "mesh"]

    assert np.allclose(g[0].pos, (1, 2, 3)) and g[0].size == (0.5,)
    # the cylinder's axis: Inventor +y, turned by Rz(90) -> world -x
    axis = quat_to_mat(g[1].quat) @ [0, 0, 1]
    assert np.allclose(np.abs(axis), (1, 0, 0)) and np.allclose(g[1].size, (0.2, 1.0))
    assert np.allclose(g[2].pos, (1, 12, 3))  # translation 10 along the rotated x
    assert np.allclose(g[3].pos, (1, 2, 3)) and np.allclose(g[3].size, (0.5, 0.5, 0.5))
    assert np.allclose(sorted(g[4].size), (1, 2, 3))
    axis = quat_to_mat(g[5].quat) @ [0, 0, 1]  # RotationXYZ X 90: +y -> +z
    assert np.allclose(np.abs(axis), (0, 0, 1))
    assert len(g[6].vertices) == 8  # a sheared cube is a mesh
    assert np.allclose(g[7].size, (0.5, 0.5, 0.5))  # Units: 100 cm
    assert g[8].size == (3.0,)
    assert np.isclose(g[9].vertices[:, 1].max(), 1.0) and np.isclose(g[9].vertices[:, 1].min(), -1.0)


@pytest.mark.parametrize("body, msg", [
    ("Separator { Frobnicate { } }", "unsupported Inventor node 'Frobnicate'"),
    ("Separator { Cube { width 1 }", "unclosed"),
    ("Separator { Cube { width abc } }", "Cube.width must be numbers"),
    ("Separator { Coordinate3 { point [0 0 0, 1 0 0, 0 1 0] } IndexedFaceSet { coordIndex [0, 1, 7, -1] } }",
     "out of range"),
    ("Separator { USE Nowhere }", "undefined node"),
])
def test_inventor_errors_name_file_and_line(body, msg):
    with pytest.raises(UserError) as e:
        inventor.parse(_header(body), "bad.iv")
    text = str(e.value)
    assert "bad.iv" in text and "line" in text and msg in text and "\n" not in text


def test_inventor_rejects_other_formats():
    for text, msg in (("#VRML V3.0 utf8\nTransform {}", "unsupported VRML version"), ("solid x", "not an Inventor file"),
                      ("#Inventor V2.1 binary\n", "binary")):
        with pytest.raises(UserError, match=msg):
            inventor.parse(text, "x.iv")


def test_inventor_dumps_round_trip_is_exact():
    q = inventor.axis_angle_quat([1, 2, 3], 0.7)
    verts = np.random.default_rng(0).normal(size=(12, 3))
    geoms = [Geom("box", (0.1, 0.2, 0.3), (1, 2, 3), q, rgba=(1.0, 0.5, 0.0, 0.25)),
             Geom("sphere", (0.4,), (-1, 0, 0)), Geom("cylinder", (0.3, 0.7), (0, 1, 0), q),
             Geom("ellipsoid", (0.1, 0.2, 0.3), (0, 0, 1), q), Geom("mesh", vertices=verts)]
    back = inventor.parse(inventor.dumps(geoms))
    assert [g.kind for g in back] == ["box", "sphere", "cylinder", "ellipsoid", "mesh"]
    for a, b in zip(geoms, back):
        assert np.allclose(a.size, b.size, atol=1e-12) and np.allclose(a.pos, b.pos, atol=1e-12)
        if a.kind != "mesh":
            assert _same_rotation(a.quat, b.quat, 1e-12)
    assert back[0].rgba == (1.0, 0.5, 0.0, 0.25)
    hull = np.sort(back[4].vertices, 0)
    from scipy.spatial import ConvexHull
    assert np.allclose(np.sort(verts[ConvexHull(verts).vertices], 0), hull) or np.allclose(np.sort(verts, 0), hull)


def test_written_mesh_geoms_read_back_one_to_one(tmp_path):
    """A geom of several pieces (a triangle soup's grid cell: TIAGo's kitchen) collides as its hull; written
    as that hull, it reads back as one geom, not as its pieces (the kitchen grew from 985 to 6,351 geoms)."""
    tet = np.array([[0, 0, 0], [0.2, 0, 0], [0, 0.2, 0], [0, 0, 0.2]])
    pieces = Geom("mesh", vertices=np.concatenate([tet, tet + 1]),
                  faces=np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]] * 2) + np.repeat([0, 4], 4)[:, None])
    f = tmp_path / "cell.iv"
    f.write_text(inventor.dumps([pieces]))
    (g,) = models.load_geoms(f)
    from scipy.spatial import ConvexHull
    assert np.isclose(ConvexHull(g.vertices).volume, ConvexHull(pieces.vertices).volume)


def test_a_part_flat_to_float32_is_thickened():
    """MuJoCo keeps mesh vertices in float32: a part 1e-8 of its size thick is flat to its hull, so it is
    thickened like a flat one (the kitchen's round trip stopped at "coplanar vertices")."""
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 1e-8]])
    t = inventor.thicken(v)
    assert len(t) == 8 and np.ptp(t @ np.array([0, 0, 1.0])) >= 1e-4


@needs_shared
def test_every_kautham_inventor_model_parses():
    files = sorted(KMODELS.rglob("*.iv"))
    assert len(files) == 12
    counts = {f.name: len(inventor.load(f)) for f in files}
    assert counts["maze2D.iv"] == 10 and counts["walls.iv"] == 4 and counts["rooms2.iv"] == 7
    assert counts["hole.iv"] == 4 and counts["table.iv"] == 5 and counts["ele.iv"] == 2
    hole = inventor.load(KMODELS / "obstacles" / "3D-environments" / "hole.iv")
    # Translations accumulate without Separators: z 85.6, then (-85, 0, 0), (85, 0, 0), (0, 0, -85.6)
    assert np.allclose([g.pos for g in hole], [[0, 0, 85.6], [-85, 0, 0], [85, 0, 0], [0, 0, -85.6]])
    legs = inventor.load(KMODELS / "robots" / "freeflying" / "table.iv")[1:]
    # Rotation(x, 90 deg) then Translation(-30, -12.05, -20): legs hang below the top along -z
    assert all(g.kind == "cylinder" for g in legs)
    assert np.allclose(sorted((round(g.pos[0]), round(g.pos[1])) for g in legs),
                       [(-30, -20), (-30, 20), (30, -20), (30, 20)])
    assert all(abs(g.pos[2] + 12.05) < 1e-5 and abs(abs((quat_to_mat(g.quat) @ [0, 0, 1])[2]) - 1) < 1e-6
               for g in legs)


# -- meshes --------------------------------------------------------------------

def test_mesh_files_split_into_shapes():
    ob = MODELS / "obstacles"
    assert [len(v) for v, _ in models.load_mesh(ob / "parts.obj")] == [4, 4]
    (tet,) = models.load_mesh(ob / "tetra.stl")
    assert len(tet[0]) == 4 and len(tet[1]) == 4
    parts = models.load_mesh(ob / "twice.dae")  # COLLADA: nodes, rotate, translate, unit = 1 cm
    assert len(parts) == 2
    assert np.allclose(parts[0][0].max(0), (0.1, 0.1, 0.1))
    assert np.allclose(parts[1][0].min(0), (0.9, 0.0, 0.0)) and np.allclose(parts[1][0].max(0), (1.0, 0.1, 0.1))
    assert [len(v) for v, _ in models.load_mesh(ob / "walls.iv")] == [8] * 6  # primitives tessellated


@needs_shared
def test_ur5_collada_visuals_read():
    parts = models.load_mesh(KMODELS / "robots" / "UR5" / "visual" / "Base.dae")
    v = np.concatenate([p[0] for p in parts])
    assert len(v) > 100 and 0.05 < np.ptp(v, axis=0).max() < 0.5  # metres, about the base's size


# -- URDF / MJCF through MuJoCo ------------------------------------------------

def test_urdf_with_mesh_references_and_scales():
    m = models.load_model(MODELS / "obstacles" / "meshes.urdf")
    assert [g.kind for g in m.geoms] == ["mesh"] * 5 and not m.joints and m.mjcf is None
    v = [g.vertices for g in m.geoms]
    assert np.allclose(v[2].min(0), (0, 5, 0), atol=1e-6) and np.allclose(v[2].max(0), (2, 7, 2), atol=1e-6)
    assert np.allclose(v[1].min(0), (3, 0, 0), atol=1e-6)


def test_urdf_scale_and_collision_origin():
    m = models.load_model(MODELS / "robots" / "lshape.urdf", scale=2.0)
    a, b = m.geoms
    assert a.kind == b.kind == "box"
    assert np.allclose(a.size, (0.4, 0.05, 0.05)) and np.allclose(a.pos, (0.2, 0, 0))  # 2 * ((0.2, 0, 0) - 0.1)
    assert np.allclose(b.pos, (2 * (0.025 - 0.1), 0.35, 0))


def test_articulated_urdf_to_self_contained_mjcf():
    m = models.load_model(MODELS / "robots" / "arm.urdf")
    assert [(j.name, j.link, j.kind) for j in m.joints] == [("j1", "link1", "hinge"), ("j2", "link2", "hinge"),
                                                            ("tool_joint", "tool", "fixed")]
    assert np.allclose([m.joints[0].lower, m.joints[0].upper], [-np.pi / 2, np.pi / 2])
    assert "vertex=" in m.mjcf and "file=" not in m.mjcf
    robot = models.robot_from_urdf(MODELS / "robots" / "arm.urdf", joints=["j1"], joint_values={"j2": 0.3})
    assert robot.joints == ("j1",) and robot.mobile == "fixed" and robot.geoms == ()
    model = mujoco.MjSpec.from_string(robot.mjcf).compile()
    assert model.njnt == 1  # j2 frozen
    d = mujoco.MjData(model)
    mujoco.mj_kinematics(model, d)
    ref = models.load_model(MODELS / "robots" / "arm.urdf", joint_values={"j2": 0.3})
    tool = [g for g in ref.geoms if g.kind == "sphere"][0]
    assert np.allclose(d.geom_xpos[model.geom("tool_c0").id], tool.pos, atol=1e-6)
    assert np.allclose(tool.pos, (0.5 + 0.4 * np.cos(0.3), 0.4 * np.sin(0.3), 0.1))


def test_mjcf_model_meshes_inline(tmp_path):
    (tmp_path / "parts.obj").write_text((MODELS / "obstacles" / "parts.obj").read_text())
    (tmp_path / "arm.xml").write_text("""<mujoco model="m"><asset><mesh name="p" file="parts.obj"/></asset>
      <worldbody><body name="b"><geom type="mesh" mesh="p"/>
        <body name="c" pos="1 0 0"><joint name="h" axis="0 0 1" range="-1 1"/><geom type="box" size="0.1 0.1 0.1"/></body>
      </body></worldbody></mujoco>""")
    m = models.load_model(tmp_path / "arm.xml")
    assert [j.name for j in m.joints] == ["h"] and "file=" not in m.mjcf and "vertex=" in m.mjcf
    ob = models.obstacle_from_file(tmp_path / "parts.obj", "p", pos=(1, 2, 3))
    assert len(ob.geoms) == 2 and ob.pos == (1.0, 2.0, 3.0)


def test_model_errors(tmp_path):
    (tmp_path / "inner").mkdir()
    (tmp_path / "secret.iv").write_text(_header("Cube { }"))
    esc = tmp_path / "inner" / "esc.urdf"
    esc.write_text('<robot name="e"><link name="a"><collision><geometry><mesh filename="../secret.iv"/>'
                   '</geometry></collision></link></robot>')
    with pytest.raises(UserError, match=r"esc.urdf.*escapes"):
        models.load_model(esc, roots=[tmp_path / "inner"])
    missing = tmp_path / "inner" / "missing.urdf"
    missing.write_text('<robot name="e"><link name="a"><collision><geometry><mesh filename="nope.stl"/>'
                       '</geometry></collision></link></robot>')
    with pytest.raises(UserError, match=r"missing.urdf.*nope.stl.*not found"):
        models.load_model(missing)
    bad = tmp_path / "bad.urdf"
    bad.write_text('<robot name="e"><link name="a">')
    with pytest.raises(UserError, match=r"bad.urdf: malformed URDF"):
        models.load_model(bad)
    geom = tmp_path / "geom.urdf"
    geom.write_text('<robot name="e"><link name="a"><collision><geometry><torus r="1"/></geometry></collision>'
                    '</link></robot>')
    with pytest.raises(UserError, match=r"unknown URDF geometry <torus>"):
        models.load_model(geom)
    xxe = tmp_path / "xxe.urdf"
    xxe.write_text(f'<?xml version="1.0"?><!DOCTYPE robot [<!ENTITY s SYSTEM "file://{tmp_path}/secret.iv">]>'
                   '<robot name="&s;"><link name="a"/></robot>')
    with pytest.raises(UserError, match="entity") as e:
        models.load_model(xxe)
    assert "Cube" not in str(e.value)
    garbage = tmp_path / "x.urdf"
    garbage.write_bytes(b"\x00\x01binary")
    with pytest.raises(UserError, match="unknown model format"):
        models.load_model(garbage)


@needs_shared
def test_every_kautham_urdf_compiles():
    for f in sorted(KMODELS.rglob("*.urdf")):
        m = models.load_model(f, roots=[KMODELS])
        assert m.geoms, f


@needs_shared
def test_ur5_cylinders_compile_and_check():
    from mjxplan.collision.compile import compile_scene
    from mjxplan.scene import Obstacle, Scene, box
    from mjxplan.spaces import Space
    from mjxplan.collision.checker import Checker

    robot = models.robot_from_urdf(KMODELS / "robots" / "UR5" / "ur5.urdf", roots=[KMODELS])
    assert len(robot.joints) == 6 and robot.self_collision
    assert robot.mjcf.count('type="cylinder"') == 10
    table = Obstacle("table", (box((0.25, 0.35, 0.38), pos=(0, 0, -0.38)),))
    scene = Scene("ur5", robot, (table,), Space("Rn", (-np.pi,) * 6, (np.pi,) * 6), (-1, -1, -1), (1, 1, 1))
    c = compile_scene(scene)
    assert not np.any(c.model.geom_type == mujoco.mjtGeom.mjGEOM_CYLINDER)  # converted for MJX
    ch = Checker(scene, backend="cpu")
    q = np.zeros((2, 6))
    q[1, 1] = np.pi / 2  # shoulder lift: the upper arm swings down through the table
    assert ch.valid(q).tolist() == [True, False]
