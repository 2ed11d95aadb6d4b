"""Expert planners (OMPL) behind one interface.

    expert = make_expert(checker, ExpertConfig(planner="RRTConnect", time_limit=1.0))
    result = expert.solve(start, goal, seed=7)   # PlanResult

An Expert is built once per environment (per worker) and reused across
queries; `solve` seeds OMPL's RNG and builds a fresh planner per query, so
results are reproducible for planners that stop at their first solution or
at an iteration budget. Planner names: `planner_names()` (OMPL's) and
`planner_names(aliases=True)` (with Kautham's: omplRRT, omplRRTStar, ...);
parameters of a planner: `planner_params(name)`.
"""
from .base import ExpertConfig, PlanResult, make_expert, validate_config
from .kautham import expert_config_from_kautham
from .registry import planner_names, planner_params, planner_spec, resolve_planner

__all__ = ["ExpertConfig", "PlanResult", "make_expert", "planner_names", "planner_params", "planner_spec",
           "resolve_planner", "validate_config", "expert_config_from_kautham"]
