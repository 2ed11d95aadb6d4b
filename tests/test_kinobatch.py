"""RRTB (experts/kinobatch.py): OMPL's control RRT in batches, its exact nearest-neighbour index
(experts/kinonn.py) and the numpy planar checker (collision/planar.py)."""
import numpy as np
import pytest

from mjxplan.collision.checker import Checker
from mjxplan.collision.planar import PlanarChecker, why_unsupported
from mjxplan.experts import kinobatch
from mjxplan.experts.control import ControlExpertConfig, PoseGoal, make_control_expert, make_propagator, verify_paths
from mjxplan.experts.kinonn import NearestIndex, se2_distance
from mjxplan.scene import Geom, Obstacle, Robot, Scene, box, yaw_quat
from mjxplan.spaces import Space

START, GOAL = np.array([1.0, 1.0, 0.0]), np.array([3.8, 3.6, 1.2])


def table_room(legs: bool = True) -> Scene:
    """A table (box top, cylinder legs under it) among upright walls, one of them turned."""
    L = 5.0
    geoms = [box((0.2, 0.12, 0.02), pos=(0, 0, 0.3))]
    if legs:
        geoms += [Geom("cylinder", (0.03, 0.12), (sx * 0.17, sy * 0.09, 0.15)) for sx in (-1, 1) for sy in (-1, 1)]
    robot = Robot("table", geoms=tuple(geoms), mobile="SE2", base_pos=(0, 0, 0.0))
    walls = (Obstacle("wall", (box((1.5, 0.05, 0.5)),), pos=(1.5, 2.5, 0.5)),
             Obstacle("turned", (box((0.6, 0.05, 0.5), quat=yaw_quat(0.7)),), pos=(3.6, 1.4, 0.5)),
             Obstacle("pillar", (box((0.3, 0.3, 0.5)),), pos=(3.8, 3.0, 0.5)))
    return Scene("tables", robot, walls, Space("SE2", (0.0, 0.0), (L, L)), (0, 0, 0), (L, L, 1))


def car_config(**kw) -> ControlExpertConfig:
    return ControlExpertConfig(**{"planner": "RRTB", "model": "car", "car_length": 0.3, "goal_tolerance": 0.05,
                                  "goal_bias": 0.2, "time_limit": 30.0, **kw})


@pytest.mark.parametrize("margin", [0.0, 0.04])
def test_planar_checker_agrees_with_mujoco(margin):
    sc = table_room()
    assert why_unsupported(sc, margin) == ""  # the legs lie under the top: the top's walls are theirs
    rng = np.random.default_rng(0)
    q = np.column_stack([rng.uniform(-0.3, 5.3, (4000, 2)), rng.uniform(-np.pi, np.pi, 4000)])
    mine = PlanarChecker(sc, margin).valid(q)
    ref = Checker(sc, margin=margin, backend="cpu").valid(q)
    assert 0.2 < mine.mean() < 0.95 and np.array_equal(mine, ref)


def test_planar_checker_refuses_what_it_cannot_decide():
    sc = table_room()
    sphere = Robot("ball", geoms=(Geom("sphere", (0.1,), (0, 0, 0.3)),), mobile="SE2")
    assert "upright box" in why_unsupported(Scene("b", sphere, sc.obstacles, sc.space, (0, 0, 0), (5, 5, 1)))
    wide = Robot("t", geoms=(box((0.2, 0.12, 0.02), pos=(0, 0, 0.3)), Geom("cylinder", (0.05, 0.1), (0.3, 0, 0.15))),
                 mobile="SE2")  # a leg sticking out of the top's footprint
    assert "dominates" in why_unsupported(Scene("w", wide, sc.obstacles, sc.space, (0, 0, 0), (5, 5, 1)))
    with pytest.raises(ValueError):
        PlanarChecker(Scene("b", sphere, sc.obstacles, sc.space, (0, 0, 0), (5, 5, 1)))


def test_nearest_index_is_exact():
    rng = np.random.default_rng(1)
    X = np.empty((6000, 3))
    idx = NearestIndex(se2_distance, X, min_rebuild=64)
    n = 0
    for size in (1, 5, 50, 300, 2000, 3000):  # batches, brute-forced then in the yaw-binned KD-trees
        X[n:n + size] = np.column_stack([rng.normal(2.0, 0.4, (size, 2)), rng.uniform(-np.pi, np.pi, size)])
        n += size
        T = np.column_stack([rng.uniform(-5, 9, (200, 2)), rng.uniform(-np.pi, np.pi, 200)])  # far targets too
        got = idx.nearest(T, n)
        ref = np.argmin(se2_distance(X[None, :n], T[:, None]), axis=1)
        assert np.allclose(se2_distance(X[got], T), se2_distance(X[ref], T), rtol=0, atol=1e-12)
    assert idx.built > 0


