"""Kautham's synergy trees and our FOS planners (kautham/synergy.py, experts/own/fos*.py)."""
import shutil
from pathlib import Path

import numpy as np
import pytest

from mjxplan.errors import UserError
from mjxplan.kautham.synergy import read_synergy_tree

DEMOS = Path(__file__).resolve().parents[1].parent / "shared" / "kautham-more" / "demos"
SYN = DEMOS / "OMPL_geo_demos" / "Synergies"
DEMO = SYN / "artificialRRTStar.xml"
TREE = SYN / "controls" / "artificialSynergyTree.xml"
needs_demo = pytest.mark.skipif(not DEMO.is_file(), reason="../shared/kautham-more is absent")

GOOD = """<?xml version="1.0"?>
<Position>
  <Limits min="-1" max="1" /><Limits min="-1" max="1" />
  <ControlSet><Offset><DOF value="0.5" /><DOF value="0.5" /></Offset>
    <Control eigValue="1"><DOF value="1" /><DOF value="0" /></Control>
    <Control eigValue="1"><DOF value="0" /><DOF value="1" /></Control></ControlSet>
</Position>
<Velocity>
  <Limits max="1" /><Limits max="1" />
  <Tree><Root axis="AXIS" location="0.5"><Left synergy="0" /><Right synergy="1" /></Root></Tree>
  <ControlSet><Offset><DOF value="1" /><DOF value="0" /></Offset>
    <Control eigValue="EIG0"><DOF value="1" /><DOF value="0" /></Control>
    <Control eigValue="0.1"><DOF value="0" /><DOF value="1" /></Control></ControlSet>
  <ControlSet><Offset><DOF value="0" /><DOF value="1" /></Offset>
    <Control eigValue="0.1"><DOF value="1" /><DOF value="0" /></Control>
    <Control eigValue="0.1"><DOF value="0" /><DOF value="1" /></Control></ControlSet>
</Velocity>
"""


def _write(tmp_path, text, name="tree.xml"):
    p = tmp_path / name
    p.write_text(text)
    return p


@needs_demo
def test_reader_on_kautham_demo_tree():
    t = read_synergy_tree(TREE)
    assert t.dim == 2 and len(t.synergies) == 4
    np.testing.assert_allclose(t.pos_limits, [[-1, 1], [-1, 1]])
    np.testing.assert_allclose(t.synergies[0].offset, [0, -1])
    np.testing.assert_allclose(t.synergies[3].offset, [0, 1])
    # the file's cells: left strip -> synergy 0 (down), middle bottom -> 1 (+x), middle top -> 2, right -> 3 (up)
    x = np.array([[-0.7, 0.7], [0.0, -0.5], [0.0, 0.5], [0.7, 0.7], [3.0, 3.0]])
    assert t.cell(x).tolist() == [0, 1, 2, 3, -1]
    assert t.cell(x, clamp=True)[-1] == 3
    np.testing.assert_allclose(t.field(x[:4]), [[0, -1], [1, 0], [0, 0], [0, 1]])


def test_reader_accepts_the_template(tmp_path):
    t = read_synergy_tree(_write(tmp_path, GOOD.replace("AXIS", "1").replace("EIG0", "0.2")))
    assert t.cell([[0.0, -0.9], [0.0, 0.9]]).tolist() == [0, 1]


@pytest.mark.parametrize("edit, words", [
    (lambda s: s.replace("<Velocity>", "<Velocity"), "malformed"),
    (lambda s: s.split("<Velocity>")[0], "no <Velocity>"),
    (lambda s: s.replace("AXIS", "1").replace("EIG0", "0.05"), "decreasing"),
    (lambda s: s.replace("AXIS", "7").replace("EIG0", "0.2"), "axis="),
    (lambda s: s.replace("AXIS", "1").replace("EIG0", "0.2").replace('synergy="1"', 'synergy="5"'), "synergy"),
    (lambda s: s.replace("AXIS", "1").replace("EIG0", "0.2").replace('<Right synergy="1" />', ""), "<Right>"),
    (lambda s: s.replace("AXIS", "1").replace("EIG0", "abc"), "not a number"),
    (lambda s: s.replace("AXIS", "1").replace("EIG0", "0.2").replace('<Limits max="1" /><Limits max="1" />',
                                                                     '<Limits max="1" />'), "<Limits max=/>"),
    (lambda s: s.replace("AXIS", "1").replace("EIG0", "0.2").replace(
        '<Control eigValue="0.1"><DOF value="0" /><DOF value="1" /></Control></ControlSet>\n  <ControlSet>',
        '<Control eigValue="0.1"><DOF value="0.6" /><DOF value="0.8" /></Control></ControlSet>\n  <ControlSet>', 1),
     "orthogonal"),
])
def test_reader_rejects_broken_files_in_one_line(tmp_path, edit, words):
    p = _write(tmp_path, edit(GOOD))
    with pytest.raises(UserError) as e:
        read_synergy_tree(p)
    msg = str(e.value)
    assert "\n" not in msg and str(p) in msg and words in msg


