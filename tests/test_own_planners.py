"""Our own implementations of OMPL planners the wheel lacks (experts/own): LazyRRT, TRRT, EST, SBL, pRRT."""
import math

import numpy as np
import pytest

from mjxplan.collision.checker import Checker
from mjxplan.errors import UserError
from mjxplan.experts import ExpertConfig, make_expert, planner_spec, resolve_planner
from mjxplan.experts.own.base import OwnPlanner
from mjxplan.experts.own.tree import Tree
from mjxplan.experts.own.prrt import pRRT
from mjxplan.experts.own.trrt import TRRT
from mjxplan.kautham.planners import kautham_parameters
from mjxplan.scene import Obstacle, Robot, Scene, box
from mjxplan.spaces import Space

from test_experts import GOAL, RES, START, dense_ok, tiny_se2

OURS = ("LazyRRT", "TRRT", "EST", "SBL", "pRRT")


def cfg(name, **kw) -> ExpertConfig:
    """No clearance wrapper (the planner itself comes back) and an iteration budget; the time limit is only a cap."""
    base = dict(planner=name, time_limit=30.0, iterations=50_000, clearance=0.0)
    return ExpertConfig(**{**base, **kw})


@pytest.fixture(scope="module")
def se2():
    return Checker(tiny_se2(), backend="cpu")


def narrow_r2() -> Scene:
    """A 4 x 4 room split at x = 2 by a wall with one 0.3 wide gap; the robot is 0.2 wide."""
    robot = Robot("cube", geoms=(box((0.1, 0.1, 0.1)),), mobile="R2", base_pos=(0, 0, 0.1))
    low = Obstacle("low", (box((0.1, 0.925, 0.3)),), pos=(2.0, 0.925, 0.3))
    high = Obstacle("high", (box((0.1, 0.925, 0.3)),), pos=(2.0, 3.075, 0.3))
    return Scene("narrow_r2", robot, (low, high), Space("Rn", (0, 0), (4, 4), ("x", "y")), (0, 0, 0), (4, 4, 1))


def test_registered_as_ours_with_kautham_aliases():
    for name in OURS:
        spec = planner_spec(name)
        assert spec.info.impl and issubclass(spec.info.planner_class(), OwnPlanner)
        assert resolve_planner("ompl" + name) == name
    assert set(planner_spec("TRRT").params) >= {"range", "goal_bias", "max_states_failed", "temp_change_factor",
                                                 "min_temperature", "init_temperature", "frontier_threshold",
                                                 "frontierNodeRatio", "k_constant"}
    assert planner_spec("pRRT").params["thread_count"].type is int
    assert set(planner_spec("SBL").params) == {"range"}


@pytest.mark.parametrize("name", OURS)
def test_same_seed_same_path(se2, name):
    e = make_expert(se2, cfg(name))
    a, b, c = e.solve(START, GOAL, seed=3), e.solve(START, GOAL, seed=3), e.solve(START, GOAL, seed=4)
    assert a.solved and b.solved and c.solved
    assert np.array_equal(a.path, b.path) and a.iterations == b.iterations and a.checks == b.checks
    assert a.iterations != c.iterations or not np.array_equal(a.path, c.path)
    assert dense_ok(se2, a.path)
    e.close()


@pytest.mark.parametrize("name", OURS)
def test_iteration_budget_is_honoured(se2, name):
    r = make_expert(se2, cfg(name, iterations=5)).solve(START, GOAL, seed=1)  # 5 samples cannot round the wall
    assert not r.solved and r.status == "timeout" and r.path is None and math.isinf(r.cost)
    step = 2 if name == "pRRT" else 1  # pRRT counts one iteration per sample of its batch (2 threads)
    assert 5 < r.iterations <= 5 + step


@pytest.mark.parametrize("name", OURS)
def test_invalid_start_and_goal(se2, name):
    e = make_expert(se2, cfg(name))
    assert e.solve([2.0, 1.0, 0.0], GOAL, 0).status == "invalid_start"
    assert e.solve(START, [2.0, 1.0, 0.0], 0).status == "invalid_goal"
    with pytest.raises(UserError, match="need 3 values"):
        e.solve([1.0, 1.0], GOAL, 0)


