"""Robot self-collision by Kautham's link rule (collision/link_rule.py) on tiny synthetic URDFs.

Kautham checks links i < j (URDF file order) when j >= i + 2 and link j does not hang from link i.
"""
from __future__ import annotations

import mujoco
import numpy as np
import pytest

from mjxplan.collision import link_rule
from mjxplan.collision.checker import Checker
from mjxplan.collision.compile import build_spec, compile_scene
from mjxplan.formats import models
from mjxplan.scene import Scene
from mjxplan.spaces import Space


def _box(size, xyz=(0, 0, 0), tag="collision"):
    return (f'<{tag}><origin xyz="{xyz[0]} {xyz[1]} {xyz[2]}"/>'
            f'<geometry><box size="{size[0]} {size[1]} {size[2]}"/></geometry></{tag}>')


def _link(name, *cols):
    return f'<link name="{name}">{"".join(cols)}</link>'


def _joint(name, parent, child, kind="revolute", xyz=(0, 0, 0), axis="0 0 1"):
    lim = '<limit lower="-3" upper="3" effort="1" velocity="1"/>' if kind != "fixed" else ""
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz[0]} {xyz[1]} {xyz[2]}"/><axis xyz="{axis}"/>{lim}</joint>')


def _write(tmp_path, name, parts):
    p = tmp_path / f"{name}.urdf"
    p.write_text(f'<robot name="{name}">{"".join(parts)}</robot>')
    return p


def _scene(path, joints=None):
    robot = models.robot_from_urdf(path, joints=joints, self_collision=True)
    n = len(robot.joints)
    return Scene(path.stem, robot, (), Space("Rn", (-3.0,) * n, (3.0,) * n), (-2, -2, -2), (2, 2, 2))


def _valid_at_zero(path, joints=None) -> bool:
    c = Checker(_scene(path, joints), backend="cpu")
    return bool(c.valid_one(np.zeros(len(c.space.low))))


SMALL = (0.1, 0.1, 0.1)
FAR = (1.0, 1.0, 1.0)


def _fingers(spacer_between: bool):
    """Two fingers on one hub, overlapping at q = 0; a spacer link between them in file order or not."""
    links = [_link("base"), _link("hub", _box(SMALL, FAR)),
             _link("f1", _box((0.1, 0.1, 0.1), (0.3, 0, 0)))]
    spacer = [_link("spacer", _box(SMALL, (-1, -1, 1)))]
    links += (spacer if spacer_between else []) + [_link("f2", _box((0.1, 0.1, 0.1), (0.35, 0, 0)))]
    links += [] if spacer_between else spacer
    joints = [_joint("j0", "base", "hub"), _joint("j1", "hub", "f1"), _joint("j2", "hub", "f2"),
              _joint("j3", "hub", "spacer")]
    return links + joints


def test_siblings_adjacent_in_file_order_are_skipped_separated_are_checked(tmp_path):
    adjacent = _write(tmp_path, "adjacent", _fingers(spacer_between=False))
    separated = _write(tmp_path, "separated", _fingers(spacer_between=True))
    assert _valid_at_zero(adjacent)  # f1, f2 consecutive: Kautham skips them (MuJoCo alone would not)
    assert not _valid_at_zero(separated)  # f1 (2) and f2 (4): checked


def test_parent_child_overlap_is_skipped(tmp_path):
    # base (0) and l1 (2) overlap; l1 hangs from the base: skipped. The base is welded to the world,
    # where MuJoCo's filterparent does not apply: without the rule MuJoCo would check them.
    parts = [_link("base", _box((0.4, 0.4, 0.4))), _link("x", _box(SMALL, FAR)),
             _link("l1", _box((0.3, 0.3, 0.3))), _link("l2", _box(SMALL, (-1, 1, 1))),
             _joint("jx", "base", "x"), _joint("j1", "base", "l1"), _joint("j2", "l1", "l2")]
    assert _valid_at_zero(_write(tmp_path, "pc", parts))
    # the same overlap between links that are not parent and child is checked
    other = parts[:4] + [_joint("jx", "base", "x"), _joint("j1", "x", "l1"),
                         _joint("j2", "l1", "l2")]
    assert not _valid_at_zero(_write(tmp_path, "not_pc", other))


