"""SE3 bases in compound spaces (several robots, mobile manipulators) and exporting mobile manipulators."""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from mjxplan.collision.checker import Checker
from mjxplan.kautham import problem_file as kautham
from mjxplan.kautham import se3_base
from mjxplan.kautham import taskfile as tf

FIX = Path(__file__).resolve().parent / "fixtures" / "kautham"
MORE = Path(__file__).resolve().parents[1].parent / "shared" / "kautham-more" / "demos"
TIAGO = MORE / "OMPL_geo_demos" / "Tiago_kitchen" / "tiago_mobile_counterA_counterB.xml"

# the lshape free-flyer of the se3 fixture, Home turned 0.7 rad about (1, 1, 0): a robot alone, or beside
# a square plate on an R2 base (y in [1, 2]) in one problem
LSHAPE = """  <Robot robot="robots/lshape.urdf" scale="2.0">
    <Limits name="X" min="-1.5" max="1.5" /><Limits name="Y" min="-1.5" max="1.5" /><Limits name="Z" min="-1.5" max="1.5" />
    <Home X="0" Y="0" Z="0" WX="1" WY="1" WZ="0" TH="0.7" />
  </Robot>
"""
SQUARE = """  <Robot robot="robots/square.urdf" scale="1.0">
    <Limits name="X" min="-1.0" max="1.0" /><Limits name="Y" min="1.0" max="2.0" /><Limits name="Z" min="0.0" max="0.0" />
  </Robot>
"""
OBSTACLES = """  <Obstacle obstacle="obstacles/meshes.urdf" scale="0.8">
    <Home TH="1.5707963267948966" WZ="1.0" WY="0.0" WX="0.0" Z="-0.3" Y="0.2" X="0.3" />
  </Obstacle>
"""
LSHAPE_CNTR = "".join(f'  <Control name="l/{c}"><DOF name="lshape/{d}" value="1.0" /></Control>\n'
                      for c, d in zip(("x", "y", "z", "x1", "x2", "x3"), ("X", "Y", "Z", "X1", "X2", "X3")))


def _problem(d: Path, name: str, robots: str, cntr: str, init: str, goal: str) -> Path:
    if not (d / "models").exists():
        shutil.copytree(FIX / "models", d / "models")
    (d / "p" / "controls").mkdir(parents=True, exist_ok=True)
    (d / "p" / "controls" / f"{name}.cntr").write_text(f'<?xml version="1.0"?>\n<ControlSet>\n{cntr}</ControlSet>\n')
    p = d / "p" / f"{name}.xml"
    p.write_text(f"""<?xml version="1.0"?>
<Problem name="{name}">
{robots}{OBSTACLES}  <Controls robot="controls/{name}.cntr" />
  <Planner><Parameters><Name>omplRRTConnect</Name><Parameter name="_Max Planning Time">20</Parameter></Parameters>
    <Queries><Query><Init>{init}</Init><Goal>{goal}</Goal></Query></Queries>
  </Planner>
</Problem>
""")
    return p


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    d = tmp_path_factory.mktemp("se3pair")
    cntr = LSHAPE_CNTR + ('  <Control name="s/x"><DOF name="square/X" value="1.0" /></Control>\n'
                          '  <Control name="s/y"><DOF name="square/Y" value="1.0" /></Control>\n')
    both = _problem(d, "pair", LSHAPE + SQUARE, cntr, "0.1 0.5 0.9 0.3 0.2 0.7 0.2 1.0", "0.9 0.2 0.1 0.9 0.5 0.1 0.8 1.0")
    alone = _problem(d, "alone", LSHAPE, LSHAPE_CNTR, "0.1 0.5 0.9 0.3 0.2 0.7", "0.9 0.2 0.1 0.9 0.5 0.1")
    return kautham.load(both), kautham.load(alone)


def test_euler_chain_inverts():
    rng = np.random.default_rng(0)
    for q in rng.normal(size=(20, 4)):
        q = q / np.linalg.norm(q)
        q2 = se3_base.euler_to_quat(*se3_base.quat_to_euler(q))
        assert abs(abs(np.dot(q, q2)) - 1) < 1e-9


