"""Smoke tests driven by the registries: every family, expert kind, control planner, encoder and decoder.

Each registered component is built, compiled, checked and run once on a tiny
problem, so a new registration is tested without a test of its own.
"""
from pathlib import Path

import numpy as np
import pytest

from mjxplan import codecs
from mjxplan.codecs.registry import ENCODERS
from mjxplan.collision.checker import Checker
from mjxplan.experts import KINDS, ExpertConfig, kind_for_scene, make_expert
from mjxplan.experts.control import ControlExpertConfig, control_config_for_scene, control_planner_names
from mjxplan.generation.dataset import Dataset
from mjxplan.generation.queries import sample_query
from mjxplan.kautham.taskfile import read_taskfile
from mjxplan.scene import Scene
from mjxplan.scenes import FAMILIES, make_family

KAUTHAM_PROBLEM = Path(__file__).parent / "fixtures" / "kautham" / "problems" / "r2" / "r2.xml"


def family_params(name: str) -> dict:
    return {"problem": str(KAUTHAM_PROBLEM)} if name == "kautham" else {}


def near_query(checker: Checker, rng, control: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """A valid start and a valid goal close to it (any planner solves it quickly).

    For robot models the goal lies ahead along the start's heading (a car cannot move sideways); for an
    object goal (push) it is where the object already is.
    """
    movable = [o for o in checker.scene.obstacles if o.movable]
    for _ in range(200):
        start, goal = sample_query(checker, rng)
        mid = start + 0.1 * (goal - start)
        if checker.scene.space.kind == "SE3":
            mid[3:] = start[3:]
        if control:
            mid = start + np.array([0.3 * np.cos(start[2]), 0.3 * np.sin(start[2]), 0.0])
            if movable:
                return start, np.array([*movable[0].pos[:2], 0.0])
        if checker.valid(mid[None])[0] and checker.motions_valid(start[None], mid[None], 0.002)[0]:
            return start, mid
    raise AssertionError("no near query found")


def test_every_registry_is_populated():
    assert {"cleaning_robot", "s2d", "c3d", "rigid2d", "kautham", "car", "push"} <= set(FAMILIES)
    assert {"geometric", "control"} <= set(KINDS)
    assert {"native", "mpnet"} <= set(ENCODERS)


@pytest.mark.parametrize("name", sorted(FAMILIES))
def test_family_builds_compiles_checks_and_plans(name):
    family = make_family(name, **family_params(name))
    scene = family.sample(3)
    assert Scene.from_dict(scene.to_dict()) == scene  # JSON round trip
    assert family.sample(3).content_key() == scene.content_key()  # deterministic per seed
    checker = Checker(scene, backend="cpu")
    rng = np.random.default_rng(0)
    q = scene.space.sample(rng, 64)
    ok = checker.valid(q)
    assert ok.dtype == bool and ok.shape == (64,)
    assert np.array_equal(ok, [checker.valid_one(x) for x in q])
    kind = kind_for_scene(scene, "auto")
    settings = ExpertConfig(planner="RRTConnect", time_limit=5.0) if kind.name == "geometric" else {"time_limit": 5.0}
    config = kind.configure(scene, settings)
    expert = make_expert(checker, config)
    start, goal = near_query(checker, rng, control=kind.name == "control")
    r = expert.solve(start, goal, seed=1)
    expert.close()
    assert r.solved, (name, kind.name, r.status)
    assert kind.recheck(scene, checker, r, config, 0.0025)


@pytest.mark.parametrize("planner", control_planner_names())
def test_every_control_planner_solves_a_near_query(planner):
    scene = make_family("car").sample(2)
    checker = Checker(scene, backend="cpu")
    # Syclop spends about 4 s of its limit on 100,000 free-volume samples before it plans (experts/control.py);
    # SST is anytime and runs its whole limit (it solves this query in about 0.25 s)
    limit = {"SyclopRRT": 15.0, "SyclopEST": 15.0, "SST": 1.0}.get(planner, 5.0)
    config = control_config_for_scene(scene, planner=planner, time_limit=limit)
    assert isinstance(config, ControlExpertConfig) and config.planner == planner
    expert = make_expert(checker, config)
    start, goal = near_query(checker, np.random.default_rng(4), control=True)
    r = expert.solve(start, goal, seed=2)
    assert r.solved and r.controls.shape[0] == len(r.path) - 1, (planner, r.status)
    assert KINDS["control"].recheck(scene, checker, r, config, 0.0025)


@pytest.mark.parametrize("name", sorted(ENCODERS))
def test_every_encoder_encodes_and_decodes(name, tiny_dataset, tmp_path):
    out = codecs.encode(tiny_dataset, name, tmp_path / name)
    files = [p for p in Path(out if out is not None else tmp_path / name).rglob("*") if p.is_file()]
    assert files and all(p.stat().st_size > 0 for p in files)
    rec = Dataset.open(tiny_dataset).env(0)
    for source in (tiny_dataset, tmp_path / name):  # decoded from the dataset and from the encoding
        task = codecs.decode(source, 0, 0, tmp_path / f"{name}_task.xml", problem=False)
        assert np.allclose(read_taskfile(task, rec.scene).path, rec.path(0), atol=1e-6), source