def test_fixed_chain_ends_are_checked(tmp_path):
    # A -fixed- B -fixed- C: all welded to the world, MuJoCo alone never checks them; Kautham checks A-C
    parts = [_link("A", _box((0.2, 0.2, 0.2))), _link("B", _box(SMALL, FAR)),
             _link("C", _box((0.2, 0.2, 0.2), (0.1, 0, 0))),
             _link("D", _box(SMALL, (-1, 1, 1))), _link("E", _box(SMALL, (-1, 1, -1))),
             _joint("ab", "A", "B", "fixed"), _joint("bc", "B", "C", "fixed"), _joint("cd", "C", "D"),
             _joint("de", "D", "E")]
    assert not _valid_at_zero(_write(tmp_path, "chain", parts))
    apart = [p.replace('<origin xyz="0.1 0 0"/><geometry><box size="0.2 0.2 0.2"/>',
                       '<origin xyz="0 0 -1"/><geometry><box size="0.2 0.2 0.2"/>') for p in parts]
    assert _valid_at_zero(_write(tmp_path, "chain_apart", apart))


def test_collision_checking_preferred_over_collision(tmp_path):
    big = (0.5, 0.5, 0.5)

    def urdf(name, f2_cols):
        links = [_link("base"), _link("hub", _box(SMALL, FAR)), _link("f1", _box(SMALL, (0.3, 0, 0))),
                 _link("spacer", _box(SMALL, (-1, -1, 1))), _link("f2", *f2_cols)]
        return _write(tmp_path, name, links + [_joint("j0", "base", "hub"), _joint("j1", "hub", "f1"),
                                               _joint("j2", "hub", "f2"), _joint("j3", "hub", "spacer")])

    # <collision> overlaps f1, <collision_checking> does not: Kautham collides the latter
    kept = urdf("kept", [_box(big, (0.3, 0, 0)), _box(SMALL, (0, 1, -1), "collision_checking")])
    assert _valid_at_zero(kept)
    sizes = sorted(float(max(g.size)) for g in models.load_model(kept).geoms)
    assert 0.25 not in sizes  # the big <collision> box is gone
    hit = urdf("hit", [_box(SMALL, (0, 1, -1)), _box(big, (0.3, 0, 0), "collision_checking")])
    assert not _valid_at_zero(hit)
    plain = urdf("plain", [_box(big, (0.3, 0, 0))])
    assert not _valid_at_zero(plain)


def _marker(xyz, size=0.02, kind="revolute"):
    """A base box (0.4 m) and a small marker box fixed to a hub that turns about z: base (0) and marker (2)
    are checked by Kautham's rule, one joint apart."""
    return [_link("base", _box((0.4, 0.4, 0.4))), _link("hub"), _link("marker", _box((size,) * 3, xyz)),
            _link("far", _box(SMALL, FAR)), _joint("j1", "base", "hub", kind), _joint("jm", "hub", "marker", "fixed"),
            _joint("j2", "hub", "far")]


@pytest.mark.parametrize("kind", ["revolute", "fixed"])
def test_a_link_wholly_inside_another_never_collides(tmp_path, kind):
    # Kautham's FCL checks triangle meshes: a marker inside the base box crosses no surface at any angle
    # (MuJoCo's solid boxes would overlap everywhere). Left out of the model: valid on the CPU, batched too.
    path = _write(tmp_path, f"inside_{kind}", _marker((0.05, 0, 0), kind=kind))
    scene = _scene(path)
    from mjxplan.collision import surface_pairs

    never = surface_pairs.never_touching(scene.robot.mjcf, [["base", "hub", "marker", "far"]])
    assert frozenset(("base", "marker")) in never
    assert frozenset(("base", "far")) not in never  # apart: left to MuJoCo's check
    c = Checker(scene, backend="cpu", copies=4)
    q = np.random.default_rng(0).uniform(-3, 3, size=(16, len(scene.space.low)))
    assert c.valid(q).all() and all(c.valid_one(x) for x in q[:4])