def test_lazy_rrt_checks_only_its_solution_branch():
    scene = tiny_se2()
    open_scene = Scene("open", scene.robot, (), scene.space, scene.bounds_low, scene.bounds_high)
    checker = Checker(open_scene, backend="cpu")
    start, goal = np.array([0.5, 0.5, 0.0]), np.array([3.5, 3.5, 1.0])
    lazy = make_expert(checker, cfg("LazyRRT", params={"range": 0.3}, simplify=False))
    r = lazy.solve(start, goal, seed=0)
    assert r.solved and lazy.invalidated == 0
    # 2 endpoint checks, then exactly the states of the path's own edges: no other edge was checked
    steps = sum(lazy.fast.steps(list(a), list(b)) for a, b in zip(r.path[:-1], r.path[1:]))
    assert r.checks == 2 + steps
    eager = make_expert(checker, cfg("RRT", params={"range": 0.3}, simplify=False, iterations=0, time_limit=5.0))
    assert eager.solve(start, goal, seed=0).checks > r.checks


def test_lazy_rrt_removes_invalid_edges_and_still_finds_a_valid_path(se2):
    e = make_expert(se2, cfg("LazyRRT", params={"range": 0.5}))
    r = e.solve(START, GOAL, seed=2)
    assert r.solved and dense_ok(se2, r.path) and e.invalidated > 0


def test_tree_removes_whole_subtrees():
    t = Tree(Space("Rn", (0,), (10,)), 1)
    for q, p in [(0, -1), (1, 0), (2, 1), (3, 2), (4, 0), (5, 4), (6, 1)]:
        t.add([float(q)], p)
    assert t.remove(1) == 4  # 1, 2, 3 and 6
    assert t.alive[:t.n].tolist() == [True, False, False, False, True, True, False]
    assert t.nearest([1.9]) == 0 and t.nearest([2.2]) == 4 and t.nearest([4.6]) == 5  # removed ones never


def test_trrt_transition_test(se2):
    t = make_expert(se2, cfg("TRRT", params={"max_states_failed": 3, "temp_change_factor": 2.0}))
    assert isinstance(t, TRRT)
    # a constant cost map: every transition passes and the temperature stays where it is
    r = t.solve(START, GOAL, seed=5)
    assert r.solved and dense_ok(se2, r.path) and t.temp == pytest.approx(t.init_temperature)
    t._k, t.temp, t._failed = 1.0, 1e-6, 0
    assert all(t.transition_test(1.0, 1.0, 0.1) for _ in range(20)) and t.temp == 1e-6
    assert t.transition_test(0.5, 1.0, 0.1)  # downhill: always
    # steep uphill at a low temperature: rejected; after max_states_failed more failures it heats up
    assert not any(t.transition_test(2.0, 1.0, 0.1) for _ in range(4))
    assert t.temp == pytest.approx(2e-6) and t._failed == 0
    t.temp = 1e6  # hot: uphill accepted, and each acceptance cools by the factor
    assert t.transition_test(2.0, 1.0, 0.1) and t.temp == pytest.approx(5e5)


def test_trrt_cost_map_keeps_the_tree_downhill(se2):
    def right_share(cost):
        t = make_expert(se2, cfg("TRRT", iterations=400, params={"range": 0.3}))
        if cost is not None:
            t.state_cost = cost
        t.solve(START, GOAL, seed=1)
        x = t.tree.states[:, 0]
        return np.mean(x > START[0] + 0.3)

    flat, uphill = right_share(None), right_share(lambda q: float(q[0]))  # cost grows to the right
    assert uphill < 0.5 * flat


@pytest.mark.parametrize("name", ["EST", "SBL"])
def test_est_and_sbl_cross_a_narrow_passage(name):
    checker = Checker(narrow_r2(), backend="cpu")
    start, goal = np.array([1.0, 0.5]), np.array([3.0, 0.5])
    assert not checker.motions_valid(start, goal, RES)[0]
    e = make_expert(checker, cfg(name, params={"range": 0.5}))
    r = e.solve(start, goal, seed=0)
    assert r.solved and dense_ok(checker, r.path)  # the gap is the only way across
    if name == "SBL":  # lazy: edges through the wall were added unchecked, then found invalid and cut
        assert e.invalidated > 0