def test_missing_tree_file_names_it(tmp_path):
    with pytest.raises(UserError, match="nope.xml"):
        read_synergy_tree(tmp_path / "nope.xml")


@needs_demo
def test_upstream_cost_follows_the_field():
    from mjxplan.experts.own.fos import upstream_cost

    t = read_synergy_tree(TREE)
    a = np.array([[0.7, -0.5], [0.7, 0.5], [0.7, -0.5]])  # right strip: the field points up (+y)
    b = np.array([[0.7, 0.5], [0.7, -0.5], [0.9, -0.5]])  # with it, against it, across it
    np.testing.assert_allclose(upstream_cost(t, a, b, 0.01), [0.0, 2.0, 0.2], atol=1e-9)


@needs_demo
def test_fos_steps_follow_the_cell_synergy_where_uniform_steps_do_not():
    from mjxplan.experts.own.fos import fos_steer

    t = read_synergy_tree(TREE)
    rng = np.random.default_rng(3)
    near = np.array([0.0, -0.5])  # the cell of synergy 1: offset +x, half-sizes 0.1
    targets = rng.uniform(-1, 1, size=(2000, 2))
    targets = targets[targets[:, 0] > 0]  # motions not against the synergy (v . b >= 0) are the shaped ones
    fos = np.array([fos_steer(t, rng, q, near, 0.1, 1.0) for q in targets]) - near
    plain = targets - near  # a uniform RRT step has the direction of its target
    def aligned(steps):
        return float(np.mean(np.abs(np.arctan2(steps[:, 1], steps[:, 0])) < 0.35))
    assert aligned(fos) > 0.9  # inside the synergy box around +x
    assert aligned(plain) < 0.5


@needs_demo
def test_fos_rrtstar_solves_the_demo_along_the_synergies_and_reproducibly():
    from mjxplan.kautham.solve import solve_problem

    runs = [solve_problem(DEMO, iterations=600, time_limit=60, seed=5).result for _ in range(2)]
    r = runs[0]
    assert r.solved and r.path.shape[1] == 2
    np.testing.assert_array_equal(runs[0].path, runs[1].path)
    # the file's synergies go down the left, along the bottom and up the right: the path dips below the
    # middle's upper cell, where the length-optimal RRT* (same budget) goes straight across
    assert r.path[:, 1].min() < -0.3
    plain = solve_problem(DEMO, planner="RRTstar", iterations=600, time_limit=60, seed=5).result
    assert plain.solved and plain.path[:, 1].min() > 0.0


@needs_demo
@pytest.mark.parametrize("planner", ["omplFOSRRT", "omplFOSTRRT"])
def test_fos_rrt_and_trrt_solve_the_demo_scene(planner):
    from mjxplan.kautham.solve import solve_problem

    p = solve_problem(DEMO, planner=planner, iterations=5000, time_limit=60, seed=2)
    assert p.result.solved and p.config.params["synergy_tree"].endswith("artificialSynergyTree.xml")
    again = solve_problem(DEMO, planner=planner, iterations=5000, time_limit=60, seed=2).result
    np.testing.assert_array_equal(p.result.path, again.path)


@needs_demo
def test_demo_solves_with_its_own_planner():
    """The file's planner and parameters; an iteration budget (~1/10 of what its own 2 s reach here) keeps
    the test independent of the machine's load (the 2 s are measured by benchmarks/kautham_demos.py)."""
    from mjxplan.kautham.solve import open_problem, solve_problem

    assert open_problem(DEMO).config.time_limit == 2.0
    p = solve_problem(DEMO, iterations=300, time_limit=60)
    assert p.config.planner == "FOSRRTstar" and p.result.solved and p.result.iterations <= 301


