"""Kautham's KPIECE "Cell Size" (omplKPIECEplanner.cpp): every axis of the planner's projection; negative keeps
OMPL's default (extent/20 per axis)."""
from __future__ import annotations

import pytest

from mjxplan.collision.checker import Checker
from mjxplan.errors import UserError
from mjxplan.experts import ExpertConfig, make_expert
from mjxplan.kautham.catalog import catalog
from mjxplan.kautham.planners import kautham_parameters
from mjxplan.scene import Geom, Obstacle, Robot, Scene
from mjxplan.spaces import Space


@pytest.fixture(scope="module")
def checker():
    robot = Robot("dot", geoms=(Geom("sphere", (0.02,)),), mobile="R2", base_pos=(0, 0, 0))
    wall = Obstacle("wall", (Geom("box", (0.05, 0.35, 0.1)),), pos=(0.5, 0.35, 0.0))
    scene = Scene("wall", robot, (wall,), Space("Rn", (0.0, 0.0), (2.0, 1.0)), (0, 0, -0.1), (2, 1, 0.1))
    return Checker(scene, backend="cpu", copies=1)


def _cell_sizes(checker, **params):
    ex = make_expert(checker, ExpertConfig(planner="KPIECE1", params=params, time_limit=30, iterations=3000))
    try:
        assert ex.solve([0.1, 0.1], [0.9, 0.1], seed=0).solved
        return list(ex.planner.getProjectionEvaluator().getCellSizes())
    finally:
        ex.close()


def test_kautham_cell_size_reaches_kpiece_projection(checker):
    cfg, skipped = kautham_parameters({"name": "omplKPIECE", "parameters": {"Range": "0.1", "Cell Size": "0.125"}})
    assert cfg.planner == "KPIECE1" and cfg.params["cell_size"] == 0.125 and not skipped
    assert _cell_sizes(checker, cell_size=0.125) == [0.125, 0.125]  # one size for every axis, as Kautham sets it
    assert _cell_sizes(checker) == [0.1, 0.05]  # OMPL's default: each axis' extent / 20
    assert _cell_sizes(checker, cell_size=-1.0) == [0.1, 0.05]  # Kautham: negative reports the default


def test_cell_size_zero_is_refused_and_listed_in_catalogue(checker):
    ex = make_expert(checker, ExpertConfig(planner="KPIECE1", params={"cell_size": 0.0}, iterations=10))
    with pytest.raises(UserError, match="cell_size must be positive"):
        ex.solve([0.1, 0.1], [0.9, 0.1], seed=0)
    ex.close()
    row = next(r for r in catalog() if r["kautham"] == "omplKPIECE")
    assert "Cell Size" in row["honours"]