def test_a_link_crossing_the_surface_at_some_angle_is_still_checked(tmp_path):
    # the marker pokes out of the base at angle 0 (its x spans 0.17-0.21 of the base's 0.2): kept, invalid there
    path = _write(tmp_path, "poking", _marker((0.19, 0, 0), size=0.04))
    from mjxplan.collision import surface_pairs

    scene = _scene(path)
    assert surface_pairs.never_touching(scene.robot.mjcf, [["base", "hub", "marker", "far"]]) == frozenset()
    assert not Checker(scene, backend="cpu").valid_one(np.zeros(len(scene.space.low)))


def test_the_safety_margin_keeps_a_pair_that_comes_within_it(tmp_path):
    # the marker's surface stays 0.025 m inside the base's: left out at margin 0.01, checked at margin 0.02
    from mjxplan.collision import surface_pairs

    scene = _scene(_write(tmp_path, "margin", _marker((0.0, 0, 0.165), size=0.02)))
    group = [["base", "hub", "marker", "far"]]
    assert surface_pairs.never_touching(scene.robot.mjcf, group, margin=0.01)
    assert not surface_pairs.never_touching(scene.robot.mjcf, group, margin=0.02)


def test_batch_of_copies_agrees_with_single_checks(tmp_path):
    path = _write(tmp_path, "separated", _fingers(spacer_between=True))
    scene = _scene(path)
    c = Checker(scene, backend="cpu", copies=8)
    rng = np.random.default_rng(0)
    q = rng.uniform(-3, 3, size=(64, len(scene.space.low)))
    q[:8] = 0.0  # in self-collision (f1, f2 overlap)
    batch = c.valid(q)
    single = np.array([c.valid_one(x) for x in q])
    assert np.array_equal(batch, single)
    assert batch.any() and not batch.all()


@pytest.mark.parametrize("prune", [False, True])
def test_rule_in_the_compiled_model_matches_mujoco_welds(tmp_path, monkeypatch, prune):
    """The excludes / explicit pairs assume MuJoCo's weld groups; check them against the compiled model.

    prune: the pairs that can never touch (surface_pairs: welded or one hinge apart, boxes far apart)
    are left out as well; without it every pair of Kautham's rule is checked."""
    from mjxplan.collision import surface_pairs

    if not prune:
        monkeypatch.setattr(surface_pairs, "never_touching", lambda *a, **k: frozenset())
    path = _write(tmp_path, "chain", [_link("A", _box(SMALL)), _link("B", _box(SMALL, FAR)),
                                      _link("C", _box(SMALL, (0, 0, 1))), _link("D", _box(SMALL, (0, 1, 1))),
                                      _link("E", _box(SMALL, (1, 1, 0))),
                                      _joint("ab", "A", "B", "fixed"), _joint("bc", "B", "C"),
                                      _joint("cd", "C", "D", "fixed"), _joint("de", "D", "E")])
    scene = _scene(path)
    c = compile_scene(scene, copies=3)
    m = c.model
    order = ["A", "B", "C", "D", "E"]
    parent = {"B": "A", "C": "B", "D": "C", "E": "D"}
    never = surface_pairs.never_touching(scene.robot.mjcf, [order])
    if prune:  # A-C welded to B... no pair is enclosed: apart ones are left to MuJoCo's check
        assert never == frozenset()
    for k in range(3):
        ids = {n: m.body(f"r{k}_{n}").id for n in order}
        for i, a in enumerate(order):
            for b in order[i + 1:]:
                want = link_rule.kautham_checks(order, parent, a, b) and frozenset((a, b)) not in never
                assert _mujoco_checks(m, ids[a], ids[b]) == want, (k, a, b)
    # no pair or exclude joins two copies
    copy_of = c.geom_copy
    assert all(copy_of[g1] == copy_of[g2] for g1, g2 in zip(m.pair_geom1, m.pair_geom2))


def _mujoco_checks(m, b1, b2) -> bool:
    """Would mj_collision test bodies b1, b2 (by explicit pair, or through its filters)?"""
    g1 = set(range(m.body_geomadr[b1], m.body_geomadr[b1] + m.body_geomnum[b1]))
    g2 = set(range(m.body_geomadr[b2], m.body_geomadr[b2] + m.body_geomnum[b2]))
    if any({a, b} <= (g1 | g2) and (a in g1) != (b in g1) for a, b in zip(m.pair_geom1, m.pair_geom2)):
        return True
    sig = (min(b1, b2) << 16) + max(b1, b2)
    if sig in set(m.exclude_signature):
        return False
    w1, w2 = m.body_weldid[b1], m.body_weldid[b2]
    p1, p2 = m.body_weldid[m.body_parentid[w1]], m.body_weldid[m.body_parentid[w2]]
    return not (w1 == w2 or (w1 and w2 and (w1 == p2 or w2 == p1)))


