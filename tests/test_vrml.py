"""VRML 2.0 models, Coin's VRML nodes in Inventor files, node-valued fields and File includes."""
from __future__ import annotations

import numpy as np
import pytest

from mjxplan.errors import UserError
from mjxplan.formats import inventor, models
from mjxplan.formats.inventor import axis_angle_quat, quat_to_mat

VRML2 = "#VRML V2.0 utf8\n"


def _rot(q):
    return quat_to_mat(q)


def test_vrml2_transforms_shapes_appearance_switch_and_shared_nodes():
    text = VRML2 + """
    WorldInfo { title "room" }  Viewpoint { position 0 0 10 }
    DEF A Transform {
      translation 1 2 3  rotation 0 0 1 1.5707963267948966  scale 2 2 2
      children [
        Shape {
          appearance Appearance { material Material { diffuseColor 1 0 0 transparency 0.5 } }
          geometry Box { size 0.2 0.4 0.6 }
        }
        DEF T Transform { translation 1 0 0 children Shape { geometry Sphere { radius 0.1 } } }
      ]
    }
    Transform { translation 0 0 5 children [ USE T ] }
    Switch { whichChoice 1 choice [ Shape { geometry Box { } } Shape { geometry Cylinder { radius 0.1 height 1 } } ] }
    ROUTE A.translation_changed TO T.set_translation
    Shape { geometry IndexedFaceSet { coord DEF C Coordinate { point [ 0 0 0, 1 0 0, 0 1 0, 0 0 1 ] }
                                      coordIndex [ 0 2 1 -1 0 1 3 -1 0 3 2 -1 1 2 3 -1 ] } }
    Transform { translation 10 0 0 children Shape { geometry IndexedFaceSet { coord USE C coordIndex [ 0 1 2 3 -1 ] } } }
    """
    box, sphere, used, cyl, tet, quad = inventor.parse(text, "room.wrl")
    assert box.kind == "box" and np.allclose(box.size, (0.2, 0.4, 0.6)) and np.allclose(box.pos, (1, 2, 3))
    assert np.allclose(_rot(box.quat), _rot(axis_angle_quat([0, 0, 1], np.pi / 2)))
    assert box.rgba == (1.0, 0.0, 0.0, 0.5)
    # the nested Transform composes with its parent's (scaled, turned) frame; the Appearance stays in its Shape
    assert sphere.kind == "sphere" and np.allclose(sphere.size, (0.2,)) and np.allclose(sphere.pos, (1, 4, 3))
    assert sphere.rgba is None
    assert np.allclose(used.pos, (1, 0, 5)) and np.allclose(used.size, (0.1,))  # USE T under another Transform
    assert cyl.kind == "cylinder" and np.allclose(cyl.size, (0.1, 0.5))  # Switch's choice 1, axis +y
    assert np.allclose(_rot(cyl.quat)[:, 2], (0, 1, 0)) or np.allclose(_rot(cyl.quat)[:, 2], (0, -1, 0))
    assert tet.kind == "mesh" and len(tet.faces) == 4 and np.allclose(tet.vertices.max(0), (1, 1, 1))
    assert np.allclose(quad.vertices.min(0)[:1], (10,))  # the shared Coordinate, in the second Transform


def test_coin_vrml_nodes_in_an_inventor_file_and_file_includes(tmp_path):
    """Kautham's SAHand models: an Inventor file includes a `.wrl` written by Coin with VRML-prefixed nodes."""
    (tmp_path / "cover.wrl").write_text("""#Inventor V2.1 ascii
    Separator {
      VRMLTransform { translation 5 0 0 }
      VRMLMaterial { diffuseColor 1 0.7 0.4 transparency 0.3 }
      VRMLCylinder { radius 48 height 30 side TRUE top TRUE bottom TRUE }
    }
    """)
    (tmp_path / "palm.iv").write_text("""#Inventor V2.1 ascii
    DEF root Separator {
      Separator {
        Transform { translation 0.07 0.19 -0.02 rotation 0 0 1 0 scaleFactor 1 1 1 }
        File { name "cover.wrl" }
      }
      Cube { width 1 height 1 depth 1 }
    }
    """)
    cyl, cube = inventor.load(tmp_path / "palm.iv")
    # a VRMLTransform groups its (absent) children: it does not move the cylinder after it
    assert cyl.kind == "cylinder" and np.allclose(cyl.size, (48, 15)) and np.allclose(cyl.pos, (0.07, 0.19, -0.02))
    assert cyl.rgba == pytest.approx((1.0, 0.7, 0.4, 0.7))
    assert cube.kind == "box" and np.allclose(cube.pos, 0)  # the Separator scoped the included file's transform
    assert models.sniff(tmp_path / "cover.wrl") == "inventor"
    (tmp_path / "v1.wrl").write_text('#VRML V1.0 ascii\nSeparator { Translation { translation 0 0 7 } '
                                     'WWWInline { name "cover.wrl" } }\n')
    (inlined,) = inventor.load(tmp_path / "v1.wrl")  # VRML 1.0's WWWInline reads the file too
    assert inlined.kind == "cylinder" and np.allclose(inlined.pos, (0, 0, 7))


