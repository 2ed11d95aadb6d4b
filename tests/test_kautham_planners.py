"""Kautham's grid planners (NF1, HF) and the planners the OMPL wheel lacks."""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest

from mjxplan.errors import UserError
from mjxplan.experts.grid import GridExpert, grid_steps
from mjxplan.experts.ompl_planners import resolve_planner
from mjxplan.scene import Geom, Obstacle, Robot, Scene
from mjxplan.spaces import Space
from mjxplan.collision.checker import Checker

MORE = Path(__file__).resolve().parents[1].parent / "shared" / "kautham-more" / "demos" / "OMPL_geo_demos"


def _wall_scene():
    """A unit square, a wall at x = 0.5 with a gap at the top: the straight line is blocked."""
    robot = Robot("dot", geoms=(Geom("sphere", (0.02,)),), mobile="R2", base_pos=(0, 0, 0))
    wall = Obstacle("wall", (Geom("box", (0.05, 0.35, 0.1)),), pos=(0.5, 0.35, 0.0))
    return Scene("wall", robot, (wall,), Space("Rn", (0.0, 0.0), (1.0, 1.0)), (0, 0, -0.1), (1, 1, 0.1))


@pytest.mark.parametrize("planner", ["NF1Planner", "HFPlanner"])
def test_grid_planner_goes_round_the_wall(planner):
    ch = Checker(_wall_scene(), backend="cpu", copies=64)
    ex = GridExpert(ch, planner, {"_Discr. Steps 0": 20, "_Discr. Steps 1": 20}, time_limit=10)
    r = ex.solve((0.2, 0.2), (0.8, 0.2))
    assert r.solved and np.allclose(r.path[0], (0.2, 0.2)) and np.allclose(r.path[-1], (0.8, 0.2))
    assert r.path[:, 1].max() > 0.7  # through the gap above the wall
    assert ch.paths_valid(r.path[None], [len(r.path)])[0]
    assert r.cost > 0.6 + 2 * 0.45  # longer than any path that ignored the wall


def test_grid_planner_reports_no_path_when_disconnected():
    s = _wall_scene()
    s = Scene(s.name, s.robot, (Obstacle("wall", (Geom("box", (0.05, 0.6, 0.1)),), pos=(0.5, 0.5, 0.0)),), s.space,
              s.bounds_low, s.bounds_high)
    r = GridExpert(Checker(s, backend="cpu", copies=64), "NF1Planner", {}, time_limit=5).solve((0.2, 0.2), (0.8, 0.2))
    assert not r.solved and r.path is None


def test_grid_steps_from_kautham_parameters():
    assert grid_steps({"_Discr. Steps 0": "30", "_Discr. Steps 1": 12}, 2) == [30, 12]
    assert grid_steps({}, 3) == [10, 10, 10]
    with pytest.raises(UserError, match="at least 2"):
        grid_steps({"_Discr. Steps 0": 1}, 1)


def test_substituted_planners_warn_and_run(caplog):
    with caplog.at_level(logging.WARNING, logger="mjxplan"):
        assert resolve_planner("omplRRTStarPMD") == "RRTstar"
    assert any("omplRRTStarPMD" in r.message and "PMD" in r.message for r in caplog.records)
    assert resolve_planner("omplLazyRRT") == "LazyRRT"  # ours (experts/own), no longer a substitute
    with pytest.raises(UserError, match="Kautham planner this OMPL wheel lacks"):
        resolve_planner("omplcRRT")


@pytest.mark.skipif(not MORE.is_dir(), reason="../shared/kautham-more is absent")
@pytest.mark.parametrize("rel", ["boxes_world_R2/OMPL_NF1_boxes_world_R2.xml", "boxes_world_R2/OMPL_HF_boxes_world_R2.xml",
                                 "Cube_Maze_R2/OMPL_pRRT_bigcube-maze2D_R2.xml"])
def test_demo_solves_with_its_planner(rel):
    from mjxplan.kautham.solve import solve_problem

    p = solve_problem(MORE / rel)
    assert p.result.solved
    assert p.checker.paths_valid(p.result.path[None], [len(p.result.path)], p.config.resolution)[0]


def test_halton_and_sdk_sequences():
    from mjxplan.experts.samplers import halton, sdk

    assert np.allclose(halton(1, 2), (0.5, 1 / 3)) and np.allclose(halton(2, 2), (0.25, 2 / 3))
    level1 = np.array([sdk(i, 2) for i in range(4)])  # the 2 x 2 Sukharev grid, every cell once
    assert sorted(map(tuple, level1)) == [(0.25, 0.25), (0.25, 0.75), (0.75, 0.25), (0.75, 0.75)]
    level2 = np.array([sdk(i, 2) for i in range(4, 20)])
    assert len({tuple(p) for p in level2}) == 16 and np.allclose(sorted(set(level2[:, 0])), [0.125, 0.375, 0.625, 0.875])