def test_mjcf_robots_and_generated_scenes_keep_mujoco_filters(tmp_path):
    """No record, no change: a robot given as MJCF gets neither excludes nor explicit pairs."""
    path = _write(tmp_path, "adjacent", _fingers(spacer_between=False))
    robot = models.robot_from_urdf(path, self_collision=True)
    assert link_rule.LINKS_TEXT in robot.mjcf
    spec = mujoco.MjSpec.from_string(robot.mjcf)
    link_rule.take(spec)
    from dataclasses import replace

    scene = replace(_scene(path), robot=replace(robot, mjcf=spec.to_xml()))
    m = build_spec(scene, 2).compile()
    assert m.npair == 0 and m.nexclude == 0


def _compound(robots):
    """Robots side by side in one articulated robot, as kautham.multi_robot assembles them."""
    from mjxplan.scene import Robot

    spec = mujoco.MjSpec()
    top = spec.worldbody.add_body(name="robots")
    groups, joints = [], []
    for name, r, pos in robots:
        child = mujoco.MjSpec.from_string(r.mjcf)
        groups += link_rule.take(child, name + "_")
        top.add_body(name=name + "mount", pos=list(pos)).add_frame().attach_body(child.worldbody.first_body(),
                                                                                  name + "_", "")
        joints += [name + "_" + j for j in r.joints]
    link_rule.record(spec, groups)
    robot = Robot("pair", mjcf=spec.to_xml(), joints=tuple(joints), self_collision=True)
    n = len(joints)
    return Scene("pair", robot, (), Space("Rn", (-3.0,) * n, (3.0,) * n), (-2, -2, -2), (2, 2, 2))


def test_two_robots_always_checked_rule_within_each(tmp_path):
    # each robot alone is valid at 0 (its fingers are consecutive); 0.15 apart only their bases
    # overlap: both are welded to the world, which MuJoCo alone never checks; Kautham does
    path = _write(tmp_path, "adjacent", _fingers(spacer_between=False))
    base = [_link("base", _box((0.2, 0.2, 0.2)))]
    arm = _write(tmp_path, "arm", base + _fingers(spacer_between=False)[1:])
    a = models.robot_from_urdf(arm, self_collision=True)
    far = _compound([("a", a, (0, 0, 0)), ("b", a, (0, 0, 3))])
    bases = _compound([("a", a, (0, 0, 0)), ("b", a, (0, 0, 0.15))])
    for sc, want in ((far, True), (bases, False)):
        c = Checker(sc, backend="cpu", copies=4)
        q = np.zeros((6, len(sc.space.low)))
        assert bool(c.valid_one(q[0])) == want
        assert np.array_equal(c.valid(q), np.full(6, want))  # copies still never collide with each other
    # the rule within each robot still holds: separated fingers collide in the compound too
    s = models.robot_from_urdf(_write(tmp_path, "separated", _fingers(spacer_between=True)), self_collision=True)
    mixed = _compound([("a", models.robot_from_urdf(path, self_collision=True), (0, 0, 0)), ("b", s, (0, 0, 5))])
    assert not Checker(mixed, backend="cpu").valid_one(np.zeros(len(mixed.space.low)))


def test_kautham_two_robot_demo_checks_robot_robot():
    """The real path (kautham.multi_robot): two minicubes on one point collide with each other."""
    from pathlib import Path

    from mjxplan.collision.why import collisions
    from mjxplan.kautham.service import open_problem

    f = (Path(__file__).resolve().parents[2] / "shared" / "kautham-more" / "demos" / "OMPL_geo_demos"
         / "coupledminicubes" / "OMPL_RRTStar_2minicubes-cluttered2D_xy.xml")
    if not f.is_file():
        pytest.skip("shared Kautham demos not present")
    scene = open_problem(f)._scene
    c = Checker(scene, backend="cpu")
    q = np.asarray(scene.query.start, dtype=float)
    assert c.valid_one(q)
    q[2:4] = q[0:2]
    assert collisions(c, q) == ["link minicubeRed_mount with link minicube_mount"]