def test_a_vertex_property_field_and_triangle_strips_with_joins_make_one_part(tmp_path):
    """A shape's `vertexProperty VertexProperty {...}` supplies its points; the strips' repeated corners
    (Coin's strip joins) and a strip set listed twice keep the pyramid one solid, not five slivers."""
    strips = "0, 1, 3, 2, -1, 4, 4, 0, 1, -1, 4, 4, 1, 2, -1, 4, 4, 2, 3, -1, 4, 4, 3, 0, -1"
    f = tmp_path / "pyramid.iv"
    f.write_text(f"""#Inventor V2.1 ascii
    Separator {{
      Translation {{ translation 0 0 1 }}
      IndexedTriangleStripSet {{
        vertexProperty
        VertexProperty {{ vertex [ 0 0 0, 1 0 0, 0 1 0, 1 1 0, 0.5 0.5 1 ] normalBinding PER_VERTEX_INDEXED }}
        coordIndex [ {strips}, {strips} ]
      }}
    }}
    """)
    (g,) = inventor.load(f)
    assert g.kind == "mesh" and np.allclose(g.vertices.min(0), (0, 0, 1)) and np.allclose(g.vertices.max(0), (1, 1, 2))
    (part,) = models.load_geoms(f)
    assert len(part.vertices) == 5


def test_a_vrml2_collision_mesh_in_a_urdf_loads_and_compiles(tmp_path):
    (tmp_path / "bin.wrl").write_text(VRML2 + """
    Transform { children [ Shape { geometry IndexedFaceSet {
      coord Coordinate { point [ -60 -60 0, 60 -60 0, 60 60 0, -60 60 0, -60 -60 60, 60 -60 60, 60 60 60, -60 60 60 ] }
      coordIndex [ 0 3 2 1 -1 4 5 6 7 -1 0 1 5 4 -1 1 2 6 5 -1 2 3 7 6 -1 3 0 4 7 -1 ]
      solid TRUE ccw TRUE } } ] }
    """)
    (tmp_path / "bin.urdf").write_text("""<?xml version="1.0"?>
    <robot name="bin"><link name="base"><collision><origin xyz="0 0 1"/>
      <geometry><mesh filename="bin.wrl" scale="0.001 0.001 0.001"/></geometry></collision></link></robot>""")
    m = models.load_model(tmp_path / "bin.urdf")
    (g,) = m.geoms
    assert g.kind == "mesh"
    assert np.allclose(g.vertices.min(0), (-0.06, -0.06, 1)) and np.allclose(g.vertices.max(0), (0.06, 0.06, 1.06))


@pytest.mark.parametrize("body, msg", [
    ('PROTO Wall [ field SFFloat h 1 ] { Box { } }', "PROTO definitions are not supported"),
    ('Shape { geometry ElevationGrid { xDimension 2 zDimension 2 height [ 0 0 0 0 ] } }',
     "unsupported VRML 2.0 node 'ElevationGrid'"),
    ('Inline { url "http://example.org/x.wrl" }', "only local files are read"),
    ('Shape { Box { } }', "Shape holds a Box node outside a field"),
    ('Inline { url "missing.wrl" }', "not a file beside"),
    ('Inline { url "self.wrl" }', "includes itself"),
    ('Inline { url "../outside.wrl" }', "escapes the allowed folders"),
    ('Transform { translation 1e400 0 0 children Shape { geometry Box { } } }', "Transform.translation holds a number that is not finite"),
])
def test_vrml_errors_are_one_line_naming_file_and_line(tmp_path, body, msg):
    f = tmp_path / "self.wrl"
    f.write_text(VRML2 + body + "\n")
    with pytest.raises(UserError) as e:
        inventor.load(f)
    text = str(e.value)
    assert msg in text and "self.wrl" in text and "line" in text and "\n" not in text


def test_an_include_in_text_without_a_folder_says_so():
    with pytest.raises(UserError, match="read the model from its file"):
        inventor.parse('#Inventor V2.1 ascii\nSeparator { File { name "x.iv" } }', "text.iv")


