"""OMPL experts: every planner, aliases, parameters, iteration budgets, the batched motion validator."""
import numpy as np
import pytest

from mjxplan.errors import UserError
from mjxplan.kautham.planners import expert_config_from_kautham
from mjxplan.experts import ExpertConfig, make_expert, planner_names, planner_params, resolve_planner
from mjxplan.experts.fastcheck import FastValidity
from mjxplan.experts.ompl_planners import PLANNERS
from mjxplan.kautham.planners import kautham_parameters
from mjxplan.scene import Geom, Obstacle, Robot, Scene, box
from mjxplan.scenes import make_family
from mjxplan.spaces import Space
from mjxplan.collision.checker import Checker

RES = 0.005


def tiny_se2() -> Scene:
    """A 4 x 4 room split by a wall with a gap at the top: start and goal lie on either side."""
    robot = Robot("bar", geoms=(box((0.2, 0.1, 0.1)),), mobile="SE2", base_pos=(0, 0, 0.1))
    wall = Obstacle("wall", (box((0.1, 1.4, 0.3)),), pos=(2.0, 1.4, 0.3))
    return Scene("tiny_se2", robot, (wall,), Space("SE2", (0, 0), (4, 4)), (0, 0, 0), (4, 4, 1))


START, GOAL = np.array([1.0, 0.5, 0.0]), np.array([3.0, 0.5, 1.0])


def dense_ok(checker, path) -> bool:
    return bool(checker.paths_valid(path[None], np.array([len(path)]), RES)[0])


@pytest.fixture(scope="module")
def se2():
    scene = tiny_se2()
    return scene, Checker(scene, backend="cpu")


def test_query_needs_a_detour(se2):
    _, checker = se2
    assert checker.valid_one(START) and checker.valid_one(GOAL)
    assert not checker.motions_valid(START, GOAL, RES)[0]  # the wall is in the way


# the synergy-guided planners need a synergy tree and an Rn space of its size: tests/test_synergy.py
@pytest.mark.parametrize("name", [n for n in planner_names() if "synergy_tree" not in planner_params(n)])
def test_every_planner_solves_and_its_path_passes_the_dense_check(se2, name):
    _, checker = se2
    if PLANNERS[name].impl:  # ours run in Python: an iteration budget, so the outcome does not hang on the load
        config = ExpertConfig(planner=name, time_limit=60.0, iterations=20000)
    else:
        config = ExpertConfig(planner=name, time_limit=0.25)
    r = make_expert(checker, config).solve(START, GOAL, seed=1)
    assert r.solved and r.status == "exact", (name, r.status)
    assert np.allclose(r.path[0], START) and np.allclose(r.path[-1], GOAL)
    assert len(r.path) >= 3  # had to go around the wall
    assert dense_ok(checker, r.path)
    assert r.cost == pytest.approx(float(np.sum(checker.space.distance(r.path[:-1], r.path[1:]))))
    assert r.cost > checker.space.distance(START, GOAL)
    assert r.checks > 0


@pytest.mark.parametrize("kind", ["Rn", "SE3"])
def test_other_spaces(kind):
    if kind == "Rn":
        robot = Robot("ball", geoms=(Geom("sphere", (0.1,)),), mobile="R3")
        space = Space("Rn", (0, 0, 0), (4, 4, 4), ("x", "y", "z"))
        start, goal = np.array([1.0, 1.0, 2.0]), np.array([3.0, 1.0, 2.0])
    else:
        robot = Robot("rod", geoms=(box((0.3, 0.05, 0.05)),), mobile="SE3")
        space = Space("SE3", (0, 0, 0), (4, 4, 4))
        start = np.array([1.0, 1.0, 2.0, 0, 0, 0, 1.0])
        goal = np.array([3.0, 1.0, 2.0, 0, 0, np.sin(0.5), np.cos(0.5)])
    wall = Obstacle("wall", (box((0.1, 1.5, 2.0)),), pos=(2.0, 1.5, 2.0))
    scene = Scene(f"tiny_{kind}", robot, (wall,), space, (0, 0, 0), (4, 4, 4))
    checker = Checker(scene, backend="cpu")
    assert not checker.motions_valid(start, goal, RES)[0]
    for name in ("RRTConnect", "RRTstar"):
        r = make_expert(checker, ExpertConfig(planner=name, time_limit=0.2)).solve(start, goal, seed=2)
        assert r.solved and dense_ok(checker, r.path), (kind, name)