def test_se3_base_in_a_compound_space(pair):
    s, alone = pair
    assert s.meta["kautham"]["space"]["kind"] == "multi" and s.space.kind == "Rn"
    assert s.space.names == ("lshape/x", "lshape/y", "lshape/z", "lshape/yaw", "lshape/pitch", "lshape/roll",
                             "square/x", "square/y")
    assert np.allclose(s.space.low[3:6], (-np.pi, -np.pi / 2, -np.pi))
    # the query: the same lshape pose as the single-robot SE3 problem (Home rotation composed in)
    for a, b in ((s.query.start, alone.query.start), (s.query.goal, alone.query.goal)):
        assert np.allclose(a[:3], b[:3])
        qa = se3_base.euler_to_quat(*a[3:6])
        assert abs(abs(np.dot(qa, [b[6], *b[3:6]])) - 1) < 1e-9
    c = kautham.config_to_controls(s, s.query.goal)
    assert np.allclose(c, s.meta["kautham"]["queries"][0]["goal"], atol=1e-9)


def test_se3_base_collides_as_the_free_flyer_alone(pair):
    s, alone = pair
    ch, ch1 = Checker(s, backend="cpu", copies=4), Checker(alone, backend="cpu", copies=4)
    rng = np.random.default_rng(3)
    se3 = alone.space.sample(rng, 200)
    se3[:, :3] *= 0.4  # near the obstacle: both answers occur
    eul = np.array([se3_base.quat_to_euler([q[6], q[3], q[4], q[5]]) for q in se3])
    q = np.concatenate([se3[:, :3], eul, np.tile([1.0, 2.0], (len(se3), 1))], axis=1)  # plate out of reach
    v, v1 = ch.valid(q), ch1.valid(se3)
    assert 0.1 < v1.mean() < 0.9 and (v == v1).all()
    # robot-robot: the plate inside the L's bar collides although both are free of obstacles
    top = np.r_[0.0, 1.5, 0.0, 0.0, 0.0, 0.0]  # the L upright at y = 1.5, its bar along x from -0.2 to 0.6
    assert ch.valid_one(np.r_[top, -0.9, 1.0]) and not ch.valid_one(np.r_[top, 0.3, 1.5])


def test_se3_base_plans_and_round_trips(pair, tmp_path):
    s, _ = pair
    from mjxplan.kautham.solve import solve_problem

    p = solve_problem(s, time_limit=20)
    assert p.result.solved and p.checker.paths_valid(p.result.path[None], [len(p.result.path)])[0]
    t = tf.read_taskfile(tf.write_taskfile(s, p.result.path, tmp_path / "t.xml", problem=False), s)
    assert all(len(conf) == 14 for conf in t.confs)  # per robot: x y z qx qy qz qw (no joints)
    assert np.allclose(t.path, p.result.path, atol=1e-9)
    s2 = kautham.load(kautham.save(s, tmp_path / "x" / "pair.xml"))
    assert s2.space.names == s.space.names and np.allclose(s2.space.low, s.space.low)
    assert np.allclose(s2.space.high, s.space.high)
    assert np.allclose(s2.query.start, s.query.start) and np.allclose(s2.query.goal, s.query.goal)
    rng = np.random.default_rng(5)
    qs = s.space.sample(rng, 128)
    qs[:, :3] *= 0.4
    ch, ch2 = Checker(s, backend="cpu", copies=4), Checker(s2, backend="cpu", copies=4)
    assert (ch.valid(qs) == ch2.valid(qs)).all()


ARM = """  <Robot robot="robots/arm.urdf" scale="1.0">
    <Limits name="X" min="0.0" max="4.0" /><Limits name="Y" min="0.0" max="2.0" /><Limits name="Z" min="{z0}" max="{z1}" />
    <Home X="0" Y="0" Z="0" WX="0" WY="0" WZ="1" TH="0" />
  </Robot>
"""
ARM_JOINTS = ('  <Control name="arm/j1"><DOF name="arm/link1" value="1.0" /></Control>\n'
              '  <Control name="arm/j2"><DOF name="arm/link2" value="0.5" /></Control>\n')