def test_prrt_extends_a_batch_per_iteration_with_one_batched_check(se2, monkeypatch):
    p = make_expert(se2, cfg("pRRT", params={"thread_count": 8}))
    assert isinstance(p, pRRT)
    calls = []
    real = p.motions_valid
    monkeypatch.setattr(p, "motions_valid", lambda A, B: calls.append(len(A)) or real(A, B))
    r = p.solve(START, GOAL, seed=0)
    assert r.solved and dense_ok(se2, r.path)
    assert set(calls) == {8} and len(calls) == p.batches and r.iterations == 8 * p.batches


@pytest.mark.parametrize("kind", ["SE2", "SE3"])
def test_batched_checks_agree_with_the_single_ones(se2, kind):
    if kind == "SE2":
        checker = se2
    else:
        robot = Robot("rod", geoms=(box((0.3, 0.05, 0.05)),), mobile="SE3")
        wall = Obstacle("wall", (box((0.1, 1.5, 2.0)),), pos=(2.0, 1.5, 2.0))
        checker = Checker(Scene("rod", robot, (wall,), Space("SE3", (0, 0, 0), (4, 4, 4)), (0, 0, 0), (4, 4, 4)),
                          backend="cpu")
    p = make_expert(checker, cfg("pRRT"))
    rng = np.random.default_rng(0)
    Q = checker.space.sample(rng, 200)
    ok = checker.valid(Q)
    assert 0 < ok.sum() < len(Q) and np.array_equal(p.states_valid(Q), ok)  # several model-fulls a call
    A, B = Q[ok][:60], checker.space.sample(rng, 60)
    got = p.motions_valid(A, B)
    assert 0 < got.sum() < len(got) and np.array_equal(got, [p.motion_valid(a, b) for a, b in zip(A, B)])


@pytest.mark.parametrize("params, msg", [
    ({"range": -1}, "parameter 'range' must be in"),
    ({"goal_bias": 2}, "parameter 'goal_bias' must be in"),
    ({"thread_count": 0.5}, "needs a non-negative integer"),
    ({"bogus": 1}, "has no parameter 'bogus'; valid: goal_bias, range, thread_count"),
])
def test_bad_parameter_is_one_line(se2, params, msg):
    with pytest.raises(UserError, match=msg) as e:
        make_expert(se2, cfg("pRRT", params=params))
    assert "\n" not in str(e.value)


def test_kautham_parameters_of_our_planners():
    c, skipped = kautham_parameters({"name": "omplTRRT", "parameters": {
        "Range": "0.1", "Goal Bias": "0.1", "Max States Failed": "20", "T Change Factor": "1.5",
        "Frontier Threshold": "0.01", "Frontier Nodes Ratio": "0.2", "Min Temp": "1e-9", "Init Temp": "1e-5",
        "K Constant": "0", "Path Length Weight": "0.00001"}})
    assert c.planner == "TRRT" and skipped == ["Path Length Weight"]
    assert c.params == {"range": 0.1, "goal_bias": 0.1, "max_states_failed": 20, "temp_change_factor": 1.5,
                        "frontier_threshold": 0.01, "frontierNodeRatio": 0.2, "min_temperature": 1e-9,
                        "init_temperature": 1e-5, "k_constant": 0.0}
    c, _ = kautham_parameters({"name": "omplpRRT", "parameters": {"Thread Count": "4"}})
    assert c.planner == "pRRT" and c.params == {"range": 0.05, "thread_count": 4}  # Kautham's default Range
    c, skipped = kautham_parameters({"name": "omplSBL", "parameters": {"Range": "20"}})
    assert c.params == {"range": 20.0} and not skipped
    c, skipped = kautham_parameters({"name": "omplEST", "parameters": {"Range": "10.0", "Goal Bias": "0.05"}})
    assert c.params == {"range": 10.0, "goal_bias": 0.05} and not skipped