@needs_demo
def test_problem_with_a_missing_tree_file_is_one_line_naming_it(tmp_path):
    from mjxplan.kautham.problem_file import load

    (tmp_path / "controls").mkdir()
    shutil.copy(SYN / "controls" / "bigcube_R2.cntr", tmp_path / "controls")
    prob = tmp_path / "p.xml"
    prob.write_text(DEMO.read_text())
    with pytest.raises(UserError) as e:
        load(prob, models_dir=DEMOS / "models")
    assert "artificialSynergyTree.xml" in str(e.value) and "\n" not in str(e.value)


def test_planner_without_or_with_a_missing_tree_says_so(tmp_path):
    from mjxplan.experts import ExpertConfig, make_expert
    from mjxplan.experts.ompl_planners import planner_spec

    assert planner_spec("omplFOSRRTStar").params["synergy_tree"].type is str
    with pytest.raises(UserError, match="needs a file path"):
        planner_spec("FOSRRT").params["synergy_tree"].coerce(3, "FOSRRT")
    checker = _toy_checker()
    with pytest.raises(UserError, match="needs a synergy tree"):
        make_expert(checker, ExpertConfig(planner="FOSRRTstar"))
    with pytest.raises(UserError, match=r"gone\.xml"):
        make_expert(checker, ExpertConfig(planner="FOSRRTstar", params={"synergy_tree": str(tmp_path / "gone.xml")}))


def _toy_checker():
    from mjxplan.collision.checker import Checker
    from mjxplan.scene import Geom, Obstacle, Robot, Scene
    from mjxplan.spaces import Space

    robot = Robot("dot", geoms=(Geom("sphere", (0.02,)),), mobile="R2", base_pos=(0, 0, 0))
    post = Obstacle("post", (Geom("box", (0.05, 0.05, 0.1)),), pos=(0.0, 0.9, 0.0))
    return Checker(Scene("toy", robot, (post,), Space("Rn", (-1.0, -1.0), (1.0, 1.0)), (-1, -1, -0.1), (1, 1, 0.1)),
                   backend="cpu")


def test_fos_rrtstar_solves_a_toy_the_cheap_way(tmp_path):
    from mjxplan.experts import ExpertConfig, make_expert
    from mjxplan.experts.own.fos import upstream_cost

    # two cells split at y = 0: the field points +x below, -x above; start and goal lie above, so the
    # straight motion runs against the field (upstream cost 2 x length) and the cheap way dips below y = 0
    text = GOOD.replace("AXIS", "1").replace("EIG0", "0.2").replace(
        '<Offset><DOF value="0" /><DOF value="1" /></Offset>', '<Offset><DOF value="-1" /><DOF value="0" /></Offset>')
    tree = _write(tmp_path, text)
    cfg = ExpertConfig(planner="FOSRRTstar", params={"synergy_tree": str(tree), "range": 0.2}, iterations=800,
                       time_limit=60, simplify=False)
    expert = make_expert(_toy_checker(), cfg)
    start, goal = np.array([-0.5, 0.3]), np.array([0.5, 0.3])
    r = expert.solve(start, goal, seed=0)
    straight = float(upstream_cost(read_synergy_tree(tree), start[None], goal[None], 0.01)[0])
    assert r.solved and straight == pytest.approx(2.0)
    assert expert.fos_cost < 0.6 * straight and r.path[:, 1].min() < 0.0


def test_vf_direction_turns_towards_the_field_with_the_gain():
    from mjxplan.experts.own.fos import vf_direction

    f, r = np.array([1.0, 0.0]), np.array([0.0, 1.0])
    weak, strong = vf_direction(r, f, 1e-3), vf_direction(r, f, 50.0)
    for v in (weak, strong):
        assert np.linalg.norm(v) == pytest.approx(1.0, abs=1e-6)
    assert np.dot(weak, r) > 0.99  # no gain: the sample's own direction
    assert np.dot(strong, f) > 0.9 and np.dot(strong, f) > np.dot(weak, f)
    np.testing.assert_allclose(vf_direction(f, f, 5.0), f)  # parallel: unchanged


@needs_demo
def test_fos_vfrrt_solves_the_demo_scene_with_kautham_parameters():
    from mjxplan.kautham.planners import kautham_parameters
    from mjxplan.kautham.solve import solve_problem

    cfg, skipped = kautham_parameters({"name": "omplFOSVFRRT", "synergy_tree": str(TREE), "parameters": {
        "Range": 0.1, "Exploration": 0.5, "Initial Lambda": 100, "Use Original Extend (0/1)": 0,
        "Update Frequency": 10, "Inefficiency Threshold": 0.5}})
    assert not skipped and cfg.planner == "FOSVFRRT"
    assert cfg.params == {"synergy_tree": str(TREE), "range": 0.1, "exploration": 0.5, "initial_lambda": 100.0,
                          "original_extend": False, "update_frequency": 10, "inefficiency_threshold": 0.5}
    params = {k: v for k, v in cfg.params.items() if k not in ("synergy_tree", "range")}
    runs = [solve_problem(DEMO, planner="omplFOSVFRRT", iterations=5000, time_limit=60, seed=3, params=params).result
            for _ in range(2)]
    assert runs[0].solved
    np.testing.assert_array_equal(runs[0].path, runs[1].path)


