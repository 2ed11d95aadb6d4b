"""A Kautham robot's <WeightSE3> in the KPIECE family's near-state draws (experts.ompl_expert.kautham_rotation_weight)."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from mjxplan.kautham import problem_file as kautham
from mjxplan.collision.checker import Checker
from mjxplan.experts import ExpertConfig, make_expert
from mjxplan.experts.ompl_expert import kautham_rotation_weight
from mjxplan.kautham.catalog import catalog

SE3 = Path(__file__).resolve().parent / "fixtures" / "kautham" / "problems" / "se3" / "se3.xml"


@pytest.fixture(scope="module")
def scene():
    return kautham.load(SE3)  # WeightSE3 rho_t 1, rho_r 5


def _near_rotations(expert, n=400) -> np.ndarray:
    """SO3 distances of OMPL near draws (Range 1) from the start state."""
    sampler = expert.ospace.allocDefaultStateSampler()
    near, out = expert.ospace.allocState(), expert.ospace.allocState()
    near.setXYZ(0.0, 0.0, 0.0)
    near.rotation().setIdentity()
    so3 = expert.ospace.getSubspace(1)
    d = []
    for _ in range(n):
        sampler.sampleUniformNear(out, near, 1.0)
        d.append(so3.distance(out.rotation(), near.rotation()))
    return np.array(d)


def test_weight_bounds_kpiece_near_rotations_as_kautham(scene):
    assert kautham_rotation_weight(scene) == pytest.approx(0.2)
    checker = Checker(scene, backend="cpu", copies=16)
    kp = make_expert(checker, ExpertConfig(planner="KPIECE1", params={"range": 1.0}, time_limit=10))
    rrt = make_expert(checker, ExpertConfig(planner="RRTConnect", time_limit=10))
    try:
        assert kp.ospace.getSubspaceWeight(1) == pytest.approx(0.2)
        assert rrt.ospace.getSubspaceWeight(1) == 1.0  # planners that never draw near states keep OMPL's metric
        # Kautham's ball: the rotation moves at most range / rho_r; OMPL's share is range * 0.2 / 1.2
        d = _near_rotations(kp)
        assert d.max() <= 1.0 / 1.2 * 0.2 + 1e-9 and d.max() > 0.1
        assert _near_rotations(rrt).max() > 0.4  # unweighted, the share is 0.5 rad
        r = kp.solve(scene.query.start, scene.query.goal, seed=0)
        assert r.solved
        # the weighted discrete validator spaces rotation checks sparsely: the path passed our dense re-check
        assert checker.motions_valid(r.path[:-1], r.path[1:], resolution=kp.config.resolution).all()
    finally:
        kp.close()
        rrt.close()


def test_equal_or_missing_weights_leave_ompl_alone(scene):
    k = scene.meta["kautham"]
    same = replace(scene, meta={**scene.meta, "kautham": {**k, "robot": {**k["robot"],
                                                                       "weight_se3": {"rho_t": 2.0, "rho_r": 2.0}}}})
    none = replace(scene, meta={**scene.meta, "kautham": {**k, "robot": {n: v for n, v in k["robot"].items()
                                                                       if n != "weight_se3"}}})
    assert kautham_rotation_weight(same) is None and kautham_rotation_weight(none) is None
    rows = {r["kautham"]: r for r in catalog()}
    assert "<WeightSE3 rho_t rho_r>" in rows["omplKPIECE"]["honours"]
    assert "<WeightSE3 rho_t rho_r>" not in rows["omplRRTConnect"]["honours"]
