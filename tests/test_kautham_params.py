"""Kautham's planner parameters honoured: its PRM (connection filter, bounce walks) and RRT*'s settings."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mjxplan.collision.checker import Checker
from mjxplan.experts.fastcheck import FastValidity
from mjxplan.experts import ExpertConfig
from mjxplan.experts.own.kautham_prm import KauthamPRM
from mjxplan.experts.samplers import valid_sampler
from mjxplan.scene import Geom, Obstacle, Robot, Scene
from mjxplan.spaces import Space

MAZE = Path(__file__).resolve().parents[1].parent / "shared" / "kautham-more" / "demos" / "OMPL_geo_demos" / "Cube_Maze_R2"


def _wall_scene():
    robot = Robot("dot", geoms=(Geom("sphere", (0.02,)),), mobile="R2", base_pos=(0, 0, 0))
    wall = Obstacle("wall", (Geom("box", (0.05, 0.35, 0.1)),), pos=(0.5, 0.35, 0.0))
    return Scene("wall", robot, (wall,), Space("Rn", (0.0, 0.0), (1.0, 1.0)), (0, 0, -0.1), (1, 1, 0.1))


@pytest.fixture(scope="module")
def fast():
    return FastValidity(Checker(_wall_scene(), backend="cpu", copies=1), 0.005)


def _prm(fast, sampler="uniform", seed=0):
    """The planner on the fixture's scene, seeded as a query would seed it."""
    prm = KauthamPRM(fast.checker, ExpertConfig(planner="KauthamPRM", sampler=sampler, resolution=0.005))
    prm.rng = np.random.default_rng(seed)
    prm.sample_valid = valid_sampler(sampler, prm.space, prm.fast.valid_q, rng=prm.rng)
    return prm


def _roadmap(fast, n=300, **setters):
    prm = _prm(fast, seed=3)
    for name, value in setters.items():
        getattr(prm, name)(value)
    for _ in range(n):
        prm.add_milestone(prm.sample_valid())
    return prm


def _components(prm):
    return len({prm._find(i) for i in range(prm.n)})


def test_distance_threshold_bounds_every_edge_and_keeps_a_forest(fast):
    short = _roadmap(fast, setDistanceThreshold=0.08)
    lengths = [w for _, _, w in short.edges()]
    assert lengths and max(lengths) < 0.08
    assert len(lengths) == short.n - _components(short)  # Kautham's filter joins components only: no cycles
    free = _roadmap(fast)  # Kautham's default threshold (10): the same samples get longer edges
    assert max(w for _, _, w in free.edges()) > 0.08
    assert _components(free) < _components(short)


def test_max_nearest_neighbors_limits_connection_attempts(fast):
    one = _roadmap(fast, 200, setMaxNearestNeighbors=1)
    ten = _roadmap(fast, 200)
    assert sum(one.attempts) - one.n <= 2 * one.n  # one attempt per milestone at most (two counters each)
    assert sum(ten.attempts) > sum(one.attempts)


def test_bounce_distance_threshold_bounds_bounce_targets(fast):
    prm = _prm(fast)
    center = np.array([0.2, 0.8])
    prm.setBounceDistanceThreshold(0.1)
    near = np.array([prm.bounce_target(center) for _ in range(200)])
    d = np.linalg.norm(near - center, axis=1)
    assert d.max() < 0.1 and d.mean() > 0.02  # inside the ball, not just the centre
    prm.setBounceDistanceThreshold(0.0)  # Kautham: 0 means the whole space
    far = np.linalg.norm(np.array([prm.bounce_target(center) for _ in range(200)]) - center, axis=1)
    assert far.max() > 0.5


def test_bounce_walk_adds_vertices_near_the_vertex(fast):
    prm = _roadmap(fast, 20, setDistanceThreshold=0.05, setBounceDistanceThreshold=0.05)
    n0 = prm.n
    for v in range(n0):
        prm._bounce(v)
    new = prm.V[n0:prm.n]
    assert len(new) > n0  # the walks made vertices
    assert all(fast.valid_q(q.tolist()) for q in new)
    nearest = np.min(np.linalg.norm(new[:, None] - prm.V[None, :n0], axis=2), axis=1)
    assert nearest.max() < 0.05 * prm.bounce_steps  # each bounce target is within 0.05 of its walk's start


