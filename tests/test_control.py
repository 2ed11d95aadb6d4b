"""Control experts: OMPL control planners and mjxplan's RRTK/SST over analytic models, replay, Kautham."""
from dataclasses import replace

import numpy as np
import pytest

from mjxplan.generation.dataset import pad_paths, read_shard, write_shard
from mjxplan.errors import UserError
from mjxplan.experts import kinotree
from mjxplan.kautham.planners import control_config_from_kautham
from mjxplan.experts.control import ControlExpertConfig, PoseGoal, control_config_for_scene, control_extras, control_planner_names, make_control_expert, verify_paths, verify_record
from mjxplan.scene import Obstacle, Robot, Scene, box
from mjxplan.scenes import dynamic_families  # noqa: F401  (registers the families)
from mjxplan.scenes import make_family
from mjxplan.spaces import Space
from mjxplan.collision.checker import Checker

from test_dynamics import Exploding, prop_for  # noqa: E402


def small_room() -> Scene:
    L = 5.0
    robot = Robot("r", geoms=(box((0.2, 0.1, 0.1)),), mobile="SE2", base_pos=(0, 0, 0.1))
    pillar = Obstacle("pillar", (box((0.3, 0.3, 0.3)),), pos=(2.5, 2.5, 0.3))
    return Scene("small", robot, (pillar,), Space("SE2", (0.0, 0.0), (L, L)), (0, 0, 0), (L, L, 1))


START, GOAL = np.array([1.0, 1.0, 0.0]), np.array([3.8, 3.6, 1.2])


def check_result(scene, cfg, res, start, checker):
    assert res.solved and res.status == "exact"
    T = len(res.path)
    assert res.states.shape[0] == T and res.controls.shape == (T - 1, 2) and res.durations.shape == (T - 1,)
    assert np.allclose(res.path[0], start)
    tol = cfg.goal_tolerance * scene.space.max_extent
    assert res.goal_distance <= tol
    steps = res.durations / cfg.propagation_step
    assert np.allclose(steps, np.rint(steps)) and steps.min() >= cfg.min_duration and steps.max() <= cfg.max_duration
    lo, hi = res.controls.min(0), res.controls.max(0)
    assert np.all(lo >= [-cfg.speed * (not cfg.forward_only) - 1e-9, -cfg.turn - 1e-9])
    assert np.all(hi <= [cfg.speed + 1e-9, cfg.turn + 1e-9])
    assert checker.valid(res.path).all()
    assert np.isclose(res.cost, res.durations.sum())


# KPIECE1 and EST keep OMPL's goal bias of 0.05 (the wheel has no setter): a looser goal keeps them quick
@pytest.mark.parametrize("planner,tol", [("RRT", 0.05), ("KPIECE1", 0.1), ("EST", 0.1), ("RRTK", 0.05),
                                         ("SST", 0.05), ("RRTB", 0.05)])