@pytest.fixture(scope="module", params=["SE2", "SE3"])
def mobile(request, tmp_path_factory):
    """The arm fixture on an SE2 base (x, y, yaw) or on a free-flying one (x, y, z, X1..X3), then both joints."""
    d = tmp_path_factory.mktemp("mobile")
    base = ('  <Offset><DOF name="arm/X1" value="0.0" /><DOF name="arm/X2" value="0.0" /></Offset>\n'
            '  <Control name="arm/x"><DOF name="arm/X" value="1.0" /></Control>\n'
            '  <Control name="arm/y"><DOF name="arm/Y" value="1.0" /></Control>\n')
    if request.param == "SE2":
        cntr = base + '  <Control name="arm/yaw"><DOF name="arm/X3" value="1.0" /></Control>\n' + ARM_JOINTS
        robots, init, goal = ARM.format(z0=0.0, z1=0.0), "0.1 0.2 0.5 0.5 0.5", "0.9 0.2 0.75 0.8 0.3"
    else:
        cntr = (base.replace('value="0.0"', 'value="0.5"') + LSHAPE_CNTR.replace("lshape/", "arm/").replace("l/", "arm/")
                .split("\n", 2)[2] + ARM_JOINTS)
        robots, init, goal = ARM.format(z0=0.0, z1=1.0), "0.1 0.2 0.5 0.3 0.2 0.7 0.5 0.5", "0.9 0.2 0.6 0.9 0.5 0.1 0.8 0.3"
    return kautham.load(_problem(d, f"mm_{request.param}", robots, cntr, init, goal))


def test_mobile_manipulator_space(mobile):
    s = mobile
    base = s.meta["kautham"]["space"]["parts"][0]["base"]
    want = ("x", "y", "yaw") if base == "SE2" else ("x", "y", "z", "yaw", "pitch", "roll")
    assert s.space.names == tuple(f"arm/{n}" for n in (*want, "j1", "j2"))
    assert np.allclose(kautham.config_to_controls(s, s.query.goal), s.meta["kautham"]["queries"][0]["goal"])


def test_mobile_manipulator_export_round_trip(mobile, tmp_path):
    s = mobile
    files = kautham.problem_files(s, tmp_path / "mm.xml")
    cntr = next(t for p, t in files.items() if p.name == "mm_robot.cntr")
    names = [line.split('"')[1] for line in cntr.splitlines() if "<Control " in line]
    assert names[-2:] == ["arm/j1", "arm/j2"]  # Kautham's order: the base's controls, then the joints
    s2 = kautham.load(kautham.save(s, tmp_path / "mm.xml"))
    assert s2.space.names == s.space.names
    assert np.allclose(s2.space.low, s.space.low) and np.allclose(s2.space.high, s.space.high)
    assert np.allclose(s2.query.start, s.query.start) and np.allclose(s2.query.goal, s.query.goal)
    qs = s.space.sample(np.random.default_rng(2), 128)
    ch, ch2 = Checker(s, backend="cpu", copies=4), Checker(s2, backend="cpu", copies=4)
    v = ch.valid(qs)
    assert 0 < v.mean() < 1 and (v == ch2.valid(qs)).all()
    path = np.stack([s.query.start, s.query.goal])
    t = tf.read_taskfile(tf.write_taskfile(s2, path, tmp_path / "t.xml", problem=False), s2)
    assert all(len(c) == 7 + 3 for c in t.confs) and np.allclose(t.path, path)  # base pose, link1 link2 tool


@pytest.mark.slow
@pytest.mark.skipif(not TIAGO.is_file(), reason="../shared/kautham-more is absent")
def test_tiago_export_round_trip(tmp_path):
    """TIAGo in the kitchen (its arm held by the controls' offsets): the same space, query and collisions."""
    s = kautham.load(TIAGO)
    s2 = kautham.load(kautham.save(s, tmp_path / "tiago.xml"))
    assert s2.space == s.space
    assert np.allclose(s2.query.start, s.query.start) and np.allclose(s2.query.goal, s.query.goal)
    qs = s.space.sample(np.random.default_rng(0), 100)
    v = Checker(s, backend="cpu").valid(qs)
    assert 0 < v.mean() < 1 and (v == Checker(s2, backend="cpu").valid(qs)).all()


