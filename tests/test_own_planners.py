"""Our own implementations of OMPL planners the wheel lacks (experts/own): LazyRRT, TRRT, EST, SBL, pRRT."""
import math

import numpy as np
import pytest

from mjxplan.collision.checker import Checker
from mjxplan.errors import UserError
from mjxplan.experts import ExpertConfig, make_expert, planner_spec, resolve_planner
from mjxplan.experts.own.base import OwnPlanner, Tree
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
    r = make_expert(checker, cfg(name, params={"range": 0.5})).solve(start, goal, seed=0)
    assert r.solved and dense_ok(checker, r.path)  # the gap is the only way across


def test_prrt_extends_a_batch_per_iteration_with_one_batched_check(se2, monkeypatch):
    p = make_expert(se2, cfg("pRRT", params={"thread_count": 8}))
    assert isinstance(p, pRRT)
    calls = []
    real = p.motions_valid
    monkeypatch.setattr(p, "motions_valid", lambda A, B: calls.append(len(A)) or real(A, B))
    r = p.solve(START, GOAL, seed=0)
    assert r.solved and dense_ok(se2, r.path)
    assert set(calls) == {8} and len(calls) == p.batches and r.iterations == 8 * p.batches


def test_batched_motion_check_agrees_with_the_single_one(se2):
    p = make_expert(se2, cfg("pRRT"))
    rng = np.random.default_rng(0)
    A, B = se2.space.sample(rng, 64), se2.space.sample(rng, 64)
    ok_a = se2.valid(A)
    A, B = A[ok_a], B[ok_a]
    assert np.array_equal(p.motions_valid(A, B), [p.motion_valid(a, b) for a, b in zip(A, B)])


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