def test_render_draws_a_model_file_as_it_collides(tmp_path, capsys):
    from mjxplan.cli import main

    tet = "0 2 1 -1 0 1 3 -1 0 3 2 -1 1 2 3 -1"
    f = tmp_path / "two.wrl"
    f.write_text(VRML2 + "Shape { geometry IndexedFaceSet { coord Coordinate { point [ 0 0 0, 1 0 0, 0 1 0, 0 0 1,"
                 " 3 0 0, 4 0 0, 3 1 0, 3 0 1 ] } coordIndex [ " + tet + " "
                 + " ".join(str(int(k) + 4) if int(k) >= 0 else k for k in tet.split()) + " ] } }\n"
                 "Transform { translation 0 5 0 children Shape { geometry Box { } } }\n")
    out = tmp_path / "two.png"
    assert main(["render", str(f), "--out", str(out)]) == 0
    assert "(3 convex shapes)" in capsys.readouterr().out  # two face-set parts and the box
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 5000
    bad = tmp_path / "bad.wrl"
    bad.write_text(VRML2 + "PROTO Wall [ ] { Box { } }\n")
    assert main(["render", str(bad), "--out", str(tmp_path / "bad.png")]) == 2
    assert "PROTO" in capsys.readouterr().err and not (tmp_path / "bad.png").exists()


def test_a_mesh_part_of_one_triangle_or_a_sliver_is_a_thin_solid_that_compiles(tmp_path):
    """TIAGo's `arm_5.stl` holds lone triangles: each is a part of 3 points, which once ended in a traceback."""
    from mjxplan.collision.checker import Checker
    from mjxplan.scene import Obstacle, Robot, Scene, box
    from mjxplan.spaces import Space

    def facet(*pts):
        return "facet normal 0 0 0\nouter loop\n" + "".join(f"vertex {x} {y} {z}\n" for x, y, z in pts) + "endloop\nendfacet\n"

    a, b, c, d = (0, 0, 0), (0.2, 0, 0), (0, 0.2, 0), (0, 0, 0.2)
    f = tmp_path / "parts.stl"
    f.write_text("solid parts\n" + facet(a, c, b) + facet(a, b, d) + facet(a, d, c) + facet(b, c, d)
                 + facet((1, 0, 0), (1.2, 0, 0), (1, 0.2, 0))           # a lone triangle
                 + facet((2, 0, 0), (2.1, 0, 0), (2.2, 0, 0)) + "endsolid parts\n")  # a sliver: three points on a line
    geoms = models.load_geoms(f)
    assert len(geoms) == 3 and all(g.kind == "mesh" and len(g.vertices) >= 4 for g in geoms)
    tri = next(g for g in geoms if np.isclose(g.vertices[:, 0].min(), 1))
    assert np.ptp(tri.vertices[:, 2]) > 0  # thickened across its plane
    sliver = next(g for g in geoms if np.isclose(g.vertices[:, 0].min(), 2))
    assert np.linalg.matrix_rank(sliver.vertices - sliver.vertices.mean(0), tol=1e-9) == 3
    robot = Robot("cube", geoms=(box((0.02, 0.02, 0.02)),), mobile="R2", base_pos=(0, 0, 0.01))
    scene = Scene("parts", robot, (Obstacle("parts", tuple(geoms)),), Space("Rn", (-1, -1), (3, 3)), (-1, -1, -1), (3, 3, 1))
    assert Checker(scene, backend="cpu").valid(np.array([[1.05, 0.05], [0.6, 0.6], [0.05, 0.05]])).tolist() == [False, True, False]


def test_includes_reach_the_problem_model_roots_and_no_further(tmp_path):
    """A robot's Inventor file may include a part from elsewhere under the model roots (as Kautham's models
    folder is laid out), never a file outside them."""
    models_dir = tmp_path / "models"
    (models_dir / "parts").mkdir(parents=True)
    (models_dir / "robots").mkdir()
    (models_dir / "parts" / "cube.iv").write_text("#Inventor V2.1 ascii\nCube { width 0.2 height 0.2 depth 0.2 }\n")
    hand = models_dir / "robots" / "hand.iv"
    hand.write_text('#Inventor V2.1 ascii\nSeparator { Translation { translation 0 0 1 } File { name "../parts/cube.iv" } }\n')
    urdf = models_dir / "robots" / "hand.urdf"
    urdf.write_text('<?xml version="1.0"?><robot name="hand"><link name="base"><collision>'
                    '<geometry><mesh filename="hand.iv"/></geometry></collision></link></robot>')
    (g,) = models.load_model(urdf, roots=[models_dir]).geoms
    assert g.kind == "box" and np.allclose(g.pos, (0, 0, 1))
    with pytest.raises(UserError, match="escapes the allowed folders"):
        models.load_model(urdf)  # the URDF's own folder alone: ../parts is outside it