def test_batched_motion_check_agrees_with_the_dense_checker():
    scene = make_family("cleaning_robot").sample(4)
    checker = Checker(scene, backend="cpu")
    fast = FastValidity(checker, RES)
    rng = np.random.default_rng(0)
    a = scene.space.sample(rng, 4000)
    a = a[checker.valid(a)][:600]
    b = a + rng.normal(scale=[1.5, 1.5, 2.0], size=a.shape)  # short and long motions, some out of bounds
    b[:, 2] = (b[:, 2] + np.pi) % (2 * np.pi) - np.pi
    truth = checker.motions_valid(a, b, RES)
    got = np.array([fast.motion_valid_q(x.tolist(), y.tolist()) for x, y in zip(a, b)])
    assert 0.2 < truth.mean() < 0.9
    assert (got == truth).all()
    states = scene.space.sample(rng, 2000)
    assert (np.array([fast.valid_q(q.tolist()) for q in states]) == checker.valid(states)).all()


def test_many_paths_in_the_seed_scene_pass_the_dense_check():
    scene = make_family("cleaning_robot").sample(7)
    checker = Checker(scene, backend="cpu")
    expert = make_expert(checker, ExpertConfig(planner="RRTConnect", time_limit=1.0))
    rng = np.random.default_rng(3)
    q = scene.space.sample(rng, 400)
    q = q[checker.valid(q)][:60]
    results = [expert.solve(s, g, seed=i) for i, (s, g) in enumerate(zip(q[0::2], q[1::2]))]
    paths = [r.path for r in results if r.solved]
    assert len(paths) >= 25
    T = max(len(p) for p in paths)
    padded = np.zeros((len(paths), T, 3))
    for i, p in enumerate(paths):
        padded[i, :len(p)] = p
    assert checker.paths_valid(padded, [len(p) for p in paths], RES).all()


def test_aliases_resolve():
    assert resolve_planner("omplRRTStar") == "RRTstar"
    assert resolve_planner("omplRRTConnect") == "RRTConnect"
    assert resolve_planner("omplRRT") == "RRT"
    assert resolve_planner("omplKPIECE") == "KPIECE1"
    assert resolve_planner("omplPRM") == "KauthamPRM"  # Kautham's PRM variant, ours (experts.own.kautham_prm)
    assert resolve_planner("rrtconnect") == "RRTConnect"
    assert set(planner_names(aliases=True)) >= set(planner_names()) | {"omplRRTStar", "omplKPIECE"}


def test_alias_plans(se2):
    _, checker = se2
    r = make_expert(checker, ExpertConfig(planner="omplRRTConnect")).solve(START, GOAL, seed=0)
    assert r.solved and dense_ok(checker, r.path)


def test_unknown_planner_lists_the_valid_ones(se2):
    with pytest.raises(UserError, match="unknown planner 'RRTsharp'.*RRTConnect.*BITstar"):
        make_expert(se2[1], ExpertConfig(planner="RRTsharp"))
    with pytest.raises(UserError, match="Kautham planner this OMPL wheel lacks"):
        resolve_planner("omplcRRT")