@pytest.mark.parametrize("kind", ["Rn", "SE2", "SE3"])
def test_sample_near_stays_within_the_distance(kind):
    space = {"Rn": Space("Rn", (0, 0, 0), (4, 4, 4)), "SE2": Space("SE2", (0, 0), (4, 4)),
             "SE3": Space("SE3", (0, 0, 0), (4, 4, 4))}[kind]
    robot = Robot("cube", geoms=(box((0.1, 0.1, 0.1)),), mobile={"Rn": "R3", "SE2": "SE2", "SE3": "SE3"}[kind])
    p = make_expert(Checker(Scene("empty", robot, (), space, (0, 0, 0), (4, 4, 4)), backend="cpu"), cfg("EST"))
    q = space.normalize(space.sample(np.random.default_rng(1), 1)[0])
    q[:space.npos] = 0.05  # near a corner: clamped to the bounds
    S = np.array([p.sample_near(q, 0.3) for _ in range(300)])
    n = space.npos
    assert np.all(np.abs(S[:, :n] - q[:n]) <= 0.3 + 1e-12) and np.all(space.in_bounds(S))
    rot = space.distance(S, q) - np.linalg.norm(S[:, :n] - q[:n], axis=1)  # the rotation part
    assert np.all(rot <= {"Rn": 1e-12, "SE2": 0.5 * 0.3 + 1e-9, "SE3": 0.3 + 1e-9}[kind])
    if kind != "Rn":
        assert rot.max() > 0.05  # it does rotate


def test_solve_a_geometric_file_with_a_planner_named_like_a_control_one():
    from pathlib import Path

    from mjxplan.kautham.solve import solve_problem

    maze = Path(__file__).resolve().parents[2] / "shared" / "kautham-more" / "demos" / "OMPL_geo_demos" / \
        "Cube_Maze_R2" / "OMPL_pRRT_bigcube-maze2D_R2.xml"
    if not maze.is_file():
        pytest.skip("../shared/kautham-more is absent")
    for name in ("EST", "RRT"):  # also control planners' names: a geometric file keeps the geometric expert
        p = solve_problem(maze, planner=name, iterations=5, time_limit=10.0)
        assert p.config.planner == name and not p.result.solved and p.result.iterations >= 5


def test_catalogue_lists_them_as_ours():
    from mjxplan.kautham.catalog import catalog

    rows = {r["kautham"]: r for r in catalog()}
    for name in OURS:
        r = rows["ompl" + name]
        assert r["runs"] == f"mjxplan {name}" and r["note"].startswith("ours") and "substitute" not in r["note"]
        assert "_Incremental (0/1)" in r["ignores"] and "Range" in r["honours"]
    assert "Thread Count" in rows["omplpRRT"]["honours"] and "Max States Failed" in rows["omplTRRT"]["honours"]
    assert rows["omplRRTStarPMD"]["note"].startswith("substitute")


@pytest.mark.parametrize("kind", ["Rn", "SE2", "SE3"])
def test_tree_nearest_is_exact_with_kd_tree_buffer_and_removals(kind):
    space = {"Rn": Space("Rn", (0, 0, 0), (1, 1, 1)), "SE2": Space("SE2", (0, 0), (4, 4)),
             "SE3": Space("SE3", (0, 0, 0), (1, 1, 1))}[kind]
    rng = np.random.default_rng(0)
    t = Tree(space, space.dim)
    wrong = 0
    for i, x in enumerate(space.sample(rng, 1500)):  # past several KD-tree rebuilds
        t.add(x, -1 if i == 0 else int(rng.integers(i)))
        if i % 97 == 50:
            t.remove(int(rng.integers(1, i)))
        if i == 1000 and t.jit:
            t.kd_relink()  # R^n's compiled KD-tree, relinked from the live nodes (as after many removals)
        if i % 5 == 0:
            q = space.sample(rng, 1)[0]
            d = t.distances(q)
            wrong += abs(d[t.nearest(q)] - d.min()) > 1e-12
    # R^n: the compiled KD-tree, relinked from the live nodes along the way; else scipy's, rebuilt
    assert wrong == 0 and t.removed > 0 and (t._kd_linked > 0 if kind == "Rn" else t._kd_m > 0)