def test_prm_solves_round_the_wall_and_stops_at_the_first_solution(fast):
    prm = _prm(fast, "gaussian", seed=1)
    prm.setDistanceThreshold(0.2)
    prm.setMinExpandTime(0.0)
    calls = [0]

    def ptc():
        calls[0] += 1
        return calls[0] > 20000
    path = prm.solve_q((0.2, 0.2), (0.8, 0.2), ptc)
    assert path is not None and calls[0] < 20000
    q = np.array(path)
    assert np.allclose(q[0], (0.2, 0.2)) and np.allclose(q[-1], (0.8, 0.2)) and q[:, 1].max() > 0.7
    assert all(fast.motion_valid_q(a.tolist(), b.tolist()) for a, b in zip(q[:-1], q[1:]))
    assert max(np.linalg.norm(np.diff(q, axis=0), axis=1)) < 0.2


def test_kautham_prm_parameters_map_and_bad_values_are_one_line():
    from mjxplan.errors import UserError
    from mjxplan.kautham.planners import kautham_parameters

    cfg, skipped = kautham_parameters({"name": "omplPRM", "parameters": {
        "DistanceThreshold": "0.2", "BounceDistanceThreshold": 0.1, "BounceSteps": 3, "MinGrowTime": 0.3,
        "MinExpandTime": 0.05, "MaxNearestNeighbors": 7, "Sampler 0(r) 1(h) 2(sdk) 3(g)": 3, "_Speed Factor": 1}})
    assert not skipped and cfg.planner == "KauthamPRM" and cfg.sampler == "gaussian"
    assert cfg.params == {"distance_threshold": 0.2, "bounce_distance_threshold": 0.1, "bounce_steps": 3,
                          "min_grow_time": 0.3, "min_expand_time": 0.05, "max_nearest_neighbors": 7}
    with pytest.raises(UserError, match="bounce_steps.*non-negative integer"):
        kautham_parameters({"name": "omplPRM", "parameters": {"BounceSteps": 2.5}})


def test_rrtstar_settings_under_kautham_names(fast):
    from mjxplan.experts import make_expert
    from mjxplan.kautham.planners import kautham_parameters

    cfg, skipped = kautham_parameters({"name": "omplRRTStar", "parameters": {
        "K-Neigh Factor": 2, "Use K-Nearest (0/1)": 0, "Informed Sampling (0/1)": 1, "Pruning (0/1)": 0,
        "Admissible Cost2Come (0/1)": 1, "Num Sampling Attempts": 50, "Path Bias": 0.1}})
    assert skipped == ["Path Bias"]  # Kautham's own RRT* variant: no OMPL counterpart
    assert cfg.params["rewire_factor"] == 2.0 and cfg.params["use_k_nearest"] is False
    assert cfg.params["informed_sampling"] is True and cfg.params["number_sampling_attempts"] == 50
    from dataclasses import replace

    r = make_expert(fast.checker, replace(cfg, time_limit=5.0, iterations=3000, clearance=0)).solve(
        (0.2, 0.2), (0.8, 0.2), seed=1)
    assert r.solved  # the wheel's RRT* takes every mapped setting


def test_catalog_lists_honoured_parameters(capsys):
    from mjxplan.cli import main

    assert main(["solve", "--list-planners"]) == 0
    out = capsys.readouterr().out
    prm = out[out.index("omplPRM "):].split("\n")[:3]
    assert "KauthamPRM" in prm[0]
    for name in ("DistanceThreshold", "BounceDistanceThreshold", "BounceSteps", "MinGrowTime", "MinExpandTime",
                 "MaxNearestNeighbors", "Sampler 0(r)"):
        assert name in prm[1], name
    star = out[out.index("omplRRTStar "):].split("\n")[:3]
    assert "K-Neigh Factor" in star[1] and "Path Bias" in star[2]