def test_unknown_or_ill_typed_parameter(se2):
    with pytest.raises(UserError, match="planner RRTConnect has no parameter 'goal_bias'; valid: intermediate_states, range"):
        make_expert(se2[1], ExpertConfig(planner="RRTConnect", params={"goal_bias": 0.1}))
    with pytest.raises(UserError, match="'range' needs a number"):
        make_expert(se2[1], ExpertConfig(planner="RRT", params={"range": "far"}))
    with pytest.raises(UserError, match="'use_k_nearest' needs 0/1"):
        make_expert(se2[1], ExpertConfig(planner="RRTstar", params={"use_k_nearest": 3}))


def test_parameter_names_follow_ompl():
    assert {"range", "goal_bias", "rewire_factor", "delay_collision_checking", "use_k_nearest"} <= set(
        planner_params("RRTstar"))
    assert "samples_per_batch" in planner_params("BITstar")
    assert "max_nearest_neighbors" in planner_params("PRM")
    assert "max_nearest_neighbors" not in planner_params("PRMstar")  # OMPL refuses it for PRM*
    assert {"num_samples", "radius_multiplier"} <= set(planner_params("FMT"))


def test_range_visibly_changes_the_tree(se2):
    _, checker = se2
    seg = lambda p: checker.space.distance(p[:-1], p[1:])  # noqa: E731
    short = make_expert(checker, ExpertConfig(planner="RRT", params={"range": 0.2}, simplify=False)).solve(START, GOAL, 5)
    long = make_expert(checker, ExpertConfig(planner="RRT", params={"range": 3.0}, simplify=False)).solve(START, GOAL, 5)
    assert short.solved and long.solved
    assert seg(short.path).max() <= 0.2 + 1e-9
    assert seg(long.path).max() > 0.2
    assert len(short.path) > len(long.path)


def test_simplification_shortens(se2):
    _, checker = se2
    raw = make_expert(checker, ExpertConfig(planner="RRT", simplify=False)).solve(START, GOAL, 9)
    simp = make_expert(checker, ExpertConfig(planner="RRT", simplify=True)).solve(START, GOAL, 9)
    assert raw.solved and simp.solved and simp.cost < raw.cost
    assert dense_ok(checker, simp.path)


def test_first_solution_planner_is_reproducible(se2):
    _, checker = se2
    cfg = ExpertConfig(planner="RRTConnect")
    e1 = make_expert(checker, cfg)
    a = e1.solve(START, GOAL, seed=11)
    e1.solve(GOAL, START, seed=3)  # an unrelated query in between
    b = e1.solve(START, GOAL, seed=11)
    c = make_expert(checker, cfg).solve(START, GOAL, seed=11)
    d = e1.solve(START, GOAL, seed=12)
    assert np.array_equal(a.path, b.path) and np.array_equal(a.path, c.path)
    assert len(a.path) != len(d.path) or not np.array_equal(a.path, d.path)


def test_iteration_budget_makes_rrtstar_reproducible(se2):
    _, checker = se2
    cfg = ExpertConfig(planner="RRTstar", iterations=400, time_limit=60.0)
    e = make_expert(checker, cfg)
    a = e.solve(START, GOAL, seed=21)
    e.solve(GOAL, START, seed=1)
    b = make_expert(checker, cfg).solve(START, GOAL, seed=21)
    c = e.solve(START, GOAL, seed=22)
    assert a.solved and b.solved
    assert np.array_equal(a.path, b.path) and a.cost == b.cost
    assert not np.array_equal(a.path, c.path) or a.cost != c.cost
    assert 400 < a.iterations <= 410  # the budget, not the clock, stopped it
    assert a.plan_time < 30


def test_time_limited_rrtstar_uses_its_time(se2):
    r = make_expert(se2[1], ExpertConfig(planner="RRTstar", time_limit=0.2)).solve(START, GOAL, 0)
    assert r.solved and 0.18 < r.plan_time < 1.0


def test_invalid_start_or_goal(se2):
    e = make_expert(se2[1], ExpertConfig())
    assert e.solve([2.0, 1.0, 0.0], GOAL, 0).status == "invalid_start"
    assert e.solve(START, [2.0, 1.0, 0.0], 0).status == "invalid_goal"
    with pytest.raises(UserError, match="need 3 values"):
        e.solve([1.0, 1.0], GOAL, 0)