def _lazy_reference(lazy, start, goal, seed):
    """LazyRRT one sample at a time in plain Python (brute-force nearest), on the samples the
    planner draws (CHUNK at a time from the query's Generator): the tree it ends with."""
    from mjxplan.experts.own.lazy_rrt import CHUNK

    rng, space, step = np.random.default_rng([seed % 2**63, 0x6D6A78]), lazy.space, lazy.range
    t = Tree(Space("SE2", (0, 0), (1, 1)), space.dim)  # any non-R^n kind: no compiled KD-tree
    t.add(start)
    checked, iters, budget = {0}, 0, lazy.config.iterations
    while iters < budget:
        size = min(CHUNK, budget - iters)
        bias = rng.random(size) < lazy.goal_bias
        T = space.sample(rng, size)
        T[bias] = goal
        for x in T:
            iters += 1
            live = np.flatnonzero(t.alive[:t.n])
            near = int(live[np.argmin(np.linalg.norm(t.q[live] - x, axis=1))])
            d = np.linalg.norm(x - t.q[near])
            i = t.add(x if d <= step else t.q[near] + (x - t.q[near]) * (step / d), near)
            if np.sum((t.q[i] - goal) ** 2) > 1e-18:
                continue
            for j in t.path_to(i):
                if j not in checked:
                    if not lazy.fast.motion_valid_q(list(t.q[t.parent[j]]), list(t.q[j])):
                        t.remove(j)
                        break
                    checked.add(j)
            else:
                return t
    return t


def test_lazy_rrt_compiled_growth_in_rn_is_one_sample_at_a_time():
    """R^n: LazyRRT's compiled loop (jit_tree) ends with the very tree of the plain loop, and
    its KD-tree (after subtree removals, unlinks and relinks) still gives exact nearest nodes."""
    checker = Checker(narrow_r2(), backend="cpu")
    start, goal = np.array([0.5, 2.0]), np.array([3.5, 2.0])
    lazy = make_expert(checker, cfg("LazyRRT", params={"range": 0.1}, simplify=False, iterations=3000))
    r = lazy.solve(start, goal, seed=5)
    t, ref = lazy.tree, _lazy_reference(lazy, start, goal, 5)
    assert lazy.invalidated > 0 and t.removed > 0 and t._kd_linked > 0
    assert t.n == ref.n and np.array_equal(t.parent[:t.n], ref.parent[:ref.n])
    assert np.allclose(t.q[:t.n], ref.q[:ref.n], atol=1e-12, rtol=0)
    assert np.array_equal(t.alive[:t.n], ref.alive[:ref.n])
    assert r.solved == bool(np.sum((t.q[t.n - 1] - goal) ** 2) <= 1e-18 and t.alive[t.n - 1])
    rng = np.random.default_rng(1)
    for q in rng.uniform(0, 4, size=(200, 2)):
        d = np.where(t.alive[:t.n], np.linalg.norm(t.q[:t.n] - q, axis=1), np.inf)
        assert d[t.nearest(q)] == d.min()
    lazy.close()


@pytest.mark.parametrize("kind", ["Rn", "SE2"])
def test_lazy_rrt_never_rechecks_a_validated_edge(se2, kind):
    if kind == "Rn":
        checker, start, goal = Checker(narrow_r2(), backend="cpu"), np.array([0.5, 2.0]), np.array([3.5, 2.0])
    else:
        checker, start, goal = se2, START, GOAL
    lazy = make_expert(checker, cfg("LazyRRT", params={"range": 0.2 if kind == "Rn" else 0.5}, simplify=False))
    seen = []
    check = lazy.motion_valid
    lazy.motion_valid = lambda a, b: seen.append((tuple(a), tuple(b))) or check(a, b)
    r = lazy.solve(start, goal, seed=2)
    assert r.solved and lazy.invalidated > 0 and len(seen) == lazy.edge_checks
    assert len(set(seen)) == len(seen)  # every edge checked at most once
    lazy.close()
