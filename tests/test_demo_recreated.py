"""Failures found by running Kautham demo problems recreated from the public repository (issue 14)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

trimesh = pytest.importorskip("trimesh")


def _l_shape() -> "trimesh.Trimesh":
    """Two boxes in one mesh, an L whose convex hull would fill the corner between the arms."""
    a = trimesh.creation.box(extents=[2.0, 0.2, 0.2])
    a.apply_translation([1.0, 0.0, 0.0])
    b = trimesh.creation.box(extents=[0.2, 2.0, 0.2])
    b.apply_translation([0.0, 1.0, 0.0])
    return trimesh.util.concatenate([a, b])


def test_collada_node_of_several_boxes_collides_as_its_parts(tmp_path):
    # TIAGo's torso_lift_collision.dae: 11 boxes in one COLLADA node; one hull over them all
    # put the arm inside the torso at every folded pose (start and goal "in collision").
    from mjxplan.formats.meshes import load_geoms

    path = tmp_path / "l.dae"
    path.write_bytes(trimesh.exchange.dae.export_collada(_l_shape()))
    geoms = load_geoms(path)
    assert len(geoms) == 2
    corner = np.array([1.0, 1.0, 0.0])  # free: between the two arms
    for g in geoms:
        lo, hi = g.vertices.min(0), g.vertices.max(0)
        assert not np.all((lo <= corner) & (corner <= hi))


SHARED = Path(__file__).resolve().parents[1].parent / "shared"
TORSO = SHARED / "kautham-more/demos/models/robots/tiago/tiago/meshes/torso/torso_lift_collision.dae"


@pytest.mark.skipif(not TORSO.is_file(), reason="../shared/kautham-more is absent")
def test_tiago_torso_collision_mesh_keeps_its_boxes():
    from mjxplan.formats.meshes import _read_mesh

    parts = _read_mesh(TORSO)
    assert len(parts) == 11  # the column, the shoulder plates, ...: each its own hull
    # the arm's shoulder sits in front of the column (x > 0.12) at mid height: no part covers it
    p = np.array([0.17, -0.11, -0.18])
    assert not any(np.all((v.min(0) <= p) & (p <= v.max(0))) for v, _ in parts)


def test_invalid_start_says_which_bodies_collide(tmp_path, capsys):
    # the recreated TIAGo counter demos failed with a bare "status invalid_start"
    import shutil

    from mjxplan.cli import main

    src = Path(__file__).resolve().parent / "fixtures" / "kautham"
    shutil.copytree(src / "models", tmp_path / "models")
    shutil.copytree(src / "problems" / "r2", tmp_path / "r2")
    xml = tmp_path / "r2" / "r2.xml"
    # the square's start on the block (InitObs 0.5 0.75: x 1.0, y 0.5; the square's x = 2 (0.5 (c - 0.5) + 0.5))
    xml.write_text(xml.read_text().replace("<Init>0.25 0.5</Init>", "<Init>0.5 0.75</Init>", 1))
    out = tmp_path / "path.json"
    assert main(["solve", str(xml), "--out", str(out), "--time", "1"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "status invalid_start; the start collides: " in err[0] and "obstacle block" in err[0]
    assert "the start is invalid, nothing was planned" in err[0] and "no solution within" not in err[0]
    assert not out.exists()


def test_dh_robot_file_exits_2_with_one_line(tmp_path, capsys):
    # Kautham's TX90_Hand_PMDs (in the version read) and F16 demos name .dh robots; Kautham itself refuses them
    from mjxplan.cli import main

    (tmp_path / "robots").mkdir()
    (tmp_path / "robots" / "arm.dh").write_text("<robot/>")
    problem = tmp_path / "p.xml"
    problem.write_text('<Problem name="p"><Robot robot="robots/arm.dh" scale="1"><Limits name="X" min="0" max="1"/>'
                       '</Robot><Planner><Parameters><Name>omplRRTConnect</Name></Parameters></Planner></Problem>')
    out = tmp_path / "path.json"
    assert main(["solve", str(problem), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and ".dh robot format is not supported" in err and "URDF" in err
    assert not out.exists()


DEMOS = SHARED / "kautham" / "demos"
ELE = DEMOS / "OMPL_geo_demos" / "Ele_hole_SE3" / "OMPL_RRTConnect_ele_hole_SE3.xml"
KPIECE = """<Name>omplKPIECE</Name>
			<Parameter name="Max Planning Time">120.0</Parameter>
			<Parameter name="Range">10.0</Parameter>
			<Parameter name="Goal Bias">0.05</Parameter>
			<Parameter name="minValidPathFraction">0.2</Parameter>
			<Parameter name="failedExpansionScoreFactor">0.5</Parameter>"""


@pytest.mark.slow
@pytest.mark.skipif(not ELE.is_file(), reason="../shared/kautham is absent")
def test_ele_hole_kpiece_solves_with_the_files_se3_weights(tmp_path):
    # the index's omplKPIECE block on the shared Ele_hole models (WeightSE3 rho_r 50): no solution in its 120 s
    # while OMPL's sampler turned near states anywhere; Kautham's draws turn at most range / rho_r
    import re
    import shutil

    from mjxplan.kautham.solve import solve_problem

    shutil.copytree(DEMOS / "models", tmp_path / "models")
    folder = tmp_path / "OMPL_geo_demos" / "Ele_hole_SE3"
    shutil.copytree(ELE.parent, folder)
    text = re.sub(r"<Name>omplRRTConnect</Name>.*?(?=\s*</Parameters>)", KPIECE, ELE.read_text(), flags=re.S)
    assert 'rho_r="50.0"' in text and "omplKPIECE" in text
    problem = folder / "OMPL_KPIECE_ele_hole_SE3.xml"
    problem.write_text(text)
    p = solve_problem(problem, seed=1)
    assert p.config.planner == "KPIECE1" and p.config.time_limit == 120.0
    assert p.result.solved and p.result.time < 120.0
    q = p.get_path()
    assert p.checker.motions_valid(q[:-1], q[1:], resolution=p.config.resolution).all()