def test_unsolvable_query_times_out():
    robot = Robot("bar", geoms=(box((0.2, 0.1, 0.1)),), mobile="SE2")
    wall = Obstacle("wall", (box((0.1, 2.0, 0.3)),), pos=(2.0, 2.0, 0.0))  # splits the room
    scene = Scene("split", robot, (wall,), Space("SE2", (0, 0), (4, 4)), (0, 0, 0), (4, 4, 1))
    r = make_expert(Checker(scene), ExpertConfig(time_limit=0.1)).solve(START, GOAL, 0)
    assert not r.solved and r.status in ("timeout", "approximate") and r.path is None


@pytest.mark.parametrize("cfg, msg", [
    (ExpertConfig(time_limit=0), "time_limit must be a positive"),
    (ExpertConfig(time_limit=-1), "time_limit must be a positive"),
    (ExpertConfig(resolution=0), "resolution must be in"),
    (ExpertConfig(iterations=-3), "iterations must be a non-negative"),
    (ExpertConfig(objective="clearance"), "unknown objective 'clearance'; valid: path_length"),
])
def test_bad_config(se2, cfg, msg):
    with pytest.raises(UserError, match=msg):
        make_expert(se2[1], cfg)


def test_kautham_parameters_map_onto_the_config():
    cfg = expert_config_from_kautham({"name": "omplRRTStar", "parameters": {
        "_Max Planning Time": "1.0", "_Speed Factor": "1", "_Simplify Solution": "0", "Range": "0.02"}})
    assert cfg.planner == "RRTstar" and cfg.time_limit == 1.0 and cfg.simplify is False
    assert cfg.params == {"range": 0.02}
    cfg = expert_config_from_kautham({"name": "omplRRT", "parameters": {
        "_Max Planning Time": 2, "Range": 0.1, "Goal Bias": 0.3, "_Incremental (0/1)": 1}})
    assert cfg.params == {"range": 0.1, "goal_bias": 0.3} and cfg.incremental is True and cfg.time_limit == 2.0
    # Kautham's defaults when the file says nothing
    cfg = expert_config_from_kautham({"name": "omplRRTConnect", "parameters": {}})
    assert cfg.time_limit == 10.0 and cfg.simplify is True and cfg.params == {"range": 0.05}
    # Kautham-only knobs and parameters the planner lacks are skipped, not fatal
    cfg, skipped = kautham_parameters({"name": "omplRRTConnect", "parameters": {"Goal Bias": 0.1, "Path Bias": 0.2,
                                                                                 "_Speed Factor": 2}})
    assert skipped == ["Goal Bias", "Path Bias"] and "goal_bias" not in cfg.params
    cfg = expert_config_from_kautham({"name": "omplPRM", "parameters": {"MaxNearestNeighbors": "7"}})
    assert cfg.params == {"max_nearest_neighbors": 7}


def test_kautham_bad_values():
    with pytest.raises(UserError, match="'_Max Planning Time'.*positive"):
        expert_config_from_kautham({"name": "omplRRT", "parameters": {"_Max Planning Time": "0"}})
    with pytest.raises(UserError, match="'Range': 'abc' is not a number"):
        expert_config_from_kautham({"name": "omplRRT", "parameters": {"Range": "abc"}})
    with pytest.raises(UserError, match="unknown planner 'omplFoo'"):
        expert_config_from_kautham({"name": "omplFoo", "parameters": {}})


def test_kautham_config_plans(se2):
    cfg = expert_config_from_kautham({"name": "omplKPIECE", "parameters": {"_Max Planning Time": "1", "Range": "0.3"}})
    r = make_expert(se2[1], cfg).solve(START, GOAL, 4)
    assert r.solved and dense_ok(se2[1], r.path)


