"""Expert planners behind one interface (`registry.Expert`), by kind.

    expert = make_expert(checker, ExpertConfig(planner="RRTConnect", time_limit=1.0))
    result = expert.solve(start, goal, seed=7)   # PlanResult

An Expert is built once per environment (per worker) and reused across
queries; `solve` seeds the planner per query, so results are reproducible for
planners that stop at their first solution or at an iteration budget. The
config's type picks the kind (`ExpertConfig`: OMPL geometric;
`control.ControlExpertConfig`: kinodynamic/physics). Planner names:
`planner_names()` (OMPL's) and `planner_names(aliases=True)` (with Kautham's:
omplRRT, omplRRTStar, ...); parameters of a planner: `planner_params(name)`.
A new kind is one module and one `register_kind` call (see README, Extending).
"""
from __future__ import annotations

import json
from dataclasses import asdict

import numpy as np

from . import control, roadmap
from .base import ExpertConfig, PlanResult, validate_config
from .clearance import with_clearance
from .ompl_expert import geometric_expert
from .ompl_planners import planner_names, planner_params, planner_spec, resolve_planner
from .registry import (KINDS, Expert, ExpertKind, expert_kind, kind_for_scene, kind_names, kind_of, make_expert,
                       register_kind, register_wrapper)


def _straight_recheck(scene, checker, result, config, resolution: float) -> bool:
    path = np.asarray(result.path, dtype=np.float64)
    return bool(checker.paths_valid(path[None], [len(path)], resolution=resolution)[0])


def _control_recheck(scene, checker, result, config, resolution: float) -> bool:
    path = np.asarray(result.path, dtype=np.float64)
    return bool(control.verify_paths(scene, path[None], result.controls[None], result.durations[None],
                                     config=config, states=result.states[None])[0])


def _control_extras(results: list, config) -> dict:
    return {**control.control_extras(results), "control_config": np.array(json.dumps(asdict(config), sort_keys=True))}


register_kind(ExpertKind(
    name="geometric", config=ExpertConfig, factory=geometric_expert, needs="checker", settings="expert",
    configure=lambda scene, settings: settings, label=lambda c: c.planner, recheck=_straight_recheck,
    planners=lambda: planner_names(aliases=True),
    help="OMPL geometric planners (and ours for those the wheel lacks) on straight motions (expert.*)"))
register_kind(ExpertKind(
    name="control", config=control.ControlExpertConfig, factory=control.make_control_expert, needs="propagator",
    settings="control", configure=lambda scene, settings: control.control_config_for_scene(scene, **settings),
    label=lambda c: f"{c.planner}/{c.model}", recheck=_control_recheck, handles=lambda s: bool(s.meta.get("control")),
    shard_extras=_control_extras, planners=control.control_planner_names,
    help="kinodynamic/physics planners on a robot model (control.*); auto picks it for families that carry one"))
register_kind(ExpertKind(
    name="roadmap", config=roadmap.RoadmapConfig, factory=roadmap.batch_only, needs="checker", settings="roadmap",
    configure=lambda scene, settings: roadmap.roadmap_config(settings), label=lambda c: roadmap.PLANNER,
    recheck=_straight_recheck, handles=roadmap.plans, planners=lambda: (roadmap.PLANNER,), executor="roadmap",
    help="batched PRM* roadmaps answering all queries of many environments at once (roadmap.*; JAX)"))
register_wrapper("clearance", with_clearance, kinds=("geometric",))

__all__ = ["KINDS", "Expert", "ExpertConfig", "ExpertKind", "PlanResult", "expert_kind", "kind_for_scene",
           "kind_names", "kind_of", "make_expert", "planner_names", "planner_params", "planner_spec",
           "register_kind", "register_wrapper", "resolve_planner", "validate_config"]