def test_batched_propagation_stops_at_the_first_invalid_state():
    sc = table_room()
    cfg = car_config()
    prop = make_propagator(sc, cfg, Checker(sc, backend="cpu"))
    fast = kinobatch.fast_propagator(prop, sc)
    assert fast is not prop
    rng = np.random.default_rng(2)
    x0 = prop.sample_states(rng, 600)
    x0 = x0[prop.valid(x0)]
    U, steps = prop.sample_controls(rng, len(x0)), prop.sample_steps(rng, len(x0)) + 20
    ends, nvalid = kinobatch.propagate_while_valid(fast, x0, U, steps)
    ref_ends, ref_n = prop.propagate(x0, U, steps)
    assert np.array_equal(nvalid, ref_n) and np.allclose(ends, ref_ends, rtol=0, atol=1e-12)
    cut = np.flatnonzero(nvalid < steps)
    assert cut.size  # some motions ran into a wall: the next step from their end is invalid
    _, ok = prop.step(ends[cut], U[cut])
    assert not ok.any()


def test_rrtb_is_reproducible_and_its_paths_replay():
    sc = table_room()
    cfg = car_config(iterations=20000)
    ex = make_control_expert(Checker(sc, backend="cpu"), cfg)
    a, b = ex.solve(START, GOAL, seed=4), ex.solve(START, GOAL, seed=4)
    assert a.solved and a.iterations == b.iterations < 20000
    assert np.array_equal(a.states, b.states) and np.array_equal(a.controls, b.controls)
    assert verify_paths(sc, a.path[None], a.controls[None], a.durations[None], config=cfg).all()
    c = ex.solve(START, GOAL, seed=5)
    assert c.solved and not (len(c.states) == len(a.states) and np.array_equal(c.states, a.states))


@pytest.mark.parametrize("bias", [0.0, 0.3, 1.0])
def test_goal_bias_is_honoured(bias):
    sc = table_room()
    cfg = car_config()
    prop = make_propagator(sc, cfg, Checker(sc, backend="cpu"))
    goal = PoseGoal(prop, prop.state_from_config(GOAL), 0.05 * sc.space.max_extent)
    calls = []
    sample = goal.sample
    goal.sample = lambda rng: calls.append(1) or sample(rng)
    sol = kinobatch.rrt_batched(prop, START, goal, np.random.default_rng(3), iterations=1500, goal_bias=bias)
    frac = len(calls) / sol.iterations
    assert abs(frac - bias) <= 4 * np.sqrt(bias * (1 - bias) / sol.iterations) + 1e-12


def test_rrtb_rejects_a_path_its_confirmation_refuses():
    sc = table_room(legs=False)
    cfg = car_config()
    prop = make_propagator(sc, cfg, Checker(sc, backend="cpu"))
    goal = PoseGoal(prop, prop.state_from_config(GOAL), 0.05 * sc.space.max_extent)
    run = lambda confirm: kinobatch.rrt_batched(prop, START, goal, np.random.default_rng(0),  # noqa: E731
                                                iterations=4000, goal_bias=0.2, confirm=confirm)
    assert run(None).exact
    seen = []
    sol = run(lambda X, U, S: seen.append((X, U, S)) and False)
    assert not sol.exact and sol.iterations == 4000 and seen  # every path to the goal was refused
    X, U, S = seen[0]
    assert np.allclose(X[0], START) and goal.distance(X[-1:])[0] <= goal.tolerance and len(U) == len(S) == len(X) - 1


def test_kautham_car_demo_is_solved_with_an_iteration_budget(shared_dir):
    from mjxplan.kautham.planners import control_config_from_kautham
    from mjxplan.kautham.service import open_problem

    car = shared_dir / "kautham/demos/OMPL_ctrl_demos/Table_Rooms_SE2/OMPL_cRRTcar_table_rooms_SE2_easy.xml"
    if not car.is_file():
        pytest.skip("the Kautham demos are absent")
    p = open_problem(car)
    cfg = control_config_from_kautham(p.scene.meta["planner"], time_limit=300.0, iterations=150000)
    assert cfg.planner == "RRTB"
    ex = make_control_expert(p.checker, cfg)
    res = ex.solve(p.scene.query.start, p.scene.query.goal, seed=1)
    assert res.solved
    assert verify_paths(p.scene, res.path[None], res.controls[None], res.durations[None], config=cfg).all()
