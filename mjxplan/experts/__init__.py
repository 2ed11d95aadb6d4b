"""Expert planners (OMPL) behind one interface.

    expert = make_expert(checker, ExpertConfig(planner="RRTConnect", time_limit=1.0))
    result = expert.solve(start, goal, seed=7)   # PlanResult

An Expert is built once per environment (per worker) and reused across
queries; `solve` seeds OMPL's RNG per query so results are reproducible for
planners that stop at their first solution or at an iteration budget.
"""
from .base import ExpertConfig, PlanResult, make_expert, planner_names

__all__ = ["ExpertConfig", "PlanResult", "make_expert", "planner_names"]