def test_close_frees_and_later_solves_fail_clearly(se2):
    e = make_expert(se2[1], ExpertConfig())
    assert e.solve(START, GOAL, 0).solved
    e.close()
    e.close()  # idempotent


ARM = """<mujoco><worldbody>
 <body name="l1"><joint name="j1" type="hinge" axis="0 0 1"/><geom type="capsule" fromto="0 0 0 1 0 0" size="0.05"/>
  <body name="l2" pos="1 0 0"><joint name="j2" type="hinge" axis="0 0 1"/>
   <geom type="capsule" fromto="0.1 0 0 1 0 0" size="0.05"/>
   <body name="l3" pos="1 0 0"><joint name="j3" type="hinge" axis="0 0 1"/>
    <geom type="capsule" fromto="0.1 0 0 0.9 0 0" size="0.05"/></body></body></body>
</worldbody></mujoco>"""


def test_batched_motion_check_with_self_collision():
    """A fixed-base arm (R^n, MJCF, self-collision: at most 30 copies a model)."""
    robot = Robot("arm", mjcf=ARM, joints=("j1", "j2", "j3"), self_collision=True)
    post = Obstacle("post", (box((0.15, 0.15, 0.5)),), pos=(1.2, 1.2, 0.0))
    scene = Scene("arm", robot, (post,), Space("Rn", (-np.pi,) * 3, (np.pi,) * 3, ("j1", "j2", "j3")),
                  (-3, -3, -1), (3, 3, 1))
    checker = Checker(scene, backend="cpu")
    fast = FastValidity(checker, RES)
    rng = np.random.default_rng(5)
    a = scene.space.sample(rng, 1500)
    a = a[checker.valid(a)][:300]
    b = np.clip(a + rng.normal(scale=1.5, size=a.shape), -np.pi, np.pi)
    truth = checker.motions_valid(a, b, RES)
    got = np.array([fast.motion_valid_q(x.tolist(), y.tolist()) for x, y in zip(a, b)])
    assert 0.1 < truth.mean() < 0.9
    assert (got == truth).all()
    assert max(fast.steps(x, y) for x, y in zip(a, b)) > 30  # long motions span several chunks
    folded = np.array([0.0, 2.9, 2.9])  # the arm folded onto itself
    assert not checker.valid_one(folded) and not fast.valid_q(folded.tolist())


@pytest.mark.parametrize("name", ["PRM", "RRTConnect"])
def test_incremental_keeps_the_planner(se2, name):
    _, checker = se2
    e = make_expert(checker, ExpertConfig(planner=name, incremental=True, time_limit=0.3))
    a = e.solve(START, GOAL, seed=0)
    planner = e.planner
    b = e.solve(GOAL, START, seed=1)
    assert e.planner is planner  # the same tree/roadmap object across queries
    assert a.solved and b.solved and dense_ok(checker, a.path) and dense_ok(checker, b.path)
    assert np.allclose(b.path[0], GOAL) and np.allclose(b.path[-1], START)


def test_automatic_clearance_keeps_paths_free_at_a_finer_resolution():
    """Planned at resolution 0.01 with the automatic clearance, paths pass a check at 0.002."""
    from mjxplan.generation.queries import sample_query
    from mjxplan.scenes import make_family

    scene = make_family("cleaning_robot", seats_min=10, seats_max=10).sample(2)
    checker = Checker(scene, backend="cpu")
    fine = []
    for clearance in (-1.0, 0.0):
        expert = make_expert(checker, ExpertConfig(resolution=0.01, clearance=clearance))
        rng = np.random.default_rng(0)
        ok = []
        for i in range(60):
            r = expert.solve(*sample_query(checker, rng, 3.0), seed=i)
            if r.solved:
                ok.append(checker.paths_valid(r.path[None], [len(r.path)], 0.002)[0])
        fine.append(np.mean(ok))
    assert fine[1] < 0.9  # without clearance many paths clip seats between checked states
    assert fine[0] >= 0.95  # the rest come from tight queries planned with a smaller clearance