def _census():
    import importlib.util

    spec = importlib.util.spec_from_file_location("kautham_census", FIX.parents[2] / "benchmarks" / "kautham_census.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_census_classifies_planners_and_skips_non_problems(tmp_path):
    census = _census()
    d = tmp_path / "demos"
    d.mkdir()
    (d / "a.xml").write_text('<Problem><Robot robot="r.urdf"/><Robot robot="s.urdf"/><Planner><Parameters>'
                             '<Name>omplcRRT</Name><Parameter name="_Max Planning Time">5</Parameter>'
                             '<Parameter name="Range">0.1</Parameter></Parameters></Planner></Problem>')
    (d / "b.xml").write_text('<Problem><Robot robot="r.urdf"/><Planner><Parameters><Name>omplRRTConnect</Name>'
                             '<Parameter name="Max Planning Time">2</Parameter></Parameters></Planner></Problem>')
    (d / "c.xml").write_text('<Benchmark filename="x.log"/>')
    rows = [census.census_row(p, census.supported_planners(), load=False) for p in census.xml_files([d])]
    by = {Path(r["file"]).name: r for r in rows}
    assert by["a.xml"]["robots"] == 2 and by["a.xml"]["time"] == 5 and by["a.xml"]["params"] == {"Range": 0.1}
    assert by["a.xml"]["class"] == "planner omplcRRT not supported"
    assert by["b.xml"]["class"] == "supported" and by["b.xml"]["time"] == 2
    assert by["c.xml"]["class"].startswith("not a problem")
    assert dict(census.tally(rows)) == {"planner omplcRRT not supported": 1, "supported": 1}
    assert "| a.xml | 2 |" in census.format_rows(rows, markdown=True).replace(str(d) + "/", "")


@pytest.mark.skipif(not MORE.is_dir(), reason="../shared/kautham-more is absent")
def test_census_of_the_shared_demos(capsys):
    census = _census()
    assert census.main(["--no-load", str(MORE.parent), str(MORE.parents[1] / "kautham")]) == 0
    out = capsys.readouterr().out
    assert "omplRRTStarPMD" in out and "not a problem (<Benchmark>)" in out
    tally = out.split("tally (problem files):")[1]
    assert sum(int(line.split()[0]) for line in tally.strip().splitlines()) >= 18


def test_decoded_taskfile_problem_carries_the_path_query(mobile, tmp_path):
    """`mjxplan decode` writes a taskfile and the problem beside it: a mobile manipulator's opens with the query."""
    s = mobile
    rng = np.random.default_rng(4)
    a, b = s.space.sample(rng, 2)
    out = tf.write_taskfile(s, np.stack([a, b]), tmp_path / "task.xml")
    s2 = kautham.load(tf.problem_path_for(out))
    assert np.allclose(s2.query.start, a) and np.allclose(s2.query.goal, b)


def test_planar_free_flyer_leaves_out_the_fixed_axis(tmp_path):
    """An SE3 base whose controls never move z: coordinates x y yaw pitch roll, the height kept on export."""
    cntr = LSHAPE_CNTR + '  <Control name="s/x"><DOF name="square/X" value="1.0" /></Control>\n'
    flat = LSHAPE.replace('<Limits name="Z" min="-1.5" max="1.5" />', '<Limits name="Z" min="0.3" max="0.3" />')
    # a turned Home would mix z into the moved axes (Kautham's limits are in the Home frame); a fixed axis stays at Home
    flat = flat.replace('TH="0.7"', 'TH="0.0"').replace('Z="0" WX', 'Z="0.3" WX')
    s = kautham.load(_problem(tmp_path, "flat", flat + SQUARE, cntr, "0.1 0.5 0.5 0.3 0.2 0.7 0.2",
                              "0.9 0.2 0.5 0.9 0.5 0.1 0.8"))
    assert s.space.names[:5] == ("lshape/x", "lshape/y", "lshape/yaw", "lshape/pitch", "lshape/roll")
    conf = tf.config_to_conf(s, s.query.start)
    assert np.isclose(conf[2], 0.3)  # the lshape's z: its Home's
    s2 = kautham.load(kautham.save(s, tmp_path / "x" / "flat.xml"))
    assert s2.space.names == s.space.names and np.allclose(s2.query.goal, s.query.goal)
    assert np.allclose(tf.config_to_conf(s2, s.query.goal), tf.config_to_conf(s, s.query.goal))