def _samples(name, n=200):
    from ompl import base as ob

    from mjxplan.experts.ompl_states import ompl_space, state_to_array
    from mjxplan.experts.samplers import allocator

    s = _wall_scene()
    ch = Checker(s, backend="cpu", copies=1)
    sp = ompl_space(s.space)
    si = ob.SpaceInformation(sp)
    si.setStateValidityChecker(lambda st: ch.valid_one(state_to_array(s.space, st)))
    si.setup()
    alloc = allocator(name, s.space, lambda q: ch.valid_one(q), seed=0)
    sampler = alloc(si) if alloc else si.allocValidStateSampler()
    st, out = sp.allocState(), []
    for _ in range(n):
        assert sampler.sample(st)
        out.append(state_to_array(s.space, st))
    return np.array(out), ch


@pytest.mark.parametrize("name", ["uniform", "halton", "sdk", "gaussian", "obstacle_based"])
def test_samplers_give_free_states(name):
    q, ch = _samples(name, 100)
    assert ch.valid(q).all() and q.min() >= 0 and q.max() <= 1


def test_gaussian_sampler_gathers_along_obstacles():
    def near_wall(q):  # within 0.08 of the wall's faces (x in [0.45, 0.55], y < 0.7)
        return np.mean((np.abs(q[:, 0] - 0.5) < 0.13) & (q[:, 1] < 0.78))

    g, _ = _samples("gaussian", 300)
    u, _ = _samples("uniform", 300)
    assert near_wall(g) > 2 * near_wall(u)


def test_kautham_sampler_parameter_maps():
    from mjxplan.kautham.planners import kautham_parameters

    for code, name in ((0, "uniform"), (1, "halton"), (2, "sdk"), (3, "gaussian"), (4, "obstacle_based")):
        cfg, skipped = kautham_parameters({"name": "omplPRM", "parameters": {"Sampler 0(r) 1(h) 2(sdk) 3(g)": code}})
        assert cfg.sampler == name and not skipped
    with pytest.raises(UserError, match="must be 0, 1, 2, 3 or 4"):
        kautham_parameters({"name": "omplPRM", "parameters": {"Sampler 0(r) 1(h) 2(sdk) 3(g) 4(gl)": 7}})


def test_list_planners_view(capsys):
    from mjxplan.cli import main

    assert main(["solve", "--list-planners"]) == 0
    out = capsys.readouterr().out
    prm = out[out.index("omplPRM "):].split("\n")[:3]
    assert "Sampler 0(r)" in prm[1] and "DistanceThreshold" in prm[1] and "Speed Factor" in prm[2]  # honoured / ignored
    for name in ("NF1Planner", "HFPlanner", "omplLazyRRT", "omplcRRTcar", "omplRRTStarPMD"):
        assert name in out
    assert main(["solve"]) == 2


CAR_ODE = MORE.parent / "OMPL_ode_demos" / "Car" / "k-PMPCar.xml"


@pytest.mark.skipif(not CAR_ODE.is_file(), reason="../shared/kautham-more is absent")
def test_ode_car_maps_onto_the_physics_expert():
    from mjxplan.kautham.ode_planners import ode_config, physics_scene
    from mjxplan.kautham import problem_file as kautham

    s = kautham.load(CAR_ODE)
    cfg = ode_config(s.meta["planner"])
    assert (cfg.planner, cfg.model, cfg.params["drive"]) == ("KPIECE1", "physics", "unicycle")
    assert (cfg.min_duration, cfg.max_duration, cfg.propagation_step, cfg.speed, cfg.goal_bias) == (5, 50, 0.05, 10.0, 0.05)
    ps, start, goal = physics_scene(s)
    assert ps.space.kind == "SE2" and ps.robot.mobile == "SE2"
    movable = {o.name: o for o in ps.obstacles if o.movable}
    assert len(movable) == 3 and all(n.startswith("cubeDE") for n in movable)  # walls stay static
    assert all(o.mass == pytest.approx(0.5) for o in movable.values())  # the URDF's mass, as Kautham's ODE
    assert np.allclose(start[:2], s.query.start[:2]) and np.allclose(goal[:2], s.query.goal[:2])


@pytest.mark.slow
@pytest.mark.skipif(not CAR_ODE.is_file(), reason="../shared/kautham-more is absent")
def test_ode_car_solves_within_its_limit():
    from mjxplan.kautham.solve import solve_problem

    p = solve_problem(CAR_ODE, time_limit=60)
    assert p.result.solved and p.control_config.model == "physics"