def test_kautham_trrt_names_map_onto_fostrrt():
    from mjxplan.kautham.planners import kautham_parameters

    cfg, skipped = kautham_parameters({"name": "omplFOSTRRT", "parameters": {
        "Init Temp": 0.01, "Temp Change Factor": 1.5, "Max States Failed": 5, "Frontier Node Ratio": 0.2,
        "K Constant": 0.1, "Min Temp": 1e-6, "Frontier Threshold": 0.02}})
    assert not skipped
    assert cfg.params == {"init_temperature": 0.01, "temp_change_factor": 1.5, "max_states_failed": 5,
                          "frontierNodeRatio": 0.2, "k_constant": 0.1, "min_temperature": 1e-6,
                          "frontier_threshold": 0.02}


@needs_demo
def test_tree_path_may_not_escape_the_problem_and_model_folders(tmp_path):
    from mjxplan.kautham.problem_file import load

    (tmp_path / "p" / "controls").mkdir(parents=True)
    shutil.copy(SYN / "controls" / "bigcube_R2.cntr", tmp_path / "p" / "controls")
    shutil.copy(TREE, tmp_path / "outside.xml")
    prob = tmp_path / "p" / "p.xml"
    prob.write_text(DEMO.read_text().replace("controls/artificialSynergyTree.xml", "../outside.xml"))
    with pytest.raises(UserError, match="escapes"):
        load(prob, models_dir=DEMOS / "models")


@needs_demo
def test_a_broken_tree_fails_the_problem_load(tmp_path):
    from mjxplan.kautham.problem_file import load

    (tmp_path / "controls").mkdir()
    shutil.copy(SYN / "controls" / "bigcube_R2.cntr", tmp_path / "controls")
    (tmp_path / "controls" / "artificialSynergyTree.xml").write_text('<Position><Limits min="0" max="1"/></Position>')
    prob = tmp_path / "p.xml"
    prob.write_text(DEMO.read_text())
    with pytest.raises(UserError, match=r"artificialSynergyTree\.xml: synergy tree file has no <Velocity>"):
        load(prob, models_dir=DEMOS / "models")


@needs_demo
def test_saved_problem_carries_its_synergy_tree(tmp_path):
    from mjxplan.kautham.problem_file import load, save

    scene = load(DEMO)
    out = save(scene, tmp_path / "copy.xml")
    again = load(out)
    tree = again.meta["planner"]["synergy_tree"]
    assert Path(tree).parent == (tmp_path / "controls").resolve()
    assert read_synergy_tree(tree).cell([[-0.7, 0.7]]).tolist() == [0]
    assert again.meta["planner"]["name"] == "omplFOSRRTStar"


def test_tree_must_match_the_planning_space(tmp_path):
    from mjxplan.experts.own.fos import load_tree
    from mjxplan.spaces import Space

    tree = _write(tmp_path, GOOD.replace("AXIS", "1").replace("EIG0", "0.2"))
    assert load_tree(str(tree), Space("Rn", (0, 0), (1, 1)), "FOSRRT").dim == 2
    for space in (Space("Rn", (0, 0, 0), (1, 1, 1)), Space("SE2", (0, 0), (1, 1))):
        with pytest.raises(UserError, match="has 2 DOFs"):
            load_tree(str(tree), space, "FOSRRT")


def test_vf_direction_survives_a_vanishing_or_huge_gain():
    from mjxplan.experts.own.fos import vf_direction

    f, r = np.array([1.0, 0.0]), np.array([-0.6, 0.8])
    for lam in (1e-300, 1e-9, 1e-3, 1.0, 1e3, 1e300):
        v = vf_direction(r, f, lam)
        assert np.all(np.isfinite(v)) and np.linalg.norm(v) == pytest.approx(1.0, abs=1e-6)
    np.testing.assert_allclose(vf_direction(r, f, 1e-300), r, atol=1e-6)