@pytest.mark.slow
@pytest.mark.parametrize("case", ["adjacent", "separated", "chain", "inside"])
def test_mjx_checker_agrees_with_cpu(tmp_path, case):
    """MJX honours the excludes (adjacent), the explicit pairs (chain: A-C always overlap) and the pairs
    left out (inside: a marker wholly inside the base)."""
    from mjxplan.collision.mjx_checker import BatchChecker

    if case == "chain":
        parts = [_link("A", _box((0.2, 0.2, 0.2))), _link("B", _box(SMALL, FAR)),
                 _link("C", _box((0.2, 0.2, 0.2), (0.1, 0, 0))), _link("D", _box(SMALL, (-1, 1, 1))),
                 _joint("ab", "A", "B", "fixed"), _joint("bc", "B", "C", "fixed"), _joint("cd", "C", "D"),
                 _link("E", _box(SMALL, (-1, 1, -1))), _joint("de", "D", "E")]
    elif case == "inside":
        parts = _marker((0.05, 0, 0))
    else:
        parts = _fingers(spacer_between=case == "separated")
    scene = _scene(_write(tmp_path, case, parts))
    rng = np.random.default_rng(1)
    q = rng.uniform(-3, 3, size=(64, len(scene.space.low)))
    q[:8] = 0.0
    cpu = Checker(scene, backend="cpu").valid(q)
    mjx = BatchChecker([scene]).valid(np.zeros(len(q), dtype=np.int32), q)
    assert np.array_equal(cpu, np.asarray(mjx))
    assert bool(cpu[0]) == (case in ("adjacent", "inside"))


ONE_JOINT = """<?xml version="1.0"?>
<robot name="onejoint">
  <link name="base"><collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link>
  <link name="post"><collision><origin xyz="0.6 0 0.3"/><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link>
  <link name="hub"/>
  <link name="bar"><collision><origin xyz="0.4 0 0"/><geometry><box size="0.8 0.04 0.04"/></geometry></collision></link>
  <joint name="bp" type="fixed"><parent link="base"/><child link="post"/></joint>
  <joint name="j1" type="revolute"><parent link="base"/><child link="hub"/><origin xyz="0 0 0.3"/><axis xyz="0 0 1"/>
    <limit lower="-1.6" upper="1.6" effort="1" velocity="1"/></joint>
  <joint name="hb" type="fixed"><parent link="hub"/><child link="bar"/></joint>
</robot>
"""


def test_a_kautham_robot_with_one_planned_joint_checks_its_links(tmp_path):
    # Kautham checks every robot's own links, one planned joint or many: the bar (3) hits the post (1)
    from mjxplan.kautham import problem_file

    (tmp_path / "models" / "robots").mkdir(parents=True)
    (tmp_path / "models" / "robots" / "onejoint.urdf").write_text(ONE_JOINT)
    (tmp_path / "p" / "controls").mkdir(parents=True)
    (tmp_path / "p" / "controls" / "one.cntr").write_text(
        '<?xml version="1.0"?>\n<ControlSet><Control name="c"><DOF name="onejoint/hub" value="1.0"/></Control>'
        "</ControlSet>\n")
    problem = tmp_path / "p" / "one.xml"
    problem.write_text('<?xml version="1.0"?>\n<Problem name="one"><Robot robot="robots/onejoint.urdf" scale="1"/>'
                       '<Controls robot="controls/one.cntr"/><Planner><Parameters><Name>omplRRTConnect</Name>'
                       '</Parameters><Queries><Query><Init>0.0</Init><Goal>1.0</Goal></Query></Queries>'
                       "</Planner></Problem>\n")
    scene = problem_file.load(problem)
    assert scene.robot.joints == ("j1",) and scene.robot.self_collision
    c = Checker(scene, backend="cpu")
    assert not c.valid_one(np.array([0.0]))  # the bar along x, through the post
    assert c.valid_one(np.array([1.5]))