def test_planner_solves_and_replays(planner, tol):
    sc = small_room()
    ch = Checker(sc, backend="cpu")
    cfg = ControlExpertConfig(planner=planner, model="unicycle", time_limit=5.0, goal_tolerance=tol,
                              goal_bias=0.2, params={"stop_on_first": True})
    res = make_control_expert(ch, cfg).solve(START, GOAL, seed=2)
    check_result(sc, cfg, res, START, ch)
    ok = verify_paths(sc, res.path[None], res.controls[None], res.durations[None], config=cfg)
    assert ok.all()
    bad = res.controls.copy()
    bad[len(bad) // 2, 1] = -bad[len(bad) // 2, 1] + 0.3  # a different turn rate: the path no longer reproduces
    assert not verify_paths(sc, res.path[None], bad[None], res.durations[None], config=cfg)[0]


@pytest.mark.slow
def test_own_planners_are_reproducible_with_an_iteration_budget():
    sc = small_room()
    cfg = ControlExpertConfig(planner="SST", model="car", iterations=300, goal_tolerance=0.05, car_length=0.3)
    a = make_control_expert(sc, cfg).solve(START, GOAL, seed=5)
    b = make_control_expert(sc, cfg).solve(START, GOAL, seed=5)
    assert a.status == b.status and a.iterations == b.iterations == 300
    assert np.array_equal(a.states, b.states) and np.array_equal(a.controls, b.controls)


@pytest.mark.slow
def test_car_family_forward_only_and_dataset_roundtrip(tmp_path):
    sc = make_family("car", room=5.0, seats_min=1, seats_max=2).sample(3)
    cfg = control_config_for_scene(sc, planner="RRTK", time_limit=10.0, goal_tolerance=0.06, goal_bias=0.2)
    assert cfg.model == "car" and cfg.forward_only
    ch = Checker(sc, backend="cpu")
    ex = make_control_expert(ch, cfg)
    rng = np.random.default_rng(1)
    q = sc.space.sample(rng, 200)
    q = q[ch.valid(q)]
    results = [ex.solve(q[2 * i], q[2 * i + 1], seed=i) for i in range(2)]
    results = [r for r in results if r.solved]
    assert results, "the car found no path"
    for r in results:
        assert np.all(r.controls[:, 0] >= 0.0)  # forward only
    paths, lengths = pad_paths([r.path for r in results], 3)
    extras = control_extras(results)
    controls, durations = extras["controls"], extras["durations"]
    assert controls.shape[:2] == durations.shape == (len(results), paths.shape[1] - 1)
    write_shard(tmp_path / "env.npz", sc, [r.path for r in results], [{} for _ in results], **extras)
    rec = read_shard(tmp_path / "env.npz", 0)
    assert verify_record(rec, cfg).all()
    durations[0, 0] += 0.5 * cfg.propagation_step  # not a whole number of steps
    assert not verify_paths(sc, paths, controls, durations, lengths, config=cfg)[0]


def test_planar_models_in_a_pinned_se3_space():
    """Kautham problems may pin Z and turn about z only: the car plans in x, y, yaw, paths are SE3."""
    robot = Robot("r", geoms=(box((0.2, 0.1, 0.1)),), mobile="SE3")
    pillar = Obstacle("pillar", (box((0.3, 0.3, 0.3)),), pos=(2.5, 2.5, 0.5))
    sc = Scene("se3", robot, (pillar,), Space("SE3", (0.0, 0.0, 0.5), (5.0, 5.0, 0.5)), (0, 0, 0), (5, 5, 1))
    cfg = ControlExpertConfig(planner="RRT", model="car", time_limit=5.0, goal_tolerance=0.05, car_length=0.3,
                              goal_bias=0.2)
    goal = [3.8, 3.6, 0.5, 0.0, 0.0, np.sin(0.6), np.cos(0.6)]
    res = make_control_expert(sc, cfg).solve([1.0, 1.0, 0.5, 0.0, 0.0, 0.0, 1.0], goal, seed=0)
    assert res.solved and res.path.shape[1] == 7 and res.states.shape[1] == 3
    assert np.allclose(res.path[:, 2], 0.5) and np.allclose(np.linalg.norm(res.path[:, 3:], axis=1), 1.0)
    assert np.allclose(res.path[:, 3:5], 0.0)
    assert verify_paths(sc, res.path[None], res.controls[None], res.durations[None], config=cfg).all()


def test_bad_input():
    sc = small_room()
    with pytest.raises(UserError, match="min 1.0 > max 0.0"):
        make_control_expert(sc, ControlExpertConfig(control_low=(1.0, -1.0), control_high=(0.0, 1.0)))
    for kw in ({"propagation_step": 0.0}, {"time_limit": -1.0}, {"goal_bias": 2.0}):
        with pytest.raises(UserError):
            ControlExpertConfig(**kw)
    with pytest.raises(UserError):
        make_control_expert(sc, ControlExpertConfig(min_duration=0))
    with pytest.raises(UserError):
        make_control_expert(sc, ControlExpertConfig(min_duration=4, max_duration=2))
    with pytest.raises(UserError, match="no Python constructor"):
        ControlExpertConfig(planner="PDST")
    with pytest.raises(UserError, match="valid: RRT"):
        ControlExpertConfig(planner="BIT*")
    with pytest.raises(UserError, match="unknown robot model"):
        ControlExpertConfig(model="hovercraft")
    assert set(control_planner_names()) >= {"RRT", "KPIECE1", "EST", "SST", "RRTK"}


def test_invalid_start_is_reported():
    sc = small_room()
    res = make_control_expert(sc, ControlExpertConfig(time_limit=0.2)).solve([2.5, 2.5, 0.0], GOAL, seed=0)
    assert not res.solved and res.status == "invalid_start" and res.path is None


def test_planner_never_stores_nan_states():
    p = prop_for(Exploding(), max_d=5)
    goal = PoseGoal(p, np.array([9.0, 5.0, 0.0]), 0.1)  # beyond the NaN wall at x = 6
    sol = kinotree.rrt_best_of_k(p, np.array([5.0, 5.0, 0.0]), goal, np.random.default_rng(0), iterations=200,
                                 goal_bias=0.3, candidates=4)
    assert not sol.exact and np.all(np.isfinite(sol.states)) and sol.states[:, 0].max() <= 6.0 + 1e-9
    sol = kinotree.sst(p, np.array([5.0, 5.0, 0.0]), goal, np.random.default_rng(0), iterations=200, goal_bias=0.3)
    assert np.all(np.isfinite(sol.states))


def test_kautham_parameters_map():
    cfg = control_config_from_kautham({"name": "omplcRRTcar", "parameters": {
        "_Max Planning Time": 2.0, "_Speed Factor": 10, "PropagationStepSize": 0.02, "MinDuration": 5,
        "MaxDuration": 15, "ControlBound_Tras": 15, "ControlBound_Rot": 1.2, "OnlyForward (0/1)": 1,
        "CarLength": 48, "Goal Bias": 0.1}})
    assert (cfg.planner, cfg.model, cfg.time_limit, cfg.propagation_step) == ("RRTB", "car", 2.0, 0.02)
    assert (cfg.min_duration, cfg.max_duration, cfg.speed, cfg.turn) == (5, 15, 15.0, 1.2)
    assert cfg.forward_only and cfg.car_length == 48.0 and cfg.goal_bias == 0.1
    sst = control_config_from_kautham({"name": "omplcSSTcar", "parameters": {"SelectionRadius": 3.0,
                                                                            "PruningRadius": 1.5}})
    assert sst.planner == "SST" and sst.params == {"selection_radius": 3.0, "pruning_radius": 1.5}
    dd = control_config_from_kautham({"name": "omplcRRTdualdrive", "parameters": {"ControlBound": 4,
                                                                                 "DualDriveRadius": 0.1}})
    assert dd.model == "diffdrive" and dd.params["wheel_speed"] == 4.0
    with pytest.raises(UserError, match="valid: omplcRRTcar"):
        control_config_from_kautham({"name": "omplcRRT", "parameters": {}})
    with pytest.raises(UserError, match="MinDuration"):
        control_config_from_kautham({"name": "omplcRRTcar", "parameters": {"MinDuration": 2.5}})


@pytest.mark.slow
def test_kautham_car_table_rooms_is_solvable(shared_dir):
    from mjxplan.kautham import problem_file as kautham
    path = shared_dir / "kautham/demos/OMPL_ctrl_demos/Table_Rooms_SE2/OMPL_cRRTcar_table_rooms_SE2_easy.xml"
    sc = kautham.load(str(path))
    cfg = control_config_from_kautham(sc.meta["planner"])
    assert (cfg.planner, cfg.model, cfg.min_duration, cfg.max_duration) == ("RRTB", "car", 5, 15)
    # a generous limit: the file's 2 s depend on the machine's load (tests/test_kinobatch.py has a budget)
    cfg = replace(cfg, time_limit=60.0, goal_tolerance=0.05)
    res = make_control_expert(sc, cfg).solve(sc.query.start, sc.query.goal, seed=0)
    assert res.solved, f"{res.status}: {res.goal_distance:.1f} from the goal"
    assert np.all(res.controls[:, 0] >= 0)  # OnlyForward
    assert verify_paths(sc, res.path[None], res.controls[None], res.durations[None], config=cfg).all()


def test_render_control_path(tmp_path):
    from mjxplan.render.control import render_control_path

    sc = small_room()
    cfg = ControlExpertConfig(planner="RRTK", model="car", iterations=400, goal_tolerance=0.08, car_length=0.3)
    res = make_control_expert(sc, cfg).solve(START, GOAL, seed=0)
    out = render_control_path(sc, res, tmp_path / "car.png", config=cfg, goal=GOAL)
    assert out.is_file() and out.stat().st_size > 10_000