@pytest.mark.skipif(not MAZE.is_dir(), reason="../shared/kautham-more is absent")
def test_bad_prm_parameter_exits_2_with_one_line(tmp_path, capsys):
    from mjxplan.cli import main

    out = tmp_path / "p.json"
    assert main(["solve", str(MAZE / "OMPL_PRM_bigcube-maze2D_R2_g.xml"), "--out", str(out),
                 "--param", "DistanceThreshold=0"]) == 2
    err = capsys.readouterr().err.strip()
    assert "DistanceThreshold must be positive" in err and len(err.splitlines()) == 1
    assert not out.exists()


@pytest.mark.skipif(not MAZE.is_dir(), reason="../shared/kautham-more is absent")
@pytest.mark.parametrize("sampler", ["r", "h", "sdk", "g"])
def test_cube_maze_prm_demos_solve_with_their_own_parameters(sampler):
    from mjxplan.kautham.solve import open_problem, solve_problem

    # the file's own 1.5 s are measured by benchmarks/kautham_demos.py (0.04-0.8 s here); the test gives
    # the planner, which stops at its first solution, room for a loaded machine
    problem = MAZE / f"OMPL_PRM_bigcube-maze2D_R2_{sampler}.xml"
    assert open_problem(problem).config.time_limit == 1.5
    p = solve_problem(problem, seed=1, time_limit=30)
    assert p.config.planner == "KauthamPRM"
    assert p.config.params["distance_threshold"] == 0.2 and p.config.params["bounce_distance_threshold"] == 0.2
    assert p.result.solved
    assert p.checker.paths_valid(p.result.path[None], [len(p.result.path)], p.config.resolution)[0]


SHARED = Path(__file__).resolve().parents[1].parent / "shared"


def test_incremental_prm_keeps_its_roadmap_between_queries(fast):
    from mjxplan.experts import ExpertConfig, make_expert

    cfg = ExpertConfig(planner="omplPRM", params={"distance_threshold": 0.2}, time_limit=5.0, clearance=0,
                       incremental=True)
    ex = make_expert(fast.checker, cfg)
    assert ex.solve((0.2, 0.2), (0.8, 0.2), seed=1).solved
    assert isinstance(ex, KauthamPRM)
    n1 = ex.n
    r = ex.solve((0.15, 0.3), (0.85, 0.3), seed=2)
    assert r.solved and ex.n >= n1 + 2  # the old roadmap plus the new query's milestones
    assert ex.starts == [n1] and ex.goals == [n1 + 1]


@pytest.mark.slow
@pytest.mark.skipif(not SHARED.is_dir(), reason="../shared is absent")
def test_ele_hole_prm_with_gaussian_sampler_solves(tmp_path):
    """Kautham's Ele_hole PRM (Gaussian sampler for the narrow hole), recreated from the RRTConnect demo.

    Given 40 s, not the file's 10 s: on the 2-core CI machine it takes 7-10 s unloaded (BENCHMARKS.md),
    and its threads make it vary; the time is measured there, not asserted here."""
    import re
    import shutil

    from mjxplan.kautham.solve import solve_problem

    shutil.copytree(SHARED / "kautham" / "demos", tmp_path / "demos")
    folder = tmp_path / "demos" / "OMPL_geo_demos" / "Ele_hole_SE3"
    text = (folder / "OMPL_RRTConnect_ele_hole_SE3.xml").read_text()
    block = ('<Name>omplPRM</Name><Parameter name="Max Planning Time">40.0</Parameter>'
             '<Parameter name="MaxNearestNeighbors">10</Parameter><Parameter name="DistanceThreshold">100.0</Parameter>'
             '<Parameter name="BounceDistanceThreshold">50.0</Parameter>'
             '<Parameter name="Sampler 0(r) 1(h) 2(sdk) 3(g) 4(gl)">3</Parameter></Parameters>')
    (folder / "prm.xml").write_text(re.sub(r"<Name>.*?</Parameters>", block, text, flags=re.S))
    p = solve_problem(folder / "prm.xml", seed=1)
    assert p.config.planner == "KauthamPRM" and p.config.sampler == "gaussian"
    assert p.result.solved and p.result.plan_time <= 40.1
    assert p.checker.paths_valid(p.result.path[None], [len(p.result.path)], p.config.resolution)[0]
